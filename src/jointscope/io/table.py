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

A controller log — a UR RTDE log (``timestamp``, ``actual_q_0`` …, ``target_qd_0`` …) or
the generic joint layout (``command_<joint>``, ``position_<joint>`` …) — is recognised by its
column names when no roles, names, quantities, units or sidecar channels are given
(:mod:`jointscope.io.joint_tables`); it needs no sample rate if it has a time column.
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

from jointscope.errors import ConfigError, FormatError, RecordingError
from jointscope.io import joint_tables
from jointscope.recording import ROLES, Channel, Recording, brief, positive_finite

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
            return [c.strip() for c in next(csv.reader(io.StringIO(line)), [])]
        return line.split()

    header: list[str] | None = None
    try:
        first = split(lines[0])
        try:
            [float(c) for c in first if c]
        except ValueError:
            header, lines = first, lines[1:]
        rows = [[c for c in split(ln) if c != ""] for ln in lines]
    except csv.Error as exc:  # a field over the csv module's size limit, a NUL past the sniff
        raise FormatError(f"{path}: not a readable CSV table: {exc}") from None
    if not rows:
        raise FormatError(f"{path} has a header but no data rows")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        bad = next(i for i, r in enumerate(rows) if len(r) != len(rows[0]))
        raise FormatError(
            f"{path}: row {bad + 1 + (header is not None)} has {len(rows[bad])} columns, "
            f"expected {len(rows[0])} (truncated or ragged table?)"
        )
    if widths == {0}:
        raise FormatError(f"{path} has rows but no columns")
    try:
        data = np.array(rows, dtype=float)
    except ValueError as exc:
        raise FormatError(f"{path}: non-numeric value in the table: {exc}") from None
    _check_range(path, rows, data, header is not None)
    if header is not None and len(header) != data.shape[1]:
        raise FormatError(f"{path}: {len(header)} column names but {data.shape[1]} columns")
    return header, data


_NON_FINITE_WORDS = {"nan", "inf", "infinity"}


def _check_range(path: Path, rows: list[list[str]], data: np.ndarray, header: bool) -> None:
    """A cell like 1e400 parses to inf: call it out of range, not a NaN/Inf in the file."""
    for r, c in np.argwhere(~np.isfinite(data)):
        cell = rows[r][c]
        if cell.strip().lower().lstrip("+-") not in _NON_FINITE_WORDS:
            raise FormatError(f"{path}: value {brief(cell)} in row {r + 1 + header}, column "
                              f"{c + 1} is beyond the float64 range (±1.8e308)")


_SIDECAR_KEYS = {"sample_rate", "channels", "metadata"}
_CHANNEL_KEYS = {"name", "role", "quantity", "unit", "location", "full_scale"}


def _check_sidecar(data: object, side: Path) -> dict[str, Any]:
    """The sidecar's keys and the type of every value; FormatError naming the key."""
    if not isinstance(data, dict):
        raise FormatError(f"{side}: must hold a table of keys")
    for key in data:
        if key not in _SIDECAR_KEYS:
            raise FormatError(f"{side}: unknown key {brief(key)}; expected "
                              f"{', '.join(sorted(_SIDECAR_KEYS))}")
    if "sample_rate" in data and not positive_finite(data["sample_rate"]):
        raise FormatError(f"{side}: sample_rate must be a positive finite number [Hz], got "
                          f"{brief(data['sample_rate'])}")
    if not isinstance(data.get("metadata", {}), dict):
        raise FormatError(f"{side}: metadata must be a table of keys ([metadata]), got "
                          f"{brief(data['metadata'])}")
    channels = data.get("channels", [])
    if not isinstance(channels, list):
        raise FormatError(f"{side}: channels must be an array of tables ([[channels]]), got "
                          f"{brief(channels)}")
    for i, ch in enumerate(channels):
        if not isinstance(ch, dict) or "name" not in ch:
            raise FormatError(f"{side}: channels[{i}] needs a 'name'")
        bad = set(ch) - _CHANNEL_KEYS
        if bad:
            raise FormatError(f"{side}: unknown key channels[{i}].{brief(sorted(bad)[0])}")
        for key in ("name", "role", "quantity", "unit", "location"):
            if key in ch and not isinstance(ch[key], str):
                raise FormatError(f"{side}: channels[{i}].{key} must be a string, got "
                                  f"{brief(ch[key])}")
        if "role" in ch and ch["role"] not in ROLES:
            raise FormatError(f"{side}: channels[{i}].role must be one of {ROLES}, got "
                              f"{brief(ch['role'])}")
        if "full_scale" in ch and not positive_finite(ch["full_scale"]):
            raise FormatError(f"{side}: channels[{i}].full_scale must be a positive finite "
                              f"number, got {brief(ch['full_scale'])}")
    return data


def sidecar(path: Path) -> dict[str, Any] | None:
    """The sidecar of a table (``FILE.toml`` or ``FILE.json``), checked; None if none.

    Raises
    ------
    FormatError
        Naming the sidecar and the key: unknown keys, a sample rate that is not a positive
        number, metadata that is not a table, channels that are not an array of tables, a
        channel field of the wrong type.
    """
    for suffix, loader in ((".toml", tomllib.loads), (".json", json.loads)):
        side = path.with_name(path.name + suffix)
        if side.is_file():
            try:
                data = loader(side.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError) as exc:
                # TOMLDecodeError and JSONDecodeError are ValueErrors
                raise FormatError(f"{side}: not valid {suffix[1:].upper()}: {exc}") from None
            except RecursionError:
                raise FormatError(f"{side}: nested too deeply") from None
            return _check_sidecar(data, side)
    return None


def _strings(value: object, label: str) -> list[str] | None:
    """A per-column option (roles, names, ...) as a list of str; ConfigError otherwise."""
    if value is None:
        return None
    if isinstance(value, str) or not isinstance(value, Sequence) \
            or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{label} must be a sequence of strings, one per column, got "
                          f"{brief(value)}")
    return list(value)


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

    Raises
    ------
    FormatError
        For the table or its sidecar (naming the file and the key).
    ConfigError
        For an option of the wrong type (e.g. ``roles="excitation"``, ``sample_rate="fast"``).
    """
    path = Path(path)
    if sample_rate is not None and not positive_finite(sample_rate):
        raise ConfigError(f"sample_rate must be a positive finite number [Hz], got "
                          f"{brief(sample_rate)}")
    roles, names = _strings(roles, "roles"), _strings(names, "names")
    quantities, units = _strings(quantities, "quantities"), _strings(units, "units")
    side = sidecar(path) or {}
    cols = side.get("channels", [])
    sample_rate = sample_rate if sample_rate is not None else side.get("sample_rate")
    plain = cols or any(x is not None for x in (roles, names, quantities, units))
    if sample_rate is None and not plain:
        # A controller log (UR RTDE, the generic joint layout) has its own time column.
        try:
            header, data = _load(path)
        except FormatError:
            header = None
        layout = joint_tables.detect(header)
        if layout is not None:
            return joint_tables.to_recording(layout, data, path.name,
                                             metadata=side.get("metadata"))
    if sample_rate is None:
        raise FormatError(
            f"{path.name}: a plain table has no sample rate; give it (--sample-rate) or "
            f"in a sidecar {path.name}.toml"
        )
    header, data = _load(path)
    layout = None if plain else joint_tables.detect(header)
    if layout is not None:
        return joint_tables.to_recording(layout, data, path.name, sample_rate=sample_rate,
                                         metadata=side.get("metadata"))
    n_cols = data.shape[1]
    if cols and len(cols) != n_cols:
        raise FormatError(f"{path.name} has {n_cols} columns but its sidecar describes "
                          f"{len(cols)} channels")
    # Before the options are merged with the sidecar's channels (found by fuzzing: two
    # roles for a three-column table with a sidecar broke the merge).
    for label, seq in (("roles", roles), ("names", names), ("quantities", quantities),
                       ("units", units)):
        if seq is not None and len(seq) != n_cols:
            raise FormatError(f"{path.name} has {n_cols} columns but {len(seq)} {label}")

    def from_side(key: str, default):
        if not cols:
            return None
        return [c.get(key, d) for c, d in zip(cols, default, strict=True)]

    default_roles = ["excitation"] + ["response"] * (n_cols - 1)
    roles = roles or from_side("role", default_roles) or default_roles
    names = names or (from_side("name", [""] * n_cols) or header
                      or [f"ch{i}" for i in range(n_cols)])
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
            raise FormatError(f"unknown role {brief(r)}; expected one of {ROLES}")
    if quantities is None:
        quantities = ["command" if r == "excitation" else "acceleration" for r in roles]
    units = list(units) if units else [""] * n_cols
    try:
        channels = tuple(Channel(name=n, role=r, quantity=q, unit=u, location=loc,
                                 full_scale=fsc)
                         for n, r, q, u, loc, fsc in zip(names, roles, quantities, units,
                                                         locations, full_scales, strict=True))
        meta = {"source": str(path), **side.get("metadata", {})}
        return Recording(channels, data.T, sample_rate, meta)
    except RecordingError as exc:
        raise FormatError(f"{path.name}: {exc}") from None


def write(recording: Recording, path: Path) -> None:
    """Write a Recording as CSV with a header of channel names (full precision)."""
    if not isinstance(recording, Recording):
        raise FormatError(f"the table writer stores Recordings, not {type(recording).__name__}")
    np.savetxt(path, recording.data.T, delimiter=",", header=",".join(recording.names),
               comments="", fmt="%.17g")


def layout_of(path: Path) -> str | None:
    """The controller-log layout of a table ("rtde", "generic"), or None (a plain table, or
    one that cannot be read: reading it says why)."""
    try:
        header, _ = _load(Path(path))
    except FormatError:
        return None
    layout = joint_tables.detect(header)
    return None if layout is None else layout.name
