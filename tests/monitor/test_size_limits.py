"""A fault's size in physical units over time: its Theil–Sen trend, the projection to the
robot spec's limits (``[limits] friction_nm``, ``backlash_arcmin``), and the level the size
alone calls for — which may raise the level independently of the score (issue 18)."""

from datetime import UTC, datetime, timedelta

import numpy as np
import pytest

from jointscope.errors import ConfigError
from jointscope.monitor.assess import Limits, size_level, size_trend
from jointscope.monitor.quantify import FaultSize
from jointscope.monitor.results import SizeTrend


def sizes(values, kind="friction", joint="elbow", unit="N·m"):
    return [FaultSize(kind, joint, v, 0.8 * v, 1.2 * v, unit) for v in values]


def test_the_size_trend_is_the_theil_sen_line_and_projects_to_the_limit():
    # 0.2 N·m more every 7 days, now 1.0 N·m: the 1.6 N·m limit is 21 days away.
    days = [-28.0, -21.0, -14.0, -7.0, 0.0]
    st = size_trend(days, sizes([0.2, 0.4, 0.6, 0.8, 1.0]), Limits(friction_nm=1.6))
    assert isinstance(st, SizeTrend)
    assert (st.kind, st.joint, st.unit, st.limit) == ("friction", "elbow", "N·m", 1.6)
    assert st.slope == pytest.approx(0.2 / 7, rel=1e-12)
    assert st.to_limit == pytest.approx(21.0, rel=1e-12)
    assert st.rising and st.n_tests == 5 and st.span == 28.0
    # An exact line: the slope's interval is the slope itself, and so is the range.
    assert st.to_limit_range == pytest.approx((21.0, 21.0), rel=1e-9)
    d = st.to_dict()
    assert SizeTrend.from_dict(d) == st and d["to_limit_days"] == pytest.approx(21.0)


def test_no_trend_from_too_few_points_or_other_joints_and_kinds():
    lim = Limits(friction_nm=1.6)
    assert size_trend([-7.0, 0.0], sizes([0.5, 0.6]), lim) is None
    mixed = sizes([0.2, 0.4]) + sizes([5.0], kind="backlash", unit="arcmin") + sizes([0.6])
    # Only the points of the newest size's kind and joint count: three friction points.
    st = size_trend([-21.0, -14.0, -7.0, 0.0], mixed, lim)
    assert st.n_tests == 3 and st.kind == "friction"
    other = sizes([0.2, 0.4, 0.6], joint="shoulder") + sizes([1.0])
    assert size_trend([-21.0, -14.0, -7.0, 0.0], other, lim) is None


def test_without_a_limit_the_trend_is_kept_and_projects_nothing():
    st = size_trend([-14.0, -7.0, 0.0], sizes([0.2, 0.4, 0.6]), Limits())
    assert st.limit is None and st.to_limit is None and st.slope > 0


@pytest.mark.parametrize(("value", "values", "expected"), [
    (1.7, [1.5, 1.6, 1.7], "H"),  # beyond the limit: failure soon, whatever the score
    (1.0, [0.4, 0.6, 0.8, 1.0], "S"),  # rising beyond doubt, limit within 4 tests
    (0.5, [0.46, 0.47, 0.48, 0.5], "O"),  # rising, but the limit is 55 weeks away
    (1.0, [1.0, 1.0, 1.0, 1.0], "O"),  # not rising
])
def test_the_level_the_size_alone_calls_for(value, values, expected):
    lim = Limits(friction_nm=1.6)
    days = list(np.arange(-7.0 * (len(values) - 1), 1.0, 7.0))
    st = size_trend(days, sizes(values), lim)
    assert size_level(sizes([value])[0], st, lim, test_interval=7.0) == expected


def test_backlash_has_its_own_limit_and_no_limit_means_no_level():
    lim = Limits(backlash_arcmin=6.0)
    gap = sizes([6.5], kind="backlash", unit="arcmin")[0]
    assert size_level(gap, None, lim, 7.0) == "H"
    assert size_level(sizes([9.9])[0], None, lim, 7.0) is None  # friction: no limit given


@pytest.mark.parametrize("bad", [{"friction_nm": 0.0}, {"backlash_arcmin": -1.0},
                                 {"friction_nm": float("inf")}])
def test_limits_in_physical_units_must_be_positive(bad):
    with pytest.raises(ConfigError, match="must be a positive"):
        Limits(**bad)


@pytest.mark.slow
def test_the_service_raises_the_level_when_the_size_passes_the_spec_s_limit(tmp_path,
                                                                          robot_spec):
    """On the two-link twin, through the store: the same elbow-friction visits for a robot
    without and one with a friction limit below the estimated size. The second is H (the
    score unchanged); the size's trend over the visits projects to its limit."""
    import dataclasses

    from jointscope import io
    from jointscope.monitor import service
    from jointscope.sim.scenario import Scenario

    start = datetime(2026, 3, 2, 8, tzinfo=UTC)
    base = Scenario(seed=5)
    files = []
    for day in range(8):  # five healthy visits, then elbow friction growing
        friction = 0.0 if day < 5 else 0.15 + 0.1 * (day - 5)  # N·m: 4 to 9 % of rated
        for excited, hour in (("shoulder", 0), ("elbow", 1)):
            rec = base.with_overrides({
                "seed": 100 + 2 * day + (excited == "elbow"), "test.excited": excited,
                "faults.elbow_friction": friction,
                "recorded_at": (start + timedelta(days=7 * day, hours=hour)).isoformat(),
            }).simulate()
            files.append(tmp_path / f"d{day}-{excited}.h5")
            io.write(rec, files[-1])
    store = service.open_store(f"sqlite:///{tmp_path / 's.db'}")
    store.upgrade()
    outcomes = {}
    for rid, limits in (("free", {}), ("limited", {"friction_nm": 0.05})):
        service.add_robot(store, dataclasses.replace(robot_spec, id=rid, limits=limits))
        ids = [service.ingest_file(store, f, robot_id=rid, new_config=True).test
               for f in files[:10]]
        service.set_baseline(store, rid, ids[0::2])
        service.set_baseline(store, rid, ids[1::2])
        outcomes[rid] = [service.ingest_file(store, f, robot_id=rid).assessment
                         for f in files[10:]]
    # The elbow-excited test of the second faulty visit: S by its score.
    free, limited = outcomes["free"][3], outcomes["limited"][3]
    assert free.excited_joint == "elbow" and free.level == "S", free.to_dict()
    assert free.fault_size is not None and free.fault_size.kind == "friction"
    assert free.fault_size.value > 0.05 and free.size_level is None
    assert limited.score == pytest.approx(free.score, rel=1e-12)
    assert limited.size_level == "H" and limited.level == "H"
    # The last elbow test: its size's trend over the three sized elbow tests.
    last = outcomes["limited"][5]
    assert last.size_trend is not None and last.size_trend.n_tests == 3
    assert last.size_trend.limit == 0.05 and last.size_trend.to_limit == 0.0
    assert outcomes["free"][5].size_trend.limit is None
    back = type(last).from_dict(last.to_dict())
    assert back.size_trend == last.size_trend and back.size_level == "H"
