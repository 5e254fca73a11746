"""The maintenance workflow end to end on the twin (what `jointscope demo` runs)."""

import itertools

import pytest

from jointscope.monitor.assess import LEVELS
from jointscope.workflows.demo import run_demo as _run_demo


def run_demo(*args, **kwargs):
    return [r.to_dict() for r in _run_demo(*args, **kwargs)]


def rank(level):
    return LEVELS.index(level)


def check_climb(rows, joint, kind):
    levels = [r["level"] for r in rows]
    assert all(rank(a) <= rank(b) for a, b in itertools.pairwise(levels)), levels
    assert levels[0] == "O" and levels[-1] == "E" and {"S", "H"} <= set(levels), levels
    assert all(r["located_joint"] == joint for r in rows if r["level"] != "O")
    assert all(r["fault_kind"] == kind for r in rows if r["level"] != "O")
    # The projected time to the alarm shrinks while the score is still below it.
    ahead = [r["to_alarm_days"] for r in rows if r["to_alarm_days"]]
    assert ahead == sorted(ahead, reverse=True) and len(ahead) >= 2


@pytest.mark.slow
def test_growing_elbow_friction_climbs_the_levels_and_is_located(tmp_path):
    rows = run_demo(tmp_path, weeks=12, fault="elbow_friction")
    check_climb(rows, "elbow", "friction")
    assert all(len(r["tests"]) == 2 for r in rows)
    weeks = _run_demo(tmp_path / "again", weeks=2, fault="elbow_friction")
    assert all(w.assessment.visit.tests == w.tests[::-1] for w in weeks)
    assert (tmp_path / "jointscope.db").exists()


def test_healthy_weeks_stay_o(tmp_path):
    rows = run_demo(tmp_path, weeks=6, fault="elbow_friction", growth=0.0)
    assert [r["level"] for r in rows] == ["O"] * 6
    assert all(r["located_joint"] is None for r in rows)


@pytest.mark.slow
def test_growing_shoulder_friction_is_located_at_the_shoulder(tmp_path):
    rows = run_demo(tmp_path, weeks=12, fault="shoulder_friction")
    check_climb(rows, "shoulder", "friction")


@pytest.mark.slow
def test_growing_elbow_backlash_is_located_at_the_elbow(tmp_path):
    rows = run_demo(tmp_path, weeks=10, fault="elbow_backlash")
    assert rows[-1]["level"] in ("H", "E")
    assert all(r["located_joint"] == "elbow" and r["fault_kind"] == "backlash" for r in rows)


@pytest.mark.slow
def test_model_free_demo_locates_by_the_common_factor(tmp_path):
    """The twin registered as a model without signatures: growing elbow friction is still
    put at the elbow in every alerting week, by the test that changed every sensor alike,
    and called friction by the harmonics of that test (method.md §11)."""
    rows = run_demo(tmp_path, weeks=6, fault="elbow_friction", model_free=True)
    alerting = [r for r in rows if r["level"] != "O"]
    assert len(alerting) >= 4
    assert all(r["located_joint"] == "elbow" and r["located_by"] == "common factor"
               for r in alerting)
    assert all(r["fault_kind"] == ("friction" if r["located_joint"] else None) for r in rows)


def test_sensorless_demo_names_joint_kind_and_size_from_the_controller_signals(tmp_path):
    """No accelerometers: the controller's encoders, velocities and efforts alone. Growing
    elbow friction (0.013 N·m a week, a fifth of the accelerometer demo's) climbs the levels
    and is recognised by the twin's library of these signals as elbow friction in every
    alerting week; once inside the library's calibrated range it gets a size whose 90 %
    interval holds the truth."""
    rows = run_demo(tmp_path, weeks=5, fault="elbow_friction", sensorless=True)
    levels = [r["level"] for r in rows]
    assert all(rank(a) <= rank(b) for a, b in itertools.pairwise(levels)), levels
    alerting = [r for r in rows if r["level"] != "O"]
    assert len(alerting) >= 3 and rank(levels[-1]) >= rank("H"), levels
    assert all(r["located_joint"] == "elbow" and r["located_by"] == "signature"
               and r["fault_kind"] == "friction" for r in alerting)
    sized = [r for r in rows if r["fault_size"] is not None]
    assert sized, rows
    for r in sized:
        size = r["fault_size"]
        assert size["low"] <= r["fault_level"] <= size["high"], r
