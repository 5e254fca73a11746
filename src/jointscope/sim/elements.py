"""Joint-drive nonlinearities as reusable elements: friction and backlash.

Friction (Coulomb + viscous + Stribeck) with true sticking. In sliding, the force opposes the
velocity v with magnitude F_c + (F_s − F_c)·exp(−(v/v_s)²) + b|v|. Sticking follows the
time-stepping rule of Karnopp's model: a step that would end with the velocity at or
through zero ends at exactly zero if the force needed to hold it there is within the static
limit F_s; the velocity is then exactly zero over finite intervals, not merely small.
:func:`friction_step` applies the rule to a coupled linear system with friction at several
joints (the compiled kernels of the two-link and the serial twins).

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


@njit(cache=True)
def friction_step(x_free, Gf, n, dofs, fric, x_prev, v_prev, phi, stick, x_new):
    """One physics step of a coupled system with friction at several joints, with true
    sticking (Karnopp's rule for a coupled system).

    The linear part has already advanced the state to ``x_free`` (every input but friction
    held over the step); friction enters as held generalised forces through Γ's columns.
    Joints already sliding get their sliding friction; joints at rest, or whose sliding
    would reverse within the step, get the friction that makes their velocity end at
    exactly zero — a small linear system through Γ's columns — as long as it stays within
    the break-away level, else they slide.

    Parameters
    ----------
    x_free : ndarray, shape (n_x,)
        The state after the step without friction.
    Gf : ndarray, shape (n_x, n_f)
        Γ's columns of the friction joints' generalised forces.
    n : int
        Offset of the velocities in the state: joint d's velocity is ``x[n + d]``.
    dofs : ndarray of int64, shape (n_f,)
        The friction joints' coordinates.
    fric : ndarray, shape (n_f, 4)
        Per joint [F_c, F_s, v_s, b] (:meth:`Friction.params`); the viscous part b is in the
        linear dynamics, the nonlinear input of joint j is φ_j = F_j + b_j v_j.
    x_prev : ndarray, shape (n_x,)
        The state before the step.
    v_prev : ndarray
        The coordinates' velocities before the step, indexed by dof.
    phi : ndarray, shape (n_f,)
        Written: the friction inputs of the step.
    stick : ndarray of bool, shape (n_f,)
        Written: the joints held at rest at the step's end.
    x_new : ndarray, shape (n_x,)
        Written: the state after the step.
    """
    n_x = x_free.size
    n_f = dofs.size
    active = False
    for j in range(n_f):
        d = dofs[j]
        stick[j] = False
        phi[j] = 0.0
        if fric[j, 0] == 0.0 and fric[j, 1] == 0.0:
            continue  # viscous only: all of it is linear
        active = True
        if v_prev[d] != 0.0:
            phi[j] = sliding_friction(v_prev[d], fric[j, 0], fric[j, 1], fric[j, 2],
                                      fric[j, 3]) + fric[j, 3] * v_prev[d]
        else:
            stick[j] = True
    for i in range(n_x):
        x_new[i] = x_free[i]
    if not active:
        return
    A = np.empty((n_f, n_f))
    rhs = np.empty(n_f)
    idx = np.empty(n_f, np.int64)
    for _ in range(2 * n_f + 2):
        for i in range(n_x):
            x_new[i] = x_free[i]
        for j in range(n_f):
            if not stick[j] and phi[j] != 0.0:
                for i in range(n_x):
                    x_new[i] += Gf[i, j] * phi[j]
        n_s = 0
        for j in range(n_f):
            if stick[j]:
                idx[n_s] = j
                n_s += 1
        if n_s > 0:
            for a in range(n_s):
                rhs[a] = -x_new[n + dofs[idx[a]]]
                for b in range(n_s):
                    A[a, b] = Gf[n + dofs[idx[a]], idx[b]]
            sol = np.linalg.solve(A[:n_s, :n_s], rhs[:n_s])
            for a in range(n_s):
                phi[idx[a]] = sol[a]
                for i in range(n_x):
                    x_new[i] += Gf[i, idx[a]] * sol[a]
        changed = False
        for j in range(n_f):
            d = dofs[j]
            if stick[j]:
                force = phi[j] - fric[j, 3] * v_prev[d]
                if abs(force) > fric[j, 1]:
                    # Cannot hold: slides against the direction it is being pushed.
                    stick[j] = False
                    phi[j] = -np.sign(force) * fric[j, 0]
                    changed = True
            elif phi[j] != 0.0 and v_prev[d] != 0.0 and x_new[n + d] * v_prev[d] < 0.0:
                # Sliding would reverse within the step: the joint stops (or sticks).
                stick[j] = True
                changed = True
        if not changed:
            break
    for j in range(n_f):
        if stick[j]:
            x_new[n + dofs[j]] = 0.0  # exactly, not to round-off
            if v_prev[dofs[j]] == 0.0:
                x_new[dofs[j]] = x_prev[dofs[j]]  # stuck through the whole step: no motion
