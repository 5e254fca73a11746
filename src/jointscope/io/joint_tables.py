"""Tables of a controller's joint signals, recognised by their column names.

Two layouts (docs/format.md, "Controller logs"):

* **UR RTDE** logs (Universal Robots' ``record.py`` and the like): columns ``timestamp`` [s],
  ``actual_q_<k>`` [rad], ``actual_qd_<k>`` [rad/s], ``actual_current_<k>`` [A] and
  ``target_qd_<k>`` [rad/s] for joints k = 0..5 (named as in UR's URDF:
  ``shoulder_pan_joint`` … ``wrist_3_joint``). Other columns are left out.
* **Generic**: columns ``command_<joint>`` (the velocity command), ``position_<joint>``,
  ``velocity_<joint>``, ``effort_<joint>`` for any joint names, and optionally ``time`` [s].

The excited joint is the one whose command varies; a test excites one joint, so several
varying commands, or none, are errors. The recording has the command as excitation ``u``,
and per joint ``enc_<joint>`` (angle), ``vel_<joint>`` (angular_velocity) and
``eff_<joint>`` (current for RTDE, effort otherwise) as responses; its metadata name the
excited joint and the layout. The sample rate is the caller's, else 1 / the median step of
the time column; a time column with gaps (a step over 1.5 × the median) or going back is an
error, since the FRF needs uniform samples.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from jointscope.errors import FormatError, RecordingError
from jointscope.recording import Channel, Recording

#: UR's joints, in RTDE's order (the names of UR's URDF, as the serial twin's UR5 uses).
UR_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
             "wrist_2_joint", "wrist_3_joint")

#: Response channels per joint: name prefix → (quantity, unit) by layout.
_SIGNALS = {"rtde": {"enc": ("actual_q", "angle", "rad"),
                     "vel": ("actual_qd", "angular_velocity", "rad/s"),
                     "eff": ("actual_current", "current", "A")},
            "generic": {"enc": ("position", "angle", "rad"),
                        "vel": ("velocity", "angular_velocity", "rad/s"),
                        "eff": ("effort", "effort", "")}}
_COMMAND = {"rtde": "target_qd", "generic": "command"}
_TIME = {"rtde": "timestamp", "generic": "time"}
LAYOUTS = ("rtde", "generic")

_RTDE_COL = re.compile(r"^(actual_q|actual_qd|actual_current|target_qd)_(\d+)$")
_GENERIC_COL = re.compile(r"^(command|position|velocity|effort)_(.+)$")


@dataclass(frozen=True)
class JointLayout:
    """A table recognised as a controller log.

    Attributes
    ----------
    name : {"rtde", "generic"}
    joints : tuple of str
        The joints, in the order of their first column.
    columns : dict of (str, str) to int
        (signal, joint) → column index; signal is the layout's column stem
        (``actual_q``, ``position``, ``command`` ...).
    time : int or None
        Column of the time [s], if the table has one.
    """

    name: str
    joints: tuple[str, ...]
    columns: Mapping[tuple[str, str], int]
    time: int | None


def detect(header: Sequence[str] | None) -> JointLayout | None:
    """The layout of a table's column names, or None if it is neither."""
    if not header:
        return None
    names = [h.strip() for h in header]
    for layout, pattern in (("rtde", _RTDE_COL), ("generic", _GENERIC_COL)):
        columns: dict[tuple[str, str], int] = {}
        joints: list[str] = []
        for i, h in enumerate(names):
            m = pattern.match(h)
            if not m:
                continue
            stem, key = m.group(1), m.group(2)
            joint = key
            if layout == "rtde":
                k = int(key)
                joint = UR_JOINTS[k] if k < len(UR_JOINTS) else f"joint_{k}"
            columns.setdefault((stem, joint), i)
            if joint not in joints:
                joints.append(joint)
        stems = {s for s, _ in columns}
        if _COMMAND[layout] in stems and stems - {_COMMAND[layout]}:
            time = names.index(_TIME[layout]) if _TIME[layout] in names else None
            return JointLayout(layout, tuple(joints), columns, time)
    return None


def sample_rate_of(t: np.ndarray, name: str) -> float:
    """1 / the median step of a time column [s], after checking the steps are uniform."""
    steps = np.diff(t)
    if steps.size == 0:
        raise FormatError(f"{name}: one row only; a test needs many samples")
    step = float(np.median(steps))
    if not step > 0:
        raise FormatError(f"{name}: its time column does not advance (median step "
                          f"{step:g} s); give the sample rate (--sample-rate)")
    back = np.flatnonzero(steps <= 0)
    if back.size:
        raise FormatError(f"{name}: its time column goes back or repeats at row "
                          f"{int(back[0]) + 2} of the data; the log is out of order")
    gaps = np.flatnonzero(steps > 1.5 * step)
    if gaps.size:
        raise FormatError(f"{name}: {gaps.size} gaps in its time column (the first after "
                          f"row {int(gaps[0]) + 1} of the data: {steps[gaps[0]]:.4g} s against "
                          f"a step of {step:.4g} s): samples were dropped; cut the log to a "
                          "gap-free stretch")
    rate = 1.0 / step
    # Time stamps in seconds carry round-off: 124.99999999999989 Hz is the 125 Hz it was.
    whole = round(rate)
    return float(whole) if whole > 0 and abs(rate - whole) <= 1e-6 * rate else rate


def to_recording(layout: JointLayout, data: np.ndarray, name: str, *,
                 sample_rate: float | None = None,
                 metadata: Mapping[str, Any] | None = None) -> Recording:
    """The controller log's Recording (module docstring).

    Parameters
    ----------
    layout : JointLayout
    data : ndarray, shape (n_rows, n_columns)
    name : str
        The file's name, for messages.
    sample_rate : float, optional
        [Hz]; default: from the time column.
    metadata : mapping, optional
        Merged into the recording's (a sidecar's ``[metadata]``); the excited joint found
        from the commands is not overridden by it unless it names the same joint.

    Raises
    ------
    FormatError
        No varying command or several, a joint with a command but no signal, no sample rate
        (no time column and none given), a time column with gaps.
    """
    cmd = _COMMAND[layout.name]
    commands = {j: layout.columns[(cmd, j)] for j in layout.joints if (cmd, j) in layout.columns}
    moving = [j for j, c in commands.items() if np.ptp(data[:, c]) > 0]
    if not moving:
        raise FormatError(f"{name}: no joint's command ({cmd}_*) varies; the test's excited "
                          "joint follows a varying velocity command")
    if len(moving) > 1:
        raise FormatError(f"{name}: the commands of several joints vary ({', '.join(moving)}); "
                          "a test excites one joint — cut the log to one joint's sweep")
    excited = moving[0]
    if sample_rate is None:
        if layout.time is None:
            raise FormatError(f"{name}: no {_TIME[layout.name]!r} column; give the sample rate "
                              "(--sample-rate)")
        sample_rate = sample_rate_of(data[:, layout.time], name)
    channels = [Channel("u", "excitation", "velocity_command", "rad/s", excited)]
    rows = [data[:, commands[excited]]]
    for joint in layout.joints:
        for prefix, (stem, quantity, unit) in _SIGNALS[layout.name].items():
            col = layout.columns.get((stem, joint))
            if col is not None:
                channels.append(Channel(f"{prefix}_{joint}", "response", quantity, unit, joint))
                rows.append(data[:, col])
    if len(channels) == 1:
        raise FormatError(f"{name}: the table has commands but no joint signals")
    meta = {"source": name, "layout": layout.name, **dict(metadata or {})}
    given = meta.get("excited_joint")
    if given is not None and given != excited:
        raise FormatError(f"{name}: its metadata say joint {given!r} was excited, but the "
                          f"command of {excited!r} is the one that varies")
    meta["excited_joint"] = excited
    if layout.time is not None:
        meta["start_time_s"] = float(data[0, layout.time])
    try:
        return Recording(tuple(channels), np.stack(rows), sample_rate, meta)
    except RecordingError as exc:
        raise FormatError(f"{name}: {exc}") from None
