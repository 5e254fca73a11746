"""Maintenance events: condition alerts (pure), acknowledgements, repairs and the audit log
through the service (SQLite and PostgreSQL), and the 0006 migration on an old database."""

from datetime import UTC, datetime, timedelta

import pytest

from jointscope import io
from jointscope.errors import StoreError
from jointscope.monitor import service
from jointscope.monitor.maintenance import (
    AssessedPoint,
    MaintenanceEvent,
    awaiting_baseline,
    condition_alerts,
)
from jointscope.monitor.store import Store
from jointscope.sim.scenario import Scenario

T0 = datetime(2026, 3, 2, 8, tzinfo=UTC)


def _points(levels, baseline=1):
    return [AssessedPoint(i + 1, T0 + timedelta(days=7 * i), lv, baseline)
            for i, lv in enumerate(levels)]


def _event(id_, kind, tests=(), baseline=None, at=T0 + timedelta(days=100)):
    return MaintenanceEvent(id_, "r", "k", kind, at, "eng", "n", tuple(tests), None, baseline)


def test_alerts_open_with_a_level_above_o_and_clear_with_the_next_o():
    alerts = condition_alerts("r", "k", "elbow", _points("OSHOOSE"), [])
    assert [(a.tests, a.status, a.level, a.worst) for a in alerts] == [
        ((2, 3), "cleared", "H", "H"), ((6, 7), "open", "E", "E")]
    assert alerts[0].closed_at == T0 + timedelta(days=21)  # test 4, assessed O
    assert alerts[1].age_days(T0 + timedelta(days=43)) == pytest.approx(8.0)


def test_a_repair_closes_the_open_alert_and_the_next_baseline_starts_a_new_period():
    repair = _event(5, "repaired", baseline=1)
    ack = _event(4, "acknowledged", tests=(2,))
    before = _points("OSH", baseline=1)
    after = [AssessedPoint(4, T0 + timedelta(days=120), "S", 2)]
    alerts = condition_alerts("r", "k", "elbow", before + after, [repair, ack])
    assert [(a.tests, a.status) for a in alerts] == [((2, 3), "repaired"), ((4,), "open")]
    assert alerts[0].repair == repair and alerts[0].acknowledged == ack
    assert alerts[1].acknowledged is None
    assert awaiting_baseline(1, [repair]) == repair  # still the retired baseline
    assert awaiting_baseline(2, [repair]) is None
    assert awaiting_baseline(None, []) is None


@pytest.fixture
def worn(db_url, robot_spec, recordings, tmp_path):
    """Three healthy tests as the baseline, then two with growing shoulder friction."""
    store = Store(db_url)
    store.upgrade()
    service.add_robot(store, robot_spec)
    ids = [service.ingest_file(store, p, robot_id="twin-1").test for p in recordings]
    service.set_baseline(store, "twin-1", ids, by="eng", note="healthy after commissioning")
    base = Scenario(seed=1, recorded_at="2026-02-20T08:00:00+00:00")
    faulty = []
    for i, size in enumerate((2.0, 3.0)):
        path = tmp_path / f"f{i}.h5"
        io.write(base.with_overrides({"faults.shoulder_friction": size, "recorded_at":
                                      f"2026-02-{20 + 7 * i:02d}T08:00:00+00:00"}).simulate(),
                 path)
        faulty.append(service.ingest_file(store, path, robot_id="twin-1"))
    yield store, ids, faulty, base
    store.close()


def test_acknowledge_repair_and_new_baseline(worn, tmp_path):
    store, healthy, faulty, base = worn
    assert all(o.assessment.level != "O" for o in faulty)
    [alert] = service.alerts(store, "twin-1")
    assert alert.status == "open" and alert.tests == tuple(o.test for o in faulty)
    key = alert.config

    ack = service.acknowledge_alert(store, "twin-1", faulty[0].test, "seen, parts ordered",
                                    by="eng")
    assert ack.kind == "acknowledged" and ack.tests == (faulty[0].test,)
    assert service.alerts(store, "twin-1")[0].acknowledged == ack
    with pytest.raises(StoreError, match="no open alert"):
        service.acknowledge_alert(store, "twin-1", healthy[0], by="eng")
    with pytest.raises(StoreError, match="write a note"):
        service.record_repair(store, "twin-1", key, "  ", by="eng")
    with pytest.raises(StoreError, match="no test configuration"):
        service.record_repair(store, "twin-1", "nope", "x", by="eng")

    repair = service.record_repair(store, "twin-1", key[:8], "shoulder bearing replaced",
                                   by="eng")
    [closed] = service.alerts(store, "twin-1")
    assert closed.status == "repaired" and closed.repair == repair
    [row] = service.status(store, "twin-1")
    assert row.assessment is None and row.repaired_at == repair.at.isoformat()
    assert row.to_dict()["level"] is None and "repaired_at" in row.to_dict()
    assert set(service.awaiting_baselines(store, "twin-1")) == {key}

    # Tests after the repair wait for their own baseline: they are not assessed.
    after = []
    for i in range(2):
        path = tmp_path / f"after{i}.h5"
        io.write(base.with_overrides({"recorded_at": f"2026-03-{10 + i:02d}T08:00:00+00:00"})
                 .simulate(repeat_index=i), path)
        after.append(service.ingest_file(store, path, robot_id="twin-1"))
    assert all(o.assessment is None for o in after)
    bid = service.set_baseline(store, "twin-1", [o.test for o in after], by="eng",
                               note="after the repair")
    assert service.awaiting_baselines(store, "twin-1") == {}
    assert service.status(store, "twin-1")[0].repaired_at is None

    log = service.maintenance_events(store, "twin-1")
    assert [e.kind for e in log] == ["baseline", "repaired", "acknowledged", "baseline"]
    assert log[0].baseline == bid and log[0].note == "after the repair"
    assert log[-1].tests == tuple(healthy) and log[-1].by == "eng"
    assert log[1].baseline is not None and log[1].note == "shoulder bearing replaced"


def test_upgrading_a_0005_database_adds_the_event_log(db_url, robot_spec, recordings):
    from alembic import command

    with Store(db_url) as s:
        s.upgrade()
        service.add_robot(s, robot_spec)
        ids = [service.ingest_file(s, p, robot_id="twin-1").test for p in recordings[:2]]
        with s.engine.begin() as conn:  # as a 0005 database holds it: no event log
            command.downgrade(s._alembic(conn), "0005")
        assert s.revision() == "0005"
        assert s.upgrade() >= "0006"
        service.set_baseline(s, "twin-1", ids, by="eng", note="after the upgrade")
        [event] = service.maintenance_events(s, "twin-1")
        assert event.kind == "baseline" and event.tests == tuple(ids)
        service.remove_robot(s, "twin-1")  # the robot's log goes with it
        assert service.maintenance_events(s) == []


def test_cli_alert_ack_repair_audit_and_baseline_note(worn, monkeypatch):
    import json

    from typer.testing import CliRunner

    from jointscope.cli import app

    store, healthy, faulty, _ = worn
    if not store.url.startswith("sqlite"):
        pytest.skip("the CLI is the same on PostgreSQL")
    monkeypatch.setenv("JOINTSCOPE_DB", store.url)
    run = CliRunner().invoke
    r = run(app, ["alert", "list", "--json"])
    assert r.exit_code == 0, r.output
    [alert] = json.loads(r.output)["alerts"]
    assert alert["status"] == "open" and alert["acknowledged"] is None
    r = run(app, ["alert", "ack", str(faulty[-1].test), "--robot", "twin-1", "--note", "seen",
                  "--by", "carol"])
    assert r.exit_code == 0, r.output
    assert run(app, ["alert", "ack", str(healthy[0]), "--robot", "twin-1"]).exit_code == 2
    assert run(app, ["repair", "--robot", "twin-1"]).exit_code == 2  # no note
    r = run(app, ["repair", "--robot", "twin-1", "--note", "bearing replaced", "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["kind"] == "repaired"
    r = run(app, ["baseline", "set", "--robot", "twin-1", "--tests",
                  ",".join(map(str, healthy)), "--note", "again"])
    assert r.exit_code == 0, r.output
    r = run(app, ["audit", "--robot", "twin-1", "--json"])
    events = json.loads(r.output)["events"]
    assert [e["kind"] for e in events] == ["baseline", "repaired", "acknowledged", "baseline"]
    assert events[0]["note"] == "again" and events[0]["by"].endswith("(CLI)")
    assert events[2]["by"] == "carol" and events[2]["note"] == "seen"
    assert "retired" in run(app, ["audit"]).output  # the table (words wrap in it)
