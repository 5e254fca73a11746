"""Figures of a test (matplotlib, Agg): the thesis's Figs. 4.14/4.19 and 4.15/4.20 and more.

Every function takes arrays (or a ChannelResult), draws on a new Figure and returns it; none
shows a window. Needs the ``report`` extra (matplotlib).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # no display; figures are files or inline images
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

UNITS = {"inertance": "(m/s²)/V", "mobility": "(m/s)/V", "receptance": "m/V"}


def _db(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20 * np.log10(np.abs(x))


def frf_htf(f: np.ndarray, G: np.ndarray, H: np.ndarray, *, title: str = "",
            form: str = "inertance", coherence: np.ndarray | None = None) -> Figure:
    """Magnitude [dB] and phase of the FRF with its Hilbert transform (Figs. 4.14, 4.19),
    and the coherence below if given."""
    rows = 3 if coherence is not None else 2
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(8, 2.4 * rows + 0.6),
                             layout="constrained")
    ax = axes[0]
    ax.plot(f[1:], _db(G[1:]), label="FRF G", lw=1.4)
    ax.plot(f[1:], _db(H[1:]), ":", label="Hilbert transform H", lw=1.6)
    ax.set_ylabel(f"|G| [dB re 1 {UNITS.get(form, '')}]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[1]
    ax.plot(f[1:], np.degrees(np.angle(G[1:])), lw=1.4, label="FRF G")
    ax.plot(f[1:], np.degrees(np.angle(H[1:])), ":", lw=1.6, label="H")
    ax.set_ylabel("phase [°]")
    ax.set_yticks([-180, -90, 0, 90, 180])
    ax.grid(alpha=0.3)
    if coherence is not None:
        ax = axes[2]
        ax.plot(f, coherence, color="tab:green", lw=1.2)
        ax.set_ylabel("coherence γ²")
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("frequency [Hz]")
    if title:
        fig.suptitle(title)
    return fig


def ratio_db(f: np.ndarray, G: np.ndarray, H: np.ndarray,
             bands: Mapping[str, tuple[float, float]] | None = None, *,
             title: str = "") -> Figure:
    """20·log10|H/G| with the band statistics marked (Figs. 4.15, 4.20): per band its max
    and min as horizontal segments, and the rms_ratio in the legend."""
    fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(H[1:] / G[1:])
    ax.plot(f[1:], 20 * np.log10(ratio), lw=1.2, color="tab:blue", label="20 log₁₀|H/G|")
    ax.axhline(0, color="black", lw=0.8)
    colours = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"][1:])
    for name, (lo, hi) in (bands or {}).items():
        m = (f[1:] >= lo) & (f[1:] <= hi)
        if not np.any(m):
            continue
        r = ratio[m]
        good = np.isfinite(r) & (r > 0)
        if not np.any(good):
            continue
        db = 20 * np.log10(r[good])
        rms = float(np.sqrt(np.mean((r[good] - 1) ** 2)))
        c = next(colours)
        ax.hlines([db.max(), db.min()], lo, hi, colors=c, lw=1.5,
                  label=f"{name}: max {db.max():.1f} / min {db.min():.1f} dB, "
                        f"rms ratio {rms:.3f}")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|H/G| [dB]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    return fig


def nyquist(G: np.ndarray, H: np.ndarray | None = None, *, title: str = "",
            form: str = "inertance") -> Figure:
    """Nyquist plot (Re against Im) of the FRF and, if given, of its Hilbert transform."""
    fig, ax = plt.subplots(figsize=(5, 5), layout="constrained")
    ax.plot(G.real, G.imag, lw=1.2, label="FRF G")
    if H is not None:
        ax.plot(H.real, H.imag, ":", lw=1.5, label="Hilbert transform H")
    ax.set_xlabel(f"Re [{UNITS.get(form, '')}]")
    ax.set_ylabel(f"Im [{UNITS.get(form, '')}]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    return fig


def baseline_overlay(f: np.ndarray, current: np.ndarray, baseline: Sequence[np.ndarray], *,
                     title: str = "", form: str = "inertance") -> Figure:
    """The current FRF over the baseline tests' FRFs (grey), magnitude in dB."""
    fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
    for i, b in enumerate(baseline):
        ax.plot(f[1:], _db(b[1:]), color="0.7", lw=0.8, label="baseline tests" if i == 0 else None)
    ax.plot(f[1:], _db(current[1:]), color="tab:red", lw=1.3, label="current test")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"|G| [dB re 1 {UNITS.get(form, '')}]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    return fig
