"""Limits, levels, trends and localisation on constructed score series."""

import numpy as np
import pytest

from jointscope.errors import ConfigError
from jointscope.monitor.assess import Limits, level, locate, locate_common, trend
from jointscope.monitor.results import CommonEvidence as E

LIM = Limits()


def test_static_levels():
    assert [level(s, LIM) for s in (1.0, 3.0, 5.9, 6.0, 11.9, 12.0, 40.0)] == [
        "O", "S", "S", "H", "H", "E", "E"]
    with pytest.raises(ValueError):
        level(float("nan"), LIM)


def test_rate_of_change_raises_an_early_s():
    t = np.arange(5.0)
    # Below the alert limit, climbing 0.5 per test: the alarm is 7 tests away → still O.
    slow = trend(t, [0.5, 1.0, 1.5, 2.0, 2.5], LIM)
    assert slow.slope == pytest.approx(0.5)
    assert slow.to_alarm == pytest.approx(7.0)  # (6 − 2.5) / 0.5
    assert level(2.5, LIM, slow) == "O"
    # Climbing 1 per test: the alarm is 3.5 tests away, within the 4-test horizon → S.
    fast = trend(t, [-1.5, -0.5, 0.5, 1.5, 2.5], LIM)
    assert fast.to_alarm == pytest.approx(3.5)
    assert level(2.5, LIM, fast) == "S"
    # With weekly tests the horizon is in days.
    assert level(2.5, LIM, trend(t * 7, [-1.5, -0.5, 0.5, 1.5, 2.5], LIM),
                 test_interval=7.0) == "S"


def test_trend_is_robust_and_projects_with_uncertainty():
    t = np.arange(6.0) * 7.0  # weekly tests [days]
    s = 1.0 + 0.25 * t / 7.0
    s[3] = 9.0  # one outlying test
    tr = trend(t, s, LIM)
    assert tr.slope == pytest.approx(0.25 / 7.0, rel=0.05)
    lo, hi = tr.to_alarm_range
    assert lo <= tr.to_alarm <= hi
    flat = trend(t, np.ones(6), LIM)
    assert flat.to_alarm == float("inf")
    assert trend([0.0, 1.0], [1.0, 2.0], LIM) is None


def test_localisation_along_the_chain():
    joints = ("shoulder", "elbow")
    links = (1, 1, 2, 2)  # A, B on link 1; C, D on link 2
    shoulder = locate(joints, links, [13.3, 6.2, 5.4, 7.3], LIM)
    assert shoulder.joint == "shoulder" and shoulder.confidence > 0.9
    elbow = locate(joints, links, [1.1, 1.2, 6.0, 7.0], LIM)
    assert elbow.joint == "elbow"
    assert elbow.jumps["elbow"] == pytest.approx(4.8)
    # A distal fault disturbs the proximal sensors too; the rise across the elbow decides.
    both = locate(joints, links, [4.0, 3.4, 7.5, 4.7], LIM)
    assert both.joint == "elbow" and both.jumps["shoulder"] == pytest.approx(4.0)
    healthy = locate(joints, links, [0.8, 1.0, 1.1, 0.9], LIM)
    assert healthy.joint is None and healthy.confidence == 0.0
    with pytest.raises(ValueError, match="chain order"):
        locate(joints, (2, 1, 1, 2), [1, 1, 1, 1], LIM)


def test_limits_are_checked():
    with pytest.raises(ConfigError):
        Limits(alert=6.0, alarm=3.0)
    with pytest.raises(ConfigError):
        Limits(rate_window=2)


def test_locate_common_names_the_joint_whose_own_test_changed_every_sensor_alike():
    limits = Limits()
    joints = ["shoulder", "elbow"]

    def brief(common, lim=limits):
        loc = locate_common(joints, common, lim)
        return loc.joint, loc.ruled_out, set(loc.excluded)

    # Benchmark medians (validation.md): shoulder friction, elbow friction, a payload change.
    shoulder = {"shoulder": E(0.08, 9.2), "elbow": E(0.81, 4.3)}
    elbow = {"shoulder": E(0.58, 4.4), "elbow": E(0.16, 3.2)}
    payload = {"shoulder": E(0.80, 5.1), "elbow": E(0.71, 4.8)}
    assert brief(shoulder) == ("shoulder", False, {"elbow"})
    assert locate_common(joints, shoulder, limits).confidence == pytest.approx(1 - 0.08 / 0.81)
    assert brief(elbow) == ("elbow", False, {"shoulder"})
    assert brief(payload) == (None, True, {"shoulder", "elbow"})
    # A test that hardly changed, and not alike, carries no evidence; a visit below the
    # alert limit names no joint; one joint's test alone cannot rule out every joint.
    quiet = {"shoulder": E(0.7, 1.1), "elbow": E(0.8, 4.0)}
    assert brief(quiet) == (None, False, {"elbow"})
    # But a test that hardly changed yet changed every sensor alike, which noise does not
    # do, names its joint where the visit's tests that changed much changed unlike: the
    # Panda's joint 4 backlash (kept benchmark fleet), its gap opening under joint 2's sweep.
    panda = {"j1": E(0.74, 1.0), "j2": E(0.50, 3.7), "j3": E(0.83, 1.0), "j4": E(0.42, 1.4),
             "j5": E(0.87, 1.2), "j6": E(0.72, 1.0), "j7": E(0.77, 1.0)}
    loc = locate_common(list(panda), panda, limits, n_sensors=7)
    assert (loc.joint, set(loc.excluded)) == ("j4", {"j2"})
    assert loc.confidence == pytest.approx(1 - 0.42 / 0.50)
    alike_quiet = {"shoulder": E(0.05, 1.1), "elbow": E(0.8, 4.0)}
    assert brief(alike_quiet) == ("shoulder", False, {"elbow"})
    weak = {"shoulder": E(0.69, 4.5), "elbow": E(0.16, 2.9)}
    assert brief(weak)[0] == "elbow"
    below = {"shoulder": E(0.1, 2.9), "elbow": E(0.8, 2.0)}
    assert brief(below) == (None, False, set())
    # Early backlash (demo week 1): the elbow's own test changed alike but near the noise
    # (0.48 at score 2.3); that does not clear the elbow.
    early = {"shoulder": E(0.77, 3.2), "elbow": E(0.48, 2.3)}
    assert brief(early) == (None, False, {"shoulder"})
    alone = locate_common(joints, {"shoulder": E(0.2, 6.0)}, limits)
    assert alone.joint == "shoulder" and alone.confidence == pytest.approx(1 - 0.2 / np.sqrt(0.75))
    assert brief({"elbow": E(None, 9.0)}) == (None, False, set())
    assert brief({"elbow": E(0.1, None),
                  "shoulder": E(0.8, 5.0)}) == (None, False, {"shoulder"})
    assert brief({}) == (None, False, set())
    assert brief(elbow, Limits(common_change=0.1)) == (None, True, {"shoulder", "elbow"})


def test_common_change_limit_is_checked():
    with pytest.raises(ConfigError, match="common_change"):
        Limits(common_change=1.5)


def test_equal_or_missing_times_give_no_rate():
    """Field defect: tests with one time stamp printed "+5974.632/day; alarm in 0 days"."""
    assert trend([0.0, 0.0, 0.0, 0.0], [1.0, 2.0, 5.0, 5.9], LIM) is None
    assert trend([0.0, 0.0, 1e-6, 1e-6], [1.0, 2.0, 5.0, 5.9], LIM, min_span=1.0) is None
    assert trend([np.nan, np.nan, 0.0, 1.0], [1.0, 2.0, 5.0, 5.9], LIM) is None
    assert level(2.0, LIM, None) == "O"


def test_a_falling_trend_never_raises_the_level():
    """Field defect: a healthy visit after an erratic history got S with "0 days"."""
    t = np.arange(5.0) * 7
    erratic = trend(t, [8.0, 2.0, 7.5, 1.5, 1.2], LIM)
    assert erratic.slope < 0 and not erratic.rising
    assert erratic.to_alarm == float("inf")
    assert level(1.2, LIM, erratic, test_interval=7.0) == "O"


def test_reached_means_this_test_is_beyond_the_limit():
    """Field defect: a score of 5.91 below the alarm limit 6 read "alarm limit reached"."""
    t = np.arange(5.0) * 7
    tr = trend(t, [2.0, 4.0, 7.0, 8.0, 5.91], LIM)
    assert tr.to_alarm > 0  # projected from 5.91, not from a line through the others
    assert trend(t, [2.0, 3.0, 4.0, 5.0, 6.1], LIM).to_alarm == 0.0


def test_a_rate_alert_needs_enough_tests_and_a_rise_beyond_doubt():
    fast = [0.5, 1.5, 2.5]  # 3 tests, rising 1 per week toward the alarm
    tr = trend([0.0, 7.0, 14.0], fast, LIM)
    assert tr.rising and tr.to_alarm <= LIM.rate_horizon * 7
    assert level(2.5, LIM, tr, test_interval=7.0) == "O"  # 3 < min_trend_tests
    tr4 = trend([0.0, 7.0, 14.0, 21.0], [-0.5, 0.5, 1.5, 2.5], LIM)
    assert level(2.5, LIM, tr4, test_interval=7.0) == "S"
    noisy = trend(np.arange(5.0) * 7, [1.0, 2.6, 0.9, 2.7, 2.8], LIM)
    assert not noisy.rising  # the 90 % interval of the slope includes zero
    assert level(2.8, LIM, noisy, test_interval=7.0) == "O"
    with pytest.raises(ConfigError, match="min_trend_tests"):
        Limits(min_trend_tests=9)
