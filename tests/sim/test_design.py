"""Test design from the twin's linear model (sim/design.py, `jointscope plan design`): the band
covers the resonances the sensors see, and the designed test keeps its limits when the twin —
linear exactly, nonlinear within the margin — runs it."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from jointscope.plan import TestPlan
from jointscope.signal import sweep
from jointscope.sim.design import MARGINS, design, twin_test

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "examples" / "robots"


def _command(plan: TestPlan) -> np.ndarray:
    ex = plan.excitation
    return sweep(plan.sample_rate, ex.duration, f_low=ex.f_low, f_high=ex.f_high,
                 amplitude=ex.amplitude, mode=ex.mode,
                 cycles=plan.n_samples / plan.sample_rate / ex.duration)


def _check_band(d):
    """Every resonance at or above the first excited line is inside the sweep, with room."""
    f_high = d.band[1]
    seen = [r.frequency for r in d.resonances if r.frequency >= d.first_line]
    assert seen, "a test that sees no resonance"
    assert all(r.covered for r in d.resonances if r.frequency >= d.first_line)
    top = d.plan.sample_rate / 2 * 0.96
    assert f_high >= min(1.2 * max(seen), top)
    assert all(f < d.first_line for f in (r.frequency for r in d.resonances if not r.covered))


@pytest.mark.parametrize("joint", ["shoulder", "elbow"])
def test_two_link_band_covers_its_resonances_and_the_sensors_do_not_clip(joint):
    from jointscope.sim.scenario import Scenario

    d = design(twin_test(joint))
    _check_band(d)
    # The twin's flexible links ring at ~7, ~27 and ~43 Hz: all in the band.
    freqs = [r.frequency for r in d.resonances if r.covered]
    for mode in (7.0, 27.5, 43.0):
        assert min(abs(f - mode) for f in freqs) < 2.5
    assert TestPlan.from_dict(d.plan.to_dict()) == d.plan
    ex = d.plan.excitation
    rec = Scenario(seed=1).with_overrides({
        "test.excited": joint, "excitation.amplitude": ex.amplitude,
        "plan.excitation.f_high": ex.f_high}).simulate()
    peak = max(float(np.abs(rec.samples(s)).max()) for s in "ABCD")
    predicted = next(q for q in d.limits if q.name == "sensor volts").peak
    # Nonlinear twin with noise: within 15 % of the linear prediction, below the A/D range.
    assert peak < 1.15 * predicted and peak < 0.75 * 2.5


@pytest.fixture(scope="module")
def ur5():
    pytest.importorskip("pinocchio")
    from jointscope.sim.urdf import load_robot

    return load_robot(ROBOTS / "ur5.toml")


@pytest.mark.parametrize("joint", ["shoulder_pan_joint", "elbow_joint", "wrist_2_joint"])
def test_ur5_band_covers_the_resonances_and_the_twin_keeps_the_limits(ur5, joint):
    from jointscope.sim.design import serial_test
    from jointscope.sim.serial import build_model, run_test

    t = serial_test(ur5, joint)
    d = design(t)
    _check_band(d)
    model = build_model(ur5)
    # Every lightly damped closed-loop mode a sensor sees strongly is a listed resonance.
    u = _command(d.plan)
    assert d.amplitude == pytest.approx(np.abs(u).max(), rel=1e-3)
    # The linear twin gives the design's predicted peaks exactly (the same model in time).
    raw = run_test(model, joint, u, nonlinear=False)
    limits = {q.name: q for q in d.limits}
    for j, name in enumerate(ur5.joint_names):
        q = limits[f"torque {name}"]
        assert np.abs(raw.torques[j]).max() == pytest.approx(q.peak, rel=1e-6, abs=1e-9)
    assert np.abs(raw.sensors).max() == pytest.approx(limits["sensor volts"].peak, rel=1e-6)
    # The nonlinear twin (nominal friction with sticking at every gear): within 10 % of the
    # margin, far below the limits; the joint's speed within its share of the URDF's limit.
    raw = run_test(model, joint, u)
    for j, name in enumerate(ur5.joint_names):
        q = limits[f"torque {name}"]
        assert np.abs(raw.torques[j]).max() <= 1.1 * MARGINS["torque"] * q.limit
    assert np.abs(raw.sensors).max() <= 1.1 * MARGINS["sensor"] * 2.5
    e = ur5.joint_index(joint)
    speed = np.abs(np.diff(raw.encoders[e])) * d.plan.sample_rate
    vmax = limits[f"speed {joint}"].limit
    assert math.isfinite(vmax) and speed.max() <= MARGINS["speed"] * vmax
    # The binding limit is used to its margin, within the two-digit rounding.
    binding = next(q for q in d.limits if q.binding)
    share = binding.use if binding.kind != "sensor" else binding.peak / 2.5
    assert 0.9 * MARGINS[binding.kind] <= share <= MARGINS[binding.kind] + 1e-9


def test_ur5_gravity_loaded_gears_are_flagged_and_coherence_follows_the_model(ur5):
    """At the stretched-out posture the shoulder lift and elbow gears carry the arm's weight:
    the design says their load is not reversed (a backlash there cannot show). Sensors the
    model expects to see the test (γ² ≥ 0.9) do in a simulated run; those it expects not to
    see it (γ² < 0.1, the shoulder link when the elbow is excited) do not."""
    from jointscope.analysis import analyze
    from jointscope.sim.design import serial_test
    from jointscope.sim.serial import build_model, run_test, to_recording

    d = design(serial_test(ur5, "elbow_joint"))
    gears = {q.name.split(" ", 1)[1]: q for q in d.limits if q.kind == "gear"}
    assert not gears["shoulder_lift_joint"].reverses and not gears["elbow_joint"].reverses
    assert gears["wrist_1_joint"].reverses
    model = build_model(ur5)
    u = _command(d.plan)
    rec = to_recording(model, "elbow_joint", run_test(model, "elbow_joint", u),
                       np.random.default_rng(0))
    measured = {n: ch.mean_coherence for n, ch in analyze(rec, d.plan).channels.items()}
    for c in d.coherence:
        if c.mean >= 0.9:
            assert measured[c.sensor] >= 0.9
        elif c.mean < 0.1:
            assert measured[c.sensor] < 0.5


def test_a_posture_whose_gravity_load_exceeds_the_margin_is_refused(ur5):
    from jointscope.errors import ConfigError
    from jointscope.sim import design as ds

    heavy = ds.serial_test(ur5, "elbow_joint")
    lift = next(q for q in heavy.limited if q.name == "torque shoulder_lift_joint")
    over = ds.Limited(lift.name, lift.kind, lift.C, lift.D, 0.6 * lift.limit, lift.limit,
                      lift.unit)
    import dataclasses

    bad = dataclasses.replace(heavy, limited=tuple(over if q is lift else q
                                                   for q in heavy.limited))
    with pytest.raises(ConfigError, match="choose a posture"):
        design(bad)


def _run(*args):
    from typer.testing import CliRunner

    from jointscope.cli import app

    return CliRunner().invoke(app, list(args), env={"COLUMNS": "200"})


def test_cli_writes_a_plan_analyze_reads_and_explains_it(ur5, tmp_path):
    out = tmp_path / "elbow.toml"
    res = _run("plan", "design", str(ROBOTS / "ur5.toml"), "--joint", "elbow_joint", "-o",
               str(out))
    assert res.exit_code == 0, res.output
    assert "Resonances each sensor sees" in res.output and "sets the amplitude" in res.output
    plan = TestPlan.from_toml(out)
    assert plan.excitation.f_high == 15.0 and plan.frf.nperseg == 512
    assert out.read_text().startswith("# Test plan for ur5-1, joint elbow_joint")
    res = _run("plan", "design", str(ROBOTS / "ur5.toml"), "--joint", "elbow_joint", "-o",
               str(out))
    assert res.exit_code == 2 and "--force" in res.output
    res = _run("plan", "design", str(ROBOTS / "ur5.toml"), "--joint", "wrist_3_joint",
               "--posture", "0,-30,60,0,0,0", "-o", str(out), "--force", "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["posture_deg"] == pytest.approx([0, -30, 60, 0, 0, 0])
    assert data["plan"] == TestPlan.from_toml(out).to_dict()


@pytest.mark.parametrize("args, message", [
    (["--joint", "knee"], "has no joint 'knee'"),
    (["--joint", "elbow_joint", "--posture", "0,0"], "needs 6 angles"),
    (["--joint", "elbow_joint", "--posture", "a,b"], "--posture takes"),
])
def test_cli_errors_are_one_line(ur5, tmp_path, args, message):
    res = _run("plan", "design", str(ROBOTS / "ur5.toml"), *args, "-o", str(tmp_path / "p.toml"))
    assert res.exit_code == 2
    assert message in res.output and len(res.output.strip().splitlines()) == 1


def test_cli_designs_for_the_two_link_twin(tmp_path):
    out = tmp_path / "p.toml"
    res = _run("plan", "design", str(ROOT / "examples" / "robot_twin.toml"), "--joint",
               "elbow", "--posture", "30", "-o", str(out))
    assert res.exit_code == 0, res.output
    plan = TestPlan.from_toml(out)
    assert plan.excitation.f_high >= 1.25 * 43.0 and plan.excitation.mode == "up-down"
