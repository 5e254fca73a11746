"""Reading untrusted files in a child process: the parent's side and the child's.

A file crafted against a C library (libhdf5 under h5py, zstd/lz4 under mcap) can crash or
hang the process that parses it, and a small compressed file can ask for gigabytes. So
:func:`read_in_child` reads each file in a child process of its own with

* a wall-time limit: the parent kills the child when it is exceeded;
* an address-space limit (``RLIMIT_AS``) and a CPU-time limit (``RLIMIT_CPU``, a backstop
  should the parent die) set by the child on itself before it reads, and no core dumps
  (``RLIMIT_CORE = 0``);

and turns a crash (a signal), a timeout or memory exhaustion into a FormatError.

Each child is forked from a *zygote*: a process of ours (:func:`zygote_main`, one per
calling thread) that has imported the readers once and
then only forks — it never opens a file it is asked to read. A fresh child per file, as
isolated as a new interpreter, costs about 10 ms instead of the 0.2-0.5 s (0.17 s of CPU)
of starting Python and importing numpy, h5py and the readers for every file, which was the
largest cost of a fleet service's job. (multiprocessing's ``forkserver`` would run the
parent's ``__main__`` again in every child; hence our own.) A zygote starts at its thread's
first read with the environment of that moment; :func:`restart` stops them all (after
changing the environment, e.g. in tests).

The result does not come back as a pickle: a child compromised by its input could send one
that runs code in the parent. It comes back as JSON (channel descriptions, metadata) plus
raw little-endian float64 / complex128 arrays, and the parent rebuilds the Recording or FRF
through their constructors, so it is validated again on this side.

Protocol. Parent to zygote: one JSON request per line. Zygote to parent: messages of one
type byte, an 8-byte big-endian length and the payload — ``P`` (the child's pid, JSON), ``D``
(bytes the child wrote, relayed as they come), ``X`` (the child's exit status, JSON: the
exit code, or minus the signal). The child writes one frame to its pipe: ``len(header)``
(8 bytes, big-endian), the JSON header, then each array's bytes in the order the header
lists them; raw bytes, never pickles. Anything libraries print goes to stderr (the child
points file descriptor 1 there), never into the frame.
"""

from __future__ import annotations

import json
import logging
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from datetime import date, datetime
from datetime import time as time_of_day
from pathlib import Path
from typing import Any

import numpy as np

from jointscope import errors
from jointscope.errors import ConfigError, FormatError, JointscopeError
from jointscope.recording import Channel, Recording

log = logging.getLogger("jointscope")

#: Default wall-time limit of one read [s], the child's start (about 10 ms) included.
DEFAULT_TIMEOUT = 10.0
#: Default address-space limit of the child [bytes]: 2 GiB (its libraries take ~0.2-0.4 GiB).
DEFAULT_MEMORY_LIMIT = 2 * 1024**3

LABELS = {"hdf5": "HDF5", "mcap": "MCAP", "uff": "UFF", "table": "table"}

#: Array dtypes a child may send back.
_DTYPES = {"<f8": np.float64, "<c16": np.complex128}
#: The JointscopeError types a child's error may be re-raised as.
_ERRORS = {name: getattr(errors, name) for name in (
    "FormatError", "ConfigError", "RecordingError", "SignalError")}
_TAGS = {"$datetime": datetime.fromisoformat, "$date": date.fromisoformat,
         "$time": time_of_day.fromisoformat}


# -- codec (both sides) -------------------------------------------------------------------------

def _tag(value: Any) -> Any:
    """JSON default: TOML sidecars give datetime, date and time values."""
    if isinstance(value, datetime):
        return {"$datetime": value.isoformat()}
    if isinstance(value, date):
        return {"$date": value.isoformat()}
    if isinstance(value, time_of_day):
        return {"$time": value.isoformat()}
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"metadata value of type {type(value).__name__} cannot be sent back")


def _untag(obj: dict) -> Any:
    if len(obj) == 1:
        (key, value), = obj.items()
        if key in _TAGS and isinstance(value, str):
            return _TAGS[key](value)
    return obj


def encode(obj: object) -> list[bytes | memoryview]:
    """A Recording or FRF as the chunks of one frame (header length, JSON header, arrays).

    The arrays are not copied into one buffer: a large recording would need twice its size.
    """
    arrays: list[tuple[str, np.ndarray]]
    if isinstance(obj, Recording):
        head: dict[str, Any] = {
            "status": "ok", "kind": "recording", "sample_rate": obj.sample_rate,
            "metadata": obj.metadata,
            "channels": [{"name": c.name, "role": c.role, "quantity": c.quantity,
                          "unit": c.unit, "location": c.location, "full_scale": c.full_scale}
                         for c in obj.channels]}
        arrays = [("data", np.asarray(obj.data, "<f8"))]
    else:
        # Imported only here: it pulls in scipy (0.7 s), and a Recording does not need it.
        from jointscope.signal.frf import FRF

        if not isinstance(obj, FRF):
            raise TypeError(f"a reader returned a {type(obj).__name__}")
        head = {"status": "ok", "kind": "frf", "form": obj.form, "estimator": obj.estimator,
                "n_blocks": int(obj.n_blocks)}
        arrays = [("f", np.asarray(obj.f, "<f8")), ("values", np.asarray(obj.values, "<c16"))]
        if obj.coherence is not None:
            arrays.append(("coherence", np.asarray(obj.coherence, "<f8")))
    head["arrays"] = [{"name": n, "dtype": a.dtype.str, "shape": list(a.shape)}
                      for n, a in arrays]
    text = json.dumps(head, default=_tag).encode()
    return [len(text).to_bytes(8, "big"), text] + [
        memoryview(np.ascontiguousarray(a)).cast("B") for _, a in arrays]


def _error_frame(status: str, **fields: Any) -> list[bytes | memoryview]:
    text = json.dumps({"status": status, **fields}).encode()
    return [len(text).to_bytes(8, "big"), text]


def decode(frame: bytes) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header and arrays of a frame; ValueError for anything malformed."""
    if len(frame) < 8:
        raise ValueError("no frame")
    n = int.from_bytes(frame[:8], "big")
    if n > len(frame) - 8:
        raise ValueError("frame shorter than its header")
    head = json.loads(frame[8:8 + n], object_hook=_untag)
    if not isinstance(head, dict):
        raise ValueError("header is not an object")
    arrays: dict[str, np.ndarray] = {}
    at = 8 + n
    for spec in head.get("arrays", []):
        dtype = _DTYPES[spec["dtype"]]
        shape = tuple(int(s) for s in spec["shape"])
        if any(s < 0 for s in shape):
            raise ValueError("negative shape")
        size = math.prod(shape) * np.dtype(dtype).itemsize
        if at + size > len(frame):
            raise ValueError("frame shorter than its arrays")
        arrays[str(spec["name"])] = np.frombuffer(frame, dtype, math.prod(shape),
                                                  at).reshape(shape).copy()
        at += size
    if at != len(frame):
        raise ValueError("trailing bytes after the arrays")
    return head, arrays


def rebuild(head: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Any:
    """The Recording or FRF of a decoded frame, through their validating constructors."""
    if head["kind"] == "recording":
        channels = tuple(Channel(**dict(c)) for c in head["channels"])
        return Recording(channels, arrays["data"], head["sample_rate"], head["metadata"])
    if head["kind"] == "frf":
        from jointscope.signal.frf import FRF

        return FRF(arrays["f"], arrays["values"], arrays.get("coherence"), str(head["form"]),
                   str(head["estimator"]), int(head["n_blocks"]))
    raise ValueError(f"unknown kind {head['kind']!r}")


# -- parent -------------------------------------------------------------------------------------

def _json_options(options: Mapping[str, Any]) -> dict[str, Any]:
    try:
        return json.loads(json.dumps(dict(options), allow_nan=True))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"options of read_untrusted must be plain data (numbers, strings, "
                          f"lists, tables): {exc}") from None


def _size(n: float) -> str:
    return f"{n / 1024**3:.3g} GiB" if n >= 1024**3 else f"{n / 1024**2:.3g} MiB"


def read_in_child(path: Path, name: str, options: Mapping[str, Any], *, timeout: float,
                  memory_limit: int | None) -> Any:
    """Run reader ``name`` on ``path`` in a child; see :func:`jointscope.io.read_untrusted`."""
    label = LABELS.get(name, name)
    request = json.dumps({"path": str(Path(path).resolve()), "format": name,
                          "options": _json_options(options), "memory_limit": memory_limit,
                          "cpu_seconds": math.ceil(timeout) + 1})
    started = time.monotonic()
    try:
        chunks, exitcode = _run_child(request, timeout,
                                      max_message=memory_limit or DEFAULT_MEMORY_LIMIT)
    except TimeoutError:  # the child has been killed
        raise FormatError(f"{path}: reading took longer than {timeout:g} s; the {label} "
                          "reader was stopped (a file made to hang the reader?)") from None
    except (EOFError, OSError, ValueError) as exc:  # the zygote failed twice: not the file
        log.error("the reader's zygote process failed: %s", exc)
        raise FormatError(f"{path}: the {label} reader's process could not be started "
                          f"({exc}); see the log") from None
    elapsed = time.monotonic() - started
    if exitcode == -signal.SIGXCPU:  # the CPU-time backstop
        raise FormatError(f"{path}: reading took longer than {timeout:g} s of CPU time; the "
                          f"{label} reader was stopped (a file made to hang the reader?)")
    if exitcode is not None and exitcode < 0:
        try:
            sig = signal.Signals(-exitcode).name
        except ValueError:
            sig = f"signal {-exitcode}"
        log.warning("untrusted file %s crashed the %s reader (%s; its stack, if any, is on "
                    "the service's stderr)", path, label, sig)
        hint = " (out of memory?)" if sig == "SIGKILL" else ""
        raise FormatError(f"{path}: the file crashed the {label} reader ({sig}{hint}); it is "
                          "damaged or made to attack the reader")
    try:
        head, arrays = decode(b"".join(chunks))
    except (ValueError, KeyError, TypeError) as exc:
        log.warning("the %s reader's child for %s exited with %s and no result", label, path,
                    exitcode)
        raise FormatError(f"{path}: the {label} reader stopped without a result (exit code "
                          f"{exitcode}: {exc})") from None
    status = head.get("status")
    if status == "error":
        cls = _ERRORS.get(str(head.get("type")), FormatError)
        raise cls(str(head.get("message")))
    if status == "memory":
        raise FormatError(f"{path}: reading needs more than the {_size(memory_limit or 0)} of "
                          f"memory allowed for untrusted files ({label} reader)")
    if status == "bug":
        log.error("the %s reader failed on %s: %s", label, path, head.get("traceback"))
        raise FormatError(f"{path}: the {label} reader failed on this file "
                          f"({head.get('type')}: {head.get('message')}); please report it")
    try:
        result = rebuild(head, arrays)
    except (KeyError, TypeError, ValueError, JointscopeError) as exc:
        raise FormatError(f"{path}: the {label} reader sent back an invalid result: "
                          f"{exc}") from None
    log.debug("read %s in a child process in %.3f s", path, elapsed)
    return result


# -- child --------------------------------------------------------------------------------------

def _limit(resource_id: int, value: int) -> None:
    import resource

    _soft, hard = resource.getrlimit(resource_id)
    if hard != resource.RLIM_INFINITY:
        value = min(value, hard)
    resource.setrlimit(resource_id, (value, hard))


def _child(request_text: str, fd: int) -> None:
    """The child's work (forked from the zygote): one request, one frame written to ``fd``."""
    import faulthandler
    import resource
    import traceback

    os.chdir("/")
    os.dup2(2, 1)  # whatever a library prints lands on stderr, not in the frame
    faulthandler.enable()  # a crash leaves its Python stack on stderr, for the log
    try:
        request = json.loads(request_text)
        _limit(resource.RLIMIT_CORE, 0)
        _limit(resource.RLIMIT_CPU, int(request["cpu_seconds"]))
        if request.get("memory_limit"):
            _limit(resource.RLIMIT_AS, int(request["memory_limit"]))
        from jointscope import io

        frame = encode(io.read(Path(request["path"]), format=request["format"],
                               **request["options"]))
    except MemoryError:
        frame = _error_frame("memory")
    except JointscopeError as exc:
        frame = _error_frame("error", type=type(exc).__name__, message=str(exc))
    except Exception as exc:  # a reader bug: reported to the parent, which logs it
        frame = _error_frame("bug", type=type(exc).__name__, message=str(exc)[:2000],
                             traceback=traceback.format_exc()[-8000:])
    for chunk in frame:
        view = memoryview(chunk).cast("B")
        while view:
            view = view[os.write(fd, view):]


def _send(out: Any, kind: bytes, payload: bytes) -> None:
    out.write(kind + len(payload).to_bytes(8, "big") + payload)
    out.flush()


def zygote_main() -> int:
    """The zygote's main loop: import the readers, then fork a child per request line until
    stdin closes (the parent has gone)."""
    import gc

    from jointscope import io  # noqa: F401  (imported once, here, for every child)

    # Every object so far into the permanent generation: a child's collections then leave
    # them alone, so it does not copy the pages they sit on (copy-on-write) just to look.
    gc.collect()
    gc.freeze()
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # stray prints of a library go to stderr, never into the protocol
    for line in sys.stdin.buffer:
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: read the file, write its frame, and go
            try:
                gc.disable()  # short-lived: the limits bound what it can allocate
                os.close(r)
                os.close(out.fileno())
                _child(line.decode(), w)
            finally:
                os._exit(0)
        os.close(w)
        _send(out, b"P", json.dumps(pid).encode())
        while data := os.read(r, 1 << 20):
            _send(out, b"D", data)
        os.close(r)
        _, status = os.waitpid(pid, 0)
        code = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
        _send(out, b"X", json.dumps(code).encode())
    return 0


# -- the parent's zygotes ---------------------------------------------------------------------


class _Zygote:
    """One zygote process and the protocol with it (used by one thread at a time)."""

    def __init__(self) -> None:
        package_root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        # The zygote runs this checkout's jointscope; BLAS with one thread keeps its
        # address space (inherited by every child, and counted by its memory limit) small.
        env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH"))
                                            if p)
        env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        # -P: not the working directory on sys.path; -B: write no .pyc files.
        self.proc = subprocess.Popen(
            [sys.executable, "-P", "-B", "-c",
             "import sys; from jointscope.io._sandbox import zygote_main; "
             "sys.exit(zygote_main())"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, cwd="/")
        self._fd = self.proc.stdout.fileno()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.alive():
            self.proc.kill()
        self.proc.wait(10)
        self.proc.stdin.close()
        self.proc.stdout.close()

    def _read(self, n: int, deadline: float) -> bytes:
        buf = bytearray()
        while len(buf) < n:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._fd], [], [], left)[0]:
                raise TimeoutError
            data = os.read(self._fd, min(n - len(buf), 1 << 20))
            if not data:
                raise EOFError("the zygote has gone")
            buf += data
        return bytes(buf)

    def _message(self, deadline: float, limit: int) -> tuple[bytes, bytes]:
        head = self._read(9, deadline)
        n = int.from_bytes(head[1:], "big")
        if n > limit:
            raise EOFError("a message longer than any honest frame")
        return head[:1], self._read(n, deadline)

    def run(self, request: str, timeout: float, limit: int) -> tuple[list[bytes], int]:
        """The frame's pieces and the child's exit status; TimeoutError (the child killed)
        after ``timeout``; EOFError if the zygote itself failed (it is then stopped)."""
        deadline = time.monotonic() + timeout
        self.proc.stdin.write(request.encode() + b"\n")
        self.proc.stdin.flush()
        kind, payload = self._message(deadline, limit)
        pid = int(json.loads(payload)) if kind == b"P" else None
        if pid is None:
            raise EOFError("the zygote did not start a child")
        chunks: list[bytes] = []
        size = 0
        try:
            while True:
                kind, payload = self._message(deadline, limit)
                if kind == b"X":
                    return chunks, int(json.loads(payload))
                size += len(payload)
                if size > limit:  # more than any honest frame: stop it
                    raise TimeoutError
                chunks.append(payload)
        except TimeoutError:
            os.kill(pid, signal.SIGKILL)
            self._drain(time.monotonic() + 10, limit)
            raise

    def _drain(self, deadline: float, limit: int) -> None:
        """After killing a child: read up to its exit status (else give up the zygote)."""
        try:
            while self._message(deadline, limit)[0] != b"X":
                pass
        except (TimeoutError, EOFError):
            self.stop()


_lock = threading.Lock()
_local = threading.local()
_zygotes: list[_Zygote] = []


def _zygote() -> _Zygote:
    """This thread's zygote (a new one if it has none or it has gone)."""
    z = getattr(_local, "zygote", None)
    if z is None or not z.alive():
        z = _Zygote()
        _local.zygote = z
        with _lock:
            _zygotes.append(z)
    return z


def restart() -> None:
    """Stop every zygote; each thread's next read starts a new one (with the environment
    then)."""
    with _lock:
        for z in _zygotes:
            z.stop()
        _zygotes.clear()


def _run_child(request: str, timeout: float, max_message: int) -> tuple[list[bytes], int | None]:
    """Run one read in a fresh child of this thread's zygote: the frame's pieces and the
    child's exit status. TimeoutError (the child killed) after ``timeout``."""
    for attempt in (1, 2):
        z = _zygote()
        try:
            return z.run(request, timeout, max_message)
        except (EOFError, BrokenPipeError, ValueError):  # the zygote went (not the child)
            z.stop()
            if attempt == 2:
                raise
    raise AssertionError("unreachable")
