"""The serial twin's controller signals: encoders, joint velocities, motor torques."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from jointscope.errors import ConfigError
from jointscope.sim.serial import (
    TorqueSensing,
    build_model,
    controller_signals,
    run_test,
    simulate,
)
from jointscope.sim.urdf import load_robot

ROBOTS = Path(__file__).resolve().parents[2] / "examples" / "robots"
FS = 125.0


@pytest.mark.parametrize(("name", "joint"), [("ur5", 1), ("panda", 3)])
def test_linear_twin_s_encoders_and_torques_reproduce_the_linear_model(name, joint):
    """Stepped sines in steady state without nonlinearities: every joint's encoder, joint
    velocity and motor torque (the excited one's and the held ones') equal the
    sampled-data linear model to 1e-4 of the largest."""
    model = build_model(load_robot(ROBOTS / f"{name}.toml"))
    quiet = TorqueSensing(noise_fraction=0.0, bits=52)
    n = 5000
    for f0 in (1.953125, 11.71875, 48.828125):  # whole cycles in the last 1280 samples
        u = 0.02 * np.sin(2 * np.pi * f0 * np.arange(n) / FS)  # within the torque range
        raw = run_test(model, joint, u, nonlinear=False, encoder_counts=0)
        signals = controller_signals(model, raw, FS, np.random.default_rng(0), quiet)
        truth = model.sampled_controller_frf(joint, [f0], FS)
        seg = slice(n - 1280, n)
        b = round(f0 * 1280 / FS)
        for prefix in ("enc", "vel", "tau"):
            y = np.stack([signals[f"{prefix}_{j}"] for j in model.robot.joint_names])
            H = np.fft.rfft(y[:, seg], axis=-1)[:, b] / np.fft.rfft(u[seg])[b]
            t = truth[prefix][:, 0]
            np.testing.assert_allclose(H, t, rtol=1e-4, atol=1e-4 * np.abs(t).max(),
                                       err_msg=prefix)


def test_controller_recording_has_the_drives_signals_as_responses():
    from jointscope.analysis import analyze
    from jointscope.signal import sweep

    robot = load_robot(ROBOTS / "ur5.toml")
    u = sweep(FS, 30.0, f_low=0.0, f_high=60.0, amplitude=0.04, mode="up-down",
              cycles=4250 / FS / 30.0)
    rec = simulate(robot, "elbow_joint", u, seed=3, responses="controller",
                   recorded_at="2026-01-05T08:00:00+00:00")
    names = robot.joint_names
    assert [c.name for c in rec.by_role("response")] == [
        f"{p}_{j}" for p in ("enc", "vel", "tau") for j in names]
    assert rec.channel("A").role == "auxiliary"
    # Encoders step by one count of the motor (2^17 per revolution) seen at the joint.
    enc = rec.samples("enc_elbow_joint")
    ratio = robot.drives[names.index("elbow_joint")].gear_ratio
    step = 2 * np.pi / (2**17 * ratio)
    np.testing.assert_allclose(enc / step, np.round(enc / step), atol=1e-6)
    np.testing.assert_allclose(rec.samples("vel_elbow_joint")[1:], np.diff(enc) * FS)
    result = analyze(rec)
    ch = result.channels
    assert ch["tau_elbow_joint"].frf.form == "inertance"
    assert ch["enc_elbow_joint"].frf.form == "receptance"
    assert ch["vel_elbow_joint"].frf.form == "mobility"
    # The excited joint's own torque and velocity answer its command coherently.
    assert ch["tau_elbow_joint"].mean_coherence > 0.9
    assert ch["vel_elbow_joint"].mean_coherence > 0.9
    with pytest.raises(ConfigError, match="responses must be one of"):
        simulate(robot, "elbow_joint", u[:50], responses="imu")
