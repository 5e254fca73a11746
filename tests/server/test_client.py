"""The uploader (jointscope upload) against a live server on 127.0.0.1: store and forward
through a spool folder, one outcome line per file."""

import json
import subprocess
import sys
import time

import pytest
from typer.testing import CliRunner

from jointscope.cli import app as cli
from jointscope.monitor import service

from .conftest import free_port, served

pytest.importorskip("uvicorn", reason="the fleet service needs the 'server' extra")


@pytest.fixture
def live_server(config, db):
    from jointscope.server.app import create_app

    with served(create_app(config, store=db)) as url:
        yield url


def run(*args, token):
    res = CliRunner().invoke(cli, ["upload", *args], env={"JOINTSCOPE_TOKEN": token},
                             catch_exceptions=False)
    return res.exit_code, res.stdout, res.stderr


def test_store_and_forward(live_server, tokens, recordings, tmp_path, db):
    spool = tmp_path / "spool"
    down = f"http://127.0.0.1:{free_port()}"
    code, out, err = run(str(recordings[0]), "--server", down, "--spool", str(spool),
                         "--new-config", "--retries", "0", token=tokens["robot"])
    assert code == 2 and out == ""
    assert "cannot reach" in err and "kept in the spool" in err and len(err.splitlines()) == 1
    assert len([p for p in spool.iterdir() if p.suffix == ".h5"]) == 1
    code, out, err = run(str(recordings[1]), "--server", live_server, "--spool", str(spool),
                         "--new-config", "--json", token=tokens["robot"])
    assert code == 0, err
    lines = [json.loads(x) for x in out.splitlines()]
    assert [x["file"] for x in lines] == ["healthy0.h5", "healthy1.h5"]  # the spooled first
    assert [x["status"] for x in lines] == ["done", "done"]
    assert not [p for p in spool.iterdir() if not p.name.startswith(".")]
    assert len(service.tests(db, "twin-1")) == 2
    bad = tmp_path / "notes.bin"
    bad.write_bytes(b"not a recording")
    code, out, err = run(str(bad), str(recordings[0]), "--server", live_server, "--spool",
                         str(spool), token=tokens["robot"])
    assert code == 2
    assert "notes.bin: cannot tell the format" in err and "kept" not in err
    assert "healthy0.h5: test 1 (stored before), level no baseline yet" in out
    assert not [p for p in spool.iterdir() if not p.name.startswith(".")]
    code, out, err = run(str(recordings[0]), "--server", live_server, token="jst_bad")
    assert code == 2 and "invalid API token" in err


def test_jointscope_serve_runs_the_service_in_one_command(tmp_path):
    """The console command: an SQLite file created on start, the API answering, a clean
    stop on SIGTERM."""
    import httpx

    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "jointscope.cli", "serve", "--port", str(port), "--db",
         f"sqlite:///{tmp_path / 'laptop.db'}", "--upload-dir", str(tmp_path / "up")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                r = httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=2)
                break
            except httpx.TransportError:
                assert proc.poll() is None, proc.stderr.read()
                assert time.monotonic() < deadline, "serve did not answer"
                time.sleep(0.2)
        assert r.json()["status"] == "ok"
        r = httpx.get(f"http://127.0.0.1:{port}/api/v1/status", timeout=5)
        assert r.status_code == 401 and "no API token" in r.json()["error"]
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    # Uvicorn shuts down cleanly, then re-raises the signal it caught (exit by SIGTERM).
    assert proc.returncode in (0, -15) and "Traceback" not in err, err
    assert (tmp_path / "laptop.db").is_file()
    assert "serving http://127.0.0.1" in err and "GET /api/v1/status 401" in err


def test_upload_without_files_needs_a_spool(tokens):
    code, out, err = run("--server", "http://127.0.0.1:9", token=tokens["robot"])
    assert code == 2 and out == "" and "Traceback" not in err
    assert err.strip().splitlines() == [
        "error: name the recordings to upload, or give --spool DIR to send what waits there"]
    assert tokens["robot"] not in err
