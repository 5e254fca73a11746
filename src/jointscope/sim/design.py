"""Test design from a twin's linear model: band, amplitude and block setup for one joint.

For one excited joint at one posture, the twin's linear model (the sampled-data closed loop
with the sensor filters: :meth:`jointscope.sim.serial.SerialModel.discrete` for any serial
robot, :func:`jointscope.sim.twin.closed_loop` for the two-link arm) gives everything a test
plan needs to be chosen rather than guessed:

1. **Resonances each sensor sees**: the peaks of each sensor's FRF (prominence ≥ 3 dB,
   within 40 dB of the strongest) up to the usable top, :data:`TOP_FRACTION` × the Nyquist
   frequency, with their half-power damping. Peaks above it cannot be measured at this
   sample rate; they are listed apart.
2. **Sweep band**: from 0 Hz (the thesis's up-down sweep, 30 s a cycle) to 1.25 × the highest
   resonance seen, rounded up to 5 Hz, at most the usable top.
3. **Amplitude**: the test is linear in its amplitude, so one simulation of the linear model
   with the sweep at unit amplitude gives every limited quantity's peak per unit: the motor
   torques (with the static gravity torque they carry), the excited joint's speed, each
   sensor's volts at the A/D. The amplitude is the largest that keeps each within its share
   of its limit (:data:`MARGINS`), rounded down to two significant digits.
4. **Block setup**: block lengths of :data:`BLOCK_LENGTHS` samples, as many blocks as the
   record holds (20 % overlap); for each, the resolution against the narrowest resonance
   (df at most a third of its half-power width) and the sweep check's drop-outs
   (:func:`jointscope.signal.sweep_check`). The plan takes the longest block with no
   drop-out, at least :data:`MIN_BLOCKS` blocks and the resolution; failing that, the
   longest without drop-outs.
5. **Expected coherence**: per sensor and line, γ² = S/(S + N) with S = |H|²·S_xx of the
   designed sweep's block-averaged spectrum and N the sensor noise with the A/D's
   quantisation (white) — the coherence a linear robot would give; leakage and the joint's
   nonlinearity lower it further.

The backlash of a gear shows only if the test's dynamic gear torque can reverse the static
load the gear carries (docs/twin.md): :class:`Design` says per joint whether it does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import signal as sp_signal

from jointscope.errors import ConfigError, SignalError
from jointscope.files import write_atomically
from jointscope.plan import FrfSettings, SweepSettings, TestPlan
from jointscope.signal import first_excited_line, sweep, sweep_check
from jointscope.signal._spectra import block_layout, cross_spectra

#: Share of each limit the designed test may use at its peak.
MARGINS = {"torque": 0.5, "speed": 0.5, "sensor": 0.6, "range": 0.5}
#: Block lengths tried [samples].
BLOCK_LENGTHS = (256, 512, 1024)
#: Fewest blocks an FRF estimate should average.
MIN_BLOCKS = 4
#: The highest frequency a plan may sweep to, as a fraction of the Nyquist frequency.
TOP_FRACTION = 0.96
#: A peak of a sensor's FRF counts as a resonance if it stands this far above its
#: surroundings [dB] and is within WEAK_DB of the strongest peak of any sensor (weaker ones
#: drown in the noise at an amplitude set by the strong ones).
PROMINENCE_DB = 3.0
WEAK_DB = 40.0


# -- the linear test ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Limited:
    """One quantity a test must keep within a limit: y_k = C x_k + D u_k + static.

    Attributes
    ----------
    name : str
        e.g. "torque shoulder_lift_joint".
    kind : {"torque", "speed", "sensor", "range", "gear"}
        Which margin applies; "gear" is not limited (the gear torque, reported to tell
        whether backlash can show).
    C : ndarray, shape (n_x,)
    D : float
    static : float
        The value at rest (e.g. the gravity torque) [unit].
    limit : float
        |y| must stay below it [unit]; inf for none.
    unit : str
    """

    name: str
    kind: str
    C: np.ndarray
    D: float
    static: float
    limit: float
    unit: str


@dataclass(frozen=True, eq=False)
class LinearTest:
    """A twin's sampled-data closed loop with one joint excited, as the design sees it.

    x_{k+1} = Ad x_k + Bd u_k at the control rate, u the excited joint's command; the
    sensors read ``C_sensors @ x`` [V] (through their filters, before the A/D).
    """

    robot: str
    joint: str
    joints: tuple[str, ...]
    posture: tuple[float, ...]  # [deg]
    sample_rate: float
    command_unit: str
    Ad: np.ndarray
    Bd: np.ndarray
    sensors: tuple[str, ...]
    C_sensors: np.ndarray
    full_scale: float
    noise: float  # RMS at the A/D [V], quantisation included
    limited: tuple[Limited, ...]

    def frf(self, f: np.ndarray) -> np.ndarray:
        """Sensor FRFs [V per command unit], shape (n_sensors, n_freq); 0 at f = 0."""
        return _frf(self.Ad, self.Bd, self.C_sensors, np.zeros(len(self.sensors)), f,
                    self.sample_rate)

    def respond(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The linear response to a command: (sensors (n_sensors, n), limited (m, n)), the
        limited quantities without their static part."""
        u = np.asarray(u, dtype=float)
        x = np.zeros(self.Ad.shape[0])
        states = np.empty((u.size, x.size))
        for k, uk in enumerate(u):
            states[k] = x
            x = self.Ad @ x + self.Bd * uk
        C = np.array([q.C for q in self.limited]).reshape(len(self.limited), -1)
        D = np.array([q.D for q in self.limited])
        return self.C_sensors @ states.T, C @ states.T + D[:, None] * u[None]


def _frf(Ad, Bd, C, D, f, fs) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    out = np.zeros((C.shape[0], f.size), complex)
    eye = np.eye(Ad.shape[0])
    for k, fk in enumerate(f):
        if fk > 0:
            z = np.exp(2j * np.pi * fk / fs)
            out[:, k] = C @ np.linalg.solve(z * eye - Ad, Bd) + D
    return out


def serial_test(robot, joint: str, posture_deg: Sequence[float] | None = None,
                sample_rate: float = 125.0, sensors=None) -> LinearTest:
    """The design's view of a serial robot (:class:`jointscope.sim.urdf.SerialRobot`).

    Limited: every motor torque (static gravity torque included, the drive's torque limit),
    the excited joint's speed (the URDF's velocity limit, if it gives one) and angle
    excursion (its position limits), and informative: every gear's torque.
    """
    from jointscope.sim.arm import SensorChain
    from jointscope.sim.serial import build_model

    chain = sensors or SensorChain()
    posture = None if posture_deg is None else np.deg2rad(np.asarray(posture_deg, float))
    model = build_model(robot, posture)
    e = model.joint(joint)
    model.check_stability(e)
    sys = model.system(e).with_sensors(chain)
    from jointscope.sim.serial import zoh

    Ad, Bd = zoh(sys.A, sys.B[:, None], 1.0 / sample_rate)
    n, N, ns = model.n, 2 * model.n, sys.n_sensors
    names = robot.joint_names
    limited = []
    for j, d in enumerate(robot.drives):
        limited.append(Limited(f"torque {names[j]}", "torque", sys.C[ns + 2 * n + j],
                               float(sys.D[ns + 2 * n + j]), float(model.gravity[j]),
                               float(d.torque_limit), "N·m"))
    # The excited joint's speed: its motor's, at the joint (the loop's measured speed).
    vel = np.zeros(sys.A.shape[0])
    vel[N + n + e] = 1.0
    vmax = _velocity_limit(robot.chain, e)
    limited.append(Limited(f"speed {names[e]}", "speed", vel, 0.0, 0.0, vmax, "rad/s"))
    ang = np.zeros(sys.A.shape[0])
    ang[n + e] = 1.0
    q0 = float(model.posture[e])
    room = min(q0 - float(robot.chain.lower[e]), float(robot.chain.upper[e]) - q0)
    limited.append(Limited(f"angle {names[e]}", "range", ang, 0.0, 0.0,
                           room if np.isfinite(room) and room > 0 else math.inf, "rad"))
    for j, d in enumerate(robot.drives):
        row = np.zeros(sys.A.shape[0])
        row[n + j], row[j] = d.gear_stiffness, -d.gear_stiffness
        row[N + n + j], row[N + j] = d.gear_damping, -d.gear_damping
        limited.append(Limited(f"gear {names[j]}", "gear", row, 0.0, float(model.gravity[j]),
                               math.inf, "N·m"))
    lsb = 2 * chain.full_scale / 2**chain.bits
    return LinearTest(
        robot=robot.spec.id, joint=names[e], joints=tuple(names),
        posture=tuple(float(v) for v in np.rad2deg(model.posture)), sample_rate=sample_rate,
        command_unit="rad/s", Ad=Ad, Bd=Bd[:, 0], sensors=tuple(model.sensor_names),
        C_sensors=sys.C_volts, full_scale=chain.full_scale,
        noise=math.sqrt(chain.noise**2 + lsb**2 / 12), limited=tuple(limited))


def _velocity_limit(chain, e: int) -> float:
    """The URDF's velocity limit of chain joint ``e`` [rad/s], inf if it gives none."""
    try:
        v = float(chain.model.velocityLimit[e])
    except (AttributeError, IndexError):
        return math.inf
    return v if math.isfinite(v) and v > 0 else math.inf


def twin_test(joint: str, posture_deg: float = 0.0, params=None,
              sample_rate: float = 125.0) -> LinearTest:
    """The design's view of the two-link twin (:mod:`jointscope.sim.twin`), command in V.

    Limited: the shoulder motor's torque (its 60 N·m limit), the elbow amplifier's voltage
    (24 V); the excited joint's speed is reported, not limited (the rig gives no limit).
    """
    from jointscope.sim.arm import N_DOF, THETA1, THETAM, ArmParams, build_model
    from jointscope.sim.twin import JOINTS, Test, closed_loop, linear_part

    params = params or ArmParams()
    test = Test(excited=joint, posture=float(posture_deg), sample_rate=sample_rate)
    Acl, Bcl, Ccl = closed_loop(params, test)
    lin = linear_part(build_model(params, test.posture), params)
    nx = lin.A.shape[0]
    T = 1.0 / sample_rate
    exc = JOINTS.index(joint)
    hold = 1 - exc
    pid = params.elbow_pid if joint == "shoulder" else params.shoulder_pid
    gain_e = pid.kp + pid.ki * T + pid.kd / T
    u_hold = np.zeros(nx + 2)  # the held joint's PID command, as closed_loop builds it
    u_hold[:nx] = -gain_e * lin.C[4 + hold]
    u_hold[nx] = pid.ki
    u_hold[nx + 1] = -pid.kd / T

    def unit(i: int) -> np.ndarray:
        v = np.zeros(nx + 2)
        v[i] = 1.0
        return v

    sh, el = params.shoulder, params.elbow
    v1, vm = unit(N_DOF + THETA1), unit(N_DOF + THETAM)
    if exc == 0:  # τ = K (k_cmd u − θ̇1), e_a = K_amp (k_cmd u_hold − k_tach θ̇m)
        tau = (-sh.velocity_gain * v1, sh.velocity_gain * sh.command_gain)
        volt = (el.amplifier_gain * (el.command_gain * u_hold - el.tach_gain * vm), 0.0)
        speed = (v1, 0.0)
    else:
        tau = (sh.velocity_gain * (sh.command_gain * u_hold - v1), 0.0)
        volt = (-el.amplifier_gain * el.tach_gain * vm, el.amplifier_gain * el.command_gain)
        speed = (vm / el.gear_ratio, 0.0)
    limited = (
        Limited("torque shoulder", "torque", tau[0], tau[1], 0.0, sh.torque_limit, "N·m"),
        Limited("voltage elbow", "torque", volt[0], volt[1], 0.0, el.voltage_limit, "V"),
        Limited(f"speed {joint}", "speed", speed[0], speed[1], 0.0, math.inf, "rad/s"),
    )
    s = params.sensors
    lsb = 2 * s.full_scale / 2**s.bits
    return LinearTest(
        robot="twin", joint=joint, joints=JOINTS, posture=(float(posture_deg),),
        sample_rate=sample_rate, command_unit="V", Ad=Acl, Bd=Bcl,
        sensors=("A", "B", "C", "D"), C_sensors=Ccl, full_scale=s.full_scale,
        noise=math.sqrt(s.noise**2 + lsb**2 / 12), limited=limited)


# -- the design -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Resonance:
    """A peak of one sensor's FRF."""

    sensor: str
    frequency: float  # [Hz]
    magnitude: float  # [V per command unit]
    damping: float | None  # half-power estimate; None where the peak's flanks are not clear
    covered: bool  # within the designed sweep's band


@dataclass(frozen=True)
class BlockOption:
    """One block setup the design tried."""

    nperseg: int
    n_blocks: int
    df: float  # [Hz]
    resolves: bool  # df at most a third of the narrowest covered half-power width
    dropouts: tuple[tuple[float, float], ...]  # [Hz], within the band
    chosen: bool = False


@dataclass(frozen=True)
class LimitUse:
    """A limited quantity's peak in the designed test."""

    name: str
    kind: str
    static: float
    peak: float  # largest |static + dynamic| over the test [unit]
    dynamic: float  # largest |dynamic part| [unit]
    limit: float
    unit: str
    binding: bool = False  # the amplitude was set by this quantity

    @property
    def use(self) -> float:
        """Peak over limit (0 where there is no limit)."""
        return self.peak / self.limit if math.isfinite(self.limit) else 0.0

    @property
    def reverses(self) -> bool:
        """The dynamic part exceeds the static load: the quantity changes sign (a gear's
        backlash is crossed)."""
        return self.dynamic > abs(self.static)


@dataclass(frozen=True)
class SensorCoherence:
    """A sensor's expected coherence over the band's lines."""

    sensor: str
    mean: float
    minimum: float
    low_lines: float  # share of lines below the plan's min_coherence


@dataclass(frozen=True)
class Design:
    """A test plan for one joint and why.

    Attributes
    ----------
    plan : TestPlan
    robot, joint : str
    posture : tuple of float
        [deg]
    command_unit : str
    resonances : tuple of Resonance
        Every sensor's peaks up to the Nyquist frequency (``covered`` says which the band
        takes in).
    beyond : tuple of float
        Resonance frequencies above the usable top [Hz].
    first_line : float
        The lowest line the sweep excites with the chosen blocks [Hz].
    limits : tuple of LimitUse
    blocks : tuple of BlockOption
    coherence : tuple of SensorCoherence
    notes : tuple of str
        The reasons, in words.
    """

    plan: TestPlan
    robot: str
    joint: str
    posture: tuple[float, ...]
    command_unit: str
    resonances: tuple[Resonance, ...]
    beyond: tuple[float, ...]
    first_line: float
    limits: tuple[LimitUse, ...]
    blocks: tuple[BlockOption, ...]
    coherence: tuple[SensorCoherence, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def amplitude(self) -> float:
        return self.plan.excitation.amplitude

    @property
    def band(self) -> tuple[float, float]:
        return self.plan.excitation.f_low, self.plan.excitation.f_high

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "robot": self.robot, "joint": self.joint, "posture_deg": list(self.posture),
            "command_unit": self.command_unit, "amplitude": self.amplitude,
            "band_hz": list(self.band), "first_line_hz": self.first_line,
            "resonances": [{"sensor": r.sensor, "frequency_hz": r.frequency,
                            "magnitude": r.magnitude, "damping": r.damping,
                            "covered": r.covered} for r in self.resonances],
            "beyond_hz": list(self.beyond),
            "limits": [{"name": q.name, "kind": q.kind, "static": q.static, "peak": q.peak,
                        "dynamic": q.dynamic, "limit": None if not math.isfinite(q.limit)
                        else q.limit, "unit": q.unit, "use": q.use, "binding": q.binding,
                        "reverses": bool(q.reverses)} for q in self.limits],
            "blocks": [{"nperseg": b.nperseg, "n_blocks": b.n_blocks, "df_hz": b.df,
                        "resolves": b.resolves, "dropouts_hz": [list(d) for d in b.dropouts],
                        "chosen": b.chosen} for b in self.blocks],
            "coherence": [{"sensor": c.sensor, "mean": c.mean, "minimum": c.minimum,
                           "low_lines": c.low_lines} for c in self.coherence],
            "notes": list(self.notes), "plan": self.plan.to_dict(),
        }

    def plan_toml(self) -> str:
        """The plan as a TOML file (:meth:`TestPlan.from_toml` reads it back), with the
        design's reasons as comments."""
        return plan_toml(self.plan, header=[
            f"Test plan for {self.robot}, joint {self.joint} at posture "
            f"[{', '.join(f'{v:g}' for v in self.posture)}] deg, written by "
            "'jointscope plan design' from the twin's linear model.",
            *self.notes])


def design(test: LinearTest, *, n_samples: int = 4250, duration: float = 30.0,
           base: TestPlan | None = None) -> Design:
    """Design a test plan for ``test`` (:func:`serial_test` or :func:`twin_test`).

    Parameters
    ----------
    test : LinearTest
    n_samples : int
        Record length [samples] (the thesis's 4250 by default).
    duration : float
        Sweep cycle [s] (up and down).
    base : TestPlan, optional
        Other plan settings (Hilbert transform, bands) to keep; default the thesis's.

    Raises
    ------
    ConfigError
        If no amplitude keeps the test within its limits (a static torque at or above its
        limit), or the record is too short for any block setup.
    """
    base = base or TestPlan()
    fs = test.sample_rate
    nyq = fs / 2
    top = TOP_FRACTION * nyq
    grid = np.arange(0.05, nyq, 0.025)
    H = test.frf(grid)
    peaks = _peaks(test.sensors, grid, H)
    strongest = max((p[2] for p in peaks), default=0.0)
    peaks = [p for p in peaks if p[2] >= strongest * 10 ** (-WEAK_DB / 20)]
    seen = [p for p in peaks if p[1] <= top]
    f_top = max((p[1] for p in seen), default=10.0)
    f_high = min(5.0 * math.ceil(1.25 * f_top / 5.0), math.floor(top * 2) / 2)
    f_high = max(f_high, 5.0)
    mode = "up-down"
    notes = []
    # Amplitude: the unit sweep's linear response.
    u1 = sweep(fs, duration, f_low=0.0, f_high=f_high, amplitude=1.0, mode=mode,
               cycles=n_samples / fs / duration)
    y_s, y_q = test.respond(u1)
    per_unit_sensor = float(np.max(np.abs(y_s)))
    candidates = []  # (amplitude allowed, name)
    if per_unit_sensor > 0:
        candidates.append((MARGINS["sensor"] * test.full_scale / per_unit_sensor,
                           "sensor volts"))
    for q, y in zip(test.limited, y_q, strict=True):
        if q.kind == "gear" or not math.isfinite(q.limit):
            continue
        head = q.limit * MARGINS[q.kind] - abs(q.static)
        if head <= 0:
            raise ConfigError(
                f"{q.name}: the test's static {q.static:.4g} {q.unit} uses more than "
                f"{MARGINS[q.kind]:.0%} of its limit {q.limit:.4g} {q.unit} at this posture; "
                "choose a posture with less gravity load on the joint")
        peak = float(np.max(np.abs(y)))
        if peak > 0:
            candidates.append((head / peak, q.name))
    if not candidates:
        raise ConfigError("the linear model gives no response to the command")
    a_max, binding = min(candidates)
    amplitude = _round_down(a_max)
    notes.append(f"amplitude {amplitude:g} {test.command_unit}: the largest within the "
                 f"limits, set by {binding} ({_margin_text(binding, test)})")
    uses = []
    for q, y in zip(test.limited, y_q, strict=True):
        dyn = amplitude * float(np.max(np.abs(y)))
        peak = float(np.max(np.abs(q.static + amplitude * y)))
        uses.append(LimitUse(q.name, q.kind, q.static, peak, dyn, q.limit, q.unit,
                             binding=q.name == binding))
    if binding == "sensor volts":
        uses.append(LimitUse("sensor volts", "sensor", 0.0, amplitude * per_unit_sensor,
                             amplitude * per_unit_sensor, test.full_scale, "V", binding=True))
    else:
        uses.append(LimitUse("sensor volts", "sensor", 0.0, amplitude * per_unit_sensor,
                             amplitude * per_unit_sensor, test.full_scale, "V"))
    u = amplitude * u1
    # Blocks.
    covered_peaks = [p for p in seen if p[1] <= f_high]
    widths = [2 * p[3] * p[1] for p in covered_peaks if p[3] is not None]
    narrowest = min(widths, default=math.inf)
    options = []
    for nperseg in BLOCK_LENGTHS:
        noverlap = FrfSettings(nperseg=nperseg).noverlap
        try:
            layout = block_layout(n_samples, nperseg, noverlap, None, base.frf.discard)
        except SignalError:  # the record is too short for this block
            continue
        lowest = first_excited_line(fs, nperseg, f_low=0.0, f_high=f_high, duration=duration,
                                    mode=mode)
        check = sweep_check(u, fs, nperseg, noverlap, band=(lowest, f_high),
                            n_blocks=layout.n_blocks, discard=base.frf.discard)
        df = fs / nperseg
        options.append(BlockOption(nperseg, int(layout.n_blocks), float(df),
                                   bool(df <= narrowest / 3),
                                   tuple(check.dropouts)))
    if not options:
        raise ConfigError(f"{n_samples} samples are too few for blocks of "
                          f"{BLOCK_LENGTHS[0]} samples")
    good = [o for o in options if not o.dropouts and o.n_blocks >= MIN_BLOCKS]
    full = [o for o in good if o.resolves]
    pick = full[-1] if full else good[-1] if good else min(
        options, key=lambda o: (sum(b - a for a, b in o.dropouts), -o.nperseg))
    options = [BlockOption(o.nperseg, o.n_blocks, o.df, o.resolves, o.dropouts,
                           o is pick) for o in options]
    notes.append(_block_text(pick, narrowest, options))
    # Coherence.
    frf = FrfSettings(nperseg=pick.nperseg, n_blocks=pick.n_blocks, overlap=0.2,
                      discard=base.frf.discard)
    layout = block_layout(n_samples, frf.nperseg, frf.noverlap, frf.n_blocks, frf.discard)
    spec = cross_spectra(u, None, fs, layout, window=frf.window)
    first = first_excited_line(fs, pick.nperseg, f_low=0.0, f_high=f_high, duration=duration,
                               mode=mode)
    sel = (spec.f >= first) & (spec.f <= f_high)
    Hf = test.frf(spec.f[sel])
    s_out = np.abs(Hf) ** 2 * spec.pxx[sel][None]
    n_psd = 2 * test.noise**2 / fs  # one-sided density of white noise
    gamma = s_out / (s_out + n_psd)
    coh = tuple(SensorCoherence(name, float(np.mean(g)), float(np.min(g)),
                                float(np.mean(g < base.frf.min_coherence)))
                for name, g in zip(test.sensors, gamma, strict=True))
    res = tuple(Resonance(p[0], p[1], p[2], p[3], bool(first <= p[1] <= f_high)) for p in peaks
                if p[1] <= top)
    beyond = tuple(sorted({round(p[1], 2) for p in peaks if p[1] > top}))
    covered = sorted({round(r.frequency, 1) for r in res if r.covered})
    notes.insert(0, f"band 0–{f_high:g} Hz: 1.25 × the highest resonance a sensor sees "
                    f"({f_top:.1f} Hz), rounded up to 5 Hz, at most {top:.1f} Hz"
                    + (f"; covers {', '.join(f'{v:g}' for v in covered)} Hz" if covered
                       else ""))
    if beyond:
        notes.append(f"resonances above {top:.1f} Hz ({', '.join(f'{v:g}' for v in beyond)} "
                     "Hz) are beyond this sample rate")
    uncovered = [r for r in res if not r.covered]
    if uncovered:
        notes.append("below the first excited line "
                     f"({first:.2f} Hz): {', '.join(f'{r.frequency:.2f}' for r in uncovered)} "
                     "Hz, not measured")
    gears = [q for q in uses if q.kind == "gear"]
    if gears:
        held = [q.name.split(" ", 1)[1] for q in gears if not q.reverses]
        if held:
            notes.append("gear load not reversed (a backlash there stays closed and does not "
                         f"show): {', '.join(held)}")
    worst = min(coh, key=lambda c: c.mean)
    notes.append(f"expected coherence (noise only): mean {np.mean([c.mean for c in coh]):.3f}"
                 f", lowest sensor {worst.sensor} mean {worst.mean:.3f}")
    bands = dict(base.bands)
    bands["sweep"] = (float(first), float(f_high))
    plan = TestPlan(
        sample_rate=fs, n_samples=n_samples,
        excitation=SweepSettings(f_low=0.0, f_high=float(f_high), duration=duration,
                                 mode=mode, amplitude=amplitude),
        frf=frf, hilbert=base.hilbert, bands=bands)
    return Design(plan=plan, robot=test.robot, joint=test.joint, posture=test.posture,
                  command_unit=test.command_unit, resonances=res, beyond=beyond,
                  first_line=float(first), limits=tuple(uses), blocks=tuple(options),
                  coherence=coh, notes=tuple(notes))


def _margin_text(binding: str, test: LinearTest) -> str:
    if binding == "sensor volts":
        return f"{MARGINS['sensor']:.0%} of the A/D's ±{test.full_scale:g} V"
    q = next(q for q in test.limited if q.name == binding)
    static = q.static if abs(q.static) > 1e-9 * q.limit else 0.0
    return f"{MARGINS[q.kind]:.0%} of its limit {q.limit:.4g} {q.unit}, static " \
           f"{static:.3g} {q.unit} included"


def _block_text(pick: BlockOption, narrowest: float, options: Sequence[BlockOption]) -> str:
    why = []
    for o in options:
        if o.chosen:
            continue
        if o.dropouts:
            why.append(f"{o.nperseg}: drop-outs at "
                       + ", ".join(f"{a:.2f}–{b:.2f}" for a, b in o.dropouts[:3]) + " Hz")
        elif o.n_blocks < MIN_BLOCKS:
            why.append(f"{o.nperseg}: only {o.n_blocks} blocks")
        elif not o.resolves:
            why.append(f"{o.nperseg}: df {o.df:.3g} Hz too coarse")
        else:
            why.append(f"{o.nperseg}: fewer blocks" if o.nperseg > pick.nperseg
                       else f"{o.nperseg}: coarser")
    width = f"narrowest half-power width {narrowest:.2f} Hz" if math.isfinite(narrowest) \
        else "no resolved peak width"
    return (f"blocks of {pick.nperseg} ({pick.n_blocks} blocks, df {pick.df:.3g} Hz; "
            f"{width}" + ("; " + "; ".join(why) if why else "") + ")")


def _peaks(sensors, f, H) -> list[tuple[str, float, float, float | None]]:
    """(sensor, frequency, magnitude, half-power damping) of each sensor's FRF peaks."""
    out = []
    df = f[1] - f[0]
    for name, h in zip(sensors, H, strict=True):
        mag = np.abs(h)
        db = 20 * np.log10(np.maximum(mag, 1e-300))
        idx, _ = sp_signal.find_peaks(db, prominence=PROMINENCE_DB)
        for i in idx:
            level = mag[i] / math.sqrt(2)
            lo = i
            while lo > 0 and mag[lo] >= level:
                lo -= 1
            hi = i
            while hi < mag.size - 1 and mag[hi] >= level:
                hi += 1
            ok = mag[lo] < level and mag[hi] < level
            zeta = (hi - lo) * df / (2 * f[i]) if ok else None
            out.append((name, float(f[i]), float(mag[i]), zeta))
    return sorted(out, key=lambda p: (p[1], p[0]))


def _round_down(a: float) -> float:
    """Down to two significant digits."""
    if not a > 0:
        raise ConfigError("no positive amplitude keeps the test within its limits")
    e = math.floor(math.log10(a)) - 1
    return float(f"{math.floor(a / 10**e + 1e-9) * 10**e:.2g}")


# -- writing a plan ---------------------------------------------------------------------------


def plan_toml(plan: TestPlan, header: Sequence[str] = ()) -> str:
    """A plan as TOML text in :mod:`jointscope.plan`'s layout (comments from ``header``)."""
    d = plan.to_dict()
    lines = [f"# {h}" for h in header]
    if lines:
        lines.append("")
    for key in ("sample_rate", "n_samples"):
        lines.append(f"{key} = {_toml(d[key])}")
    for section in ("excitation", "frf", "hilbert"):
        lines += ["", f"[{section}]"]
        lines += [f"{k} = {_toml(v)}" for k, v in d[section].items()]
    lines += ["", "[bands]"]
    for k, v in d["bands"].items():
        lines.append(f'"{k}" = {_toml(list(v))}')
    return "\n".join(lines) + "\n"


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def write_plan(d: Design, path: str | Path) -> Path:
    """Write the design's plan TOML, complete or not at all (temporary name, rename)."""
    return write_atomically(path, d.plan_toml())
