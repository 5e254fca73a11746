"""Faults of a deployment, with the real processes on 127.0.0.1: the API server killed
(SIGKILL) and restarted while a robot cell uploads, and the job broker going down and coming
back. What must hold: every recording ends up stored exactly once, nothing the robot
recorded is lost (the uploader's spool keeps what the server could not take), and while
something is down the answers say so clearly (no hang, no traceback).

Bounded: six recordings, one private Redis server (its own port, nothing on disk), every
wait with a deadline.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from jointscope import io
from jointscope.monitor import service
from jointscope.sim.scenario import Scenario

from .conftest import bearer, free_port

pytest.importorskip("uvicorn", reason="the fleet service needs the 'server' extra")
pytestmark = pytest.mark.slow

CLI = [sys.executable, "-m", "jointscope.cli"]


def wait_until(check, timeout, what):
    deadline = time.monotonic() + timeout
    while not check():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


class Serve:
    """``jointscope serve`` as a subprocess that can be killed and started again on the
    same port, database and upload directory."""

    def __init__(self, tmp_path, db_url, *extra):
        self.port, self.db_url, self.extra = free_port(), db_url, extra
        self.upload_dir, self.log = tmp_path / "uploads", tmp_path / "serve.log"
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc = None

    def start(self):
        import httpx

        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(
                [*CLI, "serve", "--port", str(self.port), "--db", self.db_url, "--upload-dir",
                 str(self.upload_dir), *self.extra], stdout=log, stderr=subprocess.STDOUT,
                start_new_session=True)

        def up():
            assert self.proc.poll() is None, self.log.read_text()
            try:
                return httpx.get(f"{self.url}/api/v1/health", timeout=1).status_code == 200
            except httpx.TransportError:
                return False

        wait_until(up, 60, "the server to answer")

    def kill(self):
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.kill()


@pytest.fixture
def six_recordings(recordings, tmp_path_factory):
    """The four shared recordings and two more healthy ones (distinct files)."""
    folder = tmp_path_factory.mktemp("more")
    base = Scenario(seed=1, recorded_at="2026-02-02T08:00:00+00:00")
    extra = []
    for i in (3, 4):
        path = folder / f"healthy{i}.h5"
        io.write(base.simulate(repeat_index=i), path)
        extra.append(path)
    return [*recordings, *extra]


def uploader(server, token, *args):
    return subprocess.Popen([*CLI, "upload", *map(str, args), "--server", server,
                             "--new-config", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "JOINTSCOPE_TOKEN": token})


def stored_once(store, files):
    import hashlib

    tests = service.tests(store, "twin-1")
    shas = sorted(t.recording_sha256 for t in tests)
    return shas == sorted(hashlib.sha256(p.read_bytes()).hexdigest() for p in files)


def test_the_server_killed_during_uploads_loses_nothing(db, tokens, six_recordings, tmp_path):
    from jointscope.server import jobs

    serve = Serve(tmp_path, db.url)
    spool = tmp_path / "spool"
    serve.start()
    try:
        up = uploader(serve.url, tokens["robot"], *six_recordings, "--spool", spool,
                      "--retries", "8", "--wait", "120")
        # Killed as soon as the first upload is accepted: the others are in flight or not
        # sent yet, the first one's job may be running.
        wait_until(lambda: len(_jobs(db)) >= 1, 60, "the first upload")
        serve.kill()
        time.sleep(2)  # down for a while: the uploader's tries fail and back off
        serve.start()
        out, err = up.communicate(timeout=300)
        lines = [json.loads(x) for x in out.splitlines()]
        assert up.returncode == 0, (out, err, serve.log.read_text())
        assert sorted(x["file"] for x in lines) == sorted(p.name for p in six_recordings)
        assert {x["status"] for x in lines} == {"done"}, lines
        assert stored_once(db, six_recordings)
        assert not [p for p in spool.iterdir() if not p.name.startswith(".")]
        assert jobs.unfinished_jobs(db) == []

        # Down for longer than the tries: the files wait in the spool; the next run (no
        # files given: a cron job's flush) delivers them once the server is back.
        serve.kill()
        more = tmp_path / "later.h5"
        shutil.copyfile(six_recordings[0], more)  # the same content: the same test
        late = uploader(serve.url, tokens["robot"], more, "--spool", spool, "--retries", "1")
        out, err = late.communicate(timeout=60)
        (line,) = [json.loads(x) for x in out.splitlines()]
        assert late.returncode == 2 and "Traceback" not in err
        assert "cannot reach" in line["error"] and line["spooled"]
        assert len([p for p in spool.iterdir() if p.suffix == ".h5"]) == 1
        serve.start()
        flush = uploader(serve.url, tokens["robot"], "--spool", spool)
        out, err = flush.communicate(timeout=120)
        assert flush.returncode == 0, (out, err)
        (line,) = [json.loads(x) for x in out.splitlines()]
        assert line["status"] == "done" and line["outcome"]["duplicate"]
        assert stored_once(db, six_recordings)  # still one test per recording
        assert not [p for p in spool.iterdir() if not p.name.startswith(".")]
    finally:
        serve.stop()
    assert "Traceback" not in serve.log.read_text()


@pytest.fixture
def private_redis(tmp_path):
    """A Redis server of this test alone (its own port, nothing on disk), to stop at will."""
    exe = shutil.which("redis-server")
    if exe is None:
        pytest.skip("redis-server is not installed (Debian package redis-server)")
    port = free_port()

    def start():
        proc = subprocess.Popen([exe, "--port", str(port), "--bind", "127.0.0.1", "--save", "",
                                 "--appendonly", "no", "--dir", str(tmp_path)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        from .conftest import port_open

        wait_until(lambda: port_open(port), 20, "redis to listen")
        return proc

    state = {"proc": start()}

    def stop():
        state["proc"].terminate()
        state["proc"].wait(20)

    def restart():
        state["proc"] = start()

    yield f"redis://127.0.0.1:{port}/0", stop, restart
    if state["proc"].poll() is None:
        stop()


def test_broker_down_uploads_are_refused_clearly_and_none_is_lost(
        db, tokens, recordings, tmp_path, private_redis):
    import httpx

    from jointscope.server import jobs

    broker, stop_broker, restart_broker = private_redis
    serve = Serve(tmp_path, db.url, "--broker", broker)
    spool = tmp_path / "spool"
    with open(tmp_path / "worker.log", "wb") as log:
        worker = subprocess.Popen([*CLI, "worker", "--broker", broker, "--db", db.url,
                                   "--upload-dir", str(serve.upload_dir)],
                                  stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    serve.start()
    try:
        first = uploader(serve.url, tokens["robot"], recordings[0], "--spool", spool)
        out, err = first.communicate(timeout=120)
        assert first.returncode == 0, (out, err, (tmp_path / "worker.log").read_text())

        stop_broker()
        t0 = time.monotonic()
        with open(recordings[1], "rb") as fh:
            r = httpx.post(f"{serve.url}/api/v1/tests", headers=bearer(tokens["robot"]),
                           files={"file": (recordings[1].name, fh)},
                           data={"new_config": "true"}, timeout=60)
        refused_in = time.monotonic() - t0
        assert r.status_code == 503, r.text
        assert "does not answer" in r.json()["error"] and "stored" in r.json()["error"]
        assert refused_in < 20  # a clear answer, not a hang
        # The upload is kept (under its hash) and its job says why it did not run.
        (failed,) = [j for j in _jobs(db) if j.status == "failed"]
        assert "broker" in failed.error
        # The cell's uploader keeps the file for later.
        second = uploader(serve.url, tokens["robot"], recordings[1], "--spool", spool,
                          "--retries", "0")
        out, err = second.communicate(timeout=120)
        (line,) = [json.loads(x) for x in out.splitlines()]
        assert second.returncode == 2 and "does not answer" in line["error"] and line["spooled"]
        assert len([p for p in spool.iterdir() if p.suffix == ".h5"]) == 1

        restart_broker()  # the worker reconnects by itself
        flush = uploader(serve.url, tokens["robot"], "--spool", spool, "--retries", "5")
        out, err = flush.communicate(timeout=180)
        assert flush.returncode == 0, (out, err, (tmp_path / "worker.log").read_text())
        (line,) = [json.loads(x) for x in out.splitlines()]
        assert line["status"] == "done"
        assert stored_once(db, recordings[:2])
        assert jobs.unfinished_jobs(db) == []
    finally:
        serve.stop()
        os.killpg(worker.pid, signal.SIGTERM)
        try:
            worker.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(worker.pid, signal.SIGKILL)
    assert "Traceback" not in serve.log.read_text()


def _jobs(store):
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    from jointscope.server.schema import JobRow

    with Session(store.engine) as s:
        rows = list(s.scalars(select(JobRow)))
        s.expunge_all()
        return rows
