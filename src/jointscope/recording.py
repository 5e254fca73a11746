"""Recordings: named channels sampled together, with their roles, and their validation.

A :class:`Recording` holds what a test measured: the excitation (the velocity command), the
responses (accelerometers) and auxiliary channels (encoders, control effort), all at one
sample rate. Problems that make analysis impossible raise :class:`RecordingError`;
problems that only degrade it (clipped samples) come back as warnings.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, date, datetime
from typing import Any

import numpy as np

from jointscope.errors import RecordingError

ROLES: tuple[str, ...] = ("excitation", "response", "auxiliary")

#: FRF form implied by a response quantity.
FORM_OF_QUANTITY: dict[str, str] = {
    "acceleration": "inertance",
    "velocity": "mobility",
    "angular_velocity": "mobility",
    "displacement": "receptance",
    "angle": "receptance",
    "position": "receptance",
    # Motor current or torque: at high frequency the effort is inertia × acceleration, so
    # its FRF from a velocity command behaves as an inertance; measured best-conditioned
    # for the Hilbert check of the four forms tried (docs/method.md, "Joint-side sensors").
    "effort": "inertance",
    "torque": "inertance",
    "current": "inertance",
}

#: Samples within one 12-bit step of the rail count as clipped.
_RAIL_TOLERANCE = 2.0**-11

#: Largest finite float64; wider floats beyond it cannot be stored as float64 samples.
_FLOAT64_MAX = float(np.finfo(np.float64).max)


def brief(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for error messages about untrusted input.

    A file can hold a megabyte-long "channel name"; quoting all of it would flood the log.
    """
    if isinstance(value, np.generic):  # numpy 2 shows np.float64(1.5); say 1.5
        value = value.item()
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_real_number(value: object) -> bool:
    """True for int and float values (Python or numpy), False for bool, str, complex, ..."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def positive_finite(value: object) -> bool:
    """True for a real number that is finite and > 0."""
    return is_real_number(value) and math.isfinite(value) and value > 0


@dataclass(frozen=True)
class Channel:
    """Description of one recorded channel.

    Attributes
    ----------
    name : str
        Unique name, e.g. ``"A"`` or ``"acc_elbow"``.
    role : {"excitation", "response", "auxiliary"}
    quantity : str
        Physical quantity, e.g. ``"acceleration"``, ``"velocity_command"``, ``"angle"``.
        A response's quantity sets its FRF form (:data:`FORM_OF_QUANTITY`): the
        controller's signals are ``"angle"`` (an encoder: receptance),
        ``"angular_velocity"`` (mobility) and ``"effort"``, ``"torque"`` or ``"current"``
        (a motor's effort: inertance).
    unit : str
        Unit of the samples, e.g. ``"m/s^2"`` or ``"V"``.
    location : str
        Where the sensor sits, e.g. ``"link1@1/7"``.
    full_scale : float or None
        The A/D rail in the channel's unit (e.g. 2.5 for a ±2.5 V converter); samples at the
        rail are reported as clipped.
    """

    name: str
    role: str = "response"
    quantity: str = "acceleration"
    unit: str = ""
    location: str = ""
    full_scale: float | None = None

    def __post_init__(self) -> None:
        # The type checks come first: a numpy array as a name would make `not name` raise.
        if not isinstance(self.name, str) or not self.name:
            raise RecordingError(f"every channel needs a non-empty name, got {brief(self.name)}")
        if not isinstance(self.role, str) or self.role not in ROLES:
            raise RecordingError(
                f"channel {brief(self.name)} has role {brief(self.role)}; expected one of {ROLES}"
            )
        for attr in ("quantity", "unit", "location"):
            value = getattr(self, attr)
            if not isinstance(value, str):
                raise RecordingError(
                    f"channel {brief(self.name)}: {attr} must be a string, got {brief(value)}"
                )
        if self.full_scale is not None and not positive_finite(self.full_scale):
            raise RecordingError(
                f"channel {brief(self.name)}: full_scale must be a positive finite number, "
                f"got {brief(self.full_scale)}"
            )

    @property
    def frf_form(self) -> str:
        """FRF form of a response measured in this quantity (inertance if unknown)."""
        return FORM_OF_QUANTITY.get(self.quantity, "inertance")


@dataclass(frozen=True, eq=False)
class Recording:
    """Channels sampled together at one rate.

    Attributes
    ----------
    channels : tuple of Channel
    data : ndarray, shape (n_channels, n_samples), float64
        Samples in each channel's unit.
    sample_rate : float
        [Hz].
    metadata : dict
        Free-form JSON-compatible information (robot, test configuration, time).
    """

    channels: tuple[Channel, ...]
    data: np.ndarray
    sample_rate: float
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            channels = tuple(self.channels)
        except TypeError:
            raise RecordingError(f"channels must be a sequence of Channel, got "
                                 f"{brief(self.channels)}") from None
        for ch in channels:
            if not isinstance(ch, Channel):
                raise RecordingError(f"channels must be Channel objects, got {brief(ch)}")
        object.__setattr__(self, "channels", channels)
        data = _as_float64(self.data)
        data.setflags(write=False)
        object.__setattr__(self, "data", data)
        if not isinstance(self.metadata, Mapping):
            raise RecordingError(
                f"recording metadata must be a mapping of keys to values, got "
                f"{brief(self.metadata)}")
        object.__setattr__(self, "metadata", dict(self.metadata))
        if not positive_finite(self.sample_rate):
            raise RecordingError(
                f"sample rate must be a positive finite number [Hz], got {brief(self.sample_rate)}")
        object.__setattr__(self, "sample_rate", float(self.sample_rate))
        if data.ndim != 2:
            raise RecordingError(f"data must have shape (n_channels, n_samples), got {data.shape}")
        if data.shape[0] != len(self.channels):
            raise RecordingError(
                f"{len(self.channels)} channels described but data has {data.shape[0]} rows"
            )
        if data.shape[1] < 2:
            raise RecordingError("a recording needs at least two samples")
        names = [c.name for c in self.channels]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise RecordingError(f"duplicate channel names: {', '.join(dupes)}")
        bad = ~np.isfinite(data)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            count = int(bad[row].sum())
            raise RecordingError(
                f"channel {names[row]!r} has {count} NaN/Inf samples (first at sample {col}); "
                "fix or cut the record before analysing it"
            )

    def ingest_metadata(self) -> IngestMetadata:
        """The metadata keys an ingest reads, checked (see :func:`parse_ingest_metadata`)."""
        return parse_ingest_metadata(self.metadata)

    @classmethod
    def from_arrays(
        cls,
        sample_rate: float,
        channels: Sequence[Channel],
        arrays: Sequence[np.ndarray],
        metadata: Mapping[str, Any] | None = None,
    ) -> Recording:
        """Build from one 1-D array per channel; all must have the same length."""
        if len(channels) != len(arrays):
            raise RecordingError(f"{len(channels)} channels but {len(arrays)} arrays")
        lengths = {c.name: np.shape(a) for c, a in zip(channels, arrays, strict=True)}
        if any(len(s) != 1 for s in lengths.values()):
            raise RecordingError("each channel's samples must be a 1-D array")
        if len({s[0] for s in lengths.values()}) > 1:
            desc = ", ".join(f"{n}: {s[0]}" for n, s in lengths.items())
            raise RecordingError(f"channels have different lengths ({desc})")
        return cls(tuple(channels), np.stack(arrays), sample_rate, metadata or {})

    @property
    def n_samples(self) -> int:
        return int(self.data.shape[1])

    @property
    def duration(self) -> float:
        """Length [s]."""
        return self.n_samples / self.sample_rate

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.channels]

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise RecordingError(
                f"no channel named {name!r}; channels are {', '.join(self.names)}"
            ) from None

    def channel(self, name: str) -> Channel:
        return self.channels[self.index(name)]

    def samples(self, name: str) -> np.ndarray:
        """Samples of one channel, shape (n_samples,)."""
        return self.data[self.index(name)]

    def by_role(self, role: str) -> list[Channel]:
        return [c for c in self.channels if c.role == role]

    def excitation_channel(self, name: str | None = None) -> Channel:
        """The excitation: the named channel, or the only one with role "excitation"."""
        if name is not None:
            ch = self.channel(name)
            if ch.role != "excitation":
                raise RecordingError(f"channel {name!r} is a {ch.role} channel, not excitation")
            return ch
        found = self.by_role("excitation")
        if not found:
            raise RecordingError(
                "the recording has no excitation channel; mark one with role 'excitation'"
            )
        if len(found) > 1:
            raise RecordingError(
                f"several excitation channels ({', '.join(c.name for c in found)}); "
                "name the one to use"
            )
        return found[0]

    def check_excitation(self, name: str | None = None) -> Channel:
        """The excitation channel, after checking that it actually excites something."""
        ch = self.excitation_channel(name)
        x = self.samples(ch.name)
        if np.all(x == 0):
            raise RecordingError(f"excitation channel {ch.name!r} is all zeros")
        if np.ptp(x) == 0:
            raise RecordingError(f"excitation channel {ch.name!r} is constant ({x[0]:g})")
        return ch

    def clipping_warnings(self) -> dict[str, str]:
        """Per channel, a warning if samples sit at the A/D rails (thesis §4.3.3)."""
        out: dict[str, str] = {}
        for ch, x in zip(self.channels, self.data, strict=True):
            if ch.full_scale is not None:
                rail = ch.full_scale * (1 - _RAIL_TOLERANCE)
                n = int(np.count_nonzero(np.abs(x) >= rail))
                if n:
                    out[ch.name] = (
                        f"{n} samples of channel {ch.name!r} at the ±{ch.full_scale:g} "
                        f"{ch.unit or 'unit'} rails: clipped, lower the gain or the excitation"
                    )
                continue
            n = _flat_top_samples(x)
            if n:
                out[ch.name] = (
                    f"{n} samples of channel {ch.name!r} sit in flat runs at its extreme "
                    "values: possibly clipped"
                )
        return out


def _as_float64(values: Any) -> np.ndarray:
    """Samples as a new float64 array; RecordingError for anything that is not real numbers.

    Complex samples are refused rather than cut to their real part, and floats wider than
    float64 that exceed its range are called out of range, not NaN/Inf.
    """
    try:
        raw = np.asarray(values)
    except (TypeError, ValueError, OverflowError) as exc:
        raise RecordingError(f"recording data are not numeric: {exc}") from None
    if raw.dtype.kind == "c":
        raise RecordingError("recording data are complex; samples must be real (store real and "
                             "imaginary parts as two channels)")
    if raw.dtype.kind == "O":
        # Lists holding Python ints beyond int64 come out as objects: convert them one by one.
        try:
            return np.array(raw, dtype=np.float64)
        except OverflowError:
            raise RecordingError("recording data hold an integer beyond the float64 range "
                                 f"(±{_FLOAT64_MAX:.3g})") from None
        except (TypeError, ValueError) as exc:
            raise RecordingError(f"recording data are not numeric: {exc}") from None
    if raw.dtype.kind not in "biuf":
        raise RecordingError(f"recording data are not numeric (dtype {raw.dtype})")
    if raw.dtype.kind == "f" and raw.dtype.itemsize > 8:
        with np.errstate(invalid="ignore"):
            huge = np.isfinite(raw) & (np.abs(raw) > _FLOAT64_MAX)
        if huge.any():
            raise RecordingError(f"{int(huge.sum())} samples are finite but beyond the float64 "
                                 f"range (±{_FLOAT64_MAX:.3g})")
    return np.array(raw, dtype=np.float64)


@dataclass(frozen=True)
class IngestMetadata:
    """The recording metadata an ingest reads, checked; every field None when not given.

    Attributes
    ----------
    excited_joint : str or None
        Name of the joint the test excited.
    posture_deg : float or None
        Posture of the test [deg], in [-360, 360].
    recorded_at : datetime or None
        When the test was recorded, timezone-aware (a time without zone is taken as UTC).
    robot : str or None
        The robot's id.
    """

    excited_joint: str | None = None
    posture_deg: float | None = None
    recorded_at: datetime | None = None
    robot: str | None = None


def _name_key(meta: Mapping[str, Any], key: str, what: str) -> str | None:
    value = meta.get(key)
    if value is None:
        return None
    if not isinstance(value, str) or not value.strip():
        raise RecordingError(f"metadata key {key!r} must be {what} (a non-empty string), "
                             f"got {brief(value)}")
    return value.strip()


def _posture(value: Any) -> float | None:
    if value is None:
        return None
    number: float | None = None
    if is_real_number(value):
        number = float(value)
    elif isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            number = None
    if number is None or not math.isfinite(number) or abs(number) > 360:
        raise RecordingError("metadata key 'posture_deg' must be a posture angle in degrees "
                             f"(a number in [-360, 360]), got {brief(value)}")
    return number


def _recorded_at(value: Any) -> datetime | None:
    if value is None:
        return None
    when: datetime | None = None
    if isinstance(value, datetime):
        when = value
    elif isinstance(value, date):  # a TOML date without time: midnight
        when = datetime(value.year, value.month, value.day)
    elif isinstance(value, str):
        try:
            when = datetime.fromisoformat(value.strip())
        except ValueError:
            when = None
    if when is None:
        raise RecordingError("metadata key 'recorded_at' must be an ISO 8601 date and time, "
                             f"e.g. '2026-01-05T08:00:00+00:00', got {brief(value)}")
    # A time without zone is UTC by convention, so that times from every source compare.
    return when if when.tzinfo is not None else when.replace(tzinfo=UTC)


def parse_ingest_metadata(meta: Mapping[str, Any]) -> IngestMetadata:
    """Check and convert the metadata keys an ingest reads.

    Parameters
    ----------
    meta : mapping
        A recording's metadata. Keys other than ``excited_joint``, ``posture_deg``,
        ``recorded_at`` and ``robot`` are free-form and not looked at.

    Returns
    -------
    IngestMetadata

    Raises
    ------
    RecordingError
        Naming the key: a joint or robot name that is not a non-empty string, a posture that
        is not a number of degrees in [-360, 360] (numeric strings are accepted), a time that
        is not ISO 8601 (``datetime`` and ``date`` objects, as TOML gives them, are accepted).
    """
    if not isinstance(meta, Mapping):
        raise RecordingError(f"recording metadata must be a mapping, got {brief(meta)}")
    return IngestMetadata(
        excited_joint=_name_key(meta, "excited_joint", "a joint name"),
        posture_deg=_posture(meta.get("posture_deg")),
        recorded_at=_recorded_at(meta.get("recorded_at")),
        robot=_name_key(meta, "robot", "a robot id"),
    )


def _flat_top_samples(x: np.ndarray, min_run: int = 3) -> int:
    """Samples in runs of at least ``min_run`` equal values at the max or the min of x."""
    if np.ptp(x) == 0:
        return 0
    total = 0
    for level in (x.max(), x.min()):
        at = np.concatenate([[0], (x == level).astype(np.int8), [0]])
        edges = np.diff(at)
        lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        total += int(lengths[lengths >= min_run].sum())
    return total
