"""Sweep harmonics against the Fourier series of memoryless nonlinearities and an LTI filter."""

import numpy as np
import pytest
from scipy import signal as sp_signal

from jointscope.errors import SignalError
from jointscope.signal.excitation import sweep_phase
from jointscope.signal.harmonics import sweep_harmonics

FS, DURATION, F_HIGH, A = 500.0, 30.0, 40.0, 0.3


def _command(mode="up-down", delay=0.0):
    t = np.arange(int(FS * DURATION)) / FS
    return A * np.sin(sweep_phase(t - delay, DURATION, 0.0, F_HIGH, mode) + 0.0)


def _harm(x, y, mode="up-down"):
    return sweep_harmonics(x, y, FS, duration=DURATION, f_low=0.0, f_high=F_HIGH, mode=mode,
                           orders=(1, 2, 3))


@pytest.mark.parametrize("mode", ["up", "up-down"])
def test_square_wave_third_harmonic_is_minus_a_third_of_the_first(mode):
    # sign(A sin φ) = (4/π)(sin φ + sin 3φ / 3 + …): referred to the command's phase the
    # first harmonic is 2/π, the third −2/(3π) (sin 3φ against (sin φ)³'s phasor, r³ = i),
    # the second 0.
    x = _command(mode)
    h = _harm(x, np.sign(x), mode)
    z1, z2, z3 = h.order(1), h.order(2), h.order(3)
    ok = np.isfinite(z3)
    assert ok.sum() >= 4
    # Band-edge leakage of the step-like wave: 2 % of the first harmonic.
    np.testing.assert_allclose(z1[ok], 2 / np.pi, atol=0.02 * 2 / np.pi)
    np.testing.assert_allclose(z3[ok], -2 / (3 * np.pi), atol=0.02 * 2 / np.pi)
    assert np.all(np.abs(z2[np.isfinite(z2)]) < 0.02 * 2 / np.pi)


def test_square_law_gives_the_second_harmonic_only():
    # (A sin φ)² = A²/2 − (A²/2) cos 2φ: referred to r² = −1, Z2 = +A²/4, Z3 = 0.
    x = _command()
    h = _harm(x, x**2)
    z2, z3 = h.order(2), h.order(3)
    np.testing.assert_allclose(z2[np.isfinite(z2)], A**2 / 4, rtol=1e-2)
    assert np.all(np.abs(z3[np.isfinite(z3)]) < 1e-3 * A**2)


def test_a_linear_filter_gives_its_frf_and_no_harmonics():
    # A 2nd-order low-pass at 25 Hz (ζ 0.3): the first harmonic against the command is its
    # FRF at the band centres (to 3 % where the FRF changes little over a 2 Hz band).
    x = _command()
    b, a = sp_signal.iirfilter(2, 25.0, btype="low", ftype="butter", fs=FS)
    y = sp_signal.lfilter(b, a, x)
    h = _harm(x, y)
    _, expected = sp_signal.freqz(b, a, worN=h.f, fs=FS)
    ok = np.isfinite(h.frf) & (h.f > 3.0)
    np.testing.assert_allclose(h.frf[ok], expected[ok], atol=0.03)
    z3 = h.order(3)
    assert np.nanmax(np.abs(z3)) < 1e-3 * np.nanmax(np.abs(h.order(1)))


def test_a_delay_of_the_recording_drops_out_of_the_square_wave():
    x = _command(delay=0.004)  # half a sample period of the 125 Hz robots: a tick late
    h = _harm(x, np.sign(x))
    ok = np.isfinite(h.order(3))
    np.testing.assert_allclose(h.order(3)[ok], -2 / (3 * np.pi), atol=0.03 * 2 / np.pi)


def test_batched_responses_keep_their_axes():
    x = _command()
    y = np.stack([x, 2 * x, np.sign(x)])
    h = _harm(x, y)
    assert h.values.shape == (3, h.f.size, 3)
    np.testing.assert_allclose(h.frf[1], 2 * h.frf[0])


def test_a_command_that_is_not_the_sweep_is_refused():
    rng = np.random.default_rng(1)
    x = rng.normal(size=int(FS * DURATION))
    with pytest.raises(SignalError, match="does not follow"):
        _harm(x, x)
    with pytest.raises(SignalError, match="start with 1"):
        sweep_harmonics(_command(), _command(), FS, duration=DURATION, f_low=0.0,
                        f_high=F_HIGH, orders=(2, 3))


def test_the_up_sweep_s_jump_back_loses_no_band():
    """Two cycles of an "up" sweep: the jump from f_high back to f_low leaves one sample of
    finite-difference frequency in a middle band, which must not void that band."""
    t = np.arange(int(FS * 2 * DURATION)) / FS
    x = A * np.sin(sweep_phase(t, DURATION, 0.0, F_HIGH, "up"))
    h = sweep_harmonics(x, x[None], FS, duration=DURATION, f_low=0.0, f_high=F_HIGH,
                        mode="up", orders=(1, 2, 3))
    # Every band but the lowest (under MIN_PERIODS periods a pass) — the jump's 20 Hz too.
    assert np.all(np.isfinite(h.command[1:])) and np.all(np.isfinite(h.order(1)[:, 1:]))
    np.testing.assert_allclose(h.frf[0, 1:], 1.0, atol=1e-3)


def test_bands_stop_at_f_max_while_the_phase_follows_the_plan():
    x = _command()
    h = sweep_harmonics(x, x[None], FS, duration=DURATION, f_low=0.0, f_high=F_HIGH,
                        mode="up-down", orders=(1, 2, 3), f_max=F_HIGH / 2)
    assert h.f.max() < F_HIGH / 2 and np.all(np.isfinite(h.order(1)[:, 2:]))
    np.testing.assert_allclose(h.frf[0, 2:], 1.0, atol=1e-3)
    assert np.all(np.isnan(h.order(3)[:, 3 * (h.f + 1.0) > F_HIGH / 2 + 1e-9]))


def test_a_command_with_nan_samples_is_refused():
    x = _command()
    x[100] = np.nan
    with pytest.raises(SignalError, match="does not follow"):
        _harm(x, x[None])
