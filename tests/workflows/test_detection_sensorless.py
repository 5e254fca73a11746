"""The detection benchmark on the controller's signals alone (issue 19): the reduced suite."""

import dataclasses
import json

import pytest

from jointscope.sim.fleet import Suite
from jointscope.workflows.detection import metrics, run
from tests.test_cli import run as cli


@pytest.mark.slow
def test_sensorless_reduced_suite_detects_and_locates_friction():
    """Encoders, velocities and efforts only: no false alarm, every friction detected,
    put at its joint and called friction (the twin's library of the controller's signals),
    high backlash too; the thesis's figures absent (no sensor A); the non-fault changes
    named no joint fault."""
    suite = dataclasses.replace(Suite.reduced(), response_set="controller")
    rows = run(suite, workers=1)
    m = metrics(rows, suite=suite)
    json.dumps(m)
    assert m["healthy"]["false_alarm_rate"] == 0.0
    for fault in ("shoulder_friction", "elbow_friction"):
        for sev in ("low", "moderate", "high"):
            e = m["faults"][fault][sev]
            assert e["detection"] == 1.0 and e["localisation"] == 1.0, (fault, sev)
            assert e["classification"] == 1.0, (fault, sev)
    high = m["faults"]["elbow_backlash"]["high"]
    assert high["localisation"] == 1.0 and high["classification"] == 1.0
    for name, c in m["changes"].items():
        assert c["named_a_joint_fault"] == 0.0, name


def test_the_controller_signals_have_their_own_library_and_size_relations():
    from jointscope.monitor.quantify import builtin_sizes, sizes_for
    from jointscope.monitor.signatures import library_for
    from jointscope.sim.twin import twin_robot_spec

    spec = twin_robot_spec(sensors="controller")
    lib = library_for(spec)
    assert lib is not None and set(lib.sensors) == set(spec.sensor_names)
    # Fitted on that library's own centroids, not the accelerometers' relations.
    assert sizes_for(spec) is lib.sizes and set(lib.sizes.relations) == set(lib.faults)
    both = twin_robot_spec(sensors="both")
    assert library_for(both).sensors == ("A", "B", "C", "D")
    assert sizes_for(both) == builtin_sizes("twin-2link")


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
