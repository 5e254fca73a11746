"""FRF estimation: equal to scipy's estimators, and to the analytic FRF of a known system."""

import numpy as np
import pytest
from scipy import signal as sp_signal

from jointscope.errors import SignalError
from jointscope.signal import band_noise, estimate_frf, sweep
from jointscope.signal.frf import FRF, convert_form


def test_matches_scipy_csd_welch_coherence():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(4250)
    y = np.stack([np.convolve(x, [0.5, 0.3, -0.2], "same") + 0.1 * rng.standard_normal(4250)
                  for _ in range(3)])
    frf = estimate_frf(x, y, 125.0, nperseg=512, overlap=0.2, n_blocks=10, discard=20)
    seg = x[20 : 20 + 512 + 9 * 410], y[:, 20 : 20 + 512 + 9 * 410]
    kw = {"fs": 125.0, "nperseg": 512, "noverlap": 102, "window": "hann"}
    _, pxy = sp_signal.csd(seg[0], seg[1], **kw)
    _, pxx = sp_signal.welch(seg[0], **kw)
    _, coh = sp_signal.coherence(seg[0], seg[1], **kw)
    np.testing.assert_allclose(frf.values, pxy / pxx, rtol=1e-10)
    np.testing.assert_allclose(frf.coherence, coh, rtol=1e-9, atol=1e-12)
    assert frf.n_blocks == 10 and frf.values.shape == (3, 257)
    assert frf.df == pytest.approx(125 / 512)


def digital_sdof(fs, fn, zeta):
    """A discrete-time resonator whose exact FRF is known on every line."""
    wn = 2 * np.pi * fn
    b, a = sp_signal.bilinear([wn**2], [1, 2 * zeta * wn, wn**2], fs=fs)
    return b, a


@pytest.mark.parametrize("kind", ["noise", "sweep"])
def test_h1_matches_analytic_frf_where_coherence_is_high(kind):
    fs = 125.0
    systems = [digital_sdof(fs, 12.0, 0.05), digital_sdof(fs, 30.0, 0.03)]
    if kind == "noise":
        x = band_noise(fs, 34.0, f_high=60.0, rng=np.random.default_rng(7))
    else:
        x = sweep(fs, 30.0, f_high=60.0, amplitude=0.5, mode="up-down", cycles=34 / 30)
    rng = np.random.default_rng(3)
    y = np.stack([sp_signal.lfilter(b, a, x) for b, a in systems])
    y = y + 1e-3 * np.std(y, axis=1, keepdims=True) * rng.standard_normal(y.shape)
    frf = estimate_frf(x, y, fs, nperseg=512, overlap=0.2, n_blocks=10, discard=20)
    for (b, a), G, coh in zip(systems, frf.values, frf.coherence, strict=True):
        _, truth = sp_signal.freqz(b, a, worN=frf.f, fs=fs)
        good = (coh > 0.99) & (frf.f > 0.5) & (frf.f < 58)
        assert good.mean() > 0.5
        err = np.abs(G[good] / truth[good] - 1)
        db = np.abs(20 * np.log10(np.abs(G[good] / truth[good])))
        # Typical lines agree to 1 %. A sweep biases lines it passes near a block edge (input
        # and delayed output see different window weights): up to 0.8 dB / 27 % complex there.
        assert np.median(err) < 0.012
        assert np.max(db) < (1.0 if kind == "sweep" else 0.5)


def test_h2_and_batch_axes():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((2, 1, 3000))
    y = 2.0 * x + 0.0 * rng.standard_normal((2, 4, 3000))
    frf = estimate_frf(x, y, 100.0, nperseg=256, estimator="H2")
    assert frf.values.shape == (2, 4, 129)
    np.testing.assert_allclose(frf.values[..., 1:], 2.0, rtol=1e-10)
    np.testing.assert_allclose(frf.coherence[..., 1:], 1.0, rtol=1e-10)
    assert frf[1, 2].values.shape == (129,)


def test_form_conversion_round_trip():
    f = np.linspace(0, 10, 11)
    G = np.exp(1j * f)
    frf = FRF(f, G, None, form="inertance")
    back = frf.to("receptance").to("inertance")
    np.testing.assert_allclose(back.values[1:], G[1:])
    assert back.values[0] == 0  # the DC line cannot survive the division
    np.testing.assert_allclose(convert_form(f, G, "mobility", "inertance"), G * 2j * np.pi * f)
    with pytest.raises(SignalError, match="unknown FRF form"):
        frf.to("compliance")


def test_bad_inputs():
    x = np.zeros(1000)
    with pytest.raises(SignalError, match="too short"):
        estimate_frf(x, x, 100.0, nperseg=512, n_blocks=3)
    with pytest.raises(SignalError, match="samples"):
        estimate_frf(x, x[:-1], 100.0, nperseg=256)
    with pytest.raises(SignalError, match="NaN"):
        estimate_frf(np.r_[x[:300], np.nan, x[301:]], x, 100.0, nperseg=256)
    with pytest.raises(SignalError, match="NaN"):
        estimate_frf(x, np.r_[x[:300], np.inf, x[301:]], 100.0, nperseg=256)
    with pytest.raises(SignalError, match="estimator"):
        estimate_frf(x, x, 100.0, nperseg=256, estimator="H3")
    with pytest.raises(SignalError, match="overlap"):
        estimate_frf(x, x, 100.0, nperseg=256, overlap=1.0)
    with pytest.raises(SignalError, match="sample rate"):
        estimate_frf(x, x, -1.0, nperseg=256)


def test_odd_harmonic_blocks_are_leakage_free():
    """An odd multisine (x(t + T/2) = −x(t)) through a known filter: exact FRF per line."""
    fs, n = 100.0, 256  # half period 256 samples: odd harmonics at (k + ½)·fs/256
    rng = np.random.default_rng(4)
    t = np.arange(6 * n) / fs
    k = np.arange(0, 100)
    freqs = (k + 0.5) * fs / n
    phases = rng.uniform(0, 2 * np.pi, k.size)
    x = np.sum(np.cos(2 * np.pi * freqs[:, None] * t + phases[:, None]), axis=0)
    assert np.allclose(x[n:2 * n], -x[:n])
    b, a = digital_sdof(fs, 12.0, 0.05)
    y = sp_signal.lfilter(b, a, np.tile(x, 4))[-x.size:]  # steady state
    frf = estimate_frf(x, y, fs, nperseg=n, overlap=0.0, window="boxcar",
                       odd_harmonics=True)
    assert frf.f[0] == pytest.approx(0.5 * fs / n) and frf.n_blocks == 6
    _, truth = sp_signal.freqz(b, a, worN=frf.f[:100], fs=fs)
    np.testing.assert_allclose(frf.values[:100], truth, rtol=1e-6)
    np.testing.assert_allclose(frf.coherence[:100], 1.0, rtol=1e-9)
    with pytest.raises(SignalError, match="rectangular"):
        estimate_frf(x, y, fs, nperseg=n, overlap=0.0, odd_harmonics=True)
    with pytest.raises(SignalError, match="overlap"):
        estimate_frf(x, y, fs, nperseg=n, window="boxcar", odd_harmonics=True)
