"""Rebuild the shipped fault-signature library of the built-in twin.

    python benchmarks/build_signatures.py

Simulates the training fleet (jointscope.monitor.signatures.training_suite(): 6 robots, seed 777,
disjoint from the detection benchmark's fleet), builds each robot's baselines and writes the
unit centroids of the faults' change patterns to src/jointscope/monitor/data/.
"""

import time
from pathlib import Path

from jointscope.monitor.signatures import train_library

OUT = Path(__file__).resolve().parents[1] / "src/jointscope/monitor/data/twin-2link.npz"

if __name__ == "__main__":
    t = time.perf_counter()
    lib = train_library(recognition=True)  # its threshold from the non-fault changes
    OUT.parent.mkdir(parents=True, exist_ok=True)
    lib.save(OUT)
    print(f"{OUT}: {len(lib.faults)} classes ({', '.join(lib.faults)}), "
          f"{lib.n_sessions} sessions each, {lib.centroids.shape[1]} features, "
          f"{time.perf_counter() - t:.0f} s")
