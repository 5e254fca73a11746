"""Baseline statistics and change scores on synthetic spectra with known scatter."""

import numpy as np
import pytest

from jointscope.models import sdof_frf
from jointscope.monitor.baseline import build_baseline, score_test

F = np.linspace(0.5, 25, 200)
SENSORS = ("A", "B")
NAMES = ("rms_ratio:full", "npr:full")


def draw(rng, n, shift=0.0, sigma=0.05):
    """n tests of two sensors: an SDOF FRF with log-normal line scatter σ, H = G·(1 + noise)."""
    G0 = np.stack([sdof_frf(F, 10.0, 0.1), sdof_frf(F, 14.0, 0.08)])
    frf = G0 * np.exp(sigma * rng.standard_normal((n, 2, F.size)) + shift)
    htf = frf * np.exp(sigma * rng.standard_normal((n, 2, F.size)))
    coh = np.full((n, 2, F.size), 0.99)
    ind = np.stack([np.full((n, 2), 0.05), np.full((n, 2), 0.01)], axis=-1)
    ind = ind * (1 + 0.1 * rng.standard_normal(ind.shape))
    return ind, frf, htf, coh


def test_healthy_scores_are_about_one_and_shifts_scale():
    rng = np.random.default_rng(0)
    base = build_baseline(SENSORS, NAMES, *draw(rng, 8))
    ind, frf, htf, coh = draw(rng, 1)
    s = score_test(base, ind[0], frf[0], htf[0], coh[0])
    # A fresh draw against an 8-test baseline: about √((1 + 1/8)·7/5) ≈ 1.25.
    assert np.all((s.frf > 0.8) & (s.frf < 1.6))
    assert np.all((s.htf > 0.8) & (s.htf < 1.6))
    # A shift of three line-σ in ln|G| scores about 3 (plus the healthy scatter).
    ind, frf, htf, coh = draw(rng, 1, shift=0.15)
    shifted = score_test(base, ind[0], frf[0], htf[0], coh[0])
    assert np.all((shifted.frf > 2.7) & (shifted.frf < 4.2))
    assert np.all(shifted.htf < 1.6)  # H/G did not change


def test_indicator_z_scores_and_worst_name():
    rng = np.random.default_rng(1)
    ind, frf, htf, coh = draw(rng, 10)
    base = build_baseline(SENSORS, NAMES, ind, frf, htf, coh)
    test = base.centre.copy()
    test[1, 1] += 5 * base.spread[1, 1]
    s = score_test(base, test, frf[0], htf[0], coh[0])
    assert s.indicators[1] == pytest.approx(5.0)
    assert s.worst_indicator[1] == "npr:full"
    assert s.combined[1] == max(s.frf[1], s.htf[1])


def test_baseline_needs_two_tests():
    rng = np.random.default_rng(2)
    with pytest.raises(ValueError, match="two"):
        build_baseline(SENSORS, NAMES, *draw(rng, 1))
