"""A/D counts to units; saturation runs."""

import numpy as np
import pytest

from jointscope.errors import RecordingError
from jointscope.io.adc import AdcChannel, convert_counts, saturation
from jointscope.recording import Channel, Recording


def test_thesis_conversion_and_saturation_runs():
    # Appendix B: volts = 5 (counts − offset) / 2048 with offset −11.
    t = np.arange(2000)
    volts = 6.0 * np.sin(2 * np.pi * t / 200)  # beyond the ±5 V range: clipped peaks
    counts = np.clip(np.round(volts * 2048 / 5) - 11, -2048, 2047)
    rec = Recording((Channel("u", "excitation"), Channel("acc1")),
                    np.vstack([np.sin(t / 7.0), counts]), 125.0)
    adc = AdcChannel(offset=-11, gain=5 / 2048, unit="V")
    out, found = convert_counts(rec, {"acc1": adc})
    assert out.channel("acc1").unit == "V"
    inside = np.abs(volts) < 4.9
    np.testing.assert_allclose(out.samples("acc1")[inside], volts[inside], atol=5 / 2048)
    (sat,) = found
    assert sat.runs == 20 and sat.longest_run > 10  # 10 cycles, both rails
    assert "saturated" in out.metadata["saturation"][0]
    # The converted recording's full scale makes analyze's clipping check fire too.
    assert "acc1" in out.clipping_warnings()


def test_no_saturation_and_bad_input():
    adc = AdcChannel()
    assert saturation(np.array([0, 5, -7]), adc, "x") is None
    rec = Recording((Channel("u", "excitation"), Channel("y")), np.ones((2, 10)), 1.0)
    with pytest.raises(RecordingError, match="no channels"):
        convert_counts(rec, {"z": adc})
    with pytest.raises(RecordingError):
        AdcChannel(gain=0.0)
    with pytest.raises(RecordingError):
        AdcChannel(code_min=5, code_max=5)
