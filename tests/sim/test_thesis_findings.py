"""The thesis's §4.6-4.7 findings on the twin.

§4.7 on the thesis rig (examples/thesis_rig.toml): friction across the elbow raises the HT
mismatch clearly at C, just beyond the elbow, while A, at the shoulder, stays at its
baseline (Tables 4.8, 4.9). §4.6: shoulder friction under shoulder excitation changes every
sensor's FRF by one common factor (the physics of a fault at the excited joint, method.md
§8), so it shows at every sensor and which sensor's HT mismatch rises most is a matter of
that sensor's own FRF, not of its distance from the shoulder; the mismatch grows with the
friction level.
"""

from pathlib import Path

import numpy as np
import pytest

from jointscope.analysis import analyze
from jointscope.sim.scenario import Scenario

RIG = Path(__file__).resolve().parents[2] / "examples" / "thesis_rig.toml"


@pytest.fixture(scope="module")
def table():
    """Mean over seeds 1-3 of rms_ratio at A and C per added elbow friction [N·m]."""
    rig = Scenario.from_toml(RIG)
    out = {}
    for friction in (0.0, 0.4, 1.0):
        results = [analyze(rig.with_overrides({"seed": s, "faults.elbow_friction": friction})
                           .simulate()) for s in (1, 2, 3)]
        for n in ("A", "C"):
            for k in ("rms_ratio:full", "rms_ratio:0-30"):
                out[(friction, n, k)] = float(np.mean([r.channels[n].indicators[k]
                                                       for r in results]))
    return out


def test_elbow_friction_raises_c_and_does_not_raise_a(table):
    """The thesis's reading: the mismatch rises at C, beyond the elbow, not at A.

    A's full-band value depends on the machine: it is dominated by a few ill-conditioned
    lines near the band's top, where the twin's stick-slip carries last-bit differences of
    the floating point into the HTF (one machine: −11 % and −8 % at 0.4 and 1.0 N·m; another:
    −28 % and −31 %, its healthy C 1.73 instead of 2.14 — the seeds agreeing within 3 % on
    each). So A is asserted not to rise in either band and to stay within 15 % below 30 Hz,
    where the lines are well conditioned (the second machine: −6 % and −13 %)."""
    for level in (0.4, 1.0):
        # C: full band more than doubles (2.14 → 4.50, 4.61; 1.73 → 4.12, 4.29), below
        # 30 Hz +33 % / +44 % (+54 %, +40 %).
        assert table[(level, "C", "rms_ratio:full")] > 1.8 * table[(0.0, "C", "rms_ratio:full")]
        assert table[(level, "C", "rms_ratio:0-30")] > 1.2 * table[(0.0, "C", "rms_ratio:0-30")]
        for key in ("rms_ratio:full", "rms_ratio:0-30"):
            assert table[(level, "A", key)] < 1.15 * table[(0.0, "A", key)]
        assert table[(level, "A", "rms_ratio:0-30")] == pytest.approx(
            table[(0.0, "A", "rms_ratio:0-30")], rel=0.15)


@pytest.fixture(scope="module")
def relative_table():
    """Baseline-relative rms_ratio of (H/G)/(H0/G0) on the thesis rig (1 % scatter and
    jitter), baseline of seeds 101-105, means over seeds 1-3, per (fault, level)."""
    from jointscope.monitor.baseline import build_baseline, relative_indicators

    rig = Scenario.from_toml(RIG).with_overrides(
        {"faults.elbow_friction": 0.0, "nuisance.parameter_scatter": 0.01,
         "nuisance.amplitude_jitter": 0.01})

    def arrays(scenario):
        r = analyze(scenario.simulate())
        chs = [r.channels[n] for n in "ABCD"]
        return (r.f, np.stack([c.frf.values for c in chs]), np.stack([c.htf for c in chs]),
                np.stack([c.frf.coherence for c in chs]), r.bands)

    healthy = [arrays(rig.with_overrides({"seed": 100 + i})) for i in range(1, 6)]
    base = build_baseline(list("ABCD"), ["none"], np.ones((5, 4, 1)),
                          *(np.stack([h[k] for h in healthy]) for k in (1, 2, 3)))
    out = {}
    for fault, levels in (("shoulder_friction", (0.0, 1.0, 2.0, 4.0)),
                          ("elbow_friction", (0.4, 1.0))):
        for level in levels:
            rel = []
            for seed in (1, 2, 3):
                f, G, H, _, bands = arrays(rig.with_overrides({"seed": seed,
                                                               f"faults.{fault}": level}))
                rel.append(relative_indicators(f, G, H, base, bands))
            out[(fault, level)] = {k: np.mean([r[k] for r in rel], axis=0)
                                   for k in ("rel_rms_ratio:0-30", "rel_rms_ratio:full")}
    return out


def test_shoulder_friction_changes_a_most_and_grows_with_level(relative_table):
    """§4.6 in the baseline-relative form: A's relative mismatch grows with the level, and
    at the low and moderate levels it is about twice C's (0.139 vs 0.069, 0.245 vs 0.141).
    Above the healthy floors the rises are close, and at the high level (4 N·m, the shoulder
    sticks 18 % of the time) C has caught up (0.451 both): which sensor's mismatch rises
    most is set by its own FRF, since the fault changes every sensor by one factor (the
    test below; method.md §8, validation.md)."""
    a = [relative_table[("shoulder_friction", lv)]["rel_rms_ratio:0-30"][0]
         for lv in (0.0, 1.0, 2.0, 4.0)]
    assert a == sorted(a) and a[-1] > 4 * a[0]
    for level in (1.0, 2.0):
        row = relative_table[("shoulder_friction", level)]["rel_rms_ratio:0-30"]
        assert row[0] > 1.5 * row[2]  # partly A's higher healthy floor (validation.md)


def test_elbow_friction_changes_c_far_more_than_a(relative_table):
    for level in (0.4, 1.0):
        row = relative_table[("elbow_friction", level)]["rel_rms_ratio:full"]
        assert row[2] > 4 * row[0]  # C 0.62 / 0.84 against A 0.12 / 0.14


@pytest.fixture(scope="module")
def change_ratios():
    """common_change of ln|G/G0| (1-45 Hz) on the default twin without parameter scatter
    or jitter (sensor noise and A/D as usual), per (excited joint, fault, level)."""
    from jointscope.monitor.baseline import common_change

    def frf(excited, fault=None, level=0.0):
        over = {"test.excited": excited, "nuisance.parameter_scatter": 0.0,
                "nuisance.amplitude_jitter": 0.0}
        if fault:
            over[f"faults.{fault}"] = level
        r = analyze(Scenario(seed=1).with_overrides(over).simulate())
        return r.f, np.stack([r.channels[n].frf.values for n in "ABCD"])

    out = {}
    cases = {"shoulder": [("shoulder_friction", 1.0), ("shoulder_friction", 4.0),
                          ("elbow_friction", 0.4), ("elbow_backlash", 1e-3)],
             "elbow": [("elbow_friction", 0.4), ("elbow_backlash", 1e-3),
                       ("shoulder_friction", 4.0)]}
    for excited, faults in cases.items():
        f, g0 = frf(excited)
        band = (f >= 1) & (f <= 45)
        for fault, level in faults:
            _, g = frf(excited, fault, level)
            out[(excited, fault, level)] = float(
                common_change(np.log(np.abs(g[:, band] / g0[:, band]))))
    return out


def test_a_fault_at_the_excited_joint_changes_every_sensor_by_one_factor(change_ratios):
    """0 = every sensor's FRF changed by the same factor, 0.87 = unrelated changes.
    Measured: shoulder excitation, shoulder friction 0.056 / 0.043; elbow excitation, elbow
    friction 0.065, elbow backlash 0.092 — against 0.57-0.83 for a fault at the other
    joint."""
    for key in (("shoulder", "shoulder_friction", 1.0), ("shoulder", "shoulder_friction", 4.0),
                ("elbow", "elbow_friction", 0.4), ("elbow", "elbow_backlash", 1e-3)):
        assert change_ratios[key] < 0.15, key
    for key in (("shoulder", "elbow_friction", 0.4), ("shoulder", "elbow_backlash", 1e-3),
                ("elbow", "shoulder_friction", 4.0)):
        assert change_ratios[key] > 0.45, key


def test_stepped_sine_transmissibility_between_sensors_ignores_a_fault_at_the_excited_joint():
    """The common factor at its sharpest: stepped sines in steady state on the rig without
    other nonlinearity. Shoulder friction (1 N·m) changes every FRF by 18-20 % but the
    ratio of any two sensors' responses by at most 0.4 % — what remains is sampling (the
    friction torque is not held over a control period like the command): at a 500 Hz
    control rate it is below 1e-4. Friction across the elbow changes the ratios as much as
    the FRFs (method.md §8)."""
    import dataclasses

    from jointscope.sim.elements import Friction
    from jointscope.sim.twin import Test, linear_frf, run_test
    from tests.sim.test_arm import linear_robot

    base, fs = linear_robot(), 125.0
    shoulder = dataclasses.replace(base, shoulder=dataclasses.replace(
        base.shoulder, friction=Friction(1.0, None, 0.01, base.shoulder.friction.viscous)))
    elbow = dataclasses.replace(base, elbow=dataclasses.replace(
        base.elbow, joint_friction=Friction(0.4, None, 0.01, 0.0)))

    def changes(robot, rate=fs, substeps=32):
        test = Test("shoulder", sample_rate=rate, substeps=substeps)
        n, m = int(40 * rate), int(10.24 * rate)  # 40 s, the last 10.24 s analysed
        out = []
        for f0 in (1.953125, 7.03125, 17.1875, 27.34375):  # whole cycles in 10.24 s
            u = 0.5 * np.sin(2 * np.pi * f0 * np.arange(n) / rate)
            y = np.fft.rfft(run_test(robot, test, u).sensors[:, -m:], axis=-1)
            g = y[:, round(f0 * m / rate)] / np.fft.rfft(u[-m:])[round(f0 * m / rate)]
            truth = linear_frf(base, test, np.array([f0]))[:, 0]
            out.append((np.abs(np.log(g / truth)),
                        np.abs(np.log((g / g[0]) / (truth / truth[0])))[1:]))
        return np.array([c for c, _ in out]), np.array([r for _, r in out])

    change, ratio = changes(shoulder)
    assert change.min() > 0.15 and ratio.max() < 0.005
    _, ratio = changes(shoulder, rate=500.0, substeps=8)
    assert ratio.max() < 1e-4
    change, ratio = changes(elbow)
    assert ratio.max() > 0.15 and ratio.max() > 0.8 * change.max()
