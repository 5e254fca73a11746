"""The detection benchmark on the controller's signals alone (issue 19): the reduced suite."""

import dataclasses
import json

import pytest

from jointscope.sim.fleet import Suite
from jointscope.workflows.detection import metrics, run
from tests.test_cli import run as cli


@pytest.mark.slow
def test_sensorless_reduced_suite_detects_and_locates_friction():
    """Encoders, velocities and efforts only: no false alarm, every friction detected and
    put at its joint by the joint-signal rule, the thesis's figures absent (no sensor A),
    no kind (no library for these sensors)."""
    suite = dataclasses.replace(Suite.reduced(), response_set="controller")
    rows = run(suite, workers=1)
    m = metrics(rows, suite=suite)
    json.dumps(m)
    assert m["healthy"]["false_alarm_rate"] == 0.0
    for fault in ("shoulder_friction", "elbow_friction"):
        for sev in ("low", "moderate", "high"):
            e = m["faults"][fault][sev]
            assert e["detection"] == 1.0 and e["localisation"] == 1.0, (fault, sev)
            assert e["classification"] is None
    assert m["faults"]["elbow_backlash"]["high"]["localisation"] == 1.0
    assessed = [r.assessment for r in rows if r.assessment is not None]
    assert {a.location_method for a in assessed} <= {"joint signals", "chain"}


@pytest.mark.parametrize(("args", "match"), [
    (["--sensors", "imu"], "--sensors must be one of accelerometers, controller, both"),
    (["--model", "ur5", "--sensors", "encoders"], "--sensors must be one of"),
])
def test_bench_sensors_option_errors(args, match):
    res = cli("bench", "detection", "--reduced", *args)
    assert res.returncode == 2 and match in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_a_serial_fleet_of_controller_signals():
    """The UR5's fleet with its controller's signals: the spec's sensors are every joint's
    encoder, velocity and torque (with the accelerometers for "both"), and its recordings
    have them as responses."""
    pytest.importorskip("pinocchio")
    from pathlib import Path

    from jointscope.errors import ConfigError
    from jointscope.sim.serial_fleet import SerialSuite

    spec = str(Path(__file__).resolve().parents[2] / "examples" / "robots" / "ur5.toml")
    s = SerialSuite(spec, n_robots=1, response_set="controller")
    assert len(s.sensors) == 18 and s.sensors[:3] == [
        "enc_shoulder_pan_joint", "vel_shoulder_pan_joint", "tau_shoulder_pan_joint"]
    case = s.cases()[0]
    rec = s.simulate(case)
    assert [c.name for c in rec.by_role("response")] == [
        f"{p}_{j}" for p in ("enc", "vel", "tau") for j in s.robot.joint_names]
    both = SerialSuite(spec, n_robots=1, response_set="both")
    assert len(both.sensors) == 24 and set(s.sensors) < set(both.sensors)
    with pytest.raises(ConfigError, match="response_set must be"):
        SerialSuite(spec, response_set="imu")
