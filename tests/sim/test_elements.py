"""Friction and backlash elements on their own."""

import numpy as np
import pytest

from jointscope.errors import ConfigError
from jointscope.sim import Friction, backlash_force, sliding_friction, stick_slip_step


def test_sliding_friction_stribeck_and_viscous():
    fc, fs, vs, b = 1.0, 1.5, 0.01, 0.2
    assert sliding_friction(1e-9, fc, fs, vs, b) == pytest.approx(-fs, rel=1e-6)
    assert sliding_friction(-1e-9, fc, fs, vs, b) == pytest.approx(fs, rel=1e-6)
    assert sliding_friction(1.0, fc, fs, vs, b) == pytest.approx(-(fc + b), rel=1e-9)
    assert sliding_friction(vs, fc, fs, vs, b) == pytest.approx(-(fc + 0.5 * np.exp(-1) + b * vs))


def test_stick_slip_holds_below_break_away_and_slides_above():
    # At rest with a push below F_s: stays exactly at rest, friction balances the push.
    v, f = stick_slip_step(0.0, 1.2, 2.0, 1e-3, 1.0, 1.5, 0.01, 0.0)
    assert v == 0.0 and f == pytest.approx(-1.2)
    # A push above F_s breaks away in its direction.
    v, f = stick_slip_step(0.0, 2.0, 2.0, 1e-3, 1.0, 1.5, 0.01, 0.0)
    assert v > 0 and f == pytest.approx(-1.0)
    # Sliding that would reverse within the step stops exactly at zero.
    v, f = stick_slip_step(1e-4, -0.5, 1.0, 1e-3, 1.0, 1.0, 0.01, 0.0)
    assert v == 0.0
    # Sliding on: kinetic friction opposes motion.
    v, f = stick_slip_step(0.5, 0.0, 1.0, 1e-3, 1.0, 1.0, 0.01, 0.0)
    assert v == pytest.approx(0.5 - 1e-3) and f == pytest.approx(-1.0)


def test_backlash_dead_zone_contact_only_pushes():
    g, k, c = 0.01, 1000.0, 5.0
    assert backlash_force(0.005, 1.0, g, k, c) == 0.0
    assert backlash_force(0.02, 0.0, g, k, c) == pytest.approx(10.0)
    assert backlash_force(-0.02, 0.0, g, k, c) == pytest.approx(-10.0)
    # Separating fast: the damper would pull, contact cannot.
    assert backlash_force(0.0101, -10.0, g, k, c) == 0.0
    assert backlash_force(-0.0101, 10.0, g, k, c) == 0.0


def test_friction_parameters_are_checked():
    with pytest.raises(ConfigError):
        Friction(coulomb=-1.0)
    with pytest.raises(ConfigError):
        Friction(coulomb=2.0, static=1.0)
    with pytest.raises(ConfigError):
        Friction(stribeck_velocity=0.0)
    assert Friction(coulomb=2.0).break_away == 2.0
