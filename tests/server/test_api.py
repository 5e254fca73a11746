"""The HTTP API with its in-process worker on SQLite: the whole path from upload to status,
idempotent ingestion, exports, and the errors a user can cause."""

import io as _io
import logging

import pytest

from jointscope.monitor import service

from .conftest import EXAMPLES, Nowhere, bearer, upload, wait_job

pytest.importorskip("fastapi", reason="the fleet service needs the 'server' extra")
API = "/api/v1"


def job_of(client, token):
    return lambda job_id: client.get(f"{API}/jobs/{job_id}", headers=bearer(token)).json()


def test_upload_baseline_assess_status_export(client, tokens, recordings, db):
    eng = tokens["engineer"]
    get = job_of(client, eng)
    tests = []
    for path in recordings[:3]:
        r = upload(client, tokens["robot"], path, new_config=True)  # robot id from the token
        assert r.status_code == 202, r.text
        assert r.headers["location"] == f"{API}/jobs/{r.json()['job']}"
        job = wait_job(get, r.json()["job"])
        assert job["status"] == "done", job
        assert job["outcome"]["level"] is None and not job["outcome"]["duplicate"]
        tests.append(job["outcome"]["test"])
    r = client.post(f"{API}/robots/twin-1/baseline", json={"tests": tests}, headers=bearer(eng))
    assert r.status_code == 201, r.text
    assert r.json()["tests"] == tests
    r = upload(client, eng, recordings[3], robot_id="twin-1")
    job = wait_job(get, r.json()["job"])
    assert job["status"] == "done" and job["attempts"] == 1
    out = job["outcome"]
    assert out["level"] in ("S", "H", "E")  # 2 N·m of friction is no healthy scatter
    assert set(out) >= {"test", "level", "located_joint", "fault_kind", "kind_by", "score"}
    view = bearer(tokens["viewer"])
    a = client.get(f"{API}/tests/{out['test']}/assessment", headers=view).json()
    assert a["level"] == out["level"] and a["located_joint"] == out["located_joint"]
    summary = client.get(f"{API}/tests/{out['test']}", headers=view).json()
    assert summary["robot"] == "twin-1" and summary["excited_joint"] == "shoulder"
    (row,) = client.get(f"{API}/status", headers=view).json()["status"]
    assert row["robot"] == "twin-1" and row["level"] == out["level"] and row["test"] == out[
        "test"]
    assert client.get(f"{API}/robots/twin-1/status", headers=view).json()["status"] == [row]
    assert len(client.get(f"{API}/robots/twin-1/assessments", headers=view).json()[
        "assessments"]) == 1

    hist = client.get(f"{API}/robots/twin-1/history", params={"sensor": "C"},
                      headers=view).json()
    assert [p["test"] for p in hist["tests"]] == [*tests, out["test"]]
    assert [p["in_baseline"] for p in hist["tests"]] == [True, True, True, False]
    csv = client.get(f"{API}/robots/twin-1/history", params={"sensor": "C", "format": "csv"},
                     headers=view)
    assert csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.splitlines()
    assert lines[0] == "test,recorded_at,excited_joint,config,value,z,in_baseline"
    assert len(lines) == 5 and lines[-1].startswith(f"{out['test']},2026-02-20T08:00:00")
    pq = pytest.importorskip("pyarrow.parquet")
    r = client.get(f"{API}/robots/twin-1/history", params={"sensor": "C", "format": "parquet"},
                   headers=view)
    table = pq.read_table(_io.BytesIO(r.content))
    assert table.column("test").to_pylist() == [*tests, out["test"]]
    assert table.schema.metadata[b"sensor"] == b"C"
    z = table.column("z").to_pylist()
    assert z == pytest.approx([p["z"] for p in hist["tests"]])


def test_the_same_file_twice_is_one_test(client, tokens, recordings, db):
    get = job_of(client, tokens["admin"])
    first = wait_job(get, upload(client, tokens["robot"], recordings[0],
                                 new_config=True).json()["job"])
    second = wait_job(get, upload(client, tokens["robot"], recordings[0],
                                  new_config=True).json()["job"])
    assert first["status"] == second["status"] == "done"
    assert first["job"] != second["job"] and first["sha256"] == second["sha256"]
    assert second["outcome"]["test"] == first["outcome"]["test"]
    assert second["outcome"]["duplicate"] and not first["outcome"]["duplicate"]
    assert len(service.tests(db, "twin-1")) == 1


def test_robots_add_list_get_and_duplicate(client, tokens, robot_spec):
    admin = bearer(tokens["admin"])
    text = (EXAMPLES / "robot_twin.toml").read_text().replace('"twin-1"', '"cell-2"')
    r = client.post(f"{API}/robots", content=text,
                    headers={**admin, "Content-Type": "application/toml"})
    assert r.status_code == 201 and r.json()["id"] == "cell-2"
    spec = {**robot_spec.to_dict(), "id": "cell-3"}
    assert client.post(f"{API}/robots", json=spec, headers=admin).status_code == 201
    r = client.post(f"{API}/robots", json=spec, headers=admin)
    assert r.status_code == 409 and "already registered" in r.json()["error"]
    robots = client.get(f"{API}/robots", headers=admin).json()["robots"]
    assert [x["id"] for x in robots] == ["cell-2", "cell-3", "twin-1"]
    assert client.get(f"{API}/robots/cell-3", headers=admin).json() == spec
    r = client.get(f"{API}/robots/nope", headers=admin)
    assert r.status_code == 404 and "unknown robot 'nope'" in r.json()["error"]
    bad = client.post(f"{API}/robots", json={**spec, "id": "x", "wheels": 4}, headers=admin)
    assert bad.status_code == 422 and "wheels" in bad.json()["error"]
    bad = client.post(f"{API}/robots", content="id = ", headers={
        **admin, "Content-Type": "application/toml"})
    assert bad.status_code == 422 and "not valid TOML" in bad.json()["error"]


@pytest.mark.parametrize(("fields", "name", "content", "message"), [
    ({}, "t.h5", b"", "is empty"),
    ({}, "t.bin", b"not a recording", "cannot tell the format of 't.bin'"),
    ({"posture_deg": "ten"}, "t.h5", b"x", "'posture_deg' must be a number"),
    ({"posture_deg": "nan"}, "t.h5", b"x", "'posture_deg' must be a finite number"),
    ({"recorded_at": "yesterday"}, "t.h5", b"x", "'recorded_at' must be an ISO 8601 time"),
    ({"excited_joint": "wrist"}, "t.h5", b"x", "'wrist' is not a joint of robot 'twin-1'"),
    ({"robot_id": "nope"}, "t.h5", b"x", "unknown robot 'nope'"),
    ({"sensor_map": "{"}, "t.h5", b"x", "'sensor_map' must be a JSON object"),
    ({"sensor_map": '{"acc": "Z"}'}, "t.h5", b"x", "sensors robot 'twin-1' does not have: Z"),
    ({"new_config": "maybe"}, "t.h5", b"x", "'new_config' must be true or false"),
    ({"posture": "0"}, "t.h5", b"x", "unknown upload fields 'posture'"),
])
def test_bad_uploads_are_422_naming_the_problem_and_store_nothing(
        client, tokens, config, fields, name, content, message):
    r = client.post(f"{API}/tests", headers=bearer(tokens["engineer"]),
                    files={"file": (name, content)}, data={"robot_id": "twin-1", **fields})
    assert r.status_code == 422, r.text
    assert message in r.json()["error"]
    assert not any(p.is_file() for p in config.upload_dir.rglob("*"))
    from sqlalchemy import func, select
    from sqlalchemy.orm import Session

    from jointscope.server.schema import JobRow, UploadRow

    with Session(config_store(client).engine) as s:
        assert s.scalar(select(func.count()).select_from(JobRow)) == 0
        assert s.scalar(select(func.count()).select_from(UploadRow)) == 0


def config_store(client):
    return client.app.state.ctx.store


def test_upload_without_file_or_robot(client, tokens):
    eng = bearer(tokens["engineer"])
    r = client.post(f"{API}/tests", headers=eng, data={"robot_id": "twin-1"})
    assert r.status_code == 422 and "multipart file field 'file'" in r.json()["error"]
    r = client.post(f"{API}/tests", headers=eng, files={"file": ("t.h5", b"x")})
    assert r.status_code == 422 and "'robot_id' is required" in r.json()["error"]


def test_upload_over_the_limit_is_413(client, tokens, config):
    big = b"0" * (config.max_upload_bytes + 1)
    r = client.post(f"{API}/tests", headers=bearer(tokens["engineer"]),
                    files={"file": ("big.csv", big)}, data={"robot_id": "twin-1"})
    assert r.status_code == 413 and "limit" in r.json()["error"]

    def chunks():  # no Content-Length: counted as it arrives
        yield b"--b\r\nContent-Disposition: form-data; name=\"file\"; filename=\"a.csv\"\r\n\r\n"
        for _ in range(40):
            yield b"1" * 65536
    r = client.post(f"{API}/tests", headers={**bearer(tokens["engineer"]),
                                             "Content-Type": "multipart/form-data; boundary=b"},
                    content=chunks())
    assert r.status_code == 413 and "limit" in r.json()["error"]
    assert not any(p.is_file() for p in config.upload_dir.rglob("*"))


def test_a_file_the_reader_refuses_fails_its_job_with_the_reason(client, tokens, config):
    get = job_of(client, tokens["engineer"])
    r = client.post(f"{API}/tests", headers=bearer(tokens["engineer"]),
                    files={"file": ("week7.h5", b"garbage, not HDF5")},
                    data={"robot_id": "twin-1"})
    assert r.status_code == 202
    job = wait_job(get, r.json()["job"])
    assert job["status"] == "failed" and job["outcome"] is None
    assert "week7.h5" in job["error"] and "HDF5" in job["error"]
    assert str(config.upload_dir) not in job["error"]  # no server paths in messages


def test_missing_contract_key_fails_the_job_naming_it(client, tokens, tmp_path):
    from jointscope import io
    from jointscope.sim.scenario import Scenario

    rec = Scenario(seed=4).simulate()  # no recorded_at in its metadata
    path = tmp_path / "untimed.h5"
    io.write(rec, path)
    get = job_of(client, tokens["engineer"])
    job = wait_job(get, upload(client, tokens["engineer"], path, robot_id="twin-1",
                               new_config=True).json()["job"])
    assert job["status"] == "failed" and "recorded_at" in job["error"]
    job = wait_job(get, upload(client, tokens["engineer"], path, robot_id="twin-1",
                               new_config=True, recorded_at="2026-03-01T10:00:00").json()["job"])
    assert job["status"] == "done", job


def test_not_found_and_other_errors_are_json(client, tokens):
    view = bearer(tokens["viewer"])
    for url, text in [(f"{API}/jobs/nope", "no job 'nope'"), (f"{API}/tests/999", "no test 999"),
                      (f"{API}/robots/x/status", "unknown robot 'x'"),
                      (f"{API}/robots/x/history?sensor=C", "unknown robot 'x'"),
                      (f"{API}/nothing", "no such endpoint")]:
        r = client.get(url, headers=view)
        assert r.status_code == 404 and text in r.json()["error"], url
    r = client.get(f"{API}/robots/twin-1/history", headers=view)
    assert r.status_code == 422 and r.json() == {"error": "query field 'sensor': Field required"}
    r = client.get(f"{API}/robots/twin-1/history?sensor=Q", headers=view)
    assert r.status_code == 422 and "no sensor 'Q'" in r.json()["error"]
    r = client.get(f"{API}/tests/abc", headers=view)
    assert r.status_code == 422 and "'test_id'" in r.json()["error"]
    r = client.post(f"{API}/robots/twin-1/baseline", json={"last": 1},
                    headers=bearer(tokens["engineer"]))
    assert r.status_code == 422 and "'last'" in r.json()["error"]
    r = client.post(f"{API}/robots/twin-1/baseline", json={}, headers=bearer(tokens["engineer"]))
    assert r.status_code == 422 and "no tests" in r.json()["error"]
    r = client.delete(f"{API}/status", headers=view)
    assert r.status_code == 405 and "error" in r.json()


def test_openapi_describes_the_api(client):
    spec = client.get(f"{API}/openapi.json").json()
    assert {f"{API}/tests", f"{API}/jobs/{{job_id}}", f"{API}/status",
            f"{API}/robots/{{robot_id}}/history"} <= set(spec["paths"])
    form = spec["paths"][f"{API}/tests"]["post"]["requestBody"]["content"]
    assert {"file", "robot_id", "posture_deg"} <= set(
        form["multipart/form-data"]["schema"]["properties"])
    assert "token" in spec["components"]["securitySchemes"]
    assert client.get(f"{API}/docs").status_code == 200


def test_request_logs_carry_no_secrets(client, tokens, caplog):
    secret = tokens["viewer"]
    with caplog.at_level(logging.INFO, logger="jointscope.server"):
        client.get(f"{API}/status", headers=bearer(secret))
        client.get(f"{API}/status?token={secret}&x=1", headers=bearer(secret))
        client.get(f"{API}/status", headers=bearer(secret[:-1] + "A"))
    # The service's own log lines (the test client, httpx, logs the URL it was given).
    text = "\n".join(r.getMessage() for r in caplog.records
                     if r.name.startswith("jointscope"))
    assert "GET /api/v1/status" in text and "token=***" in text and "x=1" in text
    assert secret not in text and secret[-43:] not in text
    assert "Bearer" not in text


def test_in_process_worker_resumes_jobs_after_a_restart(config, db, tokens, recordings):
    """A job left queued (the server stopped before its worker took it) runs at the next
    start: the in-process queue is refilled from the database."""
    from fastapi.testclient import TestClient

    from jointscope.server.app import create_app

    with TestClient(create_app(config, store=db, queue=Nowhere())) as c:
        job_id = upload(c, tokens["robot"], recordings[0], new_config=True).json()["job"]
    with TestClient(create_app(config, store=db)) as c:
        job = wait_job(job_of(c, tokens["viewer"]), job_id)
    assert job["status"] == "done" and job["attempts"] == 1


def test_reprocess_runs_a_robots_uploads_again(config, db, tokens, recordings, tmp_path):
    import json

    from fastapi.testclient import TestClient
    from typer.testing import CliRunner

    from jointscope.cli import app as cli
    from jointscope.server.app import create_app

    def run(*args):
        res = CliRunner().invoke(cli, ["reprocess", "--robot", "twin-1", "--db", db.url,
                                       *args], catch_exceptions=False)
        return res.exit_code, [json.loads(x) for x in res.stdout.splitlines()], res.stderr

    with TestClient(create_app(config, store=db, queue=Nowhere())) as c:  # never processed
        for p in recordings[:2]:
            upload(c, tokens["robot"], p, new_config=True)
    code, lines, _ = run("--upload-dir", str(tmp_path / "elsewhere"), "--json")
    assert code == 2 and [x["status"] for x in lines] == ["failed", "failed"]
    assert "missing from the upload directory" in lines[0]["error"]
    code, lines, _ = run("--upload-dir", str(config.upload_dir), "--json")
    assert code == 0 and [x["status"] for x in lines] == ["done", "done"]
    assert not any(x["outcome"]["duplicate"] for x in lines)
    code, again, _ = run("--upload-dir", str(config.upload_dir), "--json")
    assert code == 0 and [x["outcome"]["test"] for x in again] == [
        x["outcome"]["test"] for x in lines]
    assert all(x["outcome"]["duplicate"] for x in again)
    assert len(service.tests(db, "twin-1")) == 2
    res = CliRunner().invoke(cli, ["reprocess", "--robot", "nope", "--db", db.url])
    assert res.exit_code == 2 and "unknown robot 'nope'" in res.stderr


def test_reprocess_replace_analyses_stored_tests_again_under_a_new_plan(
        config, db, tokens, recordings, tmp_path):
    """After a change of plan, --replace deletes the tests analysed under the old one (and
    the baselines made from them) and ingests their uploads again under the new plan."""
    import json

    from fastapi.testclient import TestClient
    from typer.testing import CliRunner

    from jointscope.cli import app as cli
    from jointscope.plan import TestPlan
    from jointscope.server.app import create_app

    with TestClient(create_app(config, store=db)) as c:
        done = [wait_job(job_of(c, tokens["viewer"]), upload(
            c, tokens["robot"], p, new_config=True).json()["job"]) for p in recordings[:3]]
    assert [j["status"] for j in done] == ["done"] * 3
    before = service.tests(db, "twin-1")
    service.set_baseline(db, "twin-1", [t.id for t in before[:2]])
    plan = tmp_path / "plan.toml"
    plan.write_text("[frf]\nn_blocks = 8\n")

    def run(*args, input=None):
        res = CliRunner().invoke(cli, ["reprocess", "--robot", "twin-1", "--db", db.url,
                                       "--upload-dir", str(config.upload_dir), *args],
                                 input=input, catch_exceptions=False)
        return res.exit_code, res.stdout, res.stderr

    code, _, err = run("--plan", str(plan), "--replace", input="n\n")
    assert code == 1 and "Delete 3 test(s) of twin-1" in err
    assert [t.id for t in service.tests(db, "twin-1")] == [t.id for t in before]  # kept
    code, out, err = run("--plan", str(plan), "--replace", "--yes", "--json")
    assert code == 0, err
    assert "3 test(s) of twin-1 replaced; baselines 1 deleted" in err
    lines = [json.loads(x) for x in out.splitlines()]
    assert [x["status"] for x in lines] == ["done"] * 3
    after = service.tests(db, "twin-1")
    assert sorted(t.recording_sha256 for t in after) == sorted(
        t.recording_sha256 for t in before)
    assert all(t.plan == TestPlan.from_toml(plan).to_dict() for t in after)
    assert {t.config_key for t in after}.isdisjoint({t.config_key for t in before})
    assert service.list_baselines(db, "twin-1") == []
    # Under the plan they were analysed with, nothing is stale: a plain reprocess again.
    code, out, err = run("--plan", str(plan), "--replace", "--yes", "--json")
    assert code == 0 and "replaced" not in err
    assert all(json.loads(x)["outcome"]["duplicate"] for x in out.splitlines())


def test_a_ros2_bag_of_the_controllers_signals_uploads_without_a_mapping(
        client, tokens, db, tmp_path):
    """A robot without accelerometers sends its ROS 2 bag (JointState and the command): the
    worker reads it with the preset its topics call for and stores the test."""
    pytest.importorskip("mcap_ros2.writer", reason="MCAP needs the 'io' extra")
    from jointscope.robot import RobotSpec
    from jointscope.sim.scenario import Scenario
    from tests.io.test_controller_logs import spec_toml, write_joint_states

    spec = tmp_path / "arm.toml"
    spec.write_text(spec_toml("arm-7", ["shoulder", "elbow"]))
    service.add_robot(db, RobotSpec.from_toml(spec))
    rec = Scenario(seed=5).with_overrides({"test.sensors": "controller",
                                           "test.excited": "elbow"}).simulate()
    bag = tmp_path / "test.mcap"
    write_joint_states(bag, rec)
    eng = tokens["engineer"]
    r = upload(client, eng, bag, robot_id="arm-7", excited_joint="elbow", posture_deg=0,
               recorded_at="2026-05-04T10:00:00+00:00", sample_rate=125, new_config=True)
    assert r.status_code == 202, r.text
    job = wait_job(job_of(client, eng), r.json()["job"])
    assert job["status"] == "done", job
    summary = client.get(f"{API}/tests/{job['outcome']['test']}", headers=bearer(eng)).json()
    assert summary["robot"] == "arm-7" and summary["excited_joint"] == "elbow"
