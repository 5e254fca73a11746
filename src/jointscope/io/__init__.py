"""Readers and writers, registered by format name.

``read(path)`` detects the format from the file's content or extension; ``write(obj, path)``
picks it from the extension. Each format is a module with ``is_format(path)``, ``read(path,
**options)`` and ``write(obj, path, **options)``.

Files from untrusted sources (uploads) are read with :func:`read_untrusted`, which parses
them in a child process with time and memory limits (docs/reliability.md).
"""

from __future__ import annotations

import inspect
from pathlib import Path
from types import ModuleType
from typing import Any

from jointscope.errors import ConfigError, FormatError
from jointscope.io import _sandbox, hdf5, mcap_ros2, table, uff
from jointscope.io._sandbox import DEFAULT_MEMORY_LIMIT, DEFAULT_TIMEOUT

#: Format name → module. Order matters for detection: content checks come first.
FORMATS: dict[str, ModuleType] = {"hdf5": hdf5, "mcap": mcap_ros2, "uff": uff, "table": table}
EXTENSIONS: dict[str, str] = {
    ".h5": "hdf5", ".hdf5": "hdf5", ".jsr": "hdf5", ".uff": "uff", ".unv": "uff",
    ".mcap": "mcap",
    ".csv": "table", ".txt": "table", ".dat": "table", ".tsv": "table",
}


def _supported() -> str:
    return ", ".join(f"{name} ({', '.join(e for e, n in EXTENSIONS.items() if n == name)})"
                     for name in FORMATS)


def detect(path: str | Path) -> str:
    """Name of the format of an existing file."""
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"file not found: {path}")
    for name, module in FORMATS.items():
        if module.is_format(path):
            return name
    by_ext = EXTENSIONS.get(path.suffix.lower())
    if by_ext is not None:
        return by_ext
    raise FormatError(f"cannot tell the format of {path}; supported formats: {_supported()}")


def _module(name: str) -> ModuleType:
    try:
        return FORMATS[name]
    except KeyError:
        raise FormatError(f"unknown format {name!r}; supported formats: {_supported()}") from None


def _check_options(name: str, options: dict[str, Any]) -> None:
    """ConfigError for an option the format's reader does not take (not a TypeError)."""
    params = inspect.signature(_module(name).read).parameters
    takes = [p for p, v in params.items() if v.kind is inspect.Parameter.KEYWORD_ONLY]
    unknown = sorted(set(options) - set(takes))
    if unknown:
        raise ConfigError(f"the {name} reader takes no option {unknown[0]!r}; it takes "
                          f"{', '.join(takes) or 'none'}")


def read(path: str | Path, format: str | None = None, **options: Any) -> Any:
    """Read a file in any supported format (detected unless ``format`` is given).

    Parameters
    ----------
    path : str or Path
    format : str, optional
        A key of :data:`FORMATS`; detected from the content or the extension if omitted.
    **options
        The reader's options (e.g. ``sample_rate`` and ``roles`` for tables, ``mapping``
        for MCAP).

    Returns
    -------
    Recording or FRF

    Raises
    ------
    FormatError
        For a file that is missing, of unknown format, or not valid in its format.
    ConfigError
        For an option the reader does not take or a bad option value.

    The readers run in this process: a file crafted to crash or hang a C library (libhdf5)
    can take the process with it. For files from untrusted sources use
    :func:`read_untrusted`.
    """
    name = format or detect(path)
    _check_options(name, options)
    return _module(name).read(Path(path), **options)


def read_untrusted(path: str | Path, *, format: str | None = None,
                   timeout: float = DEFAULT_TIMEOUT,
                   memory_limit: int | None = DEFAULT_MEMORY_LIMIT, **options: Any) -> Any:
    """Read a file from an untrusted source: like :func:`read`, in a child process.

    The child (a fresh process per file, forked from a server that has the readers
    imported: :mod:`jointscope.io._sandbox`) has a wall-time limit and an address-space
    limit; a crash, a hang or memory exhaustion of the reader costs a FormatError, never the
    calling process. The result comes back as plain data and arrays (no pickle) and is
    validated again here. Costs about 10 ms per file on top of the read itself (the first
    read of a process also starts the fork server: about 0.5 s).

    Parameters
    ----------
    path : str or Path
    format : str, optional
        As for :func:`read`; detection reads only the first bytes, in this process.
    timeout : float
        Wall-time limit of the whole read [s], start-up of the child included; default
        10 s. Raise it for large ASCII UFF files (pyuff parses about a million values/s).
    memory_limit : int or None
        Address-space limit of the child [bytes]; default 2 GiB (its libraries take about
        0.2-0.4 GiB of it). None: no limit.
    **options
        The reader's options, as for :func:`read`; they must be plain data (JSON-like).

    Returns
    -------
    Recording or FRF

    Raises
    ------
    FormatError
        Everything :func:`read` raises it for, and: "the file crashed the HDF5 reader"
        (the child died of a signal), "reading took longer than 10 s", "reading needs more
        than the 2 GiB of memory allowed", or a reader bug (logged with its traceback).
    ConfigError
        As for :func:`read`, and for options that are not plain data.
    """
    path = Path(path).absolute()
    name = format or detect(path)
    _check_options(name, options)
    if not (isinstance(timeout, int | float) and timeout > 0):
        raise ConfigError(f"timeout must be a positive number of seconds, got {timeout!r}")
    if memory_limit is not None and not (isinstance(memory_limit, int) and memory_limit > 0):
        raise ConfigError(f"memory_limit must be a positive number of bytes or None, got "
                          f"{memory_limit!r}")
    if not path.is_file():
        raise FormatError(f"file not found: {path}")
    if name == "hdf5":
        hdf5.check_superblock(path)  # cheap; no child for a file that is not HDF5 at all
    return _sandbox.read_in_child(path, name, options, timeout=timeout,
                                  memory_limit=memory_limit)


def write(obj: Any, path: str | Path, format: str | None = None, **options: Any) -> None:
    """Write ``obj`` in the format given or implied by the extension."""
    path = Path(path)
    name = format or EXTENSIONS.get(path.suffix.lower())
    if name is None:
        raise FormatError(f"cannot tell the format for {path.name}; supported: {_supported()}")
    _module(name).write(obj, path, **options)


__all__ = ["DEFAULT_MEMORY_LIMIT", "DEFAULT_TIMEOUT", "EXTENSIONS", "FORMATS", "detect", "read",
           "read_untrusted", "write"]
