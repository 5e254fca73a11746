"""Tokens and roles: the authorisation matrix (every endpoint × every role × no, invalid
and revoked token), robot tokens tied to their robot, hashes only in the database, and the
token commands."""

import json
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from jointscope.cli import app as cli
from jointscope.monitor import service

from .conftest import ROLES, bearer, upload, wait_job

pytest.importorskip("fastapi", reason="the fleet service needs the 'server' extra")
API = "/api/v1"
READ = {"viewer", "engineer", "admin"}
UPLOAD = {"robot", "engineer", "admin"}
ENGINEER = {"engineer", "admin"}
ADMIN = {"admin"}
EVERYONE = set(ROLES)


@pytest.fixture
def fleet(db, tokens, recordings, client):
    """Three stored tests of twin-1, the third assessed against a baseline of the first
    two, and a job of twin-1."""
    ids = [service.ingest_file(db, p, robot_id="twin-1", new_config=True).test
           for p in recordings[:3]]
    service.set_baseline(db, "twin-1", ids[:2])
    assert service.assessment(db, ids[2]) is not None
    job = upload(client, tokens["robot"], recordings[0]).json()["job"]
    wait_job(lambda j: client.get(f"{API}/jobs/{j}", headers=bearer(tokens["admin"])).json(),
             job)
    return SimpleNamespace(tests=ids, job=job)


def endpoints(fleet, db):
    """(method, route template, allowed roles, request builder) for every endpoint."""
    from jointscope.server import auth

    counter = iter(range(1000))

    def robot_spec():
        spec = service.robot(db, "twin-1").to_dict()
        return {"json": {**spec, "id": f"r{next(counter)}"}}

    def fresh_token():
        return auth.create_token(db, "viewer", name="to revoke").info.id

    t = fleet.tests[2]
    key = service.test_summary(db, t).config_key

    def open_alert():
        # An alert to acknowledge: test t's assessment marked S (a run above O).
        from sqlalchemy import select
        from sqlalchemy.orm import Session

        from jointscope.monitor.schema import AssessmentRow

        with Session(db.engine) as s, s.begin():
            row = s.scalar(select(AssessmentRow).where(AssessmentRow.test_id == t))
            row.level, row.detail = "S", json.dumps({**json.loads(row.detail), "level": "S"})
        return "/robots/twin-1/acknowledgements", {"json": {"test": t, "note": "seen"}}

    return [
        ("GET", "/me", EVERYONE, lambda: ("/me", {})),
        ("POST", "/robots", ADMIN, lambda: ("/robots", robot_spec())),
        ("GET", "/robots", READ, lambda: ("/robots", {})),
        ("GET", "/robots/{robot_id}", READ, lambda: ("/robots/twin-1", {})),
        ("GET", "/robots/{robot_id}/status", READ, lambda: ("/robots/twin-1/status", {})),
        ("GET", "/robots/{robot_id}/tests", READ, lambda: ("/robots/twin-1/tests", {})),
        ("GET", "/robots/{robot_id}/assessments", READ,
         lambda: ("/robots/twin-1/assessments", {})),
        ("GET", "/robots/{robot_id}/history", READ,
         lambda: ("/robots/twin-1/history?sensor=C&format=csv", {})),
        ("POST", "/robots/{robot_id}/baseline", ENGINEER,
         lambda: ("/robots/twin-1/baseline", {"json": {"tests": fleet.tests[:2]}})),
        ("POST", "/tests", UPLOAD,
         lambda: ("/tests", {"files": {"file": ("t.h5", b"not really")},
                             "data": {"robot_id": "twin-1"}})),
        ("GET", "/jobs/{job_id}", EVERYONE, lambda: (f"/jobs/{fleet.job}", {})),
        ("GET", "/tests/{test_id}", READ, lambda: (f"/tests/{t}", {})),
        ("GET", "/tests/{test_id}/assessment", READ, lambda: (f"/tests/{t}/assessment", {})),
        ("GET", "/status", READ, lambda: ("/status", {})),
        ("GET", "/alerts", READ, lambda: ("/alerts", {})),
        ("GET", "/condition-alerts", READ, lambda: ("/condition-alerts?closed=true", {})),
        ("POST", "/robots/{robot_id}/acknowledgements", ENGINEER, open_alert),
        ("POST", "/robots/{robot_id}/repairs", ENGINEER,
         lambda: ("/robots/twin-1/repairs", {"json": {"config": key, "note": "fixed"}})),
        ("GET", "/robots/{robot_id}/events", ENGINEER, lambda: ("/robots/twin-1/events", {})),
        ("POST", "/tokens", ADMIN, lambda: ("/tokens", {"json": {"role": "viewer"}})),
        ("GET", "/tokens", ADMIN, lambda: ("/tokens", {})),
        ("DELETE", "/tokens/{token_id}", ADMIN, lambda: (f"/tokens/{fresh_token()}", {})),
    ]


def test_authorisation_matrix(client, tokens, fleet, db):
    table = endpoints(fleet, db)
    paths = client.get(f"{API}/openapi.json").json()["paths"]
    routes = {(m.upper(), p.removeprefix(API)) for p, ops in paths.items() for m in ops}
    assert routes - {("GET", "/health")} == {(m, p) for m, p, _, _ in table}, \
        "an endpoint is missing from the matrix"
    wrong = []
    for method, route, allowed, build in table:
        for who in (*ROLES, None, "invalid", "revoked"):
            path, kwargs = build()
            if who is None:
                headers = {}
            elif who == "invalid":
                headers = bearer(tokens["admin"][:-4] + "AAAA")  # right prefix, wrong secret
            else:
                headers = bearer(tokens[who])
            r = client.request(method, API + path, headers=headers, **kwargs)
            expected = "2xx" if who in allowed else "403" if who in ROLES else "401"
            got = "2xx" if 200 <= r.status_code < 300 else str(r.status_code)
            if got != expected:
                wrong.append(f"{method} {route} as {who}: {r.status_code} {r.text[:120]}")
            elif got != "2xx":
                assert set(r.json()) == {"error"} and r.json()["error"]
                if got == "401":
                    assert r.headers["www-authenticate"] == "Bearer"
    assert not wrong, "\n".join(wrong)
    assert client.get(f"{API}/health").status_code == 200  # the one public endpoint


def test_401_messages_say_what_is_wrong(client, tokens):
    def error(headers):
        r = client.get(f"{API}/status", headers=headers)
        assert r.status_code == 401
        return r.json()["error"]

    assert "no API token" in error({})
    assert "no API token" in error({"Authorization": f"Basic {tokens['admin']}"})
    assert "invalid API token" in error(bearer("hunter2"))
    assert "invalid API token" in error(bearer("jst_0123456789abcdef_" + "A" * 43))
    assert "was revoked" in error(bearer(tokens["revoked"]))
    r = client.get(f"{API}/status", headers=bearer(tokens["robot"]))
    assert r.status_code == 403 and "a robot token may not read" in r.json()["error"]


def test_a_robot_token_uploads_and_reads_for_its_robot_only(client, tokens, db, robot_spec,
                                                            recordings):
    from jointscope.server import auth

    service.add_robot(db, type(robot_spec).from_dict({**robot_spec.to_dict(), "id": "other"}))
    r = upload(client, tokens["robot"], recordings[0], robot_id="other")
    assert r.status_code == 403 and "uploads for robot 'twin-1' only" in r.json()["error"]
    job = upload(client, tokens["engineer"], recordings[0], robot_id="other",
                 new_config=True).json()["job"]
    r = client.get(f"{API}/jobs/{job}", headers=bearer(tokens["robot"]))
    assert r.status_code == 403 and "robot 'twin-1' only" in r.json()["error"]
    other = auth.create_token(db, "robot", "other").token
    assert client.get(f"{API}/jobs/{job}", headers=bearer(other)).status_code == 200
    r = client.post(f"{API}/tokens", json={"role": "robot", "robot": "nope"},
                    headers=bearer(tokens["admin"]))
    assert r.status_code == 404 and "unknown robot 'nope'" in r.json()["error"]
    r = client.post(f"{API}/tokens", json={"role": "robot"}, headers=bearer(tokens["admin"]))
    assert r.status_code == 422 and "--robot" in r.json()["error"]


def test_tokens_are_stored_as_argon2id_hashes_only(db, tokens, client):
    from sqlalchemy import text

    r = client.post(f"{API}/tokens", json={"role": "engineer", "name": "laptop"},
                    headers=bearer(tokens["admin"]))
    new = r.json()["token"]
    with db.engine.connect() as conn:
        rows = conn.execute(text("SELECT * FROM api_tokens")).all()
    dump = json.dumps([[str(v) for v in row] for row in rows])
    for token in [*tokens.values(), new]:
        # jst_<prefix>_<secret>: the secret may itself contain "_".
        assert token not in dump and token.split("_", 2)[2] not in dump
    assert all(row.hash.startswith("$argon2id$") for row in rows)
    listing = client.get(f"{API}/tokens", headers=bearer(tokens["admin"])).json()["tokens"]
    assert "token" not in listing[0] and "hash" not in listing[0]
    assert {t["prefix"] for t in listing} == {row.prefix for row in rows}
    assert client.get(f"{API}/me", headers=bearer(new)).json()["role"] == "engineer"


def run(*args):
    res = CliRunner().invoke(cli, list(args), env={"COLUMNS": "200"}, catch_exceptions=False)
    return SimpleNamespace(code=res.exit_code, out=res.stdout, err=res.stderr)


def test_token_commands(db, client):
    r = run("token", "create", "--role", "robot", "--robot", "twin-1", "--name", "cell PC",
            "--db", db.url)
    assert r.code == 0, r.err
    token = r.out.strip()
    assert token.startswith("jst_") and len(r.out.splitlines()) == 1
    assert "shown this once" in r.err and token not in r.err
    me = client.get(f"{API}/me", headers=bearer(token)).json()
    assert me["role"] == "robot" and me["robot"] == "twin-1"
    listed = json.loads(run("token", "list", "--db", db.url, "--json").out)["tokens"]
    (mine,) = [t for t in listed if t["id"] == me["token"]]
    assert mine["name"] == "cell PC" and mine["revoked_at"] is None
    assert token not in json.dumps(listed)
    table = run("token", "list", "--db", db.url)
    assert table.code == 0 and mine["prefix"] in table.out and token not in table.out
    assert run("token", "revoke", str(me["token"]), "--db", db.url).code == 0
    assert client.get(f"{API}/me", headers=bearer(token)).status_code == 401
    for args, message in [(("--role", "boss"), "unknown role 'boss'"),
                          (("--role", "robot"), "needs the robot it uploads for"),
                          (("--role", "viewer", "--robot", "twin-1"), "--robot is for robot"),
                          (("--role", "robot", "--robot", "r9"), "unknown robot 'r9'")]:
        r = run("token", "create", *args, "--db", db.url)
        assert r.code == 2 and r.out == "", args
        assert r.err.startswith("error: ") and message in r.err and len(r.err.splitlines()) == 1
    r = run("token", "revoke", "999", "--db", db.url)
    assert r.code == 2 and "no token 999" in r.err


def test_a_verified_token_is_not_hashed_again_and_revocation_still_holds(db, monkeypatch):
    """The process remembers tokens it verified (argon2 once per token, not per request);
    a wrong secret under the same prefix and a revoked token are refused all the same."""
    from jointscope.server import auth
    from jointscope.server.errors import Unauthenticated

    calls = []
    real = auth._check
    monkeypatch.setattr(auth, "_check", lambda h, t: calls.append(t) or real(h, t))
    new = auth.create_token(db, "viewer", name="cached")
    for _ in range(3):
        assert auth.verify(db, new.token).token_id == new.info.id
    assert len(calls) == 1
    prefix = new.token.split("_")[1]
    wrong = f"jst_{prefix}_{'A' * 43}"
    with pytest.raises(Unauthenticated, match="invalid API token"):
        auth.verify(db, wrong)
    assert len(calls) == 2  # the wrong one is argon2-checked, as any unknown token
    auth.revoke_token(db, new.info.id)
    with pytest.raises(Unauthenticated, match="was revoked"):
        auth.verify(db, new.token)
