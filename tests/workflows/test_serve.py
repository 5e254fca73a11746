"""``jointscope demo --serve`` in a subprocess: the fleet uploaded through the API of a
local service, the dashboard's URL and a user printed; the fleet page shows the robots;
Ctrl-C (SIGINT) stops it cleanly."""

import re
import signal
import subprocess
import sys
import time

import pytest


def test_demo_serve_shows_the_fleet_and_stops_on_ctrl_c(tmp_path):
    httpx = pytest.importorskip("httpx")
    pytest.importorskip("uvicorn")
    proc = subprocess.Popen(
        [sys.executable, "-m", "jointscope.cli", "demo", "--serve", "--port", "0",
         "--no-browser", "--weeks", "1", "--serve-for", "300", "-o", str(tmp_path / "demo")],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        out = ""
        deadline = time.monotonic() + 240
        while "Ctrl-C stops" not in out:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, f"demo --serve ended early: {out}"
            assert time.monotonic() < deadline, f"no URL printed in time: {out}"
            out += line
        url = re.search(r"(http://127\.0\.0\.1:\d+)/fleet", out).group(1)
        user = re.search(r"Sign in as\s+(\S+)", out).group(1)
        password = re.search(r"password\s+(\S+)", out).group(1)
        with httpx.Client(base_url=url, timeout=30, follow_redirects=True) as c:
            page = c.get("/login")
            csrf = re.search(r'name="csrf" value="([^"]+)"', page.text).group(1)
            r = c.post("/login", data={"name": user, "password": password, "csrf": csrf})
            assert r.status_code == 200 and r.url.path == "/fleet"
            for rid in ("twin-1", "twin-2", "twin-3", "twin-4"):
                assert f'href="/robots/{rid}"' in r.text
            assert '<svg class="spark"' in r.text  # assessed tests, with their scores
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
        assert proc.returncode == 0 and "stopped." in rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
