"""Synthetic recordings for the pipeline tests: the thesis sweep through known filters."""

import numpy as np
from scipy import signal as sp_signal

from jointscope.recording import Channel, Recording
from jointscope.signal import sweep


def resonator(fs, fn, zeta):
    wn = 2 * np.pi * fn
    # Inertance-like: acceleration of a mass on a spring and damper, s²/(s² + 2ζωₙs + ωₙ²).
    return sp_signal.bilinear([1, 0, 0], [1, 2 * zeta * wn, wn**2], fs=fs)


def linear_recording(fs=125.0, n=4250, seed=0, noise=1e-3):
    """Sweep excitation and three accelerometer-like responses of linear resonators."""
    x = sweep(fs, 30.0, f_high=60.0, amplitude=0.5, mode="up-down", cycles=n / fs / 30.0)
    rng = np.random.default_rng(seed)
    ys = []
    for fn, z in ((8.0, 0.1), (20.0, 0.08), (35.0, 0.06)):
        b, a = resonator(fs, fn, z)
        y = sp_signal.lfilter(b, a, x)
        ys.append(y + noise * np.std(y) * rng.standard_normal(n))
    channels = [Channel("u", "excitation", "velocity_command", "V")] + [
        Channel(name, "response", "acceleration", "V", location=loc)
        for name, loc in (("A", "link1"), ("B", "link1-end"), ("C", "link2"))
    ]
    return Recording.from_arrays(fs, channels, [x, *ys], {"robot": "test"})


def platform_probe() -> str:
    """A fingerprint of how this machine computes the twin: the SHA-256 of every test of the
    reduced detection suite — its recording's samples and its analysed FRFs and Hilbert
    transforms, as float64 bytes.

    Why: the twin's exact stick-slip turns a rounding difference in the last bit (another
    BLAS kernel, another CPU: OPENBLAS_CORETYPE alone moves a healthy test's score by 3 %)
    into another, equally valid trajectory, so decisions recorded on one machine are
    reproduced to 1e-9 only where this fingerprint is the same. Every test, not the first
    alone: on 2026-12-25 a machine computed the suite's first test bit for bit as the
    recording machine had and its eleventh (the first held-out one) not (a score 0.6 %
    apart)."""
    import hashlib

    from jointscope.analysis import analyze
    from jointscope.workflows.detection import Suite

    suite = Suite.reduced()
    h = hashlib.sha256()
    for case in suite.cases():
        rec = suite.simulate(case)
        result = analyze(rec, suite.plan(case.excited))
        for name in rec.names:
            h.update(np.ascontiguousarray(rec.samples(name), dtype=np.float64).tobytes())
        for ch in result.channels.values():
            h.update(np.ascontiguousarray(ch.frf.values, dtype=np.complex128).tobytes())
            h.update(np.ascontiguousarray(ch.htf, dtype=np.complex128).tobytes())
    return h.hexdigest()
