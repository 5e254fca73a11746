"""Linear single-degree-of-freedom FRF (thesis Eqs. 3.34–3.36, 3.39)."""

from __future__ import annotations

import numpy as np

from jointscope.errors import SignalError
from jointscope.signal.frf import convert_form


def sdof_frf(
    f: np.ndarray, fn: float, zeta: float, m: float = 1.0, form: str = "inertance"
) -> np.ndarray:
    """FRF of m(ẍ + 2ζωₙẋ + ωₙ²x) = F(t).

    Parameters
    ----------
    f : array_like, shape (..., n_freq)
        Frequencies [Hz].
    fn : float
        Natural frequency [Hz].
    zeta : float
        Damping ratio (viscous), >= 0.
    m : float
        Mass [kg].
    form : {"inertance", "mobility", "receptance"}

    Returns
    -------
    ndarray, complex, same shape as ``f``
        Receptance 1/(m(ωₙ² − ω² + 2jζωₙω)) [m/N] times (jω)^1 for mobility [(m/s)/N] or
        (jω)^2 for inertance [(m/s²)/N].
    """
    if not (fn > 0 and zeta >= 0 and m > 0):
        raise SignalError(f"need fn > 0, zeta >= 0, m > 0; got fn={fn}, zeta={zeta}, m={m}")
    f = np.asarray(f, dtype=float)
    w = 2 * np.pi * f
    wn = 2 * np.pi * fn
    receptance = 1.0 / (m * (wn**2 - w**2 + 2j * zeta * wn * w))
    return convert_form(f, receptance, "receptance", form)
