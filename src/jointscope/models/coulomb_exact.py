"""Exact steady state of the harmonically forced SDOF with Coulomb and viscous damping.

Den Hartog (1931): while the mass slides without sticking, m ẍ + c ẋ + k x = F sin(ωt) − R
holds over each half cycle of positive velocity (and + R over the negative one), a linear
ODE solved in closed form. The steady state is half-wave antisymmetric,
x(t + T/2) = −x(t), so it is found by asking that the half-cycle flow maps the turning point
(−X, 0) at phase φ to (X, 0). Valid while the motion does not stick (it holds near and above
resonance for the friction ratios of interest; :func:`den_hartog_amplitude` checks it).
"""

from __future__ import annotations

import numpy as np
from scipy import linalg, optimize

from jointscope.errors import SignalError


def _half_cycle(phase: float, amp: float, w: float, wn: float, zeta: float, m: float,
                force: float, friction: float, fraction: float = 1.0) -> np.ndarray:
    """State (x, v) after ``fraction`` of half a period from (−amp, 0) at forcing phase
    ``phase``, sliding with positive velocity."""
    # State-space with the forcing sin(ωt + phase) and the constant −R/m as extra states:
    # z = [x, v, sin, cos, 1]; the harmonic oscillator states make the input exact.
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 0] = -(wn**2)
    A[1, 1] = -2 * zeta * wn
    A[1, 2] = force / m
    A[1, 4] = -friction / m
    A[2, 3] = w  # d/dt sin = ω cos
    A[3, 2] = -w  # d/dt cos = −ω sin
    z0 = np.array([-amp, 0.0, np.sin(phase), np.cos(phase), 1.0])
    return (linalg.expm(A * (fraction * np.pi / w)) @ z0)[:2]


def den_hartog_amplitude(
    f: float, fn: float, zeta: float, m: float, force: float, friction: float
) -> float:
    """Steady-state displacement amplitude X [m] under F sin(2πf t), exactly.

    Parameters
    ----------
    f : float
        Forcing frequency [Hz].
    fn, zeta, m : float
        Natural frequency [Hz], viscous damping ratio (> 0 at resonance, where pure Coulomb
        damping cannot bound the motion for R/F < π/4), mass [kg].
    force, friction : float
        Forcing amplitude F and Coulomb friction force R [N].

    Raises
    ------
    SignalError
        If no non-sticking periodic solution exists at these parameters.
    """
    w = 2 * np.pi * f
    wn = 2 * np.pi * fn
    # Start from the describing-function estimate (Eq. 3.52).
    a = (w**2 - wn**2) ** 2 + (2 * zeta * wn * w) ** 2
    b = 16 * zeta * wn * w * friction / (m * np.pi)
    c = (4 * friction / (m * np.pi)) ** 2 - (force / m) ** 2
    amp0 = (-b + np.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a)
    if not amp0 > 0:
        raise SignalError("no motion: the friction holds the mass (R/F too large)")
    psi = np.arctan2(-(2 * zeta * wn * w * amp0 + 4 * friction / (m * np.pi)),
                     -(w**2 - wn**2) * amp0)
    # x = A sin(ωt + ψ) is at −A where ωt + ψ = −π/2: the forcing phase there is −π/2 − ψ.
    guess = np.array([-np.pi / 2 - psi, amp0])

    def residual(p):
        end = _half_cycle(p[0], p[1], w, wn, zeta, m, force, friction)
        return [end[0] / amp0 - p[1] / amp0, end[1] / (w * amp0)]

    sol = optimize.root(residual, guess, method="hybr", tol=1e-13)
    phase, amp = sol.x
    if not sol.success or amp <= 0:
        raise SignalError(f"no non-sticking steady state found: {sol.message}")
    # Check the assumption: the velocity keeps its sign over the half cycle.
    for s in np.linspace(0.02, 0.98, 49):
        if _half_cycle(phase, amp, w, wn, zeta, m, force, friction, s)[1] < 0:
            raise SignalError("the steady state sticks; the two-stop solution does not apply")
    return float(amp)
