"""The size of a located fault in physical units (issue 18, monitor.quantify)."""

import math

import numpy as np
import pytest

from jointscope.monitor.quantify import (
    FaultSize,
    SizeModel,
    builtin_sizes,
    estimate_size,
    fit_relation,
    projection,
)
from jointscope.monitor.signatures import Diagnosis, build_library


def _library():
    n = 4
    pattern = np.array([1.0, 2.0, 0.0, 1.0])
    return build_library("m", ["A"], ["shoulder"], [("elbow_friction", "elbow", "friction",
                                                    {"shoulder": pattern})],
                         edges=tuple(range(n + 1)))


def test_a_power_law_is_recovered_with_its_interval():
    rng = np.random.default_rng(0)
    truth = np.repeat([0.1, 0.2, 0.4, 0.8], 10)
    x = 50 * truth ** (1 / 1.2) * np.exp(0.05 * rng.standard_normal(truth.size))
    rel = fit_relation("elbow_friction", "friction", "elbow", "N·m", truth, x, 4.0)
    assert rel.slope == pytest.approx(1.2, rel=0.05)
    assert rel.residual_low < 0 < rel.residual_high
    lib = _library()
    model = SizeModel("m", {"elbow_friction": rel})
    c = lib.centroids[0]
    d = Diagnosis("elbow_friction", "elbow", "friction", 0.99, 0.5, {}, "m", ("shoulder",))
    for size in (0.15, 0.3, 0.6):
        features = {"shoulder": c * 50 * size ** (1 / 1.2)}
        assert projection(features, lib, "elbow_friction") == pytest.approx(
            50 * size ** (1 / 1.2))
        est = estimate_size(d, features, lib, model).size
        assert est.value == pytest.approx(size, rel=0.05)
        assert est.low < size < est.high and est.unit == "N·m"
        assert est.share_of_rated == pytest.approx(est.value / 4.0)
        assert FaultSize.from_dict(est.to_dict()) == est
        assert "N·m added friction at the elbow" in est.text
    # Far outside what the relation was fitted on: no number without meaning.
    far = estimate_size(d, {"shoulder": c * 50 * 30.0}, lib, model)
    assert far.size is None and "outside the calibrated range" in far.reason


def test_the_twin_ships_its_size_relations():
    sizes = builtin_sizes("twin-2link")
    assert set(sizes.relations) == {"shoulder_friction", "elbow_friction", "elbow_backlash"}
    for rel in sizes.relations.values():
        assert 0.5 < rel.slope < 1.5 and rel.n_visits >= 30
        # The 90 % interval is tight: within a factor 1.3 of the estimate either way.
        assert math.exp(rel.residual_high) < 1.3 and math.exp(rel.residual_low) > 1 / 1.3
    assert sizes.relations["elbow_backlash"].unit == "arcmin"
    assert builtin_sizes("no-such-model") is None


def test_fit_sizes_recovers_each_class_and_travels_with_its_library():
    """Training visits on an exact power law x = 40·size^(1/0.8) along the class's centroid:
    fit_sizes recovers the exponent and the unit of each kind (backlash from its half-gap in
    rad to the total gap in arcmin), and the relations survive the library's file."""
    from dataclasses import replace

    from jointscope.monitor.quantify import ARCMIN, fit_sizes, sizes_for
    from jointscope.monitor.signatures import SignatureLibrary, TrainingVisit

    pattern_f, pattern_b = np.array([1.0, 2.0, 0.0, 1.0]), np.array([0.0, -1.0, 3.0, 1.0])
    lib = build_library("m", ["A"], ["shoulder"], [
        ("elbow_friction", "elbow", "friction", {"shoulder": pattern_f}),
        ("elbow_backlash", "elbow", "backlash", {"shoulder": pattern_b})],
        edges=tuple(range(5)))
    rng = np.random.default_rng(1)
    visits = []
    for robot in range(4):
        for share in (0.25, 0.5, 1.0):
            for fault, value, size in (("elbow_friction", 0.4 * share, 0.4 * share),
                                       ("elbow_backlash", 4e-4 * share,
                                        2 * 4e-4 * share * ARCMIN)):
                c = lib.centroids[lib.faults.index(fault)]
                x = 40 * size ** (1 / 0.8) * np.exp(0.02 * rng.standard_normal())
                visits.append(TrainingVisit(robot, fault, "elbow", fault.split("_")[1],
                                            value, {"shoulder": c * x}))
    sizes = fit_sizes(lib, visits, rated_torque=lambda joint: 4.0)
    for fault, unit in (("elbow_friction", "N·m"), ("elbow_backlash", "arcmin")):
        rel = sizes.relations[fault]
        assert rel.slope == pytest.approx(0.8, rel=0.03) and rel.unit == unit
        assert rel.n_visits == 12 and rel.residual_low < 0 < rel.residual_high
        assert len(rel.training) == 12 and {r for _, _, r in rel.training} == set(range(4))
    assert sizes.relations["elbow_friction"].rated_torque == 4.0
    assert sizes.relations["elbow_backlash"].rated_torque is None
    carried = SignatureLibrary.from_bytes(replace(lib, sizes=sizes).to_bytes())
    assert carried.sizes == sizes
    assert carried.sizes.refitted() == sizes  # the kept training visits give it again
    assert SignatureLibrary.from_bytes(lib.to_bytes()).sizes is None

    class Spec:  # a robot of model "m" with the library's sensor
        model, sensor_names = "m", ("A",)

    assert sizes_for(Spec(), carried) == sizes
    assert sizes_for(Spec(), lib) is None  # a library without relations: no size


def test_the_residual_correction_reads_a_robots_difference_from_the_shape_of_its_change():
    """A robot's stiffer or softer drive scales its projection as a larger or smaller fault
    would (x = g·40·size^1.25, g differing by robot) but also tilts its change towards
    another band shape: the power law alone is off by g^0.8, the ridge correction on the
    whole feature vector reads g from the shape and recovers the size (method.md §9)."""
    lib = _library()
    c = lib.centroids[0]
    tilt = np.array([1.0, -1.0, 1.0, 1.0])
    tilt -= (tilt @ c) * c  # a shape orthogonal to the class's signature
    tilt /= np.linalg.norm(tilt)
    rng = np.random.default_rng(3)

    def visit(gain, size):
        return c * gain * 40 * size ** 1.25 + tilt * 20 * math.log(gain)

    sizes, xs, robots, vectors = [], [], [], []
    for robot in range(8):
        gain = math.exp(0.3 * rng.standard_normal())
        for size in (0.25, 0.5, 1.0):
            v = visit(gain, size)
            sizes.append(size), xs.append(v @ c), robots.append(robot), vectors.append(v)
    plain = fit_relation("elbow_friction", "friction", "elbow", "N·m", sizes, xs, 4.0,
                         groups=robots)
    corrected = fit_relation("elbow_friction", "friction", "elbow", "N·m", sizes, xs, 4.0,
                             groups=robots, features=np.array(vectors))
    assert plain.weights == () and len(corrected.weights) == 4
    errors = {"plain": [], "corrected": []}
    for gain in (0.7, 1.35):  # new robots
        for size in (0.3, 0.7):
            v = visit(gain, size)
            for name, rel in (("plain", plain), ("corrected", corrected)):
                errors[name].append(abs(math.exp(rel.log_size(v @ c, v)) / size - 1))
    # The ridge shrinks the correction (its penalty is a share of the features' whole
    # spread, most of which is the size's own), so it recovers most, not all, of it.
    assert max(errors["plain"]) > 0.15
    assert max(errors["corrected"]) < min(0.08, 0.5 * max(errors["plain"]))
    # Its interval is the held-out residuals' too: narrower than the plain law's.
    assert corrected.residual_high - corrected.residual_low < \
        0.5 * (plain.residual_high - plain.residual_low)
    # It travels with the library's file.
    model = SizeModel("m", {"elbow_friction": corrected})
    assert SizeModel.from_json(model.to_json()) == model
    d = Diagnosis("elbow_friction", "elbow", "friction", 0.99, 0.5, {}, "m", ("shoulder",))
    est = estimate_size(d, {"shoulder": visit(1.35, 0.5)}, lib, model).size
    assert est.value == pytest.approx(0.5, rel=0.08) and est.low < 0.5 < est.high
    # A file whose relation does not fit: refused on reading, or no size (never a crash).
    from dataclasses import replace

    with pytest.raises(ValueError, match="weights"):
        replace(corrected, feature_mean=corrected.feature_mean[:2])
    short = SizeModel("m", {"elbow_friction": replace(corrected, weights=(0.1,) * 3,
                                                      feature_mean=(0.0,) * 3)})
    got = estimate_size(d, {"shoulder": visit(1.35, 0.5)}, lib, short)
    assert got.size is None and "fitted on 3 features" in got.reason
