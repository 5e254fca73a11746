"""Joint-drive nonlinearities as reusable elements: friction and backlash.

Friction (Coulomb + viscous + Stribeck) with true sticking. In sliding, the force opposes the
velocity v with magnitude F_c + (F_s − F_c)·exp(−(v/v_s)²) + b|v|. Sticking follows the
time-stepping rule of Karnopp's model: a step that would end with the velocity at or
through zero ends at exactly zero if the force needed to hold it there is within the static
limit F_s; the velocity is then exactly zero over finite intervals, not merely small.

Backlash: a dead zone of half-width g between the driving and the driven side, with contact
stiffness k and damping c once closed; contact can only push (no adhesive pull from the
damper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jointscope.errors import ConfigError
from jointscope.sim._jit import njit


@dataclass(frozen=True)
class Friction:
    """Friction law of one joint.

    Attributes
    ----------
    coulomb : float
        Kinetic (Coulomb) level F_c [N or N·m].
    static : float or None
        Break-away level F_s >= F_c (default: F_c).
    stribeck_velocity : float
        v_s [m/s or rad/s] over which the level falls from F_s to F_c (> 0).
    viscous : float
        b [N·s/m or N·m·s/rad].
    """

    coulomb: float = 0.0
    static: float | None = None
    stribeck_velocity: float = 0.01
    viscous: float = 0.0

    def __post_init__(self) -> None:
        if self.coulomb < 0 or self.viscous < 0:
            raise ConfigError("friction levels must be >= 0")
        if self.static is not None and self.static < self.coulomb:
            raise ConfigError("static friction must be at least the Coulomb level")
        if not self.stribeck_velocity > 0:
            raise ConfigError("stribeck_velocity must be positive")

    @property
    def break_away(self) -> float:
        return self.coulomb if self.static is None else self.static

    def params(self) -> np.ndarray:
        """[F_c, F_s, v_s, b] for the compiled kernels."""
        return np.array([self.coulomb, self.break_away, self.stribeck_velocity, self.viscous])


@njit(cache=True)
def sliding_friction(v: float, fc: float, fs: float, vs: float, b: float) -> float:
    """Friction force in sliding at velocity v != 0 (opposes v; sign included)."""
    level = fc + (fs - fc) * np.exp(-((v / vs) ** 2))
    return -np.sign(v) * level - b * v


@njit(cache=True)
def stick_slip_step(
    v: float, force: float, mass: float, dt: float, fc: float, fs: float, vs: float, b: float
) -> tuple[float, float]:
    """One velocity update of a body with friction: returns (v_new, friction force).

    ``force`` is every force on the body but friction, ``mass`` its (effective) mass.
    """
    v_free = v + dt * force / mass
    if v != 0.0:
        f_slide = sliding_friction(v, fc, fs, vs, b)
        v_new = v + dt * (force + f_slide) / mass
        if v_new * v > 0.0:
            return v_new, f_slide
    # At rest, or the velocity would reach or cross zero within the step: can friction
    # hold it at zero? The force needed is the one that cancels the free update.
    hold = -mass * v_free / dt
    if abs(hold) <= fs:
        return 0.0, hold
    direction = np.sign(v_free)
    f_slide = -direction * fc - b * v
    return v + dt * (force + f_slide) / mass, f_slide


@njit(cache=True)
def backlash_force(delta: float, rate: float, half_gap: float, k: float, c: float) -> float:
    """Transmitted force of a backlash: 0 inside the gap |δ| <= g, else k(δ ∓ g) + c·δ̇,
    limited so that contact only pushes. Without a gap (g = 0) the mesh is an ordinary
    spring and damper, both ways."""
    if half_gap == 0.0:
        return k * delta + c * rate
    if delta > half_gap:
        return max(k * (delta - half_gap) + c * rate, 0.0)
    if delta < -half_gap:
        return min(k * (delta + half_gap) + c * rate, 0.0)
    return 0.0
