"""Localisation with the controller's own signals (joint-side sensors; method.md §10)."""

from dataclasses import replace

import numpy as np
import pytest

from jointscope.monitor.assess import Limits, locate_joint_side

LIMITS = Limits()


def test_the_joint_whose_own_signals_stand_out_is_named():
    # Shoulder friction: in the elbow's test the held shoulder yields differently.
    tests = [{"shoulder": 8.1, "elbow": 7.1}, {"shoulder": 58.9, "elbow": 3.6}]
    loc = locate_joint_side(["shoulder", "elbow"], tests, LIMITS)
    assert loc.joint == "shoulder"
    assert loc.jumps == pytest.approx({"shoulder": 55.3, "elbow": -1.0})
    assert loc.confidence == pytest.approx(55.3 / 58.9)


def test_no_joint_below_the_smallest_significant_margin():
    tests = [{"shoulder": 2.1, "elbow": 0.7}, {"shoulder": 2.4, "elbow": 2.0}]
    loc = locate_joint_side(["shoulder", "elbow"], tests, replace(LIMITS, min_jump=1.5))
    assert loc.joint is None and loc.confidence == 0.0
    assert loc.jumps["shoulder"] == pytest.approx(1.4)


def test_nan_scores_count_as_no_change_and_one_joint_has_no_margin():
    loc = locate_joint_side(["a", "b", "c"], [{"a": np.nan, "b": 5.0, "c": 1.0}], LIMITS)
    assert loc.joint == "b" and loc.jumps["a"] == pytest.approx(-5.0)
    assert locate_joint_side(["a", "b"], [{"a": 9.0}], LIMITS).joint is None
    assert locate_joint_side(["a", "b"], [], LIMITS).jumps == {}


def visits(response_set):
    """One twin robot with ``response_set`` sensors: baselines of 3 healthy tests per
    excitation, then a healthy visit and a moderate elbow-friction visit, assessed (with
    the twin's signature library where its sensors A–D are there)."""
    from jointscope.analysis import analyze
    from jointscope.monitor.engine import EngineTest, PartnerTest, assess_test
    from jointscope.monitor.signatures import library_for
    from jointscope.monitor.stack import TestArrays, baseline_of
    from jointscope.sim.scenario import Scenario
    from jointscope.sim.twin import twin_robot_spec

    spec = twin_robot_spec("r", sensors=response_set)
    library = library_for(spec) if response_set == "both" else None
    sensors = [s.name for s in spec.sensors_in_chain_order()]
    base = Scenario().with_overrides({"test.sensors": response_set})

    def arrays(excited, seed, **faults):
        sc = base.with_overrides({"test.excited": excited, "seed": seed,
                                  **{f"faults.{k}": v for k, v in faults.items()}})
        result = analyze(sc.simulate())
        return TestArrays.from_result(result, sensors), result

    joints = ("shoulder", "elbow")
    baselines = {e: baseline_of([arrays(e, 10 + i)[0] for i in range(3)]) for e in joints}
    from datetime import UTC, datetime

    out = {}
    for name, faults in (("healthy", {}), ("elbow_friction", {"elbow_friction": 0.2})):
        tests = {e: arrays(e, 50 + i, **faults) for i, e in enumerate(joints)}
        when = datetime(2026, 3, 1, tzinfo=UTC)
        first = tests["shoulder"]
        partner = PartnerTest(1, "shoulder", when, first[0], baselines["shoulder"])
        arr, result = tests["elbow"]
        test = EngineTest(2, "r", "elbow", when, arr, result.bands)
        out[name] = assess_test(test, baselines["elbow"], spec=spec, limits=LIMITS,
                                partners=[partner], library=library)
    return out


@pytest.fixture(scope="module")
def sensorless_visits():
    return visits("controller")


def test_sensorless_twin_locates_elbow_friction_by_the_joint_signals(sensorless_visits):
    a = sensorless_visits["elbow_friction"]
    assert a.visit.score >= LIMITS.alert
    assert a.located_joint == "elbow"
    assert a.location_method == "joint signals"
    # The common factor has no link sensors to compare, and names nothing.
    assert all(v.ratio is None for v in a.common.values())
    h = sensorless_visits["healthy"]
    assert h.visit.score < LIMITS.alert and h.located_joint is None


def test_a_mixed_set_uses_the_library_on_its_accelerometers():
    """Accelerometers A–D and the controller's signals: the twin's library (made for A–D)
    reads the accelerometers, so the fault is located by its signature and its kind
    named; the common factor is taken over the accelerometers alone."""
    out = visits("both")
    a = out["elbow_friction"]
    assert a.located_joint == "elbow" and a.location_method == "signature"
    assert a.fault_kind == "friction"
    assert all(v.ratio is not None for v in a.common.values())
    assert len(a.sensors) == 10
    assert out["healthy"].located_joint is None and out["healthy"].level == "O"


def test_a_baseline_of_a_subset_of_its_sensors():
    from jointscope.monitor.baseline import build_baseline

    rng = np.random.default_rng(0)
    frf = rng.normal(size=(4, 3, 8)) + 1j * rng.normal(size=(4, 3, 8))
    b = build_baseline(["a", "b", "c"], ["x"], rng.normal(size=(4, 3, 1)), frf, frf * 1.1,
                       np.full((4, 3, 8), 0.9))
    sub = b.select(["c", "a"])
    assert sub.sensors == ("c", "a")
    np.testing.assert_array_equal(sub.log_mag_mean, b.log_mag_mean[[2, 0]])
    np.testing.assert_array_equal(sub.centre, b.centre[[2, 0]])
    with pytest.raises(ValueError, match="no sensors d"):
        b.select(["d"])


def test_a_tests_score_leaves_out_the_excited_joints_own_encoder_and_velocity():
    from jointscope.monitor.baseline import Scores
    from jointscope.monitor.engine import scored_rows
    from jointscope.sim.twin import twin_robot_spec

    spec = twin_robot_spec("r", sensors="both")
    sensors = [s.name for s in spec.sensors_in_chain_order()]
    rows = scored_rows(spec, sensors, "elbow")
    left_out = sorted(set(sensors) - {sensors[i] for i in rows})
    assert left_out == ["enc_elbow", "vel_elbow"]
    assert {sensors[i] for i in scored_rows(spec, sensors, "shoulder")} == \
        set(sensors) - {"enc_shoulder", "vel_shoulder"}
    # Their healthy scores sit near 0.35 (the loop makes them track the command): averaged
    # in they would pull the score of a change elsewhere down.
    frf = np.array([0.35 if n in left_out else 3.0 for n in sensors])
    scores = Scores(frf=frf, htf=frf, indicators=frf, worst_indicator=("x",) * len(frf))
    assert scores.overall_of(rows) == pytest.approx(3.0)
    assert scores.overall < 3.0
    assert scores.overall_of(None) == scores.overall
    # A robot whose only signals are the excited joint's encoder and velocity keeps them.
    two = [n for n in sensors if n in ("enc_elbow", "vel_elbow")]
    assert scored_rows(spec, two, "elbow") == [0, 1]
    # Link sensors always count.
    assert scored_rows(spec, ["A", "B", "C", "D"], "elbow") == [0, 1, 2, 3]
