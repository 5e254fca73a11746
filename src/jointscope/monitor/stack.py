"""One test's per-sensor arrays, stacked in one place.

The engine, the baseline, the signature library, the store and the benchmarks all work on the
same stack of a test: the frequency lines, and per sensor (in a stated order) the FRF, its
Hilbert transform, the coherence and the scalar indicators. :class:`TestArrays` is that stack;
it is built from an analysis result (:meth:`TestArrays.from_result`) or from stored rows (the
store builds it), and nowhere else.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from jointscope.errors import StoreError
from jointscope.monitor.baseline import Baseline, build_baseline, with_harmonics


@dataclass(frozen=True, eq=False)
class TestArrays:
    """A test's spectra and indicators, stacked over sensors.

    Attributes
    ----------
    sensors : tuple of str
        Sensor names, the order of the leading axis.
    indicator_names : tuple of str
        Indicator keys (e.g. ``rms_ratio:0-30``), sorted; the order of ``indicators``' last
        axis.
    f : ndarray, shape (n_freq,)
        Frequency lines [Hz].
    frf, htf : ndarray, shape (n_sensors, n_freq), complex
        FRF G and its Hilbert transform H.
    coherence : ndarray, shape (n_sensors, n_freq)
    indicators : ndarray, shape (n_sensors, n_indicators)
        NaN where an indicator is undefined.
    harmonic_f : ndarray, shape (n_bands,), optional
        The bands' centres of ``harmonics`` [Hz].
    harmonics : ndarray, shape (n_sensors, n_bands, n_orders), complex, optional
        Each sensor's harmonics per unit command (:data:`jointscope.analysis.
        HARMONIC_ORDERS`); None if any sensor lacks them (tests stored before migration
        0007, a command that was not the plan's sweep).
    """

    __test__ = False  # not a pytest test class

    sensors: tuple[str, ...]
    indicator_names: tuple[str, ...]
    f: np.ndarray
    frf: np.ndarray
    htf: np.ndarray
    coherence: np.ndarray
    indicators: np.ndarray
    harmonic_f: np.ndarray | None = None
    harmonics: np.ndarray | None = None

    @classmethod
    def from_channels(cls, f: np.ndarray, channels: Mapping[str, _Channel],
                      sensors: Sequence[str], harmonic_f: np.ndarray | None = None
                      ) -> TestArrays:
        """Stack per-sensor spectra and indicator mappings in ``sensors`` order.

        Parameters
        ----------
        f : ndarray, shape (n_freq,)
        channels : mapping of sensor name to an object with ``frf``, ``htf``,
            ``coherence`` arrays and an ``indicators`` mapping (None or NaN where undefined)
        sensors : sequence of str
            The order of the stack; every name must be in ``channels``.
        harmonic_f : ndarray, optional
            The bands' centres of the channels' ``harmonics`` (an optional attribute of
            each, per unit command); without it, or if a sensor lacks them, none.
        """
        missing = [n for n in sensors if n not in channels]
        if missing:
            raise StoreError(f"no data for sensors {', '.join(missing)}")
        names = tuple(sorted({k for n in sensors for k in channels[n].indicators}))

        def value(v: float | None) -> float:
            return np.nan if v is None or not np.isfinite(v) else float(v)

        harmonics = [getattr(channels[n], "harmonics", None) for n in sensors]
        if harmonic_f is None or any(h is None for h in harmonics) \
                or len({np.shape(h) for h in harmonics}) != 1:
            harmonic_f, stacked = None, None
        else:
            stacked = np.stack([np.asarray(h, dtype=complex) for h in harmonics])
        return cls(
            sensors=tuple(sensors), indicator_names=names, f=np.asarray(f, dtype=float),
            frf=np.stack([np.asarray(channels[n].frf) for n in sensors]),
            htf=np.stack([np.asarray(channels[n].htf) for n in sensors]),
            coherence=np.stack([np.asarray(channels[n].coherence) for n in sensors]),
            indicators=np.array([[value(channels[n].indicators.get(k)) for k in names]
                                 for n in sensors], dtype=float).reshape(len(sensors),
                                                                         len(names)),
            harmonic_f=None if harmonic_f is None else np.asarray(harmonic_f, dtype=float),
            harmonics=stacked)

    @classmethod
    def from_result(cls, result, sensors: Sequence[str] | None = None) -> TestArrays:
        """The stack of an analysis result (:class:`jointscope.analysis.TestResult`), in
        ``sensors`` order (default: the result's channel order)."""
        order = list(result.channels) if sensors is None else list(sensors)
        channels = {n: SensorData(ch.frf.values, ch.htf, ch.frf.coherence, ch.indicators,
                                  ch.harmonics)
                    for n, ch in result.channels.items()}
        return cls.from_channels(result.f, channels, order, result.harmonic_f)

    def select(self, sensors: Sequence[str]) -> TestArrays:
        """The same test with the sensors in another order (or a subset)."""
        missing = [n for n in sensors if n not in self.sensors]
        if missing:
            raise StoreError(f"no data for sensors {', '.join(missing)}")
        idx = [self.sensors.index(n) for n in sensors]
        return TestArrays(tuple(sensors), self.indicator_names, self.f, self.frf[idx],
                          self.htf[idx], self.coherence[idx], self.indicators[idx],
                          self.harmonic_f,
                          None if self.harmonics is None else self.harmonics[idx])


@dataclass(frozen=True, eq=False)
class SensorData:
    """One sensor's spectra and indicators (what :meth:`TestArrays.from_channels` stacks)."""

    frf: np.ndarray
    htf: np.ndarray
    coherence: np.ndarray
    indicators: Mapping[str, float | None]
    #: Per unit command, shape (n_bands, n_orders), complex; None if not computed.
    harmonics: np.ndarray | None = None


_Channel = SensorData  # the duck type from_channels reads


def baseline_of(tests: Sequence[TestArrays]) -> Baseline:
    """The baseline of several healthy tests of one configuration.

    Raises StoreError if the tests differ in sensors, indicators or lines.
    """
    if len(tests) < 2:
        raise StoreError("a baseline needs at least two tests of one configuration")
    first = tests[0]
    for t in tests[1:]:
        if t.sensors != first.sensors or t.indicator_names != first.indicator_names \
                or t.f.shape != first.f.shape:
            raise StoreError("the tests of a baseline must share sensors, indicators and "
                             "frequency lines (one test configuration)")
    baseline = build_baseline(first.sensors, first.indicator_names,
                              np.stack([t.indicators for t in tests]),
                              np.stack([t.frf for t in tests]),
                              np.stack([t.htf for t in tests]),
                              np.stack([t.coherence for t in tests]))
    if all(t.harmonics is not None and t.harmonic_f is not None
           and t.harmonic_f.shape == first.harmonic_f.shape
           and np.allclose(t.harmonic_f, first.harmonic_f) for t in tests):
        baseline = with_harmonics(baseline, first.harmonic_f,
                                  np.stack([t.harmonics for t in tests]))
    return baseline


@dataclass(frozen=True, eq=False)
class SensorSpectra:
    """One sensor's spectra in one test, exactly as stored.

    Attributes
    ----------
    f : ndarray, shape (n_freq,) [Hz]
    frf, htf : ndarray, shape (n_freq,), complex
    coherence : ndarray, shape (n_freq,)
    form : str
    """

    f: np.ndarray
    frf: np.ndarray
    htf: np.ndarray
    coherence: np.ndarray
    form: str
