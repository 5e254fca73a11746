"""Study: do the tests that *hold* the faulty joint tell friction from backlash?

A sixth idea for issue 15's model-free kind rule. The rules tried so far read the faulty
joint's own test, where the joint moves a lot and both faults act as amplitude-dependent
damping or stiffness of similar form. In the visit's other tests the faulty joint is held
by its controller and moves only by its gear's deflection — small motion, where the two
elements are opposites by their place in the drive:

* friction added *across the joint* acts in parallel with the gear (between the two links);
  at small motion it sticks, the joint is locked past its gear's compliance, and the modes
  the gear takes part in get *stiffer* (move up);
* a gap sits *in series* with the gear's stiffness; at small motion (where the test's
  torque reverses the gear's load) the link is free of the gear and those modes get
  *softer* (move down).

Per fault visit and per test, the change of ln|G| against its robot's baseline mean is
fitted with a resonance shift and a damping change (:func:`jointscope.monitor.kind.
physics_kind`); reported per visit: the own test's shift and the held tests' shifts (their
sum, and each). The joint is given.

Fleets: simulated here (``--spec``, ``--robots``: every test of 3 healthy visits and every
fault at every severity), or a fleet ``bench detection --model`` kept (``--kept FILE``).

Run:  python benchmarks/kind_held.py [--spec examples/robots/ur5.toml | twin-2link]
      [--posture 0,-90,0,-90,0,0] [--robots 2] [-j 2] [--kept FILE] [--json OUT]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import numpy as np

from jointscope.monitor.kind import physics_kind
from jointscope.workflows.detection import keep_tests, load_kept
from kind_rule import fault_joint

ROOT = Path(__file__).resolve().parents[1]
SEVERITIES = ("low", "moderate", "high")


def simulate(args) -> Path:
    from jointscope.monitor.signatures import fleet_tests

    if args.spec == "twin-2link":
        from jointscope.sim.fleet import Suite

        suite = dataclasses.replace(Suite(n_robots=args.robots, seed=args.seed), n_holdout=0,
                                    changes=(), n_baseline=3)
        name = "twin-2link"
    else:
        from jointscope.sim.serial_fleet import SerialSuite

        posture = tuple(float(v) for v in args.posture.split(","))
        suite = SerialSuite(spec=args.spec, posture_deg=posture, n_robots=args.robots,
                            n_baseline=3, seed=args.seed)
        name = suite.model
    path = Path(tempfile.gettempdir()) / "jointscope-bench" / (
        f"held-{name}-{args.seed}-{args.robots}.npz")
    if path.exists():
        return path
    tests = []
    for item in fleet_tests(suite, workers=args.jobs,
                            on_test=lambda d, n: print(f"\r{d}/{n} tests", end="", flush=True)):
        tests.append(item)
    print()
    keep_tests(tests, path)
    return path


def visit_fits(path) -> list[dict]:
    """Per fault visit: its label and, per excited joint, the fitted (shift, damping)."""
    cases, _, by = load_kept(path)
    joints = list(by)
    fits: dict[tuple, dict] = {}
    labels: dict[tuple, tuple] = {}
    for excited, (f, G, C) in by.items():
        idx = [i for i, c in enumerate(cases) if c.excited == excited]
        base: dict[int, list[int]] = {}
        for k, i in enumerate(idx):
            if cases[i].role == "baseline":
                base.setdefault(cases[i].robot, []).append(k)
        ref = {}
        with np.errstate(divide="ignore"):
            for r, mine in base.items():
                ref[r] = (np.mean([np.log(np.abs(G[m])) for m in mine], axis=0),
                          np.mean([C[m] for m in mine], axis=0))
        for k, i in enumerate(idx):
            c = cases[i]
            if c.role not in ("fault", "holdout", "baseline"):
                continue
            lm, w = ref[c.robot]
            r = physics_kind(np.asarray(f, float), G[k].astype(complex), lm, w)
            key = (c.robot, c.session)
            labels[key] = c
            fits.setdefault(key, {})[excited] = (
                (np.nan, np.nan) if r is None else (r.shift, r.damping))
    out = []
    for key, c in labels.items():
        if c.role != "fault":
            continue
        joint = fault_joint(c.fault, joints)
        per = fits[key]
        held = [per[e][0] for e in joints if e != joint and e in per]
        out.append({"robot": c.robot, "joint": joint, "kind": c.fault.rsplit("_", 1)[1],
                    "severity": c.severity, "own_shift": per[joint][0],
                    "own_damping": per[joint][1], "held_shift_sum": float(np.nansum(held)),
                    "held_shifts": {e: per[e][0] for e in joints if e != joint},
                    "held_dampings": {e: per[e][1] for e in joints if e != joint}})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples/robots/ur5.toml"))
    ap.add_argument("--posture", default="0,-90,0,-90,0,0")
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("--seed", type=int, default=555)
    ap.add_argument("-j", "--jobs", type=int, default=2)
    ap.add_argument("--kept", type=Path)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    path = args.kept or simulate(args)
    points = visit_fits(path)
    for kind in ("friction", "backlash"):
        for joint in sorted({p["joint"] for p in points}):
            sel = [p for p in points if p["kind"] == kind and p["joint"] == joint
                   and p["severity"] != "low"]
            print(f"{kind:9s} {joint:22s} own "
                  + " ".join(f"{p['own_shift']:+.3f}" for p in sel) + " | held sum "
                  + " ".join(f"{p['held_shift_sum']:+.3f}" for p in sel))
    if args.json:
        args.json.write_text(json.dumps({"kept": str(path), "points": points}, indent=1))


if __name__ == "__main__":
    main()
