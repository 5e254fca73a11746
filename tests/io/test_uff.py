"""UFF dataset 58 with pyuff: the shared real files, round trips, the Hilbert check on FRFs."""

import numpy as np
import pytest

from jointscope import io
from jointscope.analysis import analyze, hilbert_check
from jointscope.errors import FormatError
from jointscope.plan import TestPlan
from jointscope.recording import Channel, Recording
from jointscope.signal.frf import FRF

pytest.importorskip("pyuff", reason="UFF needs the 'io' extra (pyuff)")


def test_shared_files(shared_data):
    uff = shared_data / "uff"
    frf = io.read(uff / "non_ascii_header.uff")  # Latin-1 "²" in its header
    assert isinstance(frf, FRF) and frf.form == "inertance"
    np.testing.assert_allclose(frf.f, np.arange(6) * 0.195313, rtol=1e-6)
    np.testing.assert_allclose(frf.values[[0, 3, 5]],
                               [0.407994, -0.299003 + 0.317213j, 3.75037 + 2.93363j], rtol=1e-5)
    th = io.read(uff / "time-history-not-all-columns-filled.uff", roles=["response"])
    assert th.sample_rate == pytest.approx(20000.0) and th.n_samples == 13
    np.testing.assert_allclose(th.data[0, [0, 12]], [-3.81956, -5.84096], rtol=1e-5)
    mic = io.read(uff / "Sample_UFF58b_bin.uff", roles=["response"])  # binary 58b
    assert mic.n_samples == 79292 and mic.sample_rate == pytest.approx(65536.0, rel=1e-4)
    np.testing.assert_allclose(mic.data[0, :3], [-0.01475526, -0.01729571, -0.01661006],
                               rtol=1e-6)
    assert np.sqrt(np.mean(mic.data[0] ** 2)) == pytest.approx(0.014345, rel=1e-3)
    with pytest.raises(FormatError, match="power spectral density"):
        io.read(uff / "sample_dataset58_psd.uff")


@pytest.mark.parametrize("binary", [False, True])
def test_recording_round_trip(tmp_path, binary):
    rng = np.random.default_rng(0)
    rec = Recording((Channel("u", "excitation", "command", "V"), Channel("A", unit="m/s^2")),
                    rng.standard_normal((2, 500)), 125.0)
    path = tmp_path / "t.uff"
    io.write(rec, path, binary=binary)
    back = io.read(path)
    assert back.names == ["u", "A"] and back.sample_rate == pytest.approx(125.0)
    np.testing.assert_allclose(back.data, rec.data, rtol=1e-5 if not binary else 1e-12,
                               atol=1e-6)


@pytest.mark.parametrize("binary", [False, True])
def test_frf_with_coherence_and_htf_round_trip(tmp_path, binary):
    from jointscope.models import sdof_frf

    f = np.arange(0, 25.6 + 0.025, 0.1)
    G = np.stack([sdof_frf(f, 10, 0.1), sdof_frf(f, 14, 0.05)])
    coh = np.clip(0.9 + 0.1 * np.cos(f), 0, 1) * np.ones((2, 1))
    frf = FRF(f, G, coh, "inertance", "H1", 10)
    path = tmp_path / "frf.uff"
    io.write(frf, path, binary=binary, htf=0.9 * G)
    back = io.read(path)
    assert back.values.shape == (2, f.size)  # the HTF records are not read as FRFs
    np.testing.assert_allclose(back.values, G, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(back.coherence, coh, rtol=1e-5)


def test_hilbert_check_on_a_measured_frf_from_uff(shared_data, tmp_path):
    """The DaISy arm's FRF, written as UFF 58 and read back, gives the same Hilbert check
    as analysing the time data directly."""
    rec = io.read(shared_data / "daisy_robot_arm.dat", format="table", sample_rate=1.0)
    plan = TestPlan().with_overrides({
        "sample_rate": 1.0, "n_samples": 1024, "excitation.f_high": 0.5,
        "frf.nperseg": 512, "frf.overlap": 0.0, "frf.window": "boxcar",
        "frf.odd_harmonics": True, "frf.n_blocks": 2, "frf.discard": 0,
        "bands": {"excited": [0.0, 0.2]}})
    direct = analyze(rec, plan).channels["ch1"]
    path = tmp_path / "arm.uff"
    io.write(direct.frf, path, htf=direct.htf)
    frf = io.read(path)
    check = hilbert_check(frf, plan)
    for key in ("rms_ratio:excited", "npr:excited", "peak_ratio:excited"):
        assert float(check.indicators[key]) == pytest.approx(direct.indicators[key], rel=1e-3)


def test_bad_uff_files(tmp_path, shared_data):
    good = (shared_data / "uff" / "non_ascii_header.uff").read_bytes()
    cut = tmp_path / "cut.uff"
    cut.write_bytes(good[: len(good) // 2])
    garbage = tmp_path / "garbage.uff"
    garbage.write_bytes(bytes(range(256)) * 10)
    for path in (cut, garbage):
        with pytest.raises(FormatError):
            io.read(path)


def test_cli_analyze_runs_the_hilbert_check_on_a_uff_frf(tmp_path):
    import json
    import subprocess
    import sys

    from jointscope.models import sdof_frf

    f = np.arange(0, 25.6 + 0.025, 0.05)
    path = tmp_path / "sdof.uff"
    io.write(FRF(f, sdof_frf(f, 10, 0.1), None, "inertance", "external"), path)
    res = subprocess.run([sys.executable, "-m", "jointscope.cli", "analyze", str(path),
                          "--json", "--set", "bands={all=[1.0, 25.6]}"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    ind = json.loads(res.stdout)["channels"]["frf0"]["indicators"]
    # A linear FRF: the check finds it linear (plan defaults: 2-term tail over 20 %).
    assert ind["rms_ratio:all"] < 0.01
