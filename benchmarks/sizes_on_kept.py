"""Benchmark: size relations trained on a kept benchmark fleet's own robots, each robot's
visits sized by relations fitted on the others — what training on continuous sizes gives.

A model's shipped size relations are fitted on its training fleet's visits at the
benchmark's three severities (tied sizes); the benchmark with ``--size-scatter 0.2`` then
tests them on sizes between and beyond those. This asks whether the 90 % interval's
coverage there is limited by training on tied sizes: for each robot of a kept fleet with
continuous sizes, the relations are fitted (``quantify.fit_sizes``, the library's
centroids) on the other robots' visits and the robot's visits are sized with them, as the
benchmark sizes them (recognised by the library, then ``estimate_size``); the figures are
the benchmark's own (``workflows.detection.size_metrics``), beside the shipped relations'.

Run:  python benchmarks/sizes_on_kept.py KEPT.npz LIBRARY.npz [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

from jointscope.monitor.quantify import estimate_size, fit_sizes
from jointscope.monitor.signatures import read_library
from jointscope.workflows.detection import size_metrics
from library_on_kept import kept_training_visits  # this folder's (run as a script)


def sized(visits, library, sizes) -> list[SimpleNamespace]:
    from jointscope.monitor.quantify import size_in_unit

    out = []
    for v in visits:
        d = library.classify(v.features)
        got = estimate_size(d, v.features, library, sizes).size if d.recognised else None
        out.append(SimpleNamespace(role="fault", fault=v.fault, severity=v.severity,
                                   size=None if got is None else (got.value, got.low, got.high),
                                   true_size=size_in_unit(v.kind, v.value)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("kept", type=Path)
    ap.add_argument("library", type=Path)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    lib = read_library(args.library)
    visits = kept_training_visits(args.kept, lib)
    rated = lib.sizes.relations
    torque = {r.joint: r.rated_torque for r in rated.values() if r.rated_torque}
    kind_of = lambda fault: fault.rsplit("_", 1)[1]  # noqa: E731
    shipped = size_metrics(sized(visits, lib, lib.sizes), kind_of)
    held = []
    for robot in sorted({v.robot for v in visits}):
        train = [v for v in visits if v.robot != robot]
        model = fit_sizes(replace(lib, sizes=None), train, torque.__getitem__)
        held += sized([v for v in visits if v.robot == robot], lib, model)
    own = size_metrics(held, kind_of)
    out = {"shipped": shipped, "trained_on_the_other_robots": own}
    for name, m in out.items():
        print(name)
        for kind, q in m.items():
            print(f"  {kind}: estimated {q['estimated']} of {q['visits']}, Spearman "
                  f"{q['spearman']:.3f}, median error {q['median_relative_error']:.1%}, "
                  f"coverage {q['coverage_90']:.0%} ({q['covered']} of "
                  f"{q['estimated_moderate_high']})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
