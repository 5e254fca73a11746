"""Acknowledgements, repairs and the audit log: the dashboard's forms and the API's
endpoints over :mod:`jointscope.monitor.service` (``acknowledge_alert``, ``record_repair``,
``alerts``, ``maintenance_events``).

Every post is checked by the server: a signed-in session (dashboard) or a token (API), the
engineer or admin role, and for a form the session's CSRF token. Whoever acts is recorded:
a user by name, a token as ``token <id> (<name>)``.
"""


import logging
from datetime import UTC, datetime
from typing import Any
from urllib.parse import quote, urlencode

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import RedirectResponse, Response
from pydantic import BaseModel, ConfigDict, Field

from jointscope.errors import StoreError
from jointscope.monitor import service
from jointscope.monitor.maintenance import MAX_NOTE
from jointscope.server import dashboard as dash
from jointscope.server import users
from jointscope.server.auth import ENGINEERS, Principal
from jointscope.server.fields import RowId

log = logging.getLogger("jointscope.server.events")


def by_token(p: Principal) -> str:
    """Who a token is, for the audit log (its id and name; never the token)."""
    return f"token {p.token_id}" + (f" ({p.name})" if p.name else "")


# -- the dashboard's forms ---------------------------------------------------------------------


async def _engineer_post(request: Request, action: str
                         ) -> tuple[users.SignedIn | None, dict[str, Any], Response | None]:
    """The signed-in engineer and the form of a post, or the refusal (403) to send."""
    me = dash._me(request)
    form = await dash._form(request)
    if me is None:
        return None, form, dash._refuse(request, 403, "sign in first: the session has ended")
    if not users.same_token(form.get("csrf"), me.csrf):
        return me, form, dash._refuse(request, 403, "the form had no valid CSRF token: reload "
                                                    "the page and try again", me)
    if me.user.role not in ENGINEERS:
        return me, form, dash._refuse(request, 403, f"a {me.user.role} may not {action} (an "
                                                    f"engineer or admin may)", me)
    return me, form, None


def _back(robot_id: str, done: str) -> RedirectResponse:
    return RedirectResponse(f"/robots/{quote(robot_id, safe='')}?{urlencode({'done': done})}",
                            status_code=303)


def dashboard_routes() -> APIRouter:
    """The forms' routes: acknowledge, repair; the audit page."""
    r = APIRouter(include_in_schema=False)

    @r.post("/robots/{robot_id}/acknowledge")
    async def acknowledge(request: Request, robot_id: str) -> Response:
        me, form, refused = await _engineer_post(request, "acknowledge alerts")
        if refused is not None:
            return refused
        given = form.get("test") or [""]  # the dashboard's forms give "test" as a list
        try:
            test_id = int(str(given[0] if isinstance(given, list) else given))
        except ValueError:
            return dash._refuse(request, 400, "the alert's test must be a test number", me)
        back = str(form.get("back") or "")

        def apply() -> Response:
            try:
                event = service.acknowledge_alert(dash._store(request), robot_id, test_id,
                                                  str(form.get("note") or ""),
                                                  by=me.user.name)
            except StoreError as exc:
                return dash._refuse(request, 400, str(exc), me)
            log.info("user %s acknowledged the alert of %s test %d", me.user.name, robot_id,
                     test_id)
            done = f"alert of test {event.tests[0]} acknowledged by {event.by}"
            if back == "alerts":
                return RedirectResponse(f"/alerts?{urlencode({'done': done})}",
                                        status_code=303)
            return _back(robot_id, done)

        return await run_in_threadpool(apply)

    @r.post("/robots/{robot_id}/repair")
    async def repair(request: Request, robot_id: str) -> Response:
        me, form, refused = await _engineer_post(request, "record repairs")
        if refused is not None:
            return refused

        def apply() -> Response:
            try:
                event = service.record_repair(dash._store(request), robot_id,
                                              str(form.get("config") or ""),
                                              str(form.get("note") or ""), by=me.user.name)
            except StoreError as exc:
                return dash._refuse(request, 400, str(exc), me)
            log.info("user %s recorded a repair of %s configuration %s", me.user.name,
                     robot_id, event.config[:10])
            return _back(robot_id, "repair recorded: its alert is closed; set a new baseline "
                                   "from the tests after the repair")

        return await run_in_threadpool(apply)

    @r.get("/audit")
    def audit(request: Request, robot: str = "") -> Response:
        me = dash._me(request)
        if me is None:
            return dash._to_login(request)
        if me.user.role not in ENGINEERS:
            return dash._refuse(request, 403, f"a {me.user.role} may not read the audit log "
                                              "(an engineer or admin may)", me)
        store = dash._store(request)
        try:
            events = service.maintenance_events(store, robot or None, limit=500)
        except StoreError:
            return dash._refuse(request, 404, f"no robot {robot!r}", me)
        return dash._page(request, "audit.html.j2", me=me, title="Audit log", events=events,
                          robot=robot, robots=service.robot_ids(store),
                          names=dash.config_names(service.status(store, robot or None)))

    return r


# -- the API -----------------------------------------------------------------------------------


class AcknowledgeIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    test: RowId = Field(description="A test of the open alert (its first, usually).")
    note: str = Field("", max_length=MAX_NOTE)


class RepairIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    config: str = Field(description="The test configuration's key (or a unique prefix of "
                                    "at least 6 characters).", min_length=1, max_length=64)
    note: str = Field(description="What was repaired.", min_length=1, max_length=MAX_NOTE)


def api_routes(reader: Any, engineer: Any, bad_request: type[Exception],
               not_found: type[Exception]) -> APIRouter:
    """The API's endpoints; ``reader`` and ``engineer`` are the app's role dependencies
    (annotated types), the exceptions its 400 and 404."""
    r = APIRouter(tags=["maintenance"])

    def robot_or_404(store, robot_id: str) -> None:
        try:
            service.robot(store, robot_id)
        except StoreError as exc:
            raise not_found(str(exc)) from None

    @r.get("/condition-alerts")
    def condition_alerts(request: Request, p: reader, robot: str | None = None,
                         closed: bool = False) -> dict[str, Any]:
        """Condition alerts: per configuration, a run of tests above level O; open ones
        (worst level, then oldest, first) and with ``closed=true`` those cleared or
        repaired."""
        store = request.app.state.ctx.store
        if robot:
            robot_or_404(store, robot)
        now = datetime.now(UTC)
        return {"alerts": [a.to_dict(now) for a in service.alerts(
            store, robot or None, include_closed=closed)]}

    @r.post("/robots/{robot_id}/acknowledgements", status_code=201)
    def acknowledge(request: Request, robot_id: str, body: AcknowledgeIn,
                    p: engineer) -> dict[str, Any]:
        """Acknowledge the open alert a test is in, with a note."""
        store = request.app.state.ctx.store
        robot_or_404(store, robot_id)
        try:
            return service.acknowledge_alert(store, robot_id, body.test, body.note,
                                             by=by_token(p)).to_dict()
        except StoreError as exc:
            raise bad_request(str(exc)) from None

    @r.post("/robots/{robot_id}/repairs", status_code=201)
    def repair(request: Request, robot_id: str, body: RepairIn,
               p: engineer) -> dict[str, Any]:
        """Record a repair of a configuration's joint drive: closes its open alert; its
        later tests wait for a new baseline made from them."""
        store = request.app.state.ctx.store
        robot_or_404(store, robot_id)
        try:
            return service.record_repair(store, robot_id, body.config, body.note,
                                         by=by_token(p)).to_dict()
        except StoreError as exc:
            raise bad_request(str(exc)) from None

    @r.get("/robots/{robot_id}/events")
    def events(request: Request, robot_id: str, p: engineer,
               limit: int = 200) -> dict[str, Any]:
        """The robot's audit log, newest first: baselines set, acknowledgements, repairs."""
        store = request.app.state.ctx.store
        robot_or_404(store, robot_id)
        return {"events": [e.to_dict() for e in service.maintenance_events(
            store, robot_id, limit=max(1, min(limit, 1000)))]}

    return r


__all__ = ["api_routes", "by_token", "dashboard_routes"]
