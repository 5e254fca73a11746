"""Study: do the response's harmonics tell friction from backlash without a library?

A fifth idea for issue 15's model-free kind rule, and the first that reads something other
than the FRF (the first harmonic). The physics: a sine sweep drives the faulty joint back
and forth; a nonlinear element there puts harmonics of the sweep's instantaneous frequency
into every response. Friction added across a joint acts on the joint's relative *velocity*,
which the sweep keeps zero-mean and symmetric: its torque (a sign function) makes **odd**
harmonics only, whatever the posture. A gear's gap acts on the gear's *torque*, which
carries the link's gravity load as a bias: crossed asymmetrically, the dead band makes
**even** harmonics as well — strongest where the dynamic torque just reverses the load.
So the change of the 2nd harmonic against the 3rd, over the healthy robot's, should set
the kinds apart wherever a gear carries load.

Every visit's own test (the faulty joint excited; joint given, as the model-free rule would
have it from the localisation) and three healthy visits per robot and joint are simulated.
Per test, the response of every sensor is demodulated at k × the sweep's phase (k = 1, 2,
3; :func:`jointscope.signal.excitation.sweep_phase`) and averaged over the stretches where
the fundamental lies in each 2 Hz band (a matched filter: the other harmonics' phases turn
within a stretch); the harmonic power P_k is the sum over sensors and bands (k·f below the
plan's f_high) of |H_k|² against the same sum of |H_1|². Two numbers per fault visit:
``h2``, ``h3`` = ln P_k − the healthy visits' mean ln P_k. A rule would be a line in that
plane: reported is the best line's share right, chosen on the same visits (an optimistic
bound), over all visits and over the moderate and high ones, and the share right of a fixed
rule — backlash where h2 − h3 > ``--threshold`` (−1, read off the first study's robots of
the UR5 and the Panda, seed 555), friction elsewhere — on whatever robots are simulated (run
it with another ``--seed`` for robots the threshold has not seen).

Run:  python benchmarks/kind_harmonics.py [--spec examples/robots/ur5.toml | twin-2link]
      [--posture 0,-90,0,-90,0,0] [--robots 2] [-j 1] [--json OUT] [--plot PNG]
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from jointscope.plan import TestPlan
from jointscope.signal.excitation import sweep_phase
from jointscope.sim.fleet import Suite
from jointscope.sim.serial_fleet import SerialSuite
from kind_levels import N_HEALTHY, SEVERITIES, best_line, own_test_cases, plot

ROOT = Path(__file__).resolve().parents[1]
ORDERS = (1, 2, 3, 4, 5)
BAND = 2.0  # [Hz] of the fundamental per averaging stretch


def harmonics(samples: np.ndarray, sample_rate: float, excitation) -> np.ndarray:
    """|H_k| per sensor, band and order: shape (n_sensors, n_bands, len(ORDERS)).

    ``samples``: (n_sensors, n_samples) of the responses; ``excitation``: the plan's sweep.
    A band whose k-th harmonic lies above the sweep's top frequency gives NaN."""
    t = np.arange(samples.shape[1]) / sample_rate
    ex = excitation
    phase = sweep_phase(t, ex.duration, ex.f_low, ex.f_high, ex.mode)
    f_inst = np.gradient(phase, t) / (2 * np.pi)
    edges = np.arange(max(ex.f_low, 0.5), ex.f_high + BAND, BAND)
    band = np.searchsorted(edges, f_inst, side="right") - 1
    out = np.full((samples.shape[0], edges.size - 1, len(ORDERS)), np.nan)
    y = samples - samples.mean(axis=1, keepdims=True)
    for b in range(edges.size - 1):
        m = band == b
        if m.sum() < 20:
            continue
        for i, k in enumerate(ORDERS):
            if k * edges[b + 1] > ex.f_high:
                continue
            out[:, b, i] = np.abs((y[:, m] * np.exp(-1j * k * phase[m])).mean(axis=1))
    return out


def twin_cases(suite) -> list:
    """The two-link twin's own tests: per robot and faulty joint, healthy visits and every
    severity of that joint's faults, the joint excited (as :func:`kind_levels.
    own_test_cases` for a serial robot)."""
    from jointscope.sim.fleet import FAULT_JOINT, Case, fault_value

    out = []
    for r in range(suite.n_robots):
        for e, joint in enumerate(suite.excitations):
            conditions = [("baseline", "healthy", "healthy", 0.0)] * N_HEALTHY
            conditions += [("fault", fault, sev, fault_value(fault, share))
                           for fault, levels in suite.severities.items()
                           if FAULT_JOINT[fault] == joint for sev, share in levels.items()]
            if len(conditions) == N_HEALTHY:
                continue  # no fault at this joint
            for session, (role, fault, sev, value) in enumerate(conditions):
                seed = int(np.random.default_rng([suite.seed, r, session, e]).integers(2**31))
                out.append(Case(r, joint, role, session, fault, sev, value, seed))
    return out


def own_tests(spec: str, posture, robots: int, seed: int):
    """The suite and its own-test cases: ``spec`` a serial robot's spec file, or
    "twin-2link" (``posture`` then unused)."""
    if spec == "twin-2link":
        suite = Suite(n_robots=robots, seed=seed)
        return suite, twin_cases(suite)
    suite = SerialSuite(spec=spec, posture_deg=posture, n_robots=robots, seed=seed)
    return suite, own_test_cases(suite)


def run_cases(work, suite, cases, jobs: int) -> list:
    """``work((suite, case))`` for every case on ``jobs`` processes, in order, with a
    count on the terminal."""
    with ProcessPoolExecutor(jobs) as pool:
        results = []
        for done, item in enumerate(pool.map(work, [(suite, c) for c in cases]), 1):
            results.append(item)
            print(f"\r{done}/{len(cases)} tests", end="", flush=True)
    print()
    return results


def _simulate(job):
    suite, case = job
    rec = suite.simulate(case)
    names = [c.name for c in rec.by_role("response")]
    y = np.array([rec.samples(n) for n in names])
    plan = suite.plan(case.excited) or TestPlan()  # the twin's: the thesis's plan
    return case, harmonics(y, rec.sample_rate, plan.excitation)


def log_powers(h: np.ndarray, orders=(2, 3)) -> np.ndarray:
    """ln P_k / P_1 for the ``orders`` over the bands where each of them is defined."""
    out = []
    for k in orders:
        i = ORDERS.index(k)
        ok = np.isfinite(h[..., i])
        out.append(np.log(np.sum(h[..., i][ok] ** 2) / np.sum(h[..., 0][ok] ** 2)))
    return np.array(out)


def visit_points(results) -> list[dict]:
    groups: dict = {}
    for case, h in results:
        groups.setdefault((case.robot, case.excited), []).append((case, h))
    points = []
    for items in groups.values():
        healthy = np.array([log_powers(h) for c, h in items if c.role == "baseline"])
        ref, spread = healthy.mean(axis=0), healthy.std(axis=0, ddof=1)
        for case, h in items:
            if case.role != "fault":
                continue
            d = log_powers(h) - ref
            points.append({"robot": case.robot, "joint": case.excited,
                           "kind": case.fault.rsplit("_", 1)[1], "severity": case.severity,
                           "h2": float(d[0]), "h3": float(d[1]),
                           "healthy_spread": [float(v) for v in spread]})
    return points


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples/robots/ur5.toml"),
                    help="a serial robot's spec, or 'twin-2link' for the thesis's arm")
    ap.add_argument("--posture", default="0,-90,0,-90,0,0", help="degrees, comma-separated")
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("--seed", type=int, default=555)
    ap.add_argument("-j", "--jobs", type=int, default=1)
    ap.add_argument("--threshold", type=float, default=-1.0,
                    help="the fixed rule: backlash where h2 − h3 exceeds it")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    ap.add_argument("--keep", type=Path, help="write every test's |H_k| (npz) for studies")
    args = ap.parse_args()

    posture = tuple(float(v) for v in args.posture.split(","))
    suite, cases = own_tests(args.spec, posture, args.robots, args.seed)
    results = run_cases(_simulate, suite, cases, args.jobs)
    if args.keep:
        import dataclasses

        np.savez_compressed(args.keep, **{f"h{i}": h for i, (_, h) in enumerate(results)},
                            cases=json.dumps([dataclasses.asdict(c) for c, _ in results]))
    points = visit_points(results)
    strong = [p for p in points if p["severity"] != "low"]

    def plane(sel, keys):
        return best_line([{"change": p[keys[0]], "level": p[keys[1]], "kind": p["kind"]}
                          for p in sel])

    def fixed(sel):
        return float(np.mean([(p["h2"] - p["h3"] > args.threshold) == (p["kind"] == "backlash")
                              for p in sel]))

    out = {"spec": Path(args.spec).name, "posture_deg": posture, "robots": args.robots,
           "seed": args.seed, "visits": len(points), "threshold": args.threshold,
           "fixed_rule_right_all": fixed(points),
           "fixed_rule_right_moderate_high": fixed(strong),
           "best_line_right_all": plane(points, ("h2", "h3")),
           "best_line_right_moderate_high": plane(strong, ("h2", "h3")),
           "points": points,
           "command": f"python benchmarks/kind_harmonics.py --spec {Path(args.spec).name} "
                      f"--posture {args.posture} --robots {args.robots} --seed {args.seed}"}
    print(f"best line in (h2, h3): all {out['best_line_right_all']:.3f}, moderate+high "
          f"{out['best_line_right_moderate_high']:.3f} ({len(points)} visits); fixed rule "
          f"h2 − h3 > {args.threshold:g} → backlash: all {out['fixed_rule_right_all']:.3f}, "
          f"moderate+high {out['fixed_rule_right_moderate_high']:.3f}")
    for k in ("friction", "backlash"):
        for s in SEVERITIES:
            sel = [p for p in points if p["kind"] == k and p["severity"] == s]
            if sel:
                h2, h3 = [p["h2"] for p in sel], [p["h3"] for p in sel]
                print(f"  {k:9s} {s:9s} h2 {min(h2):+.2f} … {max(h2):+.2f}   "
                      f"h3 {min(h3):+.2f} … {max(h3):+.2f}   h2−h3 median "
                      f"{np.median(np.subtract(h2, h3)):+.2f}")
    by_joint = {}
    for p in strong:
        by_joint.setdefault(p["joint"], []).append(p)
    for j, sel in by_joint.items():
        print(f"  {j}: friction h2−h3 "
              + " ".join(f"{p['h2'] - p['h3']:+.1f}" for p in sel if p["kind"] == "friction")
              + " | backlash "
              + " ".join(f"{p['h2'] - p['h3']:+.1f}" for p in sel if p["kind"] == "backlash"))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    if args.plot:
        plot(points, args.plot, x="h3", y="h2",
             xlabel="3rd harmonic: ln P3/P1 − healthy's",
             ylabel="2nd harmonic: ln P2/P1 − healthy's")


if __name__ == "__main__":
    main()
