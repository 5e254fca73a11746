"""The detection benchmark of a serial robot model (workflows.detection.run_serial,
`bench detection --model`): one simulated fleet, assessed with the model's library and
model-free, with the thesis's method generalised beside it."""

import json
from pathlib import Path

import pytest

pytest.importorskip("pinocchio")

from jointscope.monitor.signatures import train_library
from jointscope.sim.serial_fleet import SERIAL_CHANGES, SerialSuite
from jointscope.workflows import detection

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
UR5 = ROOT / "examples" / "robots" / "ur5.toml"
UPRIGHT = detection.BENCH_POSTURES["ur5"]


def tiny(**kw):
    kw = {"n_holdout": 1, **kw}
    return SerialSuite(str(UR5), posture_deg=UPRIGHT, n_robots=2, n_baseline=3,
                       excitations=("shoulder_pan_joint", "wrist_1_joint"),
                       fault_joints=("wrist_1_joint",),
                       friction_shares={"moderate": 0.05, "high": 0.1},
                       backlash_shares={"moderate": 0.5, "high": 1.0}, **kw)


def test_a_tiny_fleet_with_its_library_and_model_free(monkeypatch, tmp_path):
    lib = train_library(tiny(seed=777, n_holdout=0), workers=1)
    monkeypatch.setattr(detection, "model_library", lambda suite: (lib, "test"))
    out = detection.run_serial(tiny(changes=tuple(SERIAL_CHANGES)), workers=1)
    assert out["model"] == "ur5" and out["library_file"] == "test"
    with_lib, free = out["with_library"], out["model_free"]
    assert set(with_lib["faults"]) == {"wrist_1_joint_friction", "wrist_1_joint_backlash"}
    assert with_lib["healthy"]["sessions"] == free["healthy"]["sessions"] == 2
    for fault, entry in with_lib["faults"].items():
        high = entry["high"]
        assert high["detection"] == 1.0  # 10 % of the rated torque, a full catalogue gap
        assert high["classification"] is not None
        # Model-free the kind comes from the harmonics rule.
        assert free["faults"][fault]["high"]["classification"] is not None
        assert high["thesis"] is not None
    # The non-fault changes: one visit per robot each, reported apart from the faults.
    for name in SERIAL_CHANGES:
        change = with_lib["changes"][name]
        assert change["sessions"] == 2 and 0.0 <= change["named_a_joint_fault"] <= 1.0
        assert free["changes"][name]["sessions"] == 2
    json.dumps(out)  # JSON-ready
    # The thesis's method generalised: the first excited joint's test, every sensor.
    t = detection.ThesisMethod.of(tiny())
    assert t.excited == "shoulder_pan_joint" and t.sensors == tuple("ABCDEF")
    assert t.joint({"A": 1.0, "D": 4.0}) == "wrist_1_joint"


def test_bench_cli_rejects_an_unknown_model():
    from typer.testing import CliRunner

    from jointscope.cli import app

    res = CliRunner().invoke(app, ["bench", "detection", "--model", "kuka"],
                             env={"COLUMNS": "200"})
    assert res.exit_code == 2 and "--spec" in res.output


def test_kept_fleets_are_named_by_their_sensor_set():
    """A fleet of the controller's signals is kept apart from the accelerometers' one of the
    same model, seed and size (one run must not overwrite the other's FRFs)."""
    import dataclasses

    from jointscope.workflows.detection import kept_path

    suite = SerialSuite(str(UR5), n_robots=2)
    assert kept_path(suite).name == "ur5-20261215-2.npz"
    assert kept_path(dataclasses.replace(suite, response_set="controller")).name == \
        "ur5-20261215-2-controller.npz"
