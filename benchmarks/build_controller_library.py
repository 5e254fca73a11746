"""The two-link twin's signature library of the controller's own signals (method.md §10).

Run:  python benchmarks/build_controller_library.py [-j JOBS]     # about 40 s on one core

Trained on the shipped accelerometer library's fleet (``signatures.training_suite``: 6 robots,
seed 777, disjoint from the detection benchmark's fleet) without its non-fault changes
(payload, link stiffness: as healthy tests they widened the baselines the size relations
are projected against, and the relations then missed the benchmark's sizes — friction
interval coverage 17 %), with every test's responses the
six controller signals (each joint's encoder, velocity and motor effort), with the size
relations fitted on the same visits (``train_library(sizes=True)``). Writes
``src/jointscope/monitor/data/twin-2link.controller.npz``, which ``library_for`` gives a
twin robot whose spec has those sensors and not the accelerometers.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from jointscope.monitor.quantify import TRAINING_SIZE_SCATTER
from jointscope.monitor.signatures import train_library, training_suite

OUT = (Path(__file__).resolve().parents[1] / "src" / "jointscope" / "monitor" / "data"
       / "twin-2link.controller.npz")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-j", "--jobs", type=int, default=1)
    args = parser.parse_args()
    start = time.perf_counter()
    # Fault sizes scattered around the severities, as every size training fleet's
    # (quantify.TRAINING_SIZE_SCATTER: intervals fitted on tied sizes came out too narrow).
    suite = dataclasses.replace(training_suite(), response_set="controller", changes=(),
                                size_scatter=TRAINING_SIZE_SCATTER)
    # One centroid per class (by_severity=False), as this library has been since it was
    # first built: the two-link classes are right in every benchmark visit with them.
    lib = train_library(suite, workers=args.jobs, sizes=True, by_severity=False,
                        recognition=True)
    OUT.write_bytes(lib.to_bytes())
    print(f"{OUT.name}: sensors {', '.join(lib.sensors)}; {suite.n_tests} tests in "
          f"{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
