"""Nonlinearity indicators from an FRF G and its Hilbert transform H.

Definitions (DESIGN.md, thesis §3.3.2 and Tables 4.5–4.9), on the lines of a band with the
f = 0 line excluded, and r(f) = |H/G| − 1:

``rms_ratio``      sqrt(mean r²), the thesis's main indicator.
``ratio_db``       max, min and span of 20·log10|H/G|.
``peak_ratio``     max|H| / max|G| in the band (Fig. 3.14).
``shape_moments``  skewness and kurtosis (Eqs. 3.72–3.77) of the resonant peak between the
                   half-power points of |G|, weights w = max(|X| − max|X|/√2, 0), Σw = 1.
``npr``            noncausal power ratio ∫|G − H|² / (4∫|G|²): the share of the impulse
                   response's energy at t < 0, zero for a linear system.

All functions take arrays of shape (..., n_freq) and reduce the last axis.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from jointscope.errors import SignalError
from jointscope.signal.frf import convert_form

Band = tuple[float, float]

#: Indicator names computed per band by :func:`compute_indicators`, in table order.
INDICATOR_NAMES: tuple[str, ...] = (
    "rms_ratio",
    "ratio_db_max",
    "ratio_db_min",
    "ratio_db_span",
    "peak_ratio",
    "npr",
    "skewness_g",
    "kurtosis_g",
    "skewness_h",
    "kurtosis_h",
)


def band_mask(f: np.ndarray, band: Band | None) -> np.ndarray:
    """Lines with lo <= f <= hi and f > 0; ``None`` means every line above 0 Hz."""
    f = np.asarray(f, dtype=float)
    lo, hi = (-np.inf, np.inf) if band is None else band
    if not lo <= hi:
        raise SignalError(f"band lower edge {lo} is above its upper edge {hi}")
    mask = (f >= lo) & (f <= hi) & (f > 0)
    if not np.any(mask):
        raise SignalError(f"band {lo}–{hi} Hz holds no frequency line above 0 Hz")
    return mask


def _ratio(G: np.ndarray, H: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(np.asarray(H) / np.asarray(G))


@dataclass(frozen=True)
class RatioDb:
    """Extremes of 20·log10|H/G| over a band [dB], each of shape (...)."""

    max: np.ndarray
    min: np.ndarray
    span: np.ndarray


def _finite(x: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(x), x, np.nan)


def _rms_of_ratio(ratio: np.ndarray) -> np.ndarray:
    return np.sqrt(np.nanmean((ratio - 1.0) ** 2, axis=-1))


def _db_of_ratio(ratio: np.ndarray) -> RatioDb:
    with np.errstate(divide="ignore"):
        db = _finite(20.0 * np.log10(ratio))
    hi = np.nanmax(db, axis=-1)
    lo = np.nanmin(db, axis=-1)
    return RatioDb(max=hi, min=lo, span=hi - lo)


def _peak_of_mags(mag_g: np.ndarray, mag_h: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.nanmax(mag_h, axis=-1) / np.nanmax(mag_g, axis=-1)


def _npr_of(diff2: np.ndarray, power: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.nansum(diff2, axis=-1) / (4.0 * np.nansum(power, axis=-1))


def rms_ratio(f: np.ndarray, G: np.ndarray, H: np.ndarray, band: Band | None = None) -> np.ndarray:
    """sqrt(mean (|H/G| − 1)²) over the band; shape (...). Lines where G = 0 are skipped."""
    m = band_mask(f, band)
    return _rms_of_ratio(_finite(_ratio(G[..., m], H[..., m])))


def ratio_db(f: np.ndarray, G: np.ndarray, H: np.ndarray, band: Band | None = None) -> RatioDb:
    """Max, min and span (max − min) of 20·log10|H/G| over the band (Tables 4.5, 4.8)."""
    m = band_mask(f, band)
    return _db_of_ratio(_ratio(G[..., m], H[..., m]))


def peak_ratio(f: np.ndarray, G: np.ndarray, H: np.ndarray, band: Band | None = None) -> np.ndarray:
    """max|H| / max|G| over the band (Fig. 3.14); falls below 1 as friction grows."""
    m = band_mask(f, band)
    return _peak_of_mags(np.abs(G[..., m]), np.abs(H[..., m]))


def half_power_band(f: np.ndarray, G: np.ndarray, band: Band | None = None) -> np.ndarray:
    """Boolean mask (..., n_freq) of the contiguous run around the peak of |G| in the band
    where |G| >= peak/√2 — the FRF's half-power band."""
    inband = band_mask(f, band)
    lines = np.flatnonzero(inband)
    lo, hi = lines[0], lines[-1] + 1  # a band is a contiguous run of lines
    sub = np.asarray(G)[..., lo:hi]
    mag = np.where(np.isfinite(sub), np.abs(sub), -np.inf)
    peak_idx = np.argmax(mag, axis=-1)
    peak = np.take_along_axis(mag, peak_idx[..., None], axis=-1)
    above = mag >= peak / np.sqrt(2.0)
    idx = np.arange(hi - lo)
    # The run is bounded by the nearest lines below the threshold on either side of the peak.
    below_left = np.where(~above & (idx <= peak_idx[..., None]), idx, -1).max(axis=-1)
    below_right = np.where(~above & (idx >= peak_idx[..., None]), idx, hi - lo).min(axis=-1)
    region = np.zeros((*sub.shape[:-1], f.size), dtype=bool)
    region[..., lo:hi] = (idx > below_left[..., None]) & (idx < below_right[..., None])
    return region


@dataclass(frozen=True)
class ShapeMoments:
    """Skewness α₃ and kurtosis α₄ of a resonant peak (Eqs. 3.76, 3.77), shape (...)."""

    skewness: np.ndarray
    kurtosis: np.ndarray


def shape_moments(
    f: np.ndarray,
    X: np.ndarray,
    G: np.ndarray | None = None,
    band: Band | None = None,
    *,
    region: np.ndarray | None = None,
) -> ShapeMoments:
    """Shape of the resonant peak of |X| between the half-power points of |G|.

    The peak region is the half-power band of the FRF ``G`` (default ``X`` itself), so G and
    its HTF are measured over the same lines. Within it the weights are
    w = max(|X| − max|X|/√2, 0), normalised so that the area above the 3 dB line is one;
    frequency is the variable. Regions with fewer than three positive weights give NaN.

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
    X : ndarray, shape (..., n_freq)
        FRF or HTF whose peak shape is wanted.
    G : ndarray, shape (..., n_freq), optional
        FRF that defines the region.
    band : (float, float), optional
        Where to look for the peak of |G|.
    region : ndarray of bool, shape (..., n_freq), optional
        A precomputed :func:`half_power_band` (saves recomputing it for G and H).
    """
    if region is None:
        region = half_power_band(f, X if G is None else G, band)
    # Work on the span of lines any batch member's region covers, not the whole axis.
    cols = np.flatnonzero(region.reshape(-1, f.size).any(axis=0))
    if cols.size == 0:
        nan = np.full(np.broadcast_shapes(region.shape, np.shape(X))[:-1], np.nan)
        return ShapeMoments(skewness=nan, kurtosis=nan.copy())
    sl = slice(cols[0], cols[-1] + 1)
    region, fr = region[..., sl], f[sl]
    Xr = X[..., sl]
    mag = np.where(region & np.isfinite(Xr), np.abs(Xr), 0.0)
    top = mag.max(axis=-1, keepdims=True)
    w = np.maximum(mag - top / np.sqrt(2.0), 0.0)
    total = w.sum(axis=-1, keepdims=True)
    enough = np.count_nonzero(w > 0, axis=-1) >= 3
    with np.errstate(divide="ignore", invalid="ignore"):
        w = w / total
        mean = np.sum(w * fr, axis=-1, keepdims=True)
        dev = fr - mean
        dev2 = dev * dev
        var = np.sum(w * dev2, axis=-1)
        skew = np.sum(w * dev2 * dev, axis=-1) / (var * np.sqrt(var))
        kurt = np.sum(w * dev2 * dev2, axis=-1) / (var * var)
    return ShapeMoments(skewness=np.where(enough, skew, np.nan),
                        kurtosis=np.where(enough, kurt, np.nan))


def npr(
    f: np.ndarray,
    G: np.ndarray,
    H: np.ndarray,
    band: Band | None = None,
    *,
    form: str = "inertance",
    work_form: str = "mobility",
) -> np.ndarray:
    """Noncausal power ratio ∫|G − H|² / (4∫|G|²) over the band, in the transform's work form.

    By Parseval this is the energy of the impulse response at t < 0 over its total energy
    (for the band-limited FRF); 0 for a causal linear system, at most 1. Taken in the form the
    Hilbert transform works in (mobility by default), whose integrals converge.
    """
    m = band_mask(f, band)
    w = _work_weights(f, form, work_form)[m]
    return _npr_of(w * np.abs(G[..., m] - H[..., m]) ** 2, w * np.abs(G[..., m]) ** 2)


def _work_weights(f: np.ndarray, form: str, work_form: str) -> np.ndarray:
    """|X_work|² / |X|² per line: the form conversion's factor |j2πf|^(±2), real."""
    ones = np.ones(np.shape(f))
    return np.abs(convert_form(f, ones, form, work_form)) ** 2


def compute_indicators(
    f: np.ndarray,
    G: np.ndarray,
    H: np.ndarray,
    bands: Mapping[str, Band | None],
    *,
    form: str = "inertance",
    work_form: str = "mobility",
    valid: np.ndarray | None = None,
) -> dict[str, float] | dict[str, np.ndarray]:
    """Every indicator on every band, keyed ``"<indicator>:<band name>"``.

    Keys are the names of :data:`INDICATOR_NAMES` joined to the band names by a colon, e.g.
    ``"rms_ratio:full"`` or ``"ratio_db_span:10-20"``; they are stable and used by the store
    and the reports. For G of shape (n_freq,) the values are floats, for batched G arrays of
    shape (...). Indicators undefined on a band (no resonant peak for the shape moments)
    are NaN. ``valid`` (bool, broadcast to G's shape) marks the lines to use; lines outside it
    (unexcited lines filled before the transform, the Nyquist line) are skipped.
    """
    G = np.asarray(G)
    H = np.asarray(H)
    if G.shape != H.shape:
        raise SignalError(f"G and H must have the same shape, got {G.shape} and {H.shape}")
    # Per-line quantities once, as real arrays; each band then reduces a *view* of them (a
    # band is a contiguous run of lines). Invalid lines are NaN in the magnitudes and the
    # ratio, and 0 (with a count of 0) in the summed quantities, so that the reductions need
    # no nan-functions: np.fmax/np.fmin skip NaN, sums over zeros change nothing.
    # The work form differs by a real factor per line, so NPR needs no complex conversion.
    power_g = np.square(G.real) + np.square(G.imag)
    d = G - H
    diff2 = np.square(d.real) + np.square(d.imag)
    mag_g = np.sqrt(power_g)
    mag_h = np.abs(H)
    w = _work_weights(f, form, work_form)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = mag_h / mag_g
    ok = np.isfinite(ratio) & (ratio > 0)  # 20·log10 needs ratio > 0; rms skips G = 0 too
    if valid is not None:
        valid = np.broadcast_to(valid, G.shape)
        ok &= valid
        mag_g = np.where(valid, mag_g, np.nan)
        mag_h = np.where(valid, mag_h, np.nan)
    used = np.isfinite(diff2) & np.isfinite(power_g)
    if valid is not None:
        used &= valid
    lines = {
        "ratio": np.where(ok, ratio, np.nan),
        "r2": np.where(ok, np.square(ratio - 1.0), 0.0),
        "n_ratio": ok.astype(float),
        "mag_g": mag_g,
        "mag_h": mag_h,
        "diff2": np.where(used, w * diff2, 0.0),
        "power": np.where(used, w * power_g, 0.0),
    }
    out: dict[str, np.ndarray] = {}
    with warnings.catch_warnings():
        # A band with no valid line yields NaN indicators, which is the honest answer.
        warnings.simplefilter("ignore", RuntimeWarning)
        for name, band in bands.items():
            _band_indicators(f, lines, name, band, out)
    if G.ndim == 1:
        return {k: float(v) for k, v in out.items()}
    return out


def _band_slice(f: np.ndarray, band: Band | None) -> slice:
    lines = np.flatnonzero(band_mask(f, band))
    return slice(int(lines[0]), int(lines[-1]) + 1)  # contiguous: f is ascending


def _band_indicators(f, lines, name, band, out) -> None:
    """Add every indicator of one band to ``out``."""
    m = _band_slice(f, band)
    ratio = lines["ratio"][..., m]
    with np.errstate(divide="ignore", invalid="ignore"):
        rms = np.sqrt(lines["r2"][..., m].sum(axis=-1) / lines["n_ratio"][..., m].sum(axis=-1))
        # log10 is monotone: the extremes of the ratio give the extremes in dB.
        db_max = 20.0 * np.log10(np.fmax.reduce(ratio, axis=-1))
        db_min = 20.0 * np.log10(np.fmin.reduce(ratio, axis=-1))
        peak = (np.fmax.reduce(lines["mag_h"][..., m], axis=-1)
                / np.fmax.reduce(lines["mag_g"][..., m], axis=-1))
        npr_value = (lines["diff2"][..., m].sum(axis=-1)
                     / (4.0 * lines["power"][..., m].sum(axis=-1)))
    region = half_power_band(f, lines["mag_g"], band)
    # G's and H's peaks over the same region, in one call.
    both = shape_moments(f, np.stack([lines["mag_g"], lines["mag_h"]]), region=region)
    sg = ShapeMoments(both.skewness[0], both.kurtosis[0])
    sh = ShapeMoments(both.skewness[1], both.kurtosis[1])
    values = {
        "rms_ratio": rms,
        "ratio_db_max": db_max,
        "ratio_db_min": db_min,
        "ratio_db_span": db_max - db_min,
        "peak_ratio": peak,
        "npr": npr_value,
        "skewness_g": sg.skewness,
        "kurtosis_g": sg.kurtosis,
        "skewness_h": sh.skewness,
        "kurtosis_h": sh.kurtosis,
    }
    for key in INDICATOR_NAMES:
        out[f"{key}:{name}"] = values[key]
