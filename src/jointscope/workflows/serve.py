"""``jointscope demo --serve``: the demo's fleet in the dashboard, in one command.

A local fleet service (SQLite in a folder, the in-process worker, uvicorn on 127.0.0.1)
is started; a few twin robots are registered and their tests uploaded **through the API**,
as robots in a plant would upload them: healthy visits first (their baselines are then set
through the API), then a visit a week while each robot's fault grows — a different fault
per robot, and one robot that stays healthy but has missed its schedule. A user ``demo``
(engineer) is created with a fresh password, and the dashboard's URL is printed.
"""

from __future__ import annotations

import logging
import secrets
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

from jointscope import io
from jointscope.errors import JointscopeError
from jointscope.sim.scenario import Scenario
from jointscope.sim.twin import TWIN_MODEL, twin_robot_spec
from jointscope.workflows.demo import EXCITED

log = logging.getLogger("jointscope.workflows.serve")


class DemoServeError(JointscopeError):
    """The demo's service could not be started or did not take an upload."""


@dataclass(frozen=True)
class FleetRobot:
    """One robot of the served demo: its fault (None: healthy), the fault's growth per
    week [N·m or rad], its cell, its schedule [days], and how many of the last weekly
    visits it missed (so that it shows as overdue)."""

    id: str
    fault: str | None
    growth: float
    cell: str
    schedule_days: float = 7.0
    missed: int = 0


#: The served demo's fleet: three faults growing at different rates, one healthy robot.
FLEET = (FleetRobot("twin-1", "elbow_friction", 0.07, "line 1 / cell A"),
         FleetRobot("twin-2", "shoulder_friction", 0.25, "line 1 / cell A"),
         FleetRobot("twin-3", "elbow_backlash", 1.6e-4, "line 2 / cell B"),
         FleetRobot("twin-4", None, 0.0, "line 2 / cell B", missed=2))
BASELINE_VISITS = 3
USER = "demo"


@dataclass(frozen=True)
class ServedDemo:
    """A running demo service: its URL, the user to sign in as, where its data are."""

    url: str
    user: str
    password: str
    folder: Path
    robots: tuple[str, ...]
    tests: int


def _wait_jobs(api, token: str, jobs: Sequence[str], timeout: float = 300.0) -> list[dict]:
    headers = {"Authorization": f"Bearer {token}"}
    deadline = time.monotonic() + timeout
    out = []
    for job in jobs:
        while True:
            info = api.get(f"/api/v1/jobs/{job}", headers=headers).json()
            if info.get("status") in ("done", "failed"):
                break
            if time.monotonic() > deadline:
                raise DemoServeError(f"job {job} did not finish in {timeout:.0f} s")
            time.sleep(0.05)
        if info["status"] != "done":
            raise DemoServeError(f"the service could not process a demo test: "
                                 f"{info.get('error')}")
        out.append(info)
    return out


def upload_fleet(api, token: str, folder: Path, *, weeks: int = 4,
                 fleet: Sequence[FleetRobot] = FLEET, end: datetime | None = None,
                 progress: Callable[[str], None] | None = None) -> int:
    """Register ``fleet`` and upload its tests through the API of a service (``api``: an
    ``httpx.Client`` on its base URL; ``token``: an admin token). Returns the number of
    tests uploaded.

    The visits are a week apart and end at ``end`` (default: now), so the fleet's last
    tests are of this week; a visit is a shoulder-excited and an elbow-excited test an
    hour apart. After the healthy visits each configuration's baseline is set through the
    API (with a note for the audit log).
    """
    headers = {"Authorization": f"Bearer {token}"}
    # The last visit's elbow test (an hour after its shoulder test) is now, not later.
    end = end or datetime.now(UTC).replace(microsecond=0) - timedelta(hours=1)
    start = end - timedelta(days=7 * (BASELINE_VISITS - 1 + weeks))
    folder.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda text: None)
    for robot in fleet:
        spec = twin_robot_spec(robot.id, TWIN_MODEL).to_dict()
        spec.update(cell=robot.cell, schedule_days=robot.schedule_days)
        r = api.post("/api/v1/robots", headers=headers, json=spec)
        if r.status_code not in (201, 409):
            raise DemoServeError(f"cannot register {robot.id}: {r.text}")
    count = 0
    order = {r.id: i for i, r in enumerate(fleet)}

    def visit(index: int, robots: Sequence[FleetRobot], new_config: bool,
              size: Callable[[FleetRobot], float]) -> dict[str, list[dict]]:
        nonlocal count
        jobs: dict[str, list[str]] = {}
        for robot in robots:
            n = order[robot.id]  # its seeds, whichever robots visit
            base = Scenario(name="demo", seed=2000 + 100 * n).with_overrides(
                {"nuisance.parameter_scatter": 0.01, "nuisance.amplitude_jitter": 0.01})
            if robot.fault is not None and size(robot) > 0:
                base = base.with_overrides({f"faults.{robot.fault}": size(robot)})
            for excited in EXCITED:
                when = start + timedelta(days=7 * index, hours=1 if excited == "elbow" else 0)
                rec = base.with_overrides({"test.excited": excited,
                                           "seed": 2000 + 100 * n + 2 * index
                                           + (excited == "elbow"),
                                           "recorded_at": when.isoformat()}).simulate()
                path = folder / f"{robot.id}_{index:02d}_{excited}.h5"
                io.write(rec, path)
                with path.open("rb") as fh:
                    r = api.post("/api/v1/tests", headers=headers,
                                 files={"file": (path.name, fh)},
                                 data={"robot_id": robot.id,
                                       "new_config": "true" if new_config else "false"})
                if r.status_code != 202:
                    raise DemoServeError(f"the service refused a demo test: {r.text}")
                jobs.setdefault(robot.id, []).append(r.json()["job"])
                count += 1
        return {rid: _wait_jobs(api, token, ids) for rid, ids in jobs.items()}

    baseline: dict[str, list[int]] = {}
    for i in range(BASELINE_VISITS):
        say(f"healthy visit {i + 1} of {BASELINE_VISITS}")
        for rid, done in visit(i, fleet, True, lambda r: 0.0).items():
            baseline.setdefault(rid, []).extend(j["outcome"]["test"] for j in done)
    for rid, ids in baseline.items():
        for k, excited in enumerate(EXCITED):
            tests = ids[k::len(EXCITED)]
            r = api.post(f"/api/v1/robots/{rid}/baseline", headers=headers,
                         json={"tests": tests, "note": f"demo: the {BASELINE_VISITS} healthy "
                                                       f"{excited}-excited tests"})
            if r.status_code != 201:
                raise DemoServeError(f"cannot set the baseline of {rid}: {r.text}")
    for week in range(1, weeks + 1):
        say(f"week {week} of {weeks}")
        visit(BASELINE_VISITS - 1 + week, [r for r in fleet if week <= weeks - r.missed], False,
              lambda r, w=week: r.growth * w)
    return count


def _has_display() -> bool:
    import os
    import sys

    return sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def serve_demo(folder: Path | None = None, *, port: int = 8765, weeks: int = 4,
               open_browser: bool = True, serve_for: float | None = None,
               on_ready: Callable[[ServedDemo], None] | None = None,
               progress: Callable[[str], None] | None = None) -> ServedDemo:
    """Start the local service, upload the demo fleet through its API, call
    ``on_ready``, open the dashboard (if a display exists) and serve until interrupted
    (Ctrl-C) or for ``serve_for`` seconds.

    Parameters
    ----------
    folder : Path, optional
        For the database, the uploads and the simulated files (default: a temporary
        folder, removed afterwards). An existing demo database there is replaced.
    port : int
        On 127.0.0.1; 0 picks a free one.

    Raises
    ------
    DemoServeError
        The port is taken, the server did not start, or an upload was refused.
    """
    import httpx
    import uvicorn

    from jointscope.monitor import service
    from jointscope.server import auth, users
    from jointscope.server.app import create_app
    from jointscope.server.config import ServerConfig

    temp = None
    if folder is None:
        temp = tempfile.TemporaryDirectory(prefix="jointscope-demo-")
        folder = Path(temp.name)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    db = folder / "fleet.db"
    for suffix in ("", "-wal", "-shm"):
        Path(f"{db}{suffix}").unlink(missing_ok=True)  # a fresh fleet each time
    store = service.open_store(f"sqlite:///{db}")
    store.upgrade()
    password = secrets.token_urlsafe(12)
    users.add_user(store, USER, password, "engineer")
    token = auth.create_token(store, "admin", name="demo uploads").token
    config = ServerConfig(db_url=store.url, upload_dir=folder / "uploads")
    server = uvicorn.Server(uvicorn.Config(create_app(config, store=store), host="127.0.0.1",
                                           port=port, log_level="warning"))
    server.install_signal_handlers = lambda: None  # Ctrl-C is ours (below)
    thread = threading.Thread(target=server.run, name="jointscope-demo-server", daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 30
        while not server.started:
            if not thread.is_alive() or time.monotonic() > deadline:
                raise DemoServeError(f"the demo service did not start on 127.0.0.1:{port} "
                                     "(is the port taken? give another with --port)")
            time.sleep(0.05)
        bound = server.servers[0].sockets[0].getsockname()[1]
        url = f"http://127.0.0.1:{bound}"
        with httpx.Client(base_url=url, timeout=120) as api:
            n = upload_fleet(api, token, folder / "recordings", weeks=weeks,
                             progress=progress)
        demo = ServedDemo(url, USER, password, folder, tuple(r.id for r in FLEET), n)
        if on_ready:
            on_ready(demo)
        if open_browser and _has_display():
            import webbrowser

            webbrowser.open(f"{url}/login")
        stop = time.monotonic() + serve_for if serve_for is not None else None
        try:
            while thread.is_alive() and (stop is None or time.monotonic() < stop):
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        return demo
    finally:
        server.should_exit = True
        thread.join(15)
        store.close()
        if temp is not None:
            temp.cleanup()


__all__ = ["FLEET", "DemoServeError", "FleetRobot", "ServedDemo", "serve_demo",
           "upload_fleet"]
