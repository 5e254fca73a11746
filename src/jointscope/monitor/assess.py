"""Limits, condition levels, trends and localisation: pure functions on change scores.

Condition levels (thesis §2.1.1): **O** no defect; **S** not critical, repair at the earliest
convenience; **H** significant defect, failure soon; **E** shut down for repair now. With the
baseline-normalised score s of a test (≈ 1 when healthy) and the :class:`Limits`:

* E if s >= emergency;
* H if s >= alarm;
* S if s >= alert, or if the rate of change over the recent tests would carry the score
  from below the alert limit to the alarm limit within ``rate_horizon`` tests;
* O otherwise.

The trend is a Theil–Sen line through the recent (time, score) points — robust to an
outlying test — and the projected time to the alert and alarm limits comes with an
uncertainty from the spread of the pairwise slopes.

Localisation follows the kinematic chain (thesis §4.5.3): with the sensors in chain order and
each joint between the sensors before and after it, the jump across a joint is the first
distal sensor's score minus the last proximal sensor's (the base counts as zero). The
degraded joint is the **most distal joint with a significant jump**. DESIGN.md asks for the
largest jump; but a fault changes the whole arm's dynamics, the proximal sensors too, while
the rise *across* the faulty joint is its signature — "if the distal FRF were classified as
more nonlinear than the proximal FRF … a significant nonlinear effect exists across the elbow
joint drive" (thesis §4.5.3). On the twin, elbow friction raises A's score as much as the
elbow jump; the largest-jump rule then blames the shoulder (validation.md).

Better, where a visit excites each joint in turn (:func:`locate_common`, method.md §8): a
fault in a joint's drive changes every sensor's FRF by one common factor in the test that
excites that joint, and each sensor differently in the others. The engine locates by the
robot model's fault signatures where it has a library, by the common factor otherwise, and
by the chain rule only when the visit's tests cannot decide.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from jointscope.errors import ConfigError

LEVELS = ("O", "S", "H", "E")
LEVEL_TEXT = {
    "O": "no defect",
    "S": "not critical: repair at the earliest convenience",
    "H": "significant defect: failure soon",
    "E": "shut down for repair now",
}


@dataclass(frozen=True)
class Limits:
    """Limits on the baseline-normalised score (healthy ≈ 1)."""

    alert: float = 3.0
    alarm: float = 6.0
    emergency: float = 12.0
    rate_horizon: float = 4.0  # tests: projected crossing of the alarm within this → S
    rate_window: int = 5  # recent tests used for the trend
    #: A rate-of-change alert needs this many tests in the trend …
    min_trend_tests: int = 4
    #: … covering more than this many days (tests recorded at one time give no rate).
    min_trend_days: float = 1.0
    min_jump: float = 2.0  # a localisation jump smaller than this is not significant
    #: A test whose change is at most this common_change ratio changed every sensor alike:
    #: the fault is at its excited joint (method.md §8; 0 alike, 0.87 unrelated).
    common_change: float = 0.45
    #: The drive's limits in physical units (its catalogue's): added Coulomb friction at the
    #: joint output [N·m] and backlash gap [arcmin]. A located fault whose estimated size
    #: reaches its limit is H whatever its score; one projected to reach it within
    #: ``rate_horizon`` tests is at least S. None: no limit.
    friction_nm: float | None = None
    backlash_arcmin: float | None = None

    def __post_init__(self) -> None:
        if not 0 < self.alert < self.alarm < self.emergency:
            raise ConfigError("limits must satisfy 0 < alert < alarm < emergency, got "
                              f"{self.alert}, {self.alarm}, {self.emergency}")
        if self.rate_window < 3:
            raise ConfigError("limits.rate_window must be at least 3 tests")
        if not 3 <= self.min_trend_tests <= self.rate_window:
            raise ConfigError("limits.min_trend_tests must be between 3 and "
                              f"limits.rate_window ({self.rate_window})")
        if self.min_trend_days < 0:
            raise ConfigError("limits.min_trend_days must be >= 0")
        if self.rate_horizon <= 0 or self.min_jump <= 0:
            raise ConfigError("limits.rate_horizon and limits.min_jump must be positive")
        if not 0 < self.common_change < 1:
            raise ConfigError("limits.common_change must be in (0, 1), got "
                              f"{self.common_change}")
        for name in ("friction_nm", "backlash_arcmin"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ConfigError(f"limits.{name} must be a positive number, got {value}")

    def size_limit(self, kind: str) -> float | None:
        """The physical limit of a fault kind ("friction" [N·m], "backlash" [arcmin])."""
        return {"friction": self.friction_nm, "backlash": self.backlash_arcmin}.get(kind)


def robot_limits(spec) -> Limits:
    """The condition limits of a robot (:class:`jointscope.robot.RobotSpec`): the engine's
    defaults with its spec's ``[limits]`` overrides."""
    try:
        return Limits(**spec.limits)
    except ConfigError as exc:
        raise ConfigError(f"robot {spec.id!r} [limits]: {exc}") from None


@dataclass(frozen=True)
class Trend:
    """Robust trend of the recent scores and the projected crossings.

    Attributes
    ----------
    slope : float
        Theil–Sen slope [score per unit time].
    slope_low, slope_high : float
        Its 90 % confidence interval (``scipy.stats.theilslopes``).
    to_alert, to_alarm : float
        Projected time from the last test until its score, rising at ``slope``, reaches the
        limit: 0 if the last test is beyond it, inf if the trend is not rising.
    to_alarm_range : (float, float)
        The same from the high and the low end of the slope's interval.
    n_tests : int
        Tests the trend is fitted on.
    span : float
        Time they cover.
    """

    slope: float
    slope_low: float
    slope_high: float
    to_alert: float
    to_alarm: float
    to_alarm_range: tuple[float, float]
    n_tests: int = 0
    span: float = 0.0

    @property
    def rising(self) -> bool:
        """The score rises beyond doubt: the slope's whole 90 % interval is above zero."""
        return self.slope_low > 0


def _time_to(limit: float, current: float, slope: float) -> float:
    if current >= limit:
        return 0.0
    if slope <= 0:
        return float("inf")
    return (limit - current) / slope


def trend(times: Sequence[float], scores: Sequence[float], limits: Limits,
          min_span: float = 0.0) -> Trend | None:
    """Theil–Sen trend over the last ``limits.rate_window`` tests.

    None with fewer than 3 finite points or when they cover no more than ``min_span`` of
    time (equal or missing times give no rate). The crossings are projected from the last
    test's own score at the fitted slope, so "reached" (0) means the last test is beyond
    the limit, never that a line through the others is.

    Uses ``scipy.stats.theilslopes`` with its 90 % interval of the slope.
    """
    from scipy.stats import theilslopes

    t = np.asarray(times, dtype=float)[-limits.rate_window:]
    s = np.asarray(scores, dtype=float)[-limits.rate_window:]
    ok = np.isfinite(t) & np.isfinite(s)
    t, s = t[ok], s[ok]
    if t.size < 3:
        return None
    span = float(t.max() - t.min())
    if span <= min_span or np.unique(t).size < 2:
        return None
    slope, _, lo, hi = theilslopes(s, t, alpha=0.90)
    current = float(s[-1])
    return Trend(
        slope=float(slope), slope_low=float(lo), slope_high=float(hi),
        to_alert=_time_to(limits.alert, current, slope),
        to_alarm=_time_to(limits.alarm, current, slope),
        to_alarm_range=(_time_to(limits.alarm, current, hi), _time_to(limits.alarm, current, lo)),
        n_tests=int(t.size), span=span,
    )


@dataclass(frozen=True)
class SizeTrend:
    """Robust trend of a located fault's size over its configuration's tests, and the
    projection to the robot's limit for that kind (:attr:`Limits.friction_nm`,
    :attr:`Limits.backlash_arcmin`).

    Attributes
    ----------
    kind, joint, unit : str
        The fault the sizes are of ("friction" in N·m, "backlash" in arcmin).
    slope, slope_low, slope_high : float
        Theil–Sen slope [unit per day] and its 90 % interval.
    n_tests : int
        Tests with a size of this fault the trend is fitted on.
    span : float
        Days they cover.
    limit : float or None
        The robot's limit for this kind (None: none given).
    to_limit : float or None
        Days from the last test until the size, rising at ``slope``, reaches the limit: 0
        if it has; None if there is no limit or the size is not rising.
    to_limit_range : (float or None, float or None)
        The same from the high and the low end of the slope's interval.
    """

    kind: str
    joint: str
    unit: str
    slope: float
    slope_low: float
    slope_high: float
    n_tests: int
    span: float
    limit: float | None = None
    to_limit: float | None = None
    to_limit_range: tuple[float | None, float | None] = (None, None)

    @property
    def rising(self) -> bool:
        """The size grows beyond doubt: the slope's whole 90 % interval is above zero."""
        return self.slope_low > 0

    def to_dict(self) -> dict:
        return {"kind": self.kind, "joint": self.joint, "unit": self.unit,
                "slope_per_day": self.slope,
                "slope_range_per_day": [self.slope_low, self.slope_high],
                "n_tests": self.n_tests, "span_days": self.span, "limit": self.limit,
                "to_limit_days": self.to_limit,
                "to_limit_range_days": list(self.to_limit_range)}

    @classmethod
    def from_dict(cls, d: Mapping) -> SizeTrend:
        lo, hi = d["slope_range_per_day"]
        rng = d.get("to_limit_range_days") or [None, None]
        return cls(d["kind"], d["joint"], d["unit"], float(d["slope_per_day"]), float(lo),
                   float(hi), int(d["n_tests"]), float(d["span_days"]), d.get("limit"),
                   d.get("to_limit_days"), (rng[0], rng[1]))


class _Size(Protocol):
    kind: str
    joint: str
    value: float
    unit: str


def size_trend(days: Sequence[float], sizes: Sequence[_Size], limits: Limits
               ) -> SizeTrend | None:
    """Theil–Sen trend of the sizes of the newest size's fault (same kind and joint) over
    the last ``limits.rate_window`` of them; ``days`` as for :func:`trend` (the newest 0).

    None with fewer than 3 such sizes or when they span no time. The projection to the
    limit starts from the newest size, as the score's does.
    """
    from scipy.stats import theilslopes

    if not sizes:
        return None
    last = sizes[-1]
    pairs = [(t, s.value) for t, s in zip(days, sizes, strict=True)
             if s is not None and s.kind == last.kind and s.joint == last.joint
             and np.isfinite(t) and np.isfinite(s.value)][-limits.rate_window:]
    if len(pairs) < 3:
        return None
    t = np.array([p[0] for p in pairs])
    v = np.array([p[1] for p in pairs])
    span = float(t.max() - t.min())
    if span <= 0 or np.unique(t).size < 2:
        return None
    slope, _, lo, hi = theilslopes(v, t, alpha=0.90)
    limit = limits.size_limit(last.kind)

    def to(s: float) -> float | None:
        if limit is None:
            return None
        days_to = _time_to(limit, float(v[-1]), float(s))
        return None if not np.isfinite(days_to) else days_to

    return SizeTrend(last.kind, last.joint, last.unit, float(slope), float(lo), float(hi),
                     int(t.size), span, limit, to(slope), (to(hi), to(lo)))


def size_level(size: _Size | None, st: SizeTrend | None, limits: Limits,
               test_interval: float = 1.0) -> str | None:
    """The level a located fault's physical size alone calls for: H at or beyond the
    robot's limit for its kind; S when its trend rises beyond doubt over at least
    ``limits.min_trend_tests`` tests and projects the limit within ``limits.rate_horizon``
    test intervals; else O. None without a size or without a limit for its kind."""
    if size is None:
        return None
    limit = limits.size_limit(size.kind)
    if limit is None:
        return None
    if size.value >= limit:
        return "H"
    if (st is not None and st.rising and st.n_tests >= limits.min_trend_tests
            and st.to_limit is not None and st.to_limit <= limits.rate_horizon * test_interval):
        return "S"
    return "O"


def worse(a: str, b: str | None) -> str:
    """The more severe of two levels (``b`` None: ``a``)."""
    return a if b is None or LEVELS.index(a) >= LEVELS.index(b) else b


def level(score: float, limits: Limits, tr: Trend | None = None,
          test_interval: float = 1.0) -> str:
    """Condition level of a test; ``test_interval`` converts the rate horizon to time.

    A rate of change raises an early S only when the trend rises beyond doubt (its
    slope's 90 % interval above zero) over at least ``limits.min_trend_tests`` tests and
    projects the alarm within ``limits.rate_horizon`` test intervals.
    """
    if not np.isfinite(score):
        raise ValueError("score must be finite")
    if score >= limits.emergency:
        return "E"
    if score >= limits.alarm:
        return "H"
    if score >= limits.alert:
        return "S"
    if (tr is not None and tr.rising and tr.n_tests >= limits.min_trend_tests
            and tr.to_alarm <= limits.rate_horizon * test_interval):
        return "S"
    return "O"


@dataclass(frozen=True)
class Location:
    """Where along the chain the change lies."""

    joint: str | None  # None if no jump is significant
    jumps: dict[str, float]  # per joint
    confidence: float  # share of the positive jumps taken by the located joint, in [0, 1]


def locate(
    joint_order: Sequence[str],
    sensor_links: Sequence[int],
    scores: Sequence[float],
    limits: Limits,
) -> Location:
    """Locate the degraded joint from per-sensor scores.

    Parameters
    ----------
    joint_order : sequence of str
        Joints from the base outwards.
    sensor_links : sequence of int
        Per sensor, its link (1 = after the first joint), in chain order along with
        ``scores`` (sort the sensors by link and position first).
    scores : sequence of float
        Per sensor change score.
    """
    links = np.asarray(sensor_links)
    s = np.asarray(scores, dtype=float)
    if links.size != s.size:
        raise ValueError("one link per sensor score")
    if np.any(np.diff(links) < 0):
        raise ValueError("sensors must be in chain order")
    jumps: dict[str, float] = {}
    for j, name in enumerate(joint_order):
        proximal = s[links <= j]
        distal = s[links >= j + 1]
        if distal.size == 0:
            continue
        before = proximal[-1] if proximal.size else 0.0  # the base counts as zero change
        jumps[name] = float(distal[0] - before)
    significant = [name for name in joint_order
                   if name in jumps and jumps[name] >= limits.min_jump]
    if not significant:
        return Location(joint=None, jumps=jumps, confidence=0.0)
    best = significant[-1]  # the most distal
    positive = sum(v for v in jumps.values() if v > 0)
    return Location(joint=best, jumps=jumps, confidence=jumps[best] / positive)


def locate_joint_side(joint_order: Sequence[str],
                      tests: Sequence[Mapping[str, float]], limits: Limits) -> Location:
    """Locate a fault from the controller's own signals (joint-side sensors; method.md §10).

    A fault in a joint's drive changes that joint's own signals — its encoder, velocity and
    effort — most: when its joint is held, how it yields to the excited joint's coupling
    (friction holds it, a gap lets it go), and when it is excited, its own effort. So per
    test each joint's score is the largest change score of its own signals, and its margin
    the amount by which it exceeds every other joint's. The joint with the largest margin
    over the visit's tests is named if that margin is at least ``limits.min_jump``.

    Parameters
    ----------
    joint_order : sequence of str
    tests : sequence of mapping of joint to score
        Per test of the visit, per joint with joint-side sensors, the largest change score
        of its signals (NaN entries count as 0).
    limits : Limits

    Returns
    -------
    Location
        ``jumps``: per joint its largest margin; confidence: the named joint's margin over
        its own score, in [0, 1].
    """
    margins: dict[str, float] = {}
    own: dict[str, float] = {}
    for scores in tests:
        clean = {j: float(v) if np.isfinite(v) else 0.0 for j, v in scores.items()}
        for j, v in clean.items():
            others = [w for k, w in clean.items() if k != j]
            if not others:
                continue
            m = v - max(others)
            if j not in margins or m > margins[j]:
                margins[j], own[j] = m, v
    jumps = {j: margins[j] for j in joint_order if j in margins}
    if not jumps:
        return Location(joint=None, jumps={}, confidence=0.0)
    best = max(jumps, key=jumps.get)
    if jumps[best] < limits.min_jump:
        return Location(joint=None, jumps=jumps, confidence=0.0)
    return Location(joint=best, jumps=jumps,
                    confidence=float(min(1.0, jumps[best] / max(own[best], 1e-12))))


@dataclass(frozen=True)
class CommonLocation:
    """What the visit's tests say by the common factor."""

    joint: str | None  # the joint whose own test changed every sensor alike, if any
    confidence: float  # in [0, 1]
    #: Joints cleared: their own test changed beyond the alert limit and not alike.
    excluded: frozenset[str]
    #: Every joint cleared: the change is in none of the drives (payload, tooling, …?).
    ruled_out: bool


class _Evidence(Protocol):
    ratio: float | None
    score: float | None


def locate_common(joint_order: Sequence[str], common: Mapping[str, _Evidence],
                  limits: Limits, n_sensors: int = 4) -> CommonLocation:
    """Locate a fault from the visit's tests without a robot model (method.md §8).

    A fault in a joint's drive changes every sensor alike in the test that excites that
    joint, and each sensor differently in the others. If the visit reaches the alert limit,
    then of its tests that changed significantly (score at least ``limits.min_jump``) the
    one with the smallest common_change ratio names its excited joint if the ratio is at
    most ``limits.common_change``. Where none of those is alike, a test that changed less
    but alike names its joint (the smallest ratio at most the limit, of the tests not
    cleared): a fault whose own test hardly moves can change another joint's test much,
    and unlike. Clearing a joint takes more: its test must have changed beyond the alert
    limit, since noise alone gives a test of score s a ratio of about 0.87/s and a weak
    common change looks unlike.

    Parameters
    ----------
    joint_order : sequence of str
    common : mapping of excited joint to its test's evidence
        (:class:`jointscope.monitor.results.CommonEvidence`: ``ratio``, the common_change
        ratio, and ``score``, the test's score; either None where undefined)
    n_sensors : int
        Sensors behind the ratios (unrelated changes give √(1 − 1/n_sensors)).

    Returns
    -------
    CommonLocation
        Its confidence is 1 − ratio / (the next smallest ratio of the visit, else that of
        unrelated changes).
    """
    scores = {j: v.score if v.score is not None and np.isfinite(v.score) else 0.0
              for j, v in common.items()}
    ratios = {j: float(v.ratio) for j, v in common.items()
              if v.ratio is not None and np.isfinite(v.ratio)}
    excluded = frozenset(j for j, r in ratios.items()
                         if scores[j] >= limits.alert and r > limits.common_change)
    nothing = CommonLocation(None, 0.0, excluded, set(joint_order) <= excluded)
    if not common or max(scores.values()) < limits.alert:
        return CommonLocation(None, 0.0, frozenset(), False)
    changed = {j: r for j, r in ratios.items() if scores[j] >= limits.min_jump}
    alike = {j: r for j, r in changed.items() if r <= limits.common_change}
    pool = changed
    if not alike:
        # The faulty drive's own test may hardly change — a gap its own sweep keeps closed
        # opens under the torque another joint's sweep puts through it — yet change every
        # sensor alike, which noise seldom does (1 of 900 healthy UR5 tests at most 0.45);
        # the test that changed much then changed unlike (method.md §8).
        alike = {j: r for j, r in ratios.items()
                 if j not in excluded and scores[j] > 0 and r <= limits.common_change}
        pool = ratios
    if not alike:
        return nothing
    best = min(alike, key=alike.get)
    others = sorted(r for j, r in pool.items() if j != best)
    ref = others[0] if others else np.sqrt(1 - 1 / max(n_sensors, 2))
    confidence = float(np.clip(1 - alike[best] / max(ref, 1e-9), 0, 1))
    return CommonLocation(best, confidence, excluded, False)
