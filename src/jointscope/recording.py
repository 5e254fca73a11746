"""Recordings: named channels sampled together, with their roles, and their validation.

A :class:`Recording` holds what a test measured: the excitation (the velocity command), the
responses (accelerometers) and auxiliary channels (encoders, control effort), all at one
sample rate. Problems that make analysis impossible raise :class:`RecordingError`;
problems that only degrade it (clipped samples) come back as warnings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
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
}

#: Samples within one 12-bit step of the rail count as clipped.
_RAIL_TOLERANCE = 2.0**-11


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
        if not self.name or not isinstance(self.name, str):
            raise RecordingError("every channel needs a non-empty name")
        if self.role not in ROLES:
            raise RecordingError(
                f"channel {self.name!r} has role {self.role!r}; expected one of {ROLES}"
            )
        if self.full_scale is not None and not self.full_scale > 0:
            raise RecordingError(
                f"channel {self.name!r}: full_scale must be positive, got {self.full_scale}"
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
        object.__setattr__(self, "channels", tuple(self.channels))
        try:
            data = np.array(self.data, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise RecordingError(f"recording data are not numeric: {exc}") from None
        data.setflags(write=False)
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "metadata", dict(self.metadata))
        if not (np.isfinite(self.sample_rate) and self.sample_rate > 0):
            raise RecordingError(f"sample rate must be positive, got {self.sample_rate!r}")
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
