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
        io.read(good, format="matlab")
    with pytest.raises(FormatError):
        io.read(good, format="uff")  # an HDF5 file forced through the UFF reader


def test_table_sidecar(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("1,0.5,0.1\n2,0.4,0.2\n3,0.3,0.3\n")
    (tmp_path / "log.csv.toml").write_text(
        'sample_rate = 50.0\n[metadata]\nrobot = "r1"\n'
        '[[channels]]\nname = "u"\nrole = "excitation"\nunit = "V"\n'
        '[[channels]]\nname = "A"\nquantity = "acceleration"\nfull_scale = 2.5\n'
        '[[channels]]\nname = "enc"\nrole = "auxiliary"\nquantity = "angle"\n')
    rec = io.read(path)
    assert rec.sample_rate == 50.0 and rec.names == ["u", "A", "enc"]
    assert [c.role for c in rec.channels] == ["excitation", "response", "auxiliary"]
    assert rec.channel("A").full_scale == 2.5 and rec.channel("enc").quantity == "angle"
    assert rec.metadata["robot"] == "r1"
    assert io.read(path, sample_rate=10.0).sample_rate == 10.0  # arguments win
    (tmp_path / "log.csv.toml").write_text("sample_rate = 50.0\nrate = 3\n")
    with pytest.raises(FormatError, match="unknown key 'rate'"):
        io.read(path)
    (tmp_path / "log.csv.toml").write_text('sample_rate = 5.0\n[[channels]]\nname = "u"\n')
    with pytest.raises(FormatError, match="3 columns but its sidecar describes 1"):
        io.read(path)
