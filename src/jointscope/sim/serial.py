"""The twin of any serial robot: its linear model at a posture, and the same model in time.

From a :class:`~jointscope.sim.urdf.SerialRobot` (URDF chain + drives + sensor sites):

**Mechanics.** Each joint is a motor–gear–link pair. Coordinates p = [q (n link angles),
θ (n motor angles seen at the joint, θ_motor/N)], small motions about the posture q0 at
rest. The link side is the rigid-body chain linearised at q0: mass matrix M_l(q0) (Pinocchio's
CRBA) and gravity stiffness G = ∂g/∂q (``computeGeneralizedGravityDerivatives``; at rest
the Coriolis terms vanish to first order). Each motor adds its reflected inertia J_m·N² on
θ. The gear is a spring k and damper c on θ − q, with a backlash of half-gap g; viscous
friction acts on θ. So

    M = [[M_l, 0], [0, diag(J_m N²)]],  K = [[G + K_g, −K_g], [−K_g, K_g]],
    C = [[C_g, −C_g], [−C_g, C_g + B_v]]

(the motor's rotor is a spinning point on the previous link: its gyroscopic coupling and
the reaction torque on its housing are left out, as in Spong's flexible-joint model; a
URDF's link masses normally include the motors).

**Control** (continuous: drive loops run at kilohertz, far above the band). Every joint has a
PI loop on its motor speed, τ = kv·e + ki·∫e, e = ω_ref − θ̇. The excited joint's ω_ref is
the velocity command u [rad/s of the joint]; every other joint is held by its position loop,
ω_ref = kp·(0 − θ) (the encoder is on the motor). The excited joint's integrator makes its
angle follow ∫u: a pole at s = 0 that the model's :meth:`SerialModel.poles` leaves out.

**Sensors.** An accelerometer measures the specific force along its axis a (link frame):
y = aᵀ(J_lin q̈) − aᵀ[g_s]× J_ang q, with the sensor frame's Jacobians (Pinocchio,
``computeFrameJacobian``, LOCAL) and g_s gravity in the sensor frame — the second term is
the link's tilt against gravity, which a real accelerometer sees below a few hertz.

:meth:`SerialModel.frf` is the FRF from the velocity command to each sensor's acceleration
[(m/s²)/(rad/s)]; :meth:`SerialModel.sampled_frf` that of the sampled-data test (command held
over each control period, sensors through their 4th-order low-pass, sampled) [V/(rad/s)],
which the time-domain twin reproduces exactly without nonlinearities.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np
from scipy import linalg as sp_linalg
from scipy import signal as sp_signal

from jointscope.errors import ConfigError
from jointscope.recording import Channel, Recording
from jointscope.sim._jit import njit, warn_if_slow
from jointscope.sim.arm import ArmParams, SensorChain
from jointscope.sim.elements import Friction, backlash_force, friction_step
from jointscope.sim.twin import ad_convert
from jointscope.sim.urdf import SerialRobot


@dataclass(frozen=True, eq=False)
class SerialModel:
    """A serial robot linearised at one posture.

    Attributes
    ----------
    robot : SerialRobot
    posture : ndarray, shape (n,)
        Joint angles q0 [rad].
    M, K, C : ndarray, shape (2n, 2n)
        Mass, stiffness and damping of p = [q, θ] (links, then motors at the joint).
    M_links : ndarray, shape (n, n)
        The link side's mass matrix M_l(q0) [kg·m²].
    G : ndarray, shape (n, n)
        Gravity stiffness ∂g/∂q at q0 [N·m/rad].
    gravity : ndarray, shape (n,)
        Static joint torques g(q0) that hold the robot [N·m].
    sensor_acc, sensor_tilt : ndarray, shape (n_sensors, n)
        A sensor's specific force along its axis is sensor_acc @ q̈ + sensor_tilt @ q [m/s²].
    """

    robot: SerialRobot
    posture: np.ndarray
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    M_links: np.ndarray
    G: np.ndarray
    gravity: np.ndarray
    sensor_acc: np.ndarray
    sensor_tilt: np.ndarray

    @property
    def n(self) -> int:
        return self.robot.chain.n

    @property
    def sensor_names(self) -> list[str]:
        return [s.name for s in self.robot.sites]

    def joint(self, joint: str | int) -> int:
        """A joint's index in the chain from its name (or the index itself)."""
        if isinstance(joint, int | np.integer):
            if not 0 <= joint < self.n:
                raise ConfigError(f"joint index {joint} out of range 0..{self.n - 1}")
            return int(joint)
        return self.robot.joint_index(joint)

    def natural_frequencies(self, motors: str = "locked") -> np.ndarray:
        """Undamped natural frequencies [Hz], ascending, from the state matrix.

        ``motors="locked"``: the links on their gears with every motor held still —
        M_l q̈ + (G + K_g) q = 0, n modes (the resonances a stiff motor loop leaves).
        ``"free"``: the whole mechanism without control, 2n modes; a mode without positive
        stiffness (a free joint, or one gravity would topple) has frequency 0.
        """
        if motors == "locked":
            n = self.n
            M, K = self.M[:n, :n], self.K[:n, :n]
        elif motors == "free":
            M, K = self.M, self.K
        else:
            raise ConfigError(f"motors must be 'locked' or 'free', got {motors!r}")
        m = M.shape[0]
        A = np.zeros((2 * m, 2 * m))
        A[:m, m:] = np.eye(m)
        A[m:, :m] = -np.linalg.solve(M, K)
        lam = np.linalg.eigvals(A)  # ±jω pairs (or ±σ for negative stiffness)
        w2 = np.sort(-(lam**2).real)[::2]  # each pair once
        return np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)

    def system(self, excited: str | int) -> LinearSystem:
        """The closed loop with ``excited`` under velocity command, the others held."""
        return _closed_loop(self, self.joint(excited))

    def poles(self, excited: str | int) -> np.ndarray:
        """Closed-loop poles [rad/s] without the excited joint's command integrator."""
        return self.system(excited).poles()

    def check_stability(self, excited: str | int) -> float:
        """The largest real part of the closed-loop poles [1/s]; ConfigError if ≥ 0."""
        e = self.joint(excited)
        top = float(np.max(self.poles(e).real))
        if not top < 0:
            raise ConfigError(
                f"robot {self.robot.spec.id!r}: with {self.robot.joint_names[e]!r} excited the "
                f"closed loop is unstable (pole real part {top:.4g} 1/s); lower the loop gains "
                f"kp/kv/ki in the drive file")
        return top

    def modes(self, excited: str | int) -> tuple[np.ndarray, np.ndarray]:
        """Closed-loop modes: natural frequencies [Hz] and damping ratios, ascending, of the
        oscillatory poles (one of each conjugate pair)."""
        lam = self.poles(excited)
        lam = lam[lam.imag > 0]
        order = np.argsort(np.abs(lam))
        lam = lam[order]
        return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)

    def frf(self, excited: str | int, f: Sequence[float]) -> np.ndarray:
        """FRF from the velocity command [rad/s] to each sensor's acceleration [m/s²].

        Returns
        -------
        ndarray, shape (n_sensors, n_freq), complex
            Inertance-like [(m/s²)/(rad/s)]; the line at f = 0 (where the excited joint's
            angle integrates the command) is 0.
        """
        sys = self.system(excited)
        f = np.asarray(f, dtype=float)
        ns = len(self.robot.sites)
        C, D = sys.C[:ns], sys.D[:ns]
        out = np.zeros((ns, f.size), complex)
        eye = np.eye(sys.A.shape[0])
        for k, fk in enumerate(f):
            if fk > 0:
                out[:, k] = C @ np.linalg.solve(2j * np.pi * fk * eye - sys.A, sys.B) + D
        return out

    def sampled_frf(self, excited: str | int, f: Sequence[float], sample_rate: float,
                    sensors: SensorChain | None = None) -> np.ndarray:
        """FRF of the sampled-data test: the command held over each control period, each
        sensor through its chain (sensitivity × gain, 4th-order low-pass), sampled.

        Returns
        -------
        ndarray, shape (n_sensors, n_freq), complex
            [V/(rad/s)] at z = exp(j2πf/fs); the line at f = 0 is 0.
        """
        Ad, Bd, Cd = self.discrete(excited, sample_rate, sensors)
        f = np.asarray(f, dtype=float)
        z = np.exp(2j * np.pi * f / sample_rate)
        out = np.zeros((Cd.shape[0], f.size), complex)
        eye = np.eye(Ad.shape[0])
        for k, zk in enumerate(z):
            if f[k] > 0:
                out[:, k] = Cd @ np.linalg.solve(zk * eye - Ad, Bd[:, 0])
        return out

    def sampled_controller_frf(self, excited: str | int, f: Sequence[float],
                               sample_rate: float) -> dict[str, np.ndarray]:
        """FRFs of the sampled-data test to the controller's own signals (no quantisation,
        noise or converter), as :func:`to_recording` names its channels.

        Returns
        -------
        dict of str to ndarray, shape (n_joints, n_freq), complex
            ``"enc"``: each joint's encoder angle (motor angle at the joint) [rad/(rad/s)];
            ``"vel"``: its backward difference × fs [(rad/s)/(rad/s)]; ``"tau"``: each
            motor's torque in joint units [(N·m)/(rad/s)]. The line at f = 0 is 0.
        """
        sys = self.system(excited)
        Ad, Bd = zoh(sys.A, sys.B[:, None], 1.0 / sample_rate)
        n, ns = self.n, sys.n_sensors
        C = np.vstack([sys.C[ns + n: ns + 2 * n], sys.C[ns + 2 * n:]])
        D = np.concatenate([sys.D[ns + n: ns + 2 * n], sys.D[ns + 2 * n:]])
        f = np.asarray(f, dtype=float)
        z = np.exp(2j * np.pi * f / sample_rate)
        out = np.zeros((2 * n, f.size), complex)
        eye = np.eye(Ad.shape[0])
        for k, zk in enumerate(z):
            if f[k] > 0:
                out[:, k] = C @ np.linalg.solve(zk * eye - Ad, Bd[:, 0]) + D
        diff = (1 - 1 / np.where(f > 0, z, 1)) * sample_rate
        return {"enc": out[:n], "vel": out[:n] * diff, "tau": out[n:]}

    def discrete(self, excited: str | int, sample_rate: float,
                 sensors: SensorChain | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ZOH discretisation at the control rate of the closed loop with sensor filters:
        (Ad, Bd[:, :1] for the command, C of the filtered sensor volts)."""
        sys = self.system(excited).with_sensors(sensors or SensorChain())
        Ad, Bd = zoh(sys.A, sys.B[:, None], 1.0 / sample_rate)
        return Ad, Bd, sys.C_volts


@dataclass(frozen=True, eq=False)
class LinearSystem:
    """ẋ = A x + B u + F f, outputs y = C x + D u + D_f f.

    State x = [p (2n), ṗ (2n), z (n velocity-loop integrals)] — with :meth:`with_sensors`
    followed by the sensor filters' states. Inputs: u the excited joint's velocity command
    [rad/s]; f generalised forces on p [N·m] (the time-domain twin feeds the nonlinear
    remainder through them). Outputs: the sensors' specific force along their axes [m/s²]
    (n_sensors), link angles q, motor angles θ (at the joint), motor torques τ (joint
    units), each n.
    """

    A: np.ndarray
    B: np.ndarray  # (n_x,)
    F: np.ndarray  # (n_x, 2n)
    C: np.ndarray
    D: np.ndarray  # (n_y,)
    D_f: np.ndarray  # (n_y, 2n)
    n: int
    excited: int
    n_sensors: int
    #: Volts of the filtered sensors (set by :meth:`with_sensors`): (n_sensors, n_x).
    C_volts: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def poles(self) -> np.ndarray:
        """Eigenvalues of A without the excited joint's command integrator.

        With w = z_e + θ_e (the integral of the command), ẇ = u: in the coordinates that
        have w, A is block triangular with a zero row for w, so its eigenvalues are 0 and
        those of the rest.
        """
        n, e = self.n, self.excited
        i_w, i_th = 4 * n + e, n + e
        T = np.eye(self.A.shape[0])
        T[i_w, i_th] = 1.0
        Tinv = np.eye(self.A.shape[0])
        Tinv[i_w, i_th] = -1.0
        At = T @ self.A @ Tinv
        keep = np.arange(self.A.shape[0]) != i_w
        return np.linalg.eigvals(At[np.ix_(keep, keep)])

    def with_sensors(self, chain: SensorChain) -> LinearSystem:
        """The system with each sensor through sensitivity × gain and the 4th-order analog
        Butterworth low-pass of ``chain``; ``C_volts`` reads the filter outputs."""
        z, p, k = sp_signal.butter(4, 2 * np.pi * chain.cutoff, analog=True, output="zpk")
        Af, Bf, Cf, _ = sp_signal.zpk2ss(z, p, k)
        nf, ns, nx = Af.shape[0], self.n_sensors, self.A.shape[0]
        scale = chain.sensitivity * chain.gain
        n_big = nx + ns * nf
        A = np.zeros((n_big, n_big))
        A[:nx, :nx] = self.A
        B = np.zeros(n_big)
        B[:nx] = self.B
        F = np.zeros((n_big, self.F.shape[1]))
        F[:nx] = self.F
        C_volts = np.zeros((ns, n_big))
        for s in range(ns):
            blk = slice(nx + s * nf, nx + (s + 1) * nf)
            A[blk, blk] = Af
            A[blk, :nx] = scale * np.outer(Bf[:, 0], self.C[s])
            B[blk] = scale * Bf[:, 0] * self.D[s]
            F[blk] = scale * np.outer(Bf[:, 0], self.D_f[s])
            C_volts[s, blk] = Cf[0]
        C = np.zeros((self.C.shape[0], n_big))
        C[:, :nx] = self.C
        return LinearSystem(A=A, B=B, F=F, C=C, D=self.D, D_f=self.D_f, n=self.n,
                            excited=self.excited, n_sensors=ns, C_volts=C_volts)


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation for inputs held over h: (e^{Ah}, ∫₀ʰ e^{As} ds B)."""
    nx, nu = A.shape[0], B.shape[1]
    big = np.zeros((nx + nu, nx + nu))
    big[:nx, :nx] = A * h
    big[:nx, nx:] = B * h
    E = sp_linalg.expm(big)
    return E[:nx, :nx], E[:nx, nx:]


def build_model(robot: SerialRobot, posture: Sequence[float] | None = None) -> SerialModel:
    """The robot linearised at ``posture`` (joint angles [rad]; default: the drive file's
    reference posture). ConfigError for a posture outside the joint limits."""
    chain = robot.chain
    q0 = chain.check_posture(robot.posture if posture is None else posture)
    n = chain.n
    M_l = chain.mass_matrix(q0)
    G = chain.gravity_stiffness(q0)
    g0 = chain.gravity(q0)
    kg = np.array([d.gear_stiffness for d in robot.drives])
    cg = np.array([d.gear_damping for d in robot.drives])
    jr = np.array([d.reflected_inertia for d in robot.drives])
    bv = np.array([d.viscous_friction for d in robot.drives])
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = M_l
    M[n:, n:] = np.diag(jr)
    K = np.block([[G + np.diag(kg), -np.diag(kg)], [-np.diag(kg), np.diag(kg)]])
    C = np.block([[np.diag(cg), -np.diag(cg)], [-np.diag(cg), np.diag(cg + bv)]])
    g_world = np.array(chain.model.gravity.linear)
    acc, tilt = [], []
    for site in robot.sites:
        J_lin, J_ang, R = chain.point_jacobian(site.link, site.offset, q0)
        a = site.unit_axis
        g_s = R.T @ g_world
        acc.append(a @ J_lin)
        tilt.append(-a @ (_skew(g_s) @ J_ang))
    return SerialModel(robot=robot, posture=q0, M=M, K=K, C=C, M_links=M_l, G=G, gravity=g0,
                       sensor_acc=np.array(acc), sensor_tilt=np.array(tilt))


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _closed_loop(model: SerialModel, e: int) -> LinearSystem:
    n, N = model.n, 2 * model.n
    drives = model.robot.drives
    kp = np.array([d.kp for d in drives])
    kv = np.array([d.kv for d in drives])
    ki = np.array([d.ki for d in drives])
    held = np.ones(n, bool)
    held[e] = False
    # Motor torques τ = Tp p + Tv ṗ + Tz z + Tu u; integrals ż = Zp p + Zv ṗ + Zu u.
    Tp, Tv, Tz, Tu = np.zeros((n, N)), np.zeros((n, N)), np.diag(ki), np.zeros(n)
    Zp, Zv, Zu = np.zeros((n, N)), np.zeros((n, N)), np.zeros(n)
    for i in range(n):
        Tv[i, n + i] = -kv[i]
        Zv[i, n + i] = -1.0
        if held[i]:
            Tp[i, n + i] = -kv[i] * kp[i]
            Zp[i, n + i] = -kp[i]
    Tu[e] = kv[e]
    Zu[e] = 1.0
    S = np.zeros((N, n))
    S[n:] = np.eye(n)  # the motor torque acts on θ
    Minv = np.linalg.inv(model.M)
    nx = 2 * N + n
    iv, iz = slice(N, 2 * N), slice(2 * N, nx)
    # Accelerations p̈ = acc_x x + acc_u u + Minv f.
    acc_x = np.hstack([Minv @ (-model.K + S @ Tp), Minv @ (-model.C + S @ Tv), Minv @ S @ Tz])
    acc_u = Minv @ S @ Tu
    A = np.zeros((nx, nx))
    A[:N, N:2 * N] = np.eye(N)
    A[iv] = acc_x
    A[iz] = np.hstack([Zp, Zv, np.zeros((n, n))])
    B = np.zeros(nx)
    B[iv] = acc_u
    B[iz] = Zu
    F = np.zeros((nx, N))
    F[iv] = Minv
    # Outputs: sensors, q, θ, τ.
    ns = model.sensor_acc.shape[0]
    rows = np.zeros((ns, N))
    rows[:, :n] = model.sensor_acc
    tilt = np.zeros((ns, nx))
    tilt[:, :n] = model.sensor_tilt
    C = np.vstack([rows @ acc_x + tilt,
                   np.eye(n, nx),
                   np.eye(n, nx, n),
                   np.hstack([Tp, Tv, Tz])])
    D = np.concatenate([rows @ acc_u, np.zeros(2 * n), Tu])
    D_f = np.vstack([rows @ Minv, np.zeros((3 * n, N))])
    return LinearSystem(A=A, B=B, F=F, C=C, D=D, D_f=D_f, n=n, excited=e, n_sensors=ns)


# --- the time-domain twin -------------------------------------------------------------------


@dataclass(frozen=True)
class Faults:
    """Changes to a robot's drives for one test, by joint name.

    joint_friction : added friction across the joint (link side, relative to the previous
        link — the thesis's brake lever or string wraps), on top of the drive's own friction
        at the gear input.
    backlash : the gear's half-gap [rad] instead of the drive file's.
    """

    joint_friction: Mapping[str, Friction] = field(default_factory=dict)
    backlash: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class SerialRaw:
    """One test's outputs at the control ticks, before the A/D converter."""

    command: np.ndarray  # (n,) velocity command [rad/s]
    sensors: np.ndarray  # (n_sensors, n) filtered sensor volts [V]
    encoders: np.ndarray  # (n_joints, n) motor angles at the joint, quantised [rad]
    torques: np.ndarray  # (n_joints, n) motor torques in joint units, absolute [N·m]


def run_test(model: SerialModel, excited: str | int, command: Sequence[float], *,
             sample_rate: float = 125.0, substeps: int = 32,
             sensors: SensorChain | None = None, faults: Faults | None = None,
             nonlinear: bool = True, encoder_counts: int = 2**17) -> SerialRaw:
    """Integrate one test: ``command`` [rad/s], one sample per control tick, held over it.

    The linear part (mechanics, gear mesh engaged, viscous friction, loops, sensor filters)
    is advanced exactly by its ZOH discretisation at the physics step (the control period /
    ``substeps``); the nonlinear remainder enters as generalised forces held over the step:
    each gear's backlash (of half-gap g, preloaded by the static gravity torque: the mesh
    rests on the loaded flank) minus the engaged mesh, each motor's torque saturation, and
    the friction beyond its viscous part, with true sticking (the coupled Karnopp rule of
    :mod:`jointscope.sim.arm_kernel`), at the gear input and across the joint.
    ``nonlinear=False`` drops all three: the result is then the linear model's to round-off.
    ``encoder_counts`` per motor revolution (0: ideal).
    """
    warn_if_slow()
    e = model.joint(excited)
    if not sample_rate > 0:
        raise ConfigError("'sample_rate' must be positive")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ConfigError("'substeps' must be a positive integer")
    faults = faults or Faults()
    names = model.robot.joint_names
    for key in (*faults.joint_friction, *faults.backlash):
        model.joint(key)  # an unknown joint is an error
    chain = sensors or SensorChain()
    sys = model.system(e).with_sensors(chain)
    n = model.n
    T = 1.0 / sample_rate
    Phi, Gam = zoh(sys.A, np.column_stack([sys.B, sys.F]), T / substeps)
    drives = model.robot.drives
    tau0 = model.gravity.copy()  # the gears and motors carry the static gravity torques
    limit = np.array([d.torque_limit for d in drives])
    over = np.abs(tau0) > limit
    if over.any():
        i = int(np.argmax(over))
        raise ConfigError(f"posture: joint {names[i]!r} needs {abs(tau0[i]):.4g} N·m to hold "
                          f"against gravity, more than its torque limit {limit[i]:.4g} N·m")
    k = np.array([d.gear_stiffness for d in drives])
    c = np.array([d.gear_damping for d in drives])
    gap = np.array([float(faults.backlash.get(j, d.backlash)) for j, d in zip(names, drives,
                                                                               strict=True)])
    if (gap < 0).any():
        raise ConfigError("backlash half-gaps must be >= 0")
    # The mesh's static deflection: on the loaded flank (centred in the gap without load).
    delta0 = tau0 / k + np.sign(tau0) * gap
    dofs, fric = [], []
    for i, d in enumerate(drives):
        dofs.append(n + i)
        fric.append([d.coulomb_friction, d.break_away, d.stribeck_velocity,
                     d.viscous_friction])
    for j, fr in faults.joint_friction.items():
        dofs.append(model.joint(j))
        fric.append(fr.params())
    fric_arr = np.array(fric, dtype=float)
    if not nonlinear:
        fric_arr[:, :2] = 0.0
        gap[:] = 0.0
        limit = np.full(n, np.inf)
    # The mesh torque at rest as the element computes it (= τ0 to round-off): the remainder
    # is then exactly 0 at rest.
    t_rest = np.array([backlash_force(delta0[i], 0.0, gap[i], k[i], c[i]) for i in range(n)])
    # Torque rows: τ_ctrl = C_τ x + D_τ u (outputs 3n.. of the system).
    ns = sys.n_sensors
    C_tau = np.ascontiguousarray(sys.C[ns + 2 * n:])
    D_tau = np.ascontiguousarray(sys.D[ns + 2 * n:])
    ratio = np.array([d.gear_ratio for d in drives])
    enc_step = 2 * np.pi / (encoder_counts * ratio) if encoder_counts else np.zeros(n)
    command = np.ascontiguousarray(command, dtype=float)
    m = command.size
    out_s, out_e, out_t = np.zeros((m, ns)), np.zeros((m, n)), np.zeros((m, n))
    n_mech, block = _structure(Phi, C_tau, 5 * n, ns)
    _kernel(m, substeps, n, np.ascontiguousarray(Phi), np.ascontiguousarray(Gam),
            np.ascontiguousarray(sys.C_volts), C_tau, D_tau, np.array(dofs, np.int64),
            fric_arr, k, c, gap, delta0, t_rest, tau0, limit, enc_step, command, out_s, out_e,
            out_t,
            bool(nonlinear and (gap > 0).any()), n_mech, block)
    return SerialRaw(command=command, sensors=out_s.T.copy(), encoders=out_e.T.copy(),
                     torques=out_t.T.copy())


def _structure(Phi: np.ndarray, C_tau: np.ndarray, n_mech: int, n_sensors: int
               ) -> tuple[int, int]:
    """The block structure the kernel exploits: (states of the mechanics and loops, states
    per sensor filter), or (n_x, 0) to run dense.

    The sensor filters do not act back on the mechanics, and each filter sees only its own
    sensor, so Φ = [[Φ_mm, 0], [Φ_fm, blockdiag(Φ_ff)]] with exact zeros (the exponential
    of a block-triangular matrix), and the motor torques read only the mechanics: the
    kernel then skips about 40 % of the state update's products. Checked, not assumed.
    """
    n_x = Phi.shape[0]
    n_filt = n_x - n_mech
    if n_sensors == 0 or n_filt <= 0 or n_filt % n_sensors:
        return n_x, 0
    block = n_filt // n_sensors
    mask = np.zeros((n_x, n_x), bool)
    mask[:n_mech, n_mech:] = True
    for s in range(n_sensors):
        rows = slice(n_mech + s * block, n_mech + (s + 1) * block)
        mask[rows, n_mech:] = True
        mask[rows, rows] = False
    if Phi[mask].any() or C_tau[:, n_mech:].any():
        return n_x, 0
    return n_mech, block


@njit(cache=True)
def _kernel(n_ticks, n_sub, n, Phi, G, C_volts, C_tau, D_tau, fric_dofs, fric, k, c, gap,
            delta0, t_rest, tau0, limit, enc_step, u_cmd, out_s, out_e, out_t, backlash,
            n_mech, block):
    """Fixed-step integration; fills out_s (ticks, sensors), out_e, out_t (ticks, joints).

    Rows and columns of Φ beyond ``n_mech`` are the sensor filters, ``block`` states each
    (:func:`_structure`); Φ's other entries there, and C_τ's, are zero and skipped."""
    N = 2 * n
    n_x = Phi.shape[0]
    x = np.zeros(n_x)
    x_free = np.zeros(n_x)
    x_new = np.zeros(n_x)
    f_nl = np.zeros(N)
    n_f = fric_dofs.size
    Gf = np.empty((n_x, n_f))
    for j in range(n_f):
        for i in range(n_x):
            Gf[i, j] = G[i, 1 + fric_dofs[j]]
    phi = np.zeros(n_f)
    stick = np.zeros(n_f, np.bool_)
    v_prev = np.zeros(N)
    n_s = C_volts.shape[0]
    for t in range(n_ticks):
        u = u_cmd[t]
        for s in range(n_s):
            acc = 0.0
            for i in range(n_x):
                acc += C_volts[s, i] * x[i]
            out_s[t, s] = acc
        for j in range(n):
            enc = x[n + j]
            if enc_step[j] > 0.0:
                enc = np.round(enc / enc_step[j]) * enc_step[j]
            out_e[t, j] = enc
            tau = tau0[j] + D_tau[j] * u
            for i in range(n_mech):
                tau += C_tau[j, i] * x[i]
            out_t[t, j] = min(max(tau, -limit[j]), limit[j])
        for _ in range(n_sub):
            for i in range(N):
                f_nl[i] = 0.0
                v_prev[i] = x[N + i]
            for j in range(n):
                # Saturation: the linear part applies the unsaturated torque.
                tau = tau0[j] + D_tau[j] * u
                for i in range(n_mech):
                    tau += C_tau[j, i] * x[i]
                f_nl[n + j] += min(max(tau, -limit[j]), limit[j]) - tau
                if backlash:
                    # The mesh torque minus the engaged mesh's (which the linear part has).
                    delta = x[n + j] - x[j]
                    rate = v_prev[n + j] - v_prev[j]
                    t_b = backlash_force(delta0[j] + delta, rate, gap[j], k[j], c[j])
                    d_t = t_b - t_rest[j] - (k[j] * delta + c[j] * rate)
                    f_nl[j] += d_t
                    f_nl[n + j] -= d_t
            for i in range(n_x):
                acc = G[i, 0] * u
                for j in range(N):
                    acc += G[i, 1 + j] * f_nl[j]
                for j in range(n_mech):
                    acc += Phi[i, j] * x[j]
                if i >= n_mech:
                    b0 = n_mech + ((i - n_mech) // block) * block
                    for j in range(b0, b0 + block):
                        acc += Phi[i, j] * x[j]
                x_free[i] = acc
            friction_step(x_free, Gf, N, fric_dofs, fric, x, v_prev, phi, stick, x_new)
            for i in range(n_x):
                x[i] = x_new[i]


@dataclass(frozen=True)
class TorqueSensing:
    """How a drive reports its motor torque: noise, then a converter of ``bits`` over ± the
    drive's torque limit (the current sensor's range, in joint units)."""

    noise_fraction: float = 2.5e-4  # RMS noise / torque limit (0.04 N·m at 150 N·m)
    bits: int = 16

    def __post_init__(self) -> None:
        if not self.noise_fraction >= 0 or not (isinstance(self.bits, int) and self.bits > 1):
            raise ConfigError("torque sensing: noise_fraction must be >= 0 and bits an "
                              "integer > 1")


def controller_signals(model: SerialModel, raw: SerialRaw, sample_rate: float,
                       rng: np.random.Generator, torque: TorqueSensing | None = None
                       ) -> dict[str, np.ndarray]:
    """The controller's signals as a drive reports them, by channel name: ``enc_<joint>``
    (the quantised encoders [rad]), ``vel_<joint>`` (their backward differences × fs
    [rad/s], 0 at the first tick), ``tau_<joint>`` (the motor torques [N·m] with the
    current sensor's noise and converter, :class:`TorqueSensing`)."""
    from jointscope.sim.twin import quantise

    torque = torque or TorqueSensing()
    limit = np.array([d.torque_limit for d in model.robot.drives])[:, None]
    vel = np.diff(raw.encoders, axis=1, prepend=raw.encoders[:, :1]) * sample_rate
    tau = raw.torques + torque.noise_fraction * limit * rng.standard_normal(raw.torques.shape)
    tau = np.stack([quantise(t, float(lim[0]), torque.bits) for t, lim in zip(tau, limit,
                                                                               strict=True)])
    out: dict[str, np.ndarray] = {}
    for prefix, values in (("enc", raw.encoders), ("vel", vel), ("tau", tau)):
        for j, row in zip(model.robot.joint_names, values, strict=True):
            out[f"{prefix}_{j}"] = row
    return out


#: Quantity and unit of the controller's channels, by name prefix.
_CONTROLLER_QUANTITIES = {"enc": ("angle", "rad"), "vel": ("angular_velocity", "rad/s"),
                          "tau": ("torque", "N*m")}


def to_recording(model: SerialModel, excited: str | int, raw: SerialRaw,
                 rng: np.random.Generator, *, sample_rate: float = 125.0,
                 sensors: SensorChain | None = None, posture_deg: float | None = None,
                 recorded_at: str | None = None, metadata: Mapping | None = None,
                 responses: str = "accelerometers", torque: TorqueSensing | None = None
                 ) -> Recording:
    """A test as a Recording: the command, the sensors through noise and the A/D of the
    two-link twin (:func:`jointscope.sim.twin.ad_convert`), and the controller's signals
    (:func:`controller_signals`: encoders ``enc_*``, joint velocities ``vel_*``, motor
    torques ``tau_*``). ``responses`` — "accelerometers", "controller" or "both" — says
    which are response channels; the others are auxiliary. The accelerometers' noise is
    drawn first, so their samples do not depend on it.

    Metadata for the ingest contract: ``robot_id``, ``excited_joint``, ``posture_deg`` and
    ``recorded_at`` (ISO 8601, default now). The contract's posture is one angle; a serial
    robot's is a vector, kept as ``posture_vector_deg``. ``posture_deg`` labels it: by
    default 0.0 for the drive file's reference posture, and it must be given for any other.
    """
    e = model.joint(excited)
    chain = sensors or SensorChain()
    vector = np.rad2deg(model.posture)
    if posture_deg is None:
        if not np.allclose(model.posture, model.robot.posture, rtol=0, atol=1e-12):
            raise ConfigError("the ingest contract's posture_deg is one angle: give "
                              "posture_deg= to label a posture other than the reference one")
        posture_deg = 0.0
    from jointscope.sim.twin import RESPONSE_SETS

    if responses not in RESPONSE_SETS:
        raise ConfigError(f"responses must be one of {', '.join(RESPONSE_SETS)}, got "
                          f"{responses!r}")
    acc_role = "auxiliary" if responses == "controller" else "response"
    ctl_role = "auxiliary" if responses == "accelerometers" else "response"
    volts = ad_convert(raw.sensors, ArmParams(sensors=chain), rng)
    names = model.robot.joint_names
    channels = [Channel("u", "excitation", "velocity_command", "rad/s", names[e])]
    for site in model.robot.sites:
        channels.append(Channel(site.name, acc_role, "acceleration", "V",
                                f"{site.link}@{np.linalg.norm(site.offset):.3g}m",
                                full_scale=chain.full_scale))
    ctl = controller_signals(model, raw, sample_rate, rng, torque)
    for name in ctl:
        prefix, joint = name.split("_", 1)
        channels.append(Channel(name, ctl_role, *_CONTROLLER_QUANTITIES[prefix], joint))
    data = np.vstack([raw.command[None], volts, *ctl.values()])
    when = recorded_at or datetime.now(UTC).isoformat(timespec="seconds")
    spec = model.robot.spec
    meta = {"robot_id": spec.id, "model": spec.model, "twin": "serial",
            "excited_joint": names[e], "posture_deg": float(posture_deg),
            "posture_vector_deg": [float(round(v, 9)) for v in vector],
            "recorded_at": when, **(metadata or {})}
    return Recording(tuple(channels), data, sample_rate, meta)


def simulate(robot: SerialRobot, excited: str, command: Sequence[float], *,
             posture: Sequence[float] | None = None, sample_rate: float = 125.0,
             substeps: int = 32, faults: Faults | None = None, seed: int = 0,
             sensors: SensorChain | None = None, posture_deg: float | None = None,
             recorded_at: str | None = None, responses: str = "accelerometers"
             ) -> Recording:
    """One excitation test of a serial robot as a Recording (see :func:`run_test`,
    :func:`to_recording`; ``responses``: "accelerometers", "controller" or "both")."""
    model = build_model(robot, posture)
    model.check_stability(excited)
    raw = run_test(model, excited, command, sample_rate=sample_rate, substeps=substeps,
                   sensors=sensors, faults=faults)
    return to_recording(model, excited, raw, np.random.default_rng(seed),
                        sample_rate=sample_rate, sensors=sensors, posture_deg=posture_deg,
                        recorded_at=recorded_at, metadata={"seed": seed, "substeps": substeps},
                        responses=responses)
