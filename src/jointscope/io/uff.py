"""Universal File Format (UFF/UNV) dataset 58 with pyuff: time histories and FRFs.

* Time histories (function type 1) ↔ :class:`~jointscope.recording.Recording`: one record per
  channel, the sample rate from the abscissa increment. Roles come from the caller (default:
  the first record is the excitation, the others responses).
* FRFs (function type 4) → :class:`~jointscope.signal.frf.FRF`, so `jointscope analyze
  FILE.uff` runs the Hilbert check on FRFs measured by other software; FRF, HTF and
  coherence are written as dataset 58 for modal software.

ASCII (58) and binary (58b) are read; written as ASCII (default) or binary.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from jointscope.errors import FormatError, RecordingError
from jointscope.recording import ROLES, Channel, Recording
from jointscope.signal.frf import FRF

FUNC_TIME, FUNC_FRF, FUNC_COHERENCE, FUNC_PSD = 1, 4, 6, 9
HTF_MARK = "Hilbert transform"
_KIND = {1: "time response", 4: "frequency response function", 6: "coherence",
         9: "power spectral density"}


def _pyuff():
    try:
        import pyuff
    except ImportError:
        raise FormatError("reading UFF needs pyuff: pip install 'jointscope[io]'") from None
    return pyuff


def is_format(path: Path) -> bool:
    """UFF files open with a "-1" delimiter line followed by the dataset number."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(256)
    except OSError:
        return False
    lines = [ln.strip() for ln in head.splitlines() if ln.strip()]
    return len(lines) >= 2 and lines[0] == b"-1" and lines[1].split()[0] in (b"58", b"58b")


def _records(path: Path) -> list[dict[str, Any]]:
    pyuff = _pyuff()
    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
        if not types:
            raise FormatError(f"{path} holds no UFF datasets")
        unsupported = sorted({int(t) for t in types if int(t) != 58})
        if unsupported:
            raise FormatError(f"{path}: datasets {unsupported} are not supported (only 58)")
        sets = uff.read_sets()
    except FormatError:
        raise
    except Exception as exc:  # pyuff raises bare exceptions on malformed files
        raise FormatError(f"{path} is not a readable UFF file: {exc}") from None
    return sets if isinstance(sets, list) else [sets]


def _uniform(x: np.ndarray, path: Path) -> float:
    dx = np.diff(x)
    if x.size < 2 or not np.allclose(dx, dx[0], rtol=1e-4):
        raise FormatError(f"{path}: the abscissa is not uniformly spaced")
    return float(dx[0])


def read(path: Path, *, roles: list[str] | None = None) -> Recording | FRF:
    """Read the dataset-58 records of a file: a Recording (time) or an FRF (frequency)."""
    path = Path(path)
    records = _records(path)
    kinds = {int(r.get("func_type", 0)) for r in records}
    if kinds == {FUNC_TIME}:
        return _recording(records, path, roles)
    if FUNC_FRF in kinds:
        # HTF records written by jointscope are FRF records marked in id2; skip them.
        return _frf([r for r in records if int(r["func_type"]) == FUNC_FRF
                     and str(r.get("id2", "")).strip() != HTF_MARK],
                    [r for r in records if int(r["func_type"]) == FUNC_COHERENCE], path)
    found = ", ".join(_KIND.get(k, f"type {k}") for k in sorted(kinds))
    raise FormatError(f"{path} holds {found} records; jointscope reads time responses "
                      "(function type 1) and FRFs (4)")


def _recording(records: list[dict], path: Path, roles: list[str] | None) -> Recording:
    rates = {round(1.0 / _uniform(np.asarray(r["x"], float), path), 6) for r in records}
    if len(rates) > 1:
        raise FormatError(f"{path}: records have different sample rates {sorted(rates)}")
    lengths = {len(r["data"]) for r in records}
    if len(lengths) > 1:
        raise FormatError(f"{path}: records have different lengths {sorted(lengths)}")
    roles = roles or ["excitation"] + ["response"] * (len(records) - 1)
    if len(roles) != len(records) or any(r not in ROLES for r in roles):
        raise FormatError(f"{path}: give one role of {ROLES} per record ({len(records)})")
    channels, names = [], set()
    for i, (rec, role) in enumerate(zip(records, roles, strict=True)):
        name = str(rec.get("id1") or f"ch{i}").strip() or f"ch{i}"
        if name in names:
            name = f"{name}#{i}"
        names.add(name)
        channels.append(Channel(name=name, role=role, quantity="acceleration"
                                if role == "response" else "command",
                                unit=str(rec.get("ordinate_axis_units_lab", "")).strip()))
    data = np.stack([np.real(np.asarray(r["data"])).astype(float) for r in records])
    try:
        return Recording(tuple(channels), data, rates.pop(), {"source": str(path)})
    except RecordingError as exc:
        raise FormatError(f"{path}: {exc}") from None


def _frf(frfs: list[dict], cohs: list[dict], path: Path) -> FRF:
    x = np.asarray(frfs[0]["x"], float)
    _uniform(x, path)
    for r in frfs[1:]:
        if not np.allclose(np.asarray(r["x"], float), x):
            raise FormatError(f"{path}: FRF records have different frequency lines")
    values = np.stack([np.asarray(r["data"], complex) for r in frfs])
    coherence = None
    if len(cohs) == len(frfs):
        coherence = np.stack([np.real(np.asarray(r["data"])) for r in cohs])
    units = str(frfs[0].get("ordinate_axis_units_lab", "")).lower()
    form = "mobility" if "/s)" in units and "s²" not in units and "s^2" not in units \
        else "inertance"
    return FRF(x, values[0] if values.shape[0] == 1 else values,
               None if coherence is None else (coherence[0] if values.shape[0] == 1
                                               else coherence),
               form=form, estimator="external")


def _record(func_type: int, x: np.ndarray, data: np.ndarray, name: str, units: str,
            binary: bool, id2: str = "") -> dict[str, Any]:
    """A complete dataset-58 record (pyuff's ``prepare_58`` fills the header fields)."""
    is_complex = np.iscomplexobj(data)
    return _pyuff().prepare_58(
        binary=int(binary), id1=name, id2=id2 or "NONE", func_type=func_type,
        rsp_node=1, rsp_dir=1, ref_node=1, ref_dir=1,
        ord_data_type=6 if is_complex else 4,  # double precision complex / real
        abscissa_spacing=1, abscissa_min=float(x[0]), abscissa_inc=float(x[1] - x[0]),
        abscissa_spec_data_type=17 if func_type == FUNC_TIME else 18,
        ordinate_spec_data_type=12 if func_type != FUNC_COHERENCE else 0,
        ordinate_axis_units_lab=units, orddenom_spec_data_type=0,
        data=np.asarray(data, complex if is_complex else float), x=np.asarray(x, float),
        return_full_dict=False,
    )


def write(obj: Any, path: Path, *, binary: bool = False, htf: np.ndarray | None = None,
          names: list[str] | None = None) -> None:
    """Write a Recording (time histories) or an FRF (with its coherence and, if given, its
    HTF) as dataset-58 records."""
    pyuff = _pyuff()
    path = Path(path)
    records: list[dict] = []
    if isinstance(obj, Recording):
        t = np.arange(obj.n_samples) / obj.sample_rate
        for ch, x in zip(obj.channels, obj.data, strict=True):
            records.append(_record(FUNC_TIME, t, x, ch.name, ch.unit, binary))
    elif isinstance(obj, FRF):
        values = np.atleast_2d(obj.values)
        labels = names or [f"frf{i}" for i in range(values.shape[0])]
        units = "(m/s²)/V" if obj.form == "inertance" else ""
        for i, g in enumerate(values):
            records.append(_record(FUNC_FRF, obj.f, g, labels[i], units, binary))
        if htf is not None:
            for i, h in enumerate(np.atleast_2d(htf)):
                records.append(_record(FUNC_FRF, obj.f, h, labels[i], units, binary,
                                       id2=HTF_MARK))
        if obj.coherence is not None:
            for i, c in enumerate(np.atleast_2d(obj.coherence)):
                records.append(_record(FUNC_COHERENCE, obj.f, c, f"{labels[i]} coherence", "",
                                       binary))
    else:
        raise FormatError(f"UFF stores Recordings or FRFs, not {type(obj).__name__}")
    path.unlink(missing_ok=True)
    try:
        uff = pyuff.UFF(str(path))
        uff.write_sets(records, mode="add")
    except Exception as exc:
        raise FormatError(f"cannot write {path}: {exc}") from None
