"""The maintenance database: a repository of robots, tests, spectra, baselines, assessments.

An SQLite file by default (WAL journal, busy timeout, foreign keys on), PostgreSQL by URL
(``postgresql+psycopg://…``), from the argument, ``JOINTSCOPE_DB`` or ``sqlite:///jointscope.db``.
The schema is managed by Alembic (``Store.upgrade`` / ``jointscope db upgrade``), which is
also the only operation that creates an SQLite file (mode 0600: it holds every recording).

A database that cannot be used — missing, not a database, unreachable, refusing the login,
full, locked past the busy timeout — raises :class:`~jointscope.errors.StoreError` with a
message that says what to do and names the database by :func:`masked_url`, never with its
password.

The store decides nothing: it creates, reads and updates rows and returns frozen dataclasses
(:mod:`jointscope.monitor.results`, :class:`~jointscope.monitor.stack.TestArrays`,
:class:`~jointscope.monitor.baseline.Baseline`). The maintenance logic lives in
:mod:`jointscope.monitor.engine`; :mod:`jointscope.monitor.service` joins the two, one
transaction per operation: ``with store.unit() as repo:`` opens a :class:`Repository` whose
writes commit together at the end of the block, or not at all.
"""

from __future__ import annotations

import functools
import hashlib
import io as _io
import json
import math
import os
import re
import sqlite3
import threading
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from alembic.util import CommandError
from sqlalchemy import create_engine, delete, event, func, insert, select
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import ArgumentError, IntegrityError, SQLAlchemyError
from sqlalchemy.orm import Session, defer

from jointscope.errors import StoreError
from jointscope.monitor.baseline import Baseline
from jointscope.monitor.engine import ScorePoint, aware
from jointscope.monitor.quantify import FaultSize
from jointscope.monitor.results import Assessment, TestSummary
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
from jointscope.monitor.stack import SensorData, SensorSpectra, TestArrays
from jointscope.robot import RobotSpec

DEFAULT_URL = "sqlite:///jointscope.db"
MIGRATIONS = Path(__file__).parent / "migrations"
#: How long an SQLite write waits for another process's transaction [s] before it fails.
BUSY_TIMEOUT = 30.0
#: How long a connection to a database server may take [s] (libpq waits forever by default).
CONNECT_TIMEOUT = 10
#: Mode of a new SQLite file: owner only, as it holds every recording (the umask may
#: narrow it further, never widen it).
SQLITE_FILE_MODE = 0o600


def database_url(url: str | None = None) -> str:
    """The URL to use: the argument, else ``JOINTSCOPE_DB``, else a local SQLite file."""
    return url or os.environ.get("JOINTSCOPE_DB") or DEFAULT_URL


def masked_url(url: str) -> str:
    """A database URL as it may be shown: the password replaced by ``***``.

    Every message, log line and JSON document that names a database uses this form.

    Parameters
    ----------
    url : str
        An SQLAlchemy URL, possibly with a password (``postgresql+psycopg://u:pw@host/db``).

    Returns
    -------
    str
        The URL without its password; a string SQLAlchemy cannot parse (a typo) still loses
        whatever stands between ``user:`` and ``@``.
    """
    try:
        return make_url(url).render_as_string(hide_password=True)
    except (ArgumentError, ValueError, TypeError):
        text = str(url)
        if re.search(r"://[^/@:]*:[^/@]*@", text):
            return re.sub(r"(://[^/@:]*:)[^/@]*@", r"\1***@", text)
        return re.sub(r"([^:/@\s]+:)[^@\s]*@", r"\1***@", text)


def _sqlite_pragmas(dbapi_connection, busy_timeout_ms: int) -> None:
    cur = dbapi_connection.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute(f"PRAGMA busy_timeout={int(busy_timeout_ms)}")
    cur.close()


def _npy(a: np.ndarray) -> bytes:
    buf = _io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def _from_npy(b: bytes) -> np.ndarray:
    return np.load(_io.BytesIO(b), allow_pickle=False)


#: Stored precision of the spectra: single precision (complex64, float32). An FRF estimated
#: from a noisy recording is uncertain to 1e-3 and worse (the random error of H1,
#: sqrt(1 - g2) / (|g| sqrt(2 n)), is 5e-3 at coherence g2 = 0.999 with n = 20 blocks); single
#: precision rounds it to 6e-8, halves the database per test, and leaves every
#: score within 1e-5 relative of double precision (tests/monitor/test_engine_regression.py).
#: The frequency axis stays double: it must equal the baseline's exactly.
SPECTRUM_DTYPES = {"frf": np.complex64, "htf": np.complex64, "coherence": np.float32}


def _spectrum_npy(a: np.ndarray, part: str) -> bytes:
    return _npy(np.asarray(a).astype(SPECTRUM_DTYPES[part]))


def _spectrum_from_npy(b: bytes) -> np.ndarray:
    """A stored spectrum in double precision, whatever it was stored in (rows written before
    2026-12-15 are double)."""
    a = _from_npy(b)
    return a.astype(np.complex128 if np.iscomplexobj(a) else np.float64, copy=False)


def config_key(excited: str, posture: float, plan: Mapping[str, Any]) -> str:
    """Identity of a test configuration (excited joint, posture, plan): baselines compare
    only tests with the same key (:func:`jointscope.plan.configuration_key`)."""
    from jointscope.plan import configuration_key

    return configuration_key(excited, posture, plan)


@dataclass(frozen=True, eq=False)
class NewTest:
    """A test to store: its identity, its analysis and its raw recording.

    Attributes
    ----------
    robot : str
    recorded_at : datetime
        Time zone aware.
    excited_joint : str
    posture : float
        [deg]
    plan : mapping
        The plan it was analysed with (:meth:`TestPlan.to_dict`).
    metadata : mapping
    warnings : tuple of str
    form : str
        The FRFs' form (``inertance`` etc.).
    arrays : TestArrays
        Its spectra and indicators, sensors named as in the robot spec.
    recording : bytes
        The file as received.
    recording_in_database : bool
        Keep the file's bytes in the database (the workstation's store). False where the
        caller keeps the file under its SHA-256 itself (the fleet service's upload store):
        the database then records its hash and size only.
    forms : mapping of str to str
        Per sensor, its FRF's form where it differs from ``form`` (a test with
        accelerometers and the controller's encoders and efforts holds several).
    """

    robot: str
    recorded_at: datetime
    excited_joint: str
    posture: float
    plan: Mapping[str, Any]
    metadata: Mapping[str, Any]
    warnings: tuple[str, ...]
    form: str
    arrays: TestArrays
    recording: bytes
    recording_in_database: bool = True
    forms: Mapping[str, str] = field(default_factory=dict)

    @functools.cached_property
    def config_key(self) -> str:
        return config_key(self.excited_joint, self.posture, self.plan)

    @functools.cached_property
    def sha256(self) -> str:
        return hashlib.sha256(self.recording).hexdigest()


@dataclass(frozen=True, eq=False)
class StoredBaseline:
    """A baseline as stored: its id, the tests it was made from, and the statistics."""

    id: int
    config_key: str
    test_ids: tuple[int, ...]
    created_at: datetime
    baseline: Baseline


@dataclass(frozen=True)
class BaselineEntry:
    """A baseline as listed: its tests and what was assessed against it (no arrays).

    Attributes
    ----------
    id : int
    robot : str
    config_key : str
    excited_joint : str
        Of its configuration.
    posture : float
        Of its configuration [deg].
    created_at : datetime
        Time zone aware.
    test_ids : tuple of int
        The healthy tests it was made from.
    assessments : int
        The stored assessments made against it.
    current : bool
        The newest baseline of its configuration: the one new tests are assessed against.
    """

    id: int
    robot: str
    config_key: str
    excited_joint: str
    posture: float
    created_at: datetime
    test_ids: tuple[int, ...]
    assessments: int
    current: bool

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "robot": self.robot, "config": self.config_key,
                "excited_joint": self.excited_joint,
                "posture": None if math.isnan(self.posture) else self.posture,
                "created_at": self.created_at.isoformat(), "tests": list(self.test_ids),
                "assessments": self.assessments, "current": self.current}


@dataclass(frozen=True)
class RobotContents:
    """What the database holds of one robot: what removing it deletes.

    Attributes
    ----------
    robot : str
    tests, spectra, indicators, baselines, assessments : int
        Rows of each.
    recordings : int
        Recordings only this robot's tests use (deleted with it).
    shared_recordings : int
        Recordings another robot's test uses too (kept).
    """

    robot: str
    tests: int
    spectra: int
    indicators: int
    baselines: int
    assessments: int
    recordings: int
    shared_recordings: int

    def to_dict(self) -> dict[str, Any]:
        return {"robot": self.robot, "tests": self.tests, "spectra": self.spectra,
                "indicators": self.indicators, "baselines": self.baselines,
                "assessments": self.assessments, "recordings": self.recordings,
                "shared_recordings": self.shared_recordings}


class Store:
    """Access to one maintenance database.

    Parameters
    ----------
    url : str, optional
        SQLAlchemy URL; see :func:`database_url`.
    busy_timeout : float, optional
        SQLite: how long a write waits for another process's transaction [s] before it
        fails with "locked" (default :data:`BUSY_TIMEOUT`).

    Attributes
    ----------
    url : str
        The URL as given (with its password, if any: never print it).
    shown : str
        The URL to show: :func:`masked_url`.
    """

    def __init__(self, url: str | None = None, *, busy_timeout: float | None = None) -> None:
        self.url = database_url(url)
        self.shown = masked_url(self.url)
        # Set once check_schema has passed: a long-running process (the service's workers,
        # the API) checks the revision once, not on every call (20–40 ms and a log line).
        self._schema_ok = False
        self.busy_timeout = BUSY_TIMEOUT if busy_timeout is None else float(busy_timeout)
        try:
            parsed = make_url(self.url)
            connect_args = {}
            if parsed.get_backend_name() == "postgresql" and "connect_timeout" not in parsed.query:
                connect_args["connect_timeout"] = CONNECT_TIMEOUT
            self.engine: Engine = create_engine(parsed, connect_args=connect_args)
        except (SQLAlchemyError, ImportError, ValueError) as exc:
            raise StoreError(f"cannot use the database URL {self.shown!r}: "
                             f"{self._scrub(_first_lines(exc))}; give an SQLAlchemy URL such as "
                             "sqlite:///jointscope.db or postgresql+psycopg://user@host/db"
                             ) from None
        self._dbapi_errors: tuple[type[BaseException], ...] = (SQLAlchemyError, sqlite3.Error)
        dbapi = getattr(self.engine.dialect, "loaded_dbapi", None)
        if dbapi is not None and isinstance(getattr(dbapi, "Error", None), type):
            self._dbapi_errors += (dbapi.Error,)
        if self.engine.dialect.name == "sqlite":
            ms = round(1000 * self.busy_timeout)
            # Looked up at each connection, not bound once: tests wrap the pragmas.
            event.listen(self.engine, "connect",
                         lambda conn, _record: _sqlite_pragmas(conn, ms))

    def close(self) -> None:
        """Close the pooled connections."""
        self.engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- errors ------------------------------------------------------------------------------

    def _scrub(self, text: str) -> str:
        """``text`` without the URL's password (a driver may echo a connection string)."""
        try:
            password = make_url(self.url).password
        except (ArgumentError, ValueError, TypeError):
            return masked_url(text)
        return text.replace(str(password), "***") if password else text

    @contextmanager
    def _errors(self) -> Iterator[None]:
        """Turn the driver's and SQLAlchemy's errors inside the block into StoreErrors."""
        try:
            yield
        except CommandError as exc:
            raise StoreError(f"cannot migrate the database {self.shown}: {exc}; it may have "
                             "been upgraded by a newer jointscope") from None
        except self._dbapi_errors as exc:
            raise self._store_error(exc) from None

    def _store_error(self, exc: BaseException) -> StoreError:
        """The actionable message for a database error (what happened, what to do)."""
        orig = getattr(exc, "orig", None) or exc
        text = self._scrub(_first_lines(orig))
        low = text.lower()
        db = self.shown
        if "no such table" in low or ("relation" in low and "does not exist" in low):
            return StoreError(f"the database {db} lacks jointscope's tables ({text}): run "
                              "'jointscope db upgrade'")
        if "file is not a database" in low or "malformed" in low:
            return StoreError(f"{db} is not a jointscope database: the file is not an SQLite "
                              "database or is damaged; check --db / JOINTSCOPE_DB")
        if "database or disk is full" in low or "no space left" in low \
                or getattr(orig, "sqlstate", None) == "53100":
            return StoreError(f"the database {db} is full (no space left on its disk, or a "
                              "size limit): nothing of this operation was written; free some "
                              "space and run it again")
        if "database is locked" in low or "database table is locked" in low:
            return StoreError(f"the database {db} is locked by another process (waited "
                              f"{self.busy_timeout:g} s): nothing was written; run it again "
                              "once the other jointscope has finished")
        if "readonly database" in low or "read-only" in low:
            return StoreError(f"the database {db} is read-only for this user: check the "
                              "file's (and its folder's) permissions")
        if "unable to open database file" in low:
            return StoreError(f"cannot open the database {db}: check that its folder exists "
                              "and is writable")
        if "password authentication failed" in low or ("password" in low
                                                         and "fe_sendauth" in low):
            return StoreError(f"the database server refused the password for {db}: check the "
                              "user and password (in the URL or ~/.pgpass)")
        if "role" in low and "does not exist" in low:
            return StoreError(f"the database server has no such user for {db} ({text}): "
                              "check the user name in the URL")
        if "database" in low and "does not exist" in low:
            return StoreError(f"the server has no such database for {db} ({text}): create it "
                              "(createdb NAME) or fix the URL")
        if "connection" in low and ("failed" in low or "refused" in low or "timeout" in low):
            ask = "" if "is the server running" in low else \
                ": is the server running, and are host and port right?"
            return StoreError(f"cannot connect to the database {db} ({text}){ask}")
        return StoreError(f"the database {db} refused the operation: {text}")

    # -- schema ------------------------------------------------------------------------------

    def _alembic(self, connection) -> Config:
        cfg = Config()
        cfg.set_main_option("script_location", str(MIGRATIONS))
        cfg.attributes["connection"] = connection
        return cfg

    def sqlite_path(self) -> Path | None:
        """The SQLite file of the URL (None for a server database or an in-memory one)."""
        if self.engine.dialect.name != "sqlite":
            return None
        name = self.engine.url.database
        if not name or name == ":memory:" or name.startswith("file:") \
                or self.engine.url.query.get("uri"):
            return None
        return Path(name)

    def _create_sqlite_file(self) -> None:
        """Create the SQLite file with mode :data:`SQLITE_FILE_MODE` before SQLite does (it
        would use 0644 minus the umask); its WAL and shared-memory files take its mode."""
        path = self.sqlite_path()
        if path is None or path.exists():
            return
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, SQLITE_FILE_MODE))
        except FileExistsError:
            pass  # another process created it meanwhile
        except OSError as exc:
            raise StoreError(f"cannot create the database file {path}: {exc.strerror} "
                             f"(check that its folder exists and is writable)") from None

    def upgrade(self) -> str:
        """Create or migrate the schema to the newest revision; returns it."""
        self._schema_ok = False  # checked again on the next unit of work
        self._create_sqlite_file()
        with self._errors(), self.engine.begin() as conn:
            command.upgrade(self._alembic(conn), "head")
        return self.revision() or ""

    def revision(self) -> str | None:
        """The schema revision of the database (None if it has none, or if its SQLite file
        does not exist — which is then not created)."""
        path = self.sqlite_path()
        if path is not None and not path.exists():
            return None
        with self._errors(), self.engine.connect() as conn:
            return MigrationContext.configure(conn).get_current_revision()

    def check_schema(self) -> None:
        """StoreError unless the database exists at this jointscope's schema revision.

        Checked once per Store: a database is not downgraded under a running process."""
        if self._schema_ok:
            return
        self._check_schema()
        self._schema_ok = True

    def _check_schema(self) -> None:
        path = self.sqlite_path()
        if path is not None and not path.exists():
            raise StoreError(f"there is no database at {self.shown}: create it with "
                             "'jointscope db upgrade' (or name another with --db / "
                             "JOINTSCOPE_DB)")
        scripts = ScriptDirectory.from_config(self._alembic(None))
        head = scripts.get_current_head()
        current = self.revision()
        if current is None:
            raise StoreError(f"the database {self.shown} has no jointscope tables (schema "
                             "revision none): run 'jointscope db upgrade'")
        if current != head:
            known = {r.revision for r in scripts.walk_revisions()}
            if current not in known:
                raise StoreError(f"the database {self.shown} is at schema revision "
                                 f"{current}, made by a newer jointscope than this one "
                                 f"(which knows up to {head}): upgrade jointscope")
            raise StoreError(f"the database {self.shown} is at schema revision {current}, "
                             f"this jointscope needs {head}: run 'jointscope db upgrade'")

    # -- units of work -----------------------------------------------------------------------

    @contextmanager
    def unit(self) -> Iterator[Repository]:
        """One transaction: every write in the block commits at its end, or none does."""
        with self._errors():
            self.check_schema()
            with Session(self.engine) as s, s.begin():
                yield Repository(s)

    @contextmanager
    def read(self) -> Iterator[Repository]:
        """Read access in one consistent session (nothing is written)."""
        with self._errors():
            self.check_schema()
            with Session(self.engine) as s:
                yield Repository(s)
                s.rollback()


def _first_lines(exc: BaseException) -> str:
    """An exception's message as one line (a driver's message may span several)."""
    text = str(exc).split("\n(Background on this error")[0]
    return "; ".join(part.strip() for part in text.splitlines() if part.strip()) \
        or type(exc).__name__


class Repository:
    """Rows of one database session in, frozen dataclasses out. Obtain it from
    :meth:`Store.unit` or :meth:`Store.read`."""

    def __init__(self, session: Session) -> None:
        self.s = session

    # -- robots ------------------------------------------------------------------------------

    def add_robot(self, spec: RobotSpec) -> None:
        """Register a robot; StoreError if its id exists."""
        if self.s.get(RobotRow, spec.id) is not None:
            raise StoreError(f"robot {spec.id!r} is already registered")
        self.s.add(RobotRow(id=spec.id, model=spec.model, spec=json.dumps(spec.to_dict()),
                            created_at=datetime.now(UTC)))
        self.s.flush()
        for i, j in enumerate(spec.joints):
            self.s.add(JointRow(robot_id=spec.id, name=j.name, chain_index=i))
        for sensor in spec.sensors:
            self.s.add(SensorRow(robot_id=spec.id, name=sensor.name, link=sensor.link,
                                 position=sensor.position))
        self.s.flush()

    def robot(self, robot_id: str) -> RobotSpec:
        row = self.s.get(RobotRow, robot_id)
        if row is None:
            known = ", ".join(self.robot_ids()) or "none yet"
            raise StoreError(f"unknown robot {robot_id!r} (registered: {known}); add it "
                             "with 'jointscope robot add SPEC.toml'")
        return _spec_from_json(row.spec)

    def robot_ids(self) -> list[str]:
        return list(self.s.scalars(select(RobotRow.id).order_by(RobotRow.id)))

    # -- tests -------------------------------------------------------------------------------

    def add_test(self, test: NewTest) -> int:
        """Store a test with its recording, spectra and indicators; returns its id.
        StoreError if this recording is stored for the robot already."""
        sha = test.sha256
        existing = self.test_with_recording(test.robot, sha)
        if existing is not None:
            raise StoreError(f"this recording is already stored as test {existing} of "
                             f"robot {test.robot!r}")
        sensors = {r.name: r.id for r in self.s.scalars(
            select(SensorRow).where(SensorRow.robot_id == test.robot))}
        kept = self.s.get(RecordingRow, sha)
        if kept is None:
            # Another robot's test of the same file may be storing it at this moment: then
            # theirs is the row (the insert waits for it and does nothing), and this test
            # refers to it. (A savepoint instead broke SQLite's error on a full disk.)
            self.s.execute(_insert_if_absent(self.s, RecordingRow, "sha256", {
                "sha256": sha, "size": len(test.recording),
                "data": test.recording if test.recording_in_database else b""}))
        elif test.recording_in_database and not kept.data:
            kept.data = test.recording  # first stored by the service, now wanted here too
        row = TestRow(robot_id=test.robot, recorded_at=aware(test.recorded_at).astimezone(UTC),
                      ingested_at=datetime.now(UTC), excited_joint=test.excited_joint,
                      posture=test.posture, config_key=test.config_key,
                      plan=json.dumps(dict(test.plan)), recording_sha256=sha,
                      meta=json.dumps(dict(test.metadata)),
                      warnings=json.dumps(list(test.warnings)))
        self.s.add(row)
        try:
            self.s.flush()
        except IntegrityError:
            raise StoreError(f"this recording is already stored for robot "
                             f"{test.robot!r}") from None
        a = test.arrays
        axis = _npy(a.f)
        harmonic_f = None if a.harmonics is None else _npy(a.harmonic_f)
        # Bulk inserts (one statement per table): a hundred ORM objects per test were a
        # sixth of a fleet service job's CPU.
        self.s.execute(insert(SpectrumRow), [
            {"test_id": row.id, "sensor_id": sensors[name],
             "form": test.forms.get(name, test.form), "f": axis,
             "frf": _spectrum_npy(a.frf[i], "frf"), "htf": _spectrum_npy(a.htf[i], "htf"),
             "coherence": _spectrum_npy(a.coherence[i], "coherence"),
             "harmonic_f": harmonic_f,
             "harmonics": None if a.harmonics is None else _npy(a.harmonics[i])}
            for i, name in enumerate(a.sensors)])
        values = [{"test_id": row.id, "sensor_id": sensors[name], "name": key,
                   "value": float(v) if np.isfinite(v := a.indicators[i, k]) else None}
                  for i, name in enumerate(a.sensors)
                  for k, key in enumerate(a.indicator_names)]
        if values:
            self.s.execute(insert(IndicatorRow), values)
        return row.id

    def test_with_recording(self, robot_id: str, sha256: str) -> int | None:
        """The id of the robot's test of this recording, if stored."""
        return self.s.scalar(select(TestRow.id).where(TestRow.robot_id == robot_id,
                                                      TestRow.recording_sha256 == sha256))

    def test(self, test_id: int) -> TestSummary:
        row = self.s.get(TestRow, test_id)
        if row is None:
            raise StoreError(f"no test {test_id}")
        return _summary(row)

    def tests(self, robot_id: str, config: str | None = None) -> list[TestSummary]:
        """The robot's tests in recording order (optionally of one configuration)."""
        self.robot(robot_id)
        q = select(TestRow).where(TestRow.robot_id == robot_id)
        if config is not None:
            q = q.where(TestRow.config_key == config)
        return [_summary(r) for r in self.s.scalars(q.order_by(TestRow.recorded_at, TestRow.id))]

    def tests_near(self, robot_id: str, when: datetime, hours: float,
                   other_than: str) -> list[TestSummary]:
        """The robot's tests of configurations other than ``other_than`` recorded within
        ``hours`` of ``when``."""
        t0 = aware(when)
        window = timedelta(hours=hours)
        rows = self.s.scalars(select(TestRow).where(
            TestRow.robot_id == robot_id, TestRow.config_key != other_than).order_by(TestRow.id))
        return [_summary(r) for r in rows if abs(aware(r.recorded_at) - t0) <= window]

    def config_keys(self, robot_id: str) -> list[str]:
        """The robot's test configurations, in order of their first test."""
        rows = self.s.execute(select(TestRow.config_key).where(TestRow.robot_id == robot_id)
                              .order_by(TestRow.recorded_at, TestRow.id)).scalars()
        return list(dict.fromkeys(rows))

    def sensors_of(self, test_id: int) -> set[str]:
        """The sensors a test has spectra of."""
        return set(self.s.scalars(select(SensorRow.name).join(
            SpectrumRow, SpectrumRow.sensor_id == SensorRow.id).where(
            SpectrumRow.test_id == test_id)))

    def test_arrays(self, test_id: int, sensors: Sequence[str]) -> TestArrays:
        """A test's stacked spectra and indicators, in ``sensors`` order."""
        spectra = {name: sp for sp, name in self.s.execute(
            select(SpectrumRow, SensorRow.name).join(SensorRow,
                                                     SensorRow.id == SpectrumRow.sensor_id)
            .where(SpectrumRow.test_id == test_id))}
        missing = [n for n in sensors if n not in spectra]
        if missing:
            raise StoreError(f"test {test_id} has no data for sensors {', '.join(missing)}")
        values: dict[str, dict[str, float | None]] = {}
        for sensor, key, value in self.s.execute(
                select(SensorRow.name, IndicatorRow.name, IndicatorRow.value)
                .join(SensorRow, SensorRow.id == IndicatorRow.sensor_id)
                .where(IndicatorRow.test_id == test_id)):
            values.setdefault(sensor, {})[key] = value
        names = sorted({k for v in values.values() for k in v})
        channels = {n: SensorData(_spectrum_from_npy(spectra[n].frf),
                                  _spectrum_from_npy(spectra[n].htf),
                                  _spectrum_from_npy(spectra[n].coherence),
                                  {k: values.get(n, {}).get(k) for k in names},
                                  None if spectra[n].harmonics is None
                                  else _from_npy(spectra[n].harmonics))
                    for n in sensors}
        f = _from_npy(spectra[sensors[0]].f) if sensors else np.empty(0)
        harmonic_f = spectra[sensors[0]].harmonic_f if sensors else None
        return TestArrays.from_channels(f, channels, sensors,
                                        None if harmonic_f is None else _from_npy(harmonic_f))

    def spectra(self, test_id: int, sensor: str) -> SensorSpectra:
        """One sensor's spectra in one test, as stored (in double precision)."""
        row = self.s.execute(
            select(SpectrumRow).join(SensorRow, SensorRow.id == SpectrumRow.sensor_id)
            .where(SpectrumRow.test_id == test_id, SensorRow.name == sensor)
        ).scalar_one_or_none()
        if row is None:
            raise StoreError(f"no spectra of sensor {sensor!r} in test {test_id}")
        return SensorSpectra(_from_npy(row.f), _spectrum_from_npy(row.frf),
                             _spectrum_from_npy(row.htf), _spectrum_from_npy(row.coherence),
                             row.form)

    def indicators(self, test_id: int) -> dict[str, dict[str, float | None]]:
        """Per sensor, the stored indicators of a test (None where undefined)."""
        self.test(test_id)
        rows = self.s.execute(select(SensorRow.name, IndicatorRow.name, IndicatorRow.value)
                              .join(SensorRow, SensorRow.id == IndicatorRow.sensor_id)
                              .where(IndicatorRow.test_id == test_id)).all()
        out: dict[str, dict[str, float | None]] = {}
        for sensor, name, value in rows:
            out.setdefault(sensor, {})[name] = value
        return out

    def indicator_values(self, robot_id: str, sensor: str,
                         indicator: str) -> list[tuple[TestSummary, float | None]]:
        """One indicator at one sensor over the robot's tests, in recording order."""
        rows = self.s.execute(
            select(TestRow, IndicatorRow.value)
            .join(IndicatorRow, IndicatorRow.test_id == TestRow.id)
            .join(SensorRow, SensorRow.id == IndicatorRow.sensor_id)
            .where(TestRow.robot_id == robot_id, SensorRow.name == sensor,
                   IndicatorRow.name == indicator)
            .order_by(TestRow.recorded_at, TestRow.id)).all()
        return [(_summary(t), v) for t, v in rows]

    def recording_bytes(self, test_id: int) -> bytes:
        sha = self.s.scalar(select(TestRow.recording_sha256).where(TestRow.id == test_id))
        if sha is None:
            raise StoreError(f"no test {test_id}")
        row = self.s.get(RecordingRow, sha)
        if row.size and not row.data:
            raise StoreError(f"test {test_id}'s recording is kept in the fleet service's upload "
                             f"store (SHA-256 {sha}), not in the database: download it from "
                             "the service")
        return row.data

    # -- baselines -------------------------------------------------------------------------

    def add_baseline(self, robot_id: str, key: str, test_ids: Sequence[int],
                     baseline: Baseline) -> int:
        row = BaselineRow(robot_id=robot_id, config_key=key, created_at=datetime.now(UTC),
                          test_ids=json.dumps(list(test_ids)), data=_baseline_bytes(baseline))
        self.s.add(row)
        self.s.flush()
        return row.id

    def baseline(self, robot_id: str, key: str) -> StoredBaseline | None:
        """The newest baseline of a configuration, None if it has none."""
        row = self.s.scalars(select(BaselineRow).options(defer(BaselineRow.data)).where(
            BaselineRow.robot_id == robot_id, BaselineRow.config_key == key)
            .order_by(BaselineRow.id.desc())).first()
        return None if row is None else self._stored(row)

    def stored_baseline(self, baseline_id: int) -> StoredBaseline:
        """A baseline by id, with its statistics."""
        row = self.s.get(BaselineRow, baseline_id, options=[defer(BaselineRow.data)])
        if row is None:
            raise StoreError(f"no baseline {baseline_id}")
        return self._stored(row)

    def _stored(self, row: BaselineRow) -> StoredBaseline:
        """A stored baseline; its statistics (a 50 kB blob) read and decoded once per
        process: a baseline row is never changed, and every test of its configuration
        needs it."""
        key = (str(self.s.get_bind().url), row.id, aware(row.created_at))
        with _DECODED_LOCK:
            baseline = _DECODED.get(key)
            if baseline is not None:
                _DECODED.move_to_end(key)
        if baseline is None:
            baseline = _baseline_from(row.data)  # loads the deferred column
            with _DECODED_LOCK:
                _DECODED[key] = baseline
                while len(_DECODED) > 256:
                    _DECODED.popitem(last=False)
        return StoredBaseline(row.id, row.config_key, tuple(json.loads(row.test_ids)),
                              aware(row.created_at), baseline)

    def baseline_entries(self, robot_id: str | None = None) -> list[BaselineEntry]:
        """The baselines (of one robot, or of all), by robot and age, oldest first."""
        q = select(BaselineRow.id, BaselineRow.robot_id, BaselineRow.config_key,
                   BaselineRow.created_at, BaselineRow.test_ids)
        if robot_id is not None:
            self.robot(robot_id)
            q = q.where(BaselineRow.robot_id == robot_id)
        rows = self.s.execute(q.order_by(BaselineRow.robot_id, BaselineRow.id)).all()
        counts = dict(self.s.execute(select(AssessmentRow.baseline_id, func.count())
                                     .group_by(AssessmentRow.baseline_id)).all())
        newest = {}
        for r in rows:
            newest[(r.robot_id, r.config_key)] = r.id
        configs: dict[tuple[str, str], tuple[str, float]] = {}
        out = []
        for r in rows:
            where = (r.robot_id, r.config_key)
            if where not in configs:
                test = self.s.execute(select(TestRow.excited_joint, TestRow.posture).where(
                    TestRow.robot_id == r.robot_id, TestRow.config_key == r.config_key)
                    .limit(1)).first()
                configs[where] = ("", float("nan")) if test is None else tuple(test)
            excited, posture = configs[where]
            out.append(BaselineEntry(r.id, r.robot_id, r.config_key, excited, float(posture),
                                     aware(r.created_at), tuple(json.loads(r.test_ids)),
                                     int(counts.get(r.id, 0)), newest[where] == r.id))
        return out

    def baseline_entry(self, baseline_id: int) -> BaselineEntry:
        """One baseline as listed; StoreError naming the known ones if there is none."""
        robot_id = self.s.scalar(select(BaselineRow.robot_id).where(
            BaselineRow.id == baseline_id))
        if robot_id is None:
            known = ", ".join(str(i) for i in self.s.scalars(
                select(BaselineRow.id).order_by(BaselineRow.id))) or "none yet"
            raise StoreError(f"no baseline {baseline_id} (baselines: {known}; see "
                             "'jointscope baseline list')")
        return next(b for b in self.baseline_entries(robot_id) if b.id == baseline_id)

    def baselines_with_test(self, test_id: int) -> list[BaselineEntry]:
        """The baselines made from a test (of any period), oldest first."""
        t = self.test(test_id)
        return [b for b in self.baseline_entries(t.robot) if test_id in b.test_ids]

    def delete_baseline(self, baseline_id: int) -> None:
        """Delete a baseline and the assessments made against it."""
        self.s.execute(delete(AssessmentRow).where(AssessmentRow.baseline_id == baseline_id))
        self.s.execute(delete(BaselineRow).where(BaselineRow.id == baseline_id))
        self.s.flush()

    def baseline_members(self, robot_id: str) -> set[int]:
        """The tests of the robot that are in any of its baselines (of any period)."""
        return {int(i) for ids in self.s.scalars(select(BaselineRow.test_ids).where(
            BaselineRow.robot_id == robot_id)) for i in json.loads(ids)}

    def baseline_keys(self, robot_id: str) -> set[str]:
        """The configurations of the robot that have a baseline."""
        return set(self.s.scalars(select(BaselineRow.config_key).where(
            BaselineRow.robot_id == robot_id)))

    # -- assessments -----------------------------------------------------------------------

    def save_assessment(self, a: Assessment, baseline_id: int) -> None:
        """Store a test's assessment, replacing an earlier one."""
        old = self.s.scalars(select(AssessmentRow).where(AssessmentRow.test_id == a.test)).first()
        if old is not None:
            self.s.delete(old)
            self.s.flush()
        self.s.add(AssessmentRow(test_id=a.test, baseline_id=baseline_id, level=a.level,
                                 score=a.score, located_joint=a.located_joint,
                                 confidence=a.confidence, worst_sensor=a.worst_sensor,
                                 to_alarm_days=a.to_alarm_days,
                                 detail=json.dumps(a.to_dict())))
        self.s.flush()

    def score_history(self, test_id: int) -> list[ScorePoint]:
        """The assessed tests of a test's configuration recorded up to it (itself left
        out), oldest first: the points of its trend."""
        test = self.s.get(TestRow, test_id)
        if test is None:
            raise StoreError(f"no test {test_id}")
        rows = self.s.execute(
            select(TestRow.recorded_at, AssessmentRow.score, AssessmentRow.detail)
            .join(AssessmentRow, AssessmentRow.test_id == TestRow.id)
            .where(TestRow.robot_id == test.robot_id, TestRow.config_key == test.config_key,
                   TestRow.id != test_id, TestRow.recorded_at <= test.recorded_at)
            .order_by(TestRow.recorded_at)).all()
        # The sizes feed a trend over the last few sized tests: only the recent details
        # are parsed (each is a few kB of JSON; a configuration may have hundreds).
        recent = len(rows) - SIZE_HISTORY
        return [ScorePoint(aware(t), float(score), _fault_size(detail) if i >= recent else None)
                for i, (t, score, detail) in enumerate(rows)]

    def assessment(self, test_id: int) -> Assessment | None:
        """The stored assessment of a test (None if it has none)."""
        test = self.s.get(TestRow, test_id)
        if test is None:
            raise StoreError(f"no test {test_id}")
        row = self.s.scalars(select(AssessmentRow).where(
            AssessmentRow.test_id == test_id)).first()
        return None if row is None else self._assessment_of(test, row)

    def assessments(self, robot_id: str, config: str | None = None) -> list[Assessment]:
        """The robot's assessed tests in recording order (optionally of one configuration)."""
        self.robot(robot_id)
        q = (select(TestRow, AssessmentRow).join(AssessmentRow,
                                                 AssessmentRow.test_id == TestRow.id)
             .where(TestRow.robot_id == robot_id))
        if config is not None:
            q = q.where(TestRow.config_key == config)
        return [self._assessment_of(t, a)
                for t, a in self.s.execute(q.order_by(TestRow.recorded_at, TestRow.id))]

    def latest_assessment(self, robot_id: str, key: str) -> Assessment | None:
        """The newest assessed test of a configuration."""
        row = self.s.execute(
            select(TestRow, AssessmentRow)
            .join(AssessmentRow, AssessmentRow.test_id == TestRow.id)
            .where(TestRow.robot_id == robot_id, TestRow.config_key == key)
            .order_by(TestRow.recorded_at.desc(), TestRow.id.desc())).first()
        return None if row is None else self._assessment_of(*row)

    def assessment_baseline(self, test_id: int) -> int | None:
        """The id of the baseline a test's stored assessment was made against (None if it
        has no assessment)."""
        return self.s.scalar(select(AssessmentRow.baseline_id).where(
            AssessmentRow.test_id == test_id))

    def delete_assessment(self, test_id: int) -> None:
        """Forget a test's assessment (the test waits for one, as before its baseline)."""
        self.s.execute(delete(AssessmentRow).where(AssessmentRow.test_id == test_id))
        self.s.flush()

    # -- removal ---------------------------------------------------------------------------

    def delete_test(self, test_id: int) -> bool:
        """Delete a test with its spectra, indicators and assessment, and its recording
        unless another test (of any robot) has the same one. Returns whether the recording
        was deleted. The caller sees to the baselines made from it."""
        sha = self.s.scalar(select(TestRow.recording_sha256).where(TestRow.id == test_id))
        if sha is None:
            raise StoreError(f"no test {test_id}")
        for table in (AssessmentRow, IndicatorRow, SpectrumRow):
            self.s.execute(delete(table).where(table.test_id == test_id))
        self.s.execute(delete(TestRow).where(TestRow.id == test_id))
        shared = self.s.scalar(select(func.count()).select_from(TestRow).where(
            TestRow.recording_sha256 == sha))
        if not shared:
            self.s.execute(delete(RecordingRow).where(RecordingRow.sha256 == sha))
        self.s.flush()
        return not shared

    def robot_contents(self, robot_id: str) -> RobotContents:
        """The rows of a robot, and which of its recordings other robots' tests share."""
        self.robot(robot_id)
        tests = select(TestRow.id).where(TestRow.robot_id == robot_id)

        def count(table, *where) -> int:
            return int(self.s.scalar(select(func.count()).select_from(table).where(*where)))

        own, shared = self._recordings_of(robot_id)
        return RobotContents(
            robot_id, count(TestRow, TestRow.robot_id == robot_id),
            count(SpectrumRow, SpectrumRow.test_id.in_(tests)),
            count(IndicatorRow, IndicatorRow.test_id.in_(tests)),
            count(BaselineRow, BaselineRow.robot_id == robot_id),
            count(AssessmentRow, AssessmentRow.test_id.in_(tests)),
            len(own), len(shared))

    def _recordings_of(self, robot_id: str) -> tuple[set[str], set[str]]:
        """The robot's recordings: those only its tests use, and those shared with another
        robot's test."""
        shas = set(self.s.scalars(select(TestRow.recording_sha256).where(
            TestRow.robot_id == robot_id)))
        shared = set(self.s.scalars(select(TestRow.recording_sha256).where(
            TestRow.robot_id != robot_id, TestRow.recording_sha256.in_(
                select(TestRow.recording_sha256).where(TestRow.robot_id == robot_id)))))
        return shas - shared, shared

    def remove_robot(self, robot_id: str) -> RobotContents:
        """Delete a robot and everything of it: tests, spectra, indicators, baselines,
        assessments, joints, sensors, and the recordings no other robot's test uses.
        Returns what was deleted."""
        contents = self.robot_contents(robot_id)
        orphans = sorted(self._recordings_of(robot_id)[0])
        tests = select(TestRow.id).where(TestRow.robot_id == robot_id)
        # Children first: the schema's ON DELETE CASCADE would do it, but only where the
        # database enforces foreign keys; explicit deletes do not depend on that.
        for stmt in (delete(AssessmentRow).where(AssessmentRow.test_id.in_(tests)),
                     delete(IndicatorRow).where(IndicatorRow.test_id.in_(tests)),
                     delete(SpectrumRow).where(SpectrumRow.test_id.in_(tests)),
                     delete(TestRow).where(TestRow.robot_id == robot_id),
                     delete(BaselineRow).where(BaselineRow.robot_id == robot_id),
                     delete(SensorRow).where(SensorRow.robot_id == robot_id),
                     delete(JointRow).where(JointRow.robot_id == robot_id),
                     delete(RobotRow).where(RobotRow.id == robot_id)):
            self.s.execute(stmt.execution_options(synchronize_session=False))
        for i in range(0, len(orphans), 500):  # bounded statements on any database
            self.s.execute(delete(RecordingRow).where(
                RecordingRow.sha256.in_(orphans[i:i + 500])))
        self.s.flush()
        self.s.expire_all()
        return contents

    def _assessment_of(self, test: TestRow, row: AssessmentRow) -> Assessment:
        """An Assessment from its row. Assessments stored by earlier versions hold fewer
        details; what they lack is taken from the row, the test and the robot's spec."""
        detail = json.loads(row.detail) if row.detail else {}
        if "joints" not in detail or "sensor_links" not in detail:
            spec = RobotSpec.from_dict(json.loads(self.s.get(RobotRow, test.robot_id).spec))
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
                  "recorded_at": aware(test.recorded_at).isoformat(), "level": row.level,
                  "score": row.score, "located_joint": row.located_joint,
                  "confidence": row.confidence, "worst_sensor": row.worst_sensor,
                  "to_alarm_days": row.to_alarm_days, **detail}
        return Assessment.from_dict(detail)


def _summary(r: TestRow) -> TestSummary:
    return TestSummary(id=r.id, robot=r.robot_id, recorded_at=aware(r.recorded_at),
                       excited_joint=r.excited_joint, posture=r.posture,
                       config_key=r.config_key, plan=json.loads(r.plan),
                       metadata=json.loads(r.meta), warnings=tuple(json.loads(r.warnings)),
                       recording_sha256=r.recording_sha256)


#: Tests back from the newest whose fault sizes a score history carries (the size trend
#: uses the last ``Limits.rate_window`` sized ones).
SIZE_HISTORY = 20
#: Decoded baselines by (database, id, created at), newest use last (Repository._stored).
_DECODED: OrderedDict[tuple, Baseline] = OrderedDict()
_DECODED_LOCK = threading.Lock()


def _baseline_bytes(b: Baseline) -> bytes:
    buf = _io.BytesIO()
    np.savez(buf, sensors=np.array(b.sensors), names=np.array(b.indicator_names),
             centre=b.centre, spread=b.spread, log_mag_mean=b.log_mag_mean,
             log_mag_std=b.log_mag_std, log_ratio_mean=b.log_ratio_mean,
             log_ratio_std=b.log_ratio_std, weight=b.weight, n_tests=np.array(b.n_tests),
             **({} if b.harmonic_mean is None else {
                 "harmonic_f": b.harmonic_f, "harmonic_mean": b.harmonic_mean,
                 "harmonic_power": b.harmonic_power}))
    return buf.getvalue()


def _baseline_from(data: bytes) -> Baseline:
    """A stored baseline's arrays (read-only: one decoded baseline serves every test a
    process assesses against it)."""
    z = np.load(_io.BytesIO(data), allow_pickle=False)

    def frozen(name: str) -> np.ndarray:
        a = z[name]
        a.flags.writeable = False
        return a

    return Baseline(sensors=tuple(str(x) for x in z["sensors"]),
                    indicator_names=tuple(str(x) for x in z["names"]),
                    centre=frozen("centre"), spread=frozen("spread"),
                    log_mag_mean=frozen("log_mag_mean"), log_mag_std=frozen("log_mag_std"),
                    log_ratio_mean=frozen("log_ratio_mean"),
                    log_ratio_std=frozen("log_ratio_std"), weight=frozen("weight"),
                    n_tests=int(z["n_tests"]),
                    # Baselines set before revision 0007 have no harmonics.
                    **({name: frozen(name) for name in HARMONIC_KEYS}
                       if all(name in z.files for name in HARMONIC_KEYS) else {}))


#: The baseline blob's optional arrays of the healthy tests' harmonics.
HARMONIC_KEYS = ("harmonic_f", "harmonic_mean", "harmonic_power")


def _insert_if_absent(session: Session, row: type, key: str, values: Mapping[str, Any]):
    """``INSERT … ON CONFLICT (key) DO NOTHING`` in the session's dialect."""
    if session.get_bind().dialect.name == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as dialect_insert
    else:
        from sqlalchemy.dialects.sqlite import insert as dialect_insert
    return dialect_insert(row).values(**values).on_conflict_do_nothing(index_elements=[key])


def _fault_size(detail: str) -> FaultSize | None:
    """The fault size an assessment's stored detail records (None: none, or a detail from
    before sizes were estimated)."""
    d = json.loads(detail).get("fault_size")
    return FaultSize.from_dict(d) if d else None


@functools.lru_cache(maxsize=4096)
def _spec_from_json(text: str) -> RobotSpec:
    """A stored robot spec, parsed and checked once per process (it is frozen)."""
    return RobotSpec.from_dict(json.loads(text))
