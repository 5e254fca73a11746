"""Benchmark: the Hilbert kind rule (monitor/kind.py ``hilbert_kind``) on twin fleets.

For every fault visit, each test's change of ln|H/G| against its robot's baseline is fitted
with the baseline resonances' shift and damping shapes; the shifts are summed over the
visit's tests (``all``) or taken from the faulty joint's own test (``own``); the visit is
called backlash if the sum exceeds a threshold. The share called right per threshold, the
frequency-shift rule of ``physics_kind`` beside it. The joint is given (the true one).

Fleets, simulated here (their FRFs and transforms are needed): the two-link twin's
detection suite without held-out or non-fault visits (12 robots, 336 tests), and a UR5
fleet of 2 robots of another seed (4242; 492 tests) at the benchmark's upright posture.

Run:  python benchmarks/kind_hilbert.py [--ur5-robots N] [-j J] [--json OUT]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from jointscope.monitor.kind import hilbert_kind, physics_kind
from jointscope.monitor.signatures import fleet_tests

THRESHOLDS = (0.0, 0.002, 0.003, 0.005, 0.008)
ROOT = Path(__file__).resolve().parents[1]


def evaluate(suite, workers: int) -> dict:
    base: dict = {}
    faults: list = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for case, result in fleet_tests(suite, workers=workers):
            names = list(result.channels)
            G = np.array([result.channels[n].frf.values for n in names])
            H = np.array([result.channels[n].htf for n in names])
            C = np.array([result.channels[n].frf.coherence for n in names])
            if case.role == "baseline":
                base.setdefault((case.robot, case.excited), []).append((G, H, C))
            elif case.role == "fault":
                faults.append((case, np.asarray(result.f), G, H))
        stats = {k: (np.mean([np.log(np.abs(g)) for g, _, _ in v], 0),
                     np.mean([np.log(np.abs(h / g)) for g, h, _ in v], 0),
                     np.mean([c for _, _, c in v], 0)) for k, v in base.items()}
        visits: dict = {}
        for case, f, G, H in faults:
            lm, lr, w = stats[(case.robot, case.excited)]
            visits.setdefault((case.robot, case.fault, case.severity), {})[case.excited] = (
                f, G, H, lm, lr, w)
        rows = []
        for (_, fault, severity), tests in visits.items():
            joint, kind = suite.fault_joint(fault), suite.fault_kind(fault)
            own = hilbert_kind([tests[joint]])
            every = hilbert_kind(list(tests.values()))
            f, G, _, lm, _, w = tests[joint]
            old = physics_kind(f, G, lm, w)
            rows.append({"fault": fault, "kind": kind, "severity": severity,
                         "own": own.shift, "all": every.shift,
                         "shift_rule": None if old is None else old.kind})
    out: dict = {"visits": len(rows),
                 "shift_rule_right": float(np.mean([r["shift_rule"] == r["kind"]
                                                    for r in rows]))}
    for tau in THRESHOLDS:
        def right(mode, sel=rows, tau=tau):
            return float(np.mean([("backlash" if r[mode] > tau else "friction") == r["kind"]
                                  for r in sel]))
        out[f"threshold {tau:g}"] = {
            "own": right("own"), "all": right("all"),
            "all_by_fault": {fault: right("all", [r for r in rows if r["fault"] == fault])
                             for fault in sorted({r["fault"] for r in rows})}}
    out["rows"] = rows
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ur5-robots", type=int, default=2)
    ap.add_argument("-j", "--jobs", type=int, default=1)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    from jointscope.sim.fleet import Suite
    from jointscope.sim.serial_fleet import SerialSuite

    results = {
        "twin-2link": evaluate(dataclasses.replace(Suite(), n_holdout=0, changes=()),
                               args.jobs),
        "ur5": evaluate(SerialSuite(str(ROOT / "examples" / "robots" / "ur5.toml"),
                                    posture_deg=(0.0, -90.0, 0.0, -90.0, 0.0, 0.0),
                                    n_robots=args.ur5_robots, n_holdout=0, seed=4242),
                        args.jobs)}
    for name, r in results.items():
        print(name, f"{r['visits']} visits; frequency-shift rule right {r['shift_rule_right']:.0%}")
        for tau in THRESHOLDS:
            e = r[f"threshold {tau:g}"]
            print(f"  threshold {tau:g}: own test {e['own']:.0%}, all tests {e['all']:.0%}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
