"""Friction SDOF against closed-form results."""

import numpy as np
import pytest

from jointscope.models import coulomb_sdof_frf, den_hartog_amplitude, sdof_frf
from jointscope.sim import Friction, simulate_sdof

FN, ZETA, F0 = 10.0, 0.1, 10.0
DT = 1 / (FN * 2000)


def steady_amplitude(f, ratio, zeta=ZETA, seconds=30.0):
    t = DT * np.arange(1, int(seconds / DT) + 1)
    res = simulate_sdof(F0 * np.sin(2 * np.pi * f * t), DT, fn=FN, zeta=zeta,
                        friction=Friction(coulomb=ratio * F0))
    last = res.x[t > seconds - 2.0]
    return (last.max() - last.min()) / 2, res


@pytest.mark.parametrize("ratio", [0.1, 0.3, 0.5])
def test_resonance_amplitude_matches_den_hartog(ratio):
    amp, res = steady_amplitude(FN, ratio)
    exact = den_hartog_amplitude(FN, FN, ZETA, 1.0, F0, ratio * F0)
    assert amp == pytest.approx(exact, rel=0.02)
    # The describing function's quadratic solution is close at resonance too (Eq. 3.52).
    df = abs(coulomb_sdof_frf(np.array([FN]), FN, ZETA, 1.0, F0, ratio * F0, "receptance"))
    assert amp == pytest.approx(df[0] * F0, rel=0.01)
    assert not np.any(res.stuck[-4000:])  # two stops per cycle, no sticking


def test_linear_case_matches_frf():
    amp, _ = steady_amplitude(7.0, 0.0)
    exact = abs(sdof_frf(np.array([7.0]), FN, ZETA, form="receptance"))[0] * F0
    assert amp == pytest.approx(exact, rel=0.01)


def test_sticking_is_real_at_high_friction():
    """R/F = 0.9 > π/4: the describing function says no motion; the mass moves and sticks."""
    _, res = steady_amplitude(3.0, 0.9, zeta=0.05)
    v = res.v[-40000:]
    assert 0.2 < np.mean(v == 0.0) < 0.9
    # Sticking lasts over finite intervals (runs of many steps), not isolated zero crossings.
    at_rest = np.concatenate([[0], (v == 0.0).astype(int), [0]])
    runs = np.flatnonzero(np.diff(at_rest) == -1) - np.flatnonzero(np.diff(at_rest) == 1)
    assert runs.max() > 500
    assert np.ptp(res.x[-40000:]) > 0  # and it does move


def test_no_motion_once_friction_exceeds_force():
    _, res = steady_amplitude(3.0, 1.05, zeta=0.05, seconds=5.0)
    assert np.all(res.v == 0.0) and np.all(res.x == 0.0)
