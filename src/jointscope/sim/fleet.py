"""A scattered fleet of twin robots: the cases a benchmark or a signature library simulates.

A :class:`Suite` is a fleet of simulated two-link robots. Each robot is the nominal twin with
its own parameters drawn once (robot-to-robot scatter); every test of it adds test-to-test
variation (a smaller parameter scatter, sweep-amplitude jitter, sensor noise). Per robot and
excited joint (shoulder and elbow): ``n_baseline`` healthy tests make its baseline,
``n_holdout`` further healthy tests measure false alarms, and one test per fault type and
severity measures detection. A **visit** is one condition of one robot tested with every
excited joint (the shoulder-excited and the elbow-excited test, as a maintenance visit would
run them), recorded one day after the previous visit.

Severities are physical (docs/validation.md):

* friction: added Coulomb friction as a share of the joint's rated torque — shoulder direct
  drive 20 N·m (a third of its 60 N·m peak), elbow 4 N·m at the gear output (a third of the
  12 N·m stall torque K_i·V_max/R_a·N);
* backlash: added half-gap as a share of the gearhead's catalogue backlash, 3 arcmin full gap
  (0.436 mrad half-gap), for a precision planetary gearhead.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime, timedelta

import numpy as np

from jointscope.recording import Recording
from jointscope.sim.arm import SENSORS, ArmParams
from jointscope.sim.scenario import Nuisance, Scenario

#: Rated torque of each joint [N·m at the joint] and catalogue half-gap of the gear [rad].
RATED_TORQUE = {"shoulder": 20.0, "elbow": 4.0}
CATALOGUE_HALF_GAP = 0.5 * np.radians(3 / 60)  # 3 arcmin full gap → 0.436 mrad

#: Severity as a share of the rated torque (friction) or of the catalogue gap (backlash).
SEVERITY_SHARES = {
    "shoulder_friction": {"low": 0.025, "moderate": 0.05, "high": 0.10},
    "elbow_friction": {"low": 0.025, "moderate": 0.05, "high": 0.10},
    "elbow_backlash": {"low": 0.25, "moderate": 0.5, "high": 1.0},
}
FAULT_JOINT = {"shoulder_friction": "shoulder", "elbow_friction": "elbow",
               "elbow_backlash": "elbow"}
FAULT_KIND = {"shoulder_friction": "friction", "elbow_friction": "friction",
              "elbow_backlash": "backlash"}
SEVERITY_RANK = {"healthy": 0, "low": 1, "moderate": 2, "high": 3}

#: Changes of the robot that are not joint faults (the joints stay healthy): a heavier
#: payload and a softer link 2. An alert is right for them (the dynamics changed), a
#: joint-fault diagnosis is not. Parameter path and factor on the robot's own value.
NONFAULT_CHANGES = {"payload_change": ("payload", 1.3),
                    "link2_stiffness_change": ("link2.bending_stiffness", 0.9)}

#: The first visit of every robot of a suite.
FLEET_START = datetime(2026, 1, 5, 8, tzinfo=UTC)


def fault_value(fault: str, share: float) -> float:
    """The scenario value of a fault [N·m or rad] from its physical share."""
    if FAULT_KIND[fault] == "friction":
        return share * RATED_TORQUE[FAULT_JOINT[fault]]
    return share * CATALOGUE_HALF_GAP


def scattered_size(value: float, scatter: float, seed: int, robot: int, session: int) -> float:
    """A fault visit's size: its severity's ``value`` times a log-normal factor of relative
    σ ``scatter``, drawn from the visit's own seed (0: the value itself).

    Why: with every robot's visits of a severity at one size, the truth takes three values
    and the Spearman of a size estimate against it cannot exceed about 0.9, however good the
    estimate; scattered sizes make the truth continuous (issue 18's ≥ 0.95 is measurable).
    """
    if scatter <= 0.0 or value == 0.0:
        return value
    draw = np.random.default_rng([seed, robot, session, SIZE_STREAM]).standard_normal()
    return float(value * np.exp(scatter * draw))


#: Stream key of the size draws (apart from the tests' noise seeds, keyed by excitation).
SIZE_STREAM = 9_001


@dataclass(frozen=True)
class Suite:
    """What a fleet simulation simulates."""

    n_robots: int = 12
    n_baseline: int = 5
    #: Held-out healthy visits per robot: 180 in all, so that no false alarm bounds the
    #: false-alarm rate below 2 % at 95 % confidence (Clopper–Pearson: 1.7 %).
    n_holdout: int = 15
    excitations: tuple[str, ...] = ("shoulder", "elbow")
    robot_scatter: float = 0.05  # relative σ between robots
    test_scatter: float = 0.01  # relative σ between tests of one robot
    amplitude_jitter: float = 0.01
    sensor_noise: float = 2e-3  # [V]
    posture: float = 0.0  # elbow angle [deg] of every test
    seed: int = 20261214
    severities: Mapping[str, Mapping[str, float]] = field(
        default_factory=lambda: SEVERITY_SHARES)
    changes: tuple[str, ...] = tuple(NONFAULT_CHANGES)  # one visit each per robot
    #: Register the robots under a model without fault signatures: the engine then locates
    #: by the common factor (and the chain rule), and names no kind.
    model_free: bool = False
    #: The robots' response sensors: the accelerometers A–D, the controller's own signals
    #: (encoders, joint velocities, motor efforts at both joints), or both
    #: (:data:`jointscope.sim.twin.RESPONSE_SETS`).
    response_set: str = "accelerometers"
    #: Relative σ of each fault visit's size around its severity's (:func:`scattered_size`).
    size_scatter: float = 0.0

    @classmethod
    def reduced(cls) -> Suite:
        """A small suite for CI: 3 robots, 2 held-out healthy visits each."""
        return cls(n_robots=3, n_holdout=2)

    @property
    def n_tests(self) -> int:
        n_faults = sum(len(v) for v in self.severities.values())
        return self.n_robots * len(self.excitations) * (self.n_baseline + self.n_holdout
                                                         + n_faults + len(self.changes))

    # The suite protocol the signature training and the detection benchmark use (shared
    # with :class:`jointscope.sim.serial_fleet.SerialSuite`).

    def changes_only(self) -> Suite:
        """The same robots with their baseline visits and one visit per non-fault change,
        no faults (:func:`jointscope.monitor.signatures.recognition_threshold`)."""
        return replace(self, n_holdout=0, severities={},
                                   changes=tuple(NONFAULT_CHANGES))

    @property
    def model(self) -> str:
        from jointscope.sim.twin import TWIN_MODEL

        return TWIN_MODEL

    @property
    def sensors(self) -> list[str]:
        if self.response_set == "accelerometers":
            return list(SENSORS)
        return [x.name for x in self.robot_spec(0).sensors_in_chain_order()]

    @property
    def faults(self) -> tuple[str, ...]:
        return tuple(self.severities)

    def fault_joint(self, fault: str) -> str:
        return FAULT_JOINT[fault]

    def fault_kind(self, fault: str) -> str:
        return FAULT_KIND[fault]

    def rated_torque(self, joint: str) -> float:
        """The joint's rated torque [N·m] (friction severities are shares of it)."""
        return RATED_TORQUE[joint]

    def robot_spec(self, index: int, model: str | None = None):
        from jointscope.sim.twin import twin_robot_spec

        return twin_robot_spec(robot_id(index), model=model or self.model,
                               sensors=self.response_set)

    def plan(self, joint: str) -> None:
        """The plan of a test: the scenario's (the thesis's), None here."""
        return None

    def cases(self) -> list[Case]:
        return cases(self)

    def simulate(self, case: Case) -> Recording:
        return simulate_case(self, case)


@dataclass(frozen=True)
class Case:
    """One simulated test of the suite."""

    robot: int
    excited: str
    role: str  # "baseline", "holdout", "fault" or "change" (not a joint fault)
    session: int  # index of the visit within the robot (shared by the excitations)
    fault: str = "healthy"
    severity: str = "healthy"
    value: float = 0.0  # [N·m or rad]
    seed: int = 0

    @property
    def robot_id(self) -> str:
        return robot_id(self.robot)

    @property
    def recorded_at(self) -> datetime:
        """Visits are a day apart; a visit's tests share its time."""
        return FLEET_START + timedelta(days=self.session)


def robot_id(index: int) -> str:
    """The id of robot ``index`` of a suite."""
    return f"bench-{index:02d}"


def robot_params(suite: Suite, index: int) -> ArmParams:
    """Robot ``index`` of the fleet: the nominal twin with its own parameters drawn once."""
    draw = Scenario(nuisance=Nuisance(parameter_scatter=suite.robot_scatter))
    return draw.realise(np.random.default_rng([suite.seed, index, 7]))


def cases(suite: Suite) -> list[Case]:
    """Every test of the suite, in recording order per robot."""
    out = []
    for r in range(suite.n_robots):
        conditions: list[tuple[str, str, str, float]] = (
            [("baseline", "healthy", "healthy", 0.0)] * suite.n_baseline
            + [("holdout", "healthy", "healthy", 0.0)] * suite.n_holdout
            + [("fault", fault, sev, fault_value(fault, share))
               for fault, levels in suite.severities.items() for sev, share in levels.items()]
            + [("change", name, "change", NONFAULT_CHANGES[name][1]) for name in suite.changes])
        for session, (role, fault, sev, value) in enumerate(conditions):
            if role == "fault":
                value = scattered_size(value, suite.size_scatter, suite.seed, r, session)
            for e, excited in enumerate(suite.excitations):
                seed = int(np.random.default_rng([suite.seed, r, session, e]).integers(2**31))
                out.append(Case(r, excited, role, session, fault, sev, value, seed))
    return out


def scenario(suite: Suite, case: Case, params: ArmParams) -> Scenario:
    """The scenario of one case on its robot."""
    s = Scenario(name=f"{case.fault}-{case.severity}", seed=case.seed, robot=params,
                 recorded_at=case.recorded_at.isoformat(),
                 nuisance=Nuisance(parameter_scatter=suite.test_scatter,
                                   sensor_noise=suite.sensor_noise,
                                   amplitude_jitter=suite.amplitude_jitter))
    s = s.with_overrides({"test.excited": case.excited, "test.posture": suite.posture,
                          "test.sensors": suite.response_set})
    if case.role == "change":
        path, factor = NONFAULT_CHANGES[case.fault]
        value = params
        for part in path.split("."):
            value = getattr(value, part)
        s = s.with_overrides({f"robot.{path}": float(value) * factor})
    elif case.fault != "healthy":
        s = s.with_overrides({f"faults.{case.fault}": case.value})
    return s


def simulate_case(suite: Suite, case: Case) -> Recording:
    """Simulate one case of the suite."""
    return scenario(suite, case, robot_params(suite, case.robot)).simulate()
