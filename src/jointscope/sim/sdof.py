"""Single-degree-of-freedom oscillator with friction under arbitrary forcing.

m ẍ + c ẋ + k x + F_friction = F(t), integrated at a fixed step by semi-implicit
(symplectic) Euler with the stick-slip rule of :mod:`jointscope.sim.elements`. A reference
for the describing function (`models.coulomb_sdof_frf`) and the exact Den Hartog solution
(`models.den_hartog_amplitude`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jointscope.errors import ConfigError
from jointscope.sim._jit import njit, warn_if_slow
from jointscope.sim.elements import Friction, stick_slip_step


@dataclass(frozen=True, eq=False)
class SdofResult:
    """Time histories at every step: t [s], x [m], v [m/s], friction force [N]."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    friction: np.ndarray

    @property
    def stuck(self) -> np.ndarray:
        """True where the mass is held: velocity exactly zero."""
        return self.v == 0.0


@njit(cache=True)
def _integrate(force, dt, m, c, k, fp, x0, v0, x, v, fr):
    xi, vi = x0, v0
    for n in range(force.size):
        other = force[n] - k * xi - c * vi
        vi, f = stick_slip_step(vi, other, m, dt, fp[0], fp[1], fp[2], fp[3])
        xi = xi + dt * vi
        x[n] = xi
        v[n] = vi
        fr[n] = f


def simulate_sdof(
    force: np.ndarray,
    dt: float,
    *,
    m: float = 1.0,
    fn: float = 10.0,
    zeta: float = 0.0,
    friction: Friction | None = None,
    x0: float = 0.0,
    v0: float = 0.0,
) -> SdofResult:
    """Integrate the friction SDOF under the force samples ``force`` (one per step).

    Parameters
    ----------
    force : ndarray, shape (n_steps,)
        Applied force [N] at t = (n + 1)·dt, n = 0..n_steps−1 (held over the step).
    dt : float
        Step [s]; keep it below ~1/200 of the natural period for 1 % accuracy.
    m, fn, zeta : float
        Mass [kg], natural frequency [Hz], viscous damping ratio.
    friction : Friction
        Friction law (default: none).
    x0, v0 : float
        Initial state.
    """
    force = np.ascontiguousarray(force, dtype=float)
    if force.ndim != 1:
        raise ConfigError("force must be a 1-D array of samples")
    if not (dt > 0 and m > 0 and fn > 0 and zeta >= 0):
        raise ConfigError("need dt > 0, m > 0, fn > 0 and zeta >= 0")
    warn_if_slow()
    wn = 2 * np.pi * fn
    fp = (friction or Friction()).params()
    n = force.size
    x, v, fr = np.empty(n), np.empty(n), np.empty(n)
    _integrate(force, dt, m, 2 * zeta * wn * m, m * wn**2, fp, x0, v0, x, v, fr)
    return SdofResult(t=dt * np.arange(1, n + 1), x=x, v=v, friction=fr)
