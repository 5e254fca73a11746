"""``jointscope demo --serve`` in a subprocess: the fleet uploaded through the API of a
local service, the dashboard's URL and a user printed; the fleet page shows the robots;
Ctrl-C (SIGINT) stops it cleanly."""

import queue
import re
import signal
import subprocess
import sys
import threading
import time

import pytest


def test_demo_serve_shows_the_fleet_and_stops_on_ctrl_c(tmp_path):
    httpx = pytest.importorskip("httpx")
    pytest.importorskip("uvicorn")
    # A shell without job control starts background jobs with SIGINT ignored, and a child
    # inherits that (Python then installs no KeyboardInterrupt): give the demo the default,
    # as a terminal's Ctrl-C finds it, wherever the suite itself was started from.
    proc = subprocess.Popen(
        [sys.executable, "-m", "jointscope.cli", "demo", "--serve", "--port", "0",
         "--no-browser", "--weeks", "1", "--serve-for", "300", "-o", str(tmp_path / "demo")],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout] + [lines.put(None)],
                     daemon=True).start()
    try:
        out = ""
        deadline = time.monotonic() + 240
        # Whitespace-insensitive, and never blocked on a read past the deadline.
        while "Ctrl-C stops" not in " ".join(out.split()):
            try:
                line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no URL printed in time: {out}") from None
            assert line is not None, f"demo --serve ended early: {out}"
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
        proc.wait(timeout=60)
        rest = ""
        while (line := lines.get(timeout=10)) is not None:
            rest += line
        assert proc.returncode == 0 and "stopped." in rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
