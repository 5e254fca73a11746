"""ROS 2 recordings (MCAP) → one uniformly resampled Recording.

A robot running ROS 2 logs its excitation command, its IMUs and its joint states as topics
at their own, slightly irregular rates. A **mapping** names, per channel, the topic and the
field of the message that carries it (dotted path, with an index for array fields)::

    mapping = {
        "u": {"topic": "/joint1/velocity_command", "field": "data", "role": "excitation",
              "quantity": "velocity_command", "unit": "V"},
        "A": {"topic": "/imu_link1", "field": "linear_acceleration.y",
              "quantity": "acceleration", "unit": "m/s^2"},
        "enc_shoulder": {"topic": "/joint_states", "field": "position", "index": 0,
                         "role": "auxiliary", "quantity": "angle", "unit": "rad"},
    }
    read("test.mcap", mapping=mapping, sample_rate=125.0)

A channel of a ``sensor_msgs/JointState`` topic can name its joint instead of an index
(``"joint": "elbow"``: looked up in each message's ``name`` list). The **preset**
``"ros2-joint-states"`` maps every joint of the JointState topic at once (see
:data:`PRESETS`): ``read("test.mcap", mapping="ros2-joint-states")``, or a mapping with
``preset = "ros2-joint-states"`` (optionally ``joint_states_topic``) and channel tables
that add to it or override it, e.g. the excitation's topic.

Message time is the header stamp where the message has one (sensor_msgs/Imu, JointState),
else the log time. Every channel is interpolated linearly onto one uniform time base at
``sample_rate`` (default: the median rate of the excitation topic) over the span all
channels cover. Decoding uses the message definitions stored in the file (mcap-ros2-support),
so no ROS installation is needed.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from jointscope.errors import ConfigError, FormatError, RecordingError
from jointscope.recording import ROLES, Channel, Recording, brief, positive_finite

_MAGIC = b"\x89MCAP0\r\n"
_CHANNEL_KEYS = {"topic", "field", "index", "joint", "role", "quantity", "unit", "location"}
_OPTIONAL = ", ".join(sorted(_CHANNEL_KEYS - {"topic", "field"}))

#: Largest resampled recording (values over all channels, float64): a file whose
#: timestamps span decades would otherwise ask for terabytes at 125 Hz.
MAX_VALUES = 2**28
#: Most samples per message of the busiest topic the resampling may produce (a 1 Hz topic
#: read at 100 Hz is the extreme a real recording needs).
MAX_UPSAMPLING = 100


#: Mapping presets: name → what it maps.
PRESETS: dict[str, str] = {
    "ros2-joint-states": (
        "every joint of the sensor_msgs/JointState topic (joint_states_topic, default "
        "/joint_states), by the names in its first message: enc_<joint> (position, angle "
        "[rad]), vel_<joint> (velocity [rad/s]) and eff_<joint> (effort [N*m]) as responses, "
        "for each of the three arrays the messages fill; the excitation u is std_msgs/Float64 "
        "'data' on /jointscope/velocity_command unless a channel table of the mapping has "
        "role = \"excitation\""),
}
#: The preset's excitation when the mapping gives none.
DEFAULT_COMMAND = {"topic": "/jointscope/velocity_command", "field": "data",
                   "role": "excitation", "quantity": "velocity_command", "unit": "rad/s"}
_JOINT_FIELDS = (("position", "enc", "angle", "rad"), ("velocity", "vel", "angular_velocity",
                                                        "rad/s"),
                 ("effort", "eff", "effort", "N*m"))


def _preset_of(mapping: object) -> tuple[str, str, dict] | None:
    """(preset, JointState topic, the other channel tables) of a preset mapping, or None."""
    if isinstance(mapping, str):
        name, topic, rest = mapping, "/joint_states", {}
    elif isinstance(mapping, Mapping) and "preset" in mapping:
        rest = {k: v for k, v in mapping.items() if k not in ("preset", "joint_states_topic")}
        name, topic = mapping["preset"], mapping.get("joint_states_topic", "/joint_states")
        if not isinstance(topic, str) or not topic:
            raise ConfigError(f"mapping: joint_states_topic must be a topic name, got "
                              f"{brief(topic)}")
    else:
        return None
    if name not in PRESETS:
        if isinstance(mapping, str):
            raise ConfigError(f"the mapping must be a table of channels or a preset's name "
                              f"({', '.join(PRESETS)}), got {brief(name)}")
        raise ConfigError(f"unknown mapping preset {brief(name)}; presets: "
                          f"{', '.join(PRESETS)} (or give a TOML file of channel tables)")
    return name, topic, rest


def _joint_states(path: Path, topic: str) -> tuple[list[str], list[str]]:
    """The joint names of a JointState topic's first message, and which of its position,
    velocity and effort arrays it fills (one value per joint)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True,
                                 decoder_factories=[DecoderFactory()])
            for _schema, _channel, _message, decoded in reader.iter_decoded_messages(
                    topics=[topic]):
                names = list(getattr(decoded, "name", None) or [])
                if not names or not all(isinstance(n, str) and n for n in names):
                    raise FormatError(f"{path.name}: topic {topic} does not name its joints "
                                      "(a sensor_msgs/JointState with a 'name' list)")
                if len(set(names)) != len(names):
                    raise FormatError(f"{path.name}: topic {topic} names a joint twice")
                filled = [f for f, *_ in _JOINT_FIELDS
                          if len(getattr(decoded, f, None) or []) == len(names)]
                return names, filled
    except FormatError:
        raise
    except Exception as exc:  # the mcap reader and decoder raise their own exception types
        raise FormatError(f"{path} is not a readable MCAP file: {type(exc).__name__}: "
                          f"{exc}") from None
    raise FormatError(f"{path.name} has no messages on topic {topic} (the preset's "
                      "JointState topic; set joint_states_topic)")


def expand_preset(path: Path, mapping: object) -> object:
    """A preset mapping (:data:`PRESETS`) made explicit for the file's joints; any other
    mapping as it is."""
    preset = _preset_of(mapping)
    if preset is None:
        return mapping
    _name, topic, rest = preset
    names, filled = _joint_states(Path(path), topic)
    out: dict[str, Any] = {}
    if not any(isinstance(v, Mapping) and v.get("role") == "excitation" for v in rest.values()):
        out["u"] = dict(DEFAULT_COMMAND)
    for field_name, prefix, quantity, unit in _JOINT_FIELDS:
        if field_name in filled:
            for j in names:
                out[f"{prefix}_{j}"] = {"topic": topic, "field": field_name, "joint": j,
                                        "quantity": quantity, "unit": unit, "location": j}
    if not filled:
        raise FormatError(f"{path.name}: the JointState messages on {topic} fill none of "
                          "position, velocity and effort")
    out.update(rest)
    return out


def is_format(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(8) == _MAGIC
    except OSError:
        return False


def check_mapping(mapping: object) -> dict[str, dict[str, Any]]:
    """The topic-to-channel mapping, checked: ConfigError naming the channel and the key.

    Parameters
    ----------
    mapping : mapping of str to mapping
        Per channel: ``topic`` (str) and ``field`` (dotted attribute path, e.g.
        ``"linear_acceleration.y"``), optionally ``index`` (int >= 0, for array fields),
        ``role`` (one of ROLES), ``quantity``, ``unit``, ``location`` (str). A TOML file of
        ``[channel]`` tables gives this.

    Returns
    -------
    dict of str to dict
        A plain copy of the mapping.
    """
    if not mapping:
        raise ConfigError("give the topic-to-channel mapping (channel = {topic = ..., field = "
                          "...}; see jointscope.io.mcap_ros2)")
    if not isinstance(mapping, Mapping):
        raise ConfigError(f"the mapping must be a table of channels, got {brief(mapping)}")
    out: dict[str, dict[str, Any]] = {}
    for name, spec in mapping.items():
        if not isinstance(name, str) or not name:
            raise ConfigError(f"mapping: channel names must be non-empty strings, got "
                              f"{brief(name)}")
        where = f"mapping of channel {name!r}"
        if not isinstance(spec, Mapping):
            raise ConfigError(f"{where} must be a table (topic = ..., field = ...), got "
                              f"{brief(spec)}")
        bad = sorted(str(k) for k in spec if k not in _CHANNEL_KEYS)
        if bad:
            raise ConfigError(f"{where}: unknown key {bad[0]!r}; it takes topic, field and "
                              f"optionally {_OPTIONAL}")
        for key in ("topic", "field"):
            if key not in spec:
                raise ConfigError(f"{where} needs {key!r} (and optionally {_OPTIONAL})")
        for key in ("topic", "field", "role", "quantity", "unit", "location"):
            if key in spec and not isinstance(spec[key], str):
                raise ConfigError(f"{where}: {key} must be a string, got {brief(spec[key])}")
        if not spec["topic"]:
            raise ConfigError(f"{where}: topic is empty")
        # Only public attribute names: a field like "__class__" would reach into Python.
        parts = spec["field"].split(".")
        if not all(p.isidentifier() and not p.startswith("_") for p in parts):
            raise ConfigError(f"{where}: field must be a dotted path of message fields, e.g. "
                              f"'linear_acceleration.y', got {brief(spec['field'])}")
        if "joint" in spec:
            if not isinstance(spec["joint"], str) or not spec["joint"]:
                raise ConfigError(f"{where}: joint must be a joint name (in the messages' "
                                  f"'name' list), got {brief(spec['joint'])}")
            if "index" in spec:
                raise ConfigError(f"{where}: give index or joint, not both")
        if "index" in spec:
            index = spec["index"]
            if not isinstance(index, int) or isinstance(index, bool) or index < 0:
                raise ConfigError(f"{where}: index must be an integer >= 0, got "
                                  f"{brief(index)}")
        if "role" in spec and spec["role"] not in ROLES:
            raise ConfigError(f"{where}: role must be one of {ROLES}, got {brief(spec['role'])}")
        out[name] = dict(spec)
    return out


def _field(msg: Any, path: str, index: int | None, joint: str | None = None) -> float:
    value = msg
    for part in path.split("."):
        value = getattr(value, part)
    if joint is not None:
        index = list(msg.name).index(joint)  # ValueError: not among this message's joints
    if index is not None:
        value = value[index]
    if not isinstance(value, numbers.Real):  # float("1.5") of a string field is not numeric
        raise TypeError(f"not a number: {brief(value)}")
    return float(value)


def _stamp(msg: Any, log_time_ns: int) -> float:
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is not None:
        sec, nanosec = getattr(stamp, "sec", 0), getattr(stamp, "nanosec", 0)
        if isinstance(sec, numbers.Real) and isinstance(nanosec, numbers.Real):
            t = float(sec) + 1e-9 * float(nanosec)
            if t > 0 and math.isfinite(t):
                return t
    return 1e-9 * log_time_ns


def recognised_preset(path: Path) -> str | None:
    """The preset a file given no mapping is read with: ``ros2-joint-states`` where it has
    that preset's topics (a ``sensor_msgs/msg/JointState`` on ``/joint_states`` and the
    command on ``/jointscope/velocity_command``), else None. So a ROS 2 bag of a robot's
    own signals needs no mapping, on the command line or uploaded to the service."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh, validate_crcs=True).get_summary()
    except Exception:  # an unreadable file: the read itself says why
        return None
    if summary is None:
        return None
    schemas = {c.topic: summary.schemas.get(c.schema_id) for c in summary.channels.values()}
    joint_states = schemas.get("/joint_states")
    if (joint_states is not None and joint_states.name == "sensor_msgs/msg/JointState"
            and DEFAULT_COMMAND["topic"] in schemas):
        return "ros2-joint-states"
    return None


def _samples(path: Path, mapping: dict[str, dict[str, Any]]
             ) -> dict[str, tuple[list[float], list[float]]]:
    """Per channel, the (time, value) of every message of its topic."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics = {spec["topic"] for spec in mapping.values()}
    samples: dict[str, tuple[list[float], list[float]]] = {n: ([], []) for n in mapping}
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True,
                                 decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is not None:
                present = {c.topic for c in summary.channels.values()}
                missing = sorted(topics - present)
                if missing:
                    raise FormatError(f"{path.name} has no topics {', '.join(missing)}; "
                                      f"it has {', '.join(sorted(present)) or 'none'}")
            for _schema, channel, message, decoded in reader.iter_decoded_messages(
                    topics=sorted(topics)):
                t = _stamp(decoded, message.log_time)
                for name, spec in mapping.items():
                    if spec["topic"] == channel.topic:
                        try:
                            v = _field(decoded, spec["field"], spec.get("index"),
                                       spec.get("joint"))
                        except (AttributeError, IndexError, KeyError, TypeError, ValueError):
                            raise FormatError(
                                f"topic {channel.topic}: no numeric field {spec['field']!r}"
                                + (f"[{spec['index']}]" if "index" in spec else "")
                                + (f" of joint {spec['joint']!r}" if "joint" in spec else "")
                            ) from None
                        if not math.isfinite(v):
                            raise FormatError(
                                f"{path.name}: channel {name!r} (topic {channel.topic}, field "
                                f"{spec['field']}) has a NaN/Inf value at log time "
                                f"{message.log_time} ns")
                        samples[name][0].append(t)
                        samples[name][1].append(v)
    except FormatError:
        raise
    except Exception as exc:  # the mcap reader and decoder raise their own exception types
        raise FormatError(f"{path} is not a readable MCAP file: {type(exc).__name__}: "
                          f"{exc}") from None
    return samples


def read(path: Path, *, mapping: Mapping[str, Any] | str | None = None,
         sample_rate: float | None = None) -> Recording:
    """Read the mapped topics of a ROS 2 MCAP file as one Recording.

    ``mapping`` is a table of channels (:func:`check_mapping`), a preset's name
    (:data:`PRESETS`), or a table with ``preset`` and channel tables that add to it; None
    for a file with a preset's topics (:func:`recognised_preset`).

    Raises
    ------
    ConfigError
        For a missing or bad mapping (see :func:`check_mapping`) or sample rate.
    FormatError
        For a file that is not a readable MCAP file, lacks a mapped topic or field, holds
        non-finite values, or whose topics do not overlap in time.
    """
    try:
        import mcap.reader  # noqa: F401
        import mcap_ros2.decoder  # noqa: F401
    except ImportError:
        raise FormatError("reading MCAP needs mcap and mcap-ros2-support: "
                          "pip install 'jointscope[io]'") from None
    path = Path(path)
    if not mapping and path.is_file():
        mapping = recognised_preset(path) or mapping
    if _preset_of(mapping) is not None and not path.is_file():
        raise FormatError(f"file not found: {path}")
    mapping = check_mapping(expand_preset(path, mapping))
    if sample_rate is not None and not positive_finite(sample_rate):
        raise ConfigError(f"sample_rate must be a positive finite number [Hz], got "
                          f"{brief(sample_rate)}")
    samples = _samples(path, mapping)
    empty = [n for n, (t, _) in samples.items() if len(t) < 2]
    if empty:
        raise FormatError(f"{path.name}: fewer than two messages for {', '.join(empty)}")
    series = {}
    for name, (t, v) in samples.items():
        order = np.argsort(t, kind="stable")
        series[name] = (np.asarray(t)[order], np.asarray(v)[order])
    roles = {n: spec.get("role", "response") for n, spec in mapping.items()}
    if sample_rate is None:
        ex = [n for n, r in roles.items() if r == "excitation"] or list(mapping)
        step = float(np.median(np.diff(series[ex[0]][0])))
        if not step > 0:
            raise FormatError(f"{path.name}: cannot tell the sample rate of channel {ex[0]!r} "
                              "(its messages share time stamps); give sample_rate")
        sample_rate = 1.0 / step
    start = max(t[0] for t, _ in series.values())
    stop = min(t[-1] for t, _ in series.values())
    span = (stop - start) * sample_rate
    if not span < MAX_VALUES / len(mapping):
        raise FormatError(f"{path.name}: resampling {stop - start:.6g} s at {sample_rate:.6g} "
                          f"Hz would give more than {MAX_VALUES} values; give a lower "
                          "sample_rate")
    # A few kB of messages with forged stamps (or a wild sample_rate) must not become
    # gigabytes of interpolated samples: no more than MAX_UPSAMPLING samples per message of
    # the busiest topic.
    busiest = max(len(t) for t, _ in series.values())
    if span > MAX_UPSAMPLING * busiest:
        raise FormatError(f"{path.name}: resampling {busiest} messages over "
                          f"{stop - start:.6g} s at {sample_rate:.6g} Hz would give "
                          f"{span:.3g} samples, more than {MAX_UPSAMPLING} per message; check "
                          "the time stamps or give a lower sample_rate")
    n = int(np.floor(span)) + 1
    if n < 2:
        raise FormatError(f"{path.name}: the mapped topics do not overlap in time")
    grid = start + np.arange(n) / sample_rate
    with np.errstate(over="ignore", invalid="ignore"):
        data = np.stack([np.interp(grid, *series[name]) for name in mapping])
    bad = [name for name, row in zip(mapping, data, strict=True) if not np.isfinite(row).all()]
    if bad:
        # Every value read was finite (checked above): interpolating overflowed.
        raise FormatError(f"{path.name}: channel {bad[0]!r} holds values too large to "
                          f"resample (|value| up to {np.max(np.abs(series[bad[0]][1])):.3g})")
    channels = tuple(Channel(name=name, role=roles[name],
                             quantity=spec.get("quantity", "acceleration"),
                             unit=spec.get("unit", ""), location=spec.get("location", ""))
                     for name, spec in mapping.items())
    try:
        return Recording(channels, data, float(sample_rate),
                         {"source": str(path), "start_time_s": float(start)})
    except RecordingError as exc:
        raise FormatError(f"{path.name}: {exc}") from None


def write(obj: Any, path: Path, **options: Any) -> None:
    raise FormatError("jointscope reads ROS 2 MCAP files; it does not write them")
