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
