"""read_untrusted: the same results as read, and a crash, a hang or memory exhaustion of the
reader is a FormatError in the caller, not the caller's death."""

import json
import os
import sys
from datetime import UTC, datetime
from pathlib import Path

import h5py
import numpy as np
import pytest

from jointscope import io
from jointscope.errors import ConfigError, FormatError
from jointscope.io import _sandbox
from jointscope.recording import Channel, Recording

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX resource limits")


@pytest.fixture
def rec():
    return Recording((Channel("u", "excitation", "velocity_command", "V", "shoulder"),
                      Channel("A", "response", "acceleration", "V", "link1", full_scale=2.5)),
                     np.random.default_rng(0).standard_normal((2, 300)), 125.0,
                     {"robot": "r1", "nested": {"a": [1, 2.5, None]}})


def test_same_result_as_read(tmp_path, rec):
    path = tmp_path / "rec.h5"
    io.write(rec, path)
    back = io.read_untrusted(path)
    np.testing.assert_array_equal(back.data, rec.data)
    assert back.channels == rec.channels and back.metadata == rec.metadata
    assert back.sample_rate == rec.sample_rate


def test_tables_with_toml_datetimes(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("1,0.5\n2,0.4\n3,0.3\n")
    (tmp_path / "log.csv.toml").write_text(
        "sample_rate = 5.0\n[metadata]\nrecorded_at = 2026-01-05T08:00:00Z\nday = 2026-01-05\n"
        'at = 08:00:00\n"$date" = "not a tag: a key of its own"\n')
    assert io.read_untrusted(path).metadata == io.read(path).metadata
    assert io.read_untrusted(path).metadata["recorded_at"] == datetime(2026, 1, 5, 8, tzinfo=UTC)


def test_frf_from_uff(tmp_path):
    pytest.importorskip("pyuff")
    from jointscope.signal.frf import FRF

    f = np.arange(0, 10, 0.5)
    frf = FRF(f, np.exp(1j * f)[None, :] * [[1.0], [2.0]], np.full((2, f.size), 0.9),
              "inertance", "external")
    path = tmp_path / "frf.uff"
    io.write(frf, path, binary=True)
    back = io.read_untrusted(path, timeout=30)
    assert isinstance(back, FRF)
    np.testing.assert_allclose(back.values, frf.values)
    np.testing.assert_allclose(back.coherence, frf.coherence)


def test_errors_keep_their_type(tmp_path, rec):
    path = tmp_path / "rec.h5"
    io.write(rec, path)
    with h5py.File(path, "r+") as h5:
        h5.attrs["format_version"] = 1.5
    with pytest.raises(FormatError, match="format_version must be an integer"):
        io.read_untrusted(path)
    table = tmp_path / "t.csv"
    table.write_text("1,2\n3,4\n")
    with pytest.raises(ConfigError, match="sample_rate"):
        io.read_untrusted(table, sample_rate="fast")
    with pytest.raises(ConfigError, match="takes no option 'mapping'"):
        io.read_untrusted(table, mapping={})
    with pytest.raises(ConfigError, match="takes no option 'mapping'"):  # was a TypeError
        io.read(table, mapping={})
    with pytest.raises(ConfigError, match="plain data"):
        io.read_untrusted(table, sample_rate=1.0, roles=[object()])
    with pytest.raises(FormatError, match="not found"):
        io.read_untrusted(tmp_path / "missing.h5")
    with pytest.raises(FormatError, match="no HDF5 signature"):  # checked before any child
        io.read_untrusted(table, format="hdf5")


def test_memory_exhaustion(tmp_path):
    # A valid file of about 1 MB whose samples take 256 MiB once decompressed.
    path = tmp_path / "big.h5"
    with h5py.File(path, "w") as h5:
        h5.attrs.update({"jointscope_format": "recording", "format_version": 1,
                         "sample_rate": 1.0, "metadata": "{}"})
        ds = h5.create_dataset("data", shape=(1, 2**25), dtype="f8", chunks=(1, 2**20),
                               compression="gzip", compression_opts=1)
        for k in range(2**5):
            ds[0, k * 2**20:(k + 1) * 2**20] = 0.0
        for name in ("names", "roles", "quantities", "units", "locations"):
            ds.attrs[name] = np.array([b"x" if name == "names" else b"response"])
    assert path.stat().st_size < 2 * 2**20
    with pytest.raises(FormatError, match="needs more than the 256 MiB of memory"):
        io.read_untrusted(path, memory_limit=256 * 1024**2, timeout=60)


# -- the child's failures, forced through a sitecustomize that replaces the HDF5 reader -------

SITECUSTOMIZE = """
import os
mode = os.environ.get("JOINTSCOPE_TEST_SANDBOX")
if mode:
    import signal, sys, time
    import jointscope.io.hdf5 as hdf5
    real = hdf5.read
    def read(path):
        if mode == "segv":
            os.kill(os.getpid(), signal.SIGSEGV)
        if mode == "abort":
            os.abort()
        if mode == "hang":
            while True:
                pass
        if mode == "sleep":
            time.sleep(60)
        if mode == "memory":
            return bytearray(2**29)  # 512 MiB: more than the limit, not than the machine
        if mode == "bug":
            return {}["missing"]
        if mode == "print":
            print("garbage on stdout")
            os.write(1, b"raw bytes on fd 1")
        if mode == "exit":
            os._exit(0)
        return real(path)
    hdf5.read = read
"""


@pytest.fixture
def forced(tmp_path, monkeypatch, rec):
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(site)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    path = tmp_path / "rec.h5"
    io.write(rec, path)

    def run(mode, **kw):
        # The fork server reads sitecustomize (and the mode) when it starts: a new one.
        monkeypatch.setenv("JOINTSCOPE_TEST_SANDBOX", mode)
        _sandbox.restart()
        return io.read_untrusted(path, **kw)

    yield run
    monkeypatch.undo()
    _sandbox.restart()  # the next test's reads without the forced failures


@pytest.mark.parametrize(("mode", "match"), [
    ("segv", "the file crashed the HDF5 reader \\(SIGSEGV\\)"),
    ("abort", "the file crashed the HDF5 reader \\(SIGABRT\\)"),
    ("memory", "needs more than the 256 MiB of memory"),
    ("bug", "the HDF5 reader failed on this file \\(KeyError"),
    ("exit", "stopped without a result"),
])
def test_child_failures_are_format_errors(forced, mode, match):
    with pytest.raises(FormatError, match=match):
        forced(mode, memory_limit=256 * 1024**2)


@pytest.mark.parametrize("mode", ["hang", "sleep"])
def test_a_hang_is_stopped_at_the_timeout(forced, mode):
    import time

    start = time.monotonic()
    with pytest.raises(FormatError, match=r"reading took longer than 1\.5 s"):
        forced(mode, timeout=1.5)
    assert time.monotonic() - start < 5


def test_prints_do_not_corrupt_the_result(forced, rec):
    assert np.array_equal(forced("print").data, rec.data)


# -- the parent trusts nothing the child sends -------------------------------------------------

def frame(head, *arrays):
    text = json.dumps(head).encode()
    return len(text).to_bytes(8, "big") + text + b"".join(arrays)


@pytest.mark.parametrize("data", [
    b"", b"\x00" * 8 + b"{", frame([]),
    frame({"arrays": [{"name": "x", "dtype": "|O", "shape": [1]}]}, b"\x00" * 8),
    frame({"arrays": [{"name": "x", "dtype": "<f8", "shape": [2]}]}, b"\x00" * 8),
    frame({"arrays": [{"name": "x", "dtype": "<f8", "shape": [-1]}]}),
    frame({"arrays": []}, b"trailing"),
])
def test_malformed_frames(data):
    with pytest.raises((ValueError, KeyError, TypeError)):
        _sandbox.decode(data)


def test_results_are_validated_again():
    head, arrays = _sandbox.decode(frame(
        {"kind": "recording", "sample_rate": -1.0, "metadata": {},
         "channels": [{"name": "u", "role": "excitation"}],
         "arrays": [{"name": "data", "dtype": "<f8", "shape": [1, 2]}]},
        np.zeros(2).tobytes()))
    with pytest.raises(ValueError, match="sample rate"):
        _sandbox.rebuild(head, arrays)
    with pytest.raises(ValueError):
        _sandbox.rebuild({"kind": "os.system"}, {})


# -- real files from the fuzz campaign (validation.md): libhdf5 crashes and hangs on them -----

DATA = Path(__file__).with_name("data")


def test_a_file_that_segfaults_libhdf5_is_a_format_error():
    # Damaged superblock-0 file: H5VL_blob_put segfaults while reading the metadata attribute.
    with pytest.raises(FormatError, match=r"crashed the HDF5 reader \(SIGSEGV\)"):
        io.read_untrusted(DATA / "libhdf5_segfault.h5.bin", format="hdf5")


def test_a_file_that_hangs_libhdf5_is_stopped():
    # A mutated file of the current (checksummed) writer: the global heap has no checksum,
    # and H5HG__cache_heap_deserialize loops while reading a string attribute.
    with pytest.raises(FormatError, match=r"reading took longer than 2 s"):
        io.read_untrusted(DATA / "libhdf5_hang.h5.bin", format="hdf5", timeout=2.0)
