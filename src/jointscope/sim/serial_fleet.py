"""A scattered fleet of any serial robot model: the cases its signature library and its
detection benchmark simulate.

The counterpart of :mod:`jointscope.sim.fleet` (the two-link arm's) for a robot spec with its
drive file (``jointscope robot init``), with the same :class:`~jointscope.sim.fleet.Case`
records. Each robot of the fleet is the model with its drives' parameters drawn once (gear
stiffness and damping, motor inertia, nominal Coulomb and viscous friction: relative σ
``robot_scatter``); every test adds a smaller draw (``test_scatter``), the sweep amplitude's
jitter and the sensors' noise. A **visit** excites every joint in ``excitations`` once,
each with its own plan designed by :func:`jointscope.sim.design.design` for the nominal
robot at the suite's posture.

Faults at every joint in ``fault_joints``, three severities each, physical as for the
two-link arm (docs/validation.md):

* ``<joint>_friction``: Coulomb friction added across the joint (link side, as the thesis's
  brake) as a share of the joint's rated torque — 2.5, 5 and 10 %;
* ``<joint>_backlash``: half-gap added to the gear's as a share of a precision gear's
  catalogue backlash, 3 arcmin full gap — 0.25, 0.5 and 1.

Two changes that are not joint faults (every drive stays as it was), for the benchmark's
question whether the engine names a fault that is not there (:data:`SERIAL_CHANGES`):

* ``payload_change``: a tool at the flange of a tenth of the arm's moving mass (1.7 kg on
  the UR5, 1.8 kg on the Panda) — the two-link twin's 30 % heavier payload;
* ``link_mass_change``: the middle link (the UR5's forearm, the Panda's link 4) 20 % heavier
  — a cable pack or a new cover.

The robots are tested at one posture (``posture_deg``, default the drive file's reference).
A gear's backlash shows only where the test's dynamic gear torque reverses the gravity load
it carries (:mod:`jointscope.sim.design` says where); a posture with little gravity load
(the arm upright) lets every gear's show.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from jointscope.errors import ConfigError
from jointscope.plan import TestPlan
from jointscope.recording import Recording
from jointscope.robot import RobotSpec
from jointscope.sim.fleet import CATALOGUE_HALF_GAP, Case, scattered_size

#: Severity shares of friction (of the rated torque) and backlash (of the catalogue gap).
FRICTION_SHARES = {"low": 0.025, "moderate": 0.05, "high": 0.10}
BACKLASH_SHARES = {"low": 0.25, "moderate": 0.5, "high": 1.0}
#: The changes that are not joint faults, with their size: the tool's mass as a share of the
#: arm's moving mass, and the factor on the middle link's mass and inertia.
SERIAL_CHANGES = {"payload_change": 0.10, "link_mass_change": 1.2}
#: The drive parameters scattered between robots and tests.
SCATTERED = ("gear_stiffness", "gear_damping", "motor_inertia", "coulomb_friction",
             "viscous_friction")


@dataclass(frozen=True)
class SerialSuite:
    """What a fleet simulation of a serial robot model simulates.

    Attributes
    ----------
    spec : str
        The robot spec's path (its drive file beside it).
    posture_deg : tuple of float, optional
        Every test's posture [deg]; default the drive file's reference posture.
    excitations, fault_joints : tuple of str
        Joints excited in a visit, and joints given faults; default every joint.
    model_free : bool
        Register the robots under a model without a signature library.
    """

    spec: str
    posture_deg: tuple[float, ...] | None = None
    n_robots: int = 4
    n_baseline: int = 5
    n_holdout: int = 0
    excitations: tuple[str, ...] = ()
    fault_joints: tuple[str, ...] = ()
    robot_scatter: float = 0.05
    test_scatter: float = 0.01
    amplitude_jitter: float = 0.01
    sensor_noise: float = 2e-3  # [V]
    seed: int = 20261215
    friction_shares: Mapping[str, float] = field(default_factory=lambda: FRICTION_SHARES)
    backlash_shares: Mapping[str, float] = field(default_factory=lambda: BACKLASH_SHARES)
    model_free: bool = False
    #: Non-fault changes, one visit each per robot, after the faults (:data:`SERIAL_CHANGES`;
    #: the benchmark has both, a library's training fleet none).
    changes: tuple[str, ...] = ()
    #: The response sensors: the spec's accelerometers, the controller's own signals
    #: (``enc_``, ``vel_``, ``tau_<joint>`` of every joint), or both.
    response_set: str = "accelerometers"
    #: Relative σ of each fault visit's size around its severity's
    #: (:func:`jointscope.sim.fleet.scattered_size`).
    size_scatter: float = 0.0

    def __post_init__(self) -> None:
        robot = self.robot
        names = robot.joint_names
        for key in ("excitations", "fault_joints"):
            value = tuple(getattr(self, key)) or names
            for j in value:
                robot.joint_index(j)
            object.__setattr__(self, key, value)
        if self.posture_deg is not None:
            if len(self.posture_deg) != len(names):
                raise ConfigError(f"posture_deg needs {len(names)} angles, got "
                                  f"{len(self.posture_deg)}")
            object.__setattr__(self, "posture_deg", tuple(float(v) for v in self.posture_deg))
        for name in self.changes:
            if name not in SERIAL_CHANGES:
                raise ConfigError(f"unknown change {name!r}; changes are "
                                  f"{', '.join(SERIAL_CHANGES)}")
        if self.response_set not in ("accelerometers", "controller", "both"):
            raise ConfigError("response_set must be accelerometers, controller or both, got "
                              f"{self.response_set!r}")
        if self.n_robots < 1 or self.n_baseline < 2 or self.n_holdout < 0:
            raise ConfigError("a suite needs at least 1 robot and 2 baseline visits")
        if not 0.0 <= self.size_scatter <= 1.0:
            raise ConfigError(f"size_scatter is a relative σ in [0, 1], got {self.size_scatter}")

    # -- the model -----------------------------------------------------------------------

    @property
    def robot(self):
        """The nominal robot (:class:`jointscope.sim.urdf.SerialRobot`), read once."""
        return _load(str(Path(self.spec).resolve()))

    @property
    def model(self) -> str:
        return self.robot.spec.model or self.robot.spec.id

    @property
    def sensors(self) -> list[str]:
        return [s.name for s in self.robot_spec(0).sensors_in_chain_order()]

    @property
    def severities(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for j in self.fault_joints:
            out[f"{j}_friction"] = dict(self.friction_shares)
            out[f"{j}_backlash"] = dict(self.backlash_shares)
        return out

    @property
    def faults(self) -> tuple[str, ...]:
        return tuple(self.severities)

    def fault_joint(self, fault: str) -> str:
        return fault.rsplit("_", 1)[0]

    def fault_kind(self, fault: str) -> str:
        return fault.rsplit("_", 1)[1]

    def rated_torque(self, joint: str) -> float:
        """The joint's rated torque [N·m] (friction severities are shares of it)."""
        return float(self.robot.drives[self.robot.joint_index(joint)].rated_torque)

    def fault_value(self, fault: str, share: float) -> float:
        """[N·m] of added friction or [rad] of added half-gap."""
        if self.fault_kind(fault) == "friction":
            return float(share * self.rated_torque(self.fault_joint(fault)))
        return float(share * CATALOGUE_HALF_GAP)

    def robot_spec(self, index: int, model: str | None = None) -> RobotSpec:
        """Robot ``index`` as the engine sees it (its own id; ``model`` to rename it)."""
        data = self.robot.spec.to_dict()
        data["id"] = robot_id(self.model, index)
        if self.response_set != "accelerometers":
            # The controller's signals as the twin's to_recording names them.
            table = {} if self.response_set == "controller" else dict(data["sensors"])
            for j in self.robot.joint_names:
                for prefix, kind in (("enc", "encoder"), ("vel", "velocity"),
                                     ("tau", "effort")):
                    table[f"{prefix}_{j}"] = {"joint": j, "kind": kind}
            data["sensors"] = table
            data["calibration"] = {k: v for k, v in data.get("calibration", {}).items()
                                   if k in table}
        if model is not None:
            data["model"] = model
        return RobotSpec.from_dict(data)

    def changes_only(self) -> SerialSuite:
        """The same robots with their baseline visits and one visit per non-fault change
        (:data:`SERIAL_CHANGES`), no faults: what a library's recognition threshold is set
        from (:func:`jointscope.monitor.signatures.recognition_threshold`)."""
        return dataclasses.replace(self, n_holdout=0, friction_shares={}, backlash_shares={},
                                   changes=tuple(SERIAL_CHANGES))

    def plan(self, joint: str) -> TestPlan:
        """The plan of the test exciting ``joint``: designed for the nominal robot."""
        return _plan(str(Path(self.spec).resolve()), joint, self.posture_deg)

    @property
    def n_tests(self) -> int:
        n_faults = sum(len(v) for v in self.severities.values())
        return self.n_robots * len(self.excitations) * (self.n_baseline + self.n_holdout
                                                        + n_faults + len(self.changes))

    # -- the cases -----------------------------------------------------------------------

    def cases(self) -> list[Case]:
        """Every test of the suite, in recording order per robot."""
        out = []
        for r in range(self.n_robots):
            conditions = (
                [("baseline", "healthy", "healthy", 0.0)] * self.n_baseline
                + [("holdout", "healthy", "healthy", 0.0)] * self.n_holdout
                + [("fault", fault, sev, self.fault_value(fault, share))
                   for fault, levels in self.severities.items()
                   for sev, share in levels.items()]
                + [("change", name, "change", SERIAL_CHANGES[name]) for name in self.changes])
            for session, (role, fault, sev, value) in enumerate(conditions):
                if role == "fault":
                    value = scattered_size(value, self.size_scatter, self.seed, r, session)
                for e, excited in enumerate(self.excitations):
                    seed = int(np.random.default_rng([self.seed, r, session, e]).integers(2**31))
                    out.append(Case(r, excited, role, session, fault, sev, value, seed))
        return out

    def simulate(self, case: Case) -> Recording:
        """Simulate one case: its robot, its test's scatter, its fault."""
        from jointscope.signal import sweep
        from jointscope.sim.arm import SensorChain
        from jointscope.sim.elements import Friction
        from jointscope.sim.serial import Faults, build_model, run_test, to_recording

        base = self.robot
        rng = np.random.default_rng(case.seed)
        drives = scattered_drives(base.drives, np.random.default_rng([self.seed, case.robot, 7]),
                                  self.robot_scatter)
        drives = scattered_drives(drives, rng, self.test_scatter)
        chain = changed_chain(base.chain, case.fault, case.value) if case.role == "change" \
            else base.chain
        robot = dataclasses.replace(base, drives=drives, spec=self.robot_spec(case.robot),
                                    chain=chain)
        posture = None if self.posture_deg is None else np.deg2rad(self.posture_deg)
        model = build_model(robot, posture)
        plan = self.plan(case.excited)
        ex = plan.excitation
        amplitude = ex.amplitude * (1 + self.amplitude_jitter * rng.standard_normal())
        u = sweep(plan.sample_rate, ex.duration, f_low=ex.f_low, f_high=ex.f_high,
                  amplitude=amplitude, mode=ex.mode,
                  cycles=plan.n_samples / plan.sample_rate / ex.duration)
        faults = Faults()
        if case.role == "fault":
            joint = self.fault_joint(case.fault)
            if self.fault_kind(case.fault) == "friction":
                faults = Faults(joint_friction={joint: Friction(case.value)})
            else:
                d = drives[robot.joint_index(joint)]
                faults = Faults(backlash={joint: d.backlash + case.value})
        chain = SensorChain(noise=self.sensor_noise)
        raw = run_test(model, case.excited, u, sample_rate=plan.sample_rate, sensors=chain,
                       faults=faults)
        return to_recording(model, case.excited, raw, rng, sample_rate=plan.sample_rate,
                            sensors=chain, posture_deg=0.0, responses=self.response_set,
                            recorded_at=case.recorded_at.isoformat(),
                            metadata={"seed": case.seed, "fault": case.fault,
                                      "severity": case.severity})


def changed_chain(chain, change: str, size: float):
    """The robot's chain after a non-fault change of :data:`SERIAL_CHANGES`."""
    if change == "payload_change":
        return chain.with_tip_mass(size * chain.moving_mass)
    if change == "link_mass_change":
        return chain.with_link_scaled((chain.n - 1) // 2, size)
    raise ConfigError(f"unknown change {change!r}")


def robot_id(model: str, index: int) -> str:
    """The id of robot ``index`` of a model's suite."""
    return f"bench-{model}-{index:02d}"


def scattered_drives(drives, rng: np.random.Generator, sigma: float) -> tuple:
    """The drives with each of :data:`SCATTERED` × (1 + σ·N(0, 1)) (at least × 0.5)."""
    if sigma == 0:
        return tuple(drives)
    out = []
    for d in drives:
        factors = np.maximum(1 + sigma * rng.standard_normal(len(SCATTERED)), 0.5)
        out.append(dataclasses.replace(d, **{k: getattr(d, k) * float(f)
                                              for k, f in zip(SCATTERED, factors,
                                                              strict=True)}))
    return tuple(out)


@lru_cache(maxsize=4)
def _load(path: str):
    from jointscope.sim.urdf import load_robot

    return load_robot(path)


@lru_cache(maxsize=64)
def _plan(path: str, joint: str, posture_deg: tuple[float, ...] | None) -> TestPlan:
    from jointscope.sim.design import design, serial_test

    return design(serial_test(_load(path), joint, posture_deg)).plan
