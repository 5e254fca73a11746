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
from datetime import UTC, datetime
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
from jointscope.errors import StoreError
from jointscope.monitor.schema import (
    IndicatorRow,
    JointRow,
    RecordingRow,
    RobotRow,
    SensorRow,
    SpectrumRow,
    TestRow,
)
from jointscope.robot import RobotSpec

DEFAULT_URL = "sqlite:///jointscope.db"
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
        """Register a robot; StoreError if its id exists."""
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

    def ingest(self, robot_id: str, result: TestResult, recording_bytes: bytes) -> int:
        """Store an analysed test with its recording, in one transaction; returns its id.

        StoreError (and nothing written) for an unknown robot, sensors not in its spec, an
        excited joint it does not have, or a recording stored for it before.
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
        try:
            with Session(self.engine) as s, s.begin():
                sensors = {r.name: r.id for r in s.scalars(
                    select(SensorRow).where(SensorRow.robot_id == robot_id))}
                if s.get(RecordingRow, sha) is None:
                    s.add(RecordingRow(sha256=sha, size=len(recording_bytes),
                                       data=recording_bytes))
                test = TestRow(robot_id=robot_id, recorded_at=recorded_at, ingested_at=now,
                               excited_joint=excited, posture=posture,
                               config_key=config_key(excited, posture, plan),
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
        spec = self.robot(robot_id)
        spec.sensor(sensor)
        with Session(self.engine) as s:
            rows = s.execute(
                select(TestRow.id, IndicatorRow.value)
                .join(IndicatorRow, IndicatorRow.test_id == TestRow.id)
                .join(SensorRow, SensorRow.id == IndicatorRow.sensor_id)
                .where(TestRow.robot_id == robot_id, SensorRow.name == sensor,
                       IndicatorRow.name == indicator)
                .order_by(TestRow.recorded_at, TestRow.id)
            ).all()
        if not rows and self.tests(robot_id):
            raise StoreError(f"no indicator {indicator!r} stored; keys look like "
                             "'rms_ratio:0-30'")
        return [(r[0], r[1]) for r in rows]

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

    def recording_bytes(self, test_id: int) -> bytes:
        with Session(self.engine) as s:
            sha = s.scalar(select(TestRow.recording_sha256).where(TestRow.id == test_id))
            if sha is None:
                raise StoreError(f"no test {test_id}")
            return s.get(RecordingRow, sha).data


def ingest_file(store: Store, robot_id: str, path: str | Path, plan=None) -> int:
    """Read a recording file, analyse it with ``plan`` and store it; returns the test id."""
    from jointscope import io
    from jointscope.analysis import analyze

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise StoreError(f"cannot read {path}: {exc.strerror}") from None
    recording = io.read(path)
    return store.ingest(robot_id, analyze(recording, plan), data)
