"""Fixtures of the fleet-service tests: simulated recordings, a store with the twin robot,
a token per role, an API client with its in-process worker, and the servers' URLs (each
test that needs a server skips, saying why, when it does not answer)."""

import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from jointscope import io
from jointscope.monitor import service
from jointscope.robot import RobotSpec
from jointscope.sim.scenario import Scenario
from tests.postgres import fresh_database

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
REDIS_URL = "redis://127.0.0.1:6379/0"
AMQP_URL = "amqp://guest:guest@127.0.0.1:5672//"
ROLES = ("robot", "viewer", "engineer", "admin")


@pytest.fixture(scope="session")
def robot_spec():
    return RobotSpec.from_toml(EXAMPLES / "robot_twin.toml")


@pytest.fixture(scope="session")
def recordings(tmp_path_factory):
    """Three healthy tests of the twin a day apart, and a fourth with shoulder friction."""
    folder = tmp_path_factory.mktemp("recs")
    base = Scenario(seed=1, recorded_at="2026-02-02T08:00:00+00:00")
    paths = []
    for i in range(3):
        path = folder / f"healthy{i}.h5"
        io.write(base.simulate(repeat_index=i), path)
        paths.append(path)
    faulty = base.with_overrides({"faults.shoulder_friction": 2.0,
                                  "recorded_at": "2026-02-20T08:00:00+00:00"})
    path = folder / "friction.h5"
    io.write(faulty.simulate(), path)
    paths.append(path)
    return paths


@pytest.fixture
def db(tmp_path, robot_spec):
    """An SQLite store with the twin registered."""
    store = service.open_store(f"sqlite:///{tmp_path / 'fleet.db'}")
    store.upgrade()
    service.add_robot(store, robot_spec)
    yield store
    store.close()


@pytest.fixture
def tokens(db):
    """A token per role (the robot token for twin-1) and a revoked admin token."""
    from jointscope.server import auth

    out = {role: auth.create_token(db, role, "twin-1" if role == "robot" else None,
                                   name=f"test {role}").token for role in ROLES}
    revoked = auth.create_token(db, "admin", name="old")
    auth.revoke_token(db, revoked.info.id)
    out["revoked"] = revoked.token
    return out


def bearer(token):
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture
def config(db, tmp_path):
    from jointscope.server.config import ServerConfig

    return ServerConfig(db_url=db.url, upload_dir=tmp_path / "uploads",
                        max_upload_bytes=2_000_000)


@pytest.fixture
def client(config, db):
    """The API with its in-process worker (started and stopped with the client)."""
    from fastapi.testclient import TestClient

    from jointscope.server.app import create_app

    with TestClient(create_app(config, store=db)) as c:
        yield c


class Nowhere:
    """A job queue that loses every job, as a server killed before its worker took them."""

    def start(self):
        pass

    def stop(self):
        pass

    def submit(self, job_id):
        pass


def wait_job(get, job_id, timeout=60.0):
    """Poll a job until it is done or failed; ``get(job_id)`` returns its JSON."""
    deadline = time.monotonic() + timeout
    while True:
        job = get(job_id)
        if job["status"] in ("done", "failed") or time.monotonic() > deadline:
            return job
        time.sleep(0.1)


def upload(client, token, path, **fields):
    with open(path, "rb") as fh:
        return client.post("/api/v1/tests", headers=bearer(token),
                           files={"file": (Path(path).name, fh)},
                           data={k: str(v).lower() if isinstance(v, bool) else str(v)
                                 for k, v in fields.items()})


def port_open(port):
    with socket.socket() as s:
        s.settimeout(1)
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.fixture
def postgres_url():
    """A fresh PostgreSQL database, dropped afterwards."""
    with fresh_database("jointscope_srv") as (_, url):
        yield url


def free_port():
    """A TCP port on 127.0.0.1 free at this moment."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def served(app, timeout=20.0):
    """``app`` served by uvicorn in a thread on 127.0.0.1: yields its base URL, stops it on
    leaving."""
    import uvicorn

    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=free_port(),
                                           log_level="warning", access_log=False))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout
    while not server.started:
        assert time.monotonic() < deadline, "uvicorn did not start"
        assert thread.is_alive(), "uvicorn stopped before it started"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{server.config.port}"
    finally:
        server.should_exit = True
        thread.join(20)
