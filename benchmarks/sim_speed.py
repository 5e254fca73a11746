"""Benchmark: simulated seconds per wall-clock second of the digital twin, one core.

The default 34 s test (4250 samples at 125 Hz, 32 physics steps per sample), after the JIT
warm-up; fastest of ``--repeat`` runs, for shoulder and elbow excitation and with faults
(friction sticking, backlash), plus peak memory.

Run:  OMP_NUM_THREADS=1 taskset -c 0 python benchmarks/sim_speed.py [--repeat 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import resource
import time

from jointscope.sim.scenario import Scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    cases = {
        "healthy, shoulder excitation": Scenario(),
        "healthy, elbow excitation": Scenario().with_overrides({"test.excited": "elbow"}),
        "shoulder friction 4 N·m (sticking)": Scenario().with_overrides(
            {"faults.shoulder_friction": 4.0}),
        "elbow backlash 1e-3 rad": Scenario().with_overrides({"faults.elbow_backlash": 1e-3}),
    }
    t0 = time.perf_counter()
    Scenario().simulate()  # JIT warm-up (or load from numba's cache)
    warmup = time.perf_counter() - t0
    rows = {}
    for label, sc in cases.items():
        best = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            rec = sc.simulate()
            best = min(best, time.perf_counter() - t0)
        rows[label] = {"wall_s": round(best, 4), "real_time_factor": round(rec.duration / best)}
    result = {"simulated_s": rec.duration, "warmup_s": round(warmup, 2), "cases": rows,
              "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"simulated test: {rec.duration:.1f} s; first run (JIT or cache load) {warmup:.2f} s")
        for label, r in rows.items():
            print(f"  {label:<40} {r['wall_s']:.3f} s  = {r['real_time_factor']}× real time")
        print(f"  peak RSS of the process: {result['peak_rss_mb']} MB")


if __name__ == "__main__":
    main()
