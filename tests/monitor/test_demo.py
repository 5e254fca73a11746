"""The maintenance workflow end to end on the twin (what `jointscope demo` runs)."""

import itertools

import pytest

from jointscope.monitor.assess import LEVELS
from jointscope.monitor.demo import run_demo


def rank(level):
    return LEVELS.index(level)


def test_growing_shoulder_friction_climbs_the_levels_and_is_located(tmp_path):
    rows = run_demo(tmp_path, weeks=10, fault="shoulder_friction")
    levels = [r["level"] for r in rows]
    assert all(rank(a) <= rank(b) for a, b in itertools.pairwise(levels))
    assert levels[0] == "O" and levels[-1] == "E" and {"S", "H"} <= set(levels)
    assert all(r["located_joint"] == "shoulder" for r in rows if r["level"] != "O")
    # The projected time to the alarm shrinks while the score is still below it.
    ahead = [r["to_alarm_days"] for r in rows if r["to_alarm_days"]]
    assert ahead == sorted(ahead, reverse=True) and len(ahead) >= 2
    assert (tmp_path / "jointscope.db").exists()


def test_healthy_weeks_stay_o(tmp_path):
    rows = run_demo(tmp_path, weeks=6, fault="shoulder_friction", growth=0.0)
    assert [r["level"] for r in rows] == ["O"] * 6


@pytest.mark.slow
def test_growing_elbow_backlash_is_located_at_the_elbow(tmp_path):
    rows = run_demo(tmp_path, weeks=10, fault="elbow_backlash")
    assert rows[-1]["level"] in ("H", "E")
    assert [r["located_joint"] for r in rows[-4:]] == ["elbow"] * 4
