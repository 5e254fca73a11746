"""Hilbert transform against analytic truth: the linear SDOF of thesis §3.1.4."""

import numpy as np
import pytest

from jointscope.errors import SignalError
from jointscope.models import sdof_frf
from jointscope.signal import hilbert_frf, peak_ratio, rms_ratio


def grid(df, f_max=25.6):
    return np.arange(0.0, f_max + df / 2, df)


@pytest.fixture(scope="module")
def thesis_sdof():
    f = grid(0.05)
    return f, sdof_frf(f, 10.0, 0.1, 1.0, "inertance")


def test_exact_meets_accuracy_targets(thesis_sdof):
    f, G = thesis_sdof
    H = hilbert_frf(f, G, method="exact")
    # Peak ratio (5-15 Hz) within 0.5 % of 1; rms_ratio over 1-25.6 Hz below 0.005.
    assert abs(peak_ratio(f, G, H, (5, 15)) - 1) < 0.005
    assert rms_ratio(f, G, H, (1, 25.6)) < 0.005
    # Sign convention: a flipped kernel would give H = -G with |H| = |G|.
    assert np.all((H[1:] / G[1:]).real > 0)
    # The complex ratio is less exact than its magnitude: the tail leaves a small real offset
    # in the mobility (≈2e-4 of a 0.08 peak), in quadrature with G at low frequency.
    m = f >= 5
    assert np.max(np.abs(H[m] / G[m] - 1)) < 0.04


def test_exact_beats_thesis_procedure_by_a_wide_margin(thesis_sdof):
    f, G = thesis_sdof
    exact = rms_ratio(f, G, hilbert_frf(f, G), (1, 25.6))
    # Thesis setup (§3.3): 50 % range extension and a half null buffer, read on 0-25.6 Hz.
    fe = grid(0.05, 38.4)
    Ge = sdof_frf(fe, 10.0, 0.1)
    He = hilbert_frf(fe, Ge, method="kao", null_buffer=1 / 3)
    kao = rms_ratio(fe, Ge, He, (1, 25.6))
    assert 0.09 < kao < 0.15  # "about 0.12"
    assert exact < kao / 20


def test_quadrature_cross_checks_exact(thesis_sdof):
    f, G = thesis_sdof
    He = hilbert_frf(f, G, method="exact")
    Hq = hilbert_frf(f, G, method="quadrature")
    assert np.max(np.abs(He[1:] - Hq[1:]) / np.abs(G[1:])) < 2e-3
    assert rms_ratio(f, G, Hq, (1, 25.6)) < 0.005


def test_receptance_work_form_and_form_inputs(thesis_sdof):
    f, G = thesis_sdof
    Hr = hilbert_frf(f, G, work_form="receptance")
    assert rms_ratio(f, G, Hr, (1, 25.6)) < 0.005
    # Passing the same FRF as mobility gives the same HTF in mobility form.
    M = sdof_frf(f, 10.0, 0.1, form="mobility")
    Hm = hilbert_frf(f, M, form="mobility")
    H = hilbert_frf(f, G)
    np.testing.assert_allclose(Hm[1:] * 2j * np.pi * f[1:], H[1:], rtol=1e-10)


def test_tail_correction_is_what_removes_the_truncation_error(thesis_sdof):
    f, G = thesis_sdof
    no_tail = hilbert_frf(f, G, tail=False)
    mass_line = hilbert_frf(f, G, tail_terms=1)
    full = hilbert_frf(f, G)
    r = [rms_ratio(f, G, H, (1, 25.6)) for H in (no_tail, mass_line, full)]
    assert r[0] > 0.2  # band truncation: about −(j/πm)·ln((F+f)/(F−f))
    assert r[1] < r[0] / 20
    assert r[2] < r[1] / 3


def test_grid_starting_at_df_and_batching(thesis_sdof):
    f, G = thesis_sdof
    H = hilbert_frf(f, G)
    H1 = hilbert_frf(f[1:], G[1:])
    np.testing.assert_allclose(H1, H[1:], rtol=1e-12, atol=1e-14)
    batch = np.stack([G, 2 * G, sdof_frf(f, 12.0, 0.05)])
    Hb = hilbert_frf(f, batch[None, :, :])
    assert Hb.shape == (1, 3, f.size)
    np.testing.assert_allclose(Hb[0, 0], H, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Hb[0, 1], 2 * H, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Hb[0, 2], hilbert_frf(f, batch[2]), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("method", ["exact", "kao", "quadrature"])
def test_bad_grids_are_rejected(method):
    f = grid(0.1)
    G = sdof_frf(f, 10.0, 0.1)
    with pytest.raises(SignalError, match="uniform"):
        hilbert_frf(np.r_[f[:10], f[10:] + 0.01], G, method=method)
    with pytest.raises(SignalError, match="start at 0"):
        hilbert_frf(f + 0.03, G, method=method)
    with pytest.raises(SignalError, match="NaN"):
        hilbert_frf(f, np.where(f > 3, np.nan, G), method=method)
    with pytest.raises(SignalError):
        hilbert_frf(f, G[:-1], method=method)


def test_unknown_method_and_option():
    f = grid(0.1)
    G = sdof_frf(f, 10.0, 0.1)
    with pytest.raises(SignalError, match="unknown Hilbert method"):
        hilbert_frf(f, G, method="fft")
    with pytest.raises(SignalError, match="bad option"):
        hilbert_frf(f, G, method="kao", tail=True)


# --- thesis procedure: the observations of Figs. 3.1-3.4 ---------------------------------


def kao_stats(df, extension=1.0, null_buffer=1.0):
    f = grid(df, 25.6 * extension)
    G = sdof_frf(f, 10.0, 0.1)
    H = hilbert_frf(f, G, method="kao", null_buffer=null_buffer)
    return {
        "high": rms_ratio(f, G, H, (15, 25.6)),
        "all": rms_ratio(f, G, H, (1, 25.6)),
        "peak": peak_ratio(f, G, H, (5, 15)),
    }


def test_kao_fig_3_1_null_buffer_removes_fold_over():
    without = kao_stats(0.2, null_buffer=0.0)
    with_buffer = kao_stats(0.2, null_buffer=1.0)
    assert with_buffer["high"] < without["high"] / 2
    # Even with the buffer the HT peak stays low (the discretised kernel and truncation).
    assert with_buffer["peak"] < 0.95


def test_kao_fig_3_2_finer_resolution_improves_match():
    stats = [kao_stats(df) for df in (0.2, 0.1, 0.05)]
    peaks = [s["peak"] for s in stats]
    assert peaks[0] < peaks[1] < peaks[2] < 1
    assert stats[0]["all"] >= stats[1]["all"] >= stats[2]["all"]


def test_kao_fig_3_3_range_extension_improves_match_near_folding():
    plain = kao_stats(0.1)
    double = kao_stats(0.1, extension=2.0, null_buffer=0.0)
    half = kao_stats(0.1, extension=1.5, null_buffer=1 / 3)
    assert double["high"] < plain["high"] / 5
    assert half["high"] < plain["high"] / 5
    # "... which has the same result": both ways agree closely.
    assert max(double["high"], half["high"]) < 1.5 * min(double["high"], half["high"])
    assert abs(double["peak"] - half["peak"]) < 0.01


def test_kao_fig_3_4_fine_resolution_good_magnitude_match():
    s = kao_stats(0.05, extension=1.5, null_buffer=1 / 3)
    assert s["high"] < 0.05
    assert 0.93 < s["peak"] < 0.97  # still ~5 % low: what method="exact" removes


@pytest.mark.parametrize("method", ["exact", "quadrature"])
def test_half_line_grid_of_odd_harmonics(method):
    df = 0.1
    f = (np.arange(256) + 0.5) * df  # lines (k + ½)·df, no DC line
    G = sdof_frf(f, 10.0, 0.1)
    H = hilbert_frf(f, G, method=method)
    assert rms_ratio(f, G, H, (1, 25.6)) < 0.005
    assert abs(peak_ratio(f, G, H, (5, 15)) - 1) < 0.005
    assert np.all((H / G).real > 0)
    with pytest.raises(SignalError, match="kao"):
        hilbert_frf(f, G, method="kao")


def free_free_two_mass(f, fn=10.0, zeta=0.05):
    """Inertances of two unit masses joined by a spring and damper, force on mass 1:
    a rigid-body mode makes the mobility infinite at DC, the inertance stays finite."""
    s = 2j * np.pi * f[1:]
    wn = 2 * np.pi * fn
    k, c = wn**2 / 2, zeta * wn
    det = s**2 * (s**2 + 2 * (c * s + k))
    a11 = np.r_[0.0, s**2 * (s**2 + c * s + k) / det]
    a21 = np.r_[0.0, s**2 * (c * s + k) / det]
    a11[0], a21[0] = 0.5, 0.5  # 1 / total mass at DC
    return a11, a21


@pytest.mark.parametrize("method", ["exact", "quadrature"])
def test_inertance_work_form_for_free_structures(method):
    f = grid(0.05, 40.0)
    a11, a21 = free_free_two_mass(f)
    for G in (a11, a21):
        good = rms_ratio(f, G, hilbert_frf(f, G, method=method, work_form="inertance"),
                         (1, 39))
        bad = rms_ratio(f, G, hilbert_frf(f, G, method=method), (1, 39))
        assert good < 0.2
        assert bad > 4 * good
    H = hilbert_frf(f, a21, method=method, work_form="inertance")
    assert np.all((H[1:] / a21[1:]).real > 0)
    with pytest.raises(SignalError, match="tail"):
        hilbert_frf(f, a21, method=method, work_form="inertance", tail=False)
