"""Set the recognition threshold of the shipped and example signature libraries.

A library's threshold (``SignatureLibrary.recognised``) is the closest its training fleet's
non-fault changes come to one of its signatures, plus a margin
(:func:`jointscope.monitor.signatures.recognition_threshold`). ``jointscope signatures
build`` sets it; the libraries made before it existed carry the old constant 0.7. This
simulates each one's training robots again (the same seed, robots and posture: their
baselines and one visit per non-fault change) and writes the threshold into the file —
its centroids, prototypes and size relations stay as they are.

Run:  python benchmarks/calibrate_recognition.py [-j 2] [--only NAME ...] [--dry-run]
      # the two twin libraries in seconds, each 6-axis library in about 2 minutes
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from jointscope.cli.design import TRAINING_SEED
from jointscope.monitor.signatures import (
    read_library,
    recognition_threshold,
    training_suite,
)
from jointscope.sim.serial_fleet import SerialSuite
from jointscope.workflows.detection import BENCH_POSTURES

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "src" / "jointscope" / "monitor" / "data"
ROBOTS = ROOT / "examples" / "robots"



def suites() -> dict[Path, object]:
    """Each library file and the training fleet it was made from (its robots count from the
    library: one visit per class and severity per robot)."""
    out: dict[Path, object] = {
        DATA / "twin-2link.npz": training_suite(),
        DATA / "twin-2link.controller.npz": dataclasses.replace(training_suite(),
                                                                response_set="controller")}
    for model in ("ur5", "panda"):
        for infix, sensors in (("", "accelerometers"), (".controller", "controller")):
            path = ROBOTS / f"{model}{infix}.signatures.npz"
            lib = read_library(path)
            out[path] = SerialSuite(str(ROBOTS / f"{model}.toml"),
                                    posture_deg=BENCH_POSTURES[model],
                                    n_robots=lib.n_sessions // 3, n_holdout=0,
                                    seed=TRAINING_SEED, response_set=sensors)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-j", "--jobs", type=int, default=2)
    ap.add_argument("--only", nargs="*", help="file names to calibrate (default: all)")
    ap.add_argument("--dry-run", action="store_true", help="measure, write nothing")
    args = ap.parse_args()
    for path, suite in suites().items():
        if args.only and path.name not in args.only:
            continue
        start = time.perf_counter()
        lib = read_library(path)
        threshold, sims = recognition_threshold(lib, suite, workers=args.jobs)
        print(f"{path.name}: {suite.n_robots} robots, {len(sims)} change visits, closest "
              f"{min(sims):.3f}–{max(sims):.3f} → threshold {threshold:.3f} (was "
              f"{lib.recognised:.3f}; {time.perf_counter() - start:.0f} s)", flush=True)
        if not args.dry_run:
            path.write_bytes(dataclasses.replace(lib, recognised=round(threshold, 4))
                             .to_bytes())


if __name__ == "__main__":
    main()
