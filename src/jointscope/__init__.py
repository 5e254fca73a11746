"""jointscope — predictive maintenance of robot joint drives.

The robot excites one of its own joints with a programmed sine sweep, accelerometers on the
links record the response, and jointscope estimates frequency response functions (FRFs),
applies the Hilbert transform to them and turns the mismatch into nonlinearity indicators.

The numeric core lives in :mod:`jointscope.signal` (pure functions on numpy arrays) and
:mod:`jointscope.models` (analytic references). :func:`jointscope.analysis.analyze` runs the
whole pipeline on a :class:`jointscope.recording.Recording`.
"""

from jointscope.errors import (
    ConfigError,
    FormatError,
    JointscopeError,
    RecordingError,
    SignalError,
    StoreError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "FormatError",
    "JointscopeError",
    "RecordingError",
    "SignalError",
    "StoreError",
    "__version__",
]
