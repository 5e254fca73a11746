"""Indicators: closed-form values on constructed G/H pairs."""

import numpy as np
import pytest

from jointscope.errors import SignalError
from jointscope.models import sdof_frf
from jointscope.signal import (
    compute_indicators,
    npr,
    peak_ratio,
    ratio_db,
    rms_ratio,
    shape_moments,
)
from jointscope.signal.indicators import INDICATOR_NAMES, half_power_band

F = np.linspace(0, 25.6, 513)


def test_rms_ratio_and_ratio_db_closed_form():
    G = sdof_frf(F, 10, 0.1)
    assert rms_ratio(F, G, G) < 1e-15
    # |H/G| alternating 1.1 and 0.9 on the band's lines: rms 0.1, span 20 log10(1.1/0.9).
    scale = np.where(np.arange(F.size) % 2, 1.1, 0.9)
    H = G * scale * np.exp(0.3j)
    assert rms_ratio(F, G, H, (5, 15)) == pytest.approx(0.1)
    db = ratio_db(F, G, H, (5, 15))
    assert db.max == pytest.approx(20 * np.log10(1.1))
    assert db.min == pytest.approx(20 * np.log10(0.9))
    assert db.span == pytest.approx(20 * np.log10(1.1 / 0.9))


def test_dc_line_is_excluded():
    G = sdof_frf(F, 10, 0.1)
    H = G.copy()
    H[0] = 5.0  # garbage on the f = 0 line must not matter
    assert rms_ratio(F, G, H) < 1e-15


def test_peak_ratio():
    G = sdof_frf(F, 10, 0.1)
    assert peak_ratio(F, G, 0.8 * G, (5, 15)) == pytest.approx(0.8)


def test_shape_moments_of_symmetric_and_skewed_peaks():
    # A symmetric triangle-like peak has zero skewness.
    sym = np.maximum(1 - np.abs(F - 10) / 3, 0.01) + 0j
    m = shape_moments(F, sym)
    assert m.skewness == pytest.approx(0, abs=1e-9)
    # Weights above the 3 dB line of a triangle are a triangle again: kurtosis 2.4.
    assert m.kurtosis == pytest.approx(2.4, rel=0.02)
    region = half_power_band(F, sym)
    assert F[region].min() == pytest.approx(10 - 3 * (1 - 2**-0.5), abs=0.06)
    # A linear SDOF peak in inertance is skewed to the right (Fig. 3.15).
    assert shape_moments(F, sdof_frf(F, 10, 0.1)).skewness > 0
    # A one-line peak has no shape.
    spike = np.full(F.size, 0.01 + 0j)
    spike[200] = 1
    assert np.isnan(shape_moments(F, spike).skewness)


def test_half_power_band_is_contiguous_run_around_the_peak():
    mag = np.full(F.size, 0.1)
    mag[100:110] = 1.0  # the peak
    mag[300:320] = 0.9  # a second region above the threshold, not contiguous
    region = half_power_band(F, mag + 0j)
    assert np.flatnonzero(region).tolist() == list(range(100, 110))


def test_npr_zero_for_causal_one_for_anticausal():
    G = sdof_frf(F, 10, 0.1)
    assert npr(F, G, G) == 0
    assert npr(F, G, -G) == pytest.approx(1.0)


def test_compute_indicators_keys_and_batching():
    G = sdof_frf(F, 10, 0.1)
    bands = {"full": None, "10-20": (10, 20)}
    ind = compute_indicators(F, G, G, bands)
    assert list(ind) == [f"{k}:{b}" for b in bands for k in INDICATOR_NAMES]
    assert all(isinstance(v, float) for v in ind.values())
    assert ind["rms_ratio:full"] < 1e-15 and ind["peak_ratio:10-20"] == pytest.approx(1)
    batch = np.stack([G, 1.1 * G])
    indb = compute_indicators(F, batch, batch * [[1.0], [1.05]], bands)
    assert indb["rms_ratio:full"].shape == (2,)
    np.testing.assert_allclose(indb["rms_ratio:full"], [0, 0.05], atol=1e-14)


def test_bad_bands():
    G = sdof_frf(F, 10, 0.1)
    with pytest.raises(SignalError, match="no frequency line"):
        rms_ratio(F, G, G, (30, 40))
    with pytest.raises(SignalError, match="above its upper"):
        rms_ratio(F, G, G, (20, 10))
    with pytest.raises(SignalError, match="same shape"):
        compute_indicators(F, G, G[:-1], {"full": None})


def test_compute_indicators_equals_the_single_indicators_with_invalid_lines():
    """The batched, per-line-precomputed path gives what each indicator function gives on
    the valid lines alone (invalid lines and G = 0 lines skipped), to rounding."""
    rng = np.random.default_rng(5)
    G = sdof_frf(F, 10, 0.1) * (1 + 0.05 * rng.standard_normal((3, F.size)))
    H = G * (1 + 0.1 * rng.standard_normal((3, F.size)) + 0.1j * rng.standard_normal((3, F.size)))
    G[1, 40] = 0.0  # a dead line
    valid = np.ones(G.shape, bool)
    valid[:, :5] = False
    valid[2, 200:210] = False
    bands = {"full": None, "0-12": (0, 12), "8-14": (8, 14)}
    got = compute_indicators(F, G, H, bands, valid=valid)
    for i in range(3):
        Gi = np.where(valid[i], G[i], np.nan)
        Hi = np.where(valid[i], H[i], np.nan)
        for name, band in bands.items():
            db = ratio_db(F, Gi, Hi, band)
            want = {"rms_ratio": rms_ratio(F, Gi, Hi, band), "ratio_db_max": db.max,
                    "ratio_db_min": db.min, "ratio_db_span": db.span,
                    "peak_ratio": peak_ratio(F, Gi, Hi, band), "npr": npr(F, Gi, Hi, band)}
            for key, value in want.items():
                assert got[f"{key}:{name}"][i] == pytest.approx(float(value), rel=1e-12), (
                    i, name, key)
