"""Frequency response function estimation (H1, H2) with coherence, batched.

The estimator averages block spectra exactly like ``scipy.signal.csd``/``welch``/``coherence``
(tested equal), but transforms the excitation once per record and every response channel in
one call, which is what makes fleet-sized batches fast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jointscope.errors import SignalError
from jointscope.signal._spectra import block_layout, cross_spectra, overlap_samples

#: FRF forms by the response quantity: displacement, velocity or acceleration out.
FRF_FORMS: tuple[str, ...] = ("receptance", "mobility", "inertance")
_ORDER = {"receptance": 0, "mobility": 1, "inertance": 2}


def _check_form(form: str) -> int:
    try:
        return _ORDER[form]
    except KeyError:
        raise SignalError(f"unknown FRF form {form!r}; expected one of {FRF_FORMS}") from None


def convert_form(f: np.ndarray, values: np.ndarray, source: str, target: str) -> np.ndarray:
    """Convert an FRF between receptance, mobility and inertance.

    Each step up (receptance → mobility → inertance) multiplies by j2πf; each step down
    divides. The f = 0 line of a division is set to 0 (the quotient is undefined there).

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
        Frequency lines [Hz].
    values : ndarray, shape (..., n_freq), complex
        FRF in form ``source``.
    source, target : str
        One of :data:`FRF_FORMS`.
    """
    steps = _check_form(target) - _check_form(source)
    values = np.asarray(values, dtype=complex)
    if steps == 0:
        return values.copy()
    s = 2j * np.pi * np.asarray(f, dtype=float)
    if steps > 0:
        return values * s**steps
    with np.errstate(divide="ignore", invalid="ignore"):
        out = values / s ** (-steps)
    out[..., s == 0] = 0.0
    return out


@dataclass(frozen=True, eq=False)
class FRF:
    """A frequency response function on uniform lines, with its coherence.

    Attributes
    ----------
    f : ndarray, shape (n_freq,)
        Frequency lines [Hz].
    values : ndarray, shape (..., n_freq), complex128
        The FRF, e.g. inertance [(m/s^2)/V] for an accelerometer over a velocity command.
    coherence : ndarray, shape (..., n_freq) or None
        Ordinary coherence γ² in [0, 1]; None for FRFs read from files without it.
    form : str
        ``"receptance"``, ``"mobility"`` or ``"inertance"``.
    estimator : str
        ``"H1"``, ``"H2"`` or ``"external"``.
    n_blocks : int
        Blocks averaged (0 if unknown).
    """

    f: np.ndarray
    values: np.ndarray
    coherence: np.ndarray | None = None
    form: str = "inertance"
    estimator: str = "H1"
    n_blocks: int = 0

    def __post_init__(self) -> None:
        _check_form(self.form)
        if self.values.shape[-1] != self.f.shape[-1]:
            raise SignalError(
                f"FRF has {self.values.shape[-1]} values on the last axis but "
                f"{self.f.shape[-1]} frequency lines"
            )

    @property
    def df(self) -> float:
        """Line spacing [Hz]."""
        return float(self.f[1] - self.f[0])

    def to(self, form: str) -> FRF:
        """The same FRF in another form (coherence is unchanged)."""
        return FRF(
            f=self.f,
            values=convert_form(self.f, self.values, self.form, form),
            coherence=self.coherence,
            form=form,
            estimator=self.estimator,
            n_blocks=self.n_blocks,
        )

    def __getitem__(self, index) -> FRF:
        """Select along the leading (batch) axes, e.g. ``frf[2]`` for the third channel."""
        values = self.values[index]
        if values.ndim == 0 or values.shape[-1] != self.f.size:
            raise SignalError("FRF indexing selects along leading axes only")
        coherence = None if self.coherence is None else self.coherence[index]
        return FRF(self.f, values, coherence, self.form, self.estimator, self.n_blocks)


def estimate_frf(
    x: np.ndarray,
    y: np.ndarray,
    fs: float,
    *,
    nperseg: int = 512,
    overlap: float = 0.2,
    n_blocks: int | None = None,
    discard: int = 0,
    window: str | np.ndarray = "hann",
    estimator: str = "H1",
    detrend: str = "constant",
    form: str = "inertance",
    odd_harmonics: bool = False,
) -> FRF:
    """Estimate FRFs from an excitation and responses by block-averaged spectra.

    H1 = Pxy / Pxx (unbiased by output noise), H2 = Pyy / Pyx (unbiased by input noise);
    coherence γ² = |Pxy|² / (Pxx Pyy).

    Parameters
    ----------
    x : ndarray, shape (..., n_samples)
        Excitation, e.g. the velocity command [V].
    y : ndarray, shape (..., n_samples)
        Responses, e.g. accelerations [m/s^2]; leading axes broadcast against ``x`` (a single
        ``x`` with ``y`` of shape (n_channels, n_samples) gives every channel's FRF).
    fs : float
        Sample rate [Hz].
    nperseg : int
        Samples per block; line spacing is ``fs / nperseg``.
    overlap : float
        Fraction of a block shared with the next, truncated to whole samples.
    n_blocks : int, optional
        Blocks to average; by default as many as fit.
    discard : int
        Samples skipped at the start.
    window : str or ndarray
        scipy window name or samples.
    estimator : {"H1", "H2"}
    detrend : {"constant", "linear", "none"}
        Per-block detrending, as in scipy.
    form : str
        Form of the result, given by the response quantity (default inertance).
    odd_harmonics : bool
        The excitation is periodic with period 2·nperseg and holds odd harmonics only
        (x(t + T/2) = −x(t), e.g. an odd multisine). Blocks are then half periods, averaged
        leakage-free at the odd harmonics f = (k + ½)·fs/nperseg; use ``window="boxcar"``
        and ``overlap=0``. Lines then start at df/2, which :func:`hilbert_frf` accepts.

    Returns
    -------
    FRF
        ``values`` of shape broadcast(x, y).shape[:-1] + (nperseg // 2 + 1,)
        (nperseg // 2 lines with ``odd_harmonics``).

    Raises
    ------
    SignalError
        Bad shapes, non-finite samples in the analysed blocks, or a record too short for
        the block plan.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if fs <= 0 or not np.isfinite(fs):
        raise SignalError(f"sample rate must be positive and finite, got {fs!r}")
    if x.shape[-1] != y.shape[-1]:
        raise SignalError(
            f"excitation has {x.shape[-1]} samples but responses have {y.shape[-1]}"
        )
    if estimator not in ("H1", "H2"):
        raise SignalError(f"estimator must be 'H1' or 'H2', got {estimator!r}")
    _check_form(form)
    layout = block_layout(x.shape[-1], nperseg, overlap_samples(nperseg, overlap), n_blocks,
                          discard)
    with np.errstate(invalid="ignore", over="ignore"):  # NaN input is reported just below
        spec = cross_spectra(x, y, fs, layout, window=window, detrend=detrend,
                             odd_harmonics=odd_harmonics)
    # NaN/Inf in any analysed sample reaches the auto spectra (cheaper than scanning y).
    if not (np.all(np.isfinite(spec.pxx)) and np.all(np.isfinite(spec.pyy))):
        raise SignalError("excitation or responses contain NaN or Inf samples")
    with np.errstate(divide="ignore", invalid="ignore"):
        values = spec.pxy / spec.pxx if estimator == "H1" else spec.pyy / np.conj(spec.pxy)
        coherence = np.abs(spec.pxy) ** 2 / (spec.pxx * spec.pyy)
    # Lines the excitation never reached (or a dead channel) have no FRF: 0 and γ² = 0.
    values[~np.isfinite(values)] = 0.0
    coherence[~np.isfinite(coherence)] = 0.0
    np.clip(coherence, 0.0, 1.0, out=coherence)
    return FRF(spec.f, values, coherence, form=form, estimator=estimator,
               n_blocks=layout.n_blocks)
