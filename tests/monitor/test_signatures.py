"""Signature library: features, classification, persistence, the shipped library."""

import numpy as np
import pytest

from jointscope.monitor.baseline import build_baseline
from jointscope.monitor.signatures import (
    DEFAULT_EDGES,
    SignatureLibrary,
    build_library,
    builtin_library,
    change_features,
    session_vector,
)

F = np.arange(0, 62.5, 0.245)


def _baseline(rng, n=5):
    G = (1 + 0.01 * rng.standard_normal((n, 2, F.size))) * np.exp(1j * F / 10)
    return build_baseline(["A", "B"], ["x"], np.ones((n, 2, 1)), G, G, np.ones((n, 2, F.size)))


def test_change_features_are_the_signed_band_means_in_baseline_sigma():
    rng = np.random.default_rng(1)
    base = _baseline(rng)
    shift = np.where((F >= 10.5) & (F < 12.5), 0.1, 0.0)  # +0.1 in ln|G| in one band
    frf = np.exp(base.log_mag_mean + shift)
    feats = change_features(F, frf, np.ones((2, F.size)), base).reshape(2, -1)
    band = list(DEFAULT_EDGES).index(10.5)
    sigma = base.log_mag_std[:, (F >= 10.5) & (F < 12.5)].mean(axis=1)
    assert feats[:, band] == pytest.approx(0.1 / sigma, rel=0.15)
    others = np.delete(feats, band, axis=1)
    assert np.abs(others).max() < 1e-9


def test_library_classifies_by_pattern_not_size_and_round_trips():
    rng = np.random.default_rng(2)
    pats = {"a": rng.standard_normal(8), "b": rng.standard_normal(8)}
    sessions = [(k, "j_" + k, "friction" if k == "a" else "backlash",
                 {"shoulder": p[:4] * s + 0.05 * rng.standard_normal(4),
                  "elbow": p[4:] * s + 0.05 * rng.standard_normal(4)})
                for k, p in pats.items() for s in (1.0, 3.0, 10.0)]
    lib = build_library("m", ["A"], ["shoulder", "elbow"], sessions, edges=(0, 1, 2, 3, 4))
    d = lib.classify({"shoulder": 50 * pats["b"][:4], "elbow": 50 * pats["b"][4:]})
    assert (d.fault, d.joint, d.kind) == ("b", "j_b", "backlash") and d.similarity > 0.99
    # One excitation alone still decides, on its part of the centroids.
    assert lib.classify({"elbow": pats["a"][4:]}).fault == "a"
    again = SignatureLibrary.from_bytes(lib.to_bytes())
    assert np.array_equal(again.centroids, lib.centroids) and again.faults == lib.faults
    assert np.linalg.norm(session_vector({"elbow": np.ones(4)}, ["shoulder", "elbow"])) == 1.0


def test_prototypes_per_severity_recognise_a_pattern_that_turns_with_size():
    """Class "gap": one pattern when small, another when large; "rub": a third pattern in
    between. One centroid per class lies between the gap's two patterns, nearer "rub" than
    either: a large gap is called rub. With a prototype per severity it is a gap."""
    e = np.eye(4)
    small, large = e[0], e[1]
    rub = 0.62 * e[0] + 0.78 * e[1]  # nearer the gap's mean direction than it is itself
    sessions = [("gap", "j", "backlash", {"x": small}, "low"),
                ("gap", "j", "backlash", {"x": large}, "high"),
                ("rub", "j", "friction", {"x": rub}, "low"),
                ("rub", "j", "friction", {"x": rub}, "high")]
    plain = build_library("m", ["A"], ["x"], [s[:4] for s in sessions], edges=(0, 1, 2, 3, 4))
    assert plain.prototypes is None and plain.classify({"x": 5 * large}).fault == "rub"
    lib = build_library("m", ["A"], ["x"], [s[:4] for s in sessions], edges=(0, 1, 2, 3, 4),
                        severities=[s[4] for s in sessions])
    assert lib.prototype_faults == ("gap", "gap", "rub", "rub")
    d = lib.classify({"x": 5 * large})
    assert (d.fault, d.kind) == ("gap", "backlash") and d.similarity == pytest.approx(1.0)
    assert d.similarities["rub"] == pytest.approx(0.78 / np.hypot(0.62, 0.78))
    np.testing.assert_array_equal(lib.centroids, plain.centroids)  # sizes project on these
    again = SignatureLibrary.from_bytes(lib.to_bytes())
    np.testing.assert_array_equal(again.prototypes, lib.prototypes)
    assert again.prototype_faults == lib.prototype_faults
    assert again.classify({"x": large}).fault == "gap"
    assert SignatureLibrary.from_bytes(plain.to_bytes()).prototypes is None


def test_a_library_whose_prototypes_do_not_match_its_classes_is_refused():
    import dataclasses

    sessions = [("a", "j", "friction", {"x": np.ones(4)}), ("b", "j", "backlash",
                                                              {"x": -np.ones(4)})]
    lib = build_library("m", ["A"], ["x"], sessions, edges=(0, 1, 2, 3, 4),
                        severities=["low", "low"])
    bad = dataclasses.replace(lib, prototype_faults=("a", "c"))
    with pytest.raises(ValueError, match="prototypes"):
        SignatureLibrary.from_bytes(bad.to_bytes())


def test_a_library_carries_its_own_recognition_threshold():
    """A diagnosis is recognised from the library's threshold, which its file keeps; a file
    without one (made before it existed) gets the old constant, a bad one is refused."""
    import dataclasses
    import io
    import json

    from jointscope.monitor.signatures import RECOGNISED, Diagnosis

    sessions = [("a", "j", "friction", {"x": np.eye(4)[0]}),
                ("b", "k", "backlash", {"x": np.eye(4)[1]})]
    lib = build_library("m", ["A"], ["x"], sessions, edges=(0, 1, 2, 3, 4))
    assert lib.recognised == RECOGNISED == 0.7
    halfway = {"x": np.array([0.8, 0.0, 0.6, 0.0])}  # cosine 0.8 to "a"
    assert lib.classify(halfway).recognised
    strict = dataclasses.replace(lib, recognised=0.85)
    d = strict.classify(halfway)
    assert d.similarity == pytest.approx(0.8) and d.threshold == 0.85 and not d.recognised
    assert SignatureLibrary.from_bytes(strict.to_bytes()).recognised == 0.85
    again = Diagnosis.from_dict(d.to_dict())
    assert (again.threshold, again.recognised) == (0.85, False)
    old = d.to_dict()
    del old["threshold"]  # stored by an earlier version
    assert Diagnosis.from_dict(old).threshold == RECOGNISED

    def with_meta(**changes):
        with np.load(io.BytesIO(lib.to_bytes())) as z:
            meta = {**json.loads(str(z["meta"])), **changes}
            meta = {k: v for k, v in meta.items() if v is not None}
            buf = io.BytesIO()
            np.savez_compressed(buf, meta=np.array(json.dumps(meta)), centroids=z["centroids"])
        return buf.getvalue()

    assert SignatureLibrary.from_bytes(with_meta(recognised=None)).recognised == RECOGNISED
    for bad in (1.5, 0, "high", True, float("nan")):
        with pytest.raises(ValueError, match="recognition threshold"):
            SignatureLibrary.from_bytes(with_meta(recognised=bad))


def test_the_shipped_twin_library_is_there_and_complete():
    lib = builtin_library("twin-2link")
    assert lib is not None
    assert set(lib.faults) == {"shoulder_friction", "elbow_friction", "elbow_backlash"}
    assert lib.excitations == ("shoulder", "elbow") and lib.sensors == ("A", "B", "C", "D")
    assert np.allclose(np.linalg.norm(lib.centroids, axis=1), 1.0)
    assert builtin_library("no-such-model") is None
