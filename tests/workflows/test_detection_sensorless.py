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
    (["--model", "ur5", "--sensors", "controller"], "is for the two-link twin so far"),
])
def test_bench_sensors_option_errors(args, match):
    res = cli("bench", "detection", "--reduced", *args)
    assert res.returncode == 2 and match in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
