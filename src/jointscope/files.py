"""Writing output files whole or not at all."""

from __future__ import annotations

from pathlib import Path

from jointscope.errors import ConfigError


def write_atomically(path: str | Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` complete or not at all: a temporary name in the same
    folder, then the rename (a reader never sees half a file; a failure leaves none).

    Raises
    ------
    ConfigError
        The file cannot be written (no such folder, no permission, disk full), naming it.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    try:
        if isinstance(data, str):
            tmp.write_text(data, encoding="utf-8")
        else:
            tmp.write_bytes(data)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ConfigError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


__all__ = ["write_atomically"]
