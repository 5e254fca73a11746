"""Change scores of faulty twin tests against a 5-test healthy baseline (preliminary).

Run:  python benchmarks/twin_scores.py
"""

from __future__ import annotations

import numpy as np

from jointscope.analysis import analyze
from jointscope.monitor.baseline import build_baseline, score_test
from jointscope.sim.scenario import Scenario

SENSORS = "ABCD"


def pack(result):
    keys = list(result.channels["A"].indicators)
    ind = np.array([[result.channels[s].indicators[k] for k in keys] for s in SENSORS])
    frf = np.stack([result.channels[s].frf.values for s in SENSORS])
    htf = np.stack([result.channels[s].htf for s in SENSORS])
    coh = np.stack([result.channels[s].frf.coherence for s in SENSORS])
    return keys, ind, frf, htf, coh


def main() -> None:
    base = Scenario(seed=100).with_overrides({"nuisance.parameter_scatter": 0.02,
                                              "nuisance.amplitude_jitter": 0.01})
    packs = [pack(analyze(base.simulate(i))) for i in range(5)]
    baseline = build_baseline(SENSORS, packs[0][0], *(np.stack([p[i] for p in packs])
                                                      for i in range(1, 5)))
    cases = [("healthy (held out)", {"seed": 500 + i}) for i in range(3)]
    cases += [(f"shoulder friction {v:g} N·m", {"seed": 600, "faults.shoulder_friction": v})
              for v in (0.5, 1, 2, 4)]
    cases += [(f"elbow friction {v:g} N·m", {"seed": 700, "faults.elbow_friction": v})
              for v in (0.05, 0.2, 0.5, 1.0)]
    cases += [(f"elbow backlash {v:g} rad", {"seed": 800, "faults.elbow_backlash": v})
              for v in (1e-4, 3e-4, 1e-3)]
    print("| test | FRF score A, B, C, D | H/G score A, B, C, D |")
    print("|---|---|---|")
    for label, over in cases:
        _, ind, frf, htf, coh = pack(analyze(base.with_overrides(over).simulate()))
        s = score_test(baseline, ind, frf, htf, coh)
        print(f"| {label} | {', '.join(f'{v:.1f}' for v in s.frf)} | "
              f"{', '.join(f'{v:.1f}' for v in s.htf)} |")


if __name__ == "__main__":
    main()
