"""Native recording format: HDF5 via h5py (schema in docs/format.md).

Layout (format version 1)::

    /                       attrs: jointscope_format = "recording", format_version = 1,
                                   sample_rate [Hz], metadata (JSON text)
    /data                   float64, shape (n_channels, n_samples), gzip-compressed (lossless)
                            attrs: names, roles, quantities, units, locations (string arrays),
                                   full_scale (float64 array, NaN where not set)

The round trip is exact: samples are stored as float64 and metadata as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from jointscope.errors import FormatError, RecordingError
from jointscope.recording import Channel, Recording

FORMAT_TAG = "recording"
FORMAT_VERSION = 1
_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def is_format(path: Path) -> bool:
    """True for HDF5 files (by their 8-byte signature)."""
    try:
        with open(path, "rb") as fh:
            return fh.read(8) == _SIGNATURE
    except OSError:
        return False


def write(recording: Recording, path: Path, *, compression: str | None = "gzip") -> None:
    """Write a Recording; the file is written to a temporary name and renamed into place."""
    if not isinstance(recording, Recording):
        raise FormatError(f"the HDF5 writer stores Recordings, not {type(recording).__name__}")
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    str_dt = h5py.string_dtype()
    try:
        metadata = json.dumps(recording.metadata)
    except TypeError as exc:
        raise FormatError(f"recording metadata is not JSON-serialisable: {exc}") from None
    try:
        with h5py.File(tmp, "w") as h5:
            h5.attrs["jointscope_format"] = FORMAT_TAG
            h5.attrs["format_version"] = FORMAT_VERSION
            h5.attrs["sample_rate"] = float(recording.sample_rate)
            h5.attrs["metadata"] = metadata
            ds = h5.create_dataset("data", data=recording.data, dtype="f8",
                                   compression=compression)
            chans = recording.channels
            for attr, values in (
                ("names", [c.name for c in chans]),
                ("roles", [c.role for c in chans]),
                ("quantities", [c.quantity for c in chans]),
                ("units", [c.unit for c in chans]),
                ("locations", [c.location for c in chans]),
            ):
                ds.attrs.create(attr, np.array(values, dtype=object), dtype=str_dt)
            ds.attrs["full_scale"] = np.array(
                [np.nan if c.full_scale is None else c.full_scale for c in chans], dtype="f8")
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise FormatError(f"cannot write {path}: {exc}") from None


def _strings(ds: h5py.Dataset, name: str, n: int) -> list[str]:
    values = ds.attrs.get(name)
    if values is None or len(values) != n:
        raise FormatError(f"attribute data.{name} is missing or has the wrong length")
    return [v.decode() if isinstance(v, bytes) else str(v) for v in values]


def read(path: Path) -> Recording:
    """Read a Recording written by :func:`write`."""
    path = Path(path)
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise FormatError(f"{path} is not a readable HDF5 file: {exc}") from None
    with h5:
        if h5.attrs.get("jointscope_format") != FORMAT_TAG:
            raise FormatError(f"{path} is HDF5 but not a jointscope recording")
        version = int(h5.attrs.get("format_version", -1))
        if version != FORMAT_VERSION:
            raise FormatError(f"{path}: recording format version {version} is not supported "
                              f"(this jointscope reads version {FORMAT_VERSION})")
        if "data" not in h5 or not isinstance(h5["data"], h5py.Dataset):
            raise FormatError(f"{path}: dataset /data is missing")
        ds = h5["data"]
        try:
            data = ds[()]
        except OSError as exc:
            raise FormatError(f"{path}: cannot read /data (truncated file?): {exc}") from None
        if data.ndim != 2:
            raise FormatError(f"{path}: /data must be 2-D, got shape {data.shape}")
        n = data.shape[0]
        names = _strings(ds, "names", n)
        roles = _strings(ds, "roles", n)
        quantities = _strings(ds, "quantities", n)
        units = _strings(ds, "units", n)
        locations = _strings(ds, "locations", n)
        full_scale = np.asarray(ds.attrs.get("full_scale", np.full(n, np.nan)), dtype=float)
        try:
            metadata = json.loads(h5.attrs.get("metadata", "{}"))
        except json.JSONDecodeError as exc:
            raise FormatError(f"{path}: metadata is not valid JSON: {exc}") from None
        fs = float(h5.attrs.get("sample_rate", np.nan))
    try:
        channels = tuple(
            Channel(name=nm, role=rl, quantity=q, unit=u, location=loc,
                    full_scale=None if np.isnan(fsc) else float(fsc))
            for nm, rl, q, u, loc, fsc in zip(names, roles, quantities, units, locations,
                                             full_scale, strict=True)
        )
        return Recording(channels, data, fs, metadata)
    except RecordingError as exc:
        raise FormatError(f"{path}: {exc}") from None
