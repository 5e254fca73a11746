"""Study: does the own test's dependence on the sweep level tell friction from backlash?

The physics: both faults fade as the excitation grows (a Coulomb torque F against the drive's
torque as F/A, a gap δ against the displacement as δ/A), but friction is a saturation-type
element (stuck at small motion, the joint locked) and a friction-controlled gap a dead-band
one (free at small motion), so the describing functions trace different curves as the level
changes. Every visit's own test (the faulty joint excited) is simulated twice: at the plan's
amplitude (*standard*) and at ``--scale`` of it (*low*), with the same seed, drives and noise
draw, and so are three healthy baseline visits per robot and joint. Two numbers per fault
visit, the medians over the baseline's resonant lines (baseline coherence ≥ 0.9, above 2 Hz,
(|G|/|G_peak|)² ≥ 0.1, every sensor):

* ``change`` — ln|G_standard / G_baseline|, the change the visit shows today;
* ``level`` — ln|G_low / G_standard| minus the baseline visits' own, the change's level
  dependence (0 for a linear change);

and, from the standard test's coherence, ``distortion_slope``: the log–log slope over
frequency of its incoherence (1 − γ²)/γ² above the baseline's — friction's harmonics should
fade with the fundamental's frequency, a gap's impacts not.

A rule would be a line in that plane; reported is the best line's share right, chosen on the
same visits (an optimistic bound), over all visits and over the moderate and high ones. The
joint is given. One UR5 robot (6 joints × (3 healthy + 6 faults) × 2 levels, 108 tests)
takes about 1 min on one process.

Run:  python benchmarks/kind_levels.py [--spec examples/robots/ur5.toml]
      [--posture 0,-90,0,-90,0,0] [--scale 0.5] [--robots 2] [-j 1] [--json OUT] [--plot PNG]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from jointscope.analysis import analyze
from jointscope.sim.fleet import Case
from jointscope.sim.serial_fleet import SerialSuite

ROOT = Path(__file__).resolve().parents[1]
SEVERITIES = ("low", "moderate", "high")
N_HEALTHY = 3


@dataclasses.dataclass(frozen=True)
class LevelSuite(SerialSuite):
    """A serial suite whose sweeps run at ``level`` × the plan's amplitude."""

    level: float = 1.0

    def plan(self, joint):
        p = super().plan(joint)
        ex = dataclasses.replace(p.excitation, amplitude=p.excitation.amplitude * self.level)
        return dataclasses.replace(p, excitation=ex)


def own_test_cases(suite: SerialSuite) -> list[Case]:
    """Per robot and joint: healthy visits and every severity of its two faults, the
    faulty joint excited."""
    out = []
    for r in range(suite.n_robots):
        for j in suite.robot.joint_names:
            conditions = [("baseline", "healthy", "healthy", 0.0)] * N_HEALTHY
            for kind in ("friction", "backlash"):
                shares = suite.friction_shares if kind == "friction" else suite.backlash_shares
                conditions += [("fault", f"{j}_{kind}", sev,
                                suite.fault_value(f"{j}_{kind}", shares[sev]))
                               for sev in SEVERITIES]
            e = suite.robot.joint_index(j)
            for session, (role, fault, sev, value) in enumerate(conditions):
                seed = int(np.random.default_rng([suite.seed, r, session, e]).integers(2**31))
                out.append(Case(r, j, role, session, fault, sev, value, seed))
    return out


def _both_levels(job):
    standard, low, case = job
    plan = standard.plan(case.excited)
    out = []
    for suite in (standard, low):
        t = analyze(suite.simulate(case), plan)
        out.append((np.array([t.channels[n].frf.values for n in t.channels]),
                    np.array([t.channels[n].frf.coherence for n in t.channels])))
    return case, np.asarray(t.f, dtype=float), out


def visit_points(results) -> list[dict]:
    """(kind, severity, change, level) per fault visit, against its robot's and joint's
    healthy visits."""
    groups: dict = {}
    for case, f, levels in results:
        groups.setdefault((case.robot, case.excited), []).append((case, f, levels))
    points = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for items in groups.values():
            healthy = [lv for c, _, lv in items if c.role == "baseline"]
            f = items[0][1]
            log_std = np.mean([np.log(np.abs(g)) for (g, _), _ in healthy], axis=0)
            level_0 = np.mean([np.log(np.abs(gl)) - np.log(np.abs(gs))
                               for (gs, _), (gl, _) in healthy], axis=0)
            coh = np.mean([c for (_, c), _ in healthy], axis=0)
            ok = (coh >= 0.9) & (f > 2.0) & np.isfinite(log_std)
            mag = np.where(ok, np.exp(np.where(ok, log_std, -50.0)), 0.0)
            near = (mag / np.maximum(mag.max(axis=1, keepdims=True), 1e-300)) ** 2
            lines = ok & (near >= 0.1)
            incoherence_0 = np.mean([_incoherence(c) for (_, c), _ in healthy], axis=0)
            for case, _, ((gs, cs), (gl, _)) in items:
                if case.role != "fault":
                    continue
                change = (np.log(np.abs(gs)) - log_std)[lines]
                level = (np.log(np.abs(gl)) - np.log(np.abs(gs)) - level_0)[lines]
                m = np.isfinite(change) & np.isfinite(level)
                points.append({"robot": case.robot, "joint": case.excited,
                               "kind": case.fault.rsplit("_", 1)[1],
                               "severity": case.severity,
                               "change": float(np.median(change[m])),
                               "level": float(np.median(level[m])),
                               "distortion_slope": _distortion_slope(
                                   f, _incoherence(cs) - incoherence_0, ok)})
    return points


def _incoherence(coherence: np.ndarray) -> np.ndarray:
    """(1 − γ²)/γ²: the output's incoherent power against its coherent power at a line."""
    c = np.clip(coherence, 1e-6, 1 - 1e-9)
    return (1 - c) / c


def _distortion_slope(f: np.ndarray, excess: np.ndarray, ok: np.ndarray) -> float:
    """The log–log slope over frequency of a test's incoherence above its baseline's (the
    fault's distortion; friction's harmonics should fall with the fundamental's frequency
    as F/(J·ω·V), a gap's impacts not), averaged over the sensors weighted by their lines."""
    slopes, weights = [], []
    for s in range(excess.shape[0]):
        m = ok[s] & (excess[s] > 0.01)
        if m.sum() >= 10:
            slopes.append(np.polyfit(np.log(f[m]), np.log(excess[s][m]), 1)[0])
            weights.append(m.sum())
    return float(np.average(slopes, weights=weights)) if slopes else float("nan")


def best_line(points: list[dict]) -> float:
    """The best share right of any straight line in the (change, level) plane."""
    if not points:
        return float("nan")
    xy = np.array([(p["change"], p["level"]) for p in points])
    friction = np.array([p["kind"] == "friction" for p in points])
    best = 0.0
    for angle in np.linspace(0.0, np.pi, 360, endpoint=False):
        s = xy @ np.array([np.cos(angle), np.sin(angle)])
        for c in np.unique(s):
            right = np.mean((s <= c) == friction)
            best = max(best, right, 1.0 - right)
    return float(best)


def plot(points: list[dict], path: Path, x: str = "change", y: str = "level",
         xlabel: str = "change today: median ln|G_standard / G_baseline| (resonant lines)",
         ylabel: str = "level dependence: median ln|G_low / G_standard| − healthy's") -> None:
    """The fault visits in the (``x``, ``y``) plane, by kind (colour) and severity (marker)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    for kind, colour in (("friction", "tab:red"), ("backlash", "tab:blue")):
        for sev, marker in zip(SEVERITIES, "os^", strict=True):
            p = [(q[x], q[y]) for q in points if q["kind"] == kind and q["severity"] == sev]
            if p:
                ax.scatter(*zip(*p, strict=True), c=colour, marker=marker, s=22,
                           label=f"{kind}, {sev}")
    ax.axhline(0, color="0.7", lw=0.8)
    ax.axvline(0, color="0.7", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples/robots/ur5.toml"))
    ap.add_argument("--posture", default="0,-90,0,-90,0,0", help="degrees, comma-separated")
    ap.add_argument("--scale", type=float, default=0.5, help="the low level's amplitude share")
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("--seed", type=int, default=555)
    ap.add_argument("-j", "--jobs", type=int, default=1)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    args = ap.parse_args()

    posture = tuple(float(v) for v in args.posture.split(","))
    standard = LevelSuite(spec=args.spec, posture_deg=posture, n_robots=args.robots,
                          seed=args.seed)
    low = dataclasses.replace(standard, level=args.scale)
    cases = own_test_cases(standard)
    jobs = [(standard, low, c) for c in cases]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = []
        for done, item in enumerate(pool.map(_both_levels, jobs), 1):
            results.append(item)
            print(f"\r{done}/{len(jobs)} tests at two levels", end="", flush=True)
    print()
    points = visit_points(results)
    out = {"spec": Path(args.spec).name, "posture_deg": posture, "scale": args.scale,
           "robots": args.robots, "seed": args.seed, "visits": len(points),
           "best_line_right_all": best_line(points),
           "best_line_right_moderate_high": best_line(
               [p for p in points if p["severity"] != "low"]),
           "by_kind_severity": {
               f"{k}:{s}": {q: [round(p[q], 3) for p in points
                                if p["kind"] == k and p["severity"] == s]
                            for q in ("change", "level")}
               for k in ("friction", "backlash") for s in SEVERITIES},
           "distortion_slope": {
               f"{k}:{s}": [round(p["distortion_slope"], 2) for p in points
                            if p["kind"] == k and p["severity"] == s]
               for k in ("friction", "backlash") for s in SEVERITIES},
           "command": "python benchmarks/kind_levels.py " + " ".join(
               f"--{k} {v}" for k, v in (("posture", args.posture), ("scale", args.scale),
                                         ("robots", args.robots)))}
    print(f"best line right: all {out['best_line_right_all']:.3f}, moderate+high "
          f"{out['best_line_right_moderate_high']:.3f} ({out['visits']} visits)")
    for key, v in out["by_kind_severity"].items():
        print(f"  {key:20s} change {min(v['change']):+.2f} … {max(v['change']):+.2f}   "
              f"level {min(v['level']):+.2f} … {max(v['level']):+.2f}")
    for key, v in out["distortion_slope"].items():
        print(f"  {key:20s} distortion slope {np.nanmin(v):+.1f} … {np.nanmax(v):+.1f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    if args.plot:
        plot(points, args.plot)


if __name__ == "__main__":
    main()
