"""Any serial robot from its URDF: the chain, suggested sensors and documented drive defaults.

A URDF gives a robot's kinematics and link inertias, nothing of its drives. This module
reads the URDF with Pinocchio (the ``robots`` extra; never by hand), picks the serial chain
of movable joints from a base link to a tip link, and adds what a twin needs beyond it:

- per joint a :class:`Drive` — gear ratio, gear torsional stiffness and damping, motor
  inertia, rated torque and torque limit, nominal friction and backlash, the gains of the
  joint's position and velocity loops — from defaults by robot class (:data:`CLASSES`; their
  sources and reasoning are in ``docs/twin.md``, "Any serial robot");
- one suggested accelerometer per moving link (:class:`SensorSite`: URDF link, offset in the
  link's frame, measuring axis).

:func:`spec_from_urdf` writes both as two files: the robot spec (``jointscope.robot``'s
format, which refuses keys it does not know) and beside it the *drive file*
``<spec>.drives.toml`` (:func:`drives_path`) with the URDF's path, the chain's ends, the
sensors' sites and the drives::

    urdf = "../tests/data/urdf/ur5_robot.urdf"   # relative to this file
    base = "world"
    tip = "wrist_3_link"
    robot_class = "cobot"
    posture_deg = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # reference posture (sensor suggestions)

    [sensors.A]
    link = "shoulder_link"
    offset = [0.0, 0.13585, 0.0]                 # [m] in the link's frame
    axis = [-1.0, 0.0, 0.0]                      # measuring axis in the link's frame

    [drives.shoulder_pan_joint]
    gear_ratio = 100.0
    gear_stiffness = 30000.0                     # [N·m/rad]
    ...

:func:`load_robot` reads the pair back and checks it against the URDF: every joint and link
exists, the joints are the serial chain in order, each sensor's link is the one its spec
entry names, and every joint has a drive. The linear model and the time-domain twin built
on it are in :mod:`jointscope.sim.serial`.

Units: angles in rad (the spec files' postures in degrees), torques and stiffnesses on the
joint's output (link) side, the motor inertia on the motor's own shaft.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from jointscope.config import KeyedBy, build, read_toml, to_data
from jointscope.errors import ConfigError
from jointscope.robot import RobotSpec

ROBOT_CLASSES = ("cobot", "industrial")

#: A point closer than this to its joint's axis hardly moves with the joint [m].
_ON_AXIS = 0.02
#: How far out from the axis such a sensor is put instead (on the link's surface) [m].
_SURFACE = 0.05


def _pin():
    """Pinocchio, or a ConfigError naming the extra that installs it."""
    try:
        import pinocchio
    except ImportError:
        raise ConfigError("reading a URDF needs Pinocchio (the 'robots' extra): "
                          "pip install 'jointscope[robots]'") from None
    return pinocchio


# -- drives ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ClassDefaults:
    """How :func:`default_drive` sizes a joint's drive for one robot class.

    Each value's source or reasoning is in ``docs/twin.md`` ("Any serial robot").
    """

    gear_ratio: float
    #: Gear torsional stiffness per N·m of rated torque [N·m/rad per N·m].
    stiffness_per_torque: float
    #: Damping ratio of the gear mode (motor against link) at the reference posture.
    gear_damping_ratio: float
    #: Motor-side inertia (rotor, brake, gear input) per N·m of rated motor torque
    #: [kg·m² per N·m].
    motor_inertia_per_torque: float
    #: Rated torque as a fraction of the URDF's effort limit (its maximum torque).
    rated_fraction: float
    #: Coulomb friction as a fraction of the rated torque.
    coulomb_fraction: float
    #: Viscous friction per N·m of rated torque [N·m·s/rad per N·m].
    viscous_per_torque: float
    #: Half-gap of the nominal backlash at the output [rad].
    backlash: float
    #: Velocity-loop gain kv in units of √(k·J_r): the motor's own loop this many times
    #: faster than the motor-side gear frequency √(k/J_r).
    velocity_loop_factor: float


CLASSES: dict[str, ClassDefaults] = {
    # Strain-wave (harmonic) gears, frameless servo motors, torque levels of 5-20 kg arms.
    "cobot": ClassDefaults(gear_ratio=100.0, stiffness_per_torque=400.0,
                           gear_damping_ratio=0.05, motor_inertia_per_torque=5e-5,
                           rated_fraction=0.5, coulomb_fraction=0.05,
                           viscous_per_torque=0.01, backlash=0.0,
                           velocity_loop_factor=10.0),
    # Cycloidal (RV) reducers, servo motors with brakes.
    "industrial": ClassDefaults(gear_ratio=120.0, stiffness_per_torque=1000.0,
                                gear_damping_ratio=0.05, motor_inertia_per_torque=1e-4,
                                rated_fraction=0.5, coulomb_fraction=0.03,
                                viscous_per_torque=0.01, backlash=1.5e-4,
                                velocity_loop_factor=10.0),
}


@dataclass(frozen=True)
class Drive:
    """One joint's drive: motor, gear and its loops, in the joint's output (link) units.

    The motor turns ``gear_ratio`` times the joint; its inertia is on its own shaft (reflected
    to the joint: × ratio²). The gear is a torsional spring and damper between the motor
    (as seen through the ratio) and the link, with a backlash of half-gap ``backlash``. The
    velocity loop acts on the motor: τ = kv·e + ki·∫e with e = ω_ref − ω_motor/N; the
    excited joint's ω_ref is the velocity command, a held joint's is kp·(0 − θ_motor/N).
    """

    gear_ratio: float  # N: motor turns per joint turn
    gear_stiffness: float  # [N·m/rad]
    gear_damping: float  # [N·m·s/rad]
    motor_inertia: float  # [kg·m²] on the motor shaft
    rated_torque: float  # [N·m]
    torque_limit: float  # [N·m] the drive's saturation
    coulomb_friction: float = 0.0  # [N·m], acting at the motor (gear input)
    static_friction: float | None = None  # break-away [N·m] (default: the Coulomb level)
    stribeck_velocity: float = 0.01  # [rad/s] of the joint
    viscous_friction: float = 0.0  # [N·m·s/rad]
    backlash: float = 0.0  # half-gap [rad]
    kp: float = 10.0  # position loop [1/s]
    kv: float = 1.0  # velocity loop [N·m·s/rad]
    ki: float = 10.0  # velocity loop integral [N·m/rad]

    def __post_init__(self) -> None:
        for key in ("gear_ratio", "gear_stiffness", "motor_inertia", "rated_torque",
                    "torque_limit", "stribeck_velocity", "kp", "kv", "ki"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"'{key}' must be positive, got {getattr(self, key)!r}")
        for key in ("gear_damping", "coulomb_friction", "viscous_friction", "backlash"):
            if getattr(self, key) < 0:
                raise ConfigError(f"'{key}' must be >= 0, got {getattr(self, key)!r}")
        if self.static_friction is not None and self.static_friction < self.coulomb_friction:
            raise ConfigError("'static_friction' must be at least 'coulomb_friction'")

    @property
    def reflected_inertia(self) -> float:
        """The motor side's inertia seen at the joint, J_m·N² [kg·m²]."""
        return self.motor_inertia * self.gear_ratio**2

    @property
    def break_away(self) -> float:
        return self.coulomb_friction if self.static_friction is None else self.static_friction


def default_drive(robot_class: str, torque_limit: float, link_inertia: float) -> Drive:
    """A joint's drive from its class's defaults.

    Parameters
    ----------
    robot_class : {"cobot", "industrial"}
    torque_limit : float
        The joint's maximum torque [N·m] (the URDF's effort limit).
    link_inertia : float
        The link side's inertia about the joint at the reference posture (the mass matrix's
        diagonal entry) [kg·m²]; sizes the gear damping and the loop gains.
    """
    d = _class(robot_class)
    ratio = d.gear_ratio
    rated = d.rated_fraction * torque_limit
    k = d.stiffness_per_torque * rated
    jm = d.motor_inertia_per_torque * rated / ratio
    jr = jm * ratio**2
    j_eff = jr * link_inertia / (jr + link_inertia)
    kv = d.velocity_loop_factor * math.sqrt(k * jr)
    outer = 0.25 * min(kv / (jr + link_inertia), math.sqrt(k / link_inertia))
    return Drive(gear_ratio=ratio, gear_stiffness=k,
                 gear_damping=2 * d.gear_damping_ratio * math.sqrt(k * j_eff),
                 motor_inertia=jm, rated_torque=rated, torque_limit=torque_limit,
                 coulomb_friction=d.coulomb_fraction * rated, stribeck_velocity=0.01,
                 viscous_friction=d.viscous_per_torque * rated, backlash=d.backlash,
                 kp=outer, kv=kv, ki=kv * outer)


def _class(robot_class: str) -> ClassDefaults:
    if robot_class not in CLASSES:
        raise ConfigError(f"robot class must be one of {', '.join(ROBOT_CLASSES)}, got "
                          f"{robot_class!r}")
    return CLASSES[robot_class]


# -- the drive file --------------------------------------------------------------------------


@dataclass(frozen=True)
class SensorSite:
    """Where an accelerometer sits: URDF link, offset and measuring axis in its frame."""

    name: str
    link: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m]
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)  # unit vector

    def __post_init__(self) -> None:
        if not math.sqrt(sum(a * a for a in self.axis)) > 0:
            raise ConfigError(f"sensor {self.name!r}: 'axis' must be a non-zero vector")

    @property
    def unit_axis(self) -> np.ndarray:
        """The measuring axis normalised to length 1."""
        axis = np.asarray(self.axis, dtype=float)
        return axis / np.linalg.norm(axis)


@dataclass(frozen=True)
class DriveFile:
    """The drive file beside a robot spec (``<spec>.drives.toml``): what the spec format
    does not carry. ``urdf`` is relative to the drive file's folder unless absolute."""

    urdf: str
    robot_class: str = "cobot"
    base: str | None = None
    tip: str | None = None
    posture_deg: tuple[float, ...] = ()
    sensors: Annotated[tuple[SensorSite, ...], KeyedBy("name")] = ()
    drives: Mapping[str, Drive] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _class(self.robot_class)


def drives_path(spec_path: str | Path) -> Path:
    """The drive file of a robot spec: ``ur5.toml`` → ``ur5.drives.toml``."""
    spec_path = Path(spec_path)
    return spec_path.with_name(spec_path.stem + ".drives.toml")


# -- the chain -------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Chain:
    """The serial chain of a URDF between two links, as a Pinocchio model of its own.

    Every movable joint outside the chain (a gripper's fingers, joints before the base) is
    locked at its neutral position, so its links' masses ride on the chain.

    Attributes
    ----------
    model : pinocchio.Model
        The reduced model: joint k + 1 is the chain's joint k.
    joint_names : tuple of str
        The chain's movable joints, base to tip (URDF names).
    link_names : tuple of str
        The URDF link each joint moves (its child link).
    base, tip : str
        The chain's end links.
    urdf : Path
    robot_name : str
        The URDF's robot name.
    lower, upper : ndarray, shape (n,)
        Joint limits [rad] (±inf for a continuous joint).
    effort : ndarray, shape (n,)
        The URDF's effort limits [N·m] (0 where the file gives none).
    """

    model: Any
    joint_names: tuple[str, ...]
    link_names: tuple[str, ...]
    base: str
    tip: str
    urdf: Path
    robot_name: str
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    #: Tip-side links rigidly attached to the last joint, base to tip (the flange).
    tip_links: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def configuration(self, angles: Sequence[float]) -> np.ndarray:
        """Pinocchio's configuration vector for joint angles [rad] (cos/sin for a
        continuous joint)."""
        angles = np.asarray(angles, dtype=float)
        if angles.shape != (self.n,):
            raise ConfigError(f"a posture of {self.robot_name} needs {self.n} joint angles, "
                              f"got {angles.size}")
        pin = _pin()
        q = pin.neutral(self.model)
        for k in range(self.n):
            jm = self.model.joints[k + 1]
            if jm.nq == 1:
                q[jm.idx_q] = angles[k]
            else:  # continuous: (cos, sin)
                q[jm.idx_q], q[jm.idx_q + 1] = math.cos(angles[k]), math.sin(angles[k])
        return q

    def reference_posture(self) -> np.ndarray:
        """The middle of each joint's range [rad]; 0 for ranges wider than ±π or none."""
        finite = np.isfinite(self.lower) & np.isfinite(self.upper)
        lo, hi = np.where(finite, self.lower, 0.0), np.where(finite, self.upper, 0.0)
        return np.where(finite & (hi - lo < 2 * np.pi), 0.5 * (lo + hi), 0.0)

    def check_posture(self, angles: Sequence[float]) -> np.ndarray:
        """The angles as an array, ConfigError if one lies outside its joint's limits."""
        angles = np.asarray(angles, dtype=float)
        self.configuration(angles)  # the count
        for k, a in enumerate(angles):
            if not self.lower[k] - 1e-9 <= a <= self.upper[k] + 1e-9:
                raise ConfigError(
                    f"posture: joint {self.joint_names[k]!r} at {np.rad2deg(a):.4g} deg is "
                    f"outside its limits [{np.rad2deg(self.lower[k]):.4g}, "
                    f"{np.rad2deg(self.upper[k]):.4g}] deg")
        return angles

    def mass_matrix(self, angles: Sequence[float]) -> np.ndarray:
        """The link side's joint-space mass matrix M(q) (Pinocchio's CRBA), symmetric."""
        pin = _pin()
        data = self.model.createData()
        M = np.array(pin.crba(self.model, data, self.configuration(angles)))
        return np.triu(M) + np.triu(M, 1).T  # CRBA fills the upper triangle

    def gravity(self, angles: Sequence[float]) -> np.ndarray:
        """The joint torques that hold the chain against gravity, g(q) [N·m]."""
        pin = _pin()
        data = self.model.createData()
        return np.array(pin.computeGeneralizedGravity(self.model, data,
                                                      self.configuration(angles)))

    def gravity_stiffness(self, angles: Sequence[float]) -> np.ndarray:
        """∂g/∂q at the posture [N·m/rad], symmetrised (it is the potential's Hessian)."""
        pin = _pin()
        data = self.model.createData()
        G = np.array(pin.computeGeneralizedGravityDerivatives(self.model, data,
                                                              self.configuration(angles)))
        return 0.5 * (G + G.T)

    @property
    def moving_mass(self) -> float:
        """The mass the chain's joints move [kg] (every link beyond the base)."""
        return float(sum(self.model.inertias[k].mass for k in range(1, self.n + 1)))

    def with_tip_mass(self, mass: float) -> Chain:
        """The chain carrying a point mass [kg] at the tip link's origin (a tool, a payload).

        The mass rides on the last joint's body, so the mass matrix gains m·JᵀJ of that
        point and gravity m·Jᵀ(−g) — nothing else of the chain changes."""
        pin = _pin()
        model = self.model.copy()
        frame = model.frames[self.link_frame(self.tip)]
        point = pin.Inertia(float(mass), np.zeros(3), np.zeros((3, 3)))
        model.inertias[frame.parentJoint] = (model.inertias[frame.parentJoint]
                                             + frame.placement.act(point))
        return replace(self, model=model)

    def with_link_scaled(self, k: int, factor: float) -> Chain:
        """The chain with the body joint ``k`` (0-based) moves — its mass, centre and
        rotational inertia — scaled by ``factor`` (a cable pack, a heavier cover)."""
        pin = _pin()
        model = self.model.copy()
        body = model.inertias[k + 1]
        model.inertias[k + 1] = pin.Inertia(factor * body.mass, np.array(body.lever),
                                            factor * np.array(body.inertia))
        return replace(self, model=model)

    def link_frame(self, link: str) -> int:
        """Pinocchio frame id of a URDF link of the chain (ConfigError if not on it)."""
        pin = _pin()
        if not self.model.existBodyName(link):
            raise ConfigError(f"link {link!r} is not a link of the URDF {self.urdf.name}")
        return self.model.getFrameId(link, pin.FrameType.BODY)

    def joint_of_link(self, link: str) -> int:
        """Index in the chain (0-based) of the joint that moves ``link``; -1 for the base."""
        return int(self.model.frames[self.link_frame(link)].parentJoint) - 1

    def point_jacobian(self, link: str, offset: Sequence[float],
                       angles: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame Jacobian of a point fixed on a link, in the point's own (link-aligned) frame.

        A frame is added at the point (Pinocchio's ``computeFrameJacobian``, LOCAL).

        Returns
        -------
        J_lin, J_ang : ndarray, shape (3, n)
            Linear velocity of the point and angular velocity of the link, in the link's
            frame, per unit joint velocity.
        R : ndarray, shape (3, 3)
            The link frame's orientation in the world at the posture.
        """
        pin = _pin()
        model = self.model.copy()
        fid = self.link_frame(link)
        parent = model.frames[fid]
        placement = parent.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
        sid = model.addFrame(pin.Frame("_sensor", parent.parentJoint, fid, placement,
                                       pin.FrameType.OP_FRAME))
        data = model.createData()
        q = self.configuration(angles)
        J = np.array(pin.computeFrameJacobian(model, data, q, sid, pin.ReferenceFrame.LOCAL))
        pin.framesForwardKinematics(model, data, q)
        return J[:3], J[3:], np.array(data.oMf[sid].rotation)


def _frames(model, pin):
    """The URDF's link tree from Pinocchio's frames: (links by name → frame id, parent link
    of each link, the joint frame between them, children of each link)."""
    body = pin.FrameType.BODY
    links = {f.name: i for i, f in enumerate(model.frames) if f.type == body}
    parent_link: dict[str, str | None] = {}
    via: dict[str, int] = {}
    children: dict[str, list[str]] = {name: [] for name in links}
    for name, i in links.items():
        jf = model.frames[i].parentFrame
        via[name] = jf
        if jf == 0:  # the root link hangs from the universe frame
            parent_link[name] = None
            continue
        pf = model.frames[jf].parentFrame
        up = model.frames[pf].name if model.frames[pf].type == body else None
        parent_link[name] = up
        if up is not None:
            children[up].append(name)
    return links, parent_link, via, children


def read_chain(urdf: str | Path, base: str | None = None, tip: str | None = None) -> Chain:
    """The serial chain of a URDF from ``base`` to ``tip`` (links).

    Parameters
    ----------
    urdf : path
    base : str, optional
        Default: the URDF's root link.
    tip : str, optional
        Default: follow the movable joints from the base as long as only one branch holds
        any — the chain stops where a gripper's fingers branch off, or where no movable
        joint follows.

    Raises
    ------
    ConfigError
        A missing or unreadable file, an unknown link, a tip not distal to the base, a chain
        without movable joints or with a joint other than a 1-DoF revolute one.
    """
    pin = _pin()
    urdf = Path(urdf)
    if not urdf.is_file():
        raise ConfigError(f"URDF file not found: {urdf}")
    try:
        full = pin.buildModelFromUrdf(str(urdf))
    except (RuntimeError, ValueError) as exc:
        raise ConfigError(f"{urdf}: not a URDF Pinocchio can read: {exc}") from None
    links, parent_link, via, children = _frames(full, pin)
    root = next(name for name, up in parent_link.items() if up is None)
    movable = pin.FrameType.JOINT
    for end, name in (("base", base), ("tip", tip)):
        if name is not None and name not in links:
            raise ConfigError(f"{urdf.name}: no link {name!r} (the --{end}); links are "
                              f"{', '.join(links)}")
    base = base or root

    def moves(link: str) -> bool:  # a movable joint in the link's subtree (beyond it)
        return any(full.frames[via[c]].type == movable or moves(c) for c in children[link])

    if tip is None:
        tip = base
        while True:
            branches = [c for c in children[tip]
                        if full.frames[via[c]].type == movable or moves(c)]
            if len(branches) != 1:
                break
            tip = branches[0]
    # Walk up from the tip to the base.
    path, link = [], tip
    while link != base:
        if parent_link[link] is None:
            raise ConfigError(f"{urdf.name}: link {tip!r} (the tip) does not lie distal to "
                              f"{base!r} (the base): no serial chain between them")
        path.append(link)
        link = parent_link[link]
    path.reverse()
    joint_names, link_names = [], []
    for name in path:
        jf = full.frames[via[name]]
        if jf.type == movable:
            joint_names.append(jf.name)
            link_names.append(name)
    if not joint_names:
        raise ConfigError(f"{urdf.name}: no movable joint between {base!r} and {tip!r}")
    chain_ids = [full.getJointId(j) for j in joint_names]
    for name, jid in zip(joint_names, chain_ids, strict=True):
        jm = full.joints[jid]
        kind = jm.shortname()
        if jm.nv != 1 or "Prismatic" in kind or kind.startswith("JointModelP"):
            raise ConfigError(f"{urdf.name}: joint {name!r} is {kind.removeprefix('JointModel')}"
                              f"; the serial twin supports revolute and continuous joints only")
    lock = [j for j in range(1, full.njoints) if j not in chain_ids]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full.copy()
    if list(model.parents)[1:] != list(range(len(joint_names))):
        raise ConfigError(f"{urdf.name}: the joints from {base!r} to {tip!r} are not serial")
    lower, upper, effort = [], [], []
    for k in range(len(joint_names)):
        jm = model.joints[k + 1]
        if jm.nq == 1:
            lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            if not hi > lo:  # no limits in the file
                lo, hi = -np.inf, np.inf
        else:
            lo, hi = -np.inf, np.inf
        lower.append(lo)
        upper.append(hi)
        e = float(model.effortLimit[jm.idx_v])
        effort.append(e if math.isfinite(e) and e > 0 else 0.0)  # 0: none in the file
    last_link = link_names[-1]
    tip_links = tuple(path[path.index(last_link) + 1:])
    return Chain(model=model, joint_names=tuple(joint_names), link_names=tuple(link_names),
                 base=base, tip=tip, urdf=urdf, robot_name=full.name, lower=np.array(lower),
                 upper=np.array(upper), effort=np.array(effort), tip_links=tip_links)


# -- suggestions -----------------------------------------------------------------------------


def suggest_sensor(chain: Chain, k: int, name: str, angles: np.ndarray) -> SensorSite:
    """An accelerometer on the link joint ``k`` moves.

    Offset: the farther (from the joint's axis) of the body's centre of mass and the next
    joint's origin (for the last link: the flange links' origins up to the tip); if that is
    within 2 cm of the axis, 5 cm out from the axis instead. Axis: the direction in which the
    point's acceleration is largest for joint accelerations of the joints that move it (the
    first left singular vector of its linear Jacobian in the link's frame) at ``angles``.
    """
    model = chain.model
    link = chain.link_names[k]
    fid = chain.link_frame(link)
    to_link = model.frames[fid].placement.inverse()  # joint frame → link frame
    jid = k + 1
    candidates = [to_link.act(model.inertias[jid].lever)]
    if k + 1 < chain.n:
        candidates.append(to_link.act(model.jointPlacements[jid + 1].translation))
    else:
        for extra in chain.tip_links:
            ef = model.frames[chain.link_frame(extra)]
            candidates.append(to_link.act(ef.placement.translation))
    # The joint's axis in the link frame: the link's angular velocity per unit joint rate.
    _, J_ang, _ = chain.point_jacobian(link, (0.0, 0.0, 0.0), angles)
    axis_k = J_ang[:, k] / np.linalg.norm(J_ang[:, k])

    def lever(p: np.ndarray) -> np.ndarray:
        return p - axis_k * (axis_k @ p)

    best = max(candidates, key=lambda p: (round(float(np.linalg.norm(lever(p))), 6),
                                          float(np.linalg.norm(p))))
    perp = lever(best)
    if np.linalg.norm(perp) < _ON_AXIS:
        basis = np.eye(3)[np.argmin(np.abs(axis_k))]
        out = basis - axis_k * (axis_k @ basis)
        best = best - perp + _SURFACE * out / np.linalg.norm(out)
    J_lin, _, _ = chain.point_jacobian(link, best, angles)
    u, _, _ = np.linalg.svd(J_lin[:, : k + 1])
    axis = u[:, 0]
    if axis[np.argmax(np.abs(axis))] < 0:
        axis = -axis
    axis = np.where(np.abs(axis) < 1e-12, 0.0, axis)
    return SensorSite(name=name, link=link, offset=tuple(_round(best)),
                      axis=tuple(_round(axis)))


def _round(v: np.ndarray) -> list[float]:
    """Six significant digits (what the file shows), no negative zeros."""
    return [float(f"{float(x):.6g}") + 0.0 for x in v]


def _sensor_names(n: int) -> list[str]:
    letters = [chr(ord("A") + i) for i in range(26)]
    return letters[:n] if n <= 26 else [f"S{i + 1}" for i in range(n)]


@dataclass(frozen=True)
class UrdfSpec:
    """What :func:`spec_from_urdf` makes: the robot spec and its drive file, as data
    (``spec``: :class:`~jointscope.robot.RobotSpec`'s layout; ``drives``: :class:`DriveFile`'s)
    and as commented TOML (:meth:`spec_toml`, :meth:`drives_toml`, :meth:`write`)."""

    spec: dict[str, Any]
    drives: dict[str, Any]
    chain: Chain = field(repr=False, compare=False)

    def robot_spec(self) -> RobotSpec:
        return RobotSpec.from_dict(self.spec)

    def drive_file(self) -> DriveFile:
        return build(DriveFile, self.drives, "drive file")

    def spec_toml(self) -> str:
        return _spec_text(self.spec, self.chain, self.drives)

    def drives_toml(self, urdf: str | None = None) -> str:
        data = dict(self.drives)
        if urdf is not None:
            data["urdf"] = urdf
        return _drives_text(data, self.chain)

    def write(self, spec_path: str | Path) -> tuple[Path, Path]:
        """Write the spec and, beside it, its drive file (the URDF's path made relative to
        it). Returns both paths."""
        spec_path = Path(spec_path)
        side = drives_path(spec_path)
        urdf = Path(self.drives["urdf"]).resolve()
        try:
            rel = os.path.relpath(urdf, side.resolve().parent)
        except ValueError:  # another drive (Windows)
            rel = str(urdf)
        spec_path.write_text(self.spec_toml(), encoding="utf-8")
        side.write_text(self.drives_toml(Path(rel).as_posix()), encoding="utf-8")
        return spec_path, side


def spec_from_urdf(path: str | Path, robot_id: str, *, base: str | None = None,
                   tip: str | None = None, robot_class: str = "cobot",
                   model: str | None = None) -> UrdfSpec:
    """A robot spec and drive file for the serial chain of a URDF.

    Parameters
    ----------
    path : path
        The URDF.
    robot_id : str
        The robot's id in the spec.
    base, tip : str, optional
        The chain's end links (see :func:`read_chain`).
    robot_class : {"cobot", "industrial"}
        Chooses the drive defaults (:data:`CLASSES`).
    model : str, optional
        The spec's model name (default: the URDF's robot name).

    Returns
    -------
    UrdfSpec
        ``spec`` (joints in chain order, one sensor per moving link) and ``drives`` (the
        URDF's path as given, the chain's ends, class, reference posture, sensor sites,
        drives).
    """
    defaults = _class(robot_class)
    chain = read_chain(path, base, tip)
    angles = chain.reference_posture()
    M = chain.mass_matrix(angles)
    limits = chain.effort.copy()
    missing = ~(limits > 0)
    if missing.any():  # no effort limit in the file: twice the larger static gravity load
        g = np.maximum(np.abs(chain.gravity(angles)), np.abs(chain.gravity(np.zeros(chain.n))))
        limits[missing] = np.maximum(2 * g[missing] / defaults.rated_fraction, 1.0)
    drives = {name: default_drive(robot_class, float(limits[k]), float(M[k, k]))
              for k, name in enumerate(chain.joint_names)}
    names = _sensor_names(chain.n)
    sites = [suggest_sensor(chain, k, names[k], angles) for k in range(chain.n)]
    spec = {"id": robot_id, "model": model if model is not None else chain.robot_name,
            "joints": [{"name": j} for j in chain.joint_names],
            "sensors": {s.name: {"link": k + 1,
                                 "position": _round([np.linalg.norm(s.offset)])[0]}
                        for k, s in enumerate(sites)}}
    RobotSpec.from_dict(spec)  # the spec format's own checks
    side = DriveFile(urdf=str(path), robot_class=robot_class, base=chain.base, tip=chain.tip,
                     posture_deg=tuple(_round(np.rad2deg(angles))), sensors=tuple(sites),
                     drives={k: _rounded_drive(d) for k, d in drives.items()})
    data = to_data(side)
    return UrdfSpec(spec=spec, drives=data, chain=chain)


def _rounded_drive(d: Drive) -> Drive:
    """Six significant digits: what the file shows is what the twin uses."""
    def sig(x: float) -> float:
        return float(f"{x:.6g}")

    values = {k: (sig(v) if isinstance(v, float) else v) for k, v in to_data(d).items()}
    return Drive(**values)


# -- TOML text -------------------------------------------------------------------------------


def _num(x: float) -> str:
    text = f"{float(x):.6g}"
    return text if any(c in text for c in ".en") else text + ".0"


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return _num(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _key(k: str) -> str:
    ok = k and all(c.isalnum() or c in "_-" for c in k)
    return k if ok else _value(k)


_DRIVE_UNITS = {
    "gear_ratio": "motor turns per joint turn",
    "gear_stiffness": "[N·m/rad] torsional, at the joint",
    "gear_damping": "[N·m·s/rad]",
    "motor_inertia": "[kg·m²] on the motor shaft (rotor, brake, gear input)",
    "rated_torque": "[N·m]",
    "torque_limit": "[N·m] saturation (the URDF's effort limit)",
    "coulomb_friction": "[N·m] nominal, at the gear input, in joint torque",
    "static_friction": "[N·m] break-away",
    "stribeck_velocity": "[rad/s]",
    "viscous_friction": "[N·m·s/rad]",
    "backlash": "[rad] half-gap at the output",
    "kp": "[1/s] position loop of a held joint",
    "kv": "[N·m·s/rad] velocity loop (on the motor, joint units)",
    "ki": "[N·m/rad] velocity loop integral",
}


def _spec_text(spec: Mapping[str, Any], chain: Chain, drives: Mapping[str, Any]) -> str:
    lines = [f"# Robot {spec['id']}: the serial chain of {chain.urdf.name} "
             f"({chain.base} → {chain.tip}),",
             "# written by 'jointscope robot init'. Drives, URDF and sensor sites: the drive",
             "# file beside this one (<spec>.drives.toml).",
             f"id = {_value(spec['id'])}", f"model = {_value(spec['model'])}", ""]
    for k, j in enumerate(spec["joints"]):
        lo, hi = chain.lower[k], chain.upper[k]
        rng = ("continuous" if not np.isfinite(lo) else
               f"{np.rad2deg(lo):.4g} to {np.rad2deg(hi):.4g} deg")
        lines += ["[[joints]]" + ("            # base to tip" if k == 0 else ""),
                  f"name = {_value(j['name'])}  # {rng}"]
    lines.append("")
    for name, s in spec["sensors"].items():
        site = drives["sensors"][name]
        lines += [f"[sensors.{_key(name)}]  # on {site['link']}",
                  f"link = {s['link']}",
                  f"position = {_num(s['position'])}  # [m] from the link's joint"]
    return "\n".join(lines) + "\n"


def _drives_text(data: Mapping[str, Any], chain: Chain) -> str:
    d = _class(data["robot_class"])
    lines = [f"# Drives of the serial chain of {chain.urdf.name}: what its URDF lacks (read by",
             "# jointscope.sim.urdf.load_robot with the spec beside it). Defaults of the robot",
             f"# class {data['robot_class']!r} (docs/twin.md, 'Any serial robot'): gear ratio "
             f"{_num(d.gear_ratio)},",
             f"# stiffness {_num(d.stiffness_per_torque)} N·m/rad per N·m rated, gear damping "
             f"ratio {_num(d.gear_damping_ratio)},",
             f"# rated torque {_num(d.rated_fraction)} × the effort limit, velocity loop "
             f"{_num(d.velocity_loop_factor)} × √(k·J_m·N²), outer loops",
             "# at a quarter of the joint's rigid or locked-motor frequency at the reference",
             "# posture. Replace them with the maker's data where known.",
             f"urdf = {_value(data['urdf'])}  # relative to this file",
             f"robot_class = {_value(data['robot_class'])}"]
    for key in ("base", "tip"):
        if data.get(key) is not None:
            lines.append(f"{key} = {_value(data[key])}")
    lines += [f"posture_deg = {_value(list(data['posture_deg']))}  # reference posture, "
              "joints in chain order", ""]
    for name, s in data["sensors"].items():
        lines += [f"[sensors.{_key(name)}]",
                  f"link = {_value(s['link'])}",
                  f"offset = {_value(list(s['offset']))}  # [m] in the link's frame",
                  f"axis = {_value(list(s['axis']))}  # measuring axis in the link's frame",
                  ""]
    for joint, drv in data["drives"].items():
        lines.append(f"[drives.{_key(joint)}]")
        for key, value in drv.items():
            if value is None:
                continue
            lines.append(f"{key} = {_value(value)}  # {_DRIVE_UNITS.get(key, '')}".rstrip(" #"))
        lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"


# -- loading ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SerialRobot:
    """A robot spec with its drive file and URDF chain, checked against each other.

    ``drives`` and ``sites`` are in chain order (joints) and spec order (sensors)."""

    spec: RobotSpec
    chain: Chain
    drives: tuple[Drive, ...]
    sites: tuple[SensorSite, ...]
    robot_class: str = "cobot"
    posture: np.ndarray = field(default_factory=lambda: np.zeros(0))  # reference [rad]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.chain.joint_names

    def joint_index(self, joint: str) -> int:
        if joint not in self.chain.joint_names:
            raise ConfigError(f"robot {self.spec.id!r} has no joint {joint!r}; joints are "
                              f"{', '.join(self.chain.joint_names)}")
        return self.chain.joint_names.index(joint)


def load_robot(spec_path: str | Path, drives: str | Path | None = None) -> SerialRobot:
    """Read a robot spec and its drive file (default :func:`drives_path`), and check them
    against the URDF.

    Raises
    ------
    ConfigError
        Naming the file: a missing drive file or URDF; a spec joint that is not a movable
        joint of the URDF, or joints that are not the serial chain in order; a sensor whose
        link is not in the URDF, not on the chain, or not the link its spec entry says; a
        joint without a drive or a drive without a joint.
    """
    spec_path = Path(spec_path)
    spec = RobotSpec.from_toml(spec_path)
    side = Path(drives) if drives is not None else drives_path(spec_path)
    data = read_toml(side, "drive")
    try:
        dfile = build(DriveFile, data, "drive file")
    except ConfigError as exc:
        raise ConfigError(f"{side}: {exc}") from None
    urdf = Path(dfile.urdf)
    if not urdf.is_absolute():
        urdf = side.parent / urdf
    try:
        return _check(spec, dfile, urdf)
    except ConfigError as exc:
        raise ConfigError(f"{spec_path} with {side.name}: {exc}") from None


def robot_from_data(spec: Mapping[str, Any], drives: Mapping[str, Any],
                    root: str | Path = ".") -> SerialRobot:
    """:func:`load_robot` from data (a relative URDF path is relative to ``root``)."""
    dfile = build(DriveFile, drives, "drive file")
    urdf = Path(dfile.urdf)
    return _check(RobotSpec.from_dict(spec), dfile,
                  urdf if urdf.is_absolute() else Path(root) / urdf)


def _check(spec: RobotSpec, dfile: DriveFile, urdf: Path) -> SerialRobot:
    pin = _pin()
    names = spec.joint_names
    chain = read_chain(urdf, dfile.base, dfile.tip)
    urdf_joints = set(pin.buildModelFromUrdf(str(urdf)).names)
    for j in names:
        if j not in urdf_joints:
            raise ConfigError(f"joint {j!r} is not a movable joint of {urdf.name}")
    if tuple(names) != chain.joint_names:
        raise ConfigError(f"the joints must be the serial chain {chain.base} → {chain.tip} "
                          f"of {urdf.name} in order: {', '.join(chain.joint_names)}; the spec "
                          f"has {', '.join(names)}")
    for key in dfile.drives:
        if key not in names:
            raise ConfigError(f"drive file key 'drives.{key}': no such joint in the spec")
    missing = [j for j in names if j not in dfile.drives]
    if missing:
        raise ConfigError(f"drive file has no [drives.{missing[0]}] (every joint needs one)")
    sites = {s.name: s for s in dfile.sensors}
    ordered = []
    for s in spec.sensors:
        site = sites.get(s.name)
        if site is None:
            raise ConfigError(f"drive file has no [sensors.{s.name}] (link, offset, axis)")
        k = chain.joint_of_link(site.link)
        if k < 0:
            raise ConfigError(f"sensor {s.name!r}: link {site.link!r} does not move with the "
                              f"chain's joints")
        if k + 1 != s.link:
            raise ConfigError(f"sensor {s.name!r}: link {site.link!r} is moved by joint "
                              f"{chain.joint_names[k]!r} (link {k + 1}), the spec says link "
                              f"{s.link}")
        ordered.append(site)
    for name in sites:
        if name not in spec.sensor_names:
            raise ConfigError(f"drive file key 'sensors.{name}': no such sensor in the spec")
    if dfile.posture_deg:
        posture = chain.check_posture(np.deg2rad(dfile.posture_deg))
    else:
        posture = chain.reference_posture()
    return SerialRobot(spec=spec, chain=chain, drives=tuple(dfile.drives[j] for j in names),
                       sites=tuple(ordered), robot_class=dfile.robot_class, posture=posture)
