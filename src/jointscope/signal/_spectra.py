"""Block-averaged auto and cross spectra, batched over leading axes.

One private helper serves the FRF estimator and the sweep check, as scipy.signal's
``_spectral_helper`` serves ``csd``, ``welch`` and ``coherence``. The result equals
``scipy.signal.csd``/``welch`` with the same segments (tested), but the excitation is
transformed once per record instead of once per response channel.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import fft as sp_fft
from scipy import signal as sp_signal

from jointscope.errors import SignalError


@dataclass(frozen=True)
class BlockLayout:
    """Where the averaging blocks sit in a record.

    Attributes
    ----------
    nperseg : int
        Samples per block.
    noverlap : int
        Samples shared by consecutive blocks.
    starts : ndarray of int, shape (n_blocks,)
        First sample of every block.
    """

    nperseg: int
    noverlap: int
    starts: np.ndarray

    @property
    def n_blocks(self) -> int:
        return int(self.starts.size)

    @property
    def samples_needed(self) -> int:
        """Samples from the first block's start to the last block's end."""
        return int(self.starts[-1] - self.starts[0] + self.nperseg)


def overlap_samples(nperseg: int, overlap: float) -> int:
    """Overlap as a whole number of samples, truncated like MATLAB's ``fix`` (thesis App. B)."""
    if not 0.0 <= overlap < 1.0:
        raise SignalError(f"overlap must be a fraction in [0, 1), got {overlap!r}")
    return int(np.floor(nperseg * overlap))


def samples_needed(nperseg: int, noverlap: int, n_blocks: int, discard: int = 0) -> int:
    """Record length a block plan needs: discard + nperseg + (n_blocks − 1)(nperseg − noverlap)."""
    return int(discard + nperseg + (n_blocks - 1) * (nperseg - noverlap))


def block_layout(
    n_samples: int,
    nperseg: int,
    noverlap: int,
    n_blocks: int | None = None,
    discard: int = 0,
) -> BlockLayout:
    """Place averaging blocks in a record of ``n_samples`` samples.

    Parameters
    ----------
    n_samples : int
        Record length.
    nperseg, noverlap : int
        Block length and overlap in samples.
    n_blocks : int, optional
        Number of blocks; by default as many as fit after ``discard``.
    discard : int
        Samples skipped at the start (transient of the excitation).

    Raises
    ------
    SignalError
        If the record is too short for the plan.
    """
    if nperseg < 2:
        raise SignalError(f"nperseg must be at least 2, got {nperseg}")
    if not 0 <= noverlap < nperseg:
        raise SignalError(f"noverlap must be in [0, nperseg), got {noverlap}")
    if discard < 0:
        raise SignalError(f"discard must be >= 0, got {discard}")
    step = nperseg - noverlap
    available = n_samples - discard
    fit = 0 if available < nperseg else 1 + (available - nperseg) // step
    if n_blocks is None:
        n_blocks = fit
        if n_blocks < 1:
            raise SignalError(
                f"record of {n_samples} samples is too short for one block of {nperseg} "
                f"samples after discarding {discard}; use a shorter block (nperseg)"
            )
    elif n_blocks < 1:
        raise SignalError(f"n_blocks must be at least 1, got {n_blocks}")
    elif n_blocks > fit:
        need = samples_needed(nperseg, noverlap, n_blocks, discard)
        raise SignalError(
            f"record of {n_samples} samples is too short for {n_blocks} blocks of {nperseg} "
            f"samples with {noverlap} overlap after discarding {discard} (needs {need}); "
            "use fewer blocks or shorter ones"
        )
    starts = discard + step * np.arange(n_blocks)
    return BlockLayout(nperseg=nperseg, noverlap=noverlap, starts=starts)


def _frames(x: np.ndarray, layout: BlockLayout) -> np.ndarray:
    """Strided view of the blocks of ``x`` (no copy): shape (..., n_blocks, nperseg)."""
    windows = np.lib.stride_tricks.sliding_window_view(x, layout.nperseg, axis=-1)
    step = layout.nperseg - layout.noverlap
    first = int(layout.starts[0])
    return windows[..., first : first + step * (layout.n_blocks - 1) + 1 : step, :]


def _block_spectra(
    x: np.ndarray, layout: BlockLayout, window: np.ndarray, detrend: str
) -> np.ndarray:
    frames = _frames(x, layout)
    if detrend == "linear":
        frames = sp_signal.detrend(frames, axis=-1, type="linear")
    elif detrend not in ("constant", "none"):
        raise SignalError(f"detrend must be 'constant', 'linear' or 'none', got {detrend!r}")
    spectra = sp_fft.rfft(frames * window, axis=-1)
    if detrend == "constant":
        # By linearity, removing each block's mean first equals subtracting mean · rfft(w);
        # rfft(w) is sparse for the usual windows (3 lines for a periodic Hann), so only the
        # lines where it is not negligible are touched.
        W = sp_fft.rfft(window)
        lines = np.flatnonzero(np.abs(W) > 1e-13 * np.abs(W).max())
        mean = frames.mean(axis=-1, keepdims=True)
        spectra[..., lines] -= mean * W[lines]
    return spectra


@lru_cache(maxsize=32)
def _named_window(name: str, nperseg: int) -> np.ndarray:
    try:
        w = sp_signal.get_window(name, nperseg)
    except ValueError as exc:
        raise SignalError(f"unknown window {name!r}: {exc}") from None
    w.setflags(write=False)
    return w


def get_window(window: str | np.ndarray, nperseg: int) -> np.ndarray:
    """Window samples from a scipy window name or an explicit array of length ``nperseg``."""
    if isinstance(window, str):
        return _named_window(window, nperseg)
    w = np.asarray(window, dtype=float)
    if w.shape != (nperseg,):
        raise SignalError(f"window array must have shape ({nperseg},), got {w.shape}")
    return w


def _power(X: np.ndarray) -> np.ndarray:
    """Σ over blocks of |X|², shape (..., n_freq)."""
    # On the interleaved (re, im) float view: one contiguous pass instead of two strided.
    v = np.ascontiguousarray(X).view(np.float64)
    s = np.einsum("...bk,...bk->...k", v, v)
    return s[..., 0::2] + s[..., 1::2]


@dataclass(frozen=True)
class Spectra:
    """Averaged one-sided spectral densities.

    Attributes
    ----------
    f : ndarray, shape (n_freq,)
        Frequency lines [Hz], ``k * fs / nperseg``.
    pxx : ndarray, shape (..., n_freq)
        Excitation auto spectral density [unit_x^2/Hz].
    pyy : ndarray or None, shape (..., n_freq)
        Response auto spectral density [unit_y^2/Hz].
    pxy : ndarray or None, shape (..., n_freq), complex
        Cross spectral density conj(X)·Y [unit_x·unit_y/Hz], scipy's convention.
    """

    f: np.ndarray
    pxx: np.ndarray
    pyy: np.ndarray | None
    pxy: np.ndarray | None


def _odd_harmonic_spectra(x: np.ndarray, layout: BlockLayout) -> np.ndarray:
    """Block spectra at the odd harmonics of an antiperiodic signal, shape (..., b, N/2).

    For x(t + N) = −x(t) (period 2N, odd harmonics only) the harmonic (2k + 1) of the period
    is Σ_n x[n] e^{−jπ(2k+1)n/N} over a half period: the DFT of the block modulated by
    e^{−jπn/N}. Alternate half periods are negated so that every block estimates the same
    spectrum; with a rectangular window the result has no leakage.
    """
    n = layout.nperseg
    frames = _frames(x, layout)
    sign = np.where(np.arange(layout.n_blocks) % 2 == 0, 1.0, -1.0)[:, None]
    mod = np.exp(-1j * np.pi * np.arange(n) / n)
    return sp_fft.fft(frames * (sign * mod), axis=-1)[..., : n // 2]


def cross_spectra(
    x: np.ndarray,
    y: np.ndarray | None,
    fs: float,
    layout: BlockLayout,
    window: str | np.ndarray = "hann",
    detrend: str = "constant",
    odd_harmonics: bool = False,
) -> Spectra:
    """Block-averaged Pxx, Pyy and Pxy with density scaling (as ``scipy.signal.csd``).

    Parameters
    ----------
    x : ndarray, shape (..., n_samples)
        Excitation.
    y : ndarray, shape (..., n_samples), optional
        Responses; leading axes broadcast against those of ``x`` by numpy's rules. ``x`` of
        shape (n_samples,) with ``y`` of shape (n_channels, n_samples) is transformed once;
        for a batch of records pass ``x`` as (n_records, 1, n_samples).
    fs : float
        Sample rate [Hz].
    layout : BlockLayout
        Block placement from :func:`block_layout`.
    odd_harmonics : bool
        The signals are antiperiodic with half period ``nperseg`` (see
        :func:`_odd_harmonic_spectra`); lines are (k + ½)·fs/nperseg, window rectangular,
        blocks must not overlap.
    """
    if odd_harmonics:
        if layout.noverlap:
            raise SignalError("odd-harmonic blocks are half periods and must not overlap")
        if not (isinstance(window, str) and window in ("boxcar", "rect", "rectangular")):
            raise SignalError("odd-harmonic blocks use a rectangular window (window='boxcar')")

        def transform(z):
            return _odd_harmonic_spectra(z, layout)

        n = layout.nperseg
        f = (np.arange(n // 2) + 0.5) * fs / n
        fold = np.full(f.size, 2.0 / (fs * n))
    else:
        w = get_window(window, layout.nperseg)

        def transform(z):
            return _block_spectra(z, layout, w, detrend)

        f = sp_fft.rfftfreq(layout.nperseg, d=1.0 / fs)
        # One-sided density: double every line except DC and (for even nperseg) Nyquist.
        fold = np.full(f.size, 2.0)
        fold[0] = 1.0
        if layout.nperseg % 2 == 0:
            fold[-1] = 1.0
        fold /= fs * np.sum(w * w)
    X = transform(x)
    n_blocks = X.shape[-2]
    pxx = _power(X) * (fold / n_blocks)
    if y is None:
        return Spectra(f=f, pxx=pxx, pyy=None, pxy=None)
    Y = transform(y)
    pyy = _power(Y) * (fold / n_blocks)
    # Σ_blocks conj(X)·Y without materialising the (..., n_blocks, n_freq) product.
    pxy = np.einsum("...bk,...bk->...k", np.conj(X), Y) * (fold / n_blocks)
    return Spectra(f=f, pxx=pxx, pyy=pyy, pxy=pxy)
