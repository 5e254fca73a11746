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


@pytest.fixture(scope="module")
def sensorless_visits():
    """One twin robot with only the controller's signals: baselines of 3 healthy tests per
    excitation, then a healthy visit and a moderate elbow-friction visit."""
    from jointscope.analysis import analyze
    from jointscope.monitor.engine import EngineTest, PartnerTest, assess_test
    from jointscope.monitor.stack import TestArrays, baseline_of
    from jointscope.sim.scenario import Scenario
    from jointscope.sim.twin import twin_robot_spec

    spec = twin_robot_spec("r", model="unmodelled", sensors="controller")
    sensors = [s.name for s in spec.sensors_in_chain_order()]
    base = Scenario(nuisance=Scenario().nuisance).with_overrides({"test.sensors": "controller"})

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
                                partners=[partner])
    return out


def test_sensorless_twin_locates_elbow_friction_by_the_joint_signals(sensorless_visits):
    a = sensorless_visits["elbow_friction"]
    assert a.visit.score >= LIMITS.alert
    assert a.located_joint == "elbow"
    assert a.location_method == "joint signals"
    # The common factor has no link sensors to compare, and names nothing.
    assert all(v.ratio is None for v in a.common.values())
    h = sensorless_visits["healthy"]
    assert h.visit.score < LIMITS.alert and h.located_joint is None
