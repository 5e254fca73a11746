"""Controller logs: a ROS 2 MCAP of JointState messages read with the preset, a UR RTDE CSV
and the generic joint CSV, through the readers and ``jointscope analyze`` / ``ingest``."""

import json

import numpy as np
import pytest

from jointscope import io
from jointscope.errors import ConfigError, FormatError
from tests.test_cli import run

FS = 125.0


def spec_toml(robot_id, joints, prefixes=("enc", "vel", "eff")):
    """A robot spec with the controller's signals of every joint as its sensors."""
    kinds = {"enc": "encoder", "vel": "velocity", "eff": "effort"}
    lines = [f'id = "{robot_id}"', 'model = "test-arm"']
    for j in joints:
        lines += ["[[joints]]", f'name = "{j}"']
    for j in joints:
        for p in prefixes:
            lines += [f"[sensors.{p}_{j}]", f'joint = "{j}"', f'kind = "{kinds[p]}"']
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def twin_test():
    """A two-link twin test with the controller's signals as responses."""
    from jointscope.sim.scenario import Scenario

    return Scenario(seed=5).with_overrides({"test.sensors": "controller",
                                            "test.excited": "elbow"}).simulate()


# -- ROS 2 MCAP, JointState --------------------------------------------------------------------

mcap_writer = pytest.importorskip("mcap_ros2.writer", reason="MCAP needs the 'io' extra")
from tests.io.test_mcap import FLOAT, JOINTS, stamp  # noqa: E402


def write_joint_states(path, rec, *, command_topic="/jointscope/velocity_command",
                       names=("shoulder", "elbow"), effort=True):
    """The twin's test as a robot running ROS 2 logs it: the command on its topic, every
    joint's encoder, velocity and effort in one JointState message per control tick."""
    t0 = 1_700_000_000.0
    with open(path, "wb") as fh:
        w = mcap_writer.Writer(fh)
        s_js = w.register_msgdef("sensor_msgs/msg/JointState", JOINTS)
        s_f = w.register_msgdef("std_msgs/msg/Float64", FLOAT)
        u = rec.samples("u")
        # Message names in another order than the joints' chain: the preset goes by name.
        order = list(reversed(names))
        for k in range(rec.n_samples):
            t = t0 + k / FS
            w.write_message(command_topic, s_f, {"data": float(u[k])}, log_time=int(t * 1e9))
            w.write_message("/joint_states", s_js, {
                "header": {"stamp": stamp(t), "frame_id": ""}, "name": order,
                "position": [float(rec.samples(f"enc_{j}")[k]) for j in order],
                "velocity": [float(rec.samples(f"vel_{j}")[k]) for j in order],
                "effort": ([float(rec.samples(f"eff_{j}")[k]) for j in order]
                           if effort else [])},
                log_time=int(t * 1e9))
        w.finish()


def test_preset_maps_every_joint_of_the_joint_states(tmp_path, twin_test):
    path = tmp_path / "test.mcap"
    write_joint_states(path, twin_test)
    rec = io.read(path, mapping="ros2-joint-states", sample_rate=FS)
    # In the messages' order of joints (elbow first here), values looked up by name.
    assert rec.names == ["u", "enc_elbow", "enc_shoulder", "vel_elbow", "vel_shoulder",
                         "eff_elbow", "eff_shoulder"]
    assert [c.quantity for c in rec.channels[1:]] == (
        ["angle"] * 2 + ["angular_velocity"] * 2 + ["effort"] * 2)
    assert rec.channel("u").role == "excitation"
    assert {c.role for c in rec.channels[1:]} == {"response"}
    # Resampled at the message stamps (float64 seconds since 1970: 0.24 µs apart), so equal
    # to the interpolation of a 0.24 µs shift: 2e-4 of full scale at the 60 Hz top.
    n = rec.n_samples
    assert n >= twin_test.n_samples - 1
    for name in rec.names:
        np.testing.assert_allclose(rec.samples(name), twin_test.samples(name)[:n],
                                   atol=2e-4 * np.abs(twin_test.samples(name)).max())


def test_preset_with_its_own_excitation_topic_and_no_efforts(tmp_path, twin_test):
    path = tmp_path / "test.mcap"
    write_joint_states(path, twin_test, command_topic="/fwd/commands", effort=False)
    rec = io.read(path, mapping={"preset": "ros2-joint-states", "cmd": {
        "topic": "/fwd/commands", "field": "data", "role": "excitation",
        "quantity": "velocity_command"}}, sample_rate=FS)
    assert rec.names == ["enc_elbow", "enc_shoulder", "vel_elbow", "vel_shoulder", "cmd"]
    with pytest.raises(FormatError, match="no topics /jointscope/velocity_command"):
        io.read(path, mapping="ros2-joint-states")


@pytest.mark.parametrize(("mapping", "error", "match"), [
    ("ros2-joints", ConfigError, "a table of channels or a preset's name "
                                 r"\(ros2-joint-states\), got 'ros2-joints'"),
    ({"preset": "joints"}, ConfigError, "unknown mapping preset 'joints'"),
    ({"preset": "ros2-joint-states", "joint_states_topic": 5}, ConfigError,
     "joint_states_topic must be a topic name"),
    ({"preset": "ros2-joint-states", "joint_states_topic": "/js"}, FormatError,
     "no messages on topic /js"),
    ({"a": {"topic": "/joint_states", "field": "position", "joint": "knee"}}, FormatError,
     "no numeric field 'position' of joint 'knee'"),
    ({"a": {"topic": "/joint_states", "field": "position", "joint": "elbow", "index": 0}},
     ConfigError, "index or joint, not both"),
    ({"a": {"topic": "/joint_states", "field": "position", "joint": ""}}, ConfigError,
     "joint must be a joint name"),
])
def test_preset_and_joint_errors(tmp_path, twin_test, mapping, error, match):
    path = tmp_path / "test.mcap"
    write_joint_states(path, twin_test)
    with pytest.raises(error, match=match):
        io.read(path, mapping=mapping, sample_rate=FS)


def test_cli_analyze_and_ingest_an_mcap_with_the_preset(tmp_path, twin_test):
    path = tmp_path / "test.mcap"
    write_joint_states(path, twin_test)
    res = run("analyze", str(path), "--mapping", "ros2-joint-states", "--sample-rate", "125",
              "--json")
    assert res.returncode == 0, res.stderr
    channels = json.loads(res.stdout)["channels"]
    assert set(channels) == {f"{p}_{j}" for p in ("enc", "vel", "eff")
                             for j in ("shoulder", "elbow")}
    assert channels["vel_elbow"]["mean_coherence"] > 0.9
    db = ["--db", f"sqlite:///{tmp_path / 'm.db'}"]
    spec = tmp_path / "robot.toml"
    spec.write_text(spec_toml("arm-7", ["shoulder", "elbow"]))
    assert run("db", "upgrade", *db).returncode == 0
    assert run("robot", "add", str(spec), *db).returncode == 0
    res = run("ingest", str(path), "--mapping", "ros2-joint-states", "--sample-rate", "125",
              "--robot", "arm-7", "--excited-joint", "elbow", "--posture", "0",
              "--recorded-at", "2026-05-04T10:00:00+00:00", "--json", *db)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.splitlines()[0])["test"] == 1
    from jointscope.monitor import service

    store = service.open_store(db[1])
    forms = {s: service.spectra(store, 1, s).form
             for s in ("enc_elbow", "vel_elbow", "eff_elbow")}
    assert forms == {"enc_elbow": "receptance", "vel_elbow": "mobility",
                     "eff_elbow": "inertance"}
    res = run("analyze", str(path), "--mapping", "ros2-joint-state", *db[:0])
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


# -- UR RTDE CSV and the generic layout ---------------------------------------------------------

UR = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
      "wrist_2_joint", "wrist_3_joint")


@pytest.fixture(scope="module")
def ur5_test():
    pytest.importorskip("pinocchio")
    from pathlib import Path

    from jointscope.signal import sweep
    from jointscope.sim.serial import simulate
    from jointscope.sim.urdf import load_robot

    robot = load_robot(Path(__file__).resolve().parents[2] / "examples/robots/ur5.toml")
    u = sweep(FS, 30.0, f_low=0.0, f_high=60.0, amplitude=0.04, mode="up-down",
              cycles=4250 / FS / 30.0)
    return simulate(robot, "elbow_joint", u, seed=2, responses="controller",
                    recorded_at="2026-01-05T08:00:00+00:00")


def write_rtde(path, rec, *, delimiter=" ", torque_constant=10.0, gap_at=None):
    """The UR5 twin's test as UR's RTDE recorder writes it: a header of field names
    (vectors as name_0 … name_5), one row per 8 ms tick, columns jointscope leaves out."""
    cols = {"timestamp": 1234.5 + np.arange(rec.n_samples) / FS}
    for k, j in enumerate(UR):
        cols[f"target_q_{k}"] = rec.samples(f"enc_{j}") * 0
    for stem, prefix, scale in (("actual_q", "enc", 1.0), ("actual_qd", "vel", 1.0),
                                ("actual_current", "tau", 1 / torque_constant)):
        for k, j in enumerate(UR):
            cols[f"{stem}_{k}"] = rec.samples(f"{prefix}_{j}") * scale
    for k, j in enumerate(UR):
        cols[f"target_qd_{k}"] = rec.samples("u") if j == "elbow_joint" else np.zeros(
            rec.n_samples)
    cols["robot_mode"] = np.full(rec.n_samples, 7.0)
    if gap_at is not None:
        cols["timestamp"][gap_at:] += 2 / FS
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=delimiter, header=delimiter.join(cols), comments="",
               fmt="%.17g")


def test_rtde_log_is_recognised_by_its_columns(tmp_path, ur5_test):
    path = tmp_path / "rtde.csv"
    write_rtde(path, ur5_test)
    rec = io.read(path)
    assert rec.sample_rate == pytest.approx(FS)
    assert rec.metadata["excited_joint"] == "elbow_joint"
    assert rec.metadata["layout"] == "rtde"
    assert rec.names == ["u"] + [f"{p}_{j}" for j in UR for p in ("enc", "vel", "eff")]
    assert rec.channel("eff_elbow_joint").quantity == "current"
    assert rec.channel("eff_elbow_joint").unit == "A"
    np.testing.assert_allclose(rec.samples("eff_elbow_joint"),
                               ur5_test.samples("tau_elbow_joint") / 10.0)
    write_rtde(path, ur5_test, delimiter=",")
    assert io.read(path).names == rec.names
    write_rtde(path, ur5_test, gap_at=1000)
    with pytest.raises(FormatError, match=r"1 gaps in its time column.*samples were dropped"):
        io.read(path)
    # With roles it is a plain table again.
    assert io.read(path, sample_rate=FS, roles=["excitation"] + ["response"] * 31).names[
        1] == "target_q_0"


def test_cli_analyze_and_ingest_an_rtde_log(tmp_path, ur5_test):
    path = tmp_path / "rtde.csv"
    write_rtde(path, ur5_test)
    # --plan gives no sample rate to a log with its own time column.
    plan = tmp_path / "plan.toml"
    plan.write_text("sample_rate = 125.0\n")
    res = run("analyze", str(path), "--plan", str(plan), "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert data["sample_rate"] == pytest.approx(FS)
    assert data["channels"]["eff_elbow_joint"]["mean_coherence"] > 0.9
    db = ["--db", f"sqlite:///{tmp_path / 'm.db'}"]
    spec = tmp_path / "ur5.toml"
    spec.write_text(spec_toml("ur5-7", UR))
    assert run("db", "upgrade", *db).returncode == 0
    assert run("robot", "add", str(spec), *db).returncode == 0
    res = run("ingest", str(path), "--robot", "ur5-7", "--posture", "0",
              "--recorded-at", "2026-05-04T10:00:00+00:00", "--json", *db)
    assert res.returncode == 0, res.stderr
    res = run("status", "--robot", "ur5-7", "--json", *db)
    assert json.loads(res.stdout)["robots"][0]["excited_joint"] == "elbow_joint"


def test_generic_joint_csv(tmp_path, twin_test):
    path = tmp_path / "log.csv"
    cols = {"time": np.arange(twin_test.n_samples) / FS,
            "command_shoulder": np.zeros(twin_test.n_samples),
            "command_elbow": twin_test.samples("u")}
    for stem, prefix in (("position", "enc"), ("velocity", "vel"), ("effort", "eff")):
        for j in ("shoulder", "elbow"):
            cols[f"{stem}_{j}"] = twin_test.samples(f"{prefix}_{j}")
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",",
               header=",".join(cols), comments="", fmt="%.17g")
    rec = io.read(path)
    assert rec.metadata["excited_joint"] == "elbow" and rec.metadata["layout"] == "generic"
    assert rec.names == ["u", "enc_shoulder", "vel_shoulder", "eff_shoulder", "enc_elbow",
                         "vel_elbow", "eff_elbow"]
    for name in rec.names:
        np.testing.assert_array_equal(rec.samples(name), twin_test.samples(name))
    # Two varying commands: which joint was excited is unknown.
    cols["command_shoulder"] = cols["command_elbow"]
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",",
               header=",".join(cols), comments="", fmt="%.17g")
    with pytest.raises(FormatError, match="commands of several joints vary"):
        io.read(path)
    res = run("analyze", str(path))
    assert res.returncode == 2 and "several joints vary" in res.stderr


def test_a_bag_with_the_presets_topics_needs_no_mapping(tmp_path, twin_test):
    """The JointState topic and the command topic of the preset: read without a mapping
    (as the service does with an upload), the same recording as with the preset; a bag
    with another command topic still asks for its mapping."""
    from jointscope.io.mcap_ros2 import recognised_preset

    path = tmp_path / "test.mcap"
    write_joint_states(path, twin_test)
    assert recognised_preset(path) == "ros2-joint-states"
    plain = io.read(path, sample_rate=FS)
    preset = io.read(path, mapping="ros2-joint-states", sample_rate=FS)
    assert plain.names == preset.names
    np.testing.assert_array_equal(plain.data, preset.data)
    untrusted = io.read_untrusted(path, sample_rate=FS)
    np.testing.assert_array_equal(untrusted.data, preset.data)
    other = tmp_path / "other.mcap"
    write_joint_states(other, twin_test, command_topic="/fwd/commands")
    assert recognised_preset(other) is None
    with pytest.raises(ConfigError, match="give the topic-to-channel mapping"):
        io.read(other, sample_rate=FS)
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\0" * 40)
    assert recognised_preset(tmp_path / "junk.mcap") is None
