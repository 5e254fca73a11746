"""Friction or backlash without a signature library: the kind of a change from physics.

A joint's friction and its gear's backlash change the FRFs of the test that excites that
joint in different ways (thesis ch. 3; docs/twin.md): Coulomb friction acts as added
damping — by its describing function an equivalent viscous damping 4F/(πAω) — and, where the
joint sticks, it locks the joint and stiffens the mode; the resonances get lower and broader
but do not move down. Backlash lowers the mesh's effective stiffness — its describing
function k(1 − 4δ/(πA) + …) for a gap small against the amplitude — and moves the modes the
gear takes part in down in frequency.

So the change of ln|G| against the baseline mean, on the lines the baseline measures
well, is fitted with the two first-order shapes of a resonance's change, made from the
baseline's own FRF:

* a frequency shift Δ: ln|G(f·e^{−Δ})| ≈ ln|G(f)| − Δ·∂ln|G|/∂ln f (odd about each peak);
* a damping change ε: near a peak ∂ln|G|/∂ln ζ ≈ −(|G|/|G_peak|)² (a dip at the peak);

plus a constant (a gain change), weighted by the baseline's coherence and the resonant
region ((|G|/|G_peak|)²), over all sensors. The rule: **backlash if the resonances moved
down** (Δ < −:data:`SHIFT_THRESHOLD`), else friction. Δ and ε are reported with it.

The dependence on excitation level (both effects fade as the amplitude grows; friction's
as 1/A, backlash's as δ/A) needs tests at two amplitudes; measured with a second sweep at
half the level (``benchmarks/kind_levels.py``, validation.md) it separates the kinds no
better than 77 % on the UR5 and is not used.

The frequency-shift rule, evaluated on the two-link twin's and the UR5's and Panda's
fleets (docs/validation.md, ``benchmarks/kind_rule.py``), is right in 80 %, 68 % and 39 %
of the fault visits — far weaker than a model's signature library, and on the Panda no better
than chance. The engine does not use it.

A second rule, :func:`hilbert_kind`, reads the same two shapes in the change of the Hilbert
mismatch ln|H/G| instead of the FRF — the nonlinear part alone, where the describing
functions predict an odd (shifted) distortion for a gap and an even one for friction. It
holds on those models and on the two-link twin (93 % right), but not on the UR5 (57 %, a
2-robot fleet: its many modes' mismatch changes take either sign for either fault;
``benchmarks/kind_hilbert.py``, validation.md). Not used by the engine either.

The rule the engine uses is the third, :func:`harmonic_kind`: not the FRF's change but the
harmonics the fault adds to the motion of the joint's own test — the third harmonic's phase
against the command through the test's own FRF (a friction torque's points along +1, a
gap's into the other half-plane) and the even harmonics' rise (a loaded gap's alone).
On the faulty joints' own tests, the joint given, right in 100 % of the two-link twin's
moderate and high fault visits, 91.7–97.9 % of the UR5's and 91.1–94.6 % of the Panda's
(two seeds each; the misses are large frictions; method.md §11, ``benchmarks/
kind_phase.py``, validation.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jointscope.monitor.baseline import harmonic_powers
from jointscope.signal.harmonics import ORDERS

#: The relative downward shift of the resonances [Δ ln f] beyond which a change is called
#: backlash: 0.5 %, chosen on small fleets (the two-link twin's reduced suite, 3 robots, and
#: a UR5 pilot of 2 robots; validation.md), then evaluated on the benchmark fleets.
SHIFT_THRESHOLD = 0.005
#: Lines used: the baseline's mean coherence at least this, and above 2 Hz.
MIN_COHERENCE = 0.7
MIN_FREQUENCY = 2.0


@dataclass(frozen=True)
class PhysicsKind:
    """The kind of a change by the frequency-shift rule.

    Attributes
    ----------
    kind : {"friction", "backlash"}
    shift : float
        Fitted relative shift of the resonances, Δ ln f (negative: down).
    damping : float
        Fitted relative change of their damping, Δ ln ζ.
    gain : float
        Fitted change of ln|G| common to all lines.
    lines : int
        Lines the fit used (over all sensors).
    """

    kind: str
    shift: float
    damping: float
    gain: float
    lines: int

    def to_dict(self) -> dict:
        return {"method": "physics", "kind": self.kind, "shift": self.shift,
                "damping": self.damping, "gain": self.gain, "lines": self.lines}


def _resonance_shapes(f: np.ndarray, log_f: np.ndarray, change: np.ndarray,
                      log_mag_mean: np.ndarray, weight: np.ndarray):
    """One sensor's usable lines and its baseline's two first-order shapes: the slope
    ∂ln|G|/∂ln f (a shift's) and the resonant region (|G|/|G_peak|)² (a damping change's,
    and the fit's weight). None with fewer than 8 usable lines."""
    ok = (weight >= MIN_COHERENCE) & (f > MIN_FREQUENCY) & np.isfinite(change) \
        & np.isfinite(log_mag_mean)
    if ok.sum() < 8:
        return None
    lg = np.where(ok, log_mag_mean, np.nan)
    mag = np.exp(np.nan_to_num(log_mag_mean, nan=-np.inf))
    near = (mag / float(np.max(mag[ok]))) ** 2
    slope = np.gradient(np.nan_to_num(lg, nan=float(np.nanmean(lg))), log_f)
    return ok, slope, near


def physics_kind(f: np.ndarray, frf: np.ndarray, log_mag_mean: np.ndarray,
                 weight: np.ndarray, threshold: float = SHIFT_THRESHOLD
                 ) -> PhysicsKind | None:
    """Friction or backlash from a test's FRF change against its baseline.

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
        [Hz]
    frf : ndarray, shape (n_sensors, n_freq), complex
        The test exciting the changed joint (the located one).
    log_mag_mean, weight : ndarray, shape (n_sensors, n_freq)
        The baseline's mean ln|G| and mean coherence (:class:`jointscope.monitor.baseline.
        Baseline`).
    threshold : float
        :data:`SHIFT_THRESHOLD`.

    Returns
    -------
    PhysicsKind or None
        None if fewer than 8 lines of any sensor are usable.
    """
    f = np.asarray(f, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.log(np.abs(frf)) - log_mag_mean
        lf = np.log(np.maximum(f, 1e-9))
    A = np.zeros((3, 3))
    b = np.zeros(3)
    used = 0
    for s in range(frf.shape[0]):
        shapes = _resonance_shapes(f, lf, d[s], log_mag_mean[s], weight[s])
        if shapes is None:
            continue
        ok, slope, near = shapes
        X = np.stack([-slope, -near, np.ones_like(f)])  # Δ, ε, gain
        w = np.where(ok, weight[s] * near, 0.0)
        A += (X * w) @ X.T
        b += (X * w) @ np.where(ok, d[s], 0.0)
        used += int(ok.sum())
    if used == 0:
        return None
    shift, damping, gain = np.linalg.lstsq(A, b, rcond=None)[0]
    kind = "backlash" if shift < -threshold else "friction"
    return PhysicsKind(kind, float(shift), float(damping), float(gain), used)


# -- the Hilbert rule --------------------------------------------------------------------

#: The fitted shift of the Hilbert mismatch's change [Δ ln f], summed over the visit's
#: tests, above which a change is called backlash: 1.5 × the healthy scatter of one test's
#: shift (≈ 0.002 on the two-link twin and the UR5; benchmarks/kind_hilbert.py).
HILBERT_SHIFT_THRESHOLD = 0.003


@dataclass(frozen=True)
class HilbertKind:
    """The kind of a change by the Hilbert rule.

    Attributes
    ----------
    kind : {"friction", "backlash"}
    shift : float
        The odd part of the change of ln|H/G| against the baseline, as a frequency shift
        Δ ln f of the baseline's resonances, summed over the visit's tests (positive: the
        transform's resonances sit above the FRF's — a stiffness that grows with amplitude).
    damping : float
        Its even part, as a relative damping change Δ ln ζ, summed likewise.
    lines : int
        Lines the fits used (over all sensors and tests).
    tests : int
        Tests of the visit that had enough lines.
    """

    kind: str
    shift: float
    damping: float
    lines: int
    tests: int

    def to_dict(self) -> dict:
        return {"method": "hilbert", "kind": self.kind, "shift": self.shift,
                "damping": self.damping, "lines": self.lines, "tests": self.tests}

    @classmethod
    def from_dict(cls, d) -> HilbertKind:
        return cls(kind=str(d["kind"]), shift=float(d["shift"]), damping=float(d["damping"]),
                   lines=int(d["lines"]), tests=int(d["tests"]))


def mismatch_change_shape(f: np.ndarray, frf: np.ndarray, htf: np.ndarray,
                          log_mag_mean: np.ndarray, log_ratio_mean: np.ndarray,
                          weight: np.ndarray) -> tuple[float, float, int] | None:
    """The change of one test's Hilbert mismatch ln|H/G| against its baseline's mean, fitted
    per sensor with a constant plus the baseline resonances' two first-order shapes (the
    shift's odd one, the damping's even one; see the module text), weighted by the
    baseline's coherence and the resonant region, shared over the sensors.

    Returns
    -------
    (shift, damping, lines) or None
        None if no sensor has 8 usable lines.
    """
    f = np.asarray(f, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.log(np.abs(htf)) - np.log(np.abs(frf)) - log_ratio_mean
        lf = np.log(np.maximum(f, 1e-9))
    blocks, rhs = [], []
    for s in range(frf.shape[0]):
        shapes = _resonance_shapes(f, lf, d[s], log_mag_mean[s], weight[s])
        if shapes is None:
            continue
        ok, slope, near = shapes
        w = np.sqrt(weight[s][ok] * near[ok])
        blocks.append((np.column_stack([-slope[ok], -near[ok]]) * w[:, None], w))
        rhs.append(d[s][ok] * w)
    if not blocks:
        return None
    n = len(blocks)
    rows = sum(len(w) for _, w in blocks)
    X = np.zeros((rows, 2 + n))
    at = 0
    for k, (shapes, w) in enumerate(blocks):
        X[at:at + len(w), :2] = shapes
        X[at:at + len(w), 2 + k] = w  # the sensor's own constant
        at += len(w)
    coef = np.linalg.lstsq(X, np.concatenate(rhs), rcond=None)[0]
    return float(coef[0]), float(coef[1]), rows


def hilbert_kind(tests, threshold: float = HILBERT_SHIFT_THRESHOLD) -> HilbertKind | None:
    """Friction or backlash from how a visit's Hilbert mismatch changed.

    Why the Hilbert mismatch and not the FRF: the FRF's change mixes what a fault does to
    the linear dynamics (friction that sticks also stiffens a mode, validation.md) with
    what it does nonlinearly; the mismatch between an FRF and its Hilbert transform is the
    nonlinear part alone. A damping nonlinearity (Coulomb friction: 4R/(πAω)) distorts it
    evenly about a resonance; a stiffness that depends on the amplitude (a gap: the mesh
    stiffness grows as the amplitude outgrows the gap) skews the resonance, and the
    transform, which assumes a linear system, puts the resonance elsewhere than the FRF —
    an odd distortion, a shift. The describing-function models of both (tests/monitor/
    test_kind.py) give shifts of +0.02 to +0.09 for a gap against at most +0.0014 for
    friction up to R/F = 0.5.

    Parameters
    ----------
    tests : iterable of (f, frf, htf, log_mag_mean, log_ratio_mean, weight)
        The visit's tests (the located joint's and the others), each with its baseline's
        mean ln|G|, mean ln|H/G| and mean coherence, arrays of shape (n_sensors, n_freq).
    threshold : float
        :data:`HILBERT_SHIFT_THRESHOLD`.

    Returns
    -------
    HilbertKind or None
        None if no test has a sensor with 8 usable lines.
    """
    fits = [r for r in (mismatch_change_shape(*t) for t in tests) if r is not None]
    if not fits:
        return None
    shift = float(sum(r[0] for r in fits))
    damping = float(sum(r[1] for r in fits))
    return HilbertKind("backlash" if shift > threshold else "friction", shift, damping,
                       int(sum(r[2] for r in fits)), len(fits))


# -- the harmonics rule (the one the engine uses) ----------------------------------------

#: The rise of the 2nd harmonic over the 3rd (ln P2/P1 − ln P3/P1 against the baseline's
#: own) above which a change is a gap: friction on a symmetric motion makes no even
#: harmonics, so the even ones outgrowing the odd ones can only be a gear crossed
#: asymmetrically (one carrying load).
EVEN_EXCESS = 0.0
#: Fewer usable (sensor, band) pairs than this and the phase test says nothing.
MIN_HARMONIC_BANDS = 3


@dataclass(frozen=True)
class HarmonicKind:
    """The kind of a change by the harmonics rule.

    Attributes
    ----------
    kind : {"friction", "backlash"}
    phase : float
        cos arg c₃, c₃ the third harmonic's source: the least-squares factor of the third
        harmonic's change d₃ = c₃·G(3f) over every sensor and band, G the test's own FRF —
        +1 where it is the harmonic a Coulomb torque against the motion makes, −1
        opposite.
    even : float
        The 2nd harmonic's rise over the 3rd's against the baseline [ln of power ratios].
    bands : int
        (sensor, band) pairs the phase used.
    """

    kind: str
    phase: float
    even: float
    bands: int

    def to_dict(self) -> dict:
        return {"method": "harmonics", "kind": self.kind, "phase": self.phase,
                "even": self.even if np.isfinite(self.even) else None, "bands": self.bands}

    @classmethod
    def from_dict(cls, d) -> HarmonicKind | None:
        """Read back :meth:`to_dict`; None for a record without a valid kind (a stored
        detail that was edited or truncated), which then reads as no kind."""
        if not isinstance(d, dict) or d.get("kind") not in ("friction", "backlash"):
            return None

        def number(key: str) -> float:
            v = d.get(key)
            return float(v) if isinstance(v, int | float) else float("nan")

        bands = d.get("bands")
        return cls(kind=d["kind"], phase=number("phase"), even=number("even"),
                   bands=int(bands) if isinstance(bands, int) else 0)


def _interp_complex(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    ok = np.isfinite(fp)
    if ok.sum() < 2:
        return np.full(x.shape, np.nan + 0j)
    re = np.interp(x, xp[ok], fp[ok].real, left=np.nan, right=np.nan)
    im = np.interp(x, xp[ok], fp[ok].imag, left=np.nan, right=np.nan)
    return re + 1j * im


def _log_power_ratios(powers: np.ndarray) -> np.ndarray:
    """ln(Σ_s P_k / Σ_s P_1) per order from :func:`~jointscope.monitor.baseline.
    harmonic_powers` (n_sensors, n_orders, 2)."""
    total = powers.sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(total[:, 0] / total[:, 1])


def harmonic_kind(harmonic_f: np.ndarray, harmonics: np.ndarray, baseline,
                  orders: tuple[int, ...] = ORDERS) -> HarmonicKind | None:
    """Friction or backlash from the harmonics of the test that excites the changed joint.

    Two readings of the response's harmonics (:mod:`jointscope.signal.harmonics`), each a
    property of one fault that the other lacks:

    * **Even harmonics** — friction across a joint acts on the joint's velocity, which the
      sweep keeps symmetric: its torque makes odd harmonics only. A gap in a gear that
      carries load is crossed asymmetrically and makes even ones too. So the 2nd harmonic
      rising above the 3rd (against the baseline) is a gap.
    * **The third harmonic's phase** — a Coulomb torque F·sign(q̇) acts on the drive as a
      command error of F/k_v would (the velocity loop cannot tell a torque on the joint
      from one on the motor below the gear's mode): its third harmonic reaches every
      sensor as that of −sign(command) through the loop, d₃ = c₃·G(3f) with c₃ real and
      positive against the command's phase, the same c₃ at every sensor and band. Fitted
      by least squares over them, cos arg c₃ is near +1 for friction; a gap, crossed when
      the gear's torque reverses rather than the velocity, puts it in the other
      half-plane (measured on the UR5, Panda and two-link twins, docs/validation.md).
      The test's own FRF, not the baseline's, is the path: the harmonic travels through
      the changed drive.

    Backlash if either says so (``even`` > :data:`EVEN_EXCESS`, or ``phase`` < 0), else
    friction.

    Parameters
    ----------
    harmonic_f : ndarray, shape (n_bands,)
    harmonics : ndarray, shape (n_sensors, n_bands, n_orders), complex
        The test's harmonics per unit command, the baseline's sensors in its order.
    baseline : Baseline
        Of the test's configuration, with ``harmonic_mean`` and ``harmonic_power``.
    orders : tuple of int
        The orders of ``harmonics``' last axis; must hold 1, 2 and 3.

    Returns
    -------
    HarmonicKind or None
        None if the baseline has no harmonics on these bands, or fewer than
        :data:`MIN_HARMONIC_BANDS` (sensor, band) pairs carry a third harmonic.
    """
    if baseline.harmonic_mean is None or baseline.harmonic_f is None \
            or baseline.harmonic_f.shape != np.shape(harmonic_f) \
            or not np.allclose(baseline.harmonic_f, harmonic_f):
        return None
    z = np.asarray(harmonics, dtype=complex)
    if z.shape != baseline.harmonic_mean.shape:
        return None
    f = np.asarray(harmonic_f, dtype=float)
    i1, i2, i3 = orders.index(1), orders.index(2), orders.index(3)
    d3 = z[..., i3] - baseline.harmonic_mean[..., i3]
    g3 = np.array([_interp_complex(3.0 * f, f, z[s, :, i1]) for s in range(z.shape[0])])
    ok = np.isfinite(d3) & np.isfinite(g3) & (np.abs(g3) > 0)
    if np.count_nonzero(ok) < MIN_HARMONIC_BANDS:
        return None
    # One source for every sensor and band: d3 = c3·G(3f), c3 by least squares.
    c3 = np.sum(np.conj(g3[ok]) * d3[ok]) / np.sum(np.abs(g3[ok]) ** 2)
    phase = float(np.cos(np.angle(c3))) if c3 != 0 else 0.0
    now = _log_power_ratios(harmonic_powers(z))
    healthy = np.mean([_log_power_ratios(p) for p in baseline.harmonic_power], axis=0)
    change = now - healthy
    even = float(change[i2] - change[i3])  # NaN (no evidence) without 2nd-order bands
    kind = "backlash" if (even > EVEN_EXCESS or phase < 0.0) else "friction"
    return HarmonicKind(kind, phase, even, int(np.count_nonzero(ok)))
