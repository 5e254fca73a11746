"""Benchmark: the model-free kind rule (monitor/kind.py) on twin fleets.

For every fault visit of a fleet, the test exciting the faulty joint is compared with its
robot's baseline (the mean ln|G| and coherence of its healthy baseline visits) and called
friction or backlash by the frequency-shift rule; the share called right, per fault kind,
joint and severity. The joint is given (the true one: the engine's model-free localisation
names it in ≥ 99 % of these visits, validation.md).

Fleets: the two-link twin's detection suite (simulated here: 12 robots, no held-out or
non-fault visits), and the UR5 and Panda benchmark fleets as ``bench detection --model``
keeps them (``<tmp>/jointscope-bench/<model>-<seed>-<robots>.npz``; run that first).

Run:  python benchmarks/kind_rule.py [--twin] [--kept FILE ...] [--json OUT]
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


def fault_joint(fault: str, joints) -> str:
    for j in sorted(joints, key=len, reverse=True):
        if fault.startswith(j + "_"):
            return j
    raise ValueError(fault)


def evaluate(path) -> dict:
    cases, _, by = load_kept(path)
    rows = []
    for joint, (f, G, C) in by.items():
        idx = [i for i, c in enumerate(cases) if c.excited == joint]
        base: dict[int, list[int]] = {}
        for k, i in enumerate(idx):
            if cases[i].role == "baseline":
                base.setdefault(cases[i].robot, []).append(k)
        for k, i in enumerate(idx):
            c = cases[i]
            if c.role != "fault" or fault_joint(c.fault, by) != joint:
                continue
            mine = base[c.robot]
            lm = np.mean([np.log(np.abs(G[m])) for m in mine], axis=0)
            w = np.mean([C[m] for m in mine], axis=0)
            r = physics_kind(np.asarray(f, float), G[k].astype(complex), lm, w)
            rows.append({"fault": c.fault, "kind": c.fault.rsplit("_", 1)[1], "joint": joint,
                         "severity": c.severity, "called": None if r is None else r.kind,
                         "shift": None if r is None else r.shift,
                         "damping": None if r is None else r.damping})
    out: dict = {"visits": len(rows)}

    def rate(sel):
        sel = list(sel)
        return None if not sel else float(np.mean([r["called"] == r["kind"] for r in sel]))

    out["right"] = rate(rows)
    out["right_moderate_high"] = rate(r for r in rows if r["severity"] != "low")
    out["by_kind"] = {k: rate(r for r in rows if r["kind"] == k) for k in ("friction",
                                                                            "backlash")}
    out["by_fault_moderate_high"] = {
        fault: rate(r for r in rows if r["fault"] == fault and r["severity"] != "low")
        for fault in sorted({r["fault"] for r in rows})}
    out["by_severity"] = {s: rate(r for r in rows if r["severity"] == s)
                          for s in ("low", "moderate", "high")}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--twin", action="store_true", help="simulate the two-link fleet")
    ap.add_argument("--kept", nargs="*", default=[], help="kept fleet files")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    results = {}
    if args.twin:
        from jointscope.monitor.signatures import fleet_tests
        from jointscope.sim.fleet import Suite

        suite = dataclasses.replace(Suite(), n_holdout=0, changes=())
        path = Path(tempfile.gettempdir()) / "jointscope-bench" / "twin-2link-kind.npz"
        keep_tests(list(fleet_tests(suite, workers=1)), path)
        results["twin-2link"] = evaluate(path)
    for p in args.kept:
        results[Path(p).stem] = evaluate(p)
    text = json.dumps(results, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text)


if __name__ == "__main__":
    main()
