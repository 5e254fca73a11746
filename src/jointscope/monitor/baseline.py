"""Baselines and change scores: how far a test is from the robot's own healthy state.

Pure functions on arrays (no database). A baseline is built from N healthy tests of one test
configuration: per sensor and indicator a robust centre (median) and spread (1.4826·MAD,
floored), and per sensor the mean log-magnitude FRF and log|H/G| with their scatter. A test is
then scored per sensor by

* ``frf``: the RMS over lines of the FRF's log-magnitude deviation from the baseline mean,
  in units of the baseline's line-by-line scatter (coherence-weighted) — the change of the
  robot's dynamics, which friction that locks a joint shifts without making it nonlinear;
* ``htf``: the same for log|H/G| — the change of the Hilbert mismatch, i.e. of nonlinearity
  (the baseline-relative form of DESIGN.md's indicators, (H/G)/(H₀/G₀));
* ``indicators``: the largest robust z-score of the scalar indicators (spread: the larger
  of 1.4826·MAD and the sample σ of the baseline tests, see :func:`build_baseline`).

Scores are ≈ 1 for a healthy test (by construction of the spread) and grow with the change.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MAD_TO_SIGMA = 1.4826
#: The order of the power mean over sensors that is a test's score (:attr:`Scores.overall`):
#: 2 would be the RMS; 4 weighs a change few sensors see more (method.md §10).
SCORE_ORDER = 4


@dataclass(frozen=True, eq=False)
class Baseline:
    """Baseline of one robot and test configuration.

    Attributes
    ----------
    sensors : tuple of str
    indicator_names : tuple of str
    centre, spread : ndarray, shape (n_sensors, n_indicators)
        Median and robust σ of every indicator.
    log_mag_mean, log_mag_std : ndarray, shape (n_sensors, n_freq)
        Mean and scatter of ln|G| over the baseline tests.
    log_ratio_mean, log_ratio_std : ndarray, shape (n_sensors, n_freq)
        Mean and scatter of ln|H/G|.
    weight : ndarray, shape (n_sensors, n_freq)
        Mean coherence γ², the weight of each line in the spectral scores.
    n_tests : int
    harmonic_f : ndarray, shape (n_bands,), optional
        The bands' centres of the healthy tests' harmonics [Hz]; None (and the two below)
        where any of them lacked harmonics (:func:`with_harmonics`).
    harmonic_mean : ndarray, shape (n_sensors, n_bands, n_orders), complex, optional
        Their mean harmonics per unit command.
    harmonic_power : ndarray, shape (n_tests, n_sensors, n_orders, 2), optional
        Each test's :func:`harmonic_powers`.
    """

    sensors: tuple[str, ...]
    indicator_names: tuple[str, ...]
    centre: np.ndarray
    spread: np.ndarray
    log_mag_mean: np.ndarray
    log_mag_std: np.ndarray
    log_ratio_mean: np.ndarray
    log_ratio_std: np.ndarray
    weight: np.ndarray
    n_tests: int
    harmonic_f: np.ndarray | None = None
    harmonic_mean: np.ndarray | None = None
    harmonic_power: np.ndarray | None = None

    def select(self, sensors: Sequence[str]) -> Baseline:
        """The baseline of a subset of its sensors (in the order given), e.g. the
        accelerometers of a robot that also records its controller's signals."""
        missing = [n for n in sensors if n not in self.sensors]
        if missing:
            raise ValueError(f"the baseline has no sensors {', '.join(missing)}")
        rows = [self.sensors.index(n) for n in sensors]
        return dataclasses.replace(
            self, sensors=tuple(sensors), centre=self.centre[rows], spread=self.spread[rows],
            log_mag_mean=self.log_mag_mean[rows], log_mag_std=self.log_mag_std[rows],
            log_ratio_mean=self.log_ratio_mean[rows], log_ratio_std=self.log_ratio_std[rows],
            weight=self.weight[rows],
            harmonic_mean=None if self.harmonic_mean is None else self.harmonic_mean[rows],
            harmonic_power=None if self.harmonic_power is None
            else self.harmonic_power[:, rows])


def harmonic_powers(harmonics: np.ndarray) -> np.ndarray:
    """Per sensor and order k: Σ|Z_k|² and Σ|Z_1|² over the bands where order k is defined.

    Parameters
    ----------
    harmonics : ndarray, shape (n_sensors, n_bands, n_orders), complex
        A test's harmonics per unit command (order 1 first).

    Returns
    -------
    ndarray, shape (n_sensors, n_orders, 2)
    """
    z = np.asarray(harmonics)
    ok = np.isfinite(z) & np.isfinite(z[..., :1])
    p = np.where(ok, np.abs(np.where(ok, z, 0.0)) ** 2, 0.0)
    p1 = np.where(ok, (np.abs(np.where(ok, z[..., :1], 0.0)) ** 2), 0.0)
    return np.stack([p.sum(axis=1), p1.sum(axis=1)], axis=-1)


def with_harmonics(baseline: Baseline, harmonic_f: np.ndarray,
                   harmonics: np.ndarray) -> Baseline:
    """The baseline with its healthy tests' harmonics.

    Parameters
    ----------
    harmonic_f : ndarray, shape (n_bands,)
    harmonics : ndarray, shape (n_tests, n_sensors, n_bands, n_orders), complex
        Per unit command, the baseline's sensors in its order.
    """
    h = np.asarray(harmonics, dtype=complex)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # bands undefined in every test
        mean = np.nanmean(h.real, axis=0) + 1j * np.nanmean(h.imag, axis=0)
    return dataclasses.replace(baseline, harmonic_f=np.asarray(harmonic_f, dtype=float),
                               harmonic_mean=mean,
                               harmonic_power=np.stack([harmonic_powers(t) for t in h]))


def _log_abs(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        out = np.log(np.abs(x))
    return np.where(np.isfinite(out), out, np.nan)


def build_baseline(
    sensors: Sequence[str],
    indicator_names: Sequence[str],
    indicators: np.ndarray,
    frf: np.ndarray,
    htf: np.ndarray,
    coherence: np.ndarray,
    *,
    min_spread: float = 1e-3,
    min_log_std: float = 0.02,
) -> Baseline:
    """Baseline from healthy tests.

    Parameters
    ----------
    sensors, indicator_names : sequence of str
    indicators : ndarray, shape (n_tests, n_sensors, n_indicators)
        NaN where undefined.
    frf, htf : ndarray, shape (n_tests, n_sensors, n_freq), complex
    coherence : ndarray, shape (n_tests, n_sensors, n_freq)
    min_spread : float
        Floor of an indicator's σ relative to its |centre| (and absolute, for centres ≈ 0),
        so that a perfectly repeatable indicator does not make every change infinite.
    min_log_std : float
        Floor of the line scatter of ln|G| and ln|H/G| (0.02 ≈ 0.17 dB).
    """
    indicators = np.asarray(indicators, dtype=float)
    n = indicators.shape[0]
    if n < 2:
        raise ValueError("a baseline needs at least two healthy tests")
    with warnings.catch_warnings():
        # An indicator undefined at a sensor in every baseline test stays NaN (no z-score
        # for it), without numpy's "All-NaN slice" warning.
        warnings.simplefilter("ignore", RuntimeWarning)
        centre = np.nanmedian(indicators, axis=0)
        mad = np.nanmedian(np.abs(indicators - centre), axis=0)
        sd = np.nanstd(indicators, axis=0, ddof=1) if n > 1 else np.zeros_like(centre)
    # The spread is the robust 1.4826·MAD, but never below the sample σ: from five tests
    # the MAD collapses whenever three of them agree closely (z of 100 and more for a test
    # barely outside them, and ±20 for the baseline's own tests); the σ bounds a baseline
    # test's own |z| by (n − 1)/√n. The relative floor keeps a perfectly repeatable
    # indicator from making every change infinite.
    spread = np.fmax(np.fmax(MAD_TO_SIGMA * mad, sd),
                     min_spread * np.maximum(np.abs(centre), 1.0))
    spread = np.where(np.isfinite(centre), spread, np.nan)
    lm = _log_abs(frf)
    lr = _log_abs(htf) - lm
    with warnings.catch_warnings():
        # Lines undefined in every baseline test (NaN) stay NaN and carry no weight.
        warnings.simplefilter("ignore", RuntimeWarning)
        return _assemble(sensors, indicator_names, centre, spread, lm, lr, coherence, n,
                         min_log_std)


#: Half-width [lines] of the window over which the baseline's line variance is pooled.
POOL_LINES = 3


def _line_scatter(x: np.ndarray, n: int, min_log_std: float) -> np.ndarray:
    """Scatter of a new test about the baseline mean, per line: the sample variance pooled
    over ±POOL_LINES neighbouring lines, times (1 + 1/n) for the mean's own error.

    Why pooled: from n = 5 tests a single line's variance has 4 degrees of freedom, and
    E[σ²/s²] = (n−1)/(n−3) = 2 — a healthy test would score √2.4 ≈ 1.55 on average and
    heavy-tailed. Pooling 7 lines (28 degrees of freedom) brings that factor to 1.08, and
    the (1 + 1/n) term accounts for comparing with a mean of only n tests, so a healthy
    test scores ≈ 1 (docs/validation.md, detection benchmark).
    """
    var = np.nanvar(x, axis=0, ddof=1)
    finite = np.isfinite(var)
    k = np.ones(2 * POOL_LINES + 1)
    summed = np.apply_along_axis(lambda v: np.convolve(v, k, mode="same"), -1,
                                 np.where(finite, var, 0.0))
    count = np.apply_along_axis(lambda v: np.convolve(v, k, mode="same"), -1,
                                finite.astype(float))
    with np.errstate(invalid="ignore", divide="ignore"):
        pooled = np.where(finite, summed / count, np.nan)
    return np.maximum(np.sqrt(pooled * (1 + 1 / n)), min_log_std)


def _assemble(sensors, indicator_names, centre, spread, lm, lr, coherence, n, min_log_std):
    return Baseline(
        sensors=tuple(sensors),
        indicator_names=tuple(indicator_names),
        centre=centre,
        spread=spread,
        log_mag_mean=np.nanmean(lm, axis=0),
        log_mag_std=_line_scatter(lm, n, min_log_std),
        log_ratio_mean=np.nanmean(lr, axis=0),
        log_ratio_std=_line_scatter(lr, n, min_log_std),
        weight=np.nanmean(coherence, axis=0),
        n_tests=n,
    )


@dataclass(frozen=True, eq=False)
class Scores:
    """Change scores of one test per sensor, each of shape (n_sensors,)."""

    frf: np.ndarray
    htf: np.ndarray
    indicators: np.ndarray
    worst_indicator: tuple[str, ...]

    @property
    def combined(self) -> np.ndarray:
        """The larger of the FRF and H/G scores, per sensor (shown on the chain figure)."""
        return np.fmax(self.frf, self.htf)

    @property
    def overall(self) -> float:
        """The test's change score: the power mean of order 4 (:data:`SCORE_ORDER`) over
        sensors of the FRF score, (Σ sᵢ⁴ / n)^¼.

        Why a mean and not the largest per-sensor score: a joint fault changes the whole
        arm's dynamics, so it moves every sensor's FRF, while the noise of the sensors is
        independent — a mean keeps the fault and averages the noise. On the detection
        benchmark the maximum over sensors and over FRF and H/G scores gave healthy sessions
        a median 1.5 and 10 % above 3; the RMS a median 0.95 and none above 2 with the
        same separation of the faults (validation.md). The H/G score is heavier-tailed when
        healthy (ill-conditioned lines near antiresonances) and serves localisation along
        the chain; the scalar indicators' z-scores are reported only (with 5 baseline tests
        their MAD is far below their scatter).

        Why order 4 and not the RMS (order 2): a fault few signals see — the UR5's wrist 3
        backlash through the controller's signals, in wrist 3's effort only (scores 4–7
        among 8–14 signals near 0.85), the Panda's joint 7 friction in joint 7's effort
        alone (7.4 among 7) — the RMS averages away (1.9–2.9), order 4 keeps above the
        alert limit. A change every signal sees alike scores the same under either; the
        score always lies between the RMS and the largest signal. Healthy visits score a
        little more (median 0.94 → 0.95 on the two-link twin, 1.26 → 1.44 on the UR5's 18
        controller signals; none above 2.6 in 960 held-out visits of six fleets;
        method.md §10, validation.md).
        """
        return self.overall_of(None)

    def overall_of(self, rows: Sequence[int] | None) -> float:
        """:attr:`overall` over some of the sensors only (``rows``, positions in the
        baseline's order; None: all)."""
        v = self.frf if rows is None else self.frf[list(rows)]
        finite = v[np.isfinite(v)]
        if not finite.size:
            return float("nan")
        largest = float(np.max(np.abs(finite)))
        if largest == 0.0:
            return 0.0
        # Scaled by the largest so that the fourth powers neither under- nor overflow.
        return largest * float(np.mean((finite / largest) ** SCORE_ORDER) ** (1 / SCORE_ORDER))


def _spectral_score(dev: np.ndarray, std: np.ndarray, weight: np.ndarray) -> np.ndarray:
    z2 = (dev / std) ** 2
    w = np.where(np.isfinite(z2), weight, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(np.nansum(w * np.where(np.isfinite(z2), z2, 0.0), axis=-1)
                       / np.sum(w, axis=-1))


def score_test(
    baseline: Baseline,
    indicators: np.ndarray,
    frf: np.ndarray,
    htf: np.ndarray,
    coherence: np.ndarray,
) -> Scores:
    """Scores of one test against a baseline.

    Parameters
    ----------
    indicators : ndarray, shape (n_sensors, n_indicators)
    frf, htf : ndarray, shape (n_sensors, n_freq), complex
    coherence : ndarray, shape (n_sensors, n_freq)
    """
    lm = _log_abs(frf)
    lr = _log_abs(htf) - lm
    weight = np.minimum(baseline.weight, np.asarray(coherence))
    s_frf = _spectral_score(lm - baseline.log_mag_mean, baseline.log_mag_std, weight)
    s_htf = _spectral_score(lr - baseline.log_ratio_mean, baseline.log_ratio_std, weight)
    z = np.abs(np.asarray(indicators, dtype=float) - baseline.centre) / baseline.spread
    z = np.where(np.isfinite(z), z, np.nan)
    with np.errstate(all="ignore"):
        worst = np.nanargmax(np.where(np.isnan(z), -np.inf, z), axis=-1)
    s_ind = np.take_along_axis(z, worst[:, None], axis=-1)[:, 0]
    names = tuple(baseline.indicator_names[i] for i in worst)
    return Scores(frf=s_frf, htf=s_htf, indicators=s_ind, worst_indicator=names)


def relative_indicators(
    f: np.ndarray,
    frf: np.ndarray,
    htf: np.ndarray,
    baseline: Baseline,
    bands: dict[str, tuple[float, float]],
) -> dict[str, np.ndarray]:
    """DESIGN.md's baseline-relative indicators: rms_ratio and ratio_db of
    (H/G)/(H₀/G₀) per band, where H₀/G₀ is the baseline's mean |H/G| (geometric mean over
    its tests). 0 and 0 dB for a test that mismatches exactly as the healthy robot did.

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
    frf, htf : ndarray, shape (n_sensors, n_freq), complex
    bands : dict of name to (low, high) [Hz]

    Returns
    -------
    dict of str to ndarray, shape (n_sensors,)
        Keys ``rel_rms_ratio:<band>``, ``rel_ratio_db_max:<band>``, ``rel_ratio_db_min:…``,
        ``rel_ratio_db_span:…``; NaN where a band has no usable line.
    """
    from jointscope.signal import ratio_db, rms_ratio

    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(np.asarray(htf) / np.asarray(frf)) / np.exp(baseline.log_ratio_mean)
    rel = np.where(np.isfinite(rel), rel, np.nan)
    one = np.ones_like(rel)
    out: dict[str, np.ndarray] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN band gives NaN
        for name, band in bands.items():
            out[f"rel_rms_ratio:{name}"] = rms_ratio(f, one, rel, band)
            db = ratio_db(f, one, rel, band)
            out[f"rel_ratio_db_max:{name}"] = db.max
            out[f"rel_ratio_db_min:{name}"] = db.min
            out[f"rel_ratio_db_span:{name}"] = db.span
    return out


def common_change(log_change: np.ndarray, weight: np.ndarray | None = None) -> np.ndarray:
    """How far a change of the FRFs is one factor shared by every sensor.

    A nonlinearity at the excited joint's own drive (friction on the motor shaft, a gear
    between motor and link) enters the otherwise linear structure through the same
    coordinate as the excitation, so every sensor's FRF is its own linear transmissibility
    times one common factor, G_s = T_s·F, and the fault changes all of them alike:
    ln G_s − ln G_s0 = ln F − ln F0 for every s. A change elsewhere along the chain enters
    through another coordinate and changes each sensor differently (docs/method.md §8).

    Parameters
    ----------
    log_change : ndarray, shape (..., n_sensors, n_freq)
        ln|G| − ln|G_ref| per line (or the complex ln(G/G_ref)); NaN lines are left out.
    weight : ndarray, broadcastable to ``log_change``, optional
        Line weights (e.g. coherence), default 1.

    Returns
    -------
    ndarray, shape (...)
        RMS of the departure from the sensors' weighted mean change, over the RMS of the
        change: 0 when every sensor changed by one factor, about √(1 − 1/n_sensors) for
        unrelated changes, NaN without a usable line.
    """
    x = np.asarray(log_change)
    w = np.ones(x.shape) if weight is None else np.broadcast_to(weight, x.shape).astype(float)
    w = np.where(np.isfinite(x), w, 0.0)
    x = np.where(np.isfinite(x), x, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.sum(w * x, axis=-2, keepdims=True) / np.sum(w, axis=-2, keepdims=True)
        mean = np.where(np.isfinite(mean), mean, 0.0)
        total = np.sum(w, axis=(-2, -1))
        change = np.sum(w * np.abs(x) ** 2, axis=(-2, -1)) / total
        spread = np.sum(w * np.abs(x - mean) ** 2, axis=(-2, -1)) / total
        return np.sqrt(spread / change)


def common_change_against(baseline: Baseline, f: np.ndarray, frf: np.ndarray,
                          coherence: np.ndarray, band: tuple[float, float] | None = None,
                          rows: Sequence[int] | None = None) -> float:
    """:func:`common_change` of a test's ln|G| against its baseline's mean.

    Lines are weighted by coherence over the baseline's line variance (the least-squares
    weights of the common factor), so noisy lines count little.

    Parameters
    ----------
    f : ndarray, shape (n_freq,) [Hz]
    frf : ndarray, shape (n_sensors, n_freq), complex
    coherence : ndarray, shape (n_sensors, n_freq)
    band : (low, high) [Hz], optional
        Default 1 Hz to 72 % of the highest line: below 1 Hz a sweep hardly excites the
        structure, and near the top the anti-alias filter and aliasing rule (thesis §4.5.1;
        45 Hz for the thesis's plan).
    rows : sequence of int, optional
        The sensors (rows of ``frf``, in the baseline's order) to compare; default all.
    """
    f = np.asarray(f, dtype=float)
    low, high = band if band is not None else (1.0, 0.72 * float(f[-1]))
    lines = (f >= low) & (f <= high)
    dev = (_log_abs(frf) - baseline.log_mag_mean)[:, lines]
    weight = (np.minimum(baseline.weight, np.asarray(coherence))
              / baseline.log_mag_std ** 2)[:, lines]
    if rows is not None:
        dev, weight = dev[list(rows)], weight[list(rows)]
    return float(common_change(dev, weight))
