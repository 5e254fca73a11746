"""Benchmark: a signature library's diagnoses on a kept benchmark fleet, without simulating.

``jointscope bench detection --model M`` (or ``--spec``) keeps its fleet's FRFs and coherence
(``workflows.detection.kept_path``). This reads such a file, builds each robot's baseline of
each excited joint from its baseline visits as the engine does (mean and pooled scatter of
ln|G|, mean coherence), takes every fault visit's change features over all its tests and
classifies them with each library given — a diagnosis counts only if recognised (similarity
≥ 0.7), as in the benchmark. What the benchmark's joint and kind columns would be for another
library of the model, in seconds instead of the fleet's simulation (the diagnosis does not
depend on the score; a joint is named only for visits that alert, so this equals the
benchmark's columns wherever every visit is detected).

The kept fleet's non-fault changes (payload, a heavier link: role "change") are classified
too and reported apart: how many the library would name a joint fault. ``--threshold`` asks
the same at another recognition threshold than the library's own
(:attr:`~jointscope.monitor.signatures.SignatureLibrary.recognised`).

Run:  python benchmarks/library_on_kept.py KEPT.npz LIBRARY.npz [LIBRARY.npz ...]
          [--threshold 0.6] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from jointscope.monitor.baseline import build_baseline
from jointscope.monitor.quantify import estimate_size, size_in_unit
from jointscope.monitor.signatures import TrainingVisit, change_features, read_library
from jointscope.workflows.detection import load_kept, size_metrics


def fault_visits(path, library) -> tuple[dict, dict]:
    """{(robot, fault, severity): {excited joint: change features}} of a kept fleet, and
    {(robot, fault, severity): the fault's true size in its estimate's unit}."""
    visits = kept_training_visits(path, library)
    return ({(v.robot, v.fault, v.severity): v.features for v in visits},
            {(v.robot, v.fault, v.severity): size_in_unit(v.kind, v.value) for v in visits})


def kept_training_visits(path, library, roles=("fault",)) -> list[TrainingVisit]:
    """Every fault visit of a kept fleet as the size relations' training visits are: its
    change features of every test against its robot's baseline of that test's joint
    (``roles``: also the non-fault changes, "change"; their joint and kind are "")."""
    cases, sensors, by = load_kept(path)
    order = [sensors.index(s) for s in library.sensors]
    rows: dict[str, list] = {j: [] for j in by}
    for c in cases:
        rows[c.excited].append(c)
    baselines, entries = {}, {}
    for joint, (f, G, C) in by.items():
        f = np.asarray(f, dtype=float)
        G = G[:, order].astype(complex)
        C = C[:, order].astype(float)
        mine = rows[joint]
        for robot in sorted({c.robot for c in mine}):
            idx = [k for k, c in enumerate(mine) if c.robot == robot and c.role == "baseline"]
            n = len(idx)
            baselines[(robot, joint)] = build_baseline(
                library.sensors, ["none"], np.zeros((n, len(order), 1)), G[idx], G[idx],
                C[idx])
        for k, c in enumerate(mine):
            if c.role in roles:
                entry = entries.setdefault((c.robot, c.session), (c, {}))
                entry[1][joint] = change_features(f, G[k], C[k], baselines[(c.robot, joint)],
                                                  library.edges)
    out = []
    for c, features in entries.values():
        joint, kind = c.fault.rsplit("_", 1) if c.role == "fault" else ("", "")
        out.append(TrainingVisit(c.robot, c.fault, joint, kind, c.value, features,
                                 c.severity))
    return out


def evaluate(path, library_path, threshold: float | None = None) -> dict:
    lib = read_library(library_path)
    threshold = lib.recognised if threshold is None else threshold
    visits, truth = fault_visits(path, lib)
    rows = []
    for (robot, fault, severity), feats in sorted(visits.items()):
        d = lib.classify(feats)
        recognised = d.similarity >= threshold
        joint, kind = fault.rsplit("_", 1)
        size = None
        if recognised and lib.sizes is not None:
            got = estimate_size(d, feats, lib, lib.sizes).size
            size = None if got is None else (got.value, got.low, got.high)
        rows.append({"robot": robot, "fault": fault, "severity": severity,
                     "joint_right": bool(recognised and d.joint == joint),
                     "kind_right": bool(recognised and d.kind == kind),
                     "called": d.fault if recognised else None,
                     "similarity": d.similarity, "kind": kind,
                     "true_size": truth[(robot, fault, severity)], "size": size})
    strong = [r for r in rows if r["severity"] in ("moderate", "high")]

    def share(key, sel):
        return float(np.mean([r[key] for r in sel])) if sel else None

    faults = sorted({r["fault"] for r in rows})
    changes: dict[str, dict] = {}
    for v in kept_training_visits(path, lib, roles=("change",)):
        d = lib.classify(v.features)
        entry = changes.setdefault(v.fault, {"visits": 0, "named_a_joint_fault": 0,
                                             "similarities": []})
        entry["visits"] += 1
        entry["named_a_joint_fault"] += int(d.similarity >= threshold)
        entry["similarities"].append(round(float(d.similarity), 3))
    return {"library": str(library_path), "prototypes": lib.prototypes is not None,
            "threshold": threshold, "changes": changes,
            "visits": len(rows), "joint_right_moderate_high": share("joint_right", strong),
            "kind_right_moderate_high": share("kind_right", strong),
            "sizes": size_summary(rows),
            "by_fault": {f: {s: {"joint": share("joint_right", sel), "kind": share(
                "kind_right", sel)} for s in ("low", "moderate", "high")
                if (sel := [r for r in rows if r["fault"] == f and r["severity"] == s])}
                for f in faults}}


def size_summary(rows) -> dict:
    """Per kind, the benchmark's own size figures (:func:`jointscope.workflows.detection.
    size_metrics`) over the visits the library recognised and sized."""
    from types import SimpleNamespace

    visits = [SimpleNamespace(role="fault", fault=r["fault"], severity=r["severity"],
                              size=r["size"], true_size=r["true_size"]) for r in rows]
    return size_metrics(visits, kind_of=lambda fault: fault.rsplit("_", 1)[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kept", type=Path)
    ap.add_argument("libraries", type=Path, nargs="+")
    ap.add_argument("--threshold", type=float, default=None,
                    help="recognition threshold of the similarity (default: the library's)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    out = [evaluate(args.kept, lib, args.threshold) for lib in args.libraries]
    for r in out:
        print(f"{r['library']} ({'prototypes' if r['prototypes'] else 'centroids'}), "
              f"recognised from {r['threshold']:g}: joint right "
              f"{r['joint_right_moderate_high']:.1%}, kind right "
              f"{r['kind_right_moderate_high']:.1%} of the moderate and high visits")
        for name, c in r["changes"].items():
            print(f"  {name} (no joint fault): named one in {c['named_a_joint_fault']} of "
                  f"{c['visits']} visits; similarities {min(c['similarities']):.2f}–"
                  f"{max(c['similarities']):.2f}")
        for fault, e in r["by_fault"].items():
            cells = " ".join(f"{s} {v['joint']:.0%}/{v['kind']:.0%}" for s, v in e.items())
            print(f"  {fault}: {cells}")
        for kind, m in r["sizes"].items():
            print(f"  {kind} size: estimated in {m['estimated']} of {m['visits']} visits, "
                  f"Spearman {m['spearman']:.3f}; moderate and high "
                  f"({m['estimated_moderate_high']}): median error "
                  f"{m['median_relative_error']:.1%}, 90 % interval covers "
                  f"{m['coverage_90']:.0%} ({m['covered']}; sampling interval "
                  f"{m['coverage_90_interval95'][0]:.0%}–{m['coverage_90_interval95'][1]:.0%})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
