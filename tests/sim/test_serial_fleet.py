"""A scattered fleet of any serial robot model (sim/serial_fleet.py), its signature library
(`jointscope signatures build`) and where the engine finds it (monitor.signatures)."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from jointscope.monitor import signatures as sig
from jointscope.sim.fleet import CATALOGUE_HALF_GAP
from jointscope.sim.serial_fleet import SerialSuite

ROOT = Path(__file__).resolve().parents[2]
UR5 = ROOT / "examples" / "robots" / "ur5.toml"
UPRIGHT = (0.0, -90.0, 0.0, -90.0, 0.0, 0.0)


def small(**kw):
    return SerialSuite(str(UR5), posture_deg=UPRIGHT, n_robots=1, n_baseline=2,
                       excitations=("shoulder_pan_joint", "wrist_1_joint"),
                       fault_joints=("wrist_1_joint",), **kw)


def test_suite_cases_are_every_joint_fault_and_severity_physical():
    full = SerialSuite(str(UR5))
    assert full.excitations == full.robot.joint_names
    assert len(full.faults) == 12 and full.n_tests == len(full.cases()) == 4 * 6 * (5 + 36)
    s = small()
    by = {(c.fault, c.severity): c.value for c in s.cases() if c.role == "fault"}
    rated = s.robot.drives[3].rated_torque
    assert by[("wrist_1_joint_friction", "moderate")] == pytest.approx(0.05 * rated)
    assert by[("wrist_1_joint_backlash", "high")] == pytest.approx(CATALOGUE_HALF_GAP)
    assert s.fault_joint("wrist_1_joint_backlash") == "wrist_1_joint"
    assert s.fault_kind("wrist_1_joint_backlash") == "backlash"
    assert s.robot_spec(3).id == "bench-ur5-03"
    # Every excited joint's plan is the design's at the suite's posture.
    from jointscope.sim.design import design, serial_test

    plan = design(serial_test(s.robot, "wrist_1_joint", UPRIGHT)).plan
    assert s.plan("wrist_1_joint") == plan


def test_scattered_sizes_change_only_the_fault_visits_sizes():
    plain, scattered = small().cases(), small(size_scatter=0.3).cases()
    for a, b in zip(plain, scattered, strict=True):
        assert (a.fault, a.severity, a.seed) == (b.fault, b.severity, b.seed)
        if a.role == "fault":
            assert b.value != a.value and 0.2 < b.value / a.value < 5  # 0.3 x 5.4 σ
        else:
            assert b.value == a.value
    from jointscope.errors import ConfigError

    with pytest.raises(ConfigError, match="size_scatter"):
        small(size_scatter=-0.1)


def test_a_simulated_case_is_its_robot_and_its_fault():
    s = small()
    cases = s.cases()
    healthy, fault = cases[0], next(c for c in cases if c.fault == "wrist_1_joint_friction"
                                    and c.severity == "high" and c.excited == "wrist_1_joint")
    rec = s.simulate(healthy)
    assert rec.metadata["robot_id"] == "bench-ur5-00"
    assert rec.metadata["excited_joint"] == "shoulder_pan_joint"
    assert rec.metadata["posture_vector_deg"] == list(UPRIGHT)
    # Same seed, same test; the same case again gives the same samples.
    np.testing.assert_array_equal(s.simulate(healthy).data, rec.data)
    a, b = s.simulate(fault), s.simulate(fault.__class__(**{**fault.__dict__, "role": "holdout",
                                                            "fault": "healthy"}))
    # Friction across the excited wrist: the response changes (on the order of 10 %).
    d = np.abs(a.samples("E") - b.samples("E")).max() / np.abs(b.samples("E")).max()
    assert d > 0.02


def test_non_fault_changes_are_visits_after_the_faults_and_change_the_arm_not_a_drive():
    """A tool of a tenth of the moving mass at the flange and the forearm 20 % heavier:
    one visit each per robot after the faults, the drives as the robot's, the response
    changed (a heavier arm: its first locked-motor mode lower)."""
    from jointscope.errors import ConfigError
    from jointscope.sim.serial import build_model
    from jointscope.sim.serial_fleet import SERIAL_CHANGES, changed_chain

    s = small(changes=tuple(SERIAL_CHANGES))
    cases = s.cases()
    assert s.n_tests == len(cases) == len(small().cases()) + 2 * len(s.excitations)
    changes = [c for c in cases if c.role == "change"]
    assert {c.fault for c in changes} == set(SERIAL_CHANGES)
    assert min(c.session for c in changes) > max(c.session for c in cases if c.role == "fault")
    # The healthy and fault cases are the same as without changes (their seeds too).
    assert [c for c in cases if c.role != "change"] == small().cases()
    chain = s.robot.chain
    assert changed_chain(chain, "payload_change", 0.1).moving_mass == pytest.approx(
        1.1 * chain.moving_mass)
    posture = np.deg2rad(UPRIGHT)
    f0 = build_model(s.robot, posture).natural_frequencies()
    for name, size in SERIAL_CHANGES.items():
        heavier = s.robot.__class__(**{**s.robot.__dict__,
                                       "chain": changed_chain(chain, name, size)})
        f = build_model(heavier, posture).natural_frequencies()
        assert f[0] < 0.99 * f0[0], name
    a = s.simulate(next(c for c in changes if c.fault == "payload_change"))
    b = s.simulate(next(c for c in cases if c.role == "baseline" and c.excited == a.metadata[
        "excited_joint"]))
    assert a.metadata["fault"] == "payload_change"
    assert np.abs(a.samples("A") - b.samples("A")).max() > 0.02 * np.abs(b.samples("A")).max()
    with pytest.raises(ConfigError, match="unknown change"):
        small(changes=("paint_job",))


def test_the_recognition_threshold_keeps_the_training_fleets_changes_out():
    """The threshold is the closest the fleet's non-fault changes come to a signature plus
    the margin (or the floor): none of them is then recognised, and its fault visits are."""
    s = small(friction_shares={"high": 0.1}, backlash_shares={"high": 1.0})
    lib = sig.train_library(s, workers=1)
    threshold, sims = sig.recognition_threshold(lib, s, workers=1)
    assert len(sims) == 2 * s.n_robots  # a tool at the flange, a heavier forearm
    assert threshold == pytest.approx(max(sig.RECOGNITION_FLOOR,
                                          max(sims) + sig.RECOGNITION_MARGIN))
    assert all(v < threshold for v in sims)
    changes = sig.training_visits(s.changes_only(), workers=1, roles=("change",))
    assert {v.fault for v in changes} == {"payload_change", "link_mass_change"}
    assert all(v.joint == "" and v.kind == "" for v in changes)
    calibrated = sig.train_library(s, workers=1, recognition=True)
    assert calibrated.recognised == pytest.approx(threshold)
    np.testing.assert_array_equal(calibrated.centroids, lib.centroids)
    for v in sig.training_visits(s, workers=1):
        assert calibrated.classify(v.features).recognised, v.fault


def test_library_from_a_small_fleet_and_the_engine_finds_it(tmp_path, monkeypatch):
    """Two classes at one joint from one robot: the library names the joint, the centroids
    are unit vectors, and library_for finds the file by the model's name in
    $JOINTSCOPE_SIGNATURES (not a file named for another model)."""
    s = small(friction_shares={"high": 0.1}, backlash_shares={"high": 1.0})
    lib = sig.train_library(s, workers=1)
    assert lib.model == "ur5" and set(lib.faults) == {"wrist_1_joint_friction",
                                                     "wrist_1_joint_backlash"}
    assert set(lib.joints) == {"wrist_1_joint"} and set(lib.kinds) == {"friction", "backlash"}
    np.testing.assert_allclose(np.linalg.norm(lib.centroids, axis=1), 1.0)
    assert lib.sensors == tuple("ABCDEF")
    spec = s.robot_spec(0)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "home"))
    monkeypatch.setenv(sig.LIBRARY_PATH_ENV, str(tmp_path))
    assert sig.library_for(spec) is None
    lib.save(tmp_path / "ur5.signatures.npz")
    found = sig.library_for(spec)
    assert found is not None and found.faults == lib.faults
    np.testing.assert_array_equal(found.centroids, lib.centroids)
    other = spec.__class__.from_dict({**spec.to_dict(), "model": "ur10"})
    assert sig.library_for(other) is None
    (tmp_path / "ur10.signatures.npz").write_bytes(lib.to_bytes())  # made for the ur5
    assert sig.library_for(other) is None
    (tmp_path / "ur5.signatures.npz").write_bytes(b"not a library")
    from jointscope.errors import StoreError

    with pytest.raises(StoreError, match="corrupt"):
        sig.library_for(spec)


def test_a_library_of_the_controller_signals_beside_the_accelerometers(tmp_path, monkeypatch):
    """`signatures build --sensors controller` makes a second library of a model; the
    engine gives each robot the one whose sensors it has, with the size relations fitted on
    that library's own centroids."""
    shares = {"friction_shares": {"moderate": 0.05, "high": 0.1},
              "backlash_shares": {"moderate": 0.5, "high": 1.0}}
    ctrl = small(response_set="controller", **shares)
    lib = sig.train_library(ctrl, workers=1, sizes=True)
    joints = ctrl.robot.joint_names
    assert set(lib.sensors) == {f"{p}_{j}" for j in joints for p in ("enc", "vel", "tau")}
    assert lib.sizes is not None and set(lib.sizes.relations) == set(lib.faults)
    accel = sig.train_library(small(**shares), workers=1)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "home"))
    monkeypatch.setenv(sig.LIBRARY_PATH_ENV, str(tmp_path))
    assert sig.library_file_name("ur5", "controller") == "ur5.controller.signatures.npz"
    lib.save(tmp_path / sig.library_file_name("ur5", "controller"))
    accel.save(tmp_path / sig.library_file_name("ur5"))
    from jointscope.monitor.quantify import sizes_for

    sensorless, with_accelerometers = ctrl.robot_spec(0), small().robot_spec(0)
    assert sig.library_for(sensorless).sensors == lib.sensors
    assert sizes_for(sensorless) == lib.sizes
    assert sig.library_for(with_accelerometers).sensors == tuple("ABCDEF")
    assert sizes_for(with_accelerometers) is None  # that library was made without sizes
    both = small(response_set="both").robot_spec(0)
    assert sig.library_for(both).sensors == tuple("ABCDEF")  # the accelerometers' first


def _run(*args, env=None):
    from typer.testing import CliRunner

    from jointscope.cli import app

    return CliRunner().invoke(app, list(args), env={"COLUMNS": "200", **(env or {})})


def test_signatures_build_writes_the_library_beside_the_spec(tmp_path):
    import shutil

    for name in ("ur5.toml", "ur5.drives.toml"):
        shutil.copy(UR5.with_name(name), tmp_path / name)
    text = (tmp_path / "ur5.drives.toml").read_text()
    urdf = (UR5.parent / "../../tests/data/urdf/ur5_robot.urdf").resolve()
    (tmp_path / "ur5.drives.toml").write_text(text.replace(
        'urdf = "../../tests/data/urdf/ur5_robot.urdf"', f'urdf = "{urdf}"'))
    spec = tmp_path / "ur5.toml"
    home = tmp_path / "home"
    res = _run("signatures", "build", str(spec), "--robots", "1", "--joints", "wrist_3_joint",
               "--posture", ",".join(f"{v:g}" for v in UPRIGHT), "--install", "--json",
               env={"XDG_DATA_HOME": str(home)})
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["library"] == str(tmp_path / "ur5.signatures.npz")
    # The faults' fleet, then its robot's baselines and two non-fault changes again.
    assert out["tests"] == 1 * 1 * (5 + 6) + 1 * 1 * (5 + 2) and len(out["classes"]) == 2
    assert 0.5 <= out["recognised"] < 1
    assert out["sensor_set"] == "accelerometers" and out["size_relations"] == 2
    assert out["size_scatter"] == 0.2
    lib = sig.read_library(tmp_path / "ur5.signatures.npz")
    assert lib.excitations == ("wrist_3_joint",)
    assert (home / "jointscope" / "signatures" / "ur5.signatures.npz").exists()
    res = _run("signatures", "build", str(spec), "--robots", "1")
    assert res.exit_code == 2 and "--force" in res.output
    # The model's second library, of the controller's signals, beside the first.
    res = _run("signatures", "build", str(spec), "--robots", "1", "--joints", "wrist_3_joint",
               "--posture", ",".join(f"{v:g}" for v in UPRIGHT), "--sensors", "controller",
               "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["library"] == str(tmp_path / "ur5.controller.signatures.npz")
    assert out["sensor_set"] == "controller" and out["size_relations"] == 2
    assert all(s.split("_", 1)[0] in ("enc", "vel", "tau") for s in out["sensors"])


def test_signatures_build_scatters_training_sizes_as_the_size_relations_expect():
    import inspect

    from jointscope.cli.design import signatures_build
    from jointscope.monitor.quantify import TRAINING_SIZE_SCATTER

    default = inspect.signature(signatures_build).parameters["size_scatter"].default
    assert default == TRAINING_SIZE_SCATTER == 0.2


@pytest.mark.parametrize("args, message", [
    (["nothere.toml"], "no robot spec"),
    ([str(ROOT / "examples" / "robot_twin.toml")], "no drive file"),
    ([str(UR5), "--joints", "knee"], "has no joint 'knee'"),
    ([str(UR5), "--sensors", "imu"], "--sensors must be one of accelerometers, controller"),
    ([str(UR5), "--size-scatter", "2"], "--size-scatter"),
])
def test_signatures_build_errors_are_one_line(args, message):
    res = _run("signatures", "build", *args)
    assert res.exit_code == 2, res.output
    assert message in res.output and len(res.output.strip().splitlines()) == 1
