"""Scenarios of any serial robot: a TOML description of one simulated test, and running it.

The serial robot's counterpart of :mod:`jointscope.sim.scenario` (``jointscope simulate``
tells them apart by the ``spec`` key)::

    name = "ur5-elbow-friction"
    spec = "robots/ur5.toml"        # the robot spec, its drive file beside it (relative
                                    # to this file)
    seed = 1
    recorded_at = "2026-01-05T08:00:00+00:00"
    interval_days = 7.0             # between the tests of --repeat

    [test]
    excited = "elbow_joint"
    posture_deg = [0, -90, 0, -90, 0, 0]   # default: the drive file's reference posture
    plan = "ur5.elbow_joint.plan.toml"     # default: the one 'jointscope plan design' makes
    substeps = 32

    [excitation]
    amplitude = 0.03                # [rad/s]; default the plan's

    [faults]                        # added to the healthy robot, by joint name
    friction = { elbow_joint = 3.75 }      # Coulomb friction across the joint [N·m]
    backlash = { wrist_1_joint = 2e-4 }    # half-gap added to the gear's [rad]

    [nuisance]
    parameter_scatter = 0.01        # relative σ of the drives' parameters, per test
    sensor_noise = 2e-3             # RMS at the A/D [V]
    amplitude_jitter = 0.01

Unknown keys and unknown joints are :class:`ConfigError` s that name the key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from jointscope.config import apply_overrides, build, read_toml, to_data
from jointscope.errors import ConfigError
from jointscope.plan import TestPlan
from jointscope.recording import Recording
from jointscope.sim.scenario import Nuisance


@dataclass(frozen=True)
class SerialTest:
    excited: str = ""
    posture_deg: tuple[float, ...] | None = None
    plan: str | None = None
    substeps: int = 32


@dataclass(frozen=True)
class SerialExcitation:
    amplitude: float | None = None


@dataclass(frozen=True)
class SerialFaults:
    friction: Mapping[str, float] = field(default_factory=dict)
    backlash: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class SerialScenario:
    """One simulated test of a serial robot (module docstring for the file layout).

    ``root`` is the folder relative paths (``spec``, ``test.plan``) are read from."""

    spec: str
    name: str = "healthy"
    seed: int = 0
    recorded_at: str | None = None
    interval_days: float = 7.0
    test: SerialTest = field(default_factory=SerialTest)
    excitation: SerialExcitation = field(default_factory=SerialExcitation)
    faults: SerialFaults = field(default_factory=SerialFaults)
    nuisance: Nuisance = field(default_factory=Nuisance)  # the two-link twin's, as is
    root: str = "."

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ConfigError("scenario key 'seed' must be >= 0")
        if self.recorded_at is not None:
            try:
                datetime.fromisoformat(self.recorded_at)
            except (TypeError, ValueError):
                raise ConfigError("scenario key 'recorded_at' must be an ISO date and time, "
                                  f"got {self.recorded_at!r}") from None
        for key in ("parameter_scatter", "sensor_noise", "amplitude_jitter"):
            if getattr(self.nuisance, key) < 0:
                raise ConfigError(f"scenario key 'nuisance.{key}' must be >= 0")
        if self.nuisance.parameter_scatter >= 0.3:
            raise ConfigError("scenario key 'nuisance.parameter_scatter' must be below 0.3")
        if self.excitation.amplitude is not None and not self.excitation.amplitude > 0:
            raise ConfigError("scenario key 'excitation.amplitude' must be positive")
        robot = self.robot
        if not self.test.excited:
            raise ConfigError("scenario key 'test.excited' is required: one of "
                              f"{', '.join(robot.joint_names)}")
        self._joint("test.excited", self.test.excited)
        for kind in ("friction", "backlash"):
            for joint, value in getattr(self.faults, kind).items():
                self._joint(f"faults.{kind}.{joint}", joint)
                if not value >= 0:
                    raise ConfigError(f"scenario key 'faults.{kind}.{joint}' must be >= 0")
        if self.test.posture_deg is not None and len(self.test.posture_deg) != len(
                robot.joint_names):
            raise ConfigError(f"scenario key 'test.posture_deg' needs {len(robot.joint_names)} "
                              "angles, one per joint")

    def _joint(self, key: str, joint: str) -> None:
        names = self.robot.joint_names
        if joint not in names:
            raise ConfigError(f"scenario key {key!r}: no joint {joint!r}; joints are "
                              f"{', '.join(names)}")

    # -- loading ---------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], root: str | Path = ".") -> SerialScenario:
        data = dict(data)
        if "root" in data:
            raise ConfigError("unknown scenario key 'root'")
        data["root"] = str(root)
        return build(cls, data, "scenario")

    @classmethod
    def from_toml(cls, path: str | Path) -> SerialScenario:
        path = Path(path)
        data = read_toml(path, "scenario")
        try:
            return cls.from_dict(data, path.parent)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        data = to_data(self)
        data.pop("root")
        return data

    def with_overrides(self, overrides: Mapping[str, Any]) -> SerialScenario:
        """A copy with dotted keys replaced: ``{"test.excited": "wrist_1_joint"}``."""
        return SerialScenario.from_dict(apply_overrides(
            self.to_dict(), overrides, "scenario",
            open_tables=("faults.friction", "faults.backlash")), self.root)

    # -- the parts -------------------------------------------------------------------------

    def _path(self, p: str) -> Path:
        path = Path(p)
        return path if path.is_absolute() else Path(self.root) / path

    @property
    def robot(self):
        """The nominal robot (:class:`jointscope.sim.urdf.SerialRobot`)."""
        from jointscope.sim.serial_fleet import _load

        path = self._path(self.spec)
        if not path.exists():
            raise ConfigError(f"scenario key 'spec': no robot spec {path}")
        return _load(str(path.resolve()))

    @property
    def plan(self) -> TestPlan:
        """The test's plan: the file of ``test.plan``, else the design's."""
        if self.test.plan is not None:
            return TestPlan.from_toml(self._path(self.test.plan))
        from jointscope.sim.serial_fleet import _plan

        return _plan(str(self._path(self.spec).resolve()), self.test.excited,
                     self.test.posture_deg)

    def simulate(self, repeat_index: int = 0) -> Recording:
        """Run the test (seed + repeat_index) and return its Recording."""
        from jointscope.signal import sweep
        from jointscope.sim.arm import SensorChain
        from jointscope.sim.elements import Friction
        from jointscope.sim.serial import Faults, build_model, run_test, to_recording
        from jointscope.sim.serial_fleet import scattered_drives

        seed = self.seed + repeat_index
        rng = np.random.default_rng(seed)
        base = self.robot
        robot = dataclasses.replace(base, drives=scattered_drives(
            base.drives, rng, self.nuisance.parameter_scatter))
        posture = None if self.test.posture_deg is None else np.deg2rad(self.test.posture_deg)
        model = build_model(robot, posture)
        model.check_stability(self.test.excited)
        plan = self.plan
        ex = plan.excitation
        amp = self.excitation.amplitude or ex.amplitude
        if self.nuisance.amplitude_jitter:
            amp *= 1 + self.nuisance.amplitude_jitter * rng.standard_normal()
        u = sweep(plan.sample_rate, ex.duration, f_low=ex.f_low, f_high=ex.f_high,
                  amplitude=amp, mode=ex.mode,
                  cycles=plan.n_samples / plan.sample_rate / ex.duration)
        names = robot.joint_names
        faults = Faults(
            joint_friction={j: Friction(v) for j, v in self.faults.friction.items()},
            backlash={j: robot.drives[names.index(j)].backlash + v
                      for j, v in self.faults.backlash.items()})
        chain = SensorChain(noise=self.nuisance.sensor_noise)
        raw = run_test(model, self.test.excited, u, sample_rate=plan.sample_rate,
                       substeps=self.test.substeps, sensors=chain, faults=faults)
        when = None
        if self.recorded_at:
            when = (datetime.fromisoformat(self.recorded_at)
                    + timedelta(days=self.interval_days * repeat_index)).isoformat()
        return to_recording(model, self.test.excited, raw, rng, sample_rate=plan.sample_rate,
                            sensors=chain, posture_deg=0.0, recorded_at=when,
                            metadata={"scenario": self.name, "seed": seed,
                                      "faults": {"friction": dict(self.faults.friction),
                                                 "backlash": dict(self.faults.backlash)}})


def is_serial_scenario(data: Mapping[str, Any]) -> bool:
    """A scenario file's data describes a serial robot (it names a ``spec``)."""
    return "spec" in data


def load_scenario(path: str | Path):
    """A scenario file of either twin: :class:`SerialScenario` if it names a ``spec``, else
    :class:`jointscope.sim.scenario.Scenario`."""
    from jointscope.sim.scenario import Scenario

    if is_serial_scenario(read_toml(path, "scenario")):
        return SerialScenario.from_toml(path)
    return Scenario.from_toml(path)
