"""Raw A/D counts to physical units, with saturation detection (thesis §4.3.3, App. B).

The thesis's MATLAB converted counts by ``volts = 5 * (counts - offset) / 2048`` and checked
the records for saturation. Here every channel has an offset [counts], a gain [unit per
count] and the converter's code range; samples at either end code are saturated, and runs of
them are reported (a short run is a clipped peak, a long one a dead or overloaded channel).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from jointscope.errors import RecordingError
from jointscope.recording import Recording


@dataclass(frozen=True)
class AdcChannel:
    """Conversion of one channel: physical = (counts − offset) · gain."""

    offset: float = 0.0  # [counts]
    gain: float = 1.0  # [unit per count]
    code_min: int = -2048  # lowest code of the converter (12-bit, offset binary centred)
    code_max: int = 2047
    unit: str = ""

    def __post_init__(self) -> None:
        if self.gain == 0 or not np.isfinite(self.gain):
            raise RecordingError("A/D gain must be finite and non-zero")
        if not self.code_min < self.code_max:
            raise RecordingError("A/D code_min must be below code_max")


@dataclass(frozen=True)
class Saturation:
    """Saturated samples of one channel."""

    channel: str
    samples: int
    runs: int
    longest_run: int

    @property
    def message(self) -> str:
        return (f"channel {self.channel!r}: {self.samples} samples at the A/D limits in "
                f"{self.runs} runs (longest {self.longest_run}): saturated, lower the gain "
                "or the excitation")


def saturation(counts: np.ndarray, ch: AdcChannel, name: str) -> Saturation | None:
    """Runs of samples at the converter's end codes; None if there are none."""
    at = (counts <= ch.code_min) | (counts >= ch.code_max)
    if not at.any():
        return None
    edges = np.diff(np.concatenate([[0], at.astype(np.int8), [0]]))
    lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    return Saturation(name, int(at.sum()), int(lengths.size), int(lengths.max()))


def convert_counts(
    recording: Recording, channels: Mapping[str, AdcChannel]
) -> tuple[Recording, list[Saturation]]:
    """Convert the named channels of a recording from counts to physical units.

    Channels not named are left as they are. Returns the converted recording (with each
    converted channel's unit and A/D full scale set, and the saturation findings in its
    metadata under ``"saturation"``) and the findings.
    """
    unknown = [n for n in channels if n not in recording.names]
    if unknown:
        raise RecordingError(f"no channels {', '.join(unknown)} in the recording; channels "
                             f"are {', '.join(recording.names)}")
    data = recording.data.copy()
    chans = list(recording.channels)
    found: list[Saturation] = []
    for name, adc in channels.items():
        i = recording.index(name)
        counts = recording.data[i]
        sat = saturation(counts, adc, name)
        if sat is not None:
            found.append(sat)
        data[i] = (counts - adc.offset) * adc.gain
        full = max(abs(adc.code_max - adc.offset), abs(adc.code_min - adc.offset)) * abs(adc.gain)
        chans[i] = replace(chans[i], unit=adc.unit or chans[i].unit, full_scale=float(full))
    meta = dict(recording.metadata)
    meta["saturation"] = [s.message for s in found]
    return Recording(tuple(chans), data, recording.sample_rate, meta), found
