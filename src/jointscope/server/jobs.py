"""Uploads and their processing: store the file, write a job, and (in a worker) ingest it.

The order makes processing at-least-once and idempotent:

1. the upload is written to the upload directory under its SHA-256 (temporary file, fsync,
   rename: a file under a hash name is always complete);
2. a job row is written (``queued``) with the ingest-contract fields sent with the file;
3. the job's id is queued (in-process or Celery);
4. a worker marks it ``running``, parses the file in a sandboxed child process
   (:func:`jointscope.io.read_untrusted`), analyses it and calls
   :func:`jointscope.monitor.service.ingest_result`, one transaction; then marks it ``done``
   with the outcome, or ``failed`` with the error.

A worker that dies anywhere in 4 leaves the job ``running`` and its message unacknowledged;
the broker hands it to another worker, which does 4 again. The recording's hash is the
test's identity in the store, so a second run finds the test the first one committed (or
commits it itself): one test per file, however often it is uploaded or processed.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from jointscope import io
from jointscope.errors import FormatError, IngestError, JointscopeError, StoreError
from jointscope.monitor import service
from jointscope.monitor.results import TestSummary
from jointscope.monitor.service import IngestOutcome
from jointscope.monitor.store import Store
from jointscope.server.config import ServerConfig, safe_url_in
from jointscope.server.errors import BadRequest, NotFound, TooLarge
from jointscope.server.schema import JobRow, UploadRow

log = logging.getLogger("jointscope.server")

STATUSES = ("queued", "running", "done", "failed")
_CHUNK = 1 << 20
#: For tests only: seconds a worker waits after marking a job running, so that a test can
#: kill it mid-job. Unset in any deployment.
PAUSE_ENV = "JOINTSCOPE_TEST_JOB_PAUSE"


@dataclass(frozen=True)
class IngestFields:
    """The ingest contract's fields sent with an upload (None: the recording says).

    Attributes
    ----------
    robot_id : str
    excited_joint : str or None
    posture : float or None
        [deg]
    recorded_at : str or None
        ISO 8601 with zone ("now" is resolved when the upload arrives, so that a job run
        twice stores one time).
    new_config : bool
    sensor_map : mapping of str to str, optional
        Recording channel → robot sensor.
    sample_rate : float or None
        [Hz], for tables without a sidecar.
    """

    robot_id: str
    excited_joint: str | None = None
    posture: float | None = None
    recorded_at: str | None = None
    new_config: bool = False
    sensor_map: Mapping[str, str] | None = None
    sample_rate: float | None = None


@dataclass(frozen=True)
class StoredUpload:
    """A file in the upload directory: its content hash, size and format suffix."""

    sha256: str
    size: int
    suffix: str
    filename: str


@dataclass(frozen=True)
class JobInfo:
    """A job and, once finished, its outcome or error.

    Attributes
    ----------
    id : str
    status : str
        ``queued``, ``running``, ``done`` or ``failed``.
    robot : str
    sha256 : str
        The upload's content hash.
    filename : str
    attempts : int
        How often a worker started it (more than 1 after a worker was lost).
    created_at, started_at, finished_at : datetime or None
    outcome : mapping or None
        When done: ``test``, ``robot``, ``level``, ``located_joint``, ``fault_kind``,
        ``kind_by`` ("signature", "harmonics" or None),
        ``score``, ``reassessed``, ``duplicate`` (the file was stored already).
    error : str or None
        When failed: what is wrong and what to do.
    """

    id: str
    status: str
    robot: str
    sha256: str
    filename: str
    attempts: int
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    outcome: Mapping[str, Any] | None = field(default=None)
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        def t(v: datetime | None) -> str | None:
            return None if v is None else v.isoformat()

        return {"job": self.id, "status": self.status, "robot": self.robot,
                "sha256": self.sha256, "filename": self.filename, "attempts": self.attempts,
                "created_at": t(self.created_at), "started_at": t(self.started_at),
                "finished_at": t(self.finished_at),
                "outcome": None if self.outcome is None else dict(self.outcome),
                "error": self.error}


def _aware(t: datetime | None) -> datetime | None:
    if t is None or t.tzinfo is not None:
        return t
    return t.replace(tzinfo=UTC)


def _info(row: JobRow, filename: str = "") -> JobInfo:
    return JobInfo(row.id, row.status, row.robot_id, row.upload_sha256, filename,
                   row.attempts, _aware(row.created_at), _aware(row.started_at),
                   _aware(row.finished_at),
                   None if row.outcome is None else json.loads(row.outcome), row.error)


# -- the ingest fields -------------------------------------------------------------------------


def check_fields(store: Store, fields: IngestFields) -> IngestFields:
    """Check the fields against the robot's spec before anything is stored; BadRequest
    naming the field. Returns them with ``recorded_at`` normalised to ISO 8601 in UTC."""
    try:
        spec = service.robot(store, fields.robot_id)
    except StoreError as exc:
        raise BadRequest(f"field 'robot_id': {exc}") from None
    if fields.excited_joint is not None and fields.excited_joint not in spec.joint_names:
        raise BadRequest(f"field 'excited_joint': {fields.excited_joint!r} is not a joint of "
                         f"robot {spec.id!r} (joints: {', '.join(spec.joint_names)})")
    if fields.posture is not None and not math.isfinite(fields.posture):
        raise BadRequest("field 'posture_deg' must be a finite angle in degrees")
    when = fields.recorded_at
    if when is not None:
        try:  # parsed exactly as the service will parse it ("now" becomes this moment)
            when = service.resolve_identity({}, robot_id=spec.id, excited_joint="-",
                                            posture=0.0, recorded_at=when
                                            ).recorded_at.isoformat()
        except IngestError:
            raise BadRequest(f"field 'recorded_at' must be an ISO 8601 time such as "
                             f"2026-01-05T08:00:00+00:00 (or 'now'), got "
                             f"{fields.recorded_at!r}") from None
    if fields.sensor_map:
        bad = [s for s in fields.sensor_map.values() if s not in spec.sensor_names]
        if bad:
            raise BadRequest(f"field 'sensor_map' names sensors robot {spec.id!r} does not "
                             f"have: {', '.join(bad)} (sensors: {', '.join(spec.sensor_names)})")
    if fields.sample_rate is not None and not (math.isfinite(fields.sample_rate)
                                               and fields.sample_rate > 0):
        raise BadRequest("field 'sample_rate' must be a positive number of Hz")
    return IngestFields(fields.robot_id, fields.excited_joint, fields.posture, when,
                        fields.new_config, dict(fields.sensor_map or {}) or None,
                        fields.sample_rate)


# -- uploads -----------------------------------------------------------------------------------


def upload_path(upload_dir: Path, sha256: str, suffix: str) -> Path:
    """Where an upload lives: ``<dir>/<first two hex digits>/<sha256><suffix>``."""
    return Path(upload_dir) / sha256[:2] / f"{sha256}{suffix}"


def _suffix(filename: str) -> str:
    # Only a suffix a reader knows is kept: tables are recognised by it alone.
    suffix = Path(filename).suffix.lower()
    return suffix if suffix in io.EXTENSIONS else ""


def save_upload(upload_dir: Path, stream: IO[bytes], filename: str,
                max_bytes: int) -> StoredUpload:
    """Copy an uploaded file into the upload directory under its SHA-256.

    Written to a temporary file, flushed to disk and renamed, so a file under a hash name is
    always whole; a file of that content already there is kept as it is.

    Raises
    ------
    TooLarge
        More than ``max_bytes``.
    BadRequest
        Empty, or of no format :mod:`jointscope.io` reads. Nothing is kept.
    """
    upload_dir = Path(upload_dir)
    upload_dir.mkdir(parents=True, exist_ok=True)
    suffix = _suffix(filename)
    tmp = upload_dir / f".upload-{uuid.uuid4().hex}{suffix}"
    h = hashlib.sha256()
    size = 0
    try:
        with open(tmp, "wb") as out:
            while chunk := stream.read(_CHUNK):
                size += len(chunk)
                if size > max_bytes:
                    raise TooLarge(f"the file is larger than the server's limit of "
                                   f"{max_bytes} bytes")
                h.update(chunk)
                out.write(chunk)
            out.flush()
            os.fsync(out.fileno())
        if size == 0:
            raise BadRequest(f"the uploaded file {filename!r} is empty")
        try:
            io.detect(tmp)  # reads the first bytes only; parsing is the sandbox's job
        except FormatError:
            raise BadRequest(
                f"cannot tell the format of {filename!r}: send a native HDF5 (.h5), MCAP, "
                f"UFF file or a table with one of the extensions "
                f"{', '.join(e for e, n in io.EXTENSIONS.items() if n == 'table')}") from None
        sha = h.hexdigest()
        final = upload_path(upload_dir, sha, suffix)
        final.parent.mkdir(exist_ok=True)
        if final.exists():
            tmp.unlink()
        else:
            os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()
    return StoredUpload(sha, size, suffix, Path(filename).name[:255])


# -- jobs --------------------------------------------------------------------------------------


def create_job(store: Store, upload: StoredUpload, fields: IngestFields,
               token_id: int | None = None) -> JobInfo:
    """Record the upload (if new) and a queued job for it."""
    now = datetime.now(UTC)
    with Session(store.engine) as s:
        try:
            with s.begin():
                if s.get(UploadRow, upload.sha256) is None:
                    s.add(UploadRow(sha256=upload.sha256, size=upload.size,
                                    suffix=upload.suffix, filename=upload.filename,
                                    created_at=now))
        except IntegrityError:
            pass  # the same file arrived twice at once; the other request recorded it
        with s.begin():
            row = _job_row(upload.sha256, fields, token_id, now)
            s.add(row)
            s.flush()
            return _info(row, upload.filename)


def _job_row(sha: str, fields: IngestFields, token_id: int | None, now: datetime) -> JobRow:
    return JobRow(id=uuid.uuid4().hex, upload_sha256=sha, robot_id=fields.robot_id,
                  excited_joint=fields.excited_joint, posture=fields.posture,
                  recorded_at=fields.recorded_at, new_config=fields.new_config,
                  sensor_map=None if not fields.sensor_map else json.dumps(
                      dict(fields.sensor_map)),
                  sample_rate=fields.sample_rate, token_id=token_id, status="queued",
                  attempts=0, created_at=now)


def job(store: Store, job_id: str) -> JobInfo:
    """A job; NotFound if there is none."""
    with Session(store.engine) as s:
        row = s.get(JobRow, job_id)
        if row is None:
            raise NotFound(f"no job {job_id!r}")
        upload = s.get(UploadRow, row.upload_sha256)
        return _info(row, upload.filename if upload else "")


def unfinished_jobs(store: Store) -> list[str]:
    """Ids of the jobs queued or running, oldest first (to queue again after a restart of
    the in-process worker, whose queue was in memory)."""
    with Session(store.engine) as s:
        return list(s.scalars(select(JobRow.id).where(JobRow.status.in_(("queued", "running")))
                              .order_by(JobRow.created_at)))


def mark_failed(store: Store, job_id: str, error: str) -> None:
    """Finish a job as failed with a message a person can act on."""
    with Session(store.engine) as s, s.begin():
        row = s.get(JobRow, job_id)
        if row is not None:
            row.status, row.error, row.finished_at = "failed", error, datetime.now(UTC)


@dataclass(frozen=True)
class Reprocessing:
    """What :func:`reprocess_jobs` did.

    Attributes
    ----------
    jobs : list of JobInfo
        The new queued jobs, one per stored upload of the robot.
    replaced_tests : tuple of int
        Tests deleted to be analysed again under the new plan (their jobs ingest them as
        new configurations).
    deleted_baselines : tuple of int
        Baselines made from replaced tests, deleted with them: set baselines again from the
        re-analysed healthy tests.
    """

    jobs: list[JobInfo]
    replaced_tests: tuple[int, ...] = ()
    deleted_baselines: tuple[int, ...] = ()


def stale_tests(store: Store, robot_id: str, plan: Mapping[str, Any]) -> list[TestSummary]:
    """The robot's stored tests of uploads (the service's: there is a file to analyse
    again) whose configuration under ``plan`` would differ from the one stored."""
    from jointscope.plan import configuration_key

    with Session(store.engine) as s:
        uploaded = set(s.scalars(select(JobRow.upload_sha256).where(
            JobRow.robot_id == robot_id)))
    return [t for t in service.tests(store, robot_id) if t.recording_sha256 in uploaded
            and configuration_key(t.excited_joint, t.posture, plan) != t.config_key]


def reprocess_jobs(store: Store, robot_id: str, replace_plan: Mapping[str, Any] | None = None
                   ) -> Reprocessing:
    """New queued jobs for every stored upload of a robot, each with the fields of its
    latest job (once what failed them is fixed, or after a change of plan).

    Without ``replace_plan``, uploads whose test is stored complete with that test. With it
    (the plan the workers now analyse with, :meth:`TestPlan.to_dict`), every stored test of
    these uploads analysed under another plan is deleted — with the baselines made from it
    — and its upload is analysed again as a new configuration. The job rows are written
    before anything is deleted, so a crash in between leaves them queued (the in-process
    worker resumes them; with Celery, run reprocess again)."""
    service.robot(store, robot_id)
    now = datetime.now(UTC)
    stale = {t.recording_sha256: t for t in stale_tests(store, robot_id, replace_plan)} \
        if replace_plan is not None else {}
    with Session(store.engine) as s, s.begin():
        latest: dict[str, JobRow] = {}
        for row in s.scalars(select(JobRow).where(JobRow.robot_id == robot_id)
                             .order_by(JobRow.created_at)):
            latest[row.upload_sha256] = row
        out = []
        for sha, old in latest.items():
            fields = IngestFields(old.robot_id, old.excited_joint, old.posture,
                                  old.recorded_at, old.new_config or sha in stale,
                                  json.loads(old.sensor_map) if old.sensor_map else None,
                                  old.sample_rate)
            row = _job_row(sha, fields, old.token_id, now)
            s.add(row)
            s.flush()
            upload = s.get(UploadRow, sha)
            out.append(_info(row, upload.filename if upload else ""))
    replaced, baselines = [], []
    for t in stale.values():
        gone = service.delete_test(store, t.id, with_baselines=True)
        replaced.append(t.id)
        baselines.extend(b.baseline.id for b in gone.baselines)
    return Reprocessing(out, tuple(replaced), tuple(baselines))


# -- processing (the worker's side) ------------------------------------------------------------


def process(store: Store, config: ServerConfig, job_id: str) -> JobInfo | None:
    """Run one job: parse, analyse, ingest; record the outcome or the error.

    Safe to call again for the same job (a redelivered message): a finished job is left as
    it is, a running one is run again and finds the test its first run stored. Returns the
    job (finished), None if there is no such job.
    """
    with Session(store.engine) as s, s.begin():
        row = s.get(JobRow, job_id)
        if row is None:
            log.warning("job %s: not in the database, skipped", job_id)
            return None
        if row.status in ("done", "failed"):
            finished = True  # delivered again after it finished: nothing to do
        else:
            finished = False
            row.status, row.attempts = "running", row.attempts + 1
            row.started_at = datetime.now(UTC)
        upload = s.get(UploadRow, row.upload_sha256)
        fields = IngestFields(row.robot_id, row.excited_joint, row.posture, row.recorded_at,
                              row.new_config,
                              json.loads(row.sensor_map) if row.sensor_map else None,
                              row.sample_rate)
        sha, suffix, filename = upload.sha256, upload.suffix, upload.filename
    if finished:
        return job(store, job_id)
    log.info("job %s: running (robot %s, upload %s)", job_id, fields.robot_id, sha[:12])
    if os.environ.get(PAUSE_ENV):
        time.sleep(float(os.environ[PAUSE_ENV]))
    path = upload_path(config.upload_dir, sha, suffix)
    try:
        outcome, duplicate = _ingest(store, config, path, sha, fields)
    except JointscopeError as exc:
        # The readers name the file they read: the uploader's name, not the server's path.
        message = str(exc).replace(str(path.absolute()), filename).replace(str(path), filename)
        message = safe_url_in(message, store.url)
        log.info("job %s: failed: %s", job_id, message)
        mark_failed(store, job_id, message)
        return job(store, job_id)
    except Exception:  # a bug, not the file: keep the worker alive and say where to look
        log.exception("job %s: internal error", job_id)
        mark_failed(store, job_id, "internal error while processing this file; the worker's "
                                   "log has the details (report it with the file)")
        return job(store, job_id)
    # Alerts before "done": a worker lost in between leaves the job to run again, and the
    # second run records what the first could not (recording them is idempotent).
    from jointscope.server import alerts

    alerts.on_ingest(store, config, outcome)
    result = {**outcome.to_dict(), "duplicate": duplicate}
    with Session(store.engine) as s, s.begin():
        row = s.get(JobRow, job_id)
        row.status, row.finished_at = "done", datetime.now(UTC)
        row.test_id, row.outcome, row.error = outcome.test, json.dumps(result), None
    log.info("job %s: done, test %s level %s", job_id, outcome.test, result["level"])
    return job(store, job_id)


def _ingest(store: Store, config: ServerConfig, path: Path, sha: str,
            fields: IngestFields) -> tuple[IngestOutcome, bool]:
    """The outcome of ingesting the upload, and whether its test was stored before."""
    from jointscope.analysis import analyze
    from jointscope.recording import Recording

    existing = service.test_of_recording(store, fields.robot_id, sha)
    if existing is not None and service.assessment(store, existing) is not None:
        return IngestOutcome(existing, fields.robot_id,
                             service.assessment(store, existing)), True
    try:
        data = path.read_bytes()
    except OSError:
        raise IngestError(f"the upload {sha[:12]}… is missing from the upload directory "
                          f"{config.upload_dir}; every server and worker must share it "
                          "(--upload-dir)") from None
    options = {"sample_rate": fields.sample_rate} if fields.sample_rate is not None else {}
    obj = io.read_untrusted(path, **options)
    if not isinstance(obj, Recording):
        raise IngestError("the file holds FRFs, not a recording of a test: upload the "
                          "recorded time series (excitation and responses)")
    result = analyze(obj, config.plan())
    try:
        return service.ingest_result(
            store, result, data, robot_id=fields.robot_id, new_config=fields.new_config,
            excited_joint=fields.excited_joint, posture=fields.posture,
            recorded_at=fields.recorded_at, sensor_map=fields.sensor_map,
            recording_in_database=False), False
    except StoreError:
        # Stored meanwhile by another run of this job (or another upload of the file), or
        # stored before without a baseline to assess it against: that test is the outcome.
        existing = service.test_of_recording(store, fields.robot_id, sha)
        if existing is None:
            raise
        return IngestOutcome(existing, fields.robot_id,
                             service.assessment(store, existing)), True


__all__ = ["STATUSES", "IngestFields", "JobInfo", "Reprocessing", "StoredUpload",
           "check_fields", "create_job", "job", "mark_failed", "process", "reprocess_jobs",
           "save_upload", "stale_tests", "unfinished_jobs", "upload_path"]
