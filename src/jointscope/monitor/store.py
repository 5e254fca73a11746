"""The maintenance database: robots, their tests, spectra and indicators.

An SQLite file by default (WAL journal, busy timeout, foreign keys on), PostgreSQL by URL
(``postgresql+psycopg://…``), from the argument, ``JOINTSCOPE_DB`` or ``sqlite:///jointscope.db``.
The schema is managed by Alembic (``Store.upgrade`` / ``jointscope db upgrade``). Every ingest
is one transaction: a test is stored with its recording, spectra and indicators, or not at
all, and a crash leaves every earlier test intact.
"""

from __future__ import annotations

import hashlib
import io as _io
import json
import os
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import create_engine, event, select
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError, OperationalError, SQLAlchemyError
from sqlalchemy.orm import Session

from jointscope.analysis import TestResult
from jointscope.errors import ConfigError, StoreError
from jointscope.monitor.assess import (
    LEVEL_TEXT,
    Assessment,
    Limits,
    level,
    locate,
    locate_common,
    trend,
)
from jointscope.monitor.baseline import (
    Baseline,
    build_baseline,
    common_change_against,
    relative_indicators,
    score_test,
)
from jointscope.monitor.schema import (
    AssessmentRow,
    BaselineRow,
    IndicatorRow,
    JointRow,
    RecordingRow,
    RobotRow,
    SensorRow,
    SpectrumRow,
    TestRow,
)
from jointscope.monitor.signatures import builtin_library, change_features
from jointscope.plan import TestPlan
from jointscope.robot import RobotSpec

DEFAULT_URL = "sqlite:///jointscope.db"
#: Tests of one robot recorded within this many hours of each other form one maintenance
#: visit (session): their scores and signatures are combined.
SESSION_HOURS = 12.0
MIGRATIONS = Path(__file__).parent / "migrations"


def database_url(url: str | None = None) -> str:
    """The URL to use: the argument, else ``JOINTSCOPE_DB``, else a local SQLite file."""
    return url or os.environ.get("JOINTSCOPE_DB") or DEFAULT_URL


def _sqlite_pragmas(dbapi_connection, _record) -> None:
    cur = dbapi_connection.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA busy_timeout=30000")
    cur.close()


def _npy(a: np.ndarray) -> bytes:
    buf = _io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def _from_npy(b: bytes) -> np.ndarray:
    return np.load(_io.BytesIO(b), allow_pickle=False)


def config_key(excited: str, posture: float, plan: dict) -> str:
    """Identity of a test configuration (excited joint, posture, plan): baselines compare
    only tests with the same key."""
    text = json.dumps({"excited": excited, "posture": round(float(posture), 6), "plan": plan},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


@dataclass(frozen=True)
class StoredTest:
    id: int
    robot_id: str
    recorded_at: datetime
    excited_joint: str
    posture: float
    config_key: str
    recording_sha256: str


class Store:
    """Access to one maintenance database.

    Parameters
    ----------
    url : str, optional
        SQLAlchemy URL; see :func:`database_url`.
    """

    def __init__(self, url: str | None = None) -> None:
        self.url = database_url(url)
        try:
            self.engine: Engine = create_engine(self.url, future=True)
        except (SQLAlchemyError, ImportError, ValueError) as exc:
            raise StoreError(f"cannot use database {self.url!r}: {exc}") from None
        if self.engine.dialect.name == "sqlite":
            event.listen(self.engine, "connect", _sqlite_pragmas)

    def close(self) -> None:
        """Close the pooled connections."""
        self.engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- schema ------------------------------------------------------------------------------

    def _alembic(self, connection) -> Config:
        cfg = Config()
        cfg.set_main_option("script_location", str(MIGRATIONS))
        cfg.attributes["connection"] = connection
        return cfg

    def upgrade(self) -> str:
        """Create or migrate the schema to the newest revision; returns it."""
        try:
            with self.engine.begin() as conn:
                command.upgrade(self._alembic(conn), "head")
        except OperationalError as exc:
            raise StoreError(f"cannot reach or write the database {self.url!r}: "
                             f"{exc.orig}") from None
        return self.revision() or ""

    def revision(self) -> str | None:
        """The schema revision of the database (None if it has none)."""
        try:
            with self.engine.connect() as conn:
                return MigrationContext.configure(conn).get_current_revision()
        except OperationalError as exc:
            raise StoreError(f"cannot reach the database {self.url!r}: {exc.orig}") from None

    def check_schema(self) -> None:
        head = ScriptDirectory.from_config(self._alembic(None)).get_current_head()
        current = self.revision()
        if current != head:
            raise StoreError(f"the database {self.url} is at schema revision {current or 'none'}, "
                             f"this jointscope needs {head}: run 'jointscope db upgrade'")

    # -- robots ------------------------------------------------------------------------------

    def add_robot(self, spec: RobotSpec) -> None:
        """Register a robot; StoreError if its id exists, ConfigError for bad limits."""
        robot_limits(spec)  # limits that contradict each other fail here, not at assess
        self.check_schema()
        with Session(self.engine) as s, s.begin():
            if s.get(RobotRow, spec.id) is not None:
                raise StoreError(f"robot {spec.id!r} is already registered")
            s.add(RobotRow(id=spec.id, model=spec.model, spec=json.dumps(spec.to_dict()),
                           created_at=datetime.now(UTC)))
            s.flush()
            for i, j in enumerate(spec.joints):
                s.add(JointRow(robot_id=spec.id, name=j.name, chain_index=i))
            for sensor in spec.sensors:
                s.add(SensorRow(robot_id=spec.id, name=sensor.name, link=sensor.link,
                                position=sensor.position))

    def robot(self, robot_id: str) -> RobotSpec:
        self.check_schema()
        with Session(self.engine) as s:
            row = s.get(RobotRow, robot_id)
            if row is None:
                known = ", ".join(self.robot_ids()) or "none yet"
                raise StoreError(f"unknown robot {robot_id!r} (registered: {known}); add it "
                                 "with 'jointscope robot add SPEC.toml'")
            return RobotSpec.from_dict(json.loads(row.spec))

    def robot_ids(self) -> list[str]:
        with Session(self.engine) as s:
            return list(s.scalars(select(RobotRow.id).order_by(RobotRow.id)))

    # -- tests -------------------------------------------------------------------------------

    def ingest(self, robot_id: str, result: TestResult, recording_bytes: bytes,
               *, new_config: bool = False) -> int:
        """Store an analysed test with its recording, in one transaction; returns its id.

        StoreError (and nothing written) for an unknown robot, sensors not in its spec, an
        excited joint it does not have, a recording stored for it before, or — once the
        robot has a baseline — a test configuration (excited joint, posture, plan) that no
        baseline of the robot has, unless ``new_config`` (the healthy tests of a new
        configuration, to build its baseline from).
        """
        spec = self.robot(robot_id)
        unknown = [name for name in result.channels if name not in spec.sensor_names]
        if unknown:
            raise StoreError(f"sensors {', '.join(unknown)} are not in robot {robot_id!r}'s "
                             f"spec (sensors: {', '.join(spec.sensor_names)})")
        meta = dict(result.metadata)
        excited = str(meta.get("excited_joint", spec.joint_names[0]))
        if excited not in spec.joint_names:
            raise StoreError(f"excited joint {excited!r} is not a joint of robot {robot_id!r}")
        posture = float(meta.get("posture_deg", 0.0))
        plan = result.plan.to_dict()
        sha = hashlib.sha256(recording_bytes).hexdigest()
        recorded = meta.get("recorded_at")
        now = datetime.now(UTC)
        recorded_at = datetime.fromisoformat(recorded) if isinstance(recorded, str) else now
        if recorded_at.tzinfo is None:
            recorded_at = recorded_at.replace(tzinfo=UTC)
        key = config_key(excited, posture, plan)
        if not new_config:
            with Session(self.engine) as s:
                keys = set(s.scalars(select(BaselineRow.config_key).where(
                    BaselineRow.robot_id == robot_id)))
            if keys and key not in keys:
                raise StoreError(
                    f"the test configuration of this recording ({excited} excited, posture "
                    f"{posture:g}°, its plan) differs from every baseline of robot "
                    f"{robot_id!r}; ingest its healthy tests with --new-config and set a "
                    "baseline for it first")
        try:
            with Session(self.engine) as s, s.begin():
                sensors = {r.name: r.id for r in s.scalars(
                    select(SensorRow).where(SensorRow.robot_id == robot_id))}
                if s.get(RecordingRow, sha) is None:
                    s.add(RecordingRow(sha256=sha, size=len(recording_bytes),
                                       data=recording_bytes))
                test = TestRow(robot_id=robot_id, recorded_at=recorded_at, ingested_at=now,
                               excited_joint=excited, posture=posture,
                               config_key=key,
                               plan=json.dumps(plan), recording_sha256=sha,
                               meta=json.dumps(meta), warnings=json.dumps(list(result.warnings)))
                s.add(test)
                s.flush()
                for name, ch in result.channels.items():
                    sid = sensors[name]
                    s.add(SpectrumRow(test_id=test.id, sensor_id=sid, form=ch.frf.form,
                                      f=_npy(ch.frf.f), frf=_npy(ch.frf.values),
                                      htf=_npy(ch.htf), coherence=_npy(ch.frf.coherence)))
                    for key, value in ch.indicators.items():
                        s.add(IndicatorRow(test_id=test.id, sensor_id=sid, name=key,
                                           value=float(value) if np.isfinite(value) else None))
                return test.id
        except IntegrityError:
            with Session(self.engine) as s:
                existing = s.scalar(select(TestRow.id).where(
                    TestRow.robot_id == robot_id, TestRow.recording_sha256 == sha))
            if existing is not None:
                raise StoreError(f"this recording is already stored as test {existing} of "
                                 f"robot {robot_id!r}") from None
            raise

    def tests(self, robot_id: str, config: str | None = None) -> list[StoredTest]:
        """The robot's tests in recording order (optionally of one configuration)."""
        self.robot(robot_id)
        q = select(TestRow).where(TestRow.robot_id == robot_id)
        if config is not None:
            q = q.where(TestRow.config_key == config)
        with Session(self.engine) as s:
            return [StoredTest(r.id, r.robot_id, r.recorded_at, r.excited_joint, r.posture,
                               r.config_key, r.recording_sha256)
                    for r in s.scalars(q.order_by(TestRow.recorded_at, TestRow.id))]

    def history(self, robot_id: str, sensor: str, indicator: str) -> list[tuple[int, float | None]]:
        """(test id, value) of one indicator at one sensor, in recording order."""
        return [(r["test"], r["value"]) for r in self.indicator_history(robot_id, sensor,
                                                                         indicator)]

    def indicator_history(self, robot_id: str, sensor: str, indicator: str) -> list[dict]:
        """One indicator at one sensor over the robot's tests, in recording order: per test
        its id, time, excited joint, value and — where its configuration has a baseline —
        the robust z-score (value − baseline median) / baseline σ."""
        spec = self.robot(robot_id)
        spec.sensor(sensor)
        with Session(self.engine) as s:
            rows = s.execute(
                select(TestRow.id, TestRow.recorded_at, TestRow.excited_joint,
                       TestRow.config_key, IndicatorRow.value)
                .join(IndicatorRow, IndicatorRow.test_id == TestRow.id)
                .join(SensorRow, SensorRow.id == IndicatorRow.sensor_id)
                .where(TestRow.robot_id == robot_id, SensorRow.name == sensor,
                       IndicatorRow.name == indicator)
                .order_by(TestRow.recorded_at, TestRow.id)
            ).all()
            if not rows and self.tests(robot_id):
                raise StoreError(f"no indicator {indicator!r} stored; keys look like "
                                 "'rms_ratio:0-30'")
            reference: dict[str, tuple[float, float] | None] = {}
            for key in {r[3] for r in rows}:
                found = self._baseline(s, robot_id, key)
                reference[key] = None
                if found is not None:
                    b = found[1]
                    if sensor in b.sensors and indicator in b.indicator_names:
                        i, k = b.sensors.index(sensor), b.indicator_names.index(indicator)
                        reference[key] = (float(b.centre[i, k]), float(b.spread[i, k]))
        out = []
        for test_id, when, excited, key, value in rows:
            ref = reference[key]
            z = None
            if ref is not None and value is not None and np.isfinite(ref[1]) and ref[1] > 0:
                z = (value - ref[0]) / ref[1]
            out.append({"test": test_id, "recorded_at": _aware(when).isoformat(),
                        "excited_joint": excited, "config": key, "value": value, "z": z})
        return out

    def indicator_trend(self, robot_id: str, sensor: str, indicator: str,
                        limits: Limits | None = None) -> dict | None:
        """Theil–Sen trend of an indicator's z-score over the recent tests of the latest
        test's configuration, with the projected days until |z| reaches the alert and the
        alarm limits (None with fewer than three scored tests)."""
        limits = limits or Limits()
        history = [h for h in self.indicator_history(robot_id, sensor, indicator)
                   if h["z"] is not None]
        if not history:
            return None
        key = history[-1]["config"]
        mine = [h for h in history if h["config"] == key]
        t0 = datetime.fromisoformat(mine[-1]["recorded_at"])
        days = [(datetime.fromisoformat(h["recorded_at"]) - t0).total_seconds() / 86400
                for h in mine]
        # Friction can push an indicator either way: trend the distance from the centre.
        tr = trend(days, [abs(h["z"]) for h in mine], limits)
        if tr is None:
            return None
        return {"config": key, "tests": len(mine), "slope_per_day": tr.slope,
                "to_alert_days": _finite(tr.to_alert), "to_alarm_days": _finite(tr.to_alarm),
                "to_alarm_range_days": [_finite(v) for v in tr.to_alarm_range]}

    def spectra(self, test_id: int, sensor: str) -> dict[str, np.ndarray]:
        """f, frf, htf, coherence of one sensor in one test, exactly as stored."""
        with Session(self.engine) as s:
            row = s.execute(
                select(SpectrumRow).join(SensorRow, SensorRow.id == SpectrumRow.sensor_id)
                .where(SpectrumRow.test_id == test_id, SensorRow.name == sensor)
            ).scalar_one_or_none()
            if row is None:
                raise StoreError(f"no spectra of sensor {sensor!r} in test {test_id}")
            return {"f": _from_npy(row.f), "frf": _from_npy(row.frf),
                    "htf": _from_npy(row.htf), "coherence": _from_npy(row.coherence),
                    "form": row.form}

    # -- baselines and assessments -------------------------------------------------------

    def _test_arrays(self, s: Session, test_id: int, sensors: list[str]):
        rows = {r.name: r for r in s.scalars(select(SensorRow).join(
            SpectrumRow, SpectrumRow.sensor_id == SensorRow.id).where(
            SpectrumRow.test_id == test_id))}
        missing = [n for n in sensors if n not in rows]
        if missing:
            raise StoreError(f"test {test_id} has no data for sensors {', '.join(missing)}")
        spectra = {sp.sensor_id: sp for sp in s.scalars(
            select(SpectrumRow).where(SpectrumRow.test_id == test_id))}
        values: dict[tuple[int, str], float | None] = {
            (r.sensor_id, r.name): r.value for r in s.scalars(
                select(IndicatorRow).where(IndicatorRow.test_id == test_id))}
        names = sorted({k[1] for k in values})
        ind = np.array([[np.nan if values.get((rows[n].id, k)) is None
                         else values[(rows[n].id, k)] for k in names] for n in sensors])
        frf = np.stack([_from_npy(spectra[rows[n].id].frf) for n in sensors])
        htf = np.stack([_from_npy(spectra[rows[n].id].htf) for n in sensors])
        coh = np.stack([_from_npy(spectra[rows[n].id].coherence) for n in sensors])
        return names, ind, frf, htf, coh

    def _sensor_order(self, spec: RobotSpec, s: Session, test_id: int) -> list[str]:
        present = set(s.scalars(select(SensorRow.name).join(
            SpectrumRow, SpectrumRow.sensor_id == SensorRow.id).where(
            SpectrumRow.test_id == test_id)))
        return [x.name for x in spec.sensors_in_chain_order() if x.name in present]

    def set_baseline(self, robot_id: str, test_ids: list[int] | None = None,
                     last: int = 5) -> int:
        """Make a baseline from healthy tests: the given ones, or the last ``last`` tests of
        the robot's most recent configuration. Returns its id."""
        self.robot(robot_id)
        tests = self.tests(robot_id)
        if not tests:
            raise StoreError(f"robot {robot_id!r} has no tests to make a baseline from")
        by_id = {t.id: t for t in tests}
        if test_ids:
            unknown = [i for i in test_ids if i not in by_id]
            if unknown:
                raise StoreError(f"tests {unknown} are not tests of robot {robot_id!r}")
            chosen = [by_id[i] for i in test_ids]
            if len({t.config_key for t in chosen}) > 1:
                raise StoreError("a baseline's tests must share one test configuration "
                                 "(excited joint, posture, plan)")
        else:
            key = tests[-1].config_key
            chosen = [t for t in tests if t.config_key == key][-last:]
        if len(chosen) < 2:
            raise StoreError("a baseline needs at least two tests of one configuration")
        spec = self.robot(robot_id)
        with Session(self.engine) as s, s.begin():
            sensors = self._sensor_order(spec, s, chosen[0].id)
            packs = [self._test_arrays(s, t.id, sensors) for t in chosen]
            names = packs[0][0]
            base = build_baseline(sensors, names, *(np.stack([p[i] for p in packs])
                                                    for i in range(1, 5)))
            row = BaselineRow(robot_id=robot_id, config_key=chosen[0].config_key,
                              created_at=datetime.now(UTC),
                              test_ids=json.dumps([t.id for t in chosen]),
                              data=_baseline_bytes(base))
            s.add(row)
            s.flush()
            return row.id

    def _baseline(self, s: Session, robot_id: str, key: str) -> tuple[int, Baseline] | None:
        row = s.scalars(select(BaselineRow).where(
            BaselineRow.robot_id == robot_id, BaselineRow.config_key == key)
            .order_by(BaselineRow.id.desc())).first()
        return None if row is None else (row.id, _baseline_from(row.data))

    def assess(self, test_id: int, limits: Limits | None = None) -> Assessment | None:
        """Score a stored test against its configuration's baseline, store and return the
        assessment (None if the configuration has no baseline yet). ``limits`` default to
        the robot's own (its spec's ``[limits]``), else the engine's."""
        with Session(self.engine) as s, s.begin():
            test = s.get(TestRow, test_id)
            if test is None:
                raise StoreError(f"no test {test_id}")
            spec = RobotSpec.from_dict(json.loads(s.get(RobotRow, test.robot_id).spec))
            limits = limits or robot_limits(spec)
            found = self._baseline(s, test.robot_id, test.config_key)
            if found is None:
                return None
            baseline_id, base = found
            _, ind, frf, htf, coh = self._test_arrays(s, test_id, list(base.sensors))
            sc = score_test(base, ind, frf, htf, coh)
            worst = int(np.nanargmax(np.where(np.isfinite(sc.frf), sc.frf, -np.inf)))
            score = sc.overall
            links = [spec.sensor(n).link for n in base.sensors]
            where = locate(spec.joint_names, links, sc.htf, limits)
            f = self._test_f(s, test_id)
            session = self._session(s, test, f, base, frf, coh, score, spec)
            bands = TestPlan.from_dict(json.loads(test.plan)).resolved_bands(float(f[-1]))
            relative = {k: [_finite(v) for v in values] for k, values in
                        relative_indicators(f, frf, htf, base, bands).items()}
            # Trend over this configuration's assessed tests, in days.
            history = s.execute(
                select(TestRow.recorded_at, AssessmentRow.score)
                .join(AssessmentRow, AssessmentRow.test_id == TestRow.id)
                .where(TestRow.robot_id == test.robot_id,
                       TestRow.config_key == test.config_key, TestRow.id != test_id,
                       TestRow.recorded_at <= test.recorded_at)
                .order_by(TestRow.recorded_at)).all()
            t0 = test.recorded_at
            days = [(_aware(r[0]) - _aware(t0)).total_seconds() / 86400 for r in history] + [0.0]
            tr = trend(days, [r[1] for r in history] + [score], limits)
            interval = float(np.median(np.diff(days))) if len(days) > 1 else 1.0
            lvl = level(score, limits, tr, test_interval=max(interval, 1e-9))
            located, confidence = self._locate(session, where, spec, limits, len(links))
            result = Assessment(
                test=test_id, robot=test.robot_id, excited_joint=test.excited_joint,
                recorded_at=_aware(test.recorded_at).isoformat(), level=lvl, score=score,
                located_joint=located, confidence=confidence,
                worst_sensor=base.sensors[worst],
                to_alarm_days=None if tr is None else _finite(tr.to_alarm),
                joints=tuple(spec.joint_names), sensors=tuple(base.sensors),
                sensor_links=tuple(links),
                sensor_positions=tuple(spec.sensor(n).position for n in base.sensors),
                frf_score=tuple(float(v) for v in sc.frf),
                htf_score=tuple(float(v) for v in sc.htf),
                indicator_score=tuple(float(v) for v in sc.indicators),
                worst_indicator=tuple(sc.worst_indicator), jumps=where.jumps,
                trend=None if tr is None else {
                    "slope_per_day": tr.slope, "to_alert_days": _finite(tr.to_alert),
                    "to_alarm_days": _finite(tr.to_alarm),
                    "to_alarm_range_days": [_finite(v) for v in tr.to_alarm_range]},
                limits=limits, warnings=tuple(json.loads(test.warnings)), session=session,
                relative=relative)
            old = s.scalars(select(AssessmentRow).where(AssessmentRow.test_id == test_id)).first()
            if old is not None:
                s.delete(old)
                s.flush()
            s.add(AssessmentRow(test_id=test_id, baseline_id=baseline_id, level=lvl,
                                score=score, located_joint=located,
                                confidence=confidence, worst_sensor=base.sensors[worst],
                                to_alarm_days=result.to_alarm_days,
                                detail=json.dumps(result.to_dict())))
            return result

    @staticmethod
    def _locate(session: dict, where, spec: RobotSpec, limits: Limits,
                n_sensors: int) -> tuple[str | None, float]:
        """The located joint and its confidence; records in ``session`` how it was found."""
        diagnosis = session.get("diagnosis")
        if diagnosis is not None:  # the signature library of this robot model decides
            # An unrecognised pattern is a change that looks like none of the joint
            # faults (payload, tooling, structure): it alerts, but names no joint.
            session["located_by"] = "signature"
            located = (diagnosis["joint"] if session["score"] >= limits.alert
                       and diagnosis["recognised"] else None)
            return located, diagnosis["confidence"]
        common = locate_common(spec.joint_names, session["common_change"], limits, n_sensors)
        if common.joint is not None or common.ruled_out:
            session["located_by"] = "common factor"
            session["ruled_out"] = common.ruled_out
            return common.joint, common.confidence
        # The visit's tests cannot decide: the chain rule on the H/G scores, unless it names
        # a joint whose own test cleared it.
        session["located_by"] = "chain"
        if where.joint in common.excluded:
            return None, 0.0
        return where.joint, where.confidence

    def _session(self, s: Session, test: TestRow, f: np.ndarray, base: Baseline,
                 frf: np.ndarray, coh: np.ndarray, score: float, spec: RobotSpec) -> dict:
        """The maintenance visit this test belongs to: the robot's tests of other
        configurations recorded within SESSION_HOURS of it. Returns its tests, its score (the
        largest of its tests') and, if the robot model has a signature library, the
        diagnosis from every test of the visit combined."""
        window = timedelta(hours=SESSION_HOURS)
        t0 = _aware(test.recorded_at)
        others = [t for t in s.scalars(select(TestRow).where(
            TestRow.robot_id == test.robot_id, TestRow.config_key != test.config_key))
            if abs(_aware(t.recorded_at) - t0) <= window]
        library = builtin_library(spec.model) if spec.model else None
        usable = library is not None and tuple(base.sensors) == library.sensors
        features = {test.excited_joint: change_features(f, frf, coh, base, library.edges)
                    } if usable else {}
        tests, scores = [test.id], [score]
        common = {test.excited_joint: {"ratio": _finite(common_change_against(base, f, frf, coh)),
                                       "score": _finite(score)}}
        for other in others:
            found = self._baseline(s, other.robot_id, other.config_key)
            if found is None or other.excited_joint in common:
                continue
            o_base = found[1]
            _, o_ind, o_frf, o_htf, o_coh = self._test_arrays(s, other.id, list(o_base.sensors))
            o_f = self._test_f(s, other.id)
            tests.append(other.id)
            scores.append(score_test(o_base, o_ind, o_frf, o_htf, o_coh).overall)
            common[other.excited_joint] = {
                "ratio": _finite(common_change_against(o_base, o_f, o_frf, o_coh)),
                "score": _finite(scores[-1])}
            if usable and tuple(o_base.sensors) == library.sensors:
                features[other.excited_joint] = change_features(
                    o_f, o_frf, o_coh, o_base, library.edges)
        out: dict = {"tests": tests, "score": float(np.nanmax(scores)), "common_change": common}
        if usable and any(e in features for e in library.excitations):
            d = library.classify(features)
            out["diagnosis"] = {
                "method": "signature", "library": library.model, "fault": d.fault,
                "joint": d.joint, "kind": d.kind, "similarity": d.similarity,
                "recognised": d.recognised,
                "confidence": float(d.margin / max(1 - (d.similarity - d.margin), 1e-9)),
                "similarities": d.similarities,
                "excitations": [e for e in library.excitations if e in features]}
        return out

    def _test_f(self, s: Session, test_id: int) -> np.ndarray:
        row = s.scalars(select(SpectrumRow.f).where(SpectrumRow.test_id == test_id)).first()
        return _from_npy(row)

    def assessment(self, test_id: int) -> Assessment | None:
        """The stored assessment of a test (None if it has none)."""
        with Session(self.engine) as s:
            test = s.get(TestRow, test_id)
            if test is None:
                raise StoreError(f"no test {test_id}")
            row = s.scalars(select(AssessmentRow).where(
                AssessmentRow.test_id == test_id)).first()
            return None if row is None else self._assessment_of(s, test, row)

    def assessments(self, robot_id: str, config: str | None = None) -> list[Assessment]:
        """The robot's assessed tests in recording order (optionally of one configuration)."""
        self.robot(robot_id)
        q = (select(TestRow, AssessmentRow).join(AssessmentRow,
                                                 AssessmentRow.test_id == TestRow.id)
             .where(TestRow.robot_id == robot_id))
        if config is not None:
            q = q.where(TestRow.config_key == config)
        with Session(self.engine) as s:
            return [self._assessment_of(s, t, a)
                    for t, a in s.execute(q.order_by(TestRow.recorded_at, TestRow.id))]

    def _assessment_of(self, s: Session, test: TestRow, row: AssessmentRow) -> Assessment:
        """An Assessment from its row. Assessments stored by earlier versions hold fewer
        details; what they lack is taken from the row, the test and the robot's spec."""
        detail = json.loads(row.detail) if row.detail else {}
        if "joints" not in detail or "sensor_links" not in detail:
            spec = RobotSpec.from_dict(json.loads(s.get(RobotRow, test.robot_id).spec))
            sensors = detail.get("sensors") or [x.name for x in spec.sensors_in_chain_order()]
            n = len(sensors)
            detail = {"sensors": sensors, "joints": spec.joint_names,
                      "sensor_links": [spec.sensor(x).link for x in sensors],
                      "sensor_positions": [spec.sensor(x).position for x in sensors],
                      "frf_score": [None] * n, "htf_score": [None] * n,
                      "indicator_score": [None] * n, "worst_indicator": [""] * n,
                      "jumps": {}, **detail}
        detail = {"test": test.id, "robot": test.robot_id,
                  "excited_joint": test.excited_joint,
                  "recorded_at": _aware(test.recorded_at).isoformat(), "level": row.level,
                  "score": row.score, "located_joint": row.located_joint,
                  "confidence": row.confidence, "worst_sensor": row.worst_sensor,
                  "to_alarm_days": row.to_alarm_days, **detail}
        return Assessment.from_dict(detail)

    def test_info(self, test_id: int) -> dict:
        """A stored test's record: robot, time, configuration, plan, metadata, warnings."""
        with Session(self.engine) as s:
            t = s.get(TestRow, test_id)
            if t is None:
                raise StoreError(f"no test {test_id}")
            return {"test": t.id, "robot": t.robot_id,
                    "recorded_at": _aware(t.recorded_at).isoformat(),
                    "excited_joint": t.excited_joint, "posture": t.posture,
                    "config_key": t.config_key, "plan": json.loads(t.plan),
                    "metadata": json.loads(t.meta), "warnings": json.loads(t.warnings),
                    "recording_sha256": t.recording_sha256}

    def indicators(self, test_id: int) -> dict[str, dict[str, float | None]]:
        """Per sensor, the stored indicators of a test."""
        with Session(self.engine) as s:
            if s.get(TestRow, test_id) is None:
                raise StoreError(f"no test {test_id}")
            rows = s.execute(select(SensorRow.name, IndicatorRow.name, IndicatorRow.value)
                             .join(SensorRow, SensorRow.id == IndicatorRow.sensor_id)
                             .where(IndicatorRow.test_id == test_id)).all()
        out: dict[str, dict[str, float | None]] = {}
        for sensor, name, value in rows:
            out.setdefault(sensor, {})[name] = value
        return out

    def baseline_tests(self, test_id: int) -> list[int]:
        """Ids of the healthy tests behind the baseline a test is (or would be) scored
        against; empty if its configuration has none."""
        with Session(self.engine) as s:
            t = s.get(TestRow, test_id)
            if t is None:
                raise StoreError(f"no test {test_id}")
            row = s.scalars(select(BaselineRow).where(
                BaselineRow.robot_id == t.robot_id, BaselineRow.config_key == t.config_key)
                .order_by(BaselineRow.id.desc())).first()
            return [] if row is None else list(json.loads(row.test_ids))

    def status(self, robot_id: str | None = None) -> list[dict]:
        """Per robot and test configuration, the latest assessment."""
        ids = [robot_id] if robot_id else self.robot_ids()
        if robot_id:
            self.robot(robot_id)
        out = []
        with Session(self.engine) as s:
            for rid in ids:
                keys = list(s.scalars(select(TestRow.config_key).where(
                    TestRow.robot_id == rid).distinct()))
                for key in keys:
                    row = s.execute(
                        select(TestRow, AssessmentRow)
                        .join(AssessmentRow, AssessmentRow.test_id == TestRow.id)
                        .where(TestRow.robot_id == rid, TestRow.config_key == key)
                        .order_by(TestRow.recorded_at.desc(), TestRow.id.desc())).first()
                    if row is None:
                        out.append({"robot": rid, "config": key, "level": None})
                        continue
                    t, a = row
                    full = self._assessment_of(s, t, a)
                    worst_indicator = (full.worst_indicator[full.sensors.index(a.worst_sensor)]
                                       if a.worst_sensor in full.sensors else None)
                    out.append({"robot": rid, "config": key, "excited_joint": t.excited_joint,
                                "test": t.id, "recorded_at": _aware(t.recorded_at).isoformat(),
                                "level": a.level, "meaning": LEVEL_TEXT[a.level],
                                "score": a.score, "located_joint": a.located_joint,
                                "confidence": a.confidence, "worst_sensor": a.worst_sensor,
                                "worst_indicator": worst_indicator or None,
                                "fault_kind": full.fault_kind,
                                "unrecognised_change": full.unrecognised_change,
                                "located_by": full.location_method,
                                "to_alarm_days": a.to_alarm_days})
        return out

    def recording_bytes(self, test_id: int) -> bytes:
        with Session(self.engine) as s:
            sha = s.scalar(select(TestRow.recording_sha256).where(TestRow.id == test_id))
            if sha is None:
                raise StoreError(f"no test {test_id}")
            return s.get(RecordingRow, sha).data


def robot_limits(spec: RobotSpec) -> Limits:
    """The condition limits of a robot: the engine's defaults with its spec's overrides."""
    try:
        return Limits(**spec.limits)
    except ConfigError as exc:
        raise ConfigError(f"robot {spec.id!r} [limits]: {exc}") from None


def _aware(t: datetime) -> datetime:
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def _baseline_bytes(b: Baseline) -> bytes:
    buf = _io.BytesIO()
    np.savez(buf, sensors=np.array(b.sensors), names=np.array(b.indicator_names),
             centre=b.centre, spread=b.spread, log_mag_mean=b.log_mag_mean,
             log_mag_std=b.log_mag_std, log_ratio_mean=b.log_ratio_mean,
             log_ratio_std=b.log_ratio_std, weight=b.weight, n_tests=np.array(b.n_tests))
    return buf.getvalue()


def _baseline_from(data: bytes) -> Baseline:
    z = np.load(_io.BytesIO(data), allow_pickle=False)
    return Baseline(sensors=tuple(str(x) for x in z["sensors"]),
                    indicator_names=tuple(str(x) for x in z["names"]),
                    centre=z["centre"], spread=z["spread"], log_mag_mean=z["log_mag_mean"],
                    log_mag_std=z["log_mag_std"], log_ratio_mean=z["log_ratio_mean"],
                    log_ratio_std=z["log_ratio_std"], weight=z["weight"],
                    n_tests=int(z["n_tests"]))


def ingest_file(store: Store, robot_id: str, path: str | Path, plan=None,
                new_config: bool = False) -> int:
    """Read a recording file, analyse it with ``plan`` and store it; returns the test id."""
    from jointscope import io
    from jointscope.analysis import analyze

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise StoreError(f"cannot read {path}: {exc.strerror}") from None
    recording = io.read(path)
    return store.ingest(robot_id, analyze(recording, plan), data, new_config=new_config)
