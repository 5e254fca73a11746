"""numba's njit when installed (the ``sim`` extra), else a plain-Python stand-in.

The simulator's inner loops are written for numba; without it they run as ordinary Python,
correctly but far more slowly, and a warning says so once.
"""

from __future__ import annotations

import logging

log = logging.getLogger("jointscope")

try:
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without the extra
    HAVE_NUMBA = False

    def njit(*args, **kwargs):
        def wrap(fn):
            return fn

        if args and callable(args[0]):
            return args[0]
        return wrap


_warned = False


def warn_if_slow() -> None:
    global _warned
    if not HAVE_NUMBA and not _warned:
        log.warning("numba is not installed: the simulator runs in pure Python, about 100× "
                    "slower; pip install 'jointscope[sim]'")
        _warned = True
