"""Baseline statistics and change scores on synthetic spectra with known scatter."""

import numpy as np
import pytest

from jointscope.models import sdof_frf
from jointscope.monitor.baseline import build_baseline, common_change, score_test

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


def test_relative_indicators_are_zero_for_the_baseline_mismatch_and_see_a_change():
    from jointscope.monitor.baseline import build_baseline, relative_indicators

    f = np.arange(0, 60, 0.25)
    rng = np.random.default_rng(3)
    G = np.exp(1j * f / 7)[None, None] * (1 + 0.01 * rng.standard_normal((5, 2, f.size)))
    H = G * 1.3  # the healthy robot's own mismatch: |H/G| = 1.3 everywhere
    base = build_baseline(["A", "B"], ["x"], np.ones((5, 2, 1)), G, H, np.ones(G.shape))
    bands = {"full": (0.0, 60.0), "10-20": (10.0, 20.0)}
    same = relative_indicators(f, G[0], H[0], base, bands)
    assert np.all(np.abs(same["rel_rms_ratio:full"]) < 0.02)
    assert np.all(np.abs(same["rel_ratio_db_span:10-20"]) < 0.3)
    changed = H[0] * np.where((f > 12) & (f < 14), 2.0, 1.0)  # doubled mismatch at 12-14 Hz
    rel = relative_indicators(f, G[0], changed, base, bands)
    assert np.all(rel["rel_ratio_db_max:10-20"] == pytest.approx(20 * np.log10(2), abs=0.2))
    assert np.all(rel["rel_rms_ratio:10-20"] > 0.3)


def test_common_change_is_zero_for_one_shared_factor_and_high_for_unrelated_ones():
    rng = np.random.default_rng(3)
    f = np.linspace(1, 45, 300)
    shared = 0.3 * np.sin(f / 4) + 0.1j * np.cos(f / 7)  # any complex log factor
    same = np.broadcast_to(shared, (4, f.size))
    assert common_change(same) == pytest.approx(0.0, abs=1e-12)
    # Unrelated changes: E[spread²]/E[change²] = 1 − 1/n_sensors.
    unrelated = rng.normal(size=(200, 4, f.size))
    assert np.mean(common_change(unrelated)) == pytest.approx(np.sqrt(0.75), rel=0.01)
    # A shared factor plus a small sensor-own part: ratio = own / total RMS.
    mixed = same.real + 0.1 * rng.normal(size=(4, f.size))
    expect = 0.1 * np.sqrt(0.75) / np.sqrt(np.mean(same.real**2) + 0.01)
    assert common_change(mixed) == pytest.approx(expect, rel=0.05)


def test_common_change_weights_and_missing_lines():
    x = np.array([[1.0, 1.0, 5.0], [1.0, 1.0, -5.0]])
    # The disagreeing third line dominates unless its weight is zero or it is missing.
    assert common_change(x) > 0.9
    assert common_change(x, np.array([1.0, 1.0, 0.0])) == pytest.approx(0.0)
    assert common_change(np.where([[0, 0, 1], [0, 0, 1]], np.nan, x)) == pytest.approx(0.0)
    assert np.isnan(common_change(np.full((2, 3), np.nan)))
    assert common_change(np.zeros((3, 2, 3)) + x).shape == (3,)


def test_common_change_against_a_baseline_sees_a_shared_factor_through_the_noise():
    """A test whose FRFs all changed by one factor (a 10 % stiffer, better damped drive seen
    through both sensors) against one whose sensors changed differently; the healthy
    scatter (σ = 0.05) is the noise floor: about 0.87/score for four sensors, here
    √(1/2)/score for two."""
    from jointscope.monitor.baseline import common_change_against

    rng = np.random.default_rng(5)
    base = build_baseline(SENSORS, NAMES, *draw(rng, 8))
    factor = sdof_frf(F, 11.0, 0.12) / sdof_frf(F, 10.0, 0.1)  # common to both sensors
    ind, frf, htf, coh = draw(rng, 1)
    shared = common_change_against(base, F, frf[0] * factor, coh[0], band=(1.0, 25.0))
    own = common_change_against(base, F, frf[0] * np.stack([factor, 1 / factor]), coh[0],
                                band=(1.0, 25.0))
    healthy = common_change_against(base, F, frf[0], coh[0], band=(1.0, 25.0))
    score = score_test(base, ind[0], frf[0] * factor, htf[0], coh[0]).overall  # ≈ 4.7
    assert shared == pytest.approx(np.sqrt(0.5) / score, rel=0.3)  # only the noise is unlike
    assert own > 0.9  # opposite changes: about 1 for two sensors
    assert healthy > 0.5  # noise alone is unlike
    # The default band runs from 1 Hz to 72 % of the top line.
    assert common_change_against(base, F, frf[0] * factor, coh[0]) < 0.2


def test_a_test_score_weighs_its_largest_signals_more_than_the_rms():
    """The UR5's wrist 3 backlash through the controller's signals: its effort scores 7,
    the test's 13 other signals about 0.85 — the RMS (2.04) averages the change away, the
    power mean of order 4 keeps it above the alert limit (3.62). A change every signal sees
    alike scores what each signal does, as with the RMS; in general the score lies between
    the RMS and the largest signal (the power-mean inequality)."""
    from hypothesis import given
    from hypothesis import strategies as st

    from jointscope.monitor.baseline import SCORE_ORDER, Scores

    def scores(v):
        v = np.asarray(v, dtype=float)
        return Scores(frf=v, htf=v, indicators=v, worst_indicator=("x",) * len(v))

    assert SCORE_ORDER == 4
    one_out = [7.0] + [0.85] * 13
    assert np.sqrt(np.mean(np.square(one_out))) == pytest.approx(2.04, abs=0.01)
    assert scores(one_out).overall == pytest.approx(
        ((7.0**4 + 13 * 0.85**4) / 14) ** 0.25) == pytest.approx(3.62, abs=0.01)
    assert scores([3.2] * 14).overall == pytest.approx(3.2)
    assert np.isnan(scores([np.nan, np.nan]).overall)
    assert scores([np.nan, 2.0]).overall == pytest.approx(2.0)  # unscored lines left out

    @given(st.lists(st.floats(0.0, 1e300), min_size=1, max_size=40))
    def between_rms_and_largest(v):  # tiny and huge scores too: no under- or overflow
        score = scores(v).overall
        top = max(v)
        rms = 0.0 if top == 0 else top * np.sqrt(np.mean(np.square(np.divide(v, top))))
        assert rms * (1 - 1e-12) <= score <= top * (1 + 1e-12)

    between_rms_and_largest()
