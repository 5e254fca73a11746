"""The built-in two-link twin as a URDF (tests/data/twin-2link.urdf with twin-2link.toml and
twin-2link.drives.toml) in the generic serial twin, against the built-in twin's linear model.

Compared: the linear FRFs (gear engaged, friction viscous only) from the excited joint's
command to accelerometers A–D through their sensor chain, sampled at the control rate —
:func:`jointscope.sim.twin.linear_frf` [V/V] and
:meth:`jointscope.sim.serial.SerialModel.sampled_frf` [V/(rad/s)] × the twin's command gain
[(rad/s)/V] — on the plan's lines (df = 125/512 Hz) from df to 49.8 Hz, at elbow angle 0,
as max |20 log10(|H_serial| / |H_twin|)| per excitation and sensor. No lines are left out.

The two differ by far more than 1 dB (:data:`AS_IS`), and the causes are modelling
differences the URDF and the generic drive model cannot express:

1. the twin's links bend (three assumed modes each, resonances across the band); a URDF's
   links are rigid bodies — the dominant difference, 10–24 dB;
2. the elbow's armature inductance (L/R = 1 ms, a lag of 17° at 50 Hz): the generic motor
   is a torque source;
3. the twin holds the other joint by a PID in the test controller, sampled at 125 Hz (its
   held-and-delayed command, its backward-difference D); the generic drive's loops are
   continuous (they run at kilohertz in a real drive);
4. that PID's I and D terms: the generic held joint has only a P position loop inside its
   velocity loop, and a drive file has one set of gains per joint, for its excited and its
   held role alike (:func:`held_gains` gives the held role exactly, continuous).

:func:`difference` removes them: with all four removed the two agree within 0.3 dB (at
2 kHz; 0.11 dB at 8 kHz: the rest is the PID's sampling, the rotor's coupling to link 1
that the generic model leaves out, and the shoulder's stiff stand-in gear); each put back
alone gives the figures in :data:`CAUSES`.
"""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from jointscope.config import read_toml  # noqa: E402
from jointscope.sim.arm import THETA1, THETA2, ArmParams  # noqa: E402
from jointscope.sim.arm import build_model as arm_model  # noqa: E402
from jointscope.sim.serial import build_model  # noqa: E402
from jointscope.sim.twin import JOINTS, Test, linear_frf  # noqa: E402
from jointscope.sim.urdf import load_robot, robot_from_data  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data"
SPEC = DATA / "twin-2link.toml"
PARAMS = ArmParams()
FS = 125.0
LINES = np.arange(1, int(50.0 / (FS / 512)) + 1) * FS / 512  # df .. 49.8 Hz


def command_gain(joint: str, params: ArmParams = PARAMS) -> float:
    """The joint speed the twin's command of 1 V asks for [(rad/s)/V] (without the elbow
    armature's inductance): k_cmd for the shoulder; K_amp k_cmd / (K_amp k_tach + K_b) / N
    for the elbow."""
    if joint == "shoulder":
        return params.shoulder.command_gain
    e = params.elbow
    return (e.amplifier_gain * e.command_gain / (e.amplifier_gain * e.tach_gain + e.back_emf)
            / e.gear_ratio)


def velocity_gain(joint: str, params: ArmParams = PARAMS) -> float:
    """The drive's velocity-loop gain at the joint [N·m·s/rad]: K for the shoulder;
    K_i (K_amp k_tach + K_b) / R × N² for the elbow."""
    if joint == "shoulder":
        return params.shoulder.velocity_gain
    e = params.elbow
    return (e.torque_constant * (e.amplifier_gain * e.tach_gain + e.back_emf) / e.resistance
            * e.gear_ratio**2)


def held_gains(joint: str, params: ArmParams = PARAMS) -> tuple[float, float, float]:
    """(kv, kp, ki) of the generic model that give the twin's held joint exactly its
    continuous-time PID: τ = K (g (−Kp θ − Ki ∫θ − Kd θ̇) − θ̇) against
    τ = −kv kp θ − kv θ̇ − ki kp ∫θ − ki θ, so kv = K (1 + g Kd), kv kp + ki = K g Kp and
    ki kp = K g Ki."""
    pid = params.shoulder_pid if joint == "shoulder" else params.elbow_pid
    K, g = velocity_gain(joint, params), command_gain(joint, params)
    kv = K * (1 + g * pid.kd)
    p_term, i_term = K * g * pid.kp, K * g * pid.ki
    kp = (p_term + math.sqrt(p_term**2 - 4 * kv * i_term)) / (2 * kv)
    return kv, kp, i_term / kp


def serial_robot(excited: str, matched: bool):
    """The robot of the shipped files; ``matched``: the held joint's loop gains replaced by
    :func:`held_gains` (a drive file has one set of gains per joint for both roles)."""
    if not matched:
        return load_robot(SPEC)
    spec = read_toml(SPEC, "robot")
    drives = read_toml(DATA / "twin-2link.drives.toml", "drive")
    held = JOINTS[1 - JOINTS.index(excited)]
    kv, kp, ki = held_gains(held)
    drives["drives"][held].update(kv=kv, kp=kp, ki=ki)
    return robot_from_data(spec, drives, root=DATA)


def twin_params(flexible: bool, inductance: bool) -> ArmParams:
    """The twin's parameters; links 10⁴ times stiffer (their bending modes far above the
    band) unless ``flexible``; the armature's inductance 10⁴ times smaller unless
    ``inductance``."""
    p = PARAMS
    if not flexible:
        p = dc.replace(p, link1=dc.replace(p.link1, bending_stiffness=1e4 * p.link1
                                           .bending_stiffness),
                       link2=dc.replace(p.link2, bending_stiffness=1e4 * p.link2
                                        .bending_stiffness))
    if not inductance:
        p = dc.replace(p, elbow=dc.replace(p.elbow, inductance=1e-4 * p.elbow.inductance))
    return p


def difference(excited: str, *, flexible: bool = True, inductance: bool = True,
               rate: float = FS, matched: bool = False, posture: float = 0.0) -> np.ndarray:
    """max |20 log10(|H_serial| / |H_twin|)| over :data:`LINES` per sensor A–D [dB].

    The defaults compare the shipped files with the twin as it is; each keyword removes one
    modelling difference: ``flexible=False`` the links' bending, ``inductance=False`` the
    elbow armature's lag, ``rate`` a faster control rate for both (the twin's held-joint
    PID runs at it), ``matched=True`` the held joint's PID terms (:func:`held_gains`).
    """
    params = twin_params(flexible, inductance)
    H_twin = linear_frf(params, Test(excited=excited, posture=posture, sample_rate=rate),
                        LINES)
    model = build_model(serial_robot(excited, matched), np.deg2rad([0.0, posture]))
    H_serial = model.sampled_frf(excited, LINES, rate) * command_gain(excited)
    return np.max(np.abs(20 * np.log10(np.abs(H_serial) / np.abs(H_twin))), axis=1)


def test_urdf_masses_are_the_twins():
    """The URDF's link-side mass matrix (Pinocchio's CRBA) is the twin's rigid-body one at
    two postures: the twin's M on (θ1, θ2) with the shoulder's hub inertia taken out (the
    drive's motor inertia in the drive file)."""
    robot = load_robot(SPEC)
    for phi in (0.0, 30.0):
        M_twin = arm_model(PARAMS, phi).M
        M = build_model(robot, np.deg2rad([0.0, phi])).M_links
        idx = [THETA1, THETA2]
        expect = M_twin[np.ix_(idx, idx)].copy()
        expect[0, 0] -= PARAMS.shoulder.inertia
        assert np.allclose(M, expect, rtol=1e-7, atol=1e-9), (phi, M, expect)


def test_drive_file_is_the_twins():
    """Every value of the drive file follows from ArmParams (the conversions of its header)."""
    robot = load_robot(SPEC)
    sh, el = PARAMS.shoulder, PARAMS.elbow
    d_sh, d_el = robot.drives
    assert (d_sh.gear_ratio, d_sh.motor_inertia, d_sh.kv) == (1.0, sh.inertia,
                                                               sh.velocity_gain)
    assert d_sh.viscous_friction == sh.friction.viscous
    assert d_sh.coulomb_friction == sh.friction.coulomb
    assert d_sh.torque_limit == sh.torque_limit
    N = el.gear_ratio
    assert d_el.gear_ratio == N
    assert d_el.gear_stiffness == el.contact_stiffness
    assert d_el.gear_damping == el.contact_damping
    assert d_el.motor_inertia == el.rotor_inertia
    assert d_el.kv == pytest.approx(velocity_gain("elbow"), rel=1e-12)
    assert d_el.coulomb_friction == pytest.approx(el.gear_friction.coulomb * N)
    assert d_el.stribeck_velocity == pytest.approx(el.gear_friction.stribeck_velocity / N)
    assert d_el.viscous_friction == pytest.approx(el.gear_friction.viscous * N**2)
    assert d_el.torque_limit == pytest.approx(el.torque_constant * el.voltage_limit
                                              / el.resistance * N)
    assert d_sh.kp == pytest.approx(PARAMS.shoulder_pid.kp * command_gain("shoulder"))
    assert d_el.kp == pytest.approx(PARAMS.elbow_pid.kp * command_gain("elbow"), rel=1e-5)
    for d in robot.drives:  # P-only velocity loops, as the twin's: the PI corner < 1 mHz
        assert d.ki / d.kv / (2 * math.pi) < 1e-3
    sites = [(s.link, s.offset[0]) for s in robot.sites]
    assert sites == [tuple(p) for p in PARAMS.positions]
    assert all(s.axis == (0.0, 1.0, 0.0) for s in robot.sites)  # tangential


#: The comparison asked for (the shipped files against the twin as it is), per excitation:
#: max |dB| for sensors A–D, measured, and where: link bending, which a URDF cannot carry.
AS_IS = {"shoulder": (14.7, 23.6, 20.1, 11.9), "elbow": (21.2, 19.8, 9.8, 14.3)}

#: Each cause alone (the others removed): per excitation, the largest max |dB| over A–D.
CAUSES = {
    "flexible links": ({"flexible": True}, {"shoulder": 23.3, "elbow": 20.4}),
    "elbow armature inductance": ({"inductance": True}, {"shoulder": 1.4, "elbow": 1.0}),
    "held PID sampled at 125 Hz": ({"rate": FS}, {"shoulder": 21.5, "elbow": 0.3}),
    "held PID's I and D terms": ({"matched": False}, {"shoulder": 4.4, "elbow": 0.6}),
}
REMOVED = {"flexible": False, "inductance": False, "rate": 2000.0, "matched": True}


@pytest.mark.parametrize("excited", JOINTS)
def test_as_is_differs_by_the_documented_figures(excited):
    """The honest comparison: tens of dB, mostly from the links' bending modes."""
    got = difference(excited)
    assert got == pytest.approx(AS_IS[excited], abs=0.2), got


@pytest.mark.parametrize("excited", JOINTS)
@pytest.mark.parametrize("posture", [0.0, 30.0])
def test_agree_within_1db_without_the_modelling_differences(excited, posture):
    """Rigid links, no armature lag, the held loop at 2 kHz with its PID's gains: the two
    twins' FRFs agree within 1 dB (0.3 dB measured) on every excitation and sensor."""
    got = difference(excited, posture=posture, **REMOVED)
    assert got.max() < 0.3, got


@pytest.mark.parametrize("cause", CAUSES)
def test_each_cause_alone(cause):
    """Each modelling difference alone makes the documented figure."""
    change, expect = CAUSES[cause]
    for excited in JOINTS:
        got = difference(excited, **{**REMOVED, **change}).max()
        assert got == pytest.approx(expect[excited], abs=0.2), (excited, got)
