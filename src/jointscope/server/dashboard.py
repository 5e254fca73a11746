"""The fleet service's dashboard: server-rendered pages (Jinja2) for people who sign in.

Pages: ``/login``, ``/fleet`` (every robot's worst level, a sparkline of its score; filter
by level, cell and overdue tests; sort), ``/robots/{id}`` (verdict, what to do, per
configuration the score trend and chain figures, history, baselines, the open alert; the
baseline, acknowledge and repair forms for engineers; the robot's audit log),
``/tests/{id}`` (a test: its report's figures and tables, warnings, downloads of the raw
upload and of the FRFs as UFF 58), ``/tests/{id}/report`` (the HTML report), ``/alerts``
(open alerts by level and age, acknowledged or not; closed ones; deliveries), ``/audit``
(engineers). They work without JavaScript and load nothing from elsewhere: one style sheet
and one small script served by the app (``/dashboard.css``, ``/dashboard.js``: it polls
``/live.json`` and refreshes the page's content in place when a new assessment or event
lands), the figures embedded as PNG.

Sign-in is by local user accounts (:mod:`.users`, ``jointscope user add``); the session
cookie is HttpOnly, SameSite=Lax, and Secure when the request came over https (behind a
reverse proxy: run uvicorn with ``--proxy-headers``, or set ``JOINTSCOPE_SECURE_COOKIES=1``).
Every form carries a CSRF token checked by the server (the session's; before sign-in, a
token bound to a short-lived cookie); a post without it gets 403. Roles are checked by the
server for every post: a viewer's baseline post gets 403 whether or not the form was shown.

The API (``/api/v1``) is unchanged: it takes API tokens only, never the session cookie, so
machines keep working and no API call can be forged from a browser.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import secrets
import tempfile
import threading
from collections import OrderedDict
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from urllib.parse import quote, urlencode, urlsplit

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from markupsafe import Markup, escape
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from jointscope.errors import JointscopeError, StoreError
from jointscope.monitor import service
from jointscope.monitor.assess import LEVEL_TEXT, LEVELS
from jointscope.monitor.results import Assessment, verdict
from jointscope.monitor.schema import AssessmentRow, MaintenanceEventRow, TestRow
from jointscope.server import alerts, jobs, users
from jointscope.server.auth import ENGINEERS
from jointscope.server.fields import ROW_ID_MAX

log = logging.getLogger("jointscope.server.dashboard")

TEMPLATES = Path(__file__).with_name("templates")
SESSION_COOKIE = "jst_session"
LOGIN_COOKIE = "jst_login_csrf"
_PAGE_CSP = ("default-src 'none'; style-src 'self'; img-src 'self' data:; form-action 'self'; "
             "script-src 'self'; connect-src 'self'; frame-src 'self'; "
             "frame-ancestors 'none'; base-uri 'none'")
_REPORT_CSP = ("default-src 'none'; style-src 'unsafe-inline'; img-src data:; "
               "form-action 'none'; frame-ancestors 'self'; base-uri 'none'")
#: Filter values of the fleet page: a level, "HE" (H or E: act now), or "none" for robots
#: without an assessment.
FILTERS = (*LEVELS, "HE", "none")
#: Sort orders of the fleet page.
SORTS = {"level": "worst level first", "robot": "robot", "last_test": "oldest test first",
         "alarm": "soonest alarm first", "cell": "cell, then worst level"}
#: Tests in a fleet sparkline.
SPARK_TESTS = 20
#: How often the script asks /live.json whether anything changed [s].
LIVE_SECONDS = 5
_SEVERITY = {lv: i for i, lv in enumerate(LEVELS)}

_env = None


def _templates():
    global _env
    if _env is None:
        from jinja2 import Environment, FileSystemLoader, StrictUndefined

        _env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=True,
                           undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
        _env.globals.update(level_text=LEVEL_TEXT, levels=LEVELS)
        _env.filters.update(days=_days, when=_when, num=_num, age=_age, span=_span)
    return _env


# -- formatting --------------------------------------------------------------------------------


def _days(d: float | None) -> str:
    if d is None:
        return "—"
    if d <= 0:
        return "now (past alarm)"
    return f"{d:.0f} days" if d >= 2 else f"{d:.1f} days"


def _when(t: Any) -> str:
    if t is None:
        return "—"
    if isinstance(t, str):
        try:
            t = datetime.fromisoformat(t)
        except ValueError:
            return t
    if t.tzinfo is not None:
        t = t.astimezone(UTC)
    return t.strftime("%Y-%m-%d %H:%M")  # the pages say: times in UTC


def _span(r: tuple[float, float] | None) -> str:
    """The range of a projection (its trend's 25th–75th percentile slopes), e.g. "8–20 d"."""
    if r is None or not math.isfinite(r[0]) or r[0] <= 0:
        return ""
    if not math.isfinite(r[1]):
        return f"{r[0]:.0f} d or later"
    return f"{r[0]:.0f}–{r[1]:.0f} d"


def _age(d: float) -> str:
    if d < 1:
        return f"{d * 24:.0f} h"
    return f"{d:.0f} days" if d >= 2 else f"{d:.1f} days"


def _num(x: float | None, digits: int = 2) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


# -- responses ---------------------------------------------------------------------------------


def _headers(csp: str = _PAGE_CSP) -> dict[str, str]:
    return {"Content-Security-Policy": csp, "X-Content-Type-Options": "nosniff",
            "Referrer-Policy": "same-origin", "Cache-Control": "no-store",
            "X-Frame-Options": "SAMEORIGIN" if csp is _REPORT_CSP else "DENY"}


def _page(request: Request, template: str, status: int = 200,
          me: users.SignedIn | None = None, **context: Any) -> HTMLResponse:
    try:
        env = _templates()
    except ImportError:  # the server extra without the report extra
        return HTMLResponse("The dashboard needs Jinja2 on the server: pip install "
                            "'jointscope[report]'", status_code=503,
                            headers={**_headers(), "Content-Type": "text/plain; charset=utf-8"})
    context.setdefault("live", False)
    html = env.get_template(template).render(me=me, path=request.url.path,
                                             live_seconds=LIVE_SECONDS, **context)
    return HTMLResponse(html, status_code=status, headers=_headers())


def _refuse(request: Request, status: int, message: str,
            me: users.SignedIn | None = None) -> HTMLResponse:
    titles = {400: "Cannot do that", 401: "Sign in first", 403: "Not allowed",
              404: "Not found", 409: "Not available", 503: "Unavailable"}
    return _page(request, "error.html.j2", status, me=me,
                 title=titles.get(status, "Error"), message=message, code=status)


def _secure(request: Request) -> bool:
    """Mark cookies Secure: the request came over https (uvicorn --proxy-headers turns a
    trusted proxy's X-Forwarded-Proto into the scheme), or the deployment says so."""
    forced = os.environ.get("JOINTSCOPE_SECURE_COOKIES", "").strip().lower()
    return request.url.scheme == "https" or forced in ("1", "true", "yes", "on")


def _store(request: Request):
    return request.app.state.ctx.store


def _me(request: Request) -> users.SignedIn | None:
    return users.session_user(_store(request), request.cookies.get(SESSION_COOKIE))


def _to_login(request: Request) -> RedirectResponse:
    target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
    return RedirectResponse(f"/login?next={quote(target, safe='')}", status_code=303)


def _safe_next(value: str | None) -> str:
    """Where to go after sign-in: a path of this site only (no open redirect)."""
    if (value and value.startswith("/") and "\\" not in value
            and not any(ord(c) < 0x20 or ord(c) == 0x7f for c in value)):
        parts = urlsplit(value)
        if not parts.scheme and not parts.netloc and not value.startswith("//"):
            return value
    return "/fleet"


async def _form(request: Request) -> dict[str, Any]:
    async with request.form(max_files=0, max_fields=2000, max_part_size=64 * 1024) as form:
        return {k: (form.getlist(k) if k == "test" else form.get(k)) for k in form}


# -- what the pages show -----------------------------------------------------------------------


def _aware(t: datetime) -> datetime:
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


def sparkline(scores: list[float], levels: list[str], alert: float, alarm: float,
              width: int = 120, height: int = 30) -> Markup:
    """An inline SVG of a score series with the alert and alarm limits (server-rendered,
    no script): the line in the latest level's colour, a dot per test, a text equivalent
    for screen readers."""
    if not scores:
        return Markup('<span class="spark-none">—</span>')
    top = max(max(scores), alarm) * 1.1 or 1.0
    n = len(scores)
    pad = 3

    def x(i: int) -> float:
        return pad + (width - 2 * pad) * (i / (n - 1) if n > 1 else 0.5)

    def y(v: float) -> float:
        return height - pad - (height - 2 * pad) * min(max(v, 0.0), top) / top

    points = " ".join(f"{x(i):.1f},{y(v):.1f}" for i, v in enumerate(scores))
    label = (f"score of the last {n} test{'s' if n != 1 else ''}: "
             f"{', '.join(f'{v:.1f}' for v in scores[-5:])}"
             f"{' (the last five)' if n > 5 else ''}; alert limit {alert:g}, alarm {alarm:g}")
    colour = _LEVEL_COLOUR.get(levels[-1], "#5b6470")
    dots = "".join(f'<circle cx="{x(i):.1f}" cy="{y(v):.1f}" r="1.8" fill="'
                   f'{_LEVEL_COLOUR.get(lv, "#5b6470")}"/>'
                   for i, (v, lv) in enumerate(zip(scores, levels, strict=True)))
    svg = (f'<svg class="spark" width="{width}" height="{height}" viewBox="0 0 {width} '
           f'{height}" role="img" aria-label="{escape(label)}"><title>{escape(label)}</title>'
           f'<line x1="0" x2="{width}" y1="{y(alert):.1f}" y2="{y(alert):.1f}" '
           f'stroke="#8a5a00" stroke-dasharray="2 2" stroke-width="1"/>'
           f'<line x1="0" x2="{width}" y1="{y(alarm):.1f}" y2="{y(alarm):.1f}" '
           f'stroke="#b00020" stroke-dasharray="2 2" stroke-width="1"/>'
           f'<polyline points="{points}" fill="none" stroke="{colour}" stroke-width="1.6"/>'
           f'{dots}</svg>')
    return Markup(svg)


_LEVEL_COLOUR = {"O": "#1d6b34", "S": "#8a5a00", "H": "#b23c00", "E": "#b00020"}


def _reports(request: Request, me: Any) -> Any:
    """:mod:`jointscope.report.html`, or the 503 page when the server lacks the extra."""
    try:
        from jointscope.report import html
    except ImportError:
        return _refuse(request, 503, "the reports need the 'report' extra on the server "
                                     "(pip install 'jointscope[report]')", me)
    return html


def _test_request(request: Request, test_id: int) -> tuple[Any, Any, Any] | Response:
    """Who asks, the store and the test's summary for a page about one test — or the
    answer instead: the sign-in page, or 404 for a test that is not there (an id beyond
    the database's range included, which the driver would refuse with an error)."""
    me = _me(request)
    if me is None:
        return _to_login(request)
    store = _store(request)
    try:
        if not 1 <= test_id <= ROW_ID_MAX:
            raise StoreError(f"no test {test_id}")
        return me, store, service.test_summary(store, test_id)
    except StoreError:
        return _refuse(request, 404, f"no test {test_id}", me)


def fleet_rows(store, now: datetime | None = None) -> list[dict[str, Any]]:
    """Per robot: its verdict (worst level, joint, kind, days to alarm), cell, last test,
    whether it is overdue (no test for longer than its schedule), repairs awaiting a
    baseline, and the sparkline of its score (the configuration behind the verdict)."""
    now = now or datetime.now(UTC)
    status: dict[str, list] = {rid: [] for rid in service.robot_ids(store)}
    for row in service.status(store):
        status.setdefault(row.robot, []).append(row)
    out = []
    for rid, rows in status.items():
        spec = service.robot(store, rid)
        v = verdict([r.assessment for r in rows if r.assessment is not None])
        tests = service.tests(store, rid)
        last = max((_aware(t.recorded_at) for t in tests), default=None)
        key = None
        if v.assessment is not None:
            key = next((t.config_key for t in tests if t.id == v.assessment.test), None)
        elif tests:
            key = tests[-1].config_key
        history = service.assessments(store, rid, key)[-SPARK_TESTS:] if key else []
        limits = history[-1].limits if history else None
        since = None if last is None else (now - last).total_seconds() / 86400
        rising = [r.assessment for r in rows if r.assessment is not None
                  and r.assessment.to_alarm_days is not None]
        soonest = min(rising, key=lambda a: a.to_alarm_days, default=None)
        span = None if soonest is None or soonest.trend is None \
            else soonest.trend.to_alarm_range
        out.append({"id": rid, "model": spec.model, "cell": spec.cell, "level": v.level,
                    "joint": v.joint, "kind": v.kind, "to_alarm_days": v.to_alarm_days,
                    "to_alarm_range": span,
                    "action": v.action, "tests": len(tests), "configs": len(rows),
                    "last_test": last, "days_since": since, "schedule": spec.schedule,
                    "overdue": since is None or since > spec.schedule,
                    "repaired": [r.excited_joint for r in rows if r.repaired_at],
                    "spark": sparkline([a.score for a in history], [a.level for a in history],
                                       limits.alert if limits else 3.0,
                                       limits.alarm if limits else 6.0)})
    out.sort(key=lambda r: (-_SEVERITY.get(r["level"], -1), r["id"]))
    return out


def sort_rows(rows: list[dict[str, Any]], order: str) -> list[dict[str, Any]]:
    """The fleet's rows in one of :data:`SORTS`' orders (ties: worst level, then id)."""
    worst = {id(r): (-_SEVERITY.get(r["level"], -1), r["id"]) for r in rows}
    keys = {"level": lambda r: worst[id(r)],
            "robot": lambda r: r["id"],
            "last_test": lambda r: (r["last_test"] or datetime.min.replace(tzinfo=UTC),
                                    r["id"]),
            "alarm": lambda r: (r["to_alarm_days"] if r["to_alarm_days"] is not None
                                else math.inf, worst[id(r)]),
            "cell": lambda r: (r["cell"] == "", r["cell"], worst[id(r)])}
    return sorted(rows, key=keys[order])


class _FigureCache:
    """The robot page's figures, rendered once per state of a configuration's history
    (matplotlib takes a few hundred ms a figure)."""

    def __init__(self, size: int = 64) -> None:
        self.size, self._items, self._lock = size, OrderedDict(), threading.Lock()

    def get(self, key: tuple, make):
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = make()
        with self._lock:
            self._items[key] = value
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return value


_figures = _FigureCache()


def config_figures(store, robot_id: str, key: str,
                   history: list[Assessment]) -> dict[str, Any] | None:
    """The score trend (limits, projection) and the chain figure of a configuration's
    latest assessment, as in the reports (jointscope.report); None without the report
    extra or without an assessed test."""
    if not history:
        return None
    try:
        from jointscope.report.html import _chain_figure, _Figures, _trend_figure
    except ImportError:
        return None
    latest = history[-1]
    cache_key = (store.url, robot_id, key, len(history), latest.test, latest.level,
                 round(latest.score, 6))

    def make() -> dict[str, Any]:
        render = _Figures()
        return {"trend": _trend_figure(render, history, f"{robot_id}: "
                                                        f"{latest.excited_joint} excitation"),
                "chain": _chain_figure(render, latest)}

    return _figures.get(cache_key, make)


def robot_view(store, robot_id: str) -> dict[str, Any]:
    """A robot's verdict and, per test configuration: its tests with their assessments,
    figures, baselines, open alert and the repair awaiting a baseline; the robot's audit
    log."""
    spec = service.robot(store, robot_id)
    rows = service.status(store, robot_id)
    v = verdict([r.assessment for r in rows if r.assessment is not None])
    entries = service.list_baselines(store, robot_id)
    current = {b.config_key: set(b.test_ids) for b in entries if b.current}
    log = service.maintenance_events(store, robot_id, limit=100)
    reasons = {e.baseline: e for e in log if e.kind == "baseline"}
    open_alerts = {a.config: a for a in service.alerts(store, robot_id, include_closed=False)}
    awaiting = service.awaiting_baselines(store, robot_id)
    configs = []
    for row in rows:
        history = service.assessments(store, robot_id, row.config)
        assessed = {a.test: a for a in history}
        tests = service.tests(store, robot_id, row.config)
        configs.append({
            "key": row.config, "excited_joint": row.excited_joint,
            "posture": tests[0].posture if tests and math.isfinite(tests[0].posture) else None,
            "level": None if row.assessment is None else row.assessment.level,
            "baseline": sorted(current.get(row.config, ())),
            "baselines": [{"entry": b, "event": reasons.get(b.id)} for b in reversed(entries)
                          if b.config_key == row.config],
            "alert": open_alerts.get(row.config), "awaiting": awaiting.get(row.config),
            "figures": config_figures(store, robot_id, row.config, history),
            "tests": [{"id": t.id, "recorded_at": t.recorded_at, "a": assessed.get(t.id),
                       "in_baseline": t.id in current.get(row.config, ()),
                       "warnings": len(t.warnings)} for t in reversed(tests)]})
    return {"spec": spec, "verdict": v, "configs": configs, "events": log,
            "names": config_names(rows)}


def config_names(rows) -> dict[tuple[str, str], str]:
    """(robot, configuration key) → what a person calls it: "elbow excitation"."""
    return {(r.robot, r.config): f"{r.excited_joint} excitation" for r in rows}


def upload_file(store, upload_dir, sha256: str):
    """The raw upload of a recording in the service's upload store: (path, filename) or
    None (ingested otherwise, or removed)."""
    from jointscope.server.schema import UploadRow

    with Session(store.engine) as s:
        row = s.get(UploadRow, sha256)
        if row is None:
            return None
        path = jobs.upload_path(upload_dir, row.sha256, row.suffix)
        name = row.filename or f"{row.sha256[:16]}{row.suffix}"
    return (path, name) if path.is_file() else None


def frf_uff(store, test_id: int) -> bytes:
    """A test's FRFs (and HTFs and coherences), a dataset-58 record each per sensor, as
    jointscope.io's UFF writer writes them (pyuff)."""
    from jointscope.io import uff
    from jointscope.signal.frf import FRF

    arrays = service.test_arrays(store, test_id)
    if not arrays.sensors:
        raise StoreError(f"test {test_id} has no stored spectra")
    form = service.spectra(store, test_id, arrays.sensors[0]).form
    frf = FRF(arrays.f, arrays.frf, arrays.coherence, form=form, estimator="H1")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "frf.uff"
        uff.write(frf, path, htf=arrays.htf, names=list(arrays.sensors))
        return path.read_bytes()


def live_stamp(store) -> str:
    """A short value that changes whenever a test, an assessment or a maintenance event is
    stored or removed (what the pages' script polls)."""
    with Session(store.engine) as s:
        parts = [s.execute(select(func.count(), func.max(col))).one()
                 for col in (TestRow.id, AssessmentRow.id, MaintenanceEventRow.id)]
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


# -- the routes --------------------------------------------------------------------------------


def routes() -> APIRouter:
    """The dashboard's routes (mounted at the root by :func:`.app.create_app`)."""
    r = APIRouter(include_in_schema=False)

    @r.get("/dashboard.css")
    def css() -> Response:
        return Response((TEMPLATES / "dashboard.css").read_text(), media_type="text/css",
                        headers={"Cache-Control": "max-age=3600",
                                 "X-Content-Type-Options": "nosniff"})

    @r.get("/dashboard.js")
    def script() -> Response:
        return Response((TEMPLATES / "dashboard.js").read_text(),
                        media_type="text/javascript",
                        headers={"Cache-Control": "max-age=3600",
                                 "X-Content-Type-Options": "nosniff"})

    @r.get("/live.json")
    def live(request: Request) -> Response:
        if _me(request) is None:
            return JSONResponse({"error": "sign in first"}, status_code=401,
                                headers={"Cache-Control": "no-store"})
        return JSONResponse({"stamp": live_stamp(_store(request))},
                            headers={"Cache-Control": "no-store"})

    @r.get("/")
    def home(request: Request) -> Response:
        return RedirectResponse("/fleet" if _me(request) else "/login", status_code=303)

    def login_page(request: Request, status: int = 200, error: str | None = None,
                   name: str = "", next_: str = "/fleet") -> HTMLResponse:
        token = secrets.token_urlsafe(32)
        resp = _page(request, "login.html.j2", status, title="Sign in", csrf=token,
                     error=error, name=name, next=_safe_next(next_))
        resp.set_cookie(LOGIN_COOKIE, token, max_age=3600, path="/login", httponly=True,
                        samesite="strict", secure=_secure(request))
        return resp

    @r.get("/login")
    def login_form(request: Request, next: str = "/fleet") -> Response:
        if _me(request):
            return RedirectResponse(_safe_next(next), status_code=303)
        return login_page(request, next_=next)

    @r.post("/login")
    async def login(request: Request) -> Response:
        form = await _form(request)
        if not users.same_token(form.get("csrf"), request.cookies.get(LOGIN_COOKIE)):
            return _refuse(request, 403, "the sign-in form had expired or was not this "
                                         "site's: reload the sign-in page and try again")
        name = str(form.get("name") or "")
        try:
            new = await run_in_threadpool(users.sign_in, _store(request), name,
                                          str(form.get("password") or ""))
        except users.SignInError as exc:
            log.info("failed sign-in for %r from %s", name[:64],
                     request.client.host if request.client else "-")
            return login_page(request, 401, str(exc), name[:64], str(form.get("next") or ""))
        resp = RedirectResponse(_safe_next(str(form.get("next") or "")), status_code=303)
        resp.set_cookie(SESSION_COOKIE, new.cookie,
                        max_age=int(users.SESSION_LIFETIME.total_seconds()), path="/",
                        httponly=True, samesite="lax", secure=_secure(request))
        resp.delete_cookie(LOGIN_COOKIE, path="/login")
        return resp

    @r.post("/logout")
    async def logout(request: Request) -> Response:
        me = _me(request)
        form = await _form(request)
        if me is None:
            return RedirectResponse("/login", status_code=303)
        if not users.same_token(form.get("csrf"), me.csrf):
            return _refuse(request, 403, "the form had no valid CSRF token", me)
        users.sign_out(_store(request), request.cookies.get(SESSION_COOKIE))
        resp = RedirectResponse("/login", status_code=303)
        resp.delete_cookie(SESSION_COOKIE, path="/", httponly=True, samesite="lax",
                           secure=_secure(request))
        return resp

    @r.get("/fleet")
    def fleet(request: Request, level: str = "", cell: str = "", overdue: str = "",
              sort: str = "level") -> Response:
        me = _me(request)
        if me is None:
            return _to_login(request)
        rows = fleet_rows(_store(request))
        counts = {lv: sum(1 for x in rows if x["level"] == lv) for lv in LEVELS}
        counts["none"] = sum(1 for x in rows if x["level"] is None)
        counts["overdue"] = sum(1 for x in rows if x["overdue"])
        level, sort = level.strip(), sort.strip() or "level"
        if level and level not in FILTERS:
            return _refuse(request, 400, f"unknown level {level!r}: choose one of "
                                         f"{', '.join(FILTERS)}", me)
        if sort not in SORTS:
            return _refuse(request, 400, f"unknown order {sort!r}: choose one of "
                                         f"{', '.join(SORTS)}", me)
        cells = sorted({x["cell"] for x in rows if x["cell"]})
        wanted = set(level) if level and level != "none" else None
        shown = [x for x in rows
                 if (not level or (x["level"] is None if level == "none"
                                   else x["level"] in wanted))
                 and (not cell or x["cell"] == cell) and (not overdue or x["overdue"])]
        return _page(request, "fleet.html.j2", me=me, title="Fleet", rows=sort_rows(shown, sort),
                     total=len(rows), counts=counts, level=level, filters=FILTERS,
                     cells=cells, cell=cell, overdue=bool(overdue), sort=sort, sorts=SORTS,
                     live=True)

    @r.get("/robots/{robot_id}")
    def robot(request: Request, robot_id: str, done: str = "") -> Response:
        me = _me(request)
        if me is None:
            return _to_login(request)
        try:
            view = robot_view(_store(request), robot_id)
        except StoreError:
            return _refuse(request, 404, f"no robot {robot_id!r}", me)
        return _page(request, "robot.html.j2", me=me, title=f"Robot {robot_id}",
                     robot_id=robot_id, can_baseline=me.user.role in ENGINEERS,
                     done=done[:200], error=None, live=True, **view)

    @r.post("/robots/{robot_id}/baseline")
    async def baseline(request: Request, robot_id: str) -> Response:
        me = _me(request)
        form = await _form(request)
        if me is None:
            return _refuse(request, 403, "sign in first: the session has ended")
        if not users.same_token(form.get("csrf"), me.csrf):
            return _refuse(request, 403, "the form had no valid CSRF token: reload the page "
                                         "and try again", me)
        if me.user.role not in ENGINEERS:
            return _refuse(request, 403, f"a {me.user.role} may not set baselines (an "
                                         f"engineer or admin may)", me)
        store = _store(request)
        try:
            ids = sorted({int(x) for x in form.get("test") or []})
        except ValueError:
            return _refuse(request, 400, "the tests must be test numbers", me)

        def apply() -> Response:
            try:
                service.robot(store, robot_id)
            except StoreError:
                return _refuse(request, 404, f"no robot {robot_id!r}", me)
            try:
                if len(ids) < 2:
                    raise StoreError("choose at least two healthy tests of one configuration")
                bid = service.set_baseline(store, robot_id, ids, by=me.user.name,
                                           note=str(form.get("note") or ""))
            except StoreError as exc:
                view = robot_view(store, robot_id)
                return _page(request, "robot.html.j2", 400, me=me, title=f"Robot {robot_id}",
                             robot_id=robot_id, can_baseline=True, done="", error=str(exc),
                             live=False, **view)
            log.info("user %s set baseline %d of %s from tests %s", me.user.name, bid,
                     robot_id, ids)
            done = f"baseline {bid} set from tests {', '.join(map(str, ids))}"
            return RedirectResponse(f"/robots/{quote(robot_id, safe='')}?"
                                    f"{urlencode({'done': done})}", status_code=303)

        return await run_in_threadpool(apply)

    @r.get("/tests/{test_id}/report")
    def report(request: Request, test_id: int) -> Response:
        got = _test_request(request, test_id)
        if isinstance(got, Response):
            return got
        me, store, _info = got
        html = _reports(request, me)
        if isinstance(html, Response):
            return html
        return HTMLResponse(html.test_report(store, test_id), headers=_headers(_REPORT_CSP))

    @r.get("/robots/{robot_id}/report")
    def robot_report(request: Request, robot_id: str) -> Response:
        me = _me(request)
        if me is None:
            return _to_login(request)
        store = _store(request)
        try:
            service.robot(store, robot_id)
        except StoreError:
            return _refuse(request, 404, f"no robot {robot_id!r}", me)
        html = _reports(request, me)
        if isinstance(html, Response):
            return html
        return HTMLResponse(html.robot_report(store, robot_id), headers=_headers(_REPORT_CSP))

    @r.get("/tests/{test_id}")
    def test_page(request: Request, test_id: int) -> Response:
        got = _test_request(request, test_id)
        if isinstance(got, Response):
            return got
        me, store, info = got
        upload_dir = request.app.state.ctx.config.upload_dir
        raw = upload_file(store, upload_dir, info.recording_sha256)
        try:
            service.recording_bytes(store, test_id)
            in_db = True
        except StoreError:
            in_db = False
        return _page(request, "test.html.j2", me=me, title=f"Test {test_id}", info=info,
                     a=service.assessment(store, test_id), raw=raw is not None or in_db,
                     raw_name=raw[1] if raw else f"test-{test_id}.h5",
                     baseline=[t for t in service.baseline_tests(store, test_id)
                               if t != test_id])

    @r.get("/tests/{test_id}/recording")
    def recording(request: Request, test_id: int) -> Response:
        got = _test_request(request, test_id)
        if isinstance(got, Response):
            return got
        me, store, info = got
        raw = upload_file(store, request.app.state.ctx.config.upload_dir,
                          info.recording_sha256)
        if raw is not None:
            data, name = raw[0].read_bytes(), raw[1]
        else:
            try:
                data, name = service.recording_bytes(store, test_id), f"test-{test_id}.h5"
            except StoreError:
                return _refuse(request, 404, f"the recording of test {test_id} is neither in "
                                             "the upload store nor in the database", me)
        safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in name)[:120]
        return Response(data, media_type="application/octet-stream",
                        headers={**_headers(), "Content-Disposition":
                                 f'attachment; filename="{safe or "recording"}"'})

    @r.get("/tests/{test_id}/frf.uff")
    def frf_download(request: Request, test_id: int) -> Response:
        got = _test_request(request, test_id)
        if isinstance(got, Response):
            return got
        me, store, _info = got
        try:
            data = frf_uff(store, test_id)
        except ImportError:
            return _refuse(request, 503, "UFF files need pyuff on the server", me)
        except JointscopeError as exc:
            return _refuse(request, 409, str(exc), me)
        return Response(data, media_type="application/octet-stream",
                        headers={**_headers(), "Content-Disposition":
                                 f'attachment; filename="test-{test_id}-frf.uff"'})

    @r.get("/alerts")
    def alert_list(request: Request, robot: str = "", done: str = "") -> Response:
        me = _me(request)
        if me is None:
            return _to_login(request)
        store = _store(request)
        if robot and robot not in service.robot_ids(store):
            return _refuse(request, 404, f"no robot {robot!r}", me)
        found = service.alerts(store, robot or None)
        rows = alerts.list_alerts(store, robot or None, 200)
        now = datetime.now(UTC)
        return _page(request, "alerts.html.j2", me=me, title="Alerts", rows=rows,
                     open=[a for a in found if a.status == "open"],
                     closed=[a for a in found if a.status != "open"][:30], now=now,
                     robot=robot, robots=service.robot_ids(store), done=done[:200],
                     can_maintain=me.user.role in ENGINEERS, live=True)

    return r


__all__ = ["FILTERS", "LOGIN_COOKIE", "SESSION_COOKIE", "fleet_rows", "robot_view", "routes"]
