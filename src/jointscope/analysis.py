"""The pipeline: Recording → FRF → HTF → indicators, per response channel.

Glue only; the numbers come from :mod:`jointscope.signal`. :func:`analyze_arrays` is the
batched core (a fleet's records in one call); :func:`analyze` wraps it for one Recording.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jointscope.errors import RecordingError, SignalError
from jointscope.plan import TestPlan
from jointscope.recording import Recording
from jointscope.signal import (
    compute_indicators,
    estimate_frf,
    first_excited_line,
    hilbert_frf,
    sweep_check,
)
from jointscope.signal.frf import FRF
from jointscope.signal.harmonics import BAND_WIDTH, ORDERS, SweepHarmonics, sweep_harmonics
from jointscope.signal.hilbert import fill_low_frequency
from jointscope.signal.indicators import band_mask

log = logging.getLogger("jointscope")

#: Fewer lines than this and the Hilbert transform of an FRF says little: the linear,
#: well-damped SDOF (ζ = 0.1, 0–2.5 f_n) gives NPR 0.22 and rms_ratio 2.2 on 6 lines, 0.003
#: and 0.10 on 24, 0.0005 and 0.06 on 32 (docs/method.md §3.5). A floor, not a guarantee:
#: a lighter damping needs more lines across its peak.
MIN_HILBERT_LINES = 32

#: A band whose share of incoherent lines (γ² below ``hilbert.min_line_coherence``, among
#: the lines the sweep excites) exceeds this gets a warning: a line or two near a
#: resonance's node is normal, a tenth of the band is not.
MAX_INCOHERENT_SHARE = 0.1

#: The harmonic orders :func:`analyze` demodulates each response at.
HARMONIC_ORDERS = ORDERS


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
    valid : ndarray of bool, shape (..., n_freq)
        Lines that hold a measurement: not filled, not 0 Hz, not the Nyquist line.
    used : ndarray of bool, shape (..., n_freq)
        The valid lines the indicators were computed over: those with a coherence of at
        least ``hilbert.min_line_coherence`` (all valid lines for an FRF without coherence).
    n_lines : dict of str to ndarray of int, each of shape (...)
        Per band, the number of lines used.
    warnings : tuple of str
        Warnings that hold for every record (too few lines for the transform).
    """

    frf: FRF
    htf: np.ndarray
    indicators: dict[str, np.ndarray]
    bands: dict[str, tuple[float, float]]
    n_filled: np.ndarray
    valid: np.ndarray
    used: np.ndarray
    n_lines: dict[str, np.ndarray]
    warnings: tuple[str, ...] = ()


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
        valid=np.concatenate([p.valid for p in parts]),
        used=np.concatenate([p.used for p in parts]),
        n_lines={k: np.concatenate([p.n_lines[k] for p in parts]) for k in first.n_lines},
        warnings=first.warnings,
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
    return hilbert_check(frf, plan, nyquist=nyquist, drop_last=frf.f[-1] == nyquist,
                         fit_bands=False)


def _fits(f: np.ndarray, band: tuple[float, float]) -> bool:
    """A band fits an FRF's lines if it holds one above 0 Hz and ends within half a line of
    the last."""
    lo, hi = band
    half = 0.5 * float(f[1] - f[0])
    return bool(np.any((f >= lo) & (f <= hi) & (f > 0))) and hi <= f[-1] + half


def hilbert_check(frf: FRF, plan: TestPlan | None = None, *, nyquist: float | None = None,
                  drop_last: bool = False, fit_bands: bool = True) -> BatchResult:
    """HTF and indicators of FRFs, measured here or by other software (e.g. read from UFF).

    Unexcited low lines are filled first when the FRF has a coherence; ``drop_last`` leaves
    the last line out of the indicators (the Nyquist line of an even block has no phase).
    Band tops open to "nyquist" end at ``nyquist`` (default: the last line).

    The transform uses every line; the indicators only the lines whose coherence is at
    least ``plan.hilbert.min_line_coherence`` (all lines of an FRF without coherence).

    With ``fit_bands`` (for FRFs from elsewhere) the plan's *default* bands follow the FRF's
    range: those that do not fit it (no line, or a top beyond its last line, e.g. 10–20 Hz
    for an FRF to 1 Hz) are left out, ``full`` always stays. Bands the plan sets itself are
    used as given.

    Raises
    ------
    SignalError
        If a band of the plan holds no line of the FRF.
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
    top = float(frf.f[-1]) if nyquist is None else nyquist
    bands = plan.resolved_bands(top)
    if fit_bands and plan.bands == TestPlan().bands:
        bands = {k: b for k, b in bands.items() if k == "full" or _fits(frf.f, b)}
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
    used = valid
    if frf.coherence is not None:
        # An incoherent line's |H/G| is noise, however it came out (a 2 Hz line with
        # γ² = 0.15 set the healthy twin's max over 0–30 Hz); the transform needs every
        # line, the indicators do not.
        used = valid & (np.asarray(frf.coherence) >= plan.hilbert.min_line_coherence)
    indicators = compute_indicators(frf.f, G, htf, bands, form=form,
                                    work_form=plan.hilbert.work_form, valid=used)
    indicators = {k: np.asarray(v) for k, v in indicators.items()}
    n_lines = {k: np.count_nonzero(used[..., band_mask(frf.f, b)], axis=-1)
               for k, b in bands.items()}
    warnings = []
    if frf.f.size < MIN_HILBERT_LINES:
        warnings.append(
            f"only {frf.f.size} lines to {frf.f[-1]:.4g} Hz: too few for a meaningful "
            f"Hilbert transform (at least {MIN_HILBERT_LINES}; its kernel reaches across "
            "the band, so even a linear FRF looks nonlinear); measure with longer blocks "
            "(frf.nperseg) or finer lines"
        )
    return BatchResult(frf=frf, htf=htf, indicators=indicators, bands=bands, n_filled=n_filled,
                       valid=np.broadcast_to(valid, np.shape(G)),
                       used=np.broadcast_to(used, np.shape(G)), n_lines=n_lines,
                       warnings=tuple(warnings))


def coherence_warning(label: str, f: np.ndarray, coherence: np.ndarray | None,
                      valid: np.ndarray, bands: Mapping[str, tuple[float, float]],
                      plan: TestPlan, *, excited_from: float = 0.0) -> str | None:
    """The one coherence warning of one FRF, or None if its coherence is fine.

    It warns when the mean coherence (lines above 0 Hz) is below ``plan.frf.min_coherence``,
    when more than :data:`MAX_INCOHERENT_SHARE` of a band's lines fall below
    ``plan.hilbert.min_line_coherence`` (and so out of the indicators), or when a band has
    no coherent line at all (its indicators are NaN). Lines below ``excited_from`` [Hz],
    which the sweep does not excite by design, do not count toward the share.

    Parameters
    ----------
    label : str
        The FRF's name in the message (channel or record).
    f : ndarray, shape (n_freq,)
    coherence : ndarray, shape (n_freq,), or None
        None: nothing to say.
    valid : ndarray of bool, shape (n_freq,)
        Lines that hold a measurement (:attr:`BatchResult.valid`).
    bands : mapping of name to (low, high)
        Resolved bands [Hz].
    plan : TestPlan
    excited_from : float
        First line the sweep excites [Hz] (:func:`jointscope.signal.first_excited_line`).
    """
    if coherence is None:
        return None
    coherence = np.asarray(coherence, dtype=float)
    t = plan.hilbert.min_line_coherence
    parts = []
    mean = float(np.mean(coherence[f > 0]))
    if mean < plan.frf.min_coherence:
        parts.append(f"mean coherence {mean:.2f} is below {plan.frf.min_coherence:g}")
    empty = []
    for name, band in bands.items():
        inband = band_mask(f, band) & valid
        low = inband & ~(coherence >= t)
        if not np.any(inband & ~low):
            empty.append(name)
            continue
        counted = inband & (f >= excited_from)
        n_low = int(np.count_nonzero(low & counted))
        if n_low > MAX_INCOHERENT_SHARE * np.count_nonzero(counted):
            parts.append(f"γ² < {t:g} on {n_low} of {np.count_nonzero(counted)} lines of "
                         f"band {name!r}")
    if empty:
        parts.append(f"no line of band{'s' if len(empty) > 1 else ''} "
                     f"{', '.join(repr(n) for n in empty)} has γ² ≥ {t:g}, so "
                     f"{'their' if len(empty) > 1 else 'its'} indicators are NaN")
    if not parts:
        return None
    return (f"channel {label!r}: {'; '.join(parts)}. Lines below γ² = {t:g} are left out of "
            "the indicators. The FRF is noisy or the joint nonlinear: raise the excitation "
            "amplitude, average more blocks (frf.n_blocks) or check the sensor and its cable")


@dataclass(frozen=True, eq=False)
class ChannelResult:
    """Analysis of one response channel."""

    name: str
    location: str
    frf: FRF
    htf: np.ndarray
    indicators: dict[str, float]
    warnings: tuple[str, ...] = ()
    #: Per band, the number of lines the indicators were computed over (coherence at least
    #: the plan's ``hilbert.min_line_coherence``; filled and Nyquist lines never count).
    n_lines: dict[str, int] = field(default_factory=dict)
    #: The response's harmonics per unit command, shape (n_bands, len(HARMONIC_ORDERS)),
    #: complex, on the test's ``harmonic_f`` (:mod:`jointscope.signal.harmonics`); None
    #: where they could not be computed.
    harmonics: np.ndarray | None = None

    @property
    def mean_coherence(self) -> float:
        assert self.frf.coherence is not None
        return float(np.mean(self.frf.coherence[1:]))

    def plot(self, kind: str = "frf", bands: dict[str, tuple[float, float]] | None = None,
             *, threshold: float | None = None):
        """A matplotlib Figure of this channel (needs the ``report`` extra).

        kind : "frf" (FRF and HTF magnitude, phase and coherence; Figs. 4.14/4.19),
        "ratio" (|H/G| in dB with the band statistics; Figs. 4.15/4.20: the marked
        statistics are the indicators, over the coherent lines only), "nyquist" or
        "coherence" (with ``threshold``, the line coherence the indicators need, marked).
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
            return figures.coherence(f, self.frf.coherence, threshold=threshold, title=title)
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
    #: The bands' centres of the channels' ``harmonics`` [Hz]; None without them.
    harmonic_f: np.ndarray | None = None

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
            return self.channels[channel].plot(
                kind, bands=self.bands, threshold=self.plan.hilbert.min_line_coherence)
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
        """JSON-ready summary: indicators, lines used per band and warnings per channel (NaN
        becomes None)."""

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
                    "n_lines": dict(ch.n_lines),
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
    ex_plan, fr = plan.excitation, plan.frf
    # Lines the sweep does not excite by design (below its turn's width, or touched by the
    # blocks' mean removal) are neither drop-outs nor low-coherence lines to warn of.
    excited_from = first_excited_line(fs, fr.nperseg, f_low=ex_plan.f_low,
                                      f_high=ex_plan.f_high, duration=ex_plan.duration,
                                      mode=ex_plan.mode, window=fr.window,
                                      odd_harmonics=fr.odd_harmonics)
    try:
        check = sweep_check(x, fs, fr.nperseg, fr.noverlap,
                            band=(excited_from, min(ex_plan.f_high, fs / 2)),
                            n_blocks=fr.n_blocks, discard=fr.discard, window=fr.window,
                            odd_harmonics=fr.odd_harmonics,
                            within=list(plan.resolved_bands(fs / 2).values()))
        warnings.extend(f"{w} (plan keys frf.nperseg, frf.overlap, frf.n_blocks, "
                        "excitation.duration, bands)" for w in check.warnings)
    except SignalError as exc:
        warnings.append(f"excitation spectrum not checked: {exc}")
    clipped = recording.clipping_warnings()
    if ex.name in clipped:
        warnings.append(clipped[ex.name])

    harmonics = _harmonics(x, recording, responses, plan)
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
        warnings.extend(batch.warnings)
        full = band_mask(batch.frf.f, None)
        for i, ch in enumerate(group):
            frf = batch.frf[i]
            ch_warn: list[str] = []
            if ch.name in clipped:
                ch_warn.append(clipped[ch.name])
            coh = coherence_warning(ch.name, frf.f, frf.coherence, batch.valid[i],
                                    batch.bands, plan, excited_from=excited_from)
            if coh is not None:
                ch_warn.append(coh)
            if not np.any(np.abs(frf.values[full]) > 0):
                ch_warn.append(f"channel {ch.name!r} has no response to the excitation")
            channels[ch.name] = ChannelResult(
                name=ch.name, location=ch.location, frf=frf, htf=batch.htf[i],
                indicators={k: float(v[i]) for k, v in batch.indicators.items()},
                warnings=tuple(ch_warn),
                n_lines={k: int(v[i]) for k, v in batch.n_lines.items()},
                harmonics=None if harmonics is None else harmonics[1][ch.name],
            )
    # Each warning once: the groups of FRF forms share the record-wide ones.
    warnings = list(dict.fromkeys(warnings))
    ordered = {c.name: channels[c.name] for c in responses}
    for w in warnings:
        log.info(w)
    return TestResult(excitation=ex.name, sample_rate=fs, plan=plan, channels=ordered,
                      warnings=tuple(warnings), metadata=dict(recording.metadata),
                      harmonic_f=None if harmonics is None else harmonics[0])


def _harmonics(x: np.ndarray, recording: Recording, responses, plan: TestPlan
               ) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
    """The bands' centres and every response's harmonics per unit command; None where the
    recorded command is not the plan's sweep (logged, not a warning of the test: only the
    model-free kind rule reads them; without them it names no kind)."""
    ex = plan.excitation
    top = min(ex.f_high, recording.sample_rate / 2)
    y = np.stack([recording.samples(c.name) for c in responses])
    try:
        h: SweepHarmonics = sweep_harmonics(
            x, y, recording.sample_rate, duration=ex.duration, f_low=ex.f_low,
            f_high=ex.f_high, mode=ex.mode, orders=HARMONIC_ORDERS,
            band_width=min(BAND_WIDTH, (top - ex.f_low) / 10), f_max=top)
    except SignalError as exc:
        log.info("harmonics not computed: %s", exc)
        return None
    with np.errstate(invalid="ignore"):
        per_unit = h.values / h.command[:, None]
    return h.f, {c.name: per_unit[i] for i, c in enumerate(responses)}
