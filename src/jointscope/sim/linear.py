"""A linear test rig: the plan's sweep through inertance resonators, one per sensor."""

from __future__ import annotations

import numpy as np
from scipy import signal as sp_signal

from jointscope.plan import TestPlan
from jointscope.recording import Channel, Recording
from jointscope.signal import sweep

#: (sensor, location, natural frequency [Hz], damping ratio)
SENSORS = (("A", "link1@1/7", 8.0, 0.1), ("B", "link1@elbow", 20.0, 0.08),
           ("C", "link2@elbow", 35.0, 0.06))


def linear_rig_recording(plan: TestPlan | None = None, *, noise: float = 1e-3,
                         seed: int = 0) -> Recording:
    """Recording of the plan's sweep through s²/(s² + 2ζωₙs + ωₙ²) resonators (bilinear).

    Parameters
    ----------
    plan : TestPlan
        Sample rate, record length and sweep (default: the thesis's).
    noise : float
        Output noise, as a fraction of each response's standard deviation.
    seed : int
        Seed of the noise.
    """
    plan = plan or TestPlan()
    fs, ex = plan.sample_rate, plan.excitation
    x = sweep(fs, ex.duration, f_low=ex.f_low, f_high=ex.f_high, amplitude=ex.amplitude,
              mode=ex.mode, cycles=plan.n_samples / fs / ex.duration)
    rng = np.random.default_rng(seed)
    ys = []
    for _, _, fn, zeta in SENSORS:
        wn = 2 * np.pi * fn
        b, a = sp_signal.bilinear([1, 0, 0], [1, 2 * zeta * wn, wn**2], fs=fs)
        y = sp_signal.lfilter(b, a, x)
        ys.append(y + noise * np.std(y) * rng.standard_normal(y.size))
    channels = [Channel("u", "excitation", "velocity_command", "V", "shoulder")] + [
        Channel(name, "response", "acceleration", "m/s^2", loc) for name, loc, _, _ in SENSORS
    ]
    return Recording.from_arrays(fs, channels, [x, *ys], {"rig": "linear", "seed": seed})
