"""The two-link flexible arm of the thesis's test rig (§4.2, Fig. 4.13), small motions.

Generalised coordinates q (3 + 2·S, S = 3 shapes per link):

    0          θ1   shoulder angle (absolute; the direct-drive hub)
    1..S       a_i  link 1 bending, shapes (x/L1)^(i+1)
    S+1        θm   elbow motor rotor angle, relative to its housing on link 1's tip
    S+2        θ2   link 2 hub angle, relative to link 1's tip frame (gear output side)
    S+3..2S+2  b_i  link 2 bending, shapes (ξ/L2)^(i+1)

Three polynomial shapes per link make the first two bending modes of each link accurate
(the last Ritz mode of each link lies far above the band).

The mass matrix follows from the kinetic energy of the links (Gauss–Legendre quadrature of
the assumed-modes velocities), the elbow motor (housing mass and inertia, rotor inertia),
link 2's hub and the tip payload, linearised about the posture φ0 (elbow angle; link 2's
transverse direction is rotated by φ0 against link 1's). The links bend with stiffness
EI∫φ''φ''; structural damping is stiffness-proportional per link. The gear couples rotor and
hub: δ = θm/N − θ2, transmitted through a backlash of half-gap g with contact stiffness and
damping, and friction acts on the rotor (gear friction) and between the links (added elbow
friction) and on the shoulder. Everything nonlinear lives in the integrator
(:mod:`jointscope.sim.arm_kernel`); this module only builds matrices.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jointscope.errors import ConfigError
from jointscope.sim.elements import Friction

N_SHAPES = 3
N_DOF = 3 + 2 * N_SHAPES
THETA1 = 0
LINK1 = slice(1, 1 + N_SHAPES)
THETAM = 1 + N_SHAPES
THETA2 = 2 + N_SHAPES
LINK2 = slice(3 + N_SHAPES, 3 + 2 * N_SHAPES)
SENSORS = ("A", "B", "C", "D")


@dataclass(frozen=True)
class Link:
    """A uniform flexible link, clamped at its hub."""

    length: float  # [m]
    mass_per_length: float  # [kg/m]
    bending_stiffness: float  # EI [N·m²]
    damping_ratio: float = 0.03  # structural, Rayleigh: ≈ this ratio from 5 to 50 Hz


@dataclass(frozen=True)
class ShoulderDrive:
    """Direct-drive motor in velocity-command mode: τ = K (k_cmd·u − θ̇1), saturated."""

    inertia: float = 0.08  # hub + rotor [kg·m²]
    command_gain: float = 0.5  # k_cmd: commanded speed per volt [(rad/s)/V]
    velocity_gain: float = 30.0  # K [N·m·s/rad]
    torque_limit: float = 60.0  # [N·m]
    friction: Friction = field(default_factory=lambda: Friction(0.02, None, 0.01, 0.01))


@dataclass(frozen=True)
class ElbowDrive:
    """DC motor (Eqs. 3.57–3.60) behind a velocity servo amplifier, with a planetary gear.

    e_a = sat(K_amp (k_cmd·u − k_tach·θ̇m)); L di/dt + R i = e_a − K_b θ̇m; τ_m = K_i i.
    """

    inductance: float = 2e-3  # L_a [H]
    resistance: float = 2.0  # R_a [Ω]
    torque_constant: float = 0.05  # K_i [N·m/A]
    back_emf: float = 0.05  # K_b [V·s/rad]
    rotor_inertia: float = 4e-5  # J_m [kg·m²]
    amplifier_gain: float = 20.0  # K_amp [V/V]
    command_gain: float = 0.5  # k_cmd: commanded rotor speed per volt [(rad/s)/V]
    tach_gain: float = 0.025  # k_tach [V per rad/s]
    voltage_limit: float = 24.0  # [V]
    housing_mass: float = 0.8  # at link 1's tip [kg]
    housing_inertia: float = 0.004  # [kg·m²]
    gear_ratio: float = 20.0  # N: θ_out = θm / N
    backlash: float = 0.0  # half-gap g at the output [rad]; a healthy gear is engaged
    contact_stiffness: float = 2500.0  # [N·m/rad]
    contact_damping: float = 1.0  # [N·m·s/rad]
    gear_friction: Friction = field(default_factory=lambda: Friction(2e-4, None, 0.5, 2e-6))
    joint_friction: Friction = field(default_factory=Friction)  # added (string wraps)
    hub_inertia: float = 0.002  # link 2 hub [kg·m²]


@dataclass(frozen=True)
class Pid:
    """Discrete PID on a joint angle [rad] giving a command [V]."""

    kp: float
    ki: float
    kd: float


@dataclass(frozen=True)
class SensorChain:
    """Accelerometer → amplifier → 4th-order low-pass → 12-bit A/D → noise."""

    sensitivity: float = 1.02e-3  # [V per m/s²] (PCB 302A, ~10 mV/g)
    gain: float = 100.0  # amplifier × filter gain (thesis: 10 × 10)
    cutoff: float = 50.0  # [Hz], Butterworth, 24 dB/octave
    full_scale: float = 2.5  # A/D range ±[V]
    bits: int = 12
    noise: float = 2e-3  # RMS noise after the A/D [V]


@dataclass(frozen=True)
class ControllerSignals:
    """The controller's own signals as it reports them at the control rate.

    Encoders are quantised by ``ArmParams.encoder_counts``; joint velocities are the
    encoders' backward differences over one control period (as a drive computes them);
    motor efforts go through a current/torque sensor: noise, then a converter of ``bits``
    over ± the range.
    """

    torque_range: float = 60.0  # shoulder torque sensing range ±[N·m] (the drive's limit)
    current_range: float = 20.0  # elbow motor current sensing range ±[A]
    bits: int = 12
    torque_noise: float = 0.02  # RMS [N·m]
    current_noise: float = 0.01  # RMS [A]


@dataclass(frozen=True)
class ArmParams:
    """Everything physical about the rig. Defaults give resonances spread over 0–60 Hz."""

    link1: Link = field(default_factory=lambda: Link(0.7, 2.0, 100.0, 0.03))
    link2: Link = field(default_factory=lambda: Link(0.6, 1.0, 20.0, 0.03))
    payload: float = 0.2  # at link 2's tip [kg]
    shoulder: ShoulderDrive = field(default_factory=ShoulderDrive)
    elbow: ElbowDrive = field(default_factory=ElbowDrive)
    shoulder_pid: Pid = field(default_factory=lambda: Pid(12.0, 4.0, 0.2))
    elbow_pid: Pid = field(default_factory=lambda: Pid(120.0, 20.0, 1.0))
    sensors: SensorChain = field(default_factory=SensorChain)
    encoder_counts: int = 2**18  # per revolution; 0 for ideal encoders
    controller: ControllerSignals = field(default_factory=ControllerSignals)
    #: Sensor positions: (link, distance from the link's hub [m]).
    positions: tuple = (("link1", 0.1), ("link1", 0.65), ("link2", 0.05), ("link2", 0.6))

    def validate(self) -> None:
        """Raise ConfigError "<dotted key>' <problem>" (the caller adds the opening quote and
        its prefix) for an unphysical value."""
        for name in ("link1", "link2"):
            link = getattr(self, name)
            for key in ("length", "mass_per_length", "bending_stiffness"):
                if not getattr(link, key) > 0:
                    raise ConfigError(f"{name}.{key}' must be positive")
            if not 0 <= link.damping_ratio < 1:
                raise ConfigError(f"{name}.damping_ratio' must be in [0, 1)")
        if self.payload < 0:
            raise ConfigError("payload' must be >= 0")
        if self.encoder_counts < 0:
            raise ConfigError("encoder_counts' must be >= 0")
        c = self.controller
        for key in ("torque_range", "current_range", "bits"):
            if not getattr(c, key) > 0:
                raise ConfigError(f"controller.{key}' must be positive")
        for key in ("torque_noise", "current_noise"):
            if not getattr(c, key) >= 0:
                raise ConfigError(f"controller.{key}' must be >= 0")
        e = self.elbow
        for key in ("inductance", "resistance", "torque_constant", "rotor_inertia",
                    "gear_ratio", "contact_stiffness", "hub_inertia", "housing_mass"):
            if not getattr(e, key) > 0:
                raise ConfigError(f"elbow.{key}' must be positive")
        if e.backlash < 0:
            raise ConfigError("elbow.backlash' must be >= 0")
        if not self.shoulder.inertia > 0:
            raise ConfigError("shoulder.inertia' must be positive")
        for i, (link, x) in enumerate(self.positions):
            length = {"link1": self.link1.length, "link2": self.link2.length}.get(link)
            if length is None or not 0 <= x <= length:
                raise ConfigError(f"positions' entry {i} (sensor {SENSORS[i]}): {x} m is "
                                  f"not on {link}")


# --- assumed modes ------------------------------------------------------------------------

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(16)


def _shapes(x: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shapes (x/L)^p, p = 2..S+1, and their first and second derivatives, each (S, n)."""
    s = np.asarray(x, dtype=float) / length
    p = np.arange(2, 2 + N_SHAPES)[:, None]
    phi = s**p
    d1 = p * s ** (p - 1) / length
    d2 = p * (p - 1) * s ** (p - 2) / length**2
    return phi, d1, d2


def _quadrature(length: float) -> tuple[np.ndarray, np.ndarray]:
    return 0.5 * length * (_GAUSS_X + 1), 0.5 * length * _GAUSS_W


@dataclass(frozen=True, eq=False)
class ArmModel:
    """Matrices of the linearised structure at one posture.

    Attributes
    ----------
    M, K, C : ndarray, shape (n_dof, n_dof)
        Mass, stiffness (beams only; the gear acts through the backlash element) and
        structural damping.
    Minv : ndarray, shape (n_dof, n_dof)
    sensor_rows : ndarray, shape (4, n_dof)
        Tangential acceleration of sensors A–D = sensor_rows @ q̈ [m/s²].
    posture : float
        Elbow angle φ0 [rad].
    """

    params: ArmParams
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    Minv: np.ndarray
    sensor_rows: np.ndarray
    posture: float


def _unit(i: int) -> np.ndarray:
    u = np.zeros(N_DOF)
    u[i] = 1.0
    return u


def build_model(params: ArmParams, posture_deg: float = 0.0) -> ArmModel:
    """Mass, stiffness and damping matrices and the sensor rows at elbow angle φ0."""
    params.validate()
    l1, l2, e = params.link1, params.link2, params.elbow
    phi0 = np.deg2rad(posture_deg)
    M = np.zeros((N_DOF, N_DOF))

    def add(row: np.ndarray, weight: float) -> None:
        M[:, :] += weight * np.outer(row, row)

    # Link 1 points: transverse velocity x θ̇1 + ẇ1(x).
    x, w = _quadrature(l1.length)
    phi1, _, d2_1 = _shapes(x, l1.length)

    def link1_row(x_j: float, shape: np.ndarray) -> np.ndarray:
        row = np.zeros(N_DOF)
        row[THETA1] = x_j
        row[LINK1] = shape
        return row

    for j in range(x.size):
        add(link1_row(x[j], phi1[:, j]), l1.mass_per_length * w[j])
    tip_phi, tip_d1, _ = _shapes(np.array([l1.length]), l1.length)
    elbow_row = link1_row(l1.length, tip_phi[:, 0])  # transverse velocity at the tip
    psi1_row = link1_row(1.0, tip_d1[:, 0])  # rotation rate of link 1's tip frame
    omega2_row = psi1_row + _unit(THETA2)  # absolute rotation rate of link 2's hub frame
    add(elbow_row, e.housing_mass)
    add(psi1_row, e.housing_inertia)
    add(psi1_row + _unit(THETAM), e.rotor_inertia)
    add(omega2_row, e.hub_inertia)
    add(_unit(THETA1), params.shoulder.inertia)

    # Link 2 points: transverse cosφ0·U̇e + ξ Ω2 + ẇ2(ξ), axial sinφ0·U̇e.
    xi, w2 = _quadrature(l2.length)
    phi2, _, d2_2 = _shapes(xi, l2.length)

    def link2_row(xi_j: float, shape: np.ndarray) -> np.ndarray:
        row = np.cos(phi0) * elbow_row + xi_j * omega2_row
        row[LINK2] += shape
        return row

    for j in range(xi.size):
        add(link2_row(xi[j], phi2[:, j]), l2.mass_per_length * w2[j])
        add(np.sin(phi0) * elbow_row, l2.mass_per_length * w2[j])
    tip2_phi, _, _ = _shapes(np.array([l2.length]), l2.length)
    add(link2_row(l2.length, tip2_phi[:, 0]), params.payload)
    add(np.sin(phi0) * elbow_row, params.payload)

    K = np.zeros((N_DOF, N_DOF))
    K[LINK1, LINK1] = l1.bending_stiffness * (d2_1 * w) @ d2_1.T
    K[LINK2, LINK2] = l2.bending_stiffness * (d2_2 * w2) @ d2_2.T
    C = np.zeros((N_DOF, N_DOF))
    w_lo, w_hi = 2 * np.pi * 5.0, 2 * np.pi * 50.0
    for link, block in ((l1, LINK1), (l2, LINK2)):
        alpha = 2 * link.damping_ratio * w_lo * w_hi / (w_lo + w_hi)
        beta = 2 * link.damping_ratio / (w_lo + w_hi)
        C[block, block] = alpha * M[block, block] + beta * K[block, block]

    rows = []
    for link, pos in params.positions:
        if link == "link1":
            ph, _, _ = _shapes(np.array([pos]), l1.length)
            rows.append(link1_row(pos, ph[:, 0]))
        else:
            ph, _, _ = _shapes(np.array([pos]), l2.length)
            rows.append(link2_row(pos, ph[:, 0]))
    return ArmModel(params=params, M=M, K=K, C=C, Minv=np.linalg.inv(M),
                    sensor_rows=np.array(rows), posture=float(phi0))


def gear_stiffness_matrix(params: ArmParams) -> np.ndarray:
    """Stiffness of the engaged gear mesh per unit k, from k (θm/N − θ2)²: (n_dof, n_dof)."""
    n = params.elbow.gear_ratio
    r = np.zeros(N_DOF)
    r[THETAM] = 1.0 / n
    r[THETA2] = -1.0
    return np.outer(r, r)
