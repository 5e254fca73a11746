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
as 1/A, backlash's as δ/A) needs tests at two amplitudes, which the benchmark's visits do
not have; it is not used. Evaluated on the two-link twin's and the UR5's and Panda's
fleets (docs/validation.md, ``benchmarks/kind_rule.py``): right in 80 %, 68 % and 39 % of
the fault visits — far weaker than a model's signature library, and on the Panda no better
than chance. The engine does not use it (a robot without a library gets no kind).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
        ok = (weight[s] >= MIN_COHERENCE) & (f > MIN_FREQUENCY) & np.isfinite(d[s]) \
            & np.isfinite(log_mag_mean[s])
        if ok.sum() < 8:
            continue
        lg = np.where(ok, log_mag_mean[s], np.nan)
        mag = np.exp(np.nan_to_num(log_mag_mean[s], nan=-np.inf))
        peak = float(np.max(mag[ok]))
        slope = np.gradient(np.nan_to_num(lg, nan=float(np.nanmean(lg))), lf)
        near = (mag / peak) ** 2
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
