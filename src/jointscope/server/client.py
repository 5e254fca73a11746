"""The uploader of a robot cell: send recordings to the service, store and forward.

With a spool folder, a file is copied there (with its fields, as a JSON sidecar) before it
is sent and removed only once the server has accepted it (202); a file the server cannot
take now — no network, a 5xx, a token it refuses — stays and goes first next time. A file
the server refuses for its content (413, 422, 404) is reported and not kept: sending it
again would not help.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from jointscope.server.config import API_PREFIX

#: Answers after which a spooled file is kept for the next run (the cause is not the file).
RETRY_STATUSES = frozenset({401, 403, 408, 425, 429, 500, 502, 503, 504})
#: Answers worth trying again within the run, after a pause (a restart, a broker coming
#: back); a refused token is not one of them: it stays refused until someone changes it.
TRANSIENT_STATUSES = RETRY_STATUSES - {401, 403}
#: The longest pause between two tries of one file [s].
MAX_BACKOFF = 30.0
_SIDECAR = ".fields.json"


@dataclass(frozen=True)
class UploadResult:
    """What became of one file.

    Attributes
    ----------
    name : str
        The file's name.
    ok : bool
        Accepted and (if waited for) not failed.
    job : mapping or None
        The job as last read (``GET /jobs/{id}``), None if the upload was not accepted.
    error : str or None
        Why it was not accepted, or why its job failed.
    spooled : bool
        Kept in the spool folder to be sent next time.
    """

    name: str
    ok: bool
    job: Mapping[str, Any] | None = None
    error: str | None = None
    spooled: bool = False


@dataclass(frozen=True)
class _Item:
    path: Path
    name: str
    fields: Mapping[str, Any] = field(default_factory=dict)
    spooled: bool = False


def _form(fields: Mapping[str, Any]) -> dict[str, str]:
    out = {}
    for k, v in fields.items():
        if v is None or v is False:
            continue
        out[k] = "true" if v is True else str(v)
    return out


def _spool(spool: Path, files: Sequence[Path], fields: Mapping[str, Any]) -> list[_Item]:
    """Copy the new files into the spool; return everything in it, oldest first."""
    spool.mkdir(parents=True, exist_ok=True)
    for f in files:
        digest = hashlib.sha256(f.read_bytes()).hexdigest()[:16]
        target = spool / f"{digest}-{f.name}"
        if not target.exists():
            tmp = spool / f".{target.name}.part"
            shutil.copyfile(f, tmp)
            (spool / f"{target.name}{_SIDECAR}").write_text(json.dumps(dict(fields)))
            tmp.replace(target)  # a file under its own name is whole, its sidecar there
    items = []
    for p in sorted((p for p in spool.iterdir() if p.is_file() and not p.name.startswith(".")
                     and not p.name.endswith(_SIDECAR)), key=lambda p: p.stat().st_mtime):
        sidecar = spool / f"{p.name}{_SIDECAR}"
        saved = json.loads(sidecar.read_text()) if sidecar.exists() else {}
        items.append(_Item(p, p.name.split("-", 1)[-1], saved, True))
    return items


def _unspool(item: _Item) -> None:
    item.path.unlink(missing_ok=True)
    item.path.with_name(item.path.name + _SIDECAR).unlink(missing_ok=True)


def _message(r: httpx.Response) -> str:
    try:
        return str(r.json()["error"])
    except (ValueError, KeyError, TypeError):
        return f"HTTP {r.status_code}"


def upload_all(server: str, token: str, files: Sequence[Path], fields: Mapping[str, Any], *,
               spool: Path | None = None, wait: float = 120.0, timeout: float = 60.0,
               retries: int = 3, backoff: float = 1.0) -> Iterator[UploadResult]:
    """Upload each file (and what waits in the spool) and yield its result as it is known.

    Parameters
    ----------
    server : str
        Base URL of the service (``https://host``); the API is under ``/api/v1``.
    token : str
        API token (sent as ``Authorization: Bearer``, nowhere else).
    fields : mapping
        The upload's form fields (``robot_id``, ``excited_joint``, ``posture_deg``,
        ``recorded_at``, ``new_config``); None values are left out.
    spool : Path, optional
        Store-and-forward folder.
    wait : float
        Seconds to wait for each job to finish (0: yield it queued).
    timeout : float
        Seconds for one request.
    retries : int
        Tries more for a file the server cannot take now (no connection, 408/425/429/5xx),
        after ``backoff``, 2·``backoff``, 4·``backoff`` … seconds (at most 30 s apart);
        then it is reported (and stays in the spool).
    """
    base = server.rstrip("/") + API_PREFIX
    items = _spool(spool, files, fields) if spool else [_Item(f, f.name, fields)
                                                         for f in files]
    headers = {"Authorization": f"Bearer {token}"}
    with httpx.Client(headers=headers, timeout=timeout) as http:
        for item in items:
            if not item.path.is_file():
                yield UploadResult(item.name, False, error=f"no such file: {item.path}")
                continue
            r = _post(http, f"{base}/tests", item, retries, backoff)
            if isinstance(r, httpx.HTTPError):
                yield UploadResult(item.name, False, error=f"cannot reach {server}: "
                                   f"{r.__class__.__name__}", spooled=item.spooled)
                continue
            if r.status_code != 202:
                keep = item.spooled and r.status_code in RETRY_STATUSES
                if item.spooled and not keep:
                    _unspool(item)
                yield UploadResult(item.name, False, error=_message(r), spooled=keep)
                continue
            if item.spooled:
                _unspool(item)  # the server has it (stored under its hash): ours can go
            job = r.json()
            deadline = time.monotonic() + wait
            while job["status"] in ("queued", "running") and time.monotonic() < deadline:
                time.sleep(0.5)
                try:
                    polled = http.get(f"{base}/jobs/{job['job']}")
                except httpx.HTTPError:
                    continue
                if polled.status_code == 200:
                    job = polled.json()
            yield UploadResult(item.name, job["status"] != "failed", job, job.get("error"))


def _post(http: httpx.Client, url: str, item: _Item, retries: int,
          backoff: float) -> httpx.Response | httpx.HTTPError:
    """Send one file, trying again after a pause while the server cannot take it now."""
    for attempt in range(retries + 1):
        if attempt:
            time.sleep(min(MAX_BACKOFF, backoff * 2 ** (attempt - 1)))
        try:
            with open(item.path, "rb") as fh:
                r = http.post(url, files={"file": (item.name, fh)}, data=_form(item.fields))
        except httpx.HTTPError as exc:
            outcome: httpx.Response | httpx.HTTPError = exc
            continue
        outcome = r
        if r.status_code not in TRANSIENT_STATUSES:
            break
    return outcome


__all__ = ["RETRY_STATUSES", "TRANSIENT_STATUSES", "UploadResult", "upload_all"]
