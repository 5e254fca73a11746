"""The digital twin: one excitation test of the two-link arm → a Recording.

:func:`simulate_test` runs the compiled model (:mod:`jointscope.sim.arm_kernel`) and applies
the A/D converter; :func:`linear_frf` gives the exact FRF of the same rig with every
nonlinearity removed (gear engaged, friction viscous only), as a sampled-data system: the
plant with its sensor filters discretised by zero-order hold at the control rate, closed by
the discrete PID of the held joint. Tests compare the sweep-measured FRF with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal as sp_signal

from jointscope.errors import ConfigError
from jointscope.recording import Channel, Recording
from jointscope.robot import RobotSpec
from jointscope.sim import arm_kernel as kern
from jointscope.sim._jit import warn_if_slow
from jointscope.sim.arm import (
    N_DOF,
    SENSORS,
    THETA1,
    THETA2,
    THETAM,
    ArmModel,
    ArmParams,
    build_model,
)

JOINTS = ("shoulder", "elbow")

#: Which channels of a test are responses (the others stay auxiliary): the accelerometers
#: A–D, the controller's own signals (encoders, joint velocities, motor efforts), or both.
RESPONSE_SETS = ("accelerometers", "controller", "both")

#: The controller's signals of each joint, by channel name prefix: (quantity, unit, kind).
CONTROLLER_CHANNELS = {"enc": ("angle", "rad", "encoder"),
                       "vel": ("angular_velocity", "rad/s", "velocity"),
                       "eff": ("effort", "", "effort")}
#: Effort units: the shoulder's direct drive reports its torque, the elbow's DC motor its
#: armature current.
EFFORT_UNITS = {"shoulder": "N*m", "elbow": "A"}


@dataclass(frozen=True)
class Test:
    """What one excitation test does: which joint, how fast the physics runs."""

    __test__ = False  # not a pytest test class

    excited: str = "shoulder"
    posture: float = 0.0  # elbow angle φ0 [deg]
    sample_rate: float = 125.0  # control and sampling rate [Hz]
    substeps: int = 32  # physics steps per control period
    #: Response channels of the recording: one of :data:`RESPONSE_SETS`.
    sensors: str = "accelerometers"

    def __post_init__(self) -> None:
        if self.excited not in JOINTS:
            raise ConfigError(f"'excited' must be one of {JOINTS}, got {self.excited!r}")
        if self.sensors not in RESPONSE_SETS:
            raise ConfigError(f"'sensors' must be one of {', '.join(RESPONSE_SETS)}, got "
                              f"{self.sensors!r}")
        if not self.sample_rate > 0:
            raise ConfigError("'sample_rate' must be positive")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ConfigError("'substeps' must be a positive integer")


def _butter_ss(cutoff: float):
    """State space (A, B, C, D) of the analog 4th-order Butterworth low-pass at ``cutoff`` Hz."""
    z, p, k = sp_signal.butter(4, 2 * np.pi * cutoff, analog=True, output="zpk")
    return sp_signal.zpk2ss(z, p, k)


def _parameter_vector(params: ArmParams, excited: str) -> np.ndarray:
    sh, el = params.shoulder, params.elbow
    pid = params.elbow_pid if excited == "shoulder" else params.shoulder_pid
    par = np.zeros(kern.N_PAR)
    par[kern.P_SH_KV] = sh.velocity_gain
    par[kern.P_SH_KCMD] = sh.command_gain
    par[kern.P_SH_TLIM] = sh.torque_limit
    par[kern.P_EL_KAMP] = el.amplifier_gain
    par[kern.P_EL_KCMD] = el.command_gain
    par[kern.P_EL_KTACH] = el.tach_gain
    par[kern.P_EL_VLIM] = el.voltage_limit
    par[kern.P_GEAR_N] = el.gear_ratio
    par[kern.P_GEAR_GAP] = el.backlash
    par[kern.P_GEAR_K] = el.contact_stiffness
    par[kern.P_GEAR_C] = el.contact_damping
    par[kern.P_KP], par[kern.P_KI], par[kern.P_KD] = pid.kp, pid.ki, pid.kd
    counts = params.encoder_counts
    par[kern.P_ENC_STEP] = 2 * np.pi / counts if counts else 0.0
    return par


def _friction_table(params: ArmParams) -> tuple[np.ndarray, np.ndarray]:
    dofs = np.array([THETA1, THETAM, THETA2], dtype=np.int64)
    table = np.stack([params.shoulder.friction.params(), params.elbow.gear_friction.params(),
                      params.elbow.joint_friction.params()])
    return dofs, table


@dataclass(frozen=True, eq=False)
class RawTest:
    """Outputs at the control ticks before the A/D converter."""

    command: np.ndarray  # (n,) excitation [V]
    sensors: np.ndarray  # (4, n) filtered sensor voltages [V]
    encoders: np.ndarray  # (2, n) shoulder and elbow angles [rad]
    effort: np.ndarray  # (n,) held joint's command [V]
    #: (2, n): the shoulder motor's torque [N·m] and the elbow motor's armature current
    #: [A] at the ticks, before their sensors (the commanded, unsaturated torque).
    efforts: np.ndarray


def run_test(params: ArmParams, test: Test, command: np.ndarray) -> RawTest:
    """Run the compiled model for the command samples (one per control tick)."""
    warn_if_slow()
    model = build_model(params, test.posture)
    lin = linear_part(model, params)
    command = np.ascontiguousarray(command, dtype=float)
    n = command.size
    T = 1.0 / test.sample_rate
    Phi, G = _zoh(lin.A, lin.B, T / test.substeps)
    dofs, fric = _friction_table(params)
    rows = np.vstack([lin.C[:4], _effort_state_rows(lin.n_x)])
    out_s = np.zeros((n, rows.shape[0]))
    out_e = np.zeros((n, 2))
    out_u = np.zeros(n)
    kern.run(n, test.substeps, T, N_DOF, Phi, G, np.ascontiguousarray(rows), dofs, fric,
             _parameter_vector(params, test.excited), JOINTS.index(test.excited), command,
             THETA1, THETAM, THETA2, out_s, out_e, out_u)
    u_sh = command if test.excited == "shoulder" else out_u
    sh = params.shoulder
    efforts = np.stack([sh.velocity_gain * (sh.command_gain * u_sh - out_s[:, 4]), out_s[:, 5]])
    return RawTest(command=command, sensors=out_s[:, :4].T.copy(), encoders=out_e.T.copy(),
                   effort=out_u, efforts=efforts)


def _effort_state_rows(n_x: int) -> np.ndarray:
    """Rows of the state read for the efforts: the shoulder's velocity θ̇1 (its torque is
    K (k_cmd·u − θ̇1)) and the elbow's armature current."""
    rows = np.zeros((2, n_x))
    rows[0, N_DOF + THETA1] = 1.0
    rows[1, 2 * N_DOF] = 1.0
    return rows


def quantise(x: np.ndarray, full_scale: float, bits: int) -> np.ndarray:
    """A converter of ``bits`` over ±``full_scale``: clipped and rounded to its steps."""
    lsb = 2 * full_scale / 2**bits
    return np.clip(np.round(x / lsb), -(2 ** (bits - 1)), 2 ** (bits - 1) - 1) * lsb


def controller_signals(params: ArmParams, raw: RawTest, sample_rate: float,
                       rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The controller's signals of a test as it reports them, by channel name.

    ``enc_<joint>``: the quantised encoder angles [rad]; ``vel_<joint>``: their backward
    differences × the control rate [rad/s] (0 at the first tick); ``eff_<joint>``: the
    shoulder's torque [N·m] and the elbow's current [A] with the current sensor's noise and
    converter (:class:`jointscope.sim.arm.ControllerSignals`).
    """
    c = params.controller
    vel = np.diff(raw.encoders, axis=1, prepend=raw.encoders[:, :1]) * sample_rate
    noise = np.array([c.torque_noise, c.current_noise])[:, None]
    eff = raw.efforts + noise * rng.standard_normal(raw.efforts.shape)
    eff = np.stack([quantise(eff[0], c.torque_range, c.bits),
                    quantise(eff[1], c.current_range, c.bits)])
    out: dict[str, np.ndarray] = {}
    for i, j in enumerate(JOINTS):
        out[f"enc_{j}"] = raw.encoders[i]
        out[f"vel_{j}"] = vel[i]
        out[f"eff_{j}"] = eff[i]
    return out


def ad_convert(volts: np.ndarray, params: ArmParams, rng: np.random.Generator) -> np.ndarray:
    """Analog noise, then the A/D: clip to its range and quantise (12 bits over ±2.5 V)."""
    s = params.sensors
    lsb = 2 * s.full_scale / 2**s.bits
    noisy = volts + s.noise * rng.standard_normal(volts.shape)
    codes = np.clip(np.round(noisy / lsb), -(2 ** (s.bits - 1)), 2 ** (s.bits - 1) - 1)
    return codes * lsb


def to_recording(params: ArmParams, test: Test, raw: RawTest, rng: np.random.Generator,
                 metadata: dict | None = None) -> Recording:
    """Package a test as a Recording: excitation, sensors A–D, the controller's signals
    (encoders ``enc_*``, joint velocities ``vel_*``, motor efforts ``eff_*``; see
    :func:`controller_signals`) and the held joint's command ``effort``.

    ``test.sensors`` chooses the responses: the accelerometers, the controller's signals
    or both; the others are auxiliary channels. The accelerometers' noise is drawn first,
    so a test's accelerometer samples do not depend on the choice.
    """
    sensors = ad_convert(raw.sensors, params, rng)
    fs = params.sensors.full_scale
    acc_role = "auxiliary" if test.sensors == "controller" else "response"
    ctl_role = "auxiliary" if test.sensors == "accelerometers" else "response"
    channels = [Channel("u", "excitation", "velocity_command", "V", test.excited)]
    for name, (link, pos) in zip(SENSORS, params.positions, strict=True):
        channels.append(Channel(name, acc_role, "acceleration", "V", f"{link}@{pos:g}m",
                                full_scale=fs))
    ctl = controller_signals(params, raw, test.sample_rate, rng)
    for name in ctl:
        prefix, joint = name.split("_", 1)
        quantity, unit, _ = CONTROLLER_CHANNELS[prefix]
        channels.append(Channel(name, ctl_role, quantity, unit or EFFORT_UNITS[joint], joint))
    channels.append(Channel("effort", "auxiliary", "velocity_command", "V",
                            "elbow" if test.excited == "shoulder" else "shoulder"))
    data = np.vstack([raw.command[None], sensors, *ctl.values(), raw.effort[None]])
    meta = {"excited_joint": test.excited, "posture_deg": test.posture,
            "substeps": test.substeps, **(metadata or {})}
    if test.sensors != "accelerometers":
        meta["responses"] = test.sensors
    return Recording(tuple(channels), data, test.sample_rate, meta)


# --- the linear model -----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LinearPart:
    """The rig's linear dynamics, ẋ = A x + B w, shared by the integrator and the FRF.

    State x = [q (n), v (n), armature current, sensor filter states (4 × 4)]. Inputs
    w = [u_shoulder, u_elbow, Δe_a (armature voltage correction), generalised forces (n)]:
    the integrator feeds the nonlinear remainder (saturation, backlash minus the engaged
    mesh, friction beyond its viscous part) through the last two groups; the linear model
    leaves them at zero. Outputs: sensor volts A–D, shoulder and elbow encoder angles.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray  # (6, n_x)

    @property
    def n_x(self) -> int:
        return self.A.shape[0]


W_US, W_UE, W_DE, W_F = 0, 1, 2, 3  # input groups (W_F: first of n force inputs)


def linear_part(model: ArmModel, params: ArmParams) -> LinearPart:
    """Build :class:`LinearPart` for one posture."""
    n = N_DOF
    sh, el, se = params.shoulder, params.elbow, params.sensors
    Af, Bf, Cf, _ = _butter_ss(se.cutoff)
    nf = Af.shape[0]
    Minv = model.Minv
    r = np.zeros(n)
    r[THETAM] = 1.0 / el.gear_ratio
    r[THETA2] = -1.0
    Kt = model.K + el.contact_stiffness * np.outer(r, r)  # engaged mesh
    Ct = model.C + el.contact_damping * np.outer(r, r)
    Ct[THETA1, THETA1] += sh.velocity_gain + sh.friction.viscous
    Ct[THETAM, THETAM] += el.gear_friction.viscous
    Ct[THETA2, THETA2] += el.joint_friction.viscous
    n_x = 2 * n + 1 + 4 * nf
    n_w = W_F + n
    A = np.zeros((n_x, n_x))
    B = np.zeros((n_x, n_w))
    iq, iv, ii = slice(0, n), slice(n, 2 * n), 2 * n
    # Accelerations q̈ = M⁻¹(−Kt q − Ct v + e_θm K_i i + e_θ1 K_v k_cmd u_s + f).
    acc = np.zeros((n, n_x + n_w))
    acc[:, iq] = -Minv @ Kt
    acc[:, iv] = -Minv @ Ct
    acc[:, ii] = Minv[:, THETAM] * el.torque_constant
    acc[:, n_x + W_US] = Minv[:, THETA1] * sh.velocity_gain * sh.command_gain
    acc[:, n_x + W_F :] = Minv
    A[iq, iv] = np.eye(n)
    A[iv] = acc[:, :n_x]
    B[iv] = acc[:, n_x:]
    # Armature: L di/dt = −R i + K_amp (k_cmd u_e − k_tach θ̇m) + Δe_a − K_b θ̇m.
    A[ii, ii] = -el.resistance / el.inductance
    A[ii, n + THETAM] = -(el.amplifier_gain * el.tach_gain + el.back_emf) / el.inductance
    B[ii, W_UE] = el.amplifier_gain * el.command_gain / el.inductance
    B[ii, W_DE] = 1.0 / el.inductance
    # Sensor filters driven by the tangential accelerations (rows · q̈), scaled to volts.
    scale = se.sensitivity * se.gain
    for s in range(4):
        fs = slice(2 * n + 1 + s * nf, 2 * n + 1 + (s + 1) * nf)
        drive = np.outer(Bf[:, 0], scale * model.sensor_rows[s] @ acc)
        A[fs] += drive[:, :n_x]
        A[fs, fs] += Af
        B[fs] = drive[:, n_x:]
    C = np.zeros((6, n_x))
    for s in range(4):
        C[s, 2 * n + 1 + s * nf : 2 * n + 1 + (s + 1) * nf] = Cf[0]
    C[4, THETA1] = 1.0
    C[5, THETAM] = 1.0 / el.gear_ratio
    return LinearPart(A=A, B=B, C=C)


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation for inputs held over h: (e^{Ah}, ∫₀ʰ e^{As} ds B)."""
    Ad, Bd, _, _, _ = sp_signal.cont2discrete((A, B, np.zeros((1, A.shape[0])),
                                               np.zeros((1, B.shape[1]))), h, method="zoh")
    return Ad, Bd


def closed_loop(params: ArmParams, test: Test) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete closed-loop (A, B_excitation, C_sensors) at the control rate.

    The held joint's PID acts on its encoder: e = −y_enc, I ← I + T e,
    u = Kp e + Ki I + Kd (e − e_prev)/T.
    """
    lin = linear_part(build_model(params, test.posture), params)
    T = 1.0 / test.sample_rate
    Ad, Bd = _zoh(lin.A, lin.B[:, [W_US, W_UE]], T)
    Cout = lin.C
    exc = JOINTS.index(test.excited)
    hold = 1 - exc
    pid = params.elbow_pid if test.excited == "shoulder" else params.shoulder_pid
    c_enc = Cout[4 + hold]
    nx = Ad.shape[0]
    # Closed-loop state [x, I, e_prev].
    Acl = np.zeros((nx + 2, nx + 2))
    gain_e = pid.kp + pid.ki * T + pid.kd / T  # u = −gain_e·C_enc x + Ki I − (Kd/T) e_prev
    b_hold = Bd[:, hold]
    Acl[:nx, :nx] = Ad - np.outer(b_hold, c_enc) * gain_e
    Acl[:nx, nx] = b_hold * pid.ki
    Acl[:nx, nx + 1] = -b_hold * pid.kd / T
    Acl[nx, :nx] = -T * c_enc
    Acl[nx, nx] = 1.0
    Acl[nx + 1, :nx] = -c_enc
    Bcl = np.zeros(nx + 2)
    Bcl[:nx] = Bd[:, exc]
    Ccl = np.zeros((4, nx + 2))
    Ccl[:, :nx] = Cout[:4]
    return Acl, Bcl, Ccl


def check_stability(params: ArmParams, test: Test) -> float:
    """Largest closed-loop pole radius; ConfigError if the held joint's loop is unstable.

    The excited joint's angle is an integrator of its velocity loop (a pole at z = 1 that no
    acceleration sees), so the limit is 1 plus round-off.
    """
    Acl, _, _ = closed_loop(params, test)
    radius = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    if radius > 1.0 + 1e-9:
        key = "elbow_pid" if test.excited == "shoulder" else "shoulder_pid"
        raise ConfigError(
            f"robot.{key}: the gains make the closed loop unstable with the "
            f"{test.excited} excited (pole radius {radius:.4f} > 1); lower kp or kd"
        )
    return radius


def linear_frf(params: ArmParams, test: Test, f: np.ndarray) -> np.ndarray:
    """Exact FRF from the excitation command [V] to sensors A–D [V]: shape (4, n_freq).

    At f = 0 the excited joint's free angle makes zI − A singular; accelerations have no
    DC response, so that line is 0.
    """
    Acl, Bcl, Ccl = closed_loop(params, test)
    f = np.asarray(f, dtype=float)
    z = np.exp(2j * np.pi * f / test.sample_rate)
    nx = Acl.shape[0]
    out = np.zeros((4, z.size), complex)
    eye = np.eye(nx)
    for k, zk in enumerate(z):
        if f[k] > 0:
            out[:, k] = Ccl @ np.linalg.solve(zk * eye - Acl, Bcl)
    return out


def linear_controller_frf(params: ArmParams, test: Test, f: np.ndarray) -> dict[str, np.ndarray]:
    """Exact FRFs from the excitation command [V] to the controller's signals, without
    encoder quantisation, sensor noise or converters.

    Returns
    -------
    dict of str to ndarray, shape (n_freq,), complex
        By channel name as in :func:`controller_signals`: ``enc_*`` [rad/V], ``vel_*``
        [(rad/s)/V] (the backward difference: ``enc`` × (1 − z⁻¹)·fs), ``eff_shoulder``
        [(N·m)/V] and ``eff_elbow`` [A/V]. The line at f = 0 is 0 (the excited joint's
        free angle integrates the command).
    """
    Acl, Bcl, _ = closed_loop(params, test)
    lin = linear_part(build_model(params, test.posture), params)
    T = 1.0 / test.sample_rate
    nx = lin.n_x
    hold = 1 - JOINTS.index(test.excited)
    pid = params.elbow_pid if test.excited == "shoulder" else params.shoulder_pid
    # The held joint's command over the closed-loop state [x, I, e_prev] (see closed_loop).
    u_hold = np.zeros(nx + 2)
    u_hold[:nx] = -(pid.kp + pid.ki * T + pid.kd / T) * lin.C[4 + hold]
    u_hold[nx], u_hold[nx + 1] = pid.ki, -pid.kd / T
    sh = params.shoulder
    C = np.zeros((4, nx + 2))
    D = np.zeros(4)
    C[0, :nx], C[1, :nx] = lin.C[4], lin.C[5]
    C[2, N_DOF + THETA1] = -sh.velocity_gain
    if test.excited == "shoulder":
        D[2] = sh.velocity_gain * sh.command_gain
    else:
        C[2] += sh.velocity_gain * sh.command_gain * u_hold
    C[3, 2 * N_DOF] = 1.0
    f = np.asarray(f, dtype=float)
    z = np.exp(2j * np.pi * f / test.sample_rate)
    H = np.zeros((4, z.size), complex)
    eye = np.eye(nx + 2)
    for k, zk in enumerate(z):
        if f[k] > 0:
            H[:, k] = C @ np.linalg.solve(zk * eye - Acl, Bcl) + D
    diff = (1 - 1 / z) * test.sample_rate
    return {"enc_shoulder": H[0], "vel_shoulder": H[0] * diff, "eff_shoulder": H[2],
            "enc_elbow": H[1], "vel_elbow": H[1] * diff, "eff_elbow": H[3]}


# --- the twin as the maintenance engine sees it --------------------------------------------

#: The robot model name of the twin: the engine's shipped signature library is made for it.
TWIN_MODEL = "twin-2link"


def twin_robot_spec(robot_id: str = "twin-1", model: str = TWIN_MODEL,
                    params: ArmParams | None = None, sensors: str = "accelerometers"
                    ) -> RobotSpec:
    """The twin as a robot spec: its two joints and
    its sensors A–D where the twin's parameters put them (``examples/robot_twin.toml`` is
    this spec, checked by a test). ``model`` may name a model without fault signatures, to
    try the engine's model-free localisation on the twin. ``sensors`` (one of
    :data:`RESPONSE_SETS`) chooses the accelerometers, the controller's signals
    (``enc_*``, ``vel_*``, ``eff_*`` at each joint) or both, as :class:`Test` does."""
    if sensors not in RESPONSE_SETS:
        raise ConfigError(f"sensors must be one of {', '.join(RESPONSE_SETS)}, got {sensors!r}")
    params = params or ArmParams()
    link_index = {"link1": 1, "link2": 2}
    table: dict[str, dict] = {}
    if sensors != "controller":
        table.update({name: {"link": link_index[link], "position": float(pos)}
                      for name, (link, pos) in zip(SENSORS, params.positions, strict=True)})
    if sensors != "accelerometers":
        for j in JOINTS:
            for prefix, (_, unit, kind) in CONTROLLER_CHANNELS.items():
                table[f"{prefix}_{j}"] = {"joint": j, "kind": kind,
                                          "unit": unit or EFFORT_UNITS[j]}
    return RobotSpec.from_dict({
        "id": robot_id, "model": model, "joints": [{"name": j} for j in JOINTS],
        "sensors": table})
