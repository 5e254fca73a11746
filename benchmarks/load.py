"""Benchmark: the fleet service under load — N robots uploading at once over loopback.

A real deployment on this machine: ``jointscope serve`` (PostgreSQL, Redis broker) and 1 or 2
``jointscope worker`` processes; N client threads, one per robot with its own robot token,
each uploading its K recordings one after another without waiting for the outcome (a cell
fires and forgets; its uploader polls later). Every robot has a baseline (set before the
clock starts), so every test is analysed, stored and assessed as in the plant.

Before the clock starts, a robot of its own uploads two tests per worker process (each
worker's first jobs import the analysis; a plant's workers run for weeks). Measured per
number of workers, in one run:

* tests per second end to end: N·K tests over the time from the first upload's start to
  the last job's finish (from the jobs table);
* upload latency (request until 202): p50, p95, max;
* database bytes per test: the growth of ``pg_database_size`` over the timed uploads
  divided by their number (tables, indexes, TOAST), and the largest tables;
* the speed-up of 2 workers over 1, and the projection for a fleet of 10,000 robots testing
  two configurations a week (20,000 tests);
* where the CPU goes: CPU seconds per test of the API server, the workers (with their reader
  children), PostgreSQL, Redis and the clients, from /proc over the timed phase. On a
  2-core machine the throughput cannot exceed 2 / (their sum) tests per second.

The targets (issue 16): that week in under 15 minutes on this 2-core machine, 2 workers at
least 1.7x one, at most 60 KB of database per test. They are printed beside the numbers,
never asserted: timings depend on the machine and what else runs on it.

Run:  python benchmarks/load.py [--robots 20 --tests 10 --workers 1,2] [--json]
      (needs PostgreSQL on 127.0.0.1:5432 and Redis on 127.0.0.1:6379; talks to nothing else)
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import asdict, dataclass, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "jointscope.cli"]
PG_ADMIN = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
REDIS = "redis://127.0.0.1:6379/14"
FLEET_WEEK = 20_000  # 10,000 robots x 2 test configurations
TARGETS = {"week_minutes": 15.0, "speedup": 1.7, "kb_per_test": 60.0}


@dataclass(frozen=True)
class Run:
    workers: int
    concurrency: int
    tests: int
    seconds: float
    tests_per_s: float
    upload_p50_ms: float
    upload_p95_ms: float
    upload_max_ms: float
    failed_jobs: int
    db_bytes_per_test: float
    largest_tables: dict
    week_minutes: float
    cpu_ms_per_test: dict


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_recordings(folder: Path, n: int) -> list[Path]:
    """``n`` distinct recordings of the twin: three healthy ones for the baseline, then
    healthy and shoulder-friction tests alternating (simulated once, before any clock)."""
    from jointscope import io
    from jointscope.sim.scenario import Scenario

    base = Scenario(seed=7, recorded_at="2026-03-02T08:00:00+00:00")
    paths = []
    for i in range(n):
        sc = base if i < 3 or i % 2 else base.with_overrides(
            {"faults.shoulder_friction": 0.5 + 0.1 * i})
        sc = sc.with_overrides({"recorded_at": f"2026-03-{2 + i % 26:02d}T08:00:00+00:00"})
        path = folder / f"rec{i:03d}.h5"
        io.write(sc.simulate(repeat_index=i), path)
        paths.append(path)
    return paths


def fresh_database(name: str) -> str:
    from sqlalchemy import create_engine, text

    admin = create_engine(PG_ADMIN, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        c.execute(text(f'CREATE DATABASE "{name}"'))
    admin.dispose()
    return f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"


def drop_database(name: str) -> None:
    from sqlalchemy import create_engine, text

    admin = create_engine(PG_ADMIN, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    admin.dispose()


def db_size(store) -> int:
    with store.engine.connect() as c:
        return int(c.exec_driver_sql("select pg_database_size(current_database())").scalar())


def table_sizes(store) -> dict[str, int]:
    with store.engine.connect() as c:
        rows = c.exec_driver_sql(
            "select relname, pg_total_relation_size(relid) from pg_catalog.pg_statio_user_tables"
        ).all()
    return {name: int(size) for name, size in rows}


def setup_fleet(store, robots: int, baseline_files: list[Path]) -> dict[str, str]:
    """Register the robots, give each its baseline, and a robot token each."""
    from jointscope.monitor import service
    from jointscope.robot import RobotSpec
    from jointscope.server import auth

    spec = RobotSpec.from_toml(ROOT / "examples" / "robot_twin.toml")
    tokens = {}
    for i in range(robots):
        rid = f"load-{i:04d}"
        service.add_robot(store, replace(spec, id=rid))
        ids = [service.ingest_file(store, p, robot_id=rid, new_config=True).test
               for p in baseline_files]
        service.set_baseline(store, rid, ids)
        tokens[rid] = auth.create_token(store, "robot", rid, name=f"bench {rid}").token
    return tokens


def start(args: list[str], log: Path) -> subprocess.Popen:
    with open(log, "ab") as fh:
        return subprocess.Popen([*CLI, *args], stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


_TICK = os.sysconf("SC_CLK_TCK")


def _proc_stat(pid: int) -> tuple[int, list[int]] | None:
    """(parent pid, [utime, stime, cutime, cstime]) in clock ticks, or None if gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return int(fields[1]), [int(x) for x in fields[11:15]]


def cpu_seconds(roots: dict[str, list[int]], by_name: dict[str, str]) -> dict[str, float]:
    """CPU seconds so far of each group: the process trees under ``roots`` (children that
    ended and were waited for included), and every process whose name is in ``by_name``."""
    stats = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _proc_stat(int(entry.name))
            if st is not None:
                try:
                    comm = (entry / "comm").read_text().strip()
                except OSError:
                    continue
                stats[int(entry.name)] = (st[0], st[1], comm)
    out = {}
    for group, pids in roots.items():
        members, frontier = set(pids), list(pids)
        while frontier:
            parent = frontier.pop()
            kids = [p for p, (pp, _, _) in stats.items() if pp == parent and p not in members]
            members.update(kids)
            frontier.extend(kids)
        out[group] = sum(sum(stats[p][1]) for p in members if p in stats) / _TICK
    for comm, group in by_name.items():
        out[group] = sum(sum(t) for _, t, c in stats.values() if c == comm) / _TICK
    own = os.times()  # this process alone: the client threads
    out["clients"] = own.user + own.system
    return out


def wait_for(check, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {what}")
        time.sleep(0.2)


def _states(store) -> dict[str, int]:
    from sqlalchemy import func, select
    from sqlalchemy.orm import Session

    from jointscope.server.schema import JobRow

    with Session(store.engine) as s:
        return dict(s.execute(select(JobRow.status, func.count()).group_by(JobRow.status)).all())


def one_run(workers: int, concurrency: int, robots: int, files: list[Path], tmp: Path) -> Run:
    import httpx
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    from jointscope.monitor import service
    from jointscope.server.schema import JobRow

    name = f"jointscope_load_{uuid.uuid4().hex[:8]}"
    url = fresh_database(name)
    queue = f"jointscope-load-{uuid.uuid4().hex[:8]}"
    store = service.open_store(url)
    store.upgrade()
    procs = []
    try:
        tokens = setup_fleet(store, robots + 1, files[:3])
        warm_robot = max(tokens)  # the last one: warms the workers up, not measured
        warm_token = tokens.pop(warm_robot)
        tests = files[3:]
        port = free_port()
        common = ["--db", url, "--broker", REDIS, "--queue", queue,
                  "--upload-dir", str(tmp / f"uploads-{workers}")]
        logs = [tmp / f"serve-{workers}.log"] + [tmp / f"worker-{workers}-{i}.log"
                                                 for i in range(workers)]
        procs.append(start(["serve", "--port", str(port), *common], logs[0]))
        for i in range(workers):
            procs.append(start(["worker", *common, "--concurrency", str(concurrency)],
                               logs[1 + i]))
        base = f"http://127.0.0.1:{port}/api/v1"

        def up() -> bool:
            try:
                return httpx.get(f"{base}/health", timeout=1).status_code == 200
            except httpx.TransportError:
                return False

        wait_for(up, 60, "the server")
        wait_for(lambda: all("ready" in p.read_text(errors="replace") for p in logs[1:]),
                 60, "the workers")
        # Warm-up, not measured: each worker process's first jobs import the analysis and
        # compile what numba compiles; a plant's workers run for weeks.
        n_warm = min(len(tests), 2 * workers * concurrency)
        with httpx.Client(headers={"Authorization": f"Bearer {warm_token}"}, timeout=120) as h:
            for path in tests[:n_warm]:
                with open(path, "rb") as fh:
                    h.post(f"{base}/tests", files={"file": (path.name, fh)}).raise_for_status()
        wait_for(lambda: _states(store) == {"done": n_warm}, 600, "the warm-up jobs")
        before = db_size(store)
        tables_before = table_sizes(store)
        latencies: list[float] = []
        errors: list[str] = []
        lock = threading.Lock()

        def robot(rid: str, token: str) -> None:
            with httpx.Client(headers={"Authorization": f"Bearer {token}"},
                              timeout=120) as http:
                for path in tests:
                    t0 = time.perf_counter()
                    with open(path, "rb") as fh:
                        r = http.post(f"{base}/tests", files={"file": (path.name, fh)})
                    dt = time.perf_counter() - t0
                    with lock:
                        latencies.append(dt)
                        if r.status_code != 202:
                            errors.append(f"{rid} {path.name}: {r.status_code} {r.text[:200]}")

        threads = [threading.Thread(target=robot, args=item) for item in tokens.items()]
        groups = {"server": [procs[0].pid], "workers": [p.pid for p in procs[1:]]}
        names = {"postgres": "postgres", "redis-server": "redis"}
        cpu_before = cpu_seconds(groups, names)
        t_start = time.time()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        total = len(tests) * robots

        def finished() -> bool:
            states = _states(store)
            return sum(states.values()) == total + n_warm and set(states) <= {"done", "failed"}

        wait_for(finished, 3600, "every job")
        cpu_after = cpu_seconds(groups, names)
        cpu = {k: round(1000 * (cpu_after[k] - cpu_before[k]) / total, 1) for k in cpu_after}
        cpu["sum"] = round(sum(cpu.values()), 1)
        with Session(store.engine) as s:
            rows = list(s.scalars(select(JobRow).where(JobRow.robot_id != warm_robot)))
        t_end = max(r.finished_at.timestamp() for r in rows)
        failed = sum(r.status == "failed" for r in rows)
        if errors or failed:
            print(f"{len(errors)} upload errors, {failed} failed jobs; first: "
                  f"{(errors or [r.error for r in rows if r.status == 'failed'])[:3]}",
                  file=sys.stderr)
        seconds = t_end - t_start
        after = table_sizes(store)
        grown = {k: after[k] - tables_before.get(k, 0) for k in after}
        largest = dict(sorted(((k, round(v / total)) for k, v in grown.items()),
                              key=lambda kv: -kv[1])[:5])
        q = statistics.quantiles(latencies, n=20)
        return Run(workers=workers, concurrency=concurrency, tests=total, seconds=round(seconds, 2),
                   tests_per_s=round(total / seconds, 2),
                   upload_p50_ms=round(1000 * statistics.median(latencies), 1),
                   upload_p95_ms=round(1000 * q[18], 1),
                   upload_max_ms=round(1000 * max(latencies), 1), failed_jobs=failed,
                   db_bytes_per_test=round((db_size(store) - before) / total),
                   largest_tables=largest,
                   week_minutes=round(FLEET_WEEK / (total / seconds) / 60, 1),
                   cpu_ms_per_test=cpu)
    finally:
        for p in procs:
            stop(p)
        store.close()
        drop_database(name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=20, help="concurrent robots (threads)")
    ap.add_argument("--tests", type=int, default=10, help="tests each robot uploads")
    ap.add_argument("--workers", default="1,2", help="worker counts to compare; NxC: N "
                    "workers of C processes each (default 1 process)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--out", type=Path, help="also write the result (JSON) here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="jointscope-load-") as d:
        tmp = Path(d)
        files = make_recordings(tmp, 3 + args.tests)
        runs = []
        for item in args.workers.split(","):
            n, _, c = item.partition("x")
            runs.append(one_run(int(n), int(c or 1), args.robots, files, tmp))
    by = {r.workers: r for r in runs if r.concurrency == 1}
    result = {"robots": args.robots, "tests_per_robot": args.tests, "cpus": os.cpu_count(),
              "runs": [asdict(r) for r in runs], "targets": TARGETS}
    if 1 in by and 2 in by:
        result["speedup_2_over_1"] = round(by[2].tests_per_s / by[1].tests_per_s, 2)
    if args.out:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{args.robots} robots x {args.tests} tests, {os.cpu_count()} CPUs")
    for r in runs:
        print(f"  {r.workers} worker(s) x {r.concurrency}: {r.tests_per_s} tests/s "
              f"({r.tests} in {r.seconds} s), "
              f"upload p50 {r.upload_p50_ms} ms p95 {r.upload_p95_ms} ms, "
              f"{r.db_bytes_per_test / 1000:.1f} KB/test, a fleet week (20,000 tests) in "
              f"{r.week_minutes} min; failed {r.failed_jobs}")
        print(f"    CPU ms per test: {r.cpu_ms_per_test}")
    if "speedup_2_over_1" in result:
        print(f"  2 workers / 1: {result['speedup_2_over_1']}x "
              f"(target >= {TARGETS['speedup']})")
    print(f"  targets: week < {TARGETS['week_minutes']} min, "
          f"<= {TARGETS['kb_per_test']} KB/test")


if __name__ == "__main__":
    main()
