"""The HTTP API of the fleet service (FastAPI), under ``/api/v1``.

Thin: every endpoint checks the caller's role, calls :mod:`jointscope.monitor.service` (or
:mod:`.jobs`, :mod:`.auth`) and returns its typed result's ``to_dict()``. Every error is JSON
``{"error": "..."}`` with a message a person can act on: 401 without a valid token, 403 for
a role that may not, 404, 409, 413 for an upload over the limit, 422 for a request whose
content cannot be used (nothing is stored then), 503 when the database or broker does not
answer. The OpenAPI description is at ``/api/v1/openapi.json``, its browser at
``/api/v1/docs``.

An upload is authenticated before its body is read: a caller without a token cannot make
the server write to its disk.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass
from typing import Annotated, Any, Literal
from urllib.parse import parse_qsl, urlencode

from fastapi import APIRouter, Depends, FastAPI, Query, Request, Security
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy.exc import DBAPIError
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException as StarletteHTTPException

from jointscope import __version__
from jointscope.config import parse_toml
from jointscope.errors import ConfigError, JointscopeError, StoreError
from jointscope.monitor import service
from jointscope.monitor.store import Store
from jointscope.robot import RobotSpec
from jointscope.server import alerts, auth, dashboard, events, export, jobs
from jointscope.server.auth import ADMINS, ENGINEERS, READERS, UPLOADERS, Principal
from jointscope.server.config import API_PREFIX, ServerConfig, safe_url_in
from jointscope.server.errors import (
    ApiError,
    BadRequest,
    Conflict,
    Forbidden,
    NotFound,
    TooLarge,
    Unauthenticated,
    Unavailable,
)
from jointscope.server.fields import PathId, RowId
from jointscope.server.queue import CeleryQueue, JobQueue, LocalWorker

log = logging.getLogger("jointscope.server")
access_log = logging.getLogger("jointscope.server.access")

PREFIX = API_PREFIX
#: Multipart overhead allowed on top of the upload limit (headers, the form's text fields).
_FORM_SLACK = 64 * 1024
#: The multipart fields of an upload besides the file.
UPLOAD_FIELDS = ("robot_id", "excited_joint", "posture_deg", "recorded_at", "new_config",
                 "sensor_map", "sample_rate")


@dataclass(frozen=True)
class Context:
    """What the endpoints share: the store, the settings, the job queue."""

    store: Store
    config: ServerConfig
    queue: JobQueue


# -- API schema --------------------------------------------------------------------------------


class ErrorOut(BaseModel):
    error: str = Field(description="What is wrong and what to do about it.")


class OutcomeOut(BaseModel):
    test: int
    robot: str
    level: str | None = Field(description="O, S, H or E; null while the test's "
                                          "configuration has no baseline.")
    located_joint: str | None
    fault_kind: str | None
    kind_by: str | None = Field(None, description="How the kind was read: 'signature' (the "
                                "model's library), 'harmonics' (model-free, the joint's own "
                                "test), or null.")
    score: float | None
    reassessed: bool
    duplicate: bool = Field(description="The file was stored already: this is its test.")


class JobOut(BaseModel):
    job: str
    status: Literal["queued", "running", "done", "failed"]
    robot: str
    sha256: str
    filename: str
    attempts: int
    created_at: str
    started_at: str | None
    finished_at: str | None
    outcome: OutcomeOut | None
    error: str | None


class BaselineIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    tests: list[RowId] | None = Field(None, description="Test ids; default: the last `last` "
                                                      "tests of the newest configuration.")
    last: int = Field(5, ge=2)
    note: str = Field("", max_length=2000, description="Why these tests (the audit log).")


class BaselineOut(BaseModel):
    robot: str
    baseline: int
    tests: list[int]


class TokenIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    role: Literal["robot", "viewer", "engineer", "admin"]
    robot: str | None = None
    name: str = Field("", max_length=128)


class TokenOut(BaseModel):
    id: int
    prefix: str
    role: str
    robot: str | None
    name: str
    created_at: str
    revoked_at: str | None


class NewTokenOut(TokenOut):
    token: str = Field(description="The token. Shown this once; only its hash is kept.")


class MeOut(BaseModel):
    token: int
    role: str
    robot: str | None
    name: str


_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorOut} for code in (401, 403, 404, 409, 422, 503)}

_UPLOAD_OPENAPI = {"requestBody": {"required": True, "content": {"multipart/form-data": {
    "schema": {"type": "object", "required": ["file"], "properties": {
        "file": {"type": "string", "format": "binary",
                 "description": "The recording, in any format jointscope reads (native HDF5, "
                                "MCAP, UFF, CSV/TSV/DAT table)."},
        "robot_id": {"type": "string", "description": "Default: a robot token's robot."},
        "excited_joint": {"type": "string"},
        "posture_deg": {"type": "number"},
        "recorded_at": {"type": "string", "description": "ISO 8601 (no zone: UTC) or now."},
        "new_config": {"type": "boolean", "default": False},
        "sensor_map": {"type": "string", "description": 'JSON: {"channel": "sensor"}'},
        "sample_rate": {"type": "number", "description": "[Hz], for a table without a "
                                                         "sidecar."}}}}}}}
_ROBOT_OPENAPI = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": {"type": "object"}},
    "application/toml": {"schema": {"type": "string"}}}}}


# -- authentication ----------------------------------------------------------------------------

_bearer = HTTPBearer(auto_error=False, scheme_name="token",
                     description="An API token: `Authorization: Bearer jst_…` "
                                 "(`jointscope token create`).")


def _principal(request: Request, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Security(_bearer)]) -> Principal:
    if credentials is None:
        raise Unauthenticated("no API token: send the header 'Authorization: Bearer TOKEN' "
                              "(an admin creates tokens with 'jointscope token create')")
    p = auth.verify(request.app.state.ctx.store, credentials.credentials)
    request.state.token_id = p.token_id  # for the access log: the id, never the token
    return p


def _role(allowed: frozenset[str], action: str) -> Callable[..., Principal]:
    def check(p: Annotated[Principal, Depends(_principal)]) -> Principal:
        if p.role not in allowed:
            raise Forbidden(f"a {p.role} token may not {action} (needs one of: "
                            f"{', '.join(r for r in auth.ROLES if r in allowed)})")
        return p

    return check


Anyone = Annotated[Principal, Depends(_principal)]
Reader = Annotated[Principal, Depends(_role(READERS, "read the fleet's data"))]
Uploader = Annotated[Principal, Depends(_role(UPLOADERS, "upload tests"))]
Engineer = Annotated[Principal, Depends(_role(ENGINEERS, "set baselines"))]
Admin = Annotated[Principal, Depends(_role(ADMINS, "manage robots and tokens"))]
Maintainer = Annotated[Principal, Depends(_role(
    ENGINEERS, "acknowledge alerts, record repairs or read the audit log"))]


# -- helpers -----------------------------------------------------------------------------------


def _ctx(request: Request) -> Context:
    return request.app.state.ctx


def _robot(store: Store, robot_id: str) -> RobotSpec:
    try:
        return service.robot(store, robot_id)
    except StoreError as exc:
        raise NotFound(str(exc)) from None


def _test(store: Store, test_id: int):
    try:
        return service.test_summary(store, test_id)
    except StoreError:
        raise NotFound(f"no test {test_id}") from None


def _spec_from_body(body: bytes, content_type: str) -> RobotSpec:
    """A robot spec from a JSON object or TOML text (as in the spec files)."""
    try:
        text = body.decode()
    except UnicodeDecodeError:
        raise BadRequest("the robot spec must be UTF-8 text (JSON or TOML)") from None
    if not text.strip():
        raise BadRequest("send the robot spec as the request body (JSON or TOML)")
    if "json" in content_type:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise BadRequest(f"the robot spec is not valid JSON: {exc}") from None
    else:
        try:
            data = parse_toml(text, "robot spec")
        except ConfigError as exc:
            raise BadRequest(f"{exc}; or send JSON with Content-Type: application/json") \
                from None
    if not isinstance(data, dict):
        raise BadRequest("the robot spec must be an object (id, model, joints, sensors)")
    return RobotSpec.from_dict(data)  # ConfigError naming the key → 422


def _form_bool(name: str, value: str) -> bool:
    v = value.strip().lower()
    if v in ("1", "true", "yes", "on"):
        return True
    if v in ("", "0", "false", "no", "off"):
        return False
    raise BadRequest(f"field {name!r} must be true or false, got {value!r}")


def _form_float(name: str, value: str | None) -> float | None:
    if value is None or not value.strip():
        return None
    try:
        x = float(value)
    except ValueError:
        raise BadRequest(f"field {name!r} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise BadRequest(f"field {name!r} must be a finite number, got {value!r}")
    return x


def _upload_fields(p: Principal, form: dict[str, str]) -> jobs.IngestFields:
    """The ingest fields of an upload's form; a robot token uploads for its robot only."""
    robot_id = form.get("robot_id") or None
    if p.role == "robot":
        if robot_id is not None and robot_id != p.robot:
            raise Forbidden(f"this token uploads for robot {p.robot!r} only, not "
                            f"{robot_id!r}")
        robot_id = p.robot
    if robot_id is None:
        raise BadRequest("field 'robot_id' is required: which robot is the test of?")
    sensor_map = None
    if form.get("sensor_map"):
        try:
            sensor_map = json.loads(form["sensor_map"])
        except json.JSONDecodeError:
            sensor_map = None
        if not (isinstance(sensor_map, dict) and all(
                isinstance(k, str) and isinstance(v, str) for k, v in sensor_map.items())):
            raise BadRequest('field \'sensor_map\' must be a JSON object of channel names to '
                             'sensor names, e.g. {"acc1": "A"}')
    return jobs.IngestFields(
        robot_id=robot_id, excited_joint=form.get("excited_joint") or None,
        posture=_form_float("posture_deg", form.get("posture_deg")),
        recorded_at=form.get("recorded_at") or None,
        new_config=_form_bool("new_config", form.get("new_config", "")),
        sensor_map=sensor_map, sample_rate=_form_float("sample_rate", form.get("sample_rate")))


def _accept_upload(ctx: Context, p: Principal, form: dict[str, str],
                   file: UploadFile) -> jobs.JobInfo:
    """Check, store, record and queue an upload (in a worker thread: it does file I/O)."""
    fields = jobs.check_fields(ctx.store, _upload_fields(p, form))
    stored = jobs.save_upload(ctx.config.upload_dir, file.file, file.filename or "upload",
                              ctx.config.max_upload_bytes)
    info = jobs.create_job(ctx.store, stored, fields, p.token_id)
    try:
        ctx.queue.submit(info.id)
    except Unavailable as exc:
        jobs.mark_failed(ctx.store, info.id, str(exc))
        raise
    return info


# -- the routes --------------------------------------------------------------------------------


def _routes() -> APIRouter:
    r = APIRouter(responses=_ERRORS)

    @r.get("/health", tags=["service"], responses={200: {"content": {"application/json": {
        "example": {"status": "ok", "version": __version__}}}}})
    def health(request: Request) -> dict[str, str]:
        """Liveness and database check (no token needed)."""
        try:
            _ctx(request).store.revision()
        except StoreError as exc:  # the details (a URL) are for the log, not for anyone
            log.error("health: %s", safe_url_in(str(exc), _ctx(request).store.url))
            raise Unavailable("the database does not answer") from None
        return {"status": "ok", "version": __version__}

    @r.get("/me", tags=["tokens"], response_model=MeOut)
    def me(p: Anyone) -> MeOut:
        """The token's own role and robot."""
        return MeOut(token=p.token_id, role=p.role, robot=p.robot, name=p.name)

    # robots

    @r.post("/robots", tags=["robots"], status_code=201, openapi_extra=_ROBOT_OPENAPI)
    async def add_robot(request: Request, p: Admin) -> dict[str, Any]:
        """Register a robot from its spec (the robot spec file's layout, JSON or TOML)."""
        spec = _spec_from_body(await request.body(), request.headers.get("content-type", ""))

        def add() -> None:
            if spec.id in service.robot_ids(_ctx(request).store):
                raise Conflict(f"robot {spec.id!r} is already registered")
            try:
                service.add_robot(_ctx(request).store, spec)
            except StoreError as exc:  # registered meanwhile by another request
                raise Conflict(str(exc)) from None

        await run_in_threadpool(add)
        return spec.to_dict()

    @r.get("/robots", tags=["robots"])
    def list_robots(request: Request, p: Reader) -> dict[str, Any]:
        """The registered robots, their joints, sensors and number of tests."""
        return {"robots": [r.to_dict() for r in service.robot_listing(_ctx(request).store)]}

    @r.get("/robots/{robot_id}", tags=["robots"])
    def get_robot(request: Request, robot_id: str, p: Reader) -> dict[str, Any]:
        """A robot's spec."""
        return _robot(_ctx(request).store, robot_id).to_dict()

    @r.get("/robots/{robot_id}/status", tags=["condition"])
    def robot_status(request: Request, robot_id: str, p: Reader) -> dict[str, Any]:
        """The latest condition of each of the robot's test configurations."""
        store = _ctx(request).store
        _robot(store, robot_id)
        return {"status": [row.to_dict() for row in service.status(store, robot_id)]}

    @r.get("/robots/{robot_id}/tests", tags=["tests"])
    def robot_tests(request: Request, robot_id: str, p: Reader) -> dict[str, Any]:
        """The robot's stored tests in recording order."""
        store = _ctx(request).store
        _robot(store, robot_id)
        return {"tests": [t.to_dict() for t in service.tests(store, robot_id)]}

    @r.get("/robots/{robot_id}/assessments", tags=["condition"])
    def robot_assessments(request: Request, robot_id: str, p: Reader) -> dict[str, Any]:
        """Every assessment of the robot's tests, in recording order."""
        store = _ctx(request).store
        _robot(store, robot_id)
        return {"assessments": [a.to_dict() for a in service.assessments(store, robot_id)]}

    @r.get("/robots/{robot_id}/history", tags=["condition"], responses={200: {"content": {
        "application/json": {}, "text/csv": {}, "application/vnd.apache.parquet": {}}}})
    def robot_history(request: Request, robot_id: str, p: Reader,
                      sensor: Annotated[str, Query(description="Sensor name, e.g. C.")],
                      indicator: Annotated[str, Query(description="e.g. rms_ratio:0-30")
                                           ] = "rms_ratio:0-30",
                      format: Annotated[Literal["json", "csv", "parquet"], Query()] = "json",
                      ) -> Any:
        """One indicator at one sensor over the robot's tests, with z-scores against each
        test's baseline; ``format=csv`` or ``parquet`` for a file."""
        store = _ctx(request).store
        _robot(store, robot_id)
        points = service.indicator_history(store, robot_id, sensor, indicator)
        name = f"{robot_id}-{sensor}-{indicator.replace(':', '_')}"
        if format == "csv":
            return Response(export.history_csv(points), media_type="text/csv",
                            headers={"Content-Disposition": f'attachment; filename="{name}.csv"'})
        if format == "parquet":
            return Response(export.history_parquet(points, robot=robot_id, sensor=sensor,
                                                   indicator=indicator),
                            media_type="application/vnd.apache.parquet",
                            headers={"Content-Disposition":
                                     f'attachment; filename="{name}.parquet"'})
        tr = service.indicator_trend(store, robot_id, sensor, indicator)
        return {"robot": robot_id, "sensor": sensor, "indicator": indicator,
                "tests": [pt.to_dict() for pt in points],
                "trend": None if tr is None else tr.to_dict()}

    @r.post("/robots/{robot_id}/baseline", tags=["condition"], status_code=201,
            response_model=BaselineOut)
    def set_baseline(request: Request, robot_id: str, body: BaselineIn,
                     p: Engineer) -> BaselineOut:
        """Make the baseline of a configuration from healthy tests (default: the last 5 of
        the newest configuration); tests waiting for it are assessed."""
        store = _ctx(request).store
        _robot(store, robot_id)
        try:
            bid = service.set_baseline(store, robot_id, body.tests, last=body.last,
                                       by=events.by_token(p), note=body.note)
        except StoreError as exc:
            raise BadRequest(str(exc)) from None
        # The baseline's tests: those given, else the newest configuration's last ones.
        anchor = body.tests[0] if body.tests else service.tests(store, robot_id)[-1].id
        members = service.baseline_tests(store, anchor)
        return BaselineOut(robot=robot_id, baseline=bid, tests=members)

    # tests and jobs

    @r.post("/tests", tags=["tests"], status_code=202, response_model=JobOut,
            openapi_extra=_UPLOAD_OPENAPI, responses={413: {"model": ErrorOut}})
    async def upload_test(request: Request, response: Response, p: Uploader) -> JobOut:
        """Upload a recording (multipart) with the ingest contract's fields; answers 202
        with a job to poll at ``/jobs/{id}``. The same file uploaded again is the same
        test: its job completes with the stored test."""
        limit = _ctx(request).config.max_upload_bytes
        try:
            # A few fields more than there are, so an unknown one is named below.
            form = await request.form(max_files=1, max_fields=len(UPLOAD_FIELDS) + 4,
                                      max_part_size=64 * 1024)
        except StarletteHTTPException as exc:  # Starlette's 400 for a malformed form
            raise BadRequest(f"the upload is not a well-formed multipart form: "
                             f"{exc.detail}") from None
        try:
            unknown = sorted(k for k in form if k not in (*UPLOAD_FIELDS, "file"))
            if unknown:
                raise BadRequest(f"unknown upload fields {', '.join(map(repr, unknown))}; "
                                 f"the fields are file, {', '.join(UPLOAD_FIELDS)}")
            file = form.get("file")
            if not isinstance(file, UploadFile):
                raise BadRequest("send the recording as the multipart file field 'file'")
            if file.size is not None and file.size > limit:
                raise TooLarge(f"the file is larger than the server's limit of {limit} bytes")
            text = {k: v for k, v in form.items() if isinstance(v, str)}
            info = await run_in_threadpool(_accept_upload, _ctx(request), p, text, file)
        finally:
            await form.close()
        response.headers["Location"] = f"{PREFIX}/jobs/{info.id}"
        return JobOut(**info.to_dict())

    @r.get("/jobs/{job_id}", tags=["tests"], response_model=JobOut)
    def get_job(request: Request, job_id: str, p: Anyone) -> JobOut:
        """A job's state and, once done, its outcome (test, level, joint, kind) or error."""
        if p.role not in READERS and p.role != "robot":
            raise Forbidden(f"a {p.role} token may not read jobs")
        info = jobs.job(_ctx(request).store, job_id)
        if p.role == "robot" and info.robot != p.robot:
            raise Forbidden(f"this token reads the jobs of robot {p.robot!r} only")
        return JobOut(**info.to_dict())

    @r.get("/tests/{test_id}", tags=["tests"])
    def get_test(request: Request, test_id: PathId, p: Reader) -> dict[str, Any]:
        """A stored test's summary: identity, configuration, plan, metadata, warnings."""
        return _test(_ctx(request).store, test_id).to_dict()

    @r.get("/tests/{test_id}/assessment", tags=["condition"])
    def get_assessment(request: Request, test_id: PathId, p: Reader) -> dict[str, Any]:
        """A test's assessment: level, score, located joint and fault kind, per-sensor
        scores, trend."""
        store = _ctx(request).store
        t = _test(store, test_id)
        a = service.assessment(store, test_id)
        if a is None:
            raise NotFound(f"test {test_id} has no assessment yet: its configuration has no "
                           f"baseline (set one: POST {PREFIX}/robots/{t.robot}/baseline)")
        return a.to_dict()

    @r.get("/status", tags=["condition"])
    def fleet_status(request: Request, p: Reader) -> dict[str, Any]:
        """The latest condition of every robot's test configurations."""
        return {"status": [row.to_dict() for row in service.status(_ctx(request).store)]}

    @r.get("/alerts", tags=["condition"])
    def list_alerts(request: Request, p: Reader,
                    robot: Annotated[str | None, Query(description="Only this robot's.")] = None,
                    limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> dict[str, Any]:
        """The newest alerts (changes of a configuration's level) and their delivery."""
        return {"alerts": alerts.list_alerts(_ctx(request).store, robot, limit)}

    # tokens

    @r.post("/tokens", tags=["tokens"], status_code=201, response_model=NewTokenOut)
    def create_token(request: Request, body: TokenIn, p: Admin) -> NewTokenOut:
        """Create a token; the answer holds it, once."""
        store = _ctx(request).store
        if body.robot:
            _robot(store, body.robot)
        new = auth.create_token(store, body.role, body.robot, body.name)
        return NewTokenOut(**new.info.to_dict(), token=new.token)

    @r.get("/tokens", tags=["tokens"])
    def list_tokens(request: Request, p: Admin) -> dict[str, list[TokenOut]]:
        """Every token (prefix, role, robot, name; never the token)."""
        return {"tokens": [TokenOut(**t.to_dict())
                           for t in auth.list_tokens(_ctx(request).store)]}

    @r.delete("/tokens/{token_id}", tags=["tokens"], response_model=TokenOut)
    def revoke_token(request: Request, token_id: PathId, p: Admin) -> TokenOut:
        """Revoke a token, at once."""
        try:
            return TokenOut(**auth.revoke_token(_ctx(request).store, token_id).to_dict())
        except StoreError as exc:
            raise NotFound(str(exc)) from None

    return r


# -- errors ------------------------------------------------------------------------------------


def _error(status: int, message: str, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers=headers)


def _install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def api_error(request: Request, exc: ApiError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None
        return _error(exc.status, str(exc), headers)

    @app.exception_handler(StoreError)
    async def store_error(request: Request, exc: StoreError) -> JSONResponse:
        message = safe_url_in(str(exc), _ctx(request).store.url)
        # The store says "cannot reach" when the database does not answer.
        if "cannot reach" in message:
            log.error("database: %s", message)
            return _error(503, "the database does not answer; try again shortly")
        return _error(409, message)

    @app.exception_handler(JointscopeError)
    async def bad_content(request: Request, exc: JointscopeError) -> JSONResponse:
        return _error(422, str(exc))  # ConfigError, IngestError, FormatError: the request's

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        parts = []
        for e in exc.errors():
            where, *name = [str(x) for x in e.get("loc", ())] or ["request"]
            what = f"{where} field {'.'.join(name)!r}" if name else f"the {where}"
            parts.append(f"{what}: {e.get('msg', 'invalid')}")
        return _error(422, "; ".join(parts) or "invalid request")

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 404:
            message = (f"no such endpoint: {request.method} {request.url.path} (the API is "
                       f"under {PREFIX}; see {PREFIX}/docs)")
        elif exc.status_code == 405:
            message = f"{request.url.path} does not take {request.method}"
        else:
            message = str(exc.detail)
        return _error(exc.status_code, message, getattr(exc, "headers", None))

    @app.exception_handler(DBAPIError)
    async def db_down(request: Request, exc: DBAPIError) -> JSONResponse:
        log.error("database error: %s", exc.__class__.__name__)
        return _error(503, "the database does not answer; try again shortly")

    @app.exception_handler(Exception)
    async def internal(request: Request, exc: Exception) -> JSONResponse:
        log.exception("internal error in %s %s", request.method, request.url.path)
        return _error(500, "internal error; the server's log has the details")


# -- the guard: size limit and access log ------------------------------------------------------

_SECRET_KEYS = ("token", "key", "secret", "password", "auth", "signature")


def _safe_query(query: bytes) -> str:
    """The query string for the log, with values of secret-looking keys replaced."""
    if not query:
        return ""
    pairs = [(k, "***" if any(s in k.lower() for s in _SECRET_KEYS) else v)
             for k, v in parse_qsl(query.decode("latin-1"), keep_blank_values=True)]
    return "?" + urlencode(pairs, safe="*")


class Guard:
    """ASGI middleware: refuse bodies over the limit (413, before reading them when the
    length is declared) and log each request without secrets — method, path, the query
    with secret-looking values masked, status, time and the token's id; never a header."""

    def __init__(self, app: Any, max_body: int) -> None:
        self.app, self.max_body = app, max_body

    async def __call__(self, scope: dict, receive: Callable, send: Callable) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = [0]

        async def send_logged(message: dict) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            length = dict(scope.get("headers") or []).get(b"content-length")
            if length is not None and length.isdigit() and int(length) > self.max_body:
                await _error(413, f"the request is larger than the server's limit of "
                                  f"{self.max_body - _FORM_SLACK} bytes for an upload"
                             )(scope, receive, send_logged)
                return
            received = 0

            async def receive_limited() -> dict:
                nonlocal received
                message = await receive()
                if message["type"] == "http.request":
                    received += len(message.get("body", b""))
                    if received > self.max_body:
                        raise TooLarge(f"the request is larger than the server's limit of "
                                       f"{self.max_body - _FORM_SLACK} bytes for an upload")
                return message

            await self.app(scope, receive_limited, send_logged)
        finally:
            token = (scope.get("state") or {}).get("token_id")
            client = (scope.get("client") or ("-",))[0]
            access_log.info("%s %s %s%s %d %.0fms token=%s", client, scope["method"],
                            scope["path"], _safe_query(scope.get("query_string", b"")),
                            status[0] or 500, 1000 * (time.perf_counter() - start),
                            "-" if token is None else token)


# -- the application ---------------------------------------------------------------------------


def create_app(config: ServerConfig | None = None, *, queue: JobQueue | None = None,
               store: Store | None = None) -> FastAPI:
    """The API application of a deployment.

    Parameters
    ----------
    config : ServerConfig, optional
        Default: from the environment (:meth:`ServerConfig.from_env`).
    queue : JobQueue, optional
        Where uploads' jobs go; default: Celery if ``config.broker_url`` is set, else an
        in-process worker, started and stopped with the application.
    store : Store, optional
        Default: ``config.db_url``'s.

    Raises
    ------
    StoreError
        The database is unreachable or its schema is not this version's (run
        ``jointscope db upgrade``).
    """
    config = config or ServerConfig.from_env()
    store = store or service.open_store(config.db_url)
    store.check_schema()
    config.plan()  # a bad --plan fails now, not in every job
    if queue is None:
        queue = CeleryQueue(config) if config.broker_url else LocalWorker(store, config)
    ctx = Context(store, config, queue)

    dispatcher = alerts.Dispatcher(store, config)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        await run_in_threadpool(ctx.queue.start)
        dispatcher.start()
        try:
            yield
        finally:
            dispatcher.stop()
            await run_in_threadpool(ctx.queue.stop)

    app = FastAPI(title="jointscope fleet service", version=__version__,
                  description="Predictive maintenance of robot joint drives: upload tests, "
                              "read the fleet's condition. Every endpoint but /health needs "
                              "an API token.",
                  lifespan=lifespan, openapi_url=f"{PREFIX}/openapi.json",
                  docs_url=f"{PREFIX}/docs", redoc_url=None)
    app.state.ctx = ctx
    _install_error_handlers(app)
    app.include_router(_routes(), prefix=PREFIX)
    app.include_router(events.api_routes(Reader, Maintainer, BadRequest, NotFound),
                       prefix=PREFIX, responses=_ERRORS)
    app.include_router(events.dashboard_routes())  # acknowledge, repair, /audit
    app.include_router(dashboard.routes())  # the pages for people: /login, /fleet, …
    app.add_middleware(Guard, max_body=config.max_upload_bytes + _FORM_SLACK)
    return app


__all__ = ["PREFIX", "Context", "Guard", "create_app"]
