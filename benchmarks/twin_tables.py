"""The thesis's Tables 4.5–4.9 measured on the digital twin (one test per level, seed 1).

Run:  python benchmarks/twin_tables.py
"""

from __future__ import annotations

import numpy as np

from jointscope.analysis import analyze
from jointscope.sim.scenario import Scenario

SHOULDER_LEVELS = {"None": 0.0, "Low": 1.0, "Moderate": 2.0, "High": 4.0}  # [N·m]
ELBOW_LEVELS = {"None": 0.0, "Low": 0.4, "High": 1.0}  # [N·m]


def run(fault: str, level: float):
    sc = Scenario(seed=1).with_overrides({f"faults.{fault}": level})
    rec = sc.simulate()
    return analyze(rec), rec


def table_a(title: str, fault: str, levels: dict[str, float]) -> None:
    print(f"### {title}: location A\n")
    print("| level | RMS ratio (0–62.5 Hz) | RMS ratio (0–30 Hz) | Max dB (10–20 Hz) | "
          "Min dB (10–20 Hz) | Span dB (10–20 Hz) | NPR (0–30 Hz) |")
    print("|---|---|---|---|---|---|---|")
    for name, level in levels.items():
        res, _ = run(fault, level)
        i = res.channels["A"].indicators
        print(f"| {name} ({level:g} N·m) | {i['rms_ratio:full']:.3f} | {i['rms_ratio:0-30']:.3f} | "
              f"{i['ratio_db_max:10-20']:.1f} | {i['ratio_db_min:10-20']:.1f} | "
              f"{i['ratio_db_span:10-20']:.1f} | {i['npr:0-30']:.4f} |")
    print()


def table_bc(title: str, fault: str, levels: dict[str, float]) -> None:
    print(f"### {title}: locations B and C, held joint's control effort\n")
    print("| level | B RMS (0–62.5) | B RMS (0–30) | C RMS (0–62.5) | C RMS (0–30) | "
          "B NPR (0–30) | C NPR (0–30) | control effort RMS [V] |")
    print("|---|---|---|---|---|---|---|---|")
    for name, level in levels.items():
        res, rec = run(fault, level)
        b, c = res.channels["B"].indicators, res.channels["C"].indicators
        effort = np.sqrt(np.mean(rec.samples("effort")[20:] ** 2))
        print(f"| {name} ({level:g} N·m) | {b['rms_ratio:full']:.3f} | {b['rms_ratio:0-30']:.3f} | "
              f"{c['rms_ratio:full']:.3f} | {c['rms_ratio:0-30']:.3f} | {b['npr:0-30']:.4f} | "
              f"{c['npr:0-30']:.4f} | {effort:.4f} |")
    print()


def main() -> None:
    table_a("Shoulder friction, shoulder excitation (cf. Table 4.5)", "shoulder_friction",
            SHOULDER_LEVELS)
    table_bc("Shoulder friction, shoulder excitation (cf. Table 4.6)", "shoulder_friction",
             SHOULDER_LEVELS)
    table_a("Elbow friction, shoulder excitation (cf. Table 4.8)", "elbow_friction",
            ELBOW_LEVELS)
    table_bc("Elbow friction, shoulder excitation (cf. Table 4.9)", "elbow_friction",
             ELBOW_LEVELS)


if __name__ == "__main__":
    main()
