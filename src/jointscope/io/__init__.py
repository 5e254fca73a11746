"""Readers and writers, registered by format name.

``read(path)`` detects the format from the file's content or extension; ``write(obj, path)``
picks it from the extension. Each format is a module with ``is_format(path)``, ``read(path,
**options)`` and ``write(obj, path, **options)``.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any

from jointscope.errors import FormatError
from jointscope.io import hdf5, mcap_ros2, table, uff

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


def read(path: str | Path, format: str | None = None, **options: Any) -> Any:
    """Read a file in any supported format (detected unless ``format`` is given)."""
    return _module(format or detect(path)).read(Path(path), **options)


def write(obj: Any, path: str | Path, format: str | None = None, **options: Any) -> None:
    """Write ``obj`` in the format given or implied by the extension."""
    path = Path(path)
    name = format or EXTENSIONS.get(path.suffix.lower())
    if name is None:
        raise FormatError(f"cannot tell the format for {path.name}; supported: {_supported()}")
    _module(name).write(obj, path, **options)


__all__ = ["EXTENSIONS", "FORMATS", "detect", "read", "write"]
