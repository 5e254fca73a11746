"""Print the measured accuracy of the numeric core (the numbers in docs/validation.md).

Run:  python benchmarks/validate_core.py [path/to/shared/data]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy import signal as sp_signal

from jointscope import io
from jointscope.analysis import analyze
from jointscope.models import coulomb_sdof_frf, sdof_frf
from jointscope.plan import TestPlan
from jointscope.signal import (
    band_noise,
    estimate_frf,
    hilbert_frf,
    peak_ratio,
    rms_ratio,
    shape_moments,
    sweep,
)


def grid(df, f_max=25.6):
    return np.arange(0.0, f_max + df / 2, df)


def sdof_table() -> None:
    print("## Linear SDOF (m = 1, fn = 10 Hz, ζ = 0.1, inertance, 0–25.6 Hz)\n")
    print("| method | df [Hz] | range | rms_ratio 1–25.6 Hz | peak ratio 5–15 Hz | min Re(H/G) |")
    print("|---|---|---|---|---|---|")
    rows = [
        ("exact", 0.05, 1.0, {}),
        ("exact, mass-line tail only", 0.05, 1.0, {"tail_terms": 1}),
        ("exact, no tail", 0.05, 1.0, {"tail": False}),
        ("exact, receptance work form", 0.05, 1.0, {"work_form": "receptance"}),
        ("quadrature", 0.05, 1.0, {}),
        ("kao, full null buffer (Fig. 3.1b/3.2c)", 0.05, 1.0, {"null_buffer": 1.0}),
        ("kao, 1.5× range + half buffer (Fig. 3.4)", 0.05, 1.5, {"null_buffer": 1 / 3}),
        ("kao, no null buffer (Fig. 3.1a)", 0.2, 1.0, {"null_buffer": 0.0}),
        ("kao, full null buffer (Fig. 3.1b)", 0.2, 1.0, {"null_buffer": 1.0}),
        ("kao, full null buffer (Fig. 3.2b)", 0.1, 1.0, {"null_buffer": 1.0}),
        ("kao, 2× range, no buffer (Fig. 3.3a)", 0.1, 2.0, {"null_buffer": 0.0}),
        ("kao, 1.5× range + half buffer (Fig. 3.3b)", 0.1, 1.5, {"null_buffer": 1 / 3}),
    ]
    for label, df, ext, opts in rows:
        method = label.split(",")[0].split(" ")[0]
        f = grid(df, 25.6 * ext)
        G = sdof_frf(f, 10.0, 0.1)
        H = hilbert_frf(f, G, method=method, **opts)
        m = (f >= 1) & (f <= 25.6)
        print(f"| {label} | {df} | 0–{25.6 * ext:g} Hz | {rms_ratio(f, G, H, (1, 25.6)):.4f} | "
              f"{peak_ratio(f, G, H, (5, 15)):.4f} | {np.min((H[m] / G[m]).real):.4f} |")
    print()


def coulomb_table() -> None:
    print("## Coulomb-friction SDOF, describing function (F = 10, thesis §3.3 setup: "
          "FRF on 0–38.4 Hz at 0.05 Hz, HT exact)\n")
    print("| R/F | solution | peak ratio 5–15 | rms_ratio 5–15 | rms_ratio 0–25 | HTF skewness "
          "| HTF kurtosis |")
    print("|---|---|---|---|---|---|---|")
    f = grid(0.05, 38.4)
    for solution in ("simplified", "quadratic"):
        for r in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6):
            G = coulomb_sdof_frf(f, 10.0, 0.1, 1.0, 10.0, 10.0 * r, solution=solution)
            H = hilbert_frf(f, G)
            sm = shape_moments(f, H, G, (5, 15))
            print(f"| {r:.1f} | {solution} | {peak_ratio(f, G, H, (5, 15)):.4f} | "
                  f"{rms_ratio(f, G, H, (5, 15)):.4f} | {rms_ratio(f, G, H, (0.5, 25)):.4f} | "
                  f"{sm.skewness:.3f} | {sm.kurtosis:.3f} |")
    print()


def frf_table() -> None:
    print("## H1 against the exact FRF of digital resonators (fs = 125 Hz, default plan)\n")
    print("| excitation | mode | lines with γ² > 0.99 | median complex error | "
          "max magnitude error [dB] |")
    print("|---|---|---|---|---|")
    fs = 125.0
    for kind in ("sweep", "noise"):
        if kind == "noise":
            x = band_noise(fs, 34.0, f_high=60.0, rng=np.random.default_rng(7))
        else:
            x = sweep(fs, 30.0, f_high=60.0, amplitude=0.5, mode="up-down", cycles=34 / 30)
        for fn, z in ((12.0, 0.05), (30.0, 0.03)):
            wn = 2 * np.pi * fn
            b, a = sp_signal.bilinear([wn**2], [1, 2 * z * wn, wn**2], fs=fs)
            y = sp_signal.lfilter(b, a, x)
            frf = estimate_frf(x, y, fs, nperseg=512, n_blocks=10, discard=20)
            _, truth = sp_signal.freqz(b, a, worN=frf.f, fs=fs)
            good = (frf.coherence > 0.99) & (frf.f > 0.5) & (frf.f < 58)
            err = np.abs(frf.values[good] / truth[good] - 1)
            db = np.abs(20 * np.log10(np.abs(frf.values[good] / truth[good])))
            print(f"| {kind} | {fn:g} Hz, ζ = {z} | {good.mean():.0%} | {np.median(err):.4f} | "
                  f"{db.max():.2f} |")
    print()


def daisy(data: Path) -> None:
    path = data / "daisy_robot_arm.dat"
    if not path.exists():
        print(f"(DaISy data not found at {path})")
        return
    rec = io.read(path, format="table", sample_rate=1.0)
    base = {"sample_rate": 1.0, "n_samples": 1024, "excitation.f_high": 0.2,
            "frf.discard": 0, "bands": {"excited": [0.0, 0.2], "m1": [0.04, 0.08],
                                        "m2": [0.1, 0.15]}}
    odd = {**base, "frf.nperseg": 512, "frf.overlap": 0.0, "frf.window": "boxcar",
           "frf.odd_harmonics": True, "frf.n_blocks": 2}
    plans = {
        "odd harmonics, 2 half periods, boxcar": odd,
        "same, inertance work form": {**odd, "hilbert.work_form": "inertance"},
        "Hann 512, 67 % overlap": {**base, "frf.nperseg": 512, "frf.overlap": 0.67,
                                   "frf.n_blocks": "auto"},
        "Hann 256, 50 % overlap": {**base, "frf.nperseg": 256, "frf.overlap": 0.5,
                                   "frf.n_blocks": "auto"},
    }
    print("## DaISy robot arm (1024 samples, fs = 1 cycle/sample)\n")
    print("| plan | blocks | mean γ² 0–0.2 | mode 1 f, γ² | mode 2 f, γ² | rms_ratio 0–0.2 "
          "| NPR 0–0.2 | peak ratio mode 1, 2 |")
    print("|---|---|---|---|---|---|---|---|")
    for label, over in plans.items():
        res = analyze(rec, TestPlan().with_overrides(over)).channels["ch1"]
        f, G, c = res.frf.f, np.abs(res.frf.values), res.frf.coherence
        cells = []
        for lo, hi in ((0.04, 0.08), (0.1, 0.15)):
            band = (f >= lo) & (f <= hi)
            i = np.flatnonzero(band)[np.argmax(G[band])]
            cells.append(f"{f[i]:.4f}, {c[i]:.3f}")
        ex = (f > 0) & (f < 0.2)
        print(f"| {label} | {res.frf.n_blocks} | {c[ex].mean():.3f} | {cells[0]} | {cells[1]} "
              f"| {res.indicators['rms_ratio:excited']:.1f} | "
              f"{res.indicators['npr:excited']:.3f} | {res.indicators['peak_ratio:m1']:.3f}, "
              f"{res.indicators['peak_ratio:m2']:.3f} |")
    print()


def rig_table() -> None:
    from jointscope.analysis import analyze_arrays
    from jointscope.sim import linear_rig_recording

    print("## Linear test rig (jointscope demo): default plan, modes at 8, 20, 35 Hz\n")
    print("| output noise | rms_ratio 0–30 Hz A, B, C | rms_ratio full A, B, C | NPR full "
          "A, B, C |")
    print("|---|---|---|---|")
    for noise in (0.0, 1e-3, 1e-2):
        rec = linear_rig_recording(noise=noise)
        b = analyze_arrays(rec.data[0], rec.data[1:], rec.sample_rate, TestPlan())
        cells = [", ".join(f"{v:.3f}" for v in b.indicators[k])
                 for k in ("rms_ratio:0-30", "rms_ratio:full", "npr:full")]
        print(f"| {noise:g} | {cells[0]} | {cells[1]} | {cells[2]} |")
    print()


def main() -> None:
    data = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / \
        "shared" / "data"
    sdof_table()
    coulomb_table()
    frf_table()
    rig_table()
    daisy(data)


if __name__ == "__main__":
    main()
