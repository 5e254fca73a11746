"""RobotSpec: a robot's joints in chain order, its sensors on the links, its excitation sources.

```toml
id = "cell3-r2"
model = "twin-2link"
cell = "line 3 / cell 3"  # optional: a free-form group the dashboard filters by
schedule_days = 14       # optional: days between tests (default 30); longer is overdue

[[joints]]               # base to tip
name = "shoulder"
excitable = true
[[joints]]
name = "elbow"
excitable = true

[sensors.A]              # link k lies distal to joints 0..k-1 (link 1 follows the shoulder)
link = 1
position = 0.1           # [m] from the link's proximal joint
[sensors.B]
link = 1
position = 0.65
[sensors.C]
link = 2
position = 0.05
[sensors.D]
link = 2
position = 0.6

[sensors.enc_elbow]      # a joint-side sensor: one of the controller's own signals
joint = "elbow"
kind = "encoder"         # encoder | velocity | effort (motor current or torque)
unit = "rad"             # optional, as is resolution (the signal's smallest step)

[calibration.A]          # optional, per recorded channel: physical = (counts - offset) * gain
offset = 0.0
gain = 1.0
full_scale = 2.5
```

A joint-side sensor sits at its joint: in chain order at the start of the link the joint
drives. The sensors' order along the chain is what localisation uses: a change that appears at a
sensor and at every sensor distal to it, but not proximally, lies across the joint between.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from jointscope.config import KeyedBy, build, load_toml, to_data
from jointscope.errors import ConfigError


@dataclass(frozen=True)
class JointSpec:
    name: str
    excitable: bool = True


#: Kinds of joint-side sensors (the controller's own signals) → the recording quantity
#: whose FRF form they give: encoder angle (receptance), joint velocity (mobility), motor
#: current or torque (effort; see :data:`jointscope.recording.FORM_OF_QUANTITY`).
JOINT_SENSOR_KINDS: dict[str, str] = {"encoder": "angle", "velocity": "angular_velocity",
                                      "effort": "effort"}


@dataclass(frozen=True)
class SensorSpec:
    """One response sensor: on a link (``link``, ``position``) or at a joint (``joint``,
    ``kind``).

    A joint-side sensor is one of the controller's own signals — the joint's encoder angle,
    its velocity, or its motor's current or torque (``kind`` "encoder", "velocity",
    "effort"). Its ``link`` is filled in from the joint (the link the joint drives, so
    chain order puts it at that joint) and its ``position`` is 0.
    """

    name: str
    link: int = 0  # 1-based: link k follows joint k-1 (0-based) in the chain
    position: float = 0.0  # [m] from the link's proximal joint
    #: Joint-side sensors: the joint's name ("" for a sensor on a link).
    joint: str = ""
    #: Joint-side sensors: "encoder", "velocity" or "effort" ("" for a sensor on a link).
    kind: str = ""
    #: Smallest step of the signal in its unit (an encoder's count [rad], a current
    #: sensor's LSB [A]); None if not known. Informative, for data-quality checks.
    resolution: float | None = None
    #: Unit of the signal, e.g. "rad", "rad/s", "A", "N*m" ("" if not given).
    unit: str = ""

    @property
    def joint_side(self) -> bool:
        """True for one of the controller's own signals (a sensor at a joint)."""
        return bool(self.joint)


def _joint_side(s: SensorSpec, joints: list[str]) -> SensorSpec:
    """A sensor checked for its side: a link sensor as given, a joint-side one with its
    link and position filled in from its joint."""
    key = f"sensors.{s.name}"
    if not s.joint and not s.kind:
        if s.resolution is not None or s.unit:
            raise ConfigError(f"robot spec key {key!r}: resolution and unit are for sensors "
                              "at a joint (joint = ..., kind = ...)")
        if s.link == 0:
            raise ConfigError(f"robot spec key {key!r} needs link = K (a sensor on a link) "
                              'or joint = "NAME" with kind = "encoder" | "velocity" | "effort"'
                              " (one of the controller's signals)")
        return s
    if not s.joint:
        raise ConfigError(f"robot spec key {key + '.kind'!r} is for a sensor at a joint: give "
                          f"its joint (joint = \"NAME\", one of {', '.join(joints)})")
    if s.joint not in joints:
        raise ConfigError(f"robot spec key {key + '.joint'!r}: no joint {s.joint!r} (joints: "
                          f"{', '.join(joints)})")
    if s.kind not in JOINT_SENSOR_KINDS:
        raise ConfigError(f"robot spec key {key + '.kind'!r} must be one of "
                          f"{', '.join(JOINT_SENSOR_KINDS)}, got {s.kind!r}")
    link = joints.index(s.joint) + 1
    if s.link not in (0, link) or s.position != 0.0:
        raise ConfigError(f"robot spec key {key!r}: a sensor at joint {s.joint!r} sits at "
                          f"link {link}, position 0; leave link and position out")
    if s.resolution is not None and not (s.resolution > 0 and s.resolution < float("inf")):
        raise ConfigError(f"robot spec key {key + '.resolution'!r} must be a positive number "
                          f"(the signal's smallest step in its unit), got {s.resolution!r}")
    return dataclasses.replace(s, link=link)


@dataclass(frozen=True)
class Calibration:
    offset: float = 0.0
    gain: float = 1.0
    full_scale: float | None = None


#: Keys of a robot's own condition limits (``[limits]``; jointscope.monitor.assess.Limits).
LIMIT_KEYS = ("alert", "alarm", "emergency", "rate_horizon", "rate_window", "min_jump",
              "common_change", "min_trend_tests", "min_trend_days", "friction_nm",
              "backlash_arcmin")
#: Days between tests when a robot's spec gives no ``schedule_days``: a robot with no test
#: for longer is overdue (the dashboard's filter).
DEFAULT_SCHEDULE_DAYS = 30.0
#: Of those, the ones that count tests (the file may write them 5 or 5.0).
_INTEGER_LIMITS = ("rate_window", "min_trend_tests")


@dataclass(frozen=True)
class RobotSpec:
    """A robot as the maintenance engine sees it.

    ``limits`` overrides the engine's default condition limits for this robot (e.g. a lower
    alert limit for a critical cell); the values are checked when the robot is added.
    """

    id: str
    model: str = ""
    joints: tuple[JointSpec, ...] = ()
    # The file writes the sensors as a table by name: [sensors.A] link = 1 ...
    sensors: Annotated[tuple[SensorSpec, ...], KeyedBy("name")] = ()
    calibration: Mapping[str, Calibration] = field(default_factory=dict)
    limits: Mapping[str, float] = field(default_factory=dict)
    #: A free-form group (cell, line) the dashboard filters by; "" for none.
    cell: str = ""
    #: Days between tests; a robot without a test for longer is overdue (None: the
    #: default, :data:`DEFAULT_SCHEDULE_DAYS`).
    schedule_days: float | None = None

    def __post_init__(self) -> None:
        for key in self.limits:
            if key not in LIMIT_KEYS:
                raise ConfigError(f"unknown robot spec key {'limits.' + key!r} (known: "
                                  f"{', '.join(LIMIT_KEYS)})")
        object.__setattr__(self, "limits", {k: int(v) if k in _INTEGER_LIMITS else float(v)
                                            for k, v in self.limits.items()})
        if not self.id or not isinstance(self.id, str):
            raise ConfigError("robot spec key 'id' must be a non-empty string")
        if not self.joints:
            raise ConfigError("robot spec needs at least one entry in 'joints'")
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ConfigError("robot spec key 'joints': joint names must be unique")
        if not self.sensors:
            raise ConfigError("robot spec needs at least one entry in 'sensors'")
        object.__setattr__(self, "sensors", tuple(_joint_side(s, names)
                                                  for s in self.sensors))
        for s in self.sensors:
            if not 1 <= s.link <= len(self.joints):
                raise ConfigError(f"robot spec key {f'sensors.{s.name}.link'!r} must be between 1 "
                                  f"and {len(self.joints)} (links follow the joints)")
        for name in self.calibration:
            if name not in {s.name for s in self.sensors}:
                raise ConfigError(f"robot spec key {'calibration.' + name!r}: no such sensor")
        if not isinstance(self.cell, str) or len(self.cell) > 128:
            raise ConfigError("robot spec key 'cell' must be a string of at most 128 "
                              "characters")
        if self.schedule_days is not None:
            if isinstance(self.schedule_days, bool) or not self.schedule_days > 0:
                raise ConfigError("robot spec key 'schedule_days' must be a positive number "
                                  f"of days, got {self.schedule_days!r}")
            object.__setattr__(self, "schedule_days", float(self.schedule_days))

    @property
    def joint_sensors(self) -> list[SensorSpec]:
        """The joint-side sensors (the controller's signals), in chain order."""
        return [s for s in self.sensors_in_chain_order() if s.joint_side]

    @property
    def schedule(self) -> float:
        """Days between tests: ``schedule_days``, else :data:`DEFAULT_SCHEDULE_DAYS`."""
        return DEFAULT_SCHEDULE_DAYS if self.schedule_days is None else self.schedule_days

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def sensor_names(self) -> list[str]:
        return [s.name for s in self.sensors]

    def sensors_in_chain_order(self) -> list[SensorSpec]:
        """Sensors from the base outwards (by link, then position on the link)."""
        return sorted(self.sensors, key=lambda s: (s.link, s.position))

    def sensor(self, name: str) -> SensorSpec:
        for s in self.sensors:
            if s.name == name:
                return s
        raise ConfigError(f"robot {self.id!r} has no sensor {name!r}; sensors are "
                          f"{', '.join(self.sensor_names)}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobotSpec:
        """Build from nested mappings as in the TOML layout (module docstring); unknown keys
        and values of the wrong type raise ConfigError naming the key."""
        return build(cls, data, "robot spec")

    @classmethod
    def from_toml(cls, path: str | Path) -> RobotSpec:
        """Load a robot spec file; errors name the file and the key."""
        return load_toml(path, "robot spec", cls.from_dict)

    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict in the TOML layout (JSON-ready: an unset full scale and empty
        limits are left out, as TOML has no null)."""
        data = to_data(self)
        for s in data["sensors"].values():
            # Old specs read back unchanged: a link sensor writes only link and position, a
            # joint-side one its joint, kind and what it gives of resolution and unit.
            if s["joint"]:
                del s["link"], s["position"]
                if s["resolution"] is None:
                    del s["resolution"]
                if not s["unit"]:
                    del s["unit"]
            else:
                for key in ("joint", "kind", "resolution", "unit"):
                    del s[key]
        for c in data["calibration"].values():
            if c["full_scale"] is None:
                del c["full_scale"]
        if not data["limits"]:
            del data["limits"]
        if not data["cell"]:
            del data["cell"]
        if data["schedule_days"] is None:
            del data["schedule_days"]
        return data
