"""Hilbert transform of a frequency response function.

Definition (forward Fourier transform e^{-j2πft}): over the two-sided spectrum,
G(−f) = conj G(f),

    H(f) = (j/π) · PV ∫ G(φ) / (φ − f) dφ,

so that a causal linear FRF satisfies H = G exactly, and a mismatch reveals nonlinearity.
Inertance does not vanish at high frequency, so the transform works on mobility (or
receptance) and converts back (thesis §3.1.4).

Three methods:

``exact`` (default)
    The principal value by Maclaurin's odd-line rule: the kernel −2j/(π n) on odd line
    offsets n only, applied as a linear (not circular) FFT convolution, plus the analytic
    transform of an asymptotic tail fitted at the band edge. On the analytic SDOF of
    thesis §3.1.4 this gives rms(|H/G| − 1) ≈ 0.002 over 1–25.6 Hz, where the thesis's
    procedure gives ≈ 0.1.
``kao``
    The procedure of thesis Appendices A/B, faithfully: kernel −j/(π n) on every line,
    circular FFT convolution, optional null buffer; for reproducing its figures.
``quadrature``
    Direct principal-value integration of the piecewise-linear interpolant, with the same
    tail; O(n²), a slow independent cross-check.

All methods take G of shape (..., n_freq) on a uniform grid that starts at f = 0 or at
f = df, and return H on the same lines with the same shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import fft as sp_fft
from scipy import special

from jointscope.errors import SignalError
from jointscope.signal.frf import convert_form

METHODS = ("exact", "kao", "quadrature")
#: Form the transform works in → power q of 1/s by which it differs from inertance.
WORK_FORMS = {"inertance": 0, "mobility": 1, "receptance": 2}


@dataclass(frozen=True)
class _Grid:
    """A uniform line grid: f_i = (i + shift)·df, i = 0..n−1, shift 0 (from DC) or ½.

    Grids starting at df are completed with a DC line and marked ``padded``. The half-line
    grid (shift ½) is that of an antiperiodic excitation (odd harmonics of its period); its
    two-sided form has no line at 0 and every offset between lines is still whole.
    """

    df: float
    shift: float
    padded: bool


def _grid(f: np.ndarray) -> _Grid:
    f = np.asarray(f, dtype=float)
    if f.ndim != 1 or f.size < 4:
        raise SignalError(f"frequency lines must be a 1-D array of at least 4 lines, got {f.shape}")
    df = f[1] - f[0]
    if not df > 0:
        raise SignalError("frequency lines must increase")
    if not np.allclose(np.diff(f), df, rtol=1e-6, atol=0):
        raise SignalError("Hilbert transform needs uniformly spaced frequency lines")
    for shift, padded in ((0.0, False), (1.0, True), (0.5, False)):
        if abs(f[0] - shift * df) <= 1e-4 * df:  # files store ~6 significant digits
            return _Grid(float(df), 0.0 if padded else shift, padded)
    raise SignalError(
        f"frequency lines must start at 0, at df/2 or at df (df = {df:g} Hz), "
        f"got f[0] = {f[0]:g} Hz"
    )


def _full_grid(f: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray, _Grid]:
    G = np.asarray(G, dtype=complex)
    if G.shape[-1] != np.shape(f)[-1]:
        raise SignalError(
            f"G has {G.shape[-1]} values on its last axis but there are {np.shape(f)[-1]} lines"
        )
    if not np.all(np.isfinite(G)):
        raise SignalError("FRF contains NaN or Inf values")
    grid = _grid(f)
    if grid.padded:
        G = np.concatenate([np.zeros((*G.shape[:-1], 1), complex), G], axis=-1)
    n = G.shape[-1]
    return grid.df * (np.arange(n) + grid.shift), G, grid


def _strip(H: np.ndarray, grid: _Grid) -> np.ndarray:
    return H[..., 1:] if grid.padded else H


def _check_tail(work_form: str, tail: bool, tail_terms: int) -> None:
    if work_form == "inertance" and not tail:
        raise SignalError("the inertance work form needs the tail model (tail=True)")
    if tail and tail_terms < 1:
        raise SignalError(f"tail_terms must be at least 1, got {tail_terms}")


def _to_work(f: np.ndarray, G: np.ndarray, form: str, work_form: str) -> np.ndarray:
    if work_form not in WORK_FORMS:
        raise SignalError(f"work_form must be one of {tuple(WORK_FORMS)}, got {work_form!r}")
    W = convert_form(f, G, form, work_form)
    if f[0] == 0:
        # The DC line of the work form is 0/0 after a division, and the measured DC line
        # (mean-removed blocks) carries nothing. It is real; continue line 1 there: 0 for a
        # grounded structure's mobility, finite for a free one or a velocity-commanded
        # joint (acceleration over velocity command ∝ f at low frequency).
        W[..., 0] = W[..., 1].real
    return W


# --- tail model --------------------------------------------------------------------------
#
# Above the band edge F the inertance of a structure tends to its mass line and the
# remaining modes add terms in 1/s (s = j2πf):  G(f) ≈ Σ_p a_p s^{-p},  p = 0..terms-1.
# The coefficients are fitted by least squares over the top lines of the band. In the
# work form (mobility: G/s, receptance: G/s²) the tail is Σ_p a_p s^{-(p+q)}. Its Hilbert
# transform on the data lines is linear in a_p and conj(a_p) with data-independent
# weights, which are computed once per grid and cached.


@lru_cache(maxsize=64)
def _tail_fit_operator(f_top: tuple[float, ...], terms: int) -> np.ndarray:
    """Least-squares operator (terms, n_fit) mapping the top lines to the a_p."""
    s = 2j * np.pi * np.asarray(f_top)
    A = np.stack([s ** (-p) for p in range(terms)], axis=-1)  # (n_fit, terms)
    scale = np.linalg.norm(A, axis=0)  # column scaling for conditioning
    op = np.linalg.pinv(A / scale) / scale[:, None]
    op.setflags(write=False)
    return op


def _fit_tail(f: np.ndarray, G: np.ndarray, terms: int, fraction: float) -> np.ndarray:
    """Least-squares coefficients a_p of G ≈ Σ a_p s^{-p} over the top lines; (..., terms)."""
    n = f.size
    n_fit = max(round(fraction * n), 2 * terms, 3)
    n_fit = min(n_fit, n - 1)
    op = _tail_fit_operator(tuple(f[n - n_fit :].tolist()), terms)
    return np.einsum("pk,...k->...p", op, G[..., n - n_fit :])


def _odd_tail_sums_first(n: int, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed form (digamma) of the P = 1 sums of :func:`_odd_tail_sums`."""
    k = np.arange(n, dtype=float)
    s2 = round(2 * shift)  # 0 or 1
    i0 = np.where((n - k) % 2 == 1, n, n + 1).astype(float)
    u0 = np.where((n + k + s2) % 2 == 1, n, n + 1).astype(float)
    tp = np.empty(n)
    tm = np.empty(n)
    ks = k + shift
    ok = ks > 0
    tp[ok] = (special.digamma((i0[ok] + shift) / 2) - special.digamma((i0[ok] - k[ok]) / 2)) / (
        2 * ks[ok])
    tm[ok] = (special.digamma((u0[ok] + k[ok] + 2 * shift) / 2)
              - special.digamma((u0[ok] + shift) / 2)) / (2 * ks[ok])
    if not ok[0]:  # k = 0 on the DC grid: Σ 1/i² over every other i
        tp[0] = special.polygamma(1, i0[0] / 2) / 4
        tm[0] = special.polygamma(1, u0[0] / 2) / 4
    return tp, tm


def _odd_tail_sums(
    n: int, power: int, shift: float = 0.0, extent: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """Tail sums of the odd-line rule for data lines k = 0..n−1 of a grid (i + shift)·df:

    T⁺_P(k) = Σ_{i≥n, i−k odd} 1/((i+s)^P (i−k)),
    T⁻_P(k) = Σ_{u≥n, u+k+2s odd} 1/((u+s)^P (u+k+2s)).

    P = 1 in closed form (digamma); P ≥ 2 by direct summation to ``extent * n`` lines plus
    the integral estimate of the remainder.
    """
    if power == 1:
        return _odd_tail_sums_first(n, shift)
    s2 = round(2 * shift)
    k = np.arange(n)
    tp = np.zeros(n)
    tm = np.zeros(n)
    stop = extent * n
    chunk = max(1, 4_000_000 // n)
    for a in range(n, stop, chunk):
        i = np.arange(a, min(a + chunk, stop))
        ip = 1.0 / (i.astype(float) + shift) ** power
        d_plus = i[None, :] - k[:, None]
        d_minus = i[None, :] + k[:, None] + s2
        tp += np.sum(np.where(d_plus % 2 == 1, ip / d_plus, 0.0), axis=1)
        tm += np.sum(np.where(d_minus % 2 == 1, ip / d_minus, 0.0), axis=1)
    # Σ over every other i > stop of i^{-(P+1)} (1 + O(k/i)) ≈ stop^{-P} / (2P).
    tail = 1.0 / (2.0 * power * float(stop) ** power)
    tp += tail * (1 + k / stop)
    tm += tail * (1 - k / stop)
    return tp, tm


def _odd_tail_difference(n: int, shift: float) -> np.ndarray:
    """D(k) = Σ_{i≥n, i−k odd} 1/(i−k) − Σ_{u≥n, u+k+2s odd} 1/(u+k+2s), in closed form."""
    k = np.arange(n, dtype=float)
    s2 = round(2 * shift)
    i0 = np.where((n - k) % 2 == 1, n, n + 1).astype(float)
    u0 = np.where((n + k + s2) % 2 == 1, n, n + 1).astype(float)
    return (special.digamma((u0 + k + s2) / 2) - special.digamma((i0 - k) / 2)) / 2


@lru_cache(maxsize=64)
def _tail_weights(n: int, q: int, terms: int, shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Weights B⁺, B⁻ of shape (terms, n): HT of the unit tail term s^{-(p+q)} at df = 1.

    The discrete odd-line rule over the tail lines beyond the data, a s^{-P} on the positive
    side and conj(a) s^{-P} on the negative side, gives (2j/π) Σ t_i / (i − k); with
    s = j2π(i + shift) this is B⁺_P = (2j/π) (j2π)^{-P} T⁺_P and
    B⁻_P = −(2j/π) (−j2π)^{-P} T⁻_P.
    """
    bp = np.empty((terms, n), complex)
    bm = np.empty((terms, n), complex)
    for p in range(terms):
        power = p + q
        if power == 0:
            # The constant (mass-line) term of an inertance: each side's sum diverges, their
            # difference converges, and only the real part of the constant (the physical,
            # real mass line) contributes: a B⁺ + conj(a) B⁻ = Re(a) (2j/π) D.
            bp[p] = bm[p] = (1j / np.pi) * _odd_tail_difference(n, shift)
            continue
        tp, tm = _odd_tail_sums(n, power, shift)
        bp[p] = (2j / np.pi) * (2j * np.pi) ** (-power) * tp
        bm[p] = -(2j / np.pi) * (-2j * np.pi) ** (-power) * tm
    bp.setflags(write=False)
    bm.setflags(write=False)
    return bp, bm


def _tail_correction(
    coef: np.ndarray, bp: np.ndarray, bm: np.ndarray, scale: np.ndarray, q: int
) -> np.ndarray:
    """HT of the fitted tail on the data lines: Σ_p a_p·scale_p·B⁺_p + conj(a_p)·scale_p·B⁻_p.

    In inertance (q = 0) the mass line is an impulse at t = 0, causal but invisible to the
    principal value (the transform of a constant is 0), so its value G(∞) is added back:
    H = HT(G) + G(∞).
    """
    out = np.einsum("...p,pk->...k", coef * scale, bp) + np.einsum(
        "...p,pk->...k", np.conj(coef) * scale, bm
    )
    if q == 0:
        out = out + coef[..., :1].real
    return out


# --- exact: odd-line kernel, linear convolution -------------------------------------------


@lru_cache(maxsize=32)
def _odd_kernel_fft(n: int, half: bool) -> tuple[int, np.ndarray]:
    """FFT of the odd-line kernel c(m) = −2j/(π m), m odd, over the offsets the output needs.

    Outputs k = 0..n−1 from the two-sided inputs use offsets m = k − i in [−(n−1), 2n−2]
    (DC grid, inputs −(n−1)..n−1) or [−(n−1), 2n−1] (half-line grid, inputs −n..n−1). A
    circular convolution as long as that kernel plus n − 1 (3n − 2, resp. 3n − 1) leaves
    those outputs free of wrap-around: half the length of a full linear convolution.
    """
    m = np.arange(-(n - 1), 2 * n - 1 + int(half))
    c = np.zeros(m.size, complex)
    odd = m % 2 != 0
    c[odd] = -2j / (np.pi * m[odd])
    nfft = sp_fft.next_fast_len(m.size)
    kernel = sp_fft.fft(c, nfft)
    kernel.setflags(write=False)
    return nfft, kernel


def _two_sided(W: np.ndarray, half: bool = False) -> np.ndarray:
    """The negative lines from W(−f) = conj W(f), in order, followed by W.

    DC grid: lines −(n−1)..(n−1) (line 0 once); half-line grid: −n..n−1 ((i + ½)·df).
    """
    negative = np.conj(W[..., ::-1]) if half else np.conj(W[..., :0:-1])
    return np.concatenate([negative, W], axis=-1)


def _exact_core(W: np.ndarray, half: bool = False) -> np.ndarray:
    n = W.shape[-1]
    nfft, kernel = _odd_kernel_fft(n, half)
    conv = sp_fft.ifft(sp_fft.fft(_two_sided(W, half), nfft, axis=-1) * kernel, axis=-1)
    # Input index q = i + q0 (q0 = n − 1, or n on the half grid) and kernel index
    # r = m + n − 1 put output line k at q + r = k + q0 + n − 1.
    start = 2 * n - 2 + int(half)
    return conv[..., start : start + n]


def hilbert_exact(
    f: np.ndarray,
    G: np.ndarray,
    *,
    form: str = "inertance",
    work_form: str = "mobility",
    tail: bool = True,
    tail_terms: int = 3,
    tail_fraction: float = 0.05,
) -> np.ndarray:
    """HT by the odd-line rule with linear convolution and an analytic tail.

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
        Uniform lines [Hz] starting at 0 or at df.
    G : ndarray, shape (..., n_freq), complex
        FRF in form ``form``.
    form : str
        Form of ``G`` (receptance, mobility or inertance).
    work_form : {"mobility", "receptance", "inertance"}
        Form in which the transform is taken. Mobility (default) and receptance vanish at
        high frequency; inertance suits free structures (a rigid-body mode makes the
        mobility infinite at DC), its real mass line being handled by the tail.
    tail : bool
        Add the transform of the fitted tail above the band edge (recommended).
    tail_terms : int
        Terms of the tail model G ≈ Σ_{p<terms} a_p (j2πf)^{-p}; 1 is the mass line.
    tail_fraction : float
        Fraction of the band's top lines used to fit the tail.

    Returns
    -------
    ndarray, shape (..., n_freq), complex
        HTF in form ``form`` on the lines of ``f``.
    """
    fg, Gg, grid = _full_grid(f, G)
    W = _to_work(fg, Gg, form, work_form)
    _check_tail(work_form, tail, tail_terms)
    Hw = _exact_core(W, half=grid.shift > 0)
    if tail:
        q = WORK_FORMS[work_form]
        coef = _fit_tail(fg, convert_form(fg, Gg, form, "inertance"), tail_terms, tail_fraction)
        bp, bm = _tail_weights(fg.size, q, tail_terms, grid.shift)
        scale = grid.df ** (-(np.arange(tail_terms) + q))  # weights are for df = 1
        Hw = Hw + _tail_correction(coef, bp, bm, scale, q)
    return _strip(convert_form(fg, Hw, work_form, form), grid)


# --- kao: thesis Appendix A/B -------------------------------------------------------------


def hilbert_kao(
    f: np.ndarray,
    G: np.ndarray,
    *,
    form: str = "inertance",
    work_form: str = "mobility",
    null_buffer: float = 1.0,
) -> np.ndarray:
    """HT as in thesis Appendices A/B (kernel on every line, circular convolution).

    The two-sided spectrum of period 2·(n + n_null) lines is laid out as
    [W_0..W_{n−1}, n_null zeros, Nyquist, n_null zeros, conj W_{n−1}..conj W_1], the kernel
    −j/(π k df) is sampled on every line k ≠ 0 up to the Nyquist line, and the product of
    their inverse FFTs is transformed back and scaled by the period times df (Eq. 3.38).
    Without a null buffer the Nyquist line holds Re(W_{n−1})/2 (Appendix B); with one, 0.

    The thesis's range extension is obtained by passing G over the extended range and
    reading the result on the analysis band only.

    Parameters
    ----------
    null_buffer : float
        Zero lines appended, as a fraction of the data lines: 0 none (Fig. 3.1a),
        1 a complete buffer (Fig. 3.1b, Appendix B), 0.5 a half buffer (Fig. 3.3b).

    Other parameters are as in :func:`hilbert_exact`.
    """
    if not null_buffer >= 0:
        raise SignalError(f"null_buffer must be >= 0, got {null_buffer!r}")
    fg, Gg, grid = _full_grid(f, G)
    if grid.shift:
        raise SignalError("method 'kao' needs lines starting at 0 or df (the thesis's grid)")
    df = grid.df
    W = _to_work(fg, Gg, form, work_form)
    n = W.shape[-1]
    n_null = round(null_buffer * n)
    lines = n + n_null  # TN in the thesis: lines 0..TN−1, Nyquist at TN
    period = 2 * lines
    nyquist = np.zeros((*W.shape[:-1], 1), complex)
    if n_null == 0:
        nyquist[..., 0] = W[..., -1].real / 2
    zeros = np.zeros((*W.shape[:-1], n_null), complex)
    spectrum = np.concatenate([W, zeros, nyquist, zeros, np.conj(W[..., :0:-1])], axis=-1)
    k = np.arange(1, lines)
    sgn = -1j / (np.pi * k * df)
    kernel = np.concatenate([[0.0], sgn, [0.0], -sgn[::-1]])
    Hs = sp_fft.fft(sp_fft.ifft(spectrum, axis=-1) * sp_fft.ifft(kernel), axis=-1)
    Hw = Hs[..., :n] * period * df
    return _strip(convert_form(fg, Hw, work_form, form), grid)


# --- quadrature: direct principal value ----------------------------------------------------


def _tail_integral_weights(f: np.ndarray, q: int, terms: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous analogue of :func:`_tail_weights`: (j/π) ∫_{|φ|>F} s^{-P}/(φ − f) dφ.

    With r = f/F, ∫_F^∞ φ^{-P}/(φ − f) dφ = F^{-P} I_P(r), I_P(r) = Σ_{m≥P} r^{m−P}/m, and the
    negative side gives −(−1)^P F^{-P} I_P(−r). At the edge line (r = 1) the logarithmic
    singularity of the tail pairs with that of the last data interval in the principal value;
    both are dropped, i.e. −ln(1 − r) is read as ln(F/df) with distances in lines.
    """
    F = f[-1]
    r = f / F
    bp = np.empty((terms, f.size), complex)
    bm = np.empty((terms, f.size), complex)

    def integral(power: int, x: np.ndarray) -> np.ndarray:
        out = np.empty_like(x)
        small = np.abs(x) < 0.5
        m = np.arange(power, power + 60)
        out[small] = np.sum(x[small, None] ** (m - power) / m, axis=1)
        xb = x[~small]
        head = sum(xb**j / j for j in range(1, power))
        edge = xb >= 1.0
        log_term = np.empty_like(xb)
        log_term[~edge] = -np.log1p(-xb[~edge])
        log_term[edge] = np.log(F / (f[1] - f[0]))
        out[~small] = (log_term - head) / xb**power
        return out

    for p in range(terms):
        power = p + q
        if power == 0:
            # Real mass line: (j/π) Re(a) ∫_F^∞ [1/(φ − f) − 1/(φ + f)] dφ = ... ln((F+f)/(F−f)).
            edge = r >= 1.0
            log_minus = np.empty_like(r)
            log_minus[~edge] = -np.log1p(-r[~edge])
            log_minus[edge] = np.log(F / (f[1] - f[0]))
            bp[p] = bm[p] = (1j / (2 * np.pi)) * (np.log1p(r) + log_minus)
            continue
        coef = (1j / np.pi) * (2j * np.pi) ** (-power) * F ** (-power)
        bp[p] = coef * integral(power, r)
        bm[p] = coef * (-((-1.0) ** power)) * integral(power, -r)
    return bp, bm


def hilbert_quadrature(
    f: np.ndarray,
    G: np.ndarray,
    *,
    form: str = "inertance",
    work_form: str = "mobility",
    tail: bool = True,
    tail_terms: int = 3,
    tail_fraction: float = 0.05,
) -> np.ndarray:
    """HT by direct principal-value integration of the piecewise-linear interpolant.

    On each interval [φ_i, φ_{i+1}] the interpolant is linear, so ∫ W/(φ − f) dφ is
    ΔW + W_lin(f) · ln|(φ_{i+1} − f)/(φ_i − f)| in closed form; at a node the two
    logarithmic singularities cancel in the principal value. O(n²) per spectrum.
    Parameters are as in :func:`hilbert_exact`; the tail is integrated in closed form.
    """
    fg, Gg, grid = _full_grid(f, G)
    W = _to_work(fg, Gg, form, work_form)
    _check_tail(work_form, tail, tail_terms)
    n = W.shape[-1]
    half = grid.shift > 0
    two = _two_sided(W, half)
    nodes = np.arange(-(n - 1) - int(half), n, dtype=float) + grid.shift  # in lines
    first = n - 1 + int(half)  # index of line 0 in the two-sided array
    dW = np.diff(two, axis=-1)
    Hw = np.empty(W.shape, complex)
    for k in range(n):
        d = nodes - (k + grid.shift)  # node positions relative to the target line
        with np.errstate(divide="ignore"):
            logs = np.log(np.abs(d))
        logs[first + k] = 0.0  # the singular node: its two log terms cancel in the PV
        dlog = np.diff(logs)  # ln|d_{i+1}| − ln|d_i|
        # Linear interpolant of interval i evaluated at the target: W_i + ΔW_i · (k − x_i).
        lin = two[..., :-1] + dW * (-d[:-1])
        Hw[..., k] = np.sum(dW + lin * dlog, axis=-1)
    Hw *= 1j / np.pi
    if tail:
        q = WORK_FORMS[work_form]
        coef = _fit_tail(fg, convert_form(fg, Gg, form, "inertance"), tail_terms, tail_fraction)
        bp, bm = _tail_integral_weights(fg, q, tail_terms)
        Hw = Hw + _tail_correction(coef, bp, bm, np.ones(tail_terms), q)
    return _strip(convert_form(fg, Hw, work_form, form), grid)


def hilbert_frf(
    f: np.ndarray,
    G: np.ndarray,
    *,
    form: str = "inertance",
    method: str = "exact",
    **options,
) -> np.ndarray:
    """Hilbert transform of an FRF on its own lines (the HTF).

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
        Uniform lines [Hz] starting at f = 0 or at f = df.
    G : ndarray, shape (..., n_freq), complex
        FRF, batched over leading axes.
    form : str
        Form of ``G``: ``"inertance"`` (default), ``"mobility"`` or ``"receptance"``.
    method : {"exact", "kao", "quadrature"}
        See the module docstring.
    **options
        Method options: ``work_form``, and ``tail``, ``tail_terms``, ``tail_fraction``
        (exact, quadrature) or ``null_buffer`` (kao).

    Returns
    -------
    ndarray, shape (..., n_freq), complex
        H in the same form; H = G for a causal linear system. Check with Re(H/G) ≈ +1.
    """
    impl = {"exact": hilbert_exact, "kao": hilbert_kao, "quadrature": hilbert_quadrature}
    try:
        fn = impl[method]
    except KeyError:
        raise SignalError(f"unknown Hilbert method {method!r}; expected one of {METHODS}") from None
    try:
        return fn(f, G, form=form, **options)
    except TypeError as exc:
        raise SignalError(f"bad option for method {method!r}: {exc}") from None


def fill_low_frequency(
    f: np.ndarray,
    G: np.ndarray,
    coherence: np.ndarray,
    *,
    min_coherence: float = 0.5,
    n_fit: int = 4,
    max_fraction: float = 0.1,
) -> tuple[np.ndarray, np.ndarray]:
    """Replace the unexcited lowest lines of a measured FRF by its low-frequency asymptote.

    A sweep that starts at 0 Hz barely excites the first few lines, and dividing an
    inertance by j2πf to get mobility magnifies their errors until the Hilbert transform,
    whose kernel reaches across the band, is spoiled everywhere. The leading lines (above
    f = 0) whose coherence is below ``min_coherence`` are replaced by G ≈ c·(j2πf)^k fitted
    on the next ``n_fit`` lines, the power k ∈ {0, 1, 2} taken from the slope of log|G|
    there: 2 for a grounded structure's inertance, 1 for acceleration over a velocity
    command or a free structure's mobility, 0 for a free structure's inertance.

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
    G : ndarray, shape (..., n_freq), complex
    coherence : ndarray, shape (..., n_freq)
    min_coherence : float
        Threshold; 0 disables the fill.
    n_fit : int
    max_fraction : float
        At most this fraction of the lines is filled; a channel that is poor beyond it is
        poor throughout, which its coherence warning reports.

    Returns
    -------
    G_filled : ndarray, shape (..., n_freq)
    n_filled : ndarray of int, shape (...)
        Lines replaced per FRF (not counting f = 0).
    """
    G = np.array(G, dtype=complex)
    coherence = np.broadcast_to(coherence, G.shape)
    if min_coherence <= 0:
        return G, np.zeros(G.shape[:-1], int)
    n = G.shape[-1]
    start = 1 if f[0] == 0 else 0
    good = coherence[..., start:] >= min_coherence
    # First good line after the leading bad run (n if there is none).
    first = np.where(good.any(axis=-1), np.argmax(good, axis=-1), n - start) + start
    first = np.minimum(first, max(start, int(max_fraction * n)))
    first = np.minimum(first, n - n_fit)
    idx = first[..., None] + np.arange(n_fit)
    fit_f = f[idx]
    g = np.take_along_axis(G, idx, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        lf = np.log(fit_f)
        lg = np.log(np.abs(g))
        lfc = lf - lf.mean(axis=-1, keepdims=True)
        slope = np.sum(lfc * (lg - lg.mean(axis=-1, keepdims=True)), axis=-1) / np.sum(
            lfc**2, axis=-1)
    power = np.clip(np.round(np.where(np.isfinite(slope), slope, 2.0)), 0, 2)
    basis_fit = (2j * np.pi * fit_f) ** power[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.sum(np.conj(basis_fit) * g, axis=-1) / np.sum(np.abs(basis_fit) ** 2, axis=-1)
    c = np.where(np.isfinite(c), c, 0.0)
    lines = np.arange(n)
    fill = (lines >= start) & (lines < first[..., None])
    basis = (2j * np.pi * f) ** power[..., None]
    G = np.where(fill, c[..., None] * basis, G)
    return G, first - start
