"""The pipeline: Recording → FRF → HTF → indicators, per response channel.

Glue only; the numbers come from :mod:`jointscope.signal`. :func:`analyze_arrays` is the
batched core (a fleet's records in one call); :func:`analyze` wraps it for one Recording.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jointscope.errors import RecordingError, SignalError
from jointscope.plan import TestPlan
from jointscope.recording import Recording
from jointscope.signal import compute_indicators, estimate_frf, hilbert_frf, sweep_check
from jointscope.signal.frf import FRF
from jointscope.signal.hilbert import fill_low_frequency
from jointscope.signal.indicators import band_mask

log = logging.getLogger("jointscope")


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Batched analysis of records sharing one plan and FRF form.

    Attributes
    ----------
    frf : FRF
        ``values`` and ``coherence`` of shape (..., n_freq), on the lines up to the sweep's
        top frequency (the excited band).
    htf : ndarray, shape (..., n_freq), complex
        Hilbert transform of the FRF, same form.
    indicators : dict of str to ndarray, each of shape (...)
    bands : dict of str to (float, float)
        The bands with their resolved edges [Hz].
    n_filled : ndarray of int, shape (...)
        Low lines replaced by the stiffness line before the transform.
    """

    frf: FRF
    htf: np.ndarray
    indicators: dict[str, np.ndarray]
    bands: dict[str, tuple[float, float]]
    n_filled: np.ndarray


#: Working-set budget of one chunk's block spectra [bytes]: small enough to stay in cache,
#: which makes a fleet-sized batch about 1.6× faster than one huge array (benchmarks/).
CHUNK_BYTES = 4 * 2**20


def analyze_arrays(
    x: np.ndarray,
    y: np.ndarray,
    sample_rate: float,
    plan: TestPlan | None = None,
    *,
    form: str = "inertance",
    chunk_bytes: int = CHUNK_BYTES,
) -> BatchResult:
    """FRF, HTF and indicators of responses ``y`` to excitation ``x``.

    Parameters
    ----------
    x : ndarray, shape (..., n_samples)
        Excitation; leading axes broadcast against ``y`` (numpy rules), e.g. (n_records, 1,
        n_samples) with ``y`` of shape (n_records, n_channels, n_samples).
    y : ndarray, shape (..., n_samples)
        Responses.
    sample_rate : float
        [Hz].
    plan : TestPlan
        Block plan, Hilbert method and bands (default: the thesis's).
    form : str
        FRF form of every response (inertance for accelerometers).
    chunk_bytes : int
        Records are processed in chunks along the first axis whose block spectra fit this
        budget; the result is the same as in one piece.
    """
    plan = plan or TestPlan()
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    lead = np.broadcast_shapes(x.shape[:-1], y.shape[:-1])
    if lead:
        per_item = 16 * (plan.frf.nperseg // 2 + 1) * max(1, int(np.prod(lead[1:])))
        per_item *= plan.frf.n_blocks or max(1, y.shape[-1] // plan.frf.nperseg)
        chunk = max(1, chunk_bytes // per_item)
        if chunk < lead[0]:
            parts = []
            for i in range(0, lead[0], chunk):
                xi = x[i : i + chunk] if x.ndim == len(lead) + 1 and x.shape[0] > 1 else x
                yi = y[i : i + chunk] if y.ndim == len(lead) + 1 and y.shape[0] > 1 else y
                parts.append(_analyze_chunk(xi, yi, sample_rate, plan, form))
            return _concatenate(parts)
    return _analyze_chunk(x, y, sample_rate, plan, form)


def _concatenate(parts: list[BatchResult]) -> BatchResult:
    first = parts[0]
    frf = FRF(first.frf.f, np.concatenate([p.frf.values for p in parts]),
              np.concatenate([p.frf.coherence for p in parts]), first.frf.form,
              first.frf.estimator, first.frf.n_blocks)
    return BatchResult(
        frf=frf,
        htf=np.concatenate([p.htf for p in parts]),
        indicators={k: np.concatenate([p.indicators[k] for p in parts])
                    for k in first.indicators},
        bands=first.bands,
        n_filled=np.concatenate([p.n_filled for p in parts]),
    )


def _analyze_chunk(x, y, sample_rate, plan, form) -> BatchResult:
    fr = plan.frf
    frf = estimate_frf(x, y, sample_rate, nperseg=fr.nperseg, overlap=fr.overlap,
                       n_blocks=fr.n_blocks, discard=fr.discard, window=fr.window,
                       estimator=fr.estimator, form=form, odd_harmonics=fr.odd_harmonics)
    # Lines above the sweep's top frequency were never excited: their FRF is noise, which the
    # Hilbert transform would spread over the whole band. Analyse the excited lines only.
    keep = frf.f <= plan.excitation.f_high + 0.5 * (frf.f[1] - frf.f[0])
    if not np.all(keep):
        frf = FRF(frf.f[keep], frf.values[..., keep], frf.coherence[..., keep], frf.form,
                  frf.estimator, frf.n_blocks)
    nyquist = sample_rate / 2
    return hilbert_check(frf, plan, nyquist=nyquist, drop_last=frf.f[-1] == nyquist)


def hilbert_check(frf: FRF, plan: TestPlan | None = None, *, nyquist: float | None = None,
                  drop_last: bool = False) -> BatchResult:
    """HTF and indicators of FRFs, measured here or by other software (e.g. read from UFF).

    Unexcited low lines are filled first when the FRF has a coherence; ``drop_last`` leaves
    the last line out of the indicators (the Nyquist line of an even block has no phase).
    Band tops open to "nyquist" end at ``nyquist`` (default: the last line).
    """
    plan = plan or TestPlan()
    form = frf.form
    # The indicators compare H with the conditioned G: the filled lines carry no data.
    if frf.coherence is not None:
        G, n_filled = fill_low_frequency(frf.f, frf.values, frf.coherence,
                                         min_coherence=plan.hilbert.low_fill_coherence)
    else:
        G, n_filled = np.asarray(frf.values), np.zeros(np.shape(frf.values)[:-1], int)
    htf = hilbert_frf(frf.f, G, form=form, method=plan.hilbert.method,
                      **plan.hilbert.options())
    bands = plan.resolved_bands(float(frf.f[-1]) if nyquist is None else nyquist)
    for name, (lo, hi) in bands.items():
        if not np.any((frf.f >= lo) & (frf.f <= hi) & (frf.f > 0)):
            raise SignalError(
                f"plan band {name!r} ({lo:g}–{hi:g} Hz) holds no frequency line at "
                f"df = {frf.f[1]:.4g} Hz; set the plan's bands for this sample rate"
            )
    # Filled lines hold no measurement, and the Nyquist line of an even block is real by
    # construction (no phase): neither enters the indicators.
    lines = np.arange(frf.f.size)
    valid = lines >= n_filled[..., None] + (frf.f[0] == 0)
    if drop_last:
        valid = valid & (lines < frf.f.size - 1)
    indicators = compute_indicators(frf.f, G, htf, bands, form=form,
                                    work_form=plan.hilbert.work_form, valid=valid)
    indicators = {k: np.asarray(v) for k, v in indicators.items()}
    return BatchResult(frf=frf, htf=htf, indicators=indicators, bands=bands, n_filled=n_filled)


@dataclass(frozen=True, eq=False)
class ChannelResult:
    """Analysis of one response channel."""

    name: str
    location: str
    frf: FRF
    htf: np.ndarray
    indicators: dict[str, float]
    warnings: tuple[str, ...] = ()

    @property
    def mean_coherence(self) -> float:
        assert self.frf.coherence is not None
        return float(np.mean(self.frf.coherence[1:]))

    def plot(self, kind: str = "frf", bands: dict[str, tuple[float, float]] | None = None):
        """A matplotlib Figure of this channel (needs the ``report`` extra).

        kind : "frf" (FRF and HTF magnitude, phase and coherence; Figs. 4.14/4.19),
        "ratio" (|H/G| in dB with the band statistics; Figs. 4.15/4.20), "nyquist" or
        "coherence".
        """
        from jointscope.report import figures

        f, G, H = self.frf.f, self.frf.values, self.htf
        title = f"sensor {self.name}" + (f" ({self.location})" if self.location else "")
        if kind == "frf":
            return figures.frf_htf(f, G, H, title=title, form=self.frf.form,
                                   coherence=self.frf.coherence)
        if kind == "ratio":
            return figures.ratio_db(f, G, H, bands, indicators=self.indicators, title=title)
        if kind == "nyquist":
            return figures.nyquist(G, H, title=title, form=self.frf.form)
        if kind == "coherence":
            return figures.coherence(f, self.frf.coherence, title=title)
        raise ValueError(f"kind must be frf, ratio, nyquist or coherence, got {kind!r}")


@dataclass(frozen=True, eq=False)
class TestResult:
    """Analysis of one test: every response channel, plus test-level warnings."""

    __test__ = False  # not a pytest test class

    excitation: str
    sample_rate: float
    plan: TestPlan
    channels: dict[str, ChannelResult]
    warnings: tuple[str, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def f(self) -> np.ndarray:
        return next(iter(self.channels.values())).frf.f

    @property
    def bands(self) -> dict[str, tuple[float, float]]:
        """The plan's bands with their edges resolved [Hz]."""
        return self.plan.resolved_bands(self.sample_rate / 2)

    def plot(self, channel: str | None = None, kind: str = "frf"):
        """A matplotlib Figure (needs the ``report`` extra): one channel's figure of ``kind``
        (see :meth:`ChannelResult.plot`), or without ``channel`` every channel's FRF and HTF
        magnitude side by side."""
        if channel is not None:
            if channel not in self.channels:
                raise KeyError(f"no channel {channel!r}; channels: {', '.join(self.channels)}")
            return self.channels[channel].plot(kind, bands=self.bands)
        from jointscope.report.figures import overview

        return overview(self.f, {n: (c.frf.values, c.htf) for n, c in self.channels.items()},
                        form=next(iter(self.channels.values())).frf.form)

    def _repr_html_(self) -> str | None:
        try:
            from jointscope.report.html import result_html
        except ImportError:  # no report extra: the notebook falls back to repr
            return None
        return result_html(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: indicators and warnings per channel (NaN becomes None)."""

        def clean(v: float) -> float | None:
            return None if not np.isfinite(v) else float(v)

        return {
            "excitation": self.excitation,
            "sample_rate": self.sample_rate,
            "df": float(self.f[1] - self.f[0]),
            "n_blocks": next(iter(self.channels.values())).frf.n_blocks,
            "bands": {k: list(v) for k, v in self.bands.items()},
            "warnings": list(self.warnings),
            "channels": {
                name: {
                    "location": ch.location,
                    "mean_coherence": clean(ch.mean_coherence),
                    "indicators": {k: clean(v) for k, v in ch.indicators.items()},
                    "warnings": list(ch.warnings),
                }
                for name, ch in self.channels.items()
            },
            "metadata": self.metadata,
        }


def analyze(
    recording: Recording,
    plan: TestPlan | None = None,
    *,
    excitation: str | None = None,
) -> TestResult:
    """Analyse every response channel of a recording.

    Parameters
    ----------
    recording : Recording
    plan : TestPlan, optional
        Default: the thesis's test procedure.
    excitation : str, optional
        Name of the excitation channel if the recording has several.

    Raises
    ------
    RecordingError
        No usable excitation, no response channel, or a record too short for the plan.
    """
    plan = plan or TestPlan()
    warnings: list[str] = []
    ex = recording.check_excitation(excitation)
    responses = recording.by_role("response")
    if not responses:
        raise RecordingError("the recording has no response channel (role 'response')")
    fs = recording.sample_rate
    need = plan.samples_needed
    if plan.frf.n_blocks is not None and recording.n_samples < need:
        raise RecordingError(
            f"recording has {recording.n_samples} samples but the plan needs {need} "
            f"({plan.frf.n_blocks} blocks of {plan.frf.nperseg}, {plan.frf.noverlap} overlap, "
            f"{plan.frf.discard} discarded); pass a plan with fewer or shorter blocks"
        )
    if not np.isclose(fs, plan.sample_rate):
        warnings.append(
            f"recording sample rate {fs:g} Hz differs from the plan's {plan.sample_rate:g} Hz"
        )
    x = recording.samples(ex.name)
    try:
        check = sweep_check(x, fs, plan.frf.nperseg, plan.frf.noverlap,
                            band=(max(plan.excitation.f_low, fs / plan.frf.nperseg),
                                  min(plan.excitation.f_high, fs / 2)),
                            n_blocks=plan.frf.n_blocks, discard=plan.frf.discard,
                            window=plan.frf.window, odd_harmonics=plan.frf.odd_harmonics)
        warnings.extend(check.warnings)
    except SignalError as exc:
        warnings.append(f"excitation spectrum not checked: {exc}")
    clipped = recording.clipping_warnings()
    if ex.name in clipped:
        warnings.append(clipped[ex.name])

    channels: dict[str, ChannelResult] = {}
    by_form: dict[str, list] = {}
    for ch in responses:
        by_form.setdefault(ch.frf_form, []).append(ch)
    for form, group in by_form.items():
        y = np.stack([recording.samples(c.name) for c in group])
        try:
            batch = analyze_arrays(x, y, fs, plan, form=form)
        except SignalError as exc:
            raise RecordingError(str(exc)) from None
        full = band_mask(batch.frf.f, None)
        for i, ch in enumerate(group):
            frf = batch.frf[i]
            ch_warn: list[str] = []
            if ch.name in clipped:
                ch_warn.append(clipped[ch.name])
            coh = float(np.mean(frf.coherence[full]))
            if coh < plan.frf.min_coherence:
                ch_warn.append(
                    f"mean coherence {coh:.2f} of channel {ch.name!r} is below "
                    f"{plan.frf.min_coherence:g}: the FRF is noisy or the joint nonlinear"
                )
            if not np.any(np.abs(frf.values[full]) > 0):
                ch_warn.append(f"channel {ch.name!r} has no response to the excitation")
            channels[ch.name] = ChannelResult(
                name=ch.name, location=ch.location, frf=frf, htf=batch.htf[i],
                indicators={k: float(v[i]) for k, v in batch.indicators.items()},
                warnings=tuple(ch_warn),
            )
    ordered = {c.name: channels[c.name] for c in responses}
    for w in warnings:
        log.info(w)
    return TestResult(excitation=ex.name, sample_rate=fs, plan=plan, channels=ordered,
                      warnings=tuple(warnings), metadata=dict(recording.metadata))
