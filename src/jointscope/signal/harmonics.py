"""The harmonics of a swept-sine test: each response demodulated at k × the sweep's phase.

An FRF keeps the part of a response at the excitation's frequency; a nonlinear joint also
puts energy at its multiples. A programmed sweep's phase φ(t) is known (Eq. 4.1,
:func:`jointscope.signal.excitation.sweep_phase`), so multiplying a response by e^{−ikφ}
and averaging over the stretch of the test where the sweep's instantaneous frequency lies
in a narrow band (a matched filter: every other component turns within the stretch and
averages out) gives the complex amplitude of its k-th harmonic at that band's fundamental.

The phases are referred to the recorded command, not to the plan's clock: with the
command's own demodulated phasor U = |U|·r per band, the result is Y_k / r^k, so a constant
delay of the recording against the plan drops out, and for a command ``A sin φ`` and the
response ``sign(command)`` the third harmonic comes out as −1/3 of the first (the square
wave's Fourier series; ``tests/signal/test_harmonics.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jointscope.errors import SignalError
from jointscope.signal.excitation import sweep_phase

#: The orders jointscope demodulates and stores (the analysis's ``harmonics``' last axis;
#: the model-free kind rule reads the 2nd and 3rd, :mod:`jointscope.monitor.kind`).
ORDERS = (1, 2, 3)
#: The width of a band of the fundamental [Hz]: narrow enough that an FRF hardly changes
#: over it, wide enough that the thesis's sweep (0 → 60 → 0 Hz in 30 s) spends 0.5 s, 10 to
#: 30 periods, in it on each pass.
BAND_WIDTH = 2.0
#: A band needs this many samples (else NaN).
MIN_SAMPLES = 20
#: ... and each pass of the sweep through it this many periods of its fundamental: below,
#: the other harmonics leak into the one demodulated (with the Hann taper, 4 % at two
#: periods, under 0.5 % from three; tests/signal/test_harmonics.py).
MIN_PERIODS = 3.0
#: The command's demodulated amplitude against its own RMS·√2 in a band below which the
#: recording's excitation is not the plan's sweep (another sweep, a delay of more than a
#: fraction of a period): the harmonics are then not computed.
MIN_COMMAND_MATCH = 0.9


@dataclass(frozen=True, eq=False)
class SweepHarmonics:
    """A test's harmonics per band of the sweep's fundamental.

    Attributes
    ----------
    f : ndarray, shape (n_bands,)
        The bands' centre frequencies [Hz] (of the fundamental).
    orders : tuple of int
        The harmonic orders k, the order of ``values``' last axis (1 first).
    values : ndarray, shape (..., n_bands, n_orders), complex
        Y_k / r^k: each response's k-th harmonic, its phase referred to k × the command's
        (response units; NaN where k × the band's upper edge is above the sweep's top
        frequency or the band has too few samples).
    command : ndarray, shape (n_bands,)
        |U|: the command's amplitude in each band (so ``values[..., 0] / command`` is the
        FRF at the band's centre).
    """

    f: np.ndarray
    orders: tuple[int, ...]
    values: np.ndarray
    command: np.ndarray

    def order(self, k: int) -> np.ndarray:
        """``values`` of order ``k``, shape (..., n_bands)."""
        return self.values[..., self.orders.index(k)]

    @property
    def frf(self) -> np.ndarray:
        """The first harmonic against the command: the FRF at the band centres."""
        with np.errstate(invalid="ignore"):
            return self.order(1) / self.command


def sweep_harmonics(x: np.ndarray, y: np.ndarray, sample_rate: float, *, duration: float,
                    f_low: float, f_high: float, mode: str = "up-down",
                    orders: tuple[int, ...] = ORDERS, band_width: float = BAND_WIDTH,
                    f_max: float | None = None) -> SweepHarmonics:
    """Demodulate responses of a sine-sweep test at multiples of the sweep's phase.

    Parameters
    ----------
    x : ndarray, shape (n_samples,)
        The recorded command (the sweep).
    y : ndarray, shape (..., n_samples)
        Responses.
    sample_rate : float
        [Hz].
    duration, f_low, f_high, mode
        The sweep as programmed (:class:`jointscope.plan.SweepSettings`).
    orders : tuple of int
        Harmonic orders; must start with 1.
    band_width : float
        [Hz] of the fundamental per band.
    f_max : float, optional
        The highest frequency the bands (and the harmonics in them) may reach [Hz], e.g.
        the Nyquist frequency of a recording below the plan's ``f_high``; default
        ``f_high``. The sweep's phase always follows the plan's ``f_high``.

    Returns
    -------
    SweepHarmonics

    Raises
    ------
    SignalError
        If the command is not the sweep described (its demodulated amplitude is below
        :data:`MIN_COMMAND_MATCH` of its RMS·√2 in a band), or the sweep is too short for
        one band.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if not orders or orders[0] != 1:
        raise SignalError("harmonic orders must start with 1")
    if not band_width > 0:
        raise SignalError(f"the harmonic band width must be positive, got {band_width}")
    if x.ndim != 1 or y.shape[-1] != x.size:
        raise SignalError("the command must be one record as long as the responses")
    t = np.arange(x.size) / sample_rate
    phase = sweep_phase(t, duration, f_low, f_high, mode)
    f_inst = np.gradient(phase, t) / (2.0 * np.pi) if x.size > 1 else np.zeros(1)
    top = f_high if f_max is None else min(f_high, f_max)
    edges = np.arange(max(f_low, 0.25 * band_width), top + band_width, band_width)
    edges = edges[edges <= top + 1e-9]
    if edges.size < 2:
        raise SignalError(f"the sweep's band {f_low:g}–{top:g} Hz is narrower than one "
                          f"harmonic band of {band_width:g} Hz")
    band = np.searchsorted(edges, f_inst, side="right") - 1
    n_bands = edges.size - 1
    values = np.full((*y.shape[:-1], n_bands, len(orders)), np.nan + 0j)
    command = np.full(n_bands, np.nan)
    x0 = x - x.mean()
    y0 = y - y.mean(axis=-1, keepdims=True)
    for b in range(n_bands):
        m = band == b
        if np.count_nonzero(m) < MIN_SAMPLES:
            continue
        # A run of a few samples is no pass: the "up" sweep's jump back from f_high to
        # f_low puts one sample (its finite-difference frequency) in a middle band.
        runs = [r for r in _runs(m) if r.size >= MIN_SAMPLES]
        if not runs:
            continue
        m = np.zeros_like(m)
        m[np.concatenate(runs)] = True
        centre = 0.5 * (edges[b] + edges[b + 1])
        if min(len(r) for r in runs) * centre / sample_rate < MIN_PERIODS:
            continue
        w = _tapers(m, runs)[m]
        u = np.sum(w * x0[m] * np.exp(-1j * phase[m]))
        rms = float(np.sqrt(np.sum(w * x0[m] ** 2)))
        if not (rms > 0.0 and abs(u) >= MIN_COMMAND_MATCH * rms / np.sqrt(2.0)):
            match = abs(u) * np.sqrt(2) / rms if rms else 0.0
            raise SignalError(
                f"the command does not follow the plan's sweep around {centre:.3g} Hz "
                f"(matched {match:.2f} of its amplitude): its harmonics need the recording "
                "to start with the sweep")
        r = u / abs(u)
        command[b] = abs(u)
        for i, k in enumerate(orders):
            if k * edges[b + 1] > top + 1e-9:
                continue
            values[..., b, i] = np.sum(w * y0[..., m] * np.exp(-1j * k * phase[m]),
                                       axis=-1) / r**k
    return SweepHarmonics(0.5 * (edges[1:] + edges[:-1]), tuple(orders), values, command)


def _runs(mask: np.ndarray) -> list[np.ndarray]:
    """The indices of each contiguous run of ``mask`` (each pass of the sweep through a
    band)."""
    idx = np.flatnonzero(mask)
    return np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)


def _tapers(mask: np.ndarray, runs: list[np.ndarray]) -> np.ndarray:
    """Weights summing to 1 over ``mask``: a Hann taper over each of its ``runs``, in
    proportion to the run's length.

    Why a taper: a pass holds only a few periods of the lowest bands' fundamental, and a
    plain mean over a non-integer number of periods leaks the other harmonics into the one
    demodulated (8 % at two periods); the Hann taper's sidelobes fall off fast enough that
    three periods leave under 0.5 % (4 % at two: :data:`MIN_PERIODS`)."""
    w = np.zeros(mask.size)
    for run in runs:
        w[run] = np.hanning(run.size + 2)[1:-1]
    return w / w.sum()
