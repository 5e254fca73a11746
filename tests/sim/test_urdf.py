"""Robot spec and drive file from a URDF (sim/urdf.py) and `jointscope robot init`."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from typer.testing import CliRunner  # noqa: E402

from jointscope.cli import app  # noqa: E402
from jointscope.config import build  # noqa: E402
from jointscope.errors import ConfigError  # noqa: E402
from jointscope.robot import RobotSpec  # noqa: E402
from jointscope.sim.urdf import (  # noqa: E402
    CLASSES,
    DriveFile,
    default_drive,
    drives_path,
    load_robot,
    read_chain,
    robot_from_data,
    spec_from_urdf,
)

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "tests" / "data" / "urdf"
UR5, PANDA = URDF / "ur5_robot.urdf", URDF / "panda.urdf"
UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")


def small_urdf(tmp_path, *, first="continuous", branch=False) -> Path:
    """A three-link arm: a continuous (or given) joint about z, two revolute about y, and
    optionally a gripper of two prismatic fingers on the last link."""
    def link(name, mass=1.0, z=0.2):
        return (f'<link name="{name}"><inertial><origin xyz="0 0 {z}"/><mass value="{mass}"/>'
                f'<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'
                f"</inertial></link>")

    def joint(name, kind, parent, child, axis, z, limit=True):
        lim = '<limit lower="-2" upper="2" effort="40" velocity="2"/>' if limit else ""
        return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
                f"{lim}</joint>")

    parts = [link("base", 0.0), link("l1"), link("l2"), link("l3", 0.5, 0.1),
             joint("j1", first, "base", "l1", "0 0 1", 0.1, first != "continuous"),
             joint("j2", "revolute", "l1", "l2", "0 1 0", 0.3),
             joint("j3", "revolute", "l2", "l3", "0 1 0", 0.4)]
    if branch:
        parts += [link("fa", 0.05, 0.02), link("fb", 0.05, 0.02),
                  joint("fa_joint", "prismatic", "l3", "fa", "1 0 0", 0.2),
                  joint("fb_joint", "prismatic", "l3", "fb", "-1 0 0", 0.2)]
    path = tmp_path / "small.urdf"
    path.write_text('<?xml version="1.0"?><robot name="small">' + "".join(parts) + "</robot>")
    return path


# -- the chain ---------------------------------------------------------------------------------


def test_ur5_chain_runs_from_the_root_to_the_last_wrist():
    chain = read_chain(UR5)
    assert chain.joint_names == UR5_JOINTS
    assert (chain.base, chain.tip, chain.robot_name) == ("world", "wrist_3_link", "ur5")
    assert chain.link_names[0] == "shoulder_link" and chain.link_names[-1] == "wrist_3_link"
    np.testing.assert_allclose(chain.effort, [150, 150, 150, 28, 28, 28])
    assert chain.model.nv == 6


def test_panda_chain_stops_where_the_fingers_branch_and_locks_them():
    chain = read_chain(PANDA)
    assert chain.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert (chain.base, chain.tip) == ("panda_link0", "panda_hand")
    assert chain.model.nv == 7  # the two fingers are locked, their mass rides on link 7
    full = pin.buildModelFromUrdf(str(PANDA))
    assert sum(i.mass for i in chain.model.inertias) == pytest.approx(
        sum(i.mass for i in full.inertias))
    assert chain.reference_posture()[3] == pytest.approx(0.5 * (-3.0718 - 0.0698))


@pytest.mark.parametrize("urdf", [UR5, PANDA], ids=["ur5", "panda"])
def test_a_tip_mass_adds_a_point_mass_inertia_and_weight(urdf):
    """A point mass m at the tip's origin: ΔM = m·JᵀJ and Δg = m·Jᵀ(−g) with J that
    point's linear Jacobian (world frame), to 1e-9; the moving mass grows by m."""
    chain = read_chain(urdf)
    q = chain.reference_posture() + 0.3
    q = np.clip(q, chain.lower, chain.upper)
    m = 1.7
    heavy = chain.with_tip_mass(m)
    J_lin, _, R = chain.point_jacobian(chain.tip, (0.0, 0.0, 0.0), q)
    J = R @ J_lin
    np.testing.assert_allclose(heavy.mass_matrix(q) - chain.mass_matrix(q), m * J.T @ J,
                               atol=1e-9)
    g_world = np.array(chain.model.gravity.linear)
    np.testing.assert_allclose(heavy.gravity(q) - chain.gravity(q), -m * J.T @ g_world,
                               atol=1e-9)
    assert heavy.moving_mass == pytest.approx(chain.moving_mass + m)
    assert chain.with_tip_mass(m).model is not chain.model  # the original is untouched
    # The base's own links ride on the universe body: not moved by any joint.
    assert chain.moving_mass == pytest.approx(sum(i.mass for i in chain.model.inertias)
                                              - chain.model.inertias[0].mass)


def test_a_scaled_link_scales_its_share_of_the_mass_matrix():
    """The mass matrix is linear in a body's inertia: M(f) − M(1) = (f − 1)(M(1) − M(0))."""
    chain = read_chain(UR5)
    q = chain.reference_posture() + 0.2
    M1 = chain.mass_matrix(q)
    M0 = chain.with_link_scaled(2, 0.0).mass_matrix(q)
    np.testing.assert_allclose(chain.with_link_scaled(2, 1.2).mass_matrix(q) - M1,
                               0.2 * (M1 - M0), atol=1e-9)
    assert np.abs(M1 - M0).max() > 0.1  # the forearm's share is not nothing
    assert chain.with_link_scaled(2, 1.2).moving_mass == pytest.approx(
        chain.moving_mass + 0.2 * chain.model.inertias[3].mass)


def test_base_and_tip_select_part_of_the_chain():
    chain = read_chain(UR5, base="upper_arm_link", tip="wrist_2_link")
    assert chain.joint_names == ("elbow_joint", "wrist_1_joint", "wrist_2_joint")
    assert read_chain(PANDA, tip="panda_link5").joint_names[-1] == "panda_joint5"


@pytest.mark.parametrize(("kw", "message"), [
    ({"base": "wrist_2_link", "tip": "upper_arm_link"}, "does not lie distal"),
    ({"tip": "no_such_link"}, "no link 'no_such_link'"),
    ({"base": "wrist_3_link"}, "no movable joint"),
])
def test_bad_chain_ends_are_config_errors(kw, message):
    with pytest.raises(ConfigError, match=message):
        read_chain(UR5, **kw)


def test_a_prismatic_joint_in_the_chain_is_refused(tmp_path):
    path = small_urdf(tmp_path, branch=True)
    assert read_chain(path).joint_names == ("j1", "j2", "j3")  # fingers branch: tip l3
    with pytest.raises(ConfigError, match="revolute and continuous joints only"):
        read_chain(path, tip="fa")


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        read_chain(tmp_path / "none.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ConfigError, match="not a URDF"):
        read_chain(bad)


def test_continuous_joint_is_an_angle_without_limits(tmp_path):
    chain = read_chain(small_urdf(tmp_path))
    assert chain.model.nq == 4 and chain.model.nv == 3  # (cos, sin) for j1
    assert math.isinf(chain.lower[0]) and chain.reference_posture()[0] == 0.0
    q = chain.configuration([0.3, 0.1, -0.2])
    np.testing.assert_allclose(q, [math.cos(0.3), math.sin(0.3), 0.1, -0.2])
    with pytest.raises(ConfigError, match="outside its limits"):
        chain.check_posture([10.0, 3.0, 0.0])


# -- drives ------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ["cobot", "industrial"])
def test_default_drive_follows_its_class_rules(cls):
    d, c = default_drive(cls, 150.0, 2.0), CLASSES[cls]
    assert d.rated_torque == c.rated_fraction * 150.0 and d.torque_limit == 150.0
    assert d.gear_stiffness == pytest.approx(c.stiffness_per_torque * d.rated_torque)
    assert d.coulomb_friction == pytest.approx(c.coulomb_fraction * d.rated_torque)
    assert d.motor_inertia * d.gear_ratio == pytest.approx(
        c.motor_inertia_per_torque * d.rated_torque)
    jr = d.reflected_inertia
    j_eff = jr * 2.0 / (jr + 2.0)
    assert d.gear_damping / (2 * math.sqrt(d.gear_stiffness * j_eff)) == pytest.approx(
        c.gear_damping_ratio)
    assert d.kv == pytest.approx(c.velocity_loop_factor * math.sqrt(d.gear_stiffness * jr))
    outer = min(d.kv / (jr + 2.0), math.sqrt(d.gear_stiffness / 2.0)) / 4
    assert d.kp == pytest.approx(outer) and d.ki == pytest.approx(d.kv * outer)
    assert d.backlash == c.backlash


def test_industrial_drives_are_stiffer_than_cobot_drives():
    cobot, ind = default_drive("cobot", 100, 1.0), default_drive("industrial", 100, 1.0)
    assert ind.gear_stiffness > cobot.gear_stiffness and ind.backlash > 0 == cobot.backlash


def test_urdf_without_effort_limits_gets_torques_from_gravity(tmp_path):
    text = small_urdf(tmp_path, first="revolute").read_text().replace('effort="40"',
                                                                        'effort="0"')
    path = tmp_path / "noeffort.urdf"
    path.write_text(text)
    made = spec_from_urdf(path, "r")
    chain = made.chain
    g = np.abs(chain.gravity(np.zeros(3)))
    limits = [made.drives["drives"][j]["torque_limit"] for j in chain.joint_names]
    np.testing.assert_allclose(limits, np.maximum(4 * g, 1.0), rtol=1e-5)


# -- spec and drive file -----------------------------------------------------------------------


@pytest.mark.parametrize("urdf", [UR5, PANDA])
def test_spec_and_drive_file_round_trip_through_toml(urdf, tmp_path):
    made = spec_from_urdf(urdf, "r-1", robot_class="industrial")
    spec = RobotSpec.from_dict(tomllib.loads(made.spec_toml()))
    assert spec == made.robot_spec()
    assert tuple(spec.joint_names) == made.chain.joint_names
    assert [s.link for s in spec.sensors] == list(range(1, made.chain.n + 1))
    assert build(DriveFile, tomllib.loads(made.drives_toml()), "x") == made.drive_file()
    spec_path, side = made.write(tmp_path / "robot.toml")
    assert side == drives_path(spec_path) == tmp_path / "robot.drives.toml"
    robot = load_robot(spec_path)
    assert robot.spec == spec and robot.robot_class == "industrial"
    assert [s.name for s in robot.sites] == spec.sensor_names
    for k, joint in enumerate(robot.joint_names):
        assert robot.drives[k].gear_stiffness == made.drives["drives"][joint]["gear_stiffness"]


@pytest.mark.parametrize("urdf", [UR5, PANDA])
def test_suggested_sensors_sit_off_their_joint_axis_and_see_it(urdf):
    made = spec_from_urdf(urdf, "r")
    chain, angles = made.chain, made.chain.reference_posture()
    for k, (name, site) in enumerate(made.drives["sensors"].items()):
        assert site["link"] == chain.link_names[k]
        J_lin, J_ang, _ = chain.point_jacobian(site["link"], site["offset"], angles)
        axis = np.array(site["axis"])
        assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-6)
        assert np.all(J_lin[:, k + 1:] == 0)  # a link is moved by the joints before it
        own = J_ang[:, k] / np.linalg.norm(J_ang[:, k])
        r = np.array(site["offset"])
        assert np.linalg.norm(r - own * (own @ r)) >= 0.02 - 1e-9, name
        # The sensor's axis responds to the joints that move it.
        assert np.linalg.norm(axis @ J_lin[:, : k + 1]) > 0.3 * np.linalg.norm(J_lin), name
        assert made.spec["sensors"][name]["position"] == pytest.approx(np.linalg.norm(r),
                                                                       abs=1e-6)


@pytest.mark.parametrize(("name", "urdf", "rid"), [("ur5", UR5, "ur5-1"),
                                                    ("panda", PANDA, "panda-1")])
def test_the_examples_are_what_robot_init_writes(name, urdf, rid):
    spec = ROOT / "examples" / "robots" / f"{name}.toml"
    side = drives_path(spec)
    made = spec_from_urdf(urdf, rid)
    assert spec.read_text() == made.spec_toml()
    assert side.read_text() == made.drives_toml(f"../../tests/data/urdf/{urdf.name}")
    robot = load_robot(spec)
    assert robot.chain.joint_names == made.chain.joint_names


# -- the loader checks the spec against the URDF -------------------------------------------


def _pair():
    made = spec_from_urdf(UR5, "r")
    return made.spec, made.drives


def _check(spec, drives, message):
    with pytest.raises(ConfigError, match=message):
        robot_from_data(spec, drives)


def test_loader_refuses_a_joint_the_urdf_does_not_have():
    spec, drives = _pair()
    spec = {**spec, "joints": [{"name": "shoulder_pan"}, *spec["joints"][1:]]}
    _check(spec, drives, "'shoulder_pan' is not a movable joint of ur5_robot.urdf")


def test_loader_refuses_joints_out_of_order_or_with_a_gap():
    spec, drives = _pair()
    joints = spec["joints"]
    swapped = {**spec, "joints": [joints[1], joints[0], *joints[2:]]}
    _check(swapped, drives, "serial chain world → wrist_3_link")
    gap = {**spec, "joints": [j for j in joints if j["name"] != "elbow_joint"],
           "sensors": {k: v for k, v in spec["sensors"].items() if v["link"] <= 5}}
    _check(gap, drives, "serial chain")


def test_loader_refuses_sensor_links_that_are_wrong_or_unknown():
    spec, drives = _pair()
    moved = {**drives, "sensors": {**drives["sensors"],
                                   "B": {**drives["sensors"]["B"], "link": "forearm_link"}}}
    _check(spec, moved, "moved by joint 'elbow_joint' \\(link 3\\), the spec says link 2")
    unknown = {**drives, "sensors": {**drives["sensors"],
                                     "B": {**drives["sensors"]["B"], "link": "arm"}}}
    _check(spec, unknown, "link 'arm' is not a link")
    base = {**drives, "sensors": {**drives["sensors"],
                                  "A": {**drives["sensors"]["A"], "link": "base_link"}}}
    _check(spec, base, "does not move with the chain")
    missing = {**drives, "sensors": {k: v for k, v in drives["sensors"].items() if k != "C"}}
    _check(spec, missing, r"no \[sensors.C\]")


def test_loader_refuses_missing_or_extra_drives_and_unknown_keys():
    spec, drives = _pair()
    less = {**drives, "drives": {k: v for k, v in drives["drives"].items()
                                 if k != "wrist_1_joint"}}
    _check(spec, less, r"no \[drives.wrist_1_joint\]")
    more = {**drives, "drives": {**drives["drives"], "finger": drives["drives"]["elbow_joint"]}}
    _check(spec, more, "'drives.finger': no such joint")
    typo = {**drives, "drives": {**drives["drives"], "elbow_joint": {
        **drives["drives"]["elbow_joint"], "gear_stifness": 1.0}}}
    _check(spec, typo, "unknown drive file key 'drives.elbow_joint.gear_stifness'")
    negative = {**drives, "drives": {**drives["drives"], "elbow_joint": {
        **drives["drives"]["elbow_joint"], "gear_stiffness": -1.0}}}
    _check(spec, negative, "'gear_stiffness' must be positive")


def test_load_robot_names_the_files(tmp_path):
    made = spec_from_urdf(UR5, "r")
    spec_path, side = made.write(tmp_path / "r.toml")
    side.unlink()
    with pytest.raises(ConfigError, match="drive file not found"):
        load_robot(spec_path)
    made.write(spec_path)
    text = side.read_text().replace('tip = "wrist_3_link"', 'tip = "wrist_2_link"')
    side.write_text(text)
    with pytest.raises(ConfigError, match=r"r.toml with r.drives.toml: the joints must be"):
        load_robot(spec_path)


# -- robot init ------------------------------------------------------------------------------


def test_robot_init_writes_the_spec_and_its_drive_file(tmp_path):
    out = tmp_path / "cell" / "panda.toml"
    out.parent.mkdir()
    args = ["robot", "init", "--urdf", str(PANDA), "--id", "lab-panda", "--class",
            "industrial", "--tip", "panda_link7", "-o", str(out)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "7 joints panda_link0 → panda_link7" in res.stdout
    robot = load_robot(out)
    assert robot.spec.id == "lab-panda" and robot.robot_class == "industrial"
    side = tomllib.loads((tmp_path / "cell" / "panda.drives.toml").read_text())
    assert not Path(side["urdf"]).is_absolute()
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 2 and "give --force" in again.stderr
    assert CliRunner().invoke(app, [*args, "--force", "--json"]).exit_code == 0


@pytest.mark.parametrize(("extra", "message"), [
    (["--class", "toy"], "robot class must be one of cobot, industrial"),
    (["--tip", "nowhere"], "no link 'nowhere'"),
])
def test_robot_init_errors_are_one_line(tmp_path, extra, message):
    res = CliRunner().invoke(app, ["robot", "init", "--urdf", str(UR5), "--id", "r", "-o",
                                   str(tmp_path / "r.toml"), *extra])
    assert res.exit_code == 2
    assert res.stderr.startswith("error: ") and message in res.stderr
    assert res.stderr.count("\n") == 1
