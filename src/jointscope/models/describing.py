"""Describing-function models of Coulomb friction and backlash (thesis §3.2.3, §3.2.4).

Errata applied (see docs/method.md):

* Eq. 3.54 reads "AR" for 4R; the phase is taken with a four-quadrant arctangent.
* Eq. 3.56 divides by F/m; the inertance is ω²A/F (the form that reduces to the linear
  FRF as R → 0 for any m).
* Eq. 3.69: the prefactor of b₁ is nA/π, not 4n/π (δ → 0 must give N → n).
"""

from __future__ import annotations

import numpy as np

from jointscope.errors import SignalError
from jointscope.signal.frf import convert_form


def coulomb_amplitude(
    f: np.ndarray,
    fn: float,
    zeta: float,
    m: float,
    force: float,
    friction: float,
    solution: str = "quadratic",
) -> np.ndarray:
    """Displacement amplitude A [m] of the friction SDOF under F sin ωt (Eqs. 3.52, 3.53).

    The describing function replaces the Coulomb force R sgn(ẋ) by the viscous term
    4R/(πωA)·ẋ. ``"quadratic"`` solves Eq. 3.52,
    [(ω² − ωₙ²)² + (2ζωₙω)²]A² + (16ζωₙωR/(mπ))A + (4R/(mπ))² − (F/m)² = 0, for its positive
    root; ``"simplified"`` is Eq. 3.53, which drops the cross term. Both give A = 0 for
    R/F >= π/4, where the describing function predicts no motion.
    """
    if not (fn > 0 and zeta >= 0 and m > 0 and force > 0 and friction >= 0):
        raise SignalError(
            "need fn > 0, zeta >= 0, m > 0, force > 0, friction >= 0; got "
            f"fn={fn}, zeta={zeta}, m={m}, force={force}, friction={friction}"
        )
    w = 2 * np.pi * np.asarray(f, dtype=float)
    wn = 2 * np.pi * fn
    a = (w**2 - wn**2) ** 2 + (2 * zeta * wn * w) ** 2
    r = 4 * friction / (m * np.pi)
    c = r**2 - (force / m) ** 2
    if solution == "quadratic":
        b = 16 * zeta * wn * w * friction / (m * np.pi)
        disc = np.maximum(b**2 - 4 * a * c, 0.0)
        # Stable form of the positive root: (−b + √disc)/(2a) = −2c / (b + √disc).
        with np.errstate(divide="ignore", invalid="ignore"):
            amp = np.where(b + np.sqrt(disc) > 0, -2 * c / (b + np.sqrt(disc)), 0.0)
    elif solution == "simplified":
        amp = np.sqrt(np.maximum(-c, 0.0) / a)
    else:
        raise SignalError(f"solution must be 'quadratic' or 'simplified', got {solution!r}")
    return np.where(c < 0, np.maximum(amp, 0.0), 0.0)


def coulomb_sdof_frf(
    f: np.ndarray,
    fn: float,
    zeta: float,
    m: float,
    force: float,
    friction: float,
    form: str = "inertance",
    solution: str = "quadratic",
) -> np.ndarray:
    """Describing-function FRF of m(ẍ + 2ζωₙẋ + ωₙ²x) + R sgn(ẋ) = F sin ωt.

    Parameters
    ----------
    f : array_like, shape (..., n_freq)
        Frequencies [Hz].
    fn, zeta, m : float
        Natural frequency [Hz], viscous damping ratio, mass [kg].
    force : float
        Forcing amplitude F [N].
    friction : float
        Coulomb friction force R [N].
    form : {"inertance", "mobility", "receptance"}
    solution : {"quadratic", "simplified"}
        Eq. 3.52 (accurate at resonance) or Eq. 3.53 (the thesis's Fig. 3.14 trend).

    Returns
    -------
    ndarray, complex
        (A/F)·e^{jψ} in the requested form, with the phase ψ of x(t) = A sin(ωt + ψ) from
        sin ψ = −(2ζωₙωA + 4R/(mπ))·m/F and cos ψ = −(ω² − ωₙ²)A·m/F (Eq. 3.54 corrected).
        Zero where there is no motion (R/F >= π/4).
    """
    f = np.asarray(f, dtype=float)
    amp = coulomb_amplitude(f, fn, zeta, m, force, friction, solution)
    w = 2 * np.pi * f
    wn = 2 * np.pi * fn
    psi = np.arctan2(
        -(2 * zeta * wn * w * amp + 4 * friction / (m * np.pi)), -(w**2 - wn**2) * amp
    )
    receptance = np.where(amp > 0, amp / force * np.exp(1j * psi), 0.0)
    return convert_form(f, receptance, "receptance", form)


def backlash_df(amplitude: np.ndarray, half_gap: float, slope: float = 1.0) -> np.ndarray:
    """Describing function N(A) of friction-controlled backlash (Eqs. 3.68–3.70, corrected).

    For the input A sin ωt through a play of half-width δ and slope n,
    a₁ = (4nδ/π)(δ/A − 1) and b₁ = (nA/π)[π/2 − asin(2δ/A − 1) − (2δ/A − 1)√(1 − (2δ/A − 1)²)],
    and N = (b₁ + j a₁)/A. N → n as δ → 0; N = 0 for A <= δ (the output never moves).

    Parameters
    ----------
    amplitude : array_like
        Input amplitude A (same unit as ``half_gap``).
    half_gap : float
        Half the backlash width δ >= 0.
    slope : float
        Gain n of the engaged transmission.

    Returns
    -------
    ndarray, complex, shape of ``amplitude``
        Its phase is negative: the output lags.
    """
    if half_gap < 0:
        raise SignalError(f"half_gap must be >= 0, got {half_gap}")
    A = np.asarray(amplitude, dtype=float)
    if np.any(A <= 0):
        raise SignalError("amplitude must be positive")
    d = half_gap
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.clip(2 * d / A - 1, -1.0, 1.0)
        a1 = 4 * slope * d / np.pi * (d / A - 1)
        b1 = slope * A / np.pi * (np.pi / 2 - np.arcsin(u) - u * np.sqrt(1 - u**2))
        N = (b1 + 1j * a1) / A
    return np.where(d < A, N, 0.0 + 0.0j)


def backlash_sdof_frf(
    f: np.ndarray,
    fn: float,
    zeta: float,
    m: float,
    force: float,
    half_gap: float,
    form: str = "inertance",
) -> np.ndarray:
    """Describing-function FRF of m(ẍ + 2ζωₙẋ) + m ωₙ² N(A)·x = F sin ωt: the spring acts
    through a friction-controlled play of half-width δ (:func:`backlash_df`).

    The amplitude at each line solves |m ωₙ² N(A) − mω² + jωc|·A = F by a relaxed
    fixed-point iteration, continued from the line below (an upward sweep: where the
    softening makes the response two-valued, the branch a sweep from below follows).

    Parameters
    ----------
    f : array_like, shape (n_freq,)
        Frequencies [Hz], increasing.
    fn, zeta, m : float
        Natural frequency [Hz] and viscous damping ratio of the engaged system, mass [kg].
    force : float
        Forcing amplitude F [N].
    half_gap : float
        δ [m]; 0 gives the linear FRF.
    form : {"inertance", "mobility", "receptance"}

    Returns
    -------
    ndarray, complex, shape (n_freq,)
    """
    f = np.asarray(f, dtype=float)
    k = m * (2 * np.pi * fn) ** 2
    c = 2 * zeta * m * 2 * np.pi * fn
    receptance = np.zeros(f.shape, dtype=complex)
    amp = force / k
    for i, w in enumerate(2 * np.pi * f):
        x = force / (k - m * w**2 + 1j * w * c)
        for _ in range(2000):
            n = backlash_df(np.array([max(amp, 1e-300)]), half_gap)[0] if half_gap > 0 else 1.0
            x = force / (k * n - m * w**2 + 1j * w * c)
            if abs(abs(x) - amp) <= 1e-12 * abs(x):
                break
            amp = 0.5 * amp + 0.5 * abs(x)
        amp = abs(x)
        receptance[i] = x / force
    return convert_form(f, receptance, "receptance", form)


def coulomb_friction_fit(
    f: np.ndarray,
    G: np.ndarray,
    fn: float,
    zeta: float,
    m: float,
    force: float,
    form: str = "inertance",
    solution: str = "quadratic",
) -> float:
    """The Coulomb friction force R [N] whose describing-function FRF fits a measured one.

    The inverse of :func:`coulomb_sdof_frf` for a structure whose linear part (fn, zeta, m)
    is known — from the healthy baseline, in a maintenance setting — and whose forcing
    amplitude F is the test's: R minimises the squared relative error of the complex FRF
    over the lines where the measurement is non-zero, bounded to [0, πF/4) (beyond, the
    describing function predicts no motion).

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
        [Hz]
    G : ndarray, shape (n_freq,), complex
        The measured FRF in ``form``.
    fn, zeta, m, force : float
        As for :func:`coulomb_sdof_frf`.

    Returns
    -------
    float
        R [N]; R / force is the friction ratio.
    """
    from scipy.optimize import minimize_scalar

    f = np.asarray(f, dtype=float)
    G = np.asarray(G)
    lines = np.isfinite(G) & (np.abs(G) > 0) & (f > 0)
    if lines.sum() < 3:
        raise SignalError("a friction fit needs at least three lines with a non-zero FRF")
    f, G = f[lines], G[lines]

    def misfit(friction: float) -> float:
        model = coulomb_sdof_frf(f, fn, zeta, m, force, friction, form, solution)
        return float(np.sum(np.abs(model / G - 1) ** 2))

    top = np.pi / 4 * force * (1 - 1e-6)
    # A coarse scan first: the misfit need not be unimodal over the whole range.
    grid = np.linspace(0.0, top, 65)
    best = int(np.argmin([misfit(r) for r in grid]))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    res = minimize_scalar(misfit, bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-9 * force})
    return float(res.x)
