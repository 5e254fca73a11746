"""Benchmark: what the serial models' libraries make of changes that are not joint faults.

A library's recognition threshold (:attr:`jointscope.monitor.signatures.SignatureLibrary.
recognised`) is what keeps a structural change from being named a joint fault. This
simulates, for each example robot model and sensor set, the benchmark's fleet (10 robots,
the benchmark's posture and seed) with its five baseline visits and the two non-fault changes of
:data:`jointscope.sim.serial_fleet.SERIAL_CHANGES` only — a tool of a tenth of the moving
mass at the flange, a 20 % heavier middle link — and reports per change how many visits
alert, and the similarity of each to the closest signature of the model's library (the
fault visits are the benchmark's: ``bench detection --model M --sensors S``).

Run:  python benchmarks/serial_changes.py [--models ur5,panda]
          [--sensors accelerometers,controller,both] [-j 2] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from jointscope.monitor.signatures import fleet_tests
from jointscope.sim.serial_fleet import SERIAL_CHANGES, SerialSuite
from jointscope.workflows.detection import (
    BENCH_POSTURES,
    assess_fleet,
    model_library,
    sessions_of,
)

ROOT = Path(__file__).resolve().parents[1]
ALERT = 3.0


def changes_of(model: str, sensors: str, workers: int) -> dict:
    spec = ROOT / "examples" / "robots" / f"{model}.toml"
    suite = SerialSuite(str(spec), posture_deg=BENCH_POSTURES[model], n_robots=10,
                        friction_shares={}, backlash_shares={}, response_set=sensors,
                        changes=tuple(SERIAL_CHANGES))
    library, source = model_library(suite)
    start = time.perf_counter()
    tests = list(fleet_tests(suite, workers=workers))
    visits = sessions_of(assess_fleet(suite, tests, library=library), suite)
    out = {"model": model, "sensors": sensors, "library": source, "tests": len(tests),
           "threshold": library.recognised,
           "seconds": round(time.perf_counter() - start, 1), "changes": {}}
    for name in SERIAL_CHANGES:
        mine = [v for v in visits if v.fault == name]
        out["changes"][name] = {
            "visits": len(mine),
            "alerted": float(np.mean([v.score >= ALERT for v in mine])),
            "score_median": float(np.median([v.score for v in mine])),
            "similarities": sorted(round(float(v.similarity), 3) for v in mine
                                   if v.similarity is not None)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="ur5,panda")
    ap.add_argument("--sensors", default="accelerometers,controller,both")
    ap.add_argument("-j", "--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    out = []
    for model in args.models.split(","):
        for sensors in args.sensors.split(","):
            r = changes_of(model, sensors, args.jobs)
            out.append(r)
            print(f"{model}, {sensors} ({r['tests']} tests, {r['seconds']:.0f} s; library "
                  f"{Path(r['library']).name if r['library'] else 'none'}):")
            for name, c in r["changes"].items():
                s = c["similarities"]
                named = sum(v >= r["threshold"] for v in s)
                print(f"  {name}: alerted {c['alerted']:.0%} (median score "
                      f"{c['score_median']:.1f}); closest signature "
                      f"{min(s, default=float('nan')):.2f}–{max(s, default=float('nan')):.2f}"
                      f", {named} of {len(s)} at or above the library's {r['threshold']:.2f}")
            if args.json:
                args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
