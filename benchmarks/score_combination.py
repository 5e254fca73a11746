"""Benchmark: how a test's per-sensor change scores are combined into its score, on a kept
benchmark fleet, without simulating.

A test's score was the RMS over its sensors' FRF change scores until 2026-12-22, and is now
their power mean of order 4 (``baseline.SCORE_ORDER``, method.md §10) — chosen with this
script. A fault seen by one signal only — the UR5's wrist 3 backlash with the controller's
signals, whose gap shows in wrist 3's effort alone (scores 4–7, one of 16 signals) — is
averaged away by the RMS: one signal at s among n others near 0.85 gives
√((s² + (n−1)·0.72)/n), 1.8 at s = 7. This
scores every kept test per sensor as the engine does (the baseline of each robot and
excited joint from its baseline visits; the excited joint's own encoder and velocity left
out, ``engine.scored_rows``) and compares combinations: the RMS, power means of higher
order (which weigh the largest signals more and equal the RMS where all signals are alike)
and the larger of the RMS and the largest signal over a factor. A visit's score is the
largest of its tests' (as the engine's); reported per combination: the healthy visits'
median, maximum and false-alarm rate at the alert limit 3, and per fault and severity the
share detected.

Run:  python benchmarks/score_combination.py KEPT.npz [KEPT.npz ...] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from jointscope.monitor.baseline import build_baseline, score_test
from jointscope.workflows.detection import load_kept

ALERT = 3.0
TRACKING = ("enc_", "vel_")


def power_mean(p: float):
    def combine(v: np.ndarray) -> float:
        return float(np.mean(v**p) ** (1 / p))
    combine.__name__ = f"power mean p={p:g}"
    return combine


def rms_or_largest(factor: float):
    def combine(v: np.ndarray) -> float:
        return float(max(np.sqrt(np.mean(v**2)), v.max() / factor))
    combine.__name__ = f"max(RMS, largest/{factor:g})"
    return combine


COMBINATIONS = (power_mean(2), power_mean(3), power_mean(4), power_mean(6),
                rms_or_largest(2.0), rms_or_largest(2.5), rms_or_largest(3.0))


def scored(sensors, excited: str) -> list[int]:
    """engine.scored_rows for the controller's signal names (enc_/vel_/tau_<joint>)."""
    rows = [i for i, s in enumerate(sensors)
            if not (s.startswith(TRACKING) and s.split("_", 1)[1] == excited)]
    return rows or list(range(len(sensors)))


def test_signals(path) -> list[tuple]:
    """(robot, session, role, fault, severity, per-sensor scores of the scored rows) of
    every non-baseline test of a kept fleet."""
    cases, sensors, by = load_kept(path)
    rows: dict[str, list] = defaultdict(list)
    for c in cases:
        rows[c.excited].append(c)
    out = []
    for joint, (_f, G, C) in by.items():
        G = G.astype(complex)
        C = C.astype(float)
        mine = rows[joint]
        keep = scored(sensors, joint)
        for robot in sorted({c.robot for c in mine}):
            idx = [k for k, c in enumerate(mine) if c.robot == robot and c.role == "baseline"]
            base = build_baseline(sensors, ["none"], np.zeros((len(idx), len(sensors), 1)),
                                  G[idx], G[idx], C[idx])
            for k, c in enumerate(mine):
                if c.robot != robot or c.role == "baseline":
                    continue
                sc = score_test(base, np.zeros((len(sensors), 1)), G[k], G[k], C[k])
                v = np.asarray(sc.frf, dtype=float)[keep]
                names = [sensors[i] for i in keep]
                out.append((c.robot, c.session, c.role, c.fault, c.severity,
                            v[np.isfinite(v)], joint,
                            [n for n, x in zip(names, v, strict=True) if np.isfinite(x)]))
    return out


def explain(tests, fault: str, severity: str) -> None:
    """Per excited test of a fault class's visits: the three largest signals (median over
    the visits of each signal's score) and the test's RMS."""
    per: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    rms: dict[str, list] = defaultdict(list)
    for _r, _s, role, f, sev, v, excited, names in tests:
        if role == "fault" and f == fault and sev == severity:
            for n, x in zip(names, v, strict=True):
                per[excited][n].append(x)
            rms[excited].append(float(np.sqrt(np.mean(v**2))))
    for excited, signals in per.items():
        top = sorted(((float(np.median(x)), n) for n, x in signals.items()), reverse=True)[:3]
        print(f"  {fault} {severity}, {excited} excited: RMS median "
              f"{np.median(rms[excited]):.2f} of {len(signals)} signals; largest "
              + ", ".join(f"{n} {x:.1f}" for x, n in top))


def evaluate(path, tests=None) -> dict:
    tests = test_signals(path) if tests is None else tests
    result = {}
    for combine in COMBINATIONS:
        visits: dict[tuple, float] = {}
        label: dict[tuple, tuple] = {}
        for robot, session, role, fault, severity, v, _j, _n in tests:
            key = (robot, session)
            s = combine(v) if v.size else float("nan")
            visits[key] = max(visits.get(key, -np.inf), s)
            label[key] = (role, fault, severity)
        healthy = np.array([s for k, s in visits.items() if label[k][0] == "holdout"])
        by = defaultdict(list)
        for k, s in visits.items():
            role, fault, severity = label[k]
            if role == "fault":
                by[(fault, severity)].append(s >= ALERT)
        detected = {f"{f} {s}": float(np.mean(d)) for (f, s), d in sorted(by.items())}
        moderate = [d for (f, s), d in by.items() if s == "moderate"]
        result[combine.__name__] = {
            "healthy_median": float(np.median(healthy)),
            "healthy_max": float(healthy.max()),
            "false_alarm_rate": float(np.mean(healthy >= ALERT)),
            "healthy_visits": int(healthy.size),
            "moderate_classes_below_95": sorted(
                f for (f, s), d in by.items() if s == "moderate" and np.mean(d) < 0.95),
            "moderate_detected_pooled": float(np.mean(np.concatenate(moderate))),
            "low_detected_pooled": float(np.mean(np.concatenate(
                [d for (f, s), d in by.items() if s == "low"]))),
            "detected": detected,
        }
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("kept", type=Path, nargs="+")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--explain", metavar="FAULT:SEVERITY", action="append", default=[],
                    help="print the largest signals of each test of these visits")
    args = ap.parse_args()
    out = {}
    for path in args.kept:
        tests = test_signals(path)
        out[str(path)] = r = evaluate(path, tests)
        print(path.name)
        for what in args.explain:
            explain(tests, *what.split(":"))
        for name, m in r.items():
            print(f"  {name:24s} healthy median {m['healthy_median']:.2f} max "
                  f"{m['healthy_max']:.2f} false alarms {m['false_alarm_rate']:.1%} of "
                  f"{m['healthy_visits']}; moderate {m['moderate_detected_pooled']:.1%}, "
                  f"low {m['low_detected_pooled']:.1%}; moderate below 95 %: "
                  f"{', '.join(m['moderate_classes_below_95']) or 'none'}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
