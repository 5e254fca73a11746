"""The model-free kind rule (monitor/kind.py) on analytic resonances: a mode moved down is
backlash, a mode damped where it is is friction, and the fitted shift and damping change
are the true ones to first order."""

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
