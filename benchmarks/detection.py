"""Detection benchmark (issue "Detection quality"): the full scenario suite.

    python benchmarks/detection.py            # 12 robots, ~1 min on 2 cores
    python benchmarks/detection.py --reduced  # what CI runs

Same as `jointscope bench detection`; writes benchmarks/results/detection.json.
"""

import sys
from pathlib import Path

from jointscope.cli import app

if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "results" / "detection.json"
    out.parent.mkdir(exist_ok=True)
    app(["bench", "detection", *sys.argv[1:], "-o", str(out)])
