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

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from jointscope.errors import ConfigError, FormatError, RecordingError, SignalError
from jointscope.recording import ROLES, Channel, Recording, brief

if TYPE_CHECKING:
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


#: A dataset's opening: its "-1" delimiter line, then the dataset number 58 (or 58b).
_DATASET_START = re.compile(rb"(?m)^[ \t]*-1[ \t]*\r?\n[ \t]*58b?(?![0-9])")


def _datasets_declared(path: Path) -> int:
    """How many datasets the file opens (pyuff reads a file cut inside its last dataset
    without complaint and drops that dataset: the count tells)."""
    return len(_DATASET_START.findall(path.read_bytes()))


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
    sets = sets if isinstance(sets, list) else [sets]
    declared = _datasets_declared(path)
    if declared > len(sets):
        raise FormatError(f"{path}: {declared} datasets begin in the file but only "
                          f"{len(sets)} are whole: it was cut short in transfer or writing")
    for i, rec in enumerate(sets):
        # pyuff returns what it could parse; make sure each record has real content.
        if not (isinstance(rec, dict) and "x" in rec and "data" in rec):
            raise FormatError(f"{path}: record {i} has no data")
        try:
            rec["x"] = np.asarray(rec["x"], dtype=float)
            rec["data"] = np.asarray(rec["data"])
            rec["func_type"] = int(rec.get("func_type", 0))
        except (TypeError, ValueError, OverflowError):
            raise FormatError(f"{path}: record {i} holds non-numeric data") from None
        if rec["x"].ndim != 1 or rec["data"].shape != rec["x"].shape:
            raise FormatError(f"{path}: record {i} has {rec['data'].size} values for "
                              f"{rec['x'].size} abscissa points")
        if rec["data"].dtype.kind not in "iufc":
            raise FormatError(f"{path}: record {i} holds non-numeric data")
    return sets


def _uniform(x: np.ndarray, path: Path) -> float:
    """The abscissa increment; FormatError unless it is finite, positive and uniform."""
    if x.size < 2 or not np.isfinite(x).all():
        raise FormatError(f"{path}: the abscissa needs two or more finite values")
    with np.errstate(over="ignore", invalid="ignore"):
        dx = np.diff(x)
        uniform = np.isfinite(dx).all() and dx[0] > 0 and np.allclose(dx, dx[0], rtol=1e-4)
    if not uniform:
        raise FormatError(f"{path}: the abscissa is not uniformly spaced and increasing")
    return float(dx[0])


def _roles(roles: object) -> list[str] | None:
    if roles is None:
        return None
    if isinstance(roles, str) or not isinstance(roles, list | tuple) \
            or not all(isinstance(r, str) for r in roles):
        raise ConfigError(f"roles must be a list of strings, one per record, got "
                          f"{brief(roles)}")
    return list(roles)


def read(path: Path, *, roles: list[str] | None = None) -> Recording | FRF:
    """Read the dataset-58 records of a file: a Recording (time) or an FRF (frequency).

    Raises
    ------
    FormatError
        For a file pyuff cannot parse, other datasets or function types, records without
        data, non-uniform abscissas, complex time histories, non-finite FRF values.
    ConfigError
        For ``roles`` that are not a list of strings.
    """
    path = Path(path)
    roles = _roles(roles)
    records = _records(path)
    kinds = {r["func_type"] for r in records}
    if kinds == {FUNC_TIME}:
        return _recording(records, path, roles)
    if FUNC_FRF in kinds:
        # HTF records written by jointscope are FRF records marked in id2; skip them.
        frfs = [r for r in records if r["func_type"] == FUNC_FRF
                and str(r.get("id2", "")).strip() != HTF_MARK]
        if not frfs:
            raise FormatError(f"{path} holds only Hilbert-transform records, no FRF")
        return _frf(frfs, [r for r in records if r["func_type"] == FUNC_COHERENCE], path)
    found = ", ".join(_KIND.get(k, f"type {k}") for k in sorted(kinds))
    raise FormatError(f"{path} holds {found} records; jointscope reads time responses "
                      "(function type 1) and FRFs (4)")


def _recording(records: list[dict], path: Path, roles: list[str] | None) -> Recording:
    rates = {round(1.0 / _uniform(r["x"], path), 6) for r in records}
    if len(rates) > 1:
        raise FormatError(f"{path}: records have different sample rates {sorted(rates)}")
    lengths = {len(r["data"]) for r in records}
    if len(lengths) > 1:
        raise FormatError(f"{path}: records have different lengths {sorted(lengths)}")
    if any(np.iscomplexobj(r["data"]) for r in records):
        raise FormatError(f"{path}: a time-response record holds complex values; time "
                          "histories must be real")
    roles = roles or ["excitation"] + ["response"] * (len(records) - 1)
    if len(roles) != len(records) or any(r not in ROLES for r in roles):
        raise FormatError(f"{path}: give one role of {ROLES} per record ({len(records)})")
    channels, names = [], set()
    try:
        for i, (rec, role) in enumerate(zip(records, roles, strict=True)):
            name = str(rec.get("id1") or f"ch{i}").strip() or f"ch{i}"
            if name in names:
                name = f"{name}#{i}"
            names.add(name)
            channels.append(Channel(name=name, role=role, quantity="acceleration"
                                    if role == "response" else "command",
                                    unit=str(rec.get("ordinate_axis_units_lab", "")).strip()))
        data = np.stack([r["data"] for r in records])
        return Recording(tuple(channels), data, rates.pop(), {"source": str(path)})
    except RecordingError as exc:
        raise FormatError(f"{path}: {exc}") from None


def _frf(frfs: list[dict], cohs: list[dict], path: Path) -> FRF:
    from jointscope.signal.frf import FRF

    x = frfs[0]["x"]
    _uniform(x, path)
    for r in frfs[1:]:
        if r["x"].shape != x.shape or not np.allclose(r["x"], x):
            raise FormatError(f"{path}: FRF records have different frequency lines")
    values = np.stack([r["data"].astype(complex) for r in frfs])
    if not np.isfinite(values).all():
        raise FormatError(f"{path}: FRF records hold NaN/Inf values")
    coherence = None
    if len(cohs) == len(frfs) and all(c["data"].shape == x.shape for c in cohs):
        coherence = np.stack([np.real(c["data"]).astype(float) for c in cohs])
    units = str(frfs[0].get("ordinate_axis_units_lab", "")).lower()
    form = "mobility" if "/s)" in units and "s²" not in units and "s^2" not in units \
        else "inertance"
    try:
        return FRF(x, values[0] if values.shape[0] == 1 else values,
                   None if coherence is None else (coherence[0] if values.shape[0] == 1
                                                   else coherence),
                   form=form, estimator="external")
    except SignalError as exc:
        raise FormatError(f"{path}: {exc}") from None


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
    from jointscope.signal.frf import FRF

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
