"""The engine's model-free kind rule on the faulty joint's own tests (issue 15, item 5).

The seventh idea, and the one the engine uses (:func:`jointscope.monitor.kind.harmonic_kind`;
method.md §6): per test the analysis demodulates every response at 1, 2 and 3 × the sweep's
phase per 2 Hz band, referred to the recorded command (:mod:`jointscope.signal.harmonics`);
the change of the third harmonic against the baseline's mean, divided by the test's own FRF
at three times the frequency, points along +1 for a friction torque (a command error through
the velocity loop) and into the other half-plane for a gap; the even harmonics rising over
the odd ones is a gap as well. Backlash if either says so, else friction.

Every visit's own test (the faulty joint excited; the joint given, as the engine has it from
its localisation) and three healthy visits per robot and joint are simulated, analysed as
``jointscope ingest`` would (``analysis.analyze``), stacked (``TestArrays.from_result``), the
healthy ones made a baseline (``baseline_of``) — the engine's own path, nothing re-implemented.
Reported: the share of fault visits whose kind is right, over all severities and over the
moderate and high ones, per joint, and the phases' range per kind.

The rule's one choice (the phase's sign as the boundary, the even excess's 0) was read off
seed 555's robots; seed 556's are robots it has not seen.

Run:  python benchmarks/kind_phase.py [--spec examples/robots/ur5.toml | panda | twin-2link]
      [--robots 2] [--seed 555] [-j 1] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from jointscope.analysis import analyze
from jointscope.monitor.kind import harmonic_kind
from jointscope.monitor.stack import TestArrays, baseline_of
from jointscope.plan import TestPlan
from jointscope.workflows.detection import BENCH_POSTURES
from kind_harmonics import own_tests, run_cases

ROOT = Path(__file__).resolve().parents[1]


def _analysed(job):
    suite, case = job
    plan = suite.plan(case.excited) or TestPlan()  # the two-link twin's: the thesis's plan
    return case, TestArrays.from_result(analyze(suite.simulate(case), plan))


def visit_kinds(results) -> list[dict]:
    """Per fault visit: the truth and what the harmonics rule says."""
    groups: dict = {}
    for case, arrays in results:
        groups.setdefault((case.robot, case.excited), []).append((case, arrays))
    out = []
    for items in groups.values():
        baseline = baseline_of([a for c, a in items if c.role == "baseline"])
        for case, arrays in items:
            if case.role != "fault":
                continue
            k = harmonic_kind(arrays.harmonic_f, arrays.harmonics, baseline)
            out.append({"robot": case.robot, "joint": case.excited,
                        "kind": case.fault.rsplit("_", 1)[1], "severity": case.severity,
                        "said": None if k is None else k.kind,
                        "phase": None if k is None else k.phase,
                        "even": None if k is None or not np.isfinite(k.even) else k.even,
                        "bands": 0 if k is None else k.bands})
    return out


def _share(points) -> float | None:
    return float(np.mean([p["said"] == p["kind"] for p in points])) if points else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="ur5",
                    help="ur5, panda (examples/robots), a serial robot's spec file, or "
                         "'twin-2link' for the thesis's arm")
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("--seed", type=int, default=555)
    ap.add_argument("-j", "--jobs", type=int, default=1)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    start = time.perf_counter()
    spec, posture = args.spec, None
    if spec != "twin-2link":
        path = Path(spec) if Path(spec).is_file() else ROOT / "examples/robots" / f"{spec}.toml"
        spec, posture = str(path), BENCH_POSTURES.get(path.stem)
    suite, cases = own_tests(spec, posture, args.robots, args.seed)
    results = run_cases(_analysed, suite, cases, args.jobs)
    points = visit_kinds(results)
    strong = [p for p in points if p["severity"] != "low"]
    joints = list(dict.fromkeys(p["joint"] for p in points))
    phases = {kind: [p["phase"] for p in strong if p["kind"] == kind and p["phase"] is not None]
              for kind in ("friction", "backlash")}
    out = {"spec": args.spec, "posture_deg": posture, "robots": args.robots, "seed": args.seed,
           "visits": len(points), "right_all": _share(points),
           "right_moderate_high": _share(strong),
           "right_moderate_high_by_kind": {k: _share([p for p in strong if p["kind"] == k])
                                           for k in ("friction", "backlash")},
           "right_moderate_high_by_joint": {j: _share([p for p in strong if p["joint"] == j])
                                            for j in joints},
           "no_kind": sum(p["said"] is None for p in points),
           "phase_range_moderate_high": {k: [min(v), max(v)] if v else None
                                         for k, v in phases.items()},
           "seconds": time.perf_counter() - start, "points": points,
           "command": f"python benchmarks/kind_phase.py --spec {args.spec} "
                      f"--robots {args.robots} --seed {args.seed}"}
    print(f"{args.spec}, seed {args.seed}: kind right in {out['right_all']:.3f} of "
          f"{len(points)} fault visits, {out['right_moderate_high']:.3f} of the {len(strong)} "
          f"moderate and high ({sum(p['said'] == p['kind'] for p in strong)} right); "
          f"no kind {out['no_kind']}")
    for j, v in out["right_moderate_high_by_joint"].items():
        print(f"  {j}: {v:.3f}")
    print(f"  phase (moderate+high) friction {out['phase_range_moderate_high']['friction']}, "
          f"backlash {out['phase_range_moderate_high']['backlash']}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
