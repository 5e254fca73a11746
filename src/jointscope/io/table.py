"""Plain numeric tables (CSV or whitespace-separated), one column per channel.

A table carries no sample rate and no channel roles, so the caller gives them::

    read("robot_arm.dat", sample_rate=1.0, roles=["excitation", "response"])

or a sidecar file beside it, named after the whole file name plus ``.toml`` or ``.json``
(``robot_arm.dat.toml``)::

    sample_rate = 125.0
    [metadata]
    robot = "r1"
    [[channels]]            # one per column, in order; every key but name optional
    name = "u"
    role = "excitation"
    quantity = "velocity_command"
    unit = "V"
    [[channels]]
    name = "A"
    role = "response"
    quantity = "acceleration"
    unit = "V"
    location = "link1@0.1m"
    full_scale = 2.5

Arguments override the sidecar. An optional first line of column names is used as channel
names. Without roles the first column is the excitation and the others are responses.
"""

from __future__ import annotations

import csv
import io
import json
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from jointscope.errors import FormatError, RecordingError
from jointscope.recording import ROLES, Channel, Recording

_MAX_SNIFF = 64 * 1024


def is_format(path: Path) -> bool:
    """Tables are recognised by extension only (any text could be a table)."""
    return False


def _load(path: Path) -> tuple[list[str] | None, np.ndarray]:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read {path}: {exc}") from None
    if b"\x00" in raw[:_MAX_SNIFF]:
        raise FormatError(f"{path} is binary, not a text table")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise FormatError(f"{path} holds no data")
    delimiter = "," if "," in lines[0] or (len(lines) > 1 and "," in lines[1]) else None

    def split(line: str) -> list[str]:
        if delimiter:
            return [c.strip() for c in next(csv.reader(io.StringIO(line)))]
        return line.split()

    header: list[str] | None = None
    first = split(lines[0])
    try:
        [float(c) for c in first if c]
    except ValueError:
        header, lines = first, lines[1:]
    rows = [[c for c in split(ln) if c != ""] for ln in lines]
    if not rows:
        raise FormatError(f"{path} has a header but no data rows")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        bad = next(i for i, r in enumerate(rows) if len(r) != len(rows[0]))
        raise FormatError(
            f"{path}: row {bad + 1 + (header is not None)} has {len(rows[bad])} columns, "
            f"expected {len(rows[0])} (truncated or ragged table?)"
        )
    try:
        data = np.array(rows, dtype=float)
    except ValueError as exc:
        raise FormatError(f"{path}: non-numeric value in the table: {exc}") from None
    if header is not None and len(header) != data.shape[1]:
        raise FormatError(f"{path}: {len(header)} column names but {data.shape[1]} columns")
    return header, data


_SIDECAR_KEYS = {"sample_rate", "channels", "metadata"}
_CHANNEL_KEYS = {"name", "role", "quantity", "unit", "location", "full_scale"}


def sidecar(path: Path) -> dict[str, Any] | None:
    """The sidecar of a table (``FILE.toml`` or ``FILE.json``), checked; None if none."""
    for suffix, loader in ((".toml", tomllib.loads), (".json", json.loads)):
        side = path.with_name(path.name + suffix)
        if side.is_file():
            try:
                data = loader(side.read_text(encoding="utf-8"))
            except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise FormatError(f"{side}: not valid {suffix[1:].upper()}: {exc}") from None
            if not isinstance(data, dict):
                raise FormatError(f"{side}: must hold a table of keys")
            for key in data:
                if key not in _SIDECAR_KEYS:
                    raise FormatError(f"{side}: unknown key {key!r}; expected "
                                      f"{', '.join(sorted(_SIDECAR_KEYS))}")
            for i, ch in enumerate(data.get("channels", [])):
                if not isinstance(ch, dict) or "name" not in ch:
                    raise FormatError(f"{side}: channels[{i}] needs a 'name'")
                bad = set(ch) - _CHANNEL_KEYS
                if bad:
                    raise FormatError(f"{side}: unknown key channels[{i}].{sorted(bad)[0]}")
            return data
    return None


def read(
    path: Path,
    *,
    sample_rate: float | None = None,
    roles: Sequence[str] | None = None,
    names: Sequence[str] | None = None,
    quantities: Sequence[str] | None = None,
    units: Sequence[str] | None = None,
) -> Recording:
    """Read a table as a Recording.

    Parameters
    ----------
    path : Path
    sample_rate : float
        [Hz]; required, since a table has no time base.
    roles : sequence of str, optional
        Role of each column ("excitation", "response", "auxiliary"); default: the first
        column is the excitation, the rest are responses.
    names, quantities, units : sequence of str, optional
        Per column; names default to the header or to ``ch0, ch1, ...``; quantities default to
        "command" for the excitation and "acceleration" for responses.
    """
    path = Path(path)
    side = sidecar(path) or {}
    cols = side.get("channels", [])
    sample_rate = sample_rate if sample_rate is not None else side.get("sample_rate")
    if sample_rate is None:
        raise FormatError(
            f"{path.name}: a plain table has no sample rate; give it (--sample-rate) or "
            f"in a sidecar {path.name}.toml"
        )
    header, data = _load(path)
    n_cols = data.shape[1]
    if cols and len(cols) != n_cols:
        raise FormatError(f"{path.name} has {n_cols} columns but its sidecar describes "
                          f"{len(cols)} channels")

    def from_side(key: str, default):
        if not cols:
            return None
        return [c.get(key, d) for c, d in zip(cols, default, strict=True)]

    default_roles = ["excitation"] + ["response"] * (n_cols - 1)
    roles = list(roles) if roles else (from_side("role", default_roles) or default_roles)
    names = list(names) if names else (from_side("name", [""] * n_cols)
                                       or header or [f"ch{i}" for i in range(n_cols)])
    if quantities is None and cols:
        quantities = from_side("quantity", ["command" if r == "excitation" else
                                            "acceleration" for r in roles])
    if units is None and cols:
        units = from_side("unit", [""] * n_cols)
    locations = from_side("location", [""] * n_cols) or [""] * n_cols
    full_scales = from_side("full_scale", [None] * n_cols) or [None] * n_cols
    for label, seq in (("roles", roles), ("names", names), ("quantities", quantities),
                       ("units", units)):
        if seq is not None and len(seq) != n_cols:
            raise FormatError(f"{Path(path).name} has {n_cols} columns but {len(seq)} {label}")
    for r in roles:
        if r not in ROLES:
            raise FormatError(f"unknown role {r!r}; expected one of {ROLES}")
    if quantities is None:
        quantities = ["command" if r == "excitation" else "acceleration" for r in roles]
    units = list(units) if units else [""] * n_cols
    try:
        channels = tuple(Channel(name=n, role=r, quantity=q, unit=u, location=loc,
                                 full_scale=fsc)
                         for n, r, q, u, loc, fsc in zip(names, roles, quantities, units,
                                                         locations, full_scales, strict=True))
        meta = {"source": str(path), **dict(side.get("metadata", {}))}
        return Recording(channels, data.T, float(sample_rate), meta)
    except (RecordingError, TypeError) as exc:
        raise FormatError(f"{path.name}: {exc}") from None


def write(recording: Recording, path: Path) -> None:
    """Write a Recording as CSV with a header of channel names (full precision)."""
    if not isinstance(recording, Recording):
        raise FormatError(f"the table writer stores Recordings, not {type(recording).__name__}")
    np.savetxt(path, recording.data.T, delimiter=",", header=",".join(recording.names),
               comments="", fmt="%.17g")
