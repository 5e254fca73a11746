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

Message time is the header stamp where the message has one (sensor_msgs/Imu, JointState),
else the log time. Every channel is interpolated linearly onto one uniform time base at
``sample_rate`` (default: the median rate of the excitation topic) over the span all
channels cover. Decoding uses the message definitions stored in the file (mcap-ros2-support),
so no ROS installation is needed.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from jointscope.errors import FormatError, RecordingError
from jointscope.recording import Channel, Recording

_MAGIC = b"\x89MCAP0\r\n"
_CHANNEL_KEYS = {"topic", "field", "index", "role", "quantity", "unit", "location"}


def is_format(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(8) == _MAGIC
    except OSError:
        return False


def _field(msg: Any, path: str, index: int | None) -> float:
    value = msg
    for part in path.split("."):
        value = getattr(value, part)
    if index is not None:
        value = value[index]
    return float(value)


def _stamp(msg: Any, log_time_ns: int) -> float:
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is not None:
        t = float(getattr(stamp, "sec", 0)) + 1e-9 * float(getattr(stamp, "nanosec", 0))
        if t > 0:
            return t
    return 1e-9 * log_time_ns


def read(path: Path, *, mapping: Mapping[str, Mapping[str, Any]] | None = None,
         sample_rate: float | None = None) -> Recording:
    """Read the mapped topics of a ROS 2 MCAP file as one Recording."""
    try:
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        raise FormatError("reading MCAP needs mcap and mcap-ros2-support: "
                          "pip install 'jointscope[io]'") from None
    path = Path(path)
    if not mapping:
        raise FormatError(f"{path.name}: give the topic-to-channel mapping (see "
                          "jointscope.io.mcap_ros2)")
    for name, spec in mapping.items():
        bad = set(spec) - _CHANNEL_KEYS
        if bad or "topic" not in spec or "field" not in spec:
            optional = ", ".join(sorted(_CHANNEL_KEYS - {"topic", "field"}))
            unknown = f"; unknown {sorted(bad)[0]!r}" if bad else ""
            raise FormatError(f"mapping of channel {name!r} needs 'topic' and 'field' "
                              f"(and optionally {optional}){unknown}")
    topics = {spec["topic"] for spec in mapping.values()}
    samples: dict[str, tuple[list[float], list[float]]] = {n: ([], []) for n in mapping}
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            present = {c.topic for c in reader.get_summary().channels.values()} \
                if reader.get_summary() else None
            if present is not None:
                missing = sorted(topics - present)
                if missing:
                    raise FormatError(f"{path.name} has no topics {', '.join(missing)}; "
                                      f"it has {', '.join(sorted(present))}")
            for _schema, channel, message, decoded in reader.iter_decoded_messages(
                    topics=sorted(topics)):
                t = _stamp(decoded, message.log_time)
                for name, spec in mapping.items():
                    if spec["topic"] == channel.topic:
                        try:
                            v = _field(decoded, spec["field"], spec.get("index"))
                        except (AttributeError, IndexError, TypeError, ValueError):
                            raise FormatError(
                                f"topic {channel.topic}: no numeric field {spec['field']!r}"
                                + (f"[{spec['index']}]" if "index" in spec else "")) from None
                        samples[name][0].append(t)
                        samples[name][1].append(v)
    except FormatError:
        raise
    except Exception as exc:  # the mcap reader raises its own exception types
        raise FormatError(f"{path} is not a readable MCAP file: {exc}") from None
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
        sample_rate = 1.0 / float(np.median(np.diff(series[ex[0]][0])))
    start = max(t[0] for t, _ in series.values())
    stop = min(t[-1] for t, _ in series.values())
    n = int(np.floor((stop - start) * sample_rate)) + 1
    if n < 2:
        raise FormatError(f"{path.name}: the mapped topics do not overlap in time")
    grid = start + np.arange(n) / sample_rate
    data = np.stack([np.interp(grid, *series[name]) for name in mapping])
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
