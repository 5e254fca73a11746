"""Reading configuration files (TOML) with errors that name the file."""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from jointscope.errors import ConfigError


def read_toml(path: str | Path, kind: str) -> dict[str, Any]:
    """The table in a TOML file; ConfigError for a missing or malformed file.

    ``kind`` names the file in messages, e.g. "plan" or "scenario".
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, IsADirectoryError):
        raise ConfigError(f"{kind} file not found: {path}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


T = TypeVar("T")


def load_toml(path: str | Path, kind: str, build: Callable[[Mapping[str, Any]], T]) -> T:
    """Read a TOML file and build an object from it; every ConfigError names the file."""
    data = read_toml(path, kind)
    try:
        return build(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
