"""Recording validation: each bad-input case has its test."""

import numpy as np
import pytest

from jointscope.errors import RecordingError
from jointscope.recording import Channel, Recording


def rec(data, channels=None, fs=100.0):
    channels = channels or [Channel("x", "excitation"), Channel("y")]
    return Recording(tuple(channels), data, fs)


def test_nan_and_inf_are_rejected_with_channel_and_sample():
    data = np.ones((2, 100))
    data[1, 17] = np.nan
    with pytest.raises(RecordingError, match=r"'y' has 1 NaN/Inf samples \(first at sample 17\)"):
        rec(data)
    data[1, 17] = np.inf
    with pytest.raises(RecordingError, match="NaN/Inf"):
        rec(data)


def test_length_mismatch():
    with pytest.raises(RecordingError, match="different lengths"):
        Recording.from_arrays(100.0, [Channel("x", "excitation"), Channel("y")],
                              [np.ones(100), np.ones(99)])


def test_shape_rate_names_roles():
    with pytest.raises(RecordingError, match="rows"):
        rec(np.ones((3, 100)))
    with pytest.raises(RecordingError, match="sample rate"):
        rec(np.ones((2, 100)), fs=0.0)
    with pytest.raises(RecordingError, match="duplicate"):
        rec(np.ones((2, 100)), [Channel("x", "excitation"), Channel("x")])
    with pytest.raises(RecordingError, match="role"):
        Channel("z", role="input")
    with pytest.raises(RecordingError, match="not numeric"):
        rec([["a"] * 3, ["b"] * 3])


def test_constant_and_zero_excitation():
    data = np.vstack([np.zeros(100), np.sin(np.arange(100))])
    with pytest.raises(RecordingError, match="all zeros"):
        rec(data).check_excitation()
    data[0] = 0.3
    with pytest.raises(RecordingError, match="constant"):
        rec(data).check_excitation()


def test_missing_or_ambiguous_excitation():
    r = rec(np.random.default_rng(0).standard_normal((2, 50)), [Channel("a"), Channel("b")])
    with pytest.raises(RecordingError, match="no excitation"):
        r.excitation_channel()
    r2 = rec(np.ones((2, 50)), [Channel("a", "excitation"), Channel("b", "excitation")])
    with pytest.raises(RecordingError, match="several"):
        r2.excitation_channel()
    with pytest.raises(RecordingError, match="no channel named"):
        r2.channel("c")


def test_clipping_at_rails_and_flat_tops():
    t = np.arange(1000) / 100
    y = np.clip(3 * np.sin(2 * np.pi * t), -2.5, 2.5)
    r = rec(np.vstack([np.sin(t), y]),
            [Channel("x", "excitation"), Channel("y", full_scale=2.5, unit="V")])
    warnings = r.clipping_warnings()
    assert "y" in warnings and "rails" in warnings["y"] and "x" not in warnings
    r2 = rec(np.vstack([np.sin(t), y]))  # no full scale known: flat-top heuristic
    assert "possibly clipped" in r2.clipping_warnings()["y"]
    clean = rec(np.vstack([np.sin(t), np.sin(2 * t)]))
    assert clean.clipping_warnings() == {}


def test_data_are_read_only_and_float64():
    r = rec(np.ones((2, 10), dtype=np.float32))
    assert r.data.dtype == np.float64
    with pytest.raises(ValueError):
        r.data[0, 0] = 2
