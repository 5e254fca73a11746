"""The maintenance store, on SQLite and PostgreSQL."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jointscope import io
from jointscope.analysis import analyze
from jointscope.errors import IngestError, StoreError
from jointscope.monitor import service
from jointscope.monitor.schema import RecordingRow
from jointscope.monitor.store import Store
from jointscope.recording import Recording


@pytest.fixture
def store(db_url, robot_spec):
    with Store(db_url) as s:
        s.upgrade()
        service.add_robot(s, robot_spec)
        yield s


def test_schema_is_managed_by_migrations(db_url):
    with Store(db_url) as s:
        with pytest.raises(StoreError, match="db upgrade"):
            s.check_schema()
        head = s.upgrade()
        assert head == sorted(p.stem[:4] for p in (
            Path(__file__).resolve().parents[2] / "src/jointscope/monitor/migrations/versions"
        ).glob("0*.py"))[-1]
        s.check_schema()
        assert s.upgrade() == head  # idempotent


def test_robots(store, robot_spec):
    assert service.robot_ids(store) == ["twin-1"]
    assert service.robot(store, "twin-1") == robot_spec
    with pytest.raises(StoreError, match="already registered"):
        service.add_robot(store, robot_spec)
    with pytest.raises(StoreError, match="unknown robot 'r9'"):
        service.robot(store, "r9")


def test_a_recording_kept_outside_the_database(store, recordings):
    """The fleet service keeps uploads in its upload store: the database holds only the hash
    and size, and says where the bytes are when asked for them."""
    data = recordings[0].read_bytes()
    result = analyze(io.read(recordings[0]))
    out = service.ingest_result(store, result, data, robot_id="twin-1",
                                recording_in_database=False)
    summary = service.test_summary(store, out.test)
    with pytest.raises(StoreError, match="upload store"):
        service.recording_bytes(store, out.test)
    assert service.test_of_recording(store, "twin-1", summary.recording_sha256) == out.test
    assert service.test_of_recording(store, "twin-1", "0" * 64) is None
    with store.read() as repo:
        row = repo.s.get(RecordingRow, summary.recording_sha256)
        assert (row.size, row.data) == (len(data), b"")


def test_ingest_round_trip(store, recordings):
    rec = io.read(recordings[0])
    result = analyze(rec)
    test_id = service.ingest_file(store, recordings[0], robot_id="twin-1").test
    stored = service.spectra(store, test_id, "C")
    ch = result.channels["C"]
    # Stored in single precision, exactly: the double values rounded once, nothing else.
    np.testing.assert_array_equal(stored.frf, ch.frf.values.astype(np.complex64))
    np.testing.assert_array_equal(stored.htf, ch.htf.astype(np.complex64))
    np.testing.assert_array_equal(stored.coherence, ch.frf.coherence.astype(np.float32))
    assert stored.frf.dtype == np.complex128 and stored.coherence.dtype == np.float64
    np.testing.assert_allclose(stored.frf, ch.frf.values, rtol=1.2e-7, atol=0)
    np.testing.assert_array_equal(stored.f, result.f)  # the axis stays double, exact
    assert stored.form == "inertance"
    # The harmonics are kept in double precision, exactly, with their bands.
    with store.read() as repo:
        arrays = repo.test_arrays(test_id, ["C", "A"])
    np.testing.assert_array_equal(arrays.harmonic_f, result.harmonic_f)
    np.testing.assert_array_equal(arrays.harmonics[0], ch.harmonics)
    assert arrays.harmonics.shape == (2, result.harmonic_f.size, 3)
    (point,) = service.indicator_history(store, "twin-1", "C", "rms_ratio:0-30")
    assert point.test == test_id and point.value == ch.indicators["rms_ratio:0-30"]
    assert point.z is None  # no baseline yet
    assert service.recording_bytes(store, test_id) == recordings[0].read_bytes()
    for path in recordings[1:]:
        service.ingest_file(store, path, robot_id="twin-1").test
    tests = service.tests(store, "twin-1")
    assert [t.id for t in tests] == sorted(t.id for t in tests) and len(tests) == 3
    assert len({t.config_key for t in tests}) == 1 and tests[0].excited_joint == "shoulder"


def count_tests(store):
    from sqlalchemy import func, select
    from sqlalchemy.orm import Session

    from jointscope.monitor.schema import IndicatorRow, SpectrumRow, TestRow

    with Session(store.engine) as s:
        return tuple(s.scalar(select(func.count()).select_from(t))
                     for t in (TestRow, SpectrumRow, IndicatorRow))


def test_bad_input_writes_nothing(store, recordings, tmp_path):
    service.ingest_file(store, recordings[0], robot_id="twin-1").test
    before = count_tests(store)
    with pytest.raises(StoreError, match="already stored as test"):
        service.ingest_file(store, recordings[0], robot_id="twin-1").test
    with pytest.raises(StoreError, match="unknown robot"):
        service.ingest_file(store, recordings[1], robot_id="nope").test
    # A recording whose sensor names are not in the spec.
    rec = io.read(recordings[1])
    renamed = Recording(tuple(c.__class__(**{**c.__dict__, "name": c.name.replace("A", "X")})
                              for c in rec.channels), rec.data, rec.sample_rate, rec.metadata)
    path = tmp_path / "renamed.h5"
    io.write(renamed, path)
    with pytest.raises(IngestError, match="not in robot"):
        service.ingest_file(store, path, robot_id="twin-1").test
    corrupt = tmp_path / "corrupt.h5"
    corrupt.write_bytes(recordings[1].read_bytes()[:3000])
    with pytest.raises(Exception) as info:
        service.ingest_file(store, corrupt, robot_id="twin-1").test
    assert "FormatError" in type(info.value).__name__
    assert count_tests(store) == before


INGEST_LOOP = """
import sys
from jointscope.monitor.schema import RecordingRow
from jointscope.monitor.store import Store
from jointscope import io
from jointscope.analysis import analyze
from jointscope.sim.scenario import Scenario
from jointscope.monitor import service
store = Store(sys.argv[1])
import io as _io, tempfile, pathlib
for i in range(int(sys.argv[3])):
    rec = Scenario(seed=int(sys.argv[2]), recorded_at="2026-02-02T08:00:00+00:00"
                   ).simulate(repeat_index=i)
    path = pathlib.Path(tempfile.mkdtemp()) / "r.h5"
    io.write(rec, path)
    service.ingest_result(store, analyze(rec), path.read_bytes(), robot_id="twin-1")
    print("stored", i, flush=True)
"""


def spawn(url, seed, n):
    return subprocess.Popen([sys.executable, "-c", INGEST_LOOP, url, str(seed), str(n)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_killed_ingest_leaves_earlier_tests_intact(store):
    proc = spawn(store.url, 100, 50)
    stored = 0
    deadline = time.time() + 120
    while stored < 3 and time.time() < deadline:
        line = proc.stdout.readline()
        if line.startswith("stored"):
            stored += 1
    time.sleep(0.05)  # let it get into the middle of the next ingest
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    tests, spectra, indicators = count_tests(store)
    assert tests >= 3
    # Every test that is there is whole: 4 sensors' spectra and 30 indicators each.
    assert spectra == 4 * tests and indicators == 4 * 30 * tests
    store.check_schema()


@pytest.mark.slow
def test_two_processes_ingest_at_once(store):
    procs = [spawn(store.url, seed, 3) for seed in (200, 300)]
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        assert out.count("stored") == 3
    assert count_tests(store)[0] == 6


def test_the_same_file_stored_by_another_robot_at_that_moment(store, robot_spec, recordings):
    """Two robots' tests of one file at once (the recording's row is the file's): the one
    that comes second refers to the first one's row instead of failing."""
    import dataclasses
    import hashlib
    import threading

    from sqlalchemy import text

    service.add_robot(store, dataclasses.replace(robot_spec, id="twin-2"))
    data = recordings[0].read_bytes()
    result = analyze(io.read(recordings[0]))
    outcome = {}
    with store.engine.connect() as other:  # the first robot's transaction, still open
        other.execute(text("INSERT INTO recordings (sha256, size, data) VALUES (:s, :n, :d)"),
                      {"s": hashlib.sha256(data).hexdigest(), "n": len(data), "d": b""})
        worker = threading.Thread(target=lambda: outcome.update(out=service.ingest_result(
            store, result, data, robot_id="twin-2")))
        worker.start()
        worker.join(1.0)  # blocked on the row the other transaction is writing
        other.commit()
    worker.join(60)
    assert outcome["out"].robot == "twin-2"
    assert service.test_of_recording(store, "twin-2", hashlib.sha256(data).hexdigest()) \
        == outcome["out"].test


def test_configuration_without_baseline_is_refused_once_a_baseline_exists(store, recordings,
                                                                          tmp_path):
    ids = [service.ingest_file(store, p, robot_id="twin-1").test for p in recordings[:2]]
    service.set_baseline(store, "twin-1", ids)
    assert service.assess_stored(store, ids[1]).level in "OSHE"
    from jointscope.sim.scenario import Scenario

    elbow = tmp_path / "elbow.h5"
    io.write(Scenario(seed=9, recorded_at="2026-03-02T08:00:00+00:00").with_overrides(
        {"test.excited": "elbow"}).simulate(), elbow)
    before = count_tests(store)
    with pytest.raises(IngestError, match="differs from every baseline"):
        service.ingest_file(store, elbow, robot_id="twin-1").test
    assert count_tests(store) == before
    service.ingest_file(store, elbow, robot_id="twin-1", new_config=True).test
    assert count_tests(store)[0] == before[0] + 1


def test_assessment_history_z_scores_and_relative_indicators(store, recordings):
    ids = [service.ingest_file(store, p, robot_id="twin-1").test for p in recordings]
    service.set_baseline(store, "twin-1", ids[:2])
    a = service.assess_stored(store, ids[2])
    assert service.assessment(store, ids[2]).to_dict() == a.to_dict()  # stored as returned
    assert service.assessments(store, "twin-1")[-1].test == ids[2]
    assert set(a.relative) >= {"rel_rms_ratio:full", "rel_ratio_db_span:10-20"}
    assert all(len(v) == len(a.sensors) for v in a.relative.values())
    hist = service.indicator_history(store, "twin-1", "C", "rms_ratio:0-30")
    assert [h.test for h in hist] == ids
    assert all(h.z is not None and np.isfinite(h.z) for h in hist)
    assert [h.in_baseline for h in hist] == [True, True, False]
    # A baseline test's own z measures the baseline's scatter: bounded by (n − 1)/√n once
    # the spread is never below the sample σ (field defect: z of ±17 to ±25 for them).
    assert all(abs(h.z) <= 1 / np.sqrt(2) + 1e-9 for h in hist[:2])
    # The |z| trend is of the tests after the baseline: one is too few.
    assert service.indicator_trend(store, "twin-1", "C", "rms_ratio:0-30") is None


def test_a_baseline_keeps_its_tests_harmonics_and_older_rows_without_them_still_assess(
        store, recordings):
    """Revision 0007 keeps each test's harmonics and each baseline's mean and powers of them;
    rows stored before it (NULL) give none, and a baseline set then has none: the test is
    assessed as before, without the harmonics kind rule."""
    from sqlalchemy import update
    from sqlalchemy.orm import Session

    from jointscope.monitor.schema import SpectrumRow
    from jointscope.monitor.stack import baseline_of

    ids = [service.ingest_file(store, p, robot_id="twin-1").test for p in recordings]
    with store.read() as repo:
        sensors = sorted(repo.sensors_of(ids[0]))
        tests = [repo.test_arrays(i, sensors) for i in ids[:2]]
    service.set_baseline(store, "twin-1", ids[:2])
    with store.read() as repo:
        stored = repo.baseline("twin-1", service.test_summary(store, ids[0]).config_key)
        baseline = stored.baseline.select(sensors)
    expected = baseline_of(tests)
    np.testing.assert_array_equal(baseline.harmonic_f, expected.harmonic_f)
    np.testing.assert_array_equal(baseline.harmonic_mean, expected.harmonic_mean)
    np.testing.assert_array_equal(baseline.harmonic_power, expected.harmonic_power)
    with Session(store.engine) as s, s.begin():
        s.execute(update(SpectrumRow).values(harmonic_f=None, harmonics=None))
    with store.read() as repo:
        assert repo.test_arrays(ids[2], sensors).harmonics is None
    service.set_baseline(store, "twin-1", ids[:2])
    with store.read() as repo:
        old = repo.baseline("twin-1", service.test_summary(store, ids[0]).config_key)
        assert old.id != stored.id and old.baseline.harmonic_mean is None
    a = service.assess_stored(store, ids[2])
    assert a.visit.harmonic_kind is None and a.score > 0


def test_assessments_stored_by_an_earlier_version_still_read(store, recordings):
    """Session-1 assessments kept a smaller detail; they read, with the rest filled in."""
    import json

    from sqlalchemy import update
    from sqlalchemy.orm import Session

    from jointscope.monitor.schema import AssessmentRow

    ids = [service.ingest_file(store, p, robot_id="twin-1").test for p in recordings[:2]]
    service.set_baseline(store, "twin-1", ids)
    a = service.assess_stored(store, ids[1])
    old = {k: a.to_dict()[k] for k in ("sensors", "frf_score", "htf_score", "indicator_score",
                                       "worst_indicator", "jumps", "trend")}
    with Session(store.engine) as s, s.begin():
        s.execute(update(AssessmentRow).where(AssessmentRow.test_id == ids[1])
                  .values(detail=json.dumps(old)))
    again = service.assessment(store, ids[1])
    assert (again.level, again.score, again.sensors) == (a.level, a.score, a.sensors)
    assert again.joints == ("shoulder", "elbow") and again.sensor_links == a.sensor_links
    assert again.visit.tests == (ids[1],) and again.diagnosis is None
    from jointscope.report import html

    assert "<!DOCTYPE html>" in html.test_report(store, ids[1])


def test_a_robot_s_own_limits_are_used_and_checked(store, robot_spec, recordings):
    from jointscope.errors import ConfigError
    from jointscope.robot import RobotSpec

    strict = RobotSpec.from_dict({**robot_spec.to_dict(), "id": "strict",
                                  "limits": {"alert": 0.1, "alarm": 0.2, "emergency": 0.3}})
    service.add_robot(store, strict)
    assert service.robot(store, "strict").limits == {"alert": 0.1, "alarm": 0.2, "emergency": 0.3}
    ids = [service.ingest_file(store, p, robot_id="strict").test for p in recordings]
    service.set_baseline(store, "strict", ids[:2])
    a = service.assess_stored(store, ids[2])
    assert a.limits.alert == 0.1 and a.level == "E"  # any change is beyond these limits
    with pytest.raises(ConfigError, match=r"limits\.alrt"):
        RobotSpec.from_dict({**robot_spec.to_dict(), "id": "x", "limits": {"alrt": 2}})
    bad = RobotSpec.from_dict({**robot_spec.to_dict(), "id": "x",
                               "limits": {"alert": 8.0, "alarm": 6.0}})
    with pytest.raises(ConfigError, match="alert < alarm"):
        service.add_robot(store, bad)
    assert "x" not in service.robot_ids(store)


@pytest.mark.slow
def test_without_a_signature_library_the_common_factor_locates_the_joint(db_url, tmp_path):
    """A robot model the engine has no fault signatures for: each visit's joint comes from
    the test that changed every sensor's FRF alike (method.md §8)."""
    from datetime import UTC, datetime, timedelta

    from jointscope.report.html import test_report
    from jointscope.robot import RobotSpec
    from jointscope.sim.scenario import Scenario
    from tests.report.test_html import check_html

    spec = RobotSpec.from_dict({
        "id": "arm-7", "model": "custom-2link",
        "joints": [{"name": "shoulder"}, {"name": "elbow"}],
        "sensors": {"A": {"link": 1, "position": 0.1}, "B": {"link": 1, "position": 0.65},
                    "C": {"link": 2, "position": 0.05}, "D": {"link": 2, "position": 0.6}}})
    base = Scenario(seed=50).with_overrides({"nuisance.parameter_scatter": 0.01,
                                             "nuisance.amplitude_jitter": 0.01})
    start = datetime(2026, 3, 2, 8, tzinfo=UTC)
    with Store(db_url) as store:
        store.upgrade()
        service.add_robot(store, spec)

        def ingest(visit, excited, faults=None):
            when = start + timedelta(days=visit, hours=excited == "elbow")
            rec = base.with_overrides({"test.excited": excited, "seed": 50 + 2 * visit
                                       + (excited == "elbow"), "recorded_at": when.isoformat(),
                                       **(faults or {})}).simulate()
            path = tmp_path / f"{visit}_{excited}.h5"
            io.write(rec, path)
            return service.ingest_result(store, analyze(rec), path.read_bytes(),
                                         robot_id="arm-7", new_config=visit < 3).test

        for excited in ("shoulder", "elbow"):
            service.set_baseline(store, "arm-7", [ingest(v, excited) for v in range(3)])
        cases = {3: ({"faults.shoulder_friction": 2.0}, "shoulder"),
                 4: ({"faults.elbow_friction": 0.4}, "elbow"),
                 5: ({"robot.payload": 0.26}, None)}  # +30 %: no joint's drive
        for visit, (faults, joint) in cases.items():
            a = [service.assess_stored(store, ingest(visit, e, faults))
                 for e in ("shoulder", "elbow")][-1]
            assert a.diagnosis is None and set(a.common) == {"shoulder", "elbow"}
            assert a.location_method == "common factor"
            assert a.located_joint == joint, (visit, a.common)
            assert a.unrecognised_change is (joint is None)
            # No library: the kind comes from the harmonics of the joint's own test.
            assert a.fault_kind == (None if joint is None else "friction"), a.visit
            assert a.kind_method == (None if joint is None else "harmonics")
            again = service.assessment(store, a.test)  # stored and read back alike
            assert again.located_joint == joint and again.common == a.common
            assert again.visit.harmonic_kind == a.visit.harmonic_kind
            page = test_report(store, a.test)
            check_html(page)
            assert "sensors changed alike" in page
            assert ("a change in none of the drives" in page) is (joint is None)
            assert ("whose own test changed every sensor alike" in page) is (joint is not None)
            assert (f"friction at the {joint}, by the harmonics" in page) is (joint is not None)
        # A visit of one test (shoulder-excited) with an elbow fault: the shoulder is
        # cleared, the chain rule guesses, and the report asks for the elbow's own test.
        a = service.assess_stored(store, ingest(6, "shoulder", {"faults.elbow_friction": 0.4}))
        assert a.location_method == "chain" and set(a.common) == {"shoulder"}
        assert a.located_joint != "shoulder" and a.to_excite == ("elbow",)
        page = test_report(store, a.test)
        assert "excite the elbow at this visit too" in page
        assert a.fault_kind is None and "no kind is named: the harmonics rule needs" in page
        assert not service.assessment(store, a.test - 1).to_excite  # the payload visit had both
        status = {r.excited_joint: r.assessment for r in service.status(store, "arm-7")}
        assert status["elbow"].location_method == "common factor"
        assert status["elbow"].unrecognised_change is True  # its last visit: payload


def test_the_ingest_contract_names_what_is_missing(store, tmp_path):
    """A recording without its excited joint, posture or time is refused with the key and
    the option that supplies it; given as options, the test is stored with them."""
    from jointscope.sim.scenario import Scenario

    rec = Scenario(seed=4).simulate()  # no recorded_at in its metadata
    bare = Recording(rec.channels, rec.data, rec.sample_rate,
                     {k: v for k, v in rec.metadata.items()
                      if k not in ("excited_joint", "posture_deg")})
    path = tmp_path / "bare.h5"
    io.write(bare, path)
    before = count_tests(store)
    with pytest.raises(IngestError, match=r"'excited_joint'.*--excited-joint"):
        service.ingest_file(store, path, robot_id="twin-1")
    with pytest.raises(IngestError, match=r"'posture_deg'.*--posture"):
        service.ingest_file(store, path, robot_id="twin-1", excited_joint="shoulder")
    with pytest.raises(IngestError, match=r"'recorded_at'.*--recorded-at"):
        service.ingest_file(store, path, robot_id="twin-1", excited_joint="shoulder",
                            posture=0.0)
    with pytest.raises(IngestError, match="ISO 8601"):
        service.ingest_file(store, path, robot_id="twin-1", excited_joint="shoulder",
                            posture=0.0, recorded_at="yesterday")
    with pytest.raises(IngestError, match="--robot"):
        service.ingest_file(store, path, excited_joint="shoulder", posture=0.0,
                            recorded_at="2026-01-01T00:00:00")
    assert count_tests(store) == before
    out = service.ingest_file(store, path, robot_id="twin-1", excited_joint="shoulder",
                              posture=30.0, recorded_at="2026-01-01T06:00:00")
    t = service.test_summary(store, out.test)
    assert (t.excited_joint, t.posture) == ("shoulder", 30.0)
    assert t.recorded_at.isoformat() == "2026-01-01T06:00:00+00:00"  # naive means UTC
    assert t.metadata["recorded_at"] == "2026-01-01T06:00:00+00:00"


def test_a_channel_map_renames_recording_channels_to_the_spec_s_sensors(store, tmp_path):
    from jointscope.sim.scenario import Scenario

    rec = Scenario(seed=5, recorded_at="2026-01-01T00:00:00+00:00").simulate()
    renamed = Recording(tuple(c.__class__(**{**c.__dict__, "name": f"acc_{c.name}"})
                              if c.role == "response" else c for c in rec.channels),
                        rec.data, rec.sample_rate, rec.metadata)
    path = tmp_path / "renamed.h5"
    io.write(renamed, path)
    with pytest.raises(IngestError, match="--channel-map"):
        service.ingest_file(store, path, robot_id="twin-1")
    out = service.ingest_file(store, path, robot_id="twin-1",
                              sensor_map={f"acc_{n}": n for n in "ABCD"})
    assert service.spectra(store, out.test, "C").frf.size > 0
    with pytest.raises(IngestError, match="does not have"):
        service.ingest_file(store, path, robot_id="twin-1", sensor_map={"nope": "A"})


def test_a_later_test_is_never_paired_with_a_baseline_test(store, tmp_path):
    """Field defect: a worn elbow test was paired with a healthy baseline test ("visit:
    tests 18, 1"). Baseline tests recorded the same morning as today's test are not its
    visit partners; today's own partner is."""
    from datetime import UTC, datetime, timedelta

    from jointscope.sim.scenario import Scenario

    def ingest(i, excited, hours, new_config=True):
        when = datetime(2026, 4, 6, 6, tzinfo=UTC) + timedelta(hours=hours)
        rec = Scenario(seed=70 + i, recorded_at=when.isoformat()).with_overrides(
            {"test.excited": excited}).simulate()
        path = tmp_path / f"{i}.h5"
        io.write(rec, path)
        return service.ingest_file(store, path, robot_id="twin-1", new_config=new_config)

    shoulder = [ingest(i, "shoulder", 0).test for i in range(3)]
    elbow = [ingest(10 + i, "elbow", 0).test for i in range(3)]
    service.set_baseline(store, "twin-1", shoulder)
    service.set_baseline(store, "twin-1", elbow)
    later = ingest(20, "shoulder", 3, new_config=False).assessment
    assert later.visit.tests == (later.test,)  # not paired with a baseline elbow test
    partner = ingest(21, "elbow", 4, new_config=False).assessment
    assert partner.visit.tests == (partner.test, later.test)


def test_upgrading_recomputes_configuration_keys_so_baselines_still_match(db_url, robot_spec,
                                                                         recordings):
    """Before 0004 a key hashed the whole stored plan: a plan key added later (at its
    default) or 125 written for 125.0 orphaned every baseline. After the upgrade an old
    database's baseline matches the tests of today's plans."""
    import json

    from alembic import command
    from sqlalchemy import text
    from sqlalchemy.orm import Session

    with Store(db_url) as s:
        s.upgrade()
        service.add_robot(s, robot_spec)
        ids = [service.ingest_file(s, p, robot_id="twin-1").test for p in recordings[:2]]
        service.set_baseline(s, "twin-1", ids)
        # Make it look as 0003 left it: plans as an older version stored them, old keys.
        with Session(s.engine) as db, db.begin():
            for tid in ids:
                plan = json.loads(db.execute(text("select plan from tests where id = :i"),
                                             {"i": tid}).scalar())
                plan["sample_rate"] = 125
                plan["hilbert"].pop("min_line_coherence", None)
                db.execute(text("update tests set plan = :p, config_key = 'old' where id = :i"),
                           {"p": json.dumps(plan), "i": tid})
            db.execute(text("update baselines set config_key = 'old'"))
        # Back to just after 0004 (the later revisions' own downgrades), then marked as
        # 0003, so that the upgrade runs 0004 on this data and the later ones again.
        with s.engine.begin() as conn:
            command.downgrade(s._alembic(conn), "0004")
        with s.engine.begin() as conn:
            command.stamp(s._alembic(conn), "0003", purge=True)
        before = s.revision()
        s.upgrade()
        assert before == "0003" and s.revision() >= "0004"
        out = service.ingest_file(s, recordings[2], robot_id="twin-1")  # no --new-config
        assert out.assessment is not None
        assert set(out.assessment.visit.tests) == {out.test}
