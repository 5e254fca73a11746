"""The model-free kind rule (monitor/kind.py) on analytic resonances: a mode moved down is
backlash, a mode damped where it is is friction, and the fitted shift and damping change
are the true ones to first order."""

import dataclasses

import numpy as np
import pytest

from jointscope.monitor.kind import SHIFT_THRESHOLD, physics_kind

F = np.linspace(0.25, 60, 240)


def inertance(fn, zeta, f=F):
    r = f / fn
    return -r**2 / (1 - r**2 + 2j * zeta * r)


def frfs(modes):
    """Two sensors, each the sum of two modes with its own weights."""
    a = inertance(*modes[0]) + 0.5 * inertance(*modes[1])
    b = 0.3 * inertance(*modes[0]) + inertance(*modes[1])
    return np.vstack([a, b])


BASE = [(12.0, 0.05), (31.0, 0.04)]
LOG_BASE = np.log(np.abs(frfs(BASE)))
WEIGHT = np.full(LOG_BASE.shape, 0.95)


@pytest.mark.parametrize("factor", [0.995, 0.99, 0.98, 0.94, 0.9])
def test_a_mode_moved_down_is_backlash_and_its_shift_is_measured(factor):
    """First order: a shift small against the half-power width (2ζ = 8–10 %) is measured
    within 25 %; a larger one is underestimated but still called backlash."""
    moved = frfs([(fn * factor, z) for fn, z in BASE])
    k = physics_kind(F, moved, LOG_BASE, WEIGHT)
    assert k.kind == "backlash"
    if factor >= 0.98:
        assert k.shift == pytest.approx(np.log(factor), rel=0.25)
        assert abs(k.damping) < 0.25
    else:
        assert np.log(factor) < k.shift < -SHIFT_THRESHOLD


@pytest.mark.parametrize("factor", [1.3, 2.0])
def test_a_mode_damped_in_place_is_friction(factor):
    damped = frfs([(fn, z * factor) for fn, z in BASE])
    k = physics_kind(F, damped, LOG_BASE, WEIGHT)
    assert k.kind == "friction"
    assert abs(k.shift) < SHIFT_THRESHOLD
    assert k.damping == pytest.approx(np.log(factor), rel=0.35)


def test_stiffened_and_a_gain_change_are_friction_and_no_lines_is_none():
    stiff = frfs([(fn * 1.02, z) for fn, z in BASE])
    assert physics_kind(F, stiff, LOG_BASE, WEIGHT).kind == "friction"
    gained = 0.8 * frfs(BASE)
    k = physics_kind(F, gained, LOG_BASE, WEIGHT)
    assert k.gain == pytest.approx(np.log(0.8), abs=1e-6) and abs(k.shift) < 1e-6
    assert physics_kind(F, gained, LOG_BASE, np.zeros_like(WEIGHT)) is None


# -- the Hilbert rule on describing-function models ---------------------------------------

from jointscope.models.describing import backlash_sdof_frf, coulomb_sdof_frf  # noqa: E402
from jointscope.monitor.kind import (  # noqa: E402
    HILBERT_SHIFT_THRESHOLD,
    HilbertKind,
    hilbert_kind,
    mismatch_change_shape,
)
from jointscope.plan import TestPlan  # noqa: E402
from jointscope.signal.hilbert import hilbert_frf  # noqa: E402

# The thesis's SDOF of §3.3 (fn 10 Hz, ζ 0.05, m 1 kg, F 10 N) on 0.05–38.4 Hz.
DF = np.arange(1, 768) * 0.05
DF_ARGS = (10.0, 0.05, 1.0, 10.0)


def _with_baseline(G, G0):
    hp = TestPlan().hilbert

    def ht(g):
        return hilbert_frf(DF, g, form="inertance", method=hp.method, **hp.options())[None]

    H0, H = ht(G0), ht(G)
    lm0 = np.log(np.abs(G0))[None]
    return (DF, G[None], H, lm0, np.log(np.abs(H0 / G0[None])), np.full(lm0.shape, 0.95))


def test_backlash_sdof_reduces_to_the_linear_frf_without_a_gap():
    linear = coulomb_sdof_frf(DF, *DF_ARGS, 0.0)
    assert np.allclose(backlash_sdof_frf(DF, *DF_ARGS, 0.0), linear, rtol=1e-9)
    # With a gap the spring is softer at small amplitude: the resonance moves down.
    gapped = backlash_sdof_frf(DF, *DF_ARGS, 1e-3)
    assert DF[np.argmax(np.abs(gapped))] < DF[np.argmax(np.abs(linear))]


@pytest.mark.parametrize("ratio", [0.05, 0.1, 0.2, 0.3, 0.5])
def test_coulomb_friction_distorts_the_mismatch_evenly_and_is_called_friction(ratio):
    """A damping nonlinearity: the transform's change is even about the resonance (its
    damping part grows with R/F), with a shift far below the threshold (≤ 0.0015)."""
    G0 = coulomb_sdof_frf(DF, *DF_ARGS, 0.0)
    k = hilbert_kind([_with_baseline(coulomb_sdof_frf(DF, *DF_ARGS, ratio * 10.0), G0)])
    assert k.kind == "friction" and k.tests == 1
    assert abs(k.shift) < 0.5 * HILBERT_SHIFT_THRESHOLD
    assert k.damping > ratio  # ≈ 1.3 R/F: the even part dominates


@pytest.mark.parametrize("half_gap", [1e-3, 2e-3, 3e-3])
def test_a_gap_skews_the_mismatch_and_is_called_backlash(half_gap):
    """A stiffness growing with the amplitude: the transform's resonance sits above the
    FRF's, an odd distortion (shift +0.004 to +0.09 for gaps of 4–12 % of the resonant
    amplitude, 2.5 cm)."""
    G0 = coulomb_sdof_frf(DF, *DF_ARGS, 0.0)
    k = hilbert_kind([_with_baseline(backlash_sdof_frf(DF, *DF_ARGS, half_gap), G0)])
    assert k.kind == "backlash" and k.shift > HILBERT_SHIFT_THRESHOLD


def test_hilbert_kind_sums_the_visits_tests_and_needs_lines():
    G0 = coulomb_sdof_frf(DF, *DF_ARGS, 0.0)
    one = _with_baseline(backlash_sdof_frf(DF, *DF_ARGS, 1e-3), G0)
    single = mismatch_change_shape(*one)
    both = hilbert_kind([one, one])
    assert both.shift == pytest.approx(2 * single[0]) and both.lines == 2 * single[2]
    assert HilbertKind.from_dict(both.to_dict()) == both
    dead = (*one[:5], np.zeros_like(one[5]))
    assert hilbert_kind([dead]) is None and mismatch_change_shape(*dead) is None


# -- the harmonics rule -----------------------------------------------------------------

from scipy import signal as sp_signal  # noqa: E402

from jointscope.monitor.baseline import build_baseline, with_harmonics  # noqa: E402
from jointscope.monitor.kind import EVEN_EXCESS, harmonic_kind  # noqa: E402
from jointscope.signal.excitation import sweep_phase  # noqa: E402
from jointscope.signal.harmonics import sweep_harmonics  # noqa: E402

FS, DURATION, F_LOW, F_HIGH, AMPLITUDE = 500.0, 30.0, 2.0, 40.0, 0.3
T = np.arange(int(FS * DURATION)) / FS
COMMAND = AMPLITUDE * np.sin(sweep_phase(T, DURATION, F_LOW, F_HIGH, "up-down"))
# The drive's closed loop, command to sensor: a 15 Hz second-order low-pass.
LOOP = sp_signal.lti(*sp_signal.butter(2, 2 * np.pi * 15.0, analog=True))


def _harmonics_of(drive_input, rng, noise=1e-4):
    """The sensor's harmonics per unit command of the loop driven by ``drive_input``."""
    y = sp_signal.lsim(LOOP, drive_input, T)[1] + noise * rng.standard_normal(T.size)
    h = sweep_harmonics(COMMAND, y[None], FS, duration=DURATION, f_low=F_LOW, f_high=F_HIGH)
    with np.errstate(invalid="ignore"):
        return h.f, h.values / h.command[:, None]


def _baseline(rng, n=4):
    hs = [_harmonics_of(COMMAND, rng) for _ in range(n)]
    lines = 20
    b = build_baseline(("s",), ("x",), np.zeros((n, 1, 1)), np.ones((n, 1, lines)),
                       np.ones((n, 1, lines)), np.full((n, 1, lines), 0.9))
    return with_harmonics(b, hs[0][0], np.stack([z for _, z in hs]))


@pytest.mark.parametrize("size", [0.01, 0.03])
def test_coulomb_friction_acting_as_a_command_error_is_called_friction(size):
    """The rule's physics: a Coulomb torque F·sign(q̇) against the velocity loop is a command
    error of F/k_v·sign(command); its third harmonic through the loop, referred to the loop's
    own FRF at 3f, is that of −sign(command): real and positive."""
    rng = np.random.default_rng(3)
    base = _baseline(rng)
    f, z = _harmonics_of(COMMAND - size * np.sign(COMMAND), rng)
    k = harmonic_kind(f, z, base)
    assert k.kind == "friction" and k.phase > 0.999 and k.bands >= 4
    assert k.even < EVEN_EXCESS  # a symmetric torque makes no even harmonics


@pytest.mark.parametrize("turn_deg", [100.0, 180.0, -120.0])
def test_a_third_harmonic_turned_into_the_other_half_plane_is_called_backlash(turn_deg):
    """The change's third harmonic c·e^{iφ}·G(3f): the rule's phase is cos φ, exactly."""
    rng = np.random.default_rng(4)
    base = _baseline(rng)
    f, z = _harmonics_of(COMMAND, rng)
    g3 = np.interp(3 * f, f, z[0, :, 0].real) + 1j * np.interp(3 * f, f, z[0, :, 0].imag)
    z = z.copy()
    z[0, :, 2] = base.harmonic_mean[0, :, 2] + 0.01 * np.exp(1j * np.radians(turn_deg)) * g3
    z[0, 3 * f > f[-1], 2] = np.nan
    k = harmonic_kind(f, z, base)
    assert k.phase == pytest.approx(np.cos(np.radians(turn_deg)), abs=1e-9)
    assert k.kind == "backlash"


def test_even_harmonics_rising_over_the_odd_ones_are_a_gap():
    """A gear carrying load crosses its gap one way: an asymmetric (half-wave) distortion,
    whose second harmonic friction on the symmetric sweep cannot make."""
    rng = np.random.default_rng(5)
    base = _baseline(rng)
    f, z = _harmonics_of(COMMAND - 0.02 * np.maximum(COMMAND, 0.0) / AMPLITUDE, rng)
    k = harmonic_kind(f, z, base)
    assert k.even > 1.0 and k.kind == "backlash"


def test_without_harmonics_or_on_other_bands_the_rule_says_nothing():
    rng = np.random.default_rng(6)
    base = _baseline(rng)
    f, z = _harmonics_of(COMMAND, rng)
    assert harmonic_kind(f[:-1], z[:, :-1], base) is None  # other bands
    assert harmonic_kind(f, np.full_like(z, np.nan), base) is None  # no third harmonic
    no_harmonics = dataclasses.replace(base, harmonic_f=None, harmonic_mean=None,
                                       harmonic_power=None)
    assert harmonic_kind(f, z, no_harmonics) is None
    k = harmonic_kind(f, z, base)
    assert type(k).from_dict(k.to_dict()) == k


def _play(x, half_gap):
    """A play operator: the output follows x only once x has crossed the gap."""
    out = np.empty_like(x)
    o = x[0]
    for i, xi in enumerate(x):
        o = min(max(o, xi - half_gap), xi + half_gap)
        out[i] = o
    return out


@pytest.mark.parametrize("half_gap", [2e-4, 1e-3])
def test_a_pure_lost_motion_with_no_inertia_behind_it_reads_as_friction(half_gap):
    """The rule's known limit (method.md §11): a gap's harmonic lands in the other
    half-plane because the gear's torque, not the velocity, crosses it; a massless play
    ahead of the loop loses motion at the velocity's reversals as friction does, and is
    read as friction. A gear's gap on the twins is not (validation.md)."""
    rng = np.random.default_rng(7)
    base = _baseline(rng)
    position = np.cumsum(COMMAND) / FS
    f, z = _harmonics_of(np.gradient(_play(position, half_gap), 1 / FS), rng)
    k = harmonic_kind(f, z, base)
    assert k.kind == "friction" and 0.5 < k.phase < 0.9


@pytest.mark.parametrize("stored", [{}, {"kind": "wear"}, {"kind": "friction", "phase": None},
                                    {"kind": "backlash", "bands": "x", "even": "y"}, []])
def test_a_damaged_stored_harmonic_kind_reads_as_no_kind_or_with_nan(stored):
    from jointscope.monitor.kind import HarmonicKind

    k = HarmonicKind.from_dict(stored)
    if isinstance(stored, dict) and stored.get("kind") in ("friction", "backlash"):
        assert k.kind == stored["kind"] and k.bands == 0 and np.isnan(k.phase)
    else:
        assert k is None
