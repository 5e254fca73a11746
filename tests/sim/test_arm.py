"""The two-link arm twin: exact against its linear model, sweep-measured FRFs, scenarios."""

import dataclasses

import numpy as np
import pytest

from jointscope.analysis import analyze
from jointscope.errors import ConfigError
from jointscope.signal import sweep_check
from jointscope.sim.arm import ArmParams
from jointscope.sim.elements import Friction
from jointscope.sim.scenario import Scenario
from jointscope.sim.twin import (
    Test,
    controller_signals,
    linear_controller_frf,
    linear_frf,
    run_test,
    twin_robot_spec,
)


def linear_robot() -> ArmParams:
    """The healthy rig with every nonlinearity removed (viscous friction only)."""
    p = ArmParams()
    return dataclasses.replace(
        p, encoder_counts=0,
        shoulder=dataclasses.replace(p.shoulder, friction=Friction(0.0, None, 0.01, 0.01)),
        elbow=dataclasses.replace(p.elbow, backlash=0.0,
                                  gear_friction=Friction(0.0, None, 0.5, 2e-6)))


@pytest.mark.parametrize("excited", ["shoulder", "elbow"])
def test_linear_rig_reproduces_its_linear_model_exactly(excited):
    """Stepped sines in steady state: the integrator treats the linear part exactly."""
    fs, n = 125.0, 5000
    robot, test = linear_robot(), Test(excited)
    for f0 in (1.953125, 27.34375, 58.59375):  # whole cycles in the last 1280 samples
        u = 0.3 * np.sin(2 * np.pi * f0 * np.arange(n) / fs)
        raw = run_test(robot, test, u)
        seg = slice(n - 1280, n)
        b = round(f0 * 1280 / fs)
        H = np.fft.rfft(raw.sensors[:, seg], axis=-1)[:, b] / np.fft.rfft(u[seg])[b]
        truth = linear_frf(robot, test, np.array([f0]))[:, 0]
        np.testing.assert_allclose(H, truth, rtol=1e-4)


@pytest.mark.parametrize("excited", ["shoulder", "elbow"])
def test_linear_rig_s_controller_signals_reproduce_its_linear_model_exactly(excited):
    """The encoders, joint velocities and motor efforts of both joints (the excited one's
    own effort and the held one's) in stepped sines: the linear model's to 1e-4."""
    fs, n = 125.0, 5000
    robot, test = linear_robot(), Test(excited)
    quiet = dataclasses.replace(robot, controller=dataclasses.replace(
        robot.controller, torque_noise=0.0, current_noise=0.0, bits=52))
    for f0 in (1.953125, 27.34375, 58.59375):
        u = 0.3 * np.sin(2 * np.pi * f0 * np.arange(n) / fs)
        raw = run_test(robot, test, u)
        signals = controller_signals(quiet, raw, fs, np.random.default_rng(0))
        seg = slice(n - 1280, n)
        b = round(f0 * 1280 / fs)
        truth = linear_controller_frf(robot, test, np.array([f0]))
        assert set(signals) == set(truth)
        for name, y in signals.items():
            H = np.fft.rfft(y[seg])[b] / np.fft.rfft(u[seg])[b]
            np.testing.assert_allclose(H, truth[name][0], rtol=1e-4, err_msg=name)


def test_controller_signals_are_quantised_and_noisy_as_a_drive_reports_them():
    """Encoders step by 2π/counts, velocities by that × fs, efforts by the converter's
    LSB, with the current sensor's noise about the noiseless effort."""
    sc = Scenario().with_overrides({"test.sensors": "controller"})
    rec = sc.simulate()
    robot = sc.realise(np.random.default_rng(sc.seed))
    step = 2 * np.pi / robot.encoder_counts
    for j in ("shoulder", "elbow"):
        enc = rec.samples(f"enc_{j}")
        np.testing.assert_allclose(enc / step, np.round(enc / step), atol=1e-6)
        vel = rec.samples(f"vel_{j}")
        np.testing.assert_allclose(vel[1:], np.diff(enc) * 125.0)
    c = robot.controller
    lsb = 2 * c.current_range / 2**c.bits
    cur = rec.samples("eff_elbow")
    np.testing.assert_allclose(cur / lsb, np.round(cur / lsb), atol=1e-9)
    assert {ch.name for ch in rec.by_role("response")} == {
        f"{p}_{j}" for p in ("enc", "vel", "eff") for j in ("shoulder", "elbow")}
    assert rec.channel("A").role == "auxiliary"
    assert rec.channel("eff_elbow").unit == "A" and rec.channel("eff_shoulder").unit == "N*m"
    # Its robot spec names the same sensors, at the joints.
    spec = twin_robot_spec(sensors="controller")
    assert set(spec.sensor_names) == {c.name for c in rec.by_role("response")}
    assert all(s.joint_side for s in spec.sensors)


def test_accelerometer_samples_do_not_depend_on_the_response_set():
    a = Scenario().simulate()
    b = Scenario().with_overrides({"test.sensors": "both"}).simulate()
    np.testing.assert_array_equal(a.samples("A"), b.samples("A"))
    assert b.channel("enc_elbow").role == "response" and a.channel("enc_elbow").role == (
        "auxiliary")


def reliable_lines(frf, command):
    """Lines to trust in a sweep-measured FRF: coherence > 0.95, the excitation's block-
    averaged PSD within 3 dB of its median (the sweep passes some lines near block edges,
    biasing H1 there by up to ~2 dB), and below the 50 Hz anti-alias cut-off."""
    chk = sweep_check(command, 125.0, 512, 102, n_blocks=10, discard=20)
    f = frf.f
    psd = chk.psd[: f.size]
    rel = 10 * np.log10(psd / np.median(psd[(f > 1) & (f < 57)]))
    return (frf.coherence > 0.95) & (f > 0.5) & (f < 50) & (rel > -3)


@pytest.mark.parametrize(("excited", "posture"),
                         [("shoulder", 0.0), ("elbow", 0.0), ("shoulder", 30.0),
                          ("elbow", -30.0)])
def test_healthy_sweep_measured_frf_matches_linear_model(excited, posture):
    sc = Scenario().with_overrides({"test.excited": excited, "test.posture": posture})
    rec = sc.simulate()
    result = analyze(rec)
    robot = sc.realise(np.random.default_rng(sc.seed))
    for i, name in enumerate("ABCD"):
        ch = result.channels[name]
        truth = linear_frf(robot, sc.test, ch.frf.f)[i]
        ok = reliable_lines(ch.frf, rec.samples("u"))
        assert ok.mean() > 0.4
        err_db = np.abs(20 * np.log10(np.abs(ch.frf.values[ok] / truth[ok])))
        assert err_db.max() < 1.0, (name, err_db.max())


def test_healthy_indicators_sit_at_the_linear_rigs_floor():
    """The healthy robot's indicators match those of its linearised twin run the same way,
    away from the shoulder: its small nominal friction shows only at A (see validation.md)."""
    sc = Scenario()
    healthy = analyze(sc.simulate()).channels
    lin = dataclasses.replace(sc, robot=linear_robot())
    linear = analyze(lin.simulate()).channels
    for name in "BCD":
        a = healthy[name].indicators["npr:0-30"]
        b = linear[name].indicators["npr:0-30"]
        assert a == pytest.approx(b, rel=0.3, abs=2e-3)


def test_postures_change_the_distal_frf_and_stay_stable():
    f = np.linspace(1, 50, 50)
    robot = ArmParams()
    straight = linear_frf(robot, Test("shoulder", posture=0.0), f)
    bent = linear_frf(robot, Test("shoulder", posture=30.0), f)
    assert np.max(np.abs(np.log(np.abs(bent[3] / straight[3])))) > 0.05  # sensor D
    mirrored = linear_frf(robot, Test("shoulder", posture=-30.0), f)
    np.testing.assert_allclose(mirrored, bent, rtol=1e-9)  # horizontal arm: symmetric


def test_same_seed_same_recording_other_seed_other_noise():
    sc = Scenario(seed=11).with_overrides({"nuisance.parameter_scatter": 0.05,
                                           "nuisance.amplitude_jitter": 0.02})
    a, b = sc.simulate(), sc.simulate()
    np.testing.assert_array_equal(a.data, b.data)
    c = sc.simulate(repeat_index=1)
    assert c.metadata["seed"] == 12
    assert not np.array_equal(a.samples("A"), c.samples("A"))


def test_sticking_is_real_in_the_arm():
    """Heavy added shoulder friction: the joint sticks; with ideal encoders its angle is
    then exactly constant over many samples."""
    sc = Scenario().with_overrides({"faults.shoulder_friction": 4.0,
                                    "robot.encoder_counts": 0})
    enc = sc.simulate().samples("enc_shoulder")
    still = np.diff(enc) == 0.0
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, still.astype(int), 0]) != 0))[::2]
    assert 0.05 < still.mean() < 0.95 and runs.max() > 10
    assert np.ptp(enc) > 1e-3  # and it does move in between


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"faults": {"elbow_fricton": 1.0}}, "faults.elbow_fricton"),
        ({"robot": {"link1": {"bending_stiffness": -1.0}}}, "robot.link1.bending_stiffness"),
        ({"robot": {"link3": {"length": 1.0}}}, "robot.link3.length"),
        ({"robot": {"elbow_pid": {"kp": 1e5}}}, "robot.elbow_pid"),
        ({"nuisance": {"sensor_noise": -1.0}}, "nuisance.sensor_noise"),
        ({"test": {"excited": "wrist"}}, "excited"),
        ({"colour": "red"}, "colour"),
        ({"plan": {"frf": {"nblocks": 3}}}, "frf.nblocks"),
    ],
)
def test_bad_scenarios_name_the_key(data, match):
    with pytest.raises(ConfigError, match=match.replace(".", r"\.")):
        Scenario.from_dict(data).simulate()


def test_scenario_toml_and_overrides(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('name = "x"\nseed = 4\n[test]\nexcited = "elbow"\n[faults]\n'
                    'elbow_friction = 0.2\n[robot]\n"elbow.gear_ratio" = 25.0\n')
    sc = Scenario.from_toml(path)
    assert (sc.name, sc.seed, sc.test.excited) == ("x", 4, "elbow")
    assert sc.faults.elbow_friction == 0.2 and sc.robot.elbow.gear_ratio == 25.0
    assert sc.excitation_amplitude == 0.75
    sc2 = sc.with_overrides({"faults.elbow_friction": 0.5, "robot.payload": 0.5})
    assert sc2.faults.elbow_friction == 0.5 and sc2.robot.payload == 0.5
    with pytest.raises(ConfigError, match="not valid TOML"):
        (tmp_path / "bad.toml").write_text("seed = ")
        Scenario.from_toml(tmp_path / "bad.toml")
