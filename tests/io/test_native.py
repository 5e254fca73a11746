"""Native HDF5 recordings: exact round trip; corrupt files give FormatError."""

import numpy as np
import pytest

from jointscope import io
from jointscope.errors import FormatError
from jointscope.recording import Channel, Recording


def test_exact_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    rec = Recording(
        (Channel("u", "excitation", "velocity_command", "V", "shoulder"),
         Channel("A", "response", "acceleration", "V", "link1@1/7", full_scale=2.5),
         Channel("enc", "auxiliary", "angle", "rad")),
        rng.standard_normal((3, 777)) * [[1e-300], [1.0], [1e300]], 125.0,
        {"robot": "r1", "posture": [0, 30], "note": "ünïcode"},
    )
    path = tmp_path / "rec.h5"
    io.write(rec, path)
    back = io.read(path)
    np.testing.assert_array_equal(back.data, rec.data)
    assert back.channels == rec.channels
    assert back.sample_rate == rec.sample_rate and back.metadata == rec.metadata
    assert not (tmp_path / "rec.h5.part").exists()


def test_table_round_trip(tmp_path):
    rec = Recording((Channel("x", "excitation", "command"), Channel("y")),
                    np.random.default_rng(1).standard_normal((2, 50)), 10.0)
    path = tmp_path / "rec.csv"
    io.write(rec, path)
    back = io.read(path, sample_rate=10.0)
    np.testing.assert_array_equal(back.data, rec.data)
    assert back.names == ["x", "y"]


def test_truncated_and_wrong_files(tmp_path):
    rec = Recording((Channel("x", "excitation"), Channel("y")), np.ones((2, 5000)), 10.0)
    good = tmp_path / "good.h5"
    io.write(rec, good, compression=None)
    cut = tmp_path / "cut.h5"
    cut.write_bytes(good.read_bytes()[:5000])
    with pytest.raises(FormatError):
        io.read(cut)
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("1,2\n3,4\n5\n")
    with pytest.raises(FormatError, match="columns"):
        io.read(ragged, sample_rate=1.0)
    binary = tmp_path / "bin.dat"
    binary.write_bytes(b"\x00\x01\x02" * 100)
    with pytest.raises(FormatError, match="binary"):
        io.read(binary, sample_rate=1.0)
    with pytest.raises(FormatError, match="unknown format"):
        io.read(good, format="uff")
