"""Benchmark: batched analysis of a fleet's records vs a per-record loop in the thesis's style.

1000 records, 4 response channels, 4250 samples, default plan (thesis §4.3). Both produce the
same outputs per channel: FRF, coherence, HTF and every indicator on the plan's bands. The
loop does it as a straightforward port of the thesis's MATLAB would (its ``spectrum`` call
gives Pxx, Pyy, Pxy, H1 and coherence): scipy.signal.csd and welch per channel, the
Appendix B transform (method="kao") and the indicators, one channel at a time. The batched
path is one call of jointscope.analysis.analyze_arrays on all records (which works through
them in cache-sized chunks).

Run:  OMP_NUM_THREADS=1 taskset -c 0 python benchmarks/batch_analysis.py [--records 1000]
      [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from scipy import signal as sp_signal

from jointscope.analysis import analyze_arrays
from jointscope.plan import TestPlan
from jointscope.signal import compute_indicators, hilbert_frf, sweep


def make_records(n_records: int, n_channels: int = 4, seed: int = 0):
    plan = TestPlan()
    fs = plan.sample_rate
    x = sweep(fs, 30.0, f_high=60.0, amplitude=0.5, mode="up-down", cycles=4250 / fs / 30)
    rng = np.random.default_rng(seed)
    filters = []
    for fn in np.linspace(6, 45, n_channels):
        wn = 2 * np.pi * fn
        filters.append(sp_signal.bilinear([1, 0, 0], [1, 0.2 * wn, wn**2], fs=fs))
    y1 = np.stack([sp_signal.lfilter(b, a, x) for b, a in filters])
    y = y1[None] * (1 + 0.05 * rng.standard_normal((n_records, n_channels, 1)))
    y = y + 1e-3 * rng.standard_normal(y.shape)
    xs = np.broadcast_to(x, (n_records, x.size)).copy()
    return xs, y, fs, plan


def per_record_loop(xs, ys, fs, plan):
    fr = plan.frf
    start, stop = fr.discard, plan.samples_needed
    bands = plan.resolved_bands(fs / 2)
    kw = {"fs": fs, "nperseg": fr.nperseg, "noverlap": fr.noverlap}
    out = np.empty(ys.shape[:2])
    for r in range(xs.shape[0]):
        x = xs[r, start:stop]
        for c in range(ys.shape[1]):
            y = ys[r, c, start:stop]
            f, pxy = sp_signal.csd(x, y, **kw)
            _, pxx = sp_signal.welch(x, **kw)
            _, pyy = sp_signal.welch(y, **kw)
            G = pxy / pxx
            coherence = np.abs(pxy) ** 2 / (pxx * pyy)
            G[0] = 0.0
            H = hilbert_frf(f, G, method="kao")
            ind = compute_indicators(f, G, H, bands)
            out[r, c] = ind["rms_ratio:0-30"] + 0 * coherence[1]
    return out


def literal_loop(xs, ys, fs, plan):
    """The issue's wording: scipy.signal.csd per channel, then the Appendix B transform
    (H1 = Pxy/Pxx, no coherence, no indicators) — less output than the batched path."""
    fr = plan.frf
    start, stop = fr.discard, plan.samples_needed
    kw = {"fs": fs, "nperseg": fr.nperseg, "noverlap": fr.noverlap}
    out = []
    for r in range(xs.shape[0]):
        x = xs[r, start:stop]
        _, pxx = sp_signal.welch(x, **kw)
        for c in range(ys.shape[1]):
            f, pxy = sp_signal.csd(x, ys[r, c, start:stop], **kw)
            G = pxy / pxx
            G[0] = 0.0
            out.append(hilbert_frf(f, G, method="kao"))
    return out


def batched(xs, ys, fs, plan):
    return analyze_arrays(xs[:, None, :], ys, fs, plan).indicators["rms_ratio:0-30"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3,
                    help="timed runs of each path, interleaved; the fastest counts")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    xs, ys, fs, plan = make_records(args.records)
    batched(xs[:4], ys[:4], fs, plan)  # warm caches (kernel FFTs, tail weights)
    per_record_loop(xs[:2], ys[:2], fs, plan)
    # Interleaved repeats, minimum of each: robust against other load on the machine.
    t_batch = t_loop = t_literal = np.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        batched(xs, ys, fs, plan)
        t_batch = min(t_batch, time.perf_counter() - t0)
        t0 = time.perf_counter()
        per_record_loop(xs, ys, fs, plan)
        t_loop = min(t_loop, time.perf_counter() - t0)
        t0 = time.perf_counter()
        literal_loop(xs, ys, fs, plan)
        t_literal = min(t_literal, time.perf_counter() - t0)
    result = {
        "records": args.records,
        "channels": ys.shape[1],
        "samples": ys.shape[2],
        "cpu_count": os.cpu_count(),
        "batched_s": round(t_batch, 3),
        "loop_s": round(t_loop, 3),
        "batched_records_per_s": round(args.records / t_batch, 1),
        "loop_records_per_s": round(args.records / t_loop, 1),
        "speedup": round(t_loop / t_batch, 1),
        "literal_loop_s": round(t_literal, 3),
        "literal_loop_records_per_s": round(args.records / t_literal, 1),
        "speedup_vs_literal_loop": round(t_literal / t_batch, 1),
    }
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>24}: {v}")


if __name__ == "__main__":
    main()
