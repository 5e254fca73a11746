"""The engine's typed results: an assessment, its visit, and the rows the front ends list.

Every result is a frozen dataclass with documented fields and a ``to_dict()`` for JSON (NaN
and infinity become None). Nothing in jointscope reads a result by string key; the JSON form
is for scripts and for the assessment's stored detail, which :meth:`Assessment.from_dict`
reads back (also in the older layout, where the visit was called "session").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from jointscope.monitor.assess import LEVEL_TEXT, Limits, SizeTrend, Trend
from jointscope.monitor.kind import HarmonicKind
from jointscope.monitor.quantify import FaultSize
from jointscope.monitor.signatures import Diagnosis

#: How a joint was (or would be) located.
LOCATION_METHODS = ("signature", "common factor", "joint signals", "chain")


def finite_or_none(v: float | None) -> float | None:
    """A float for JSON: None for None, NaN and ±inf."""
    return None if v is None or not math.isfinite(v) else float(v)


def _floats(values) -> list[float | None]:
    return [finite_or_none(v) for v in values]


def _nan_tuple(values) -> tuple[float, ...]:
    return tuple(np.nan if v is None else float(v) for v in values)


def _inf(v: float | None) -> float:
    return math.inf if v is None else float(v)


@dataclass(frozen=True)
class CommonEvidence:
    """What one test of a visit says by the common factor (method.md §8).

    Attributes
    ----------
    ratio : float or None
        The test's common_change ratio against its baseline (0 = every sensor changed by one
        factor, ≈ 0.87 for unrelated changes at four sensors); None where undefined.
    score : float or None
        The test's change score; None where undefined.
    """

    ratio: float | None
    score: float | None

    def to_dict(self) -> dict[str, float | None]:
        return {"ratio": finite_or_none(self.ratio), "score": finite_or_none(self.score)}


@dataclass(frozen=True)
class Visit:
    """The maintenance visit a test belongs to: the robot's tests of the other
    configurations recorded near it, one per excited joint.

    Attributes
    ----------
    tests : tuple of int
        The visit's test ids, this test first.
    excited : tuple of str
        The excited joint of each of those tests (empty in assessments stored before
        version 0.2).
    score : float
        The visit's score: the largest of its tests' scores.
    common : mapping of excited joint to CommonEvidence
    diagnosis : Diagnosis or None
        The signature library's reading of the visit; None without a library for the
        robot model.
    located_by : str
        One of :data:`LOCATION_METHODS`.
    ruled_out : bool
        The common factor cleared every joint: a change in none of the drives.
    harmonic_kind : HarmonicKind or None
        Friction or backlash by the harmonics of the located joint's own test
        (:func:`jointscope.monitor.kind.harmonic_kind`), for a joint located other than by
        its signature; None where it is located by its signature, or no test of the visit
        excites it, or its test or baseline has no harmonics.
    """

    tests: tuple[int, ...]
    score: float
    common: Mapping[str, CommonEvidence] = field(default_factory=dict)
    excited: tuple[str, ...] = ()
    diagnosis: Diagnosis | None = None
    located_by: str = "chain"
    ruled_out: bool = False
    harmonic_kind: HarmonicKind | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"tests": list(self.tests), "excited": list(self.excited),
                "score": finite_or_none(self.score),
                "common_change": {j: e.to_dict() for j, e in self.common.items()},
                "diagnosis": None if self.diagnosis is None else self.diagnosis.to_dict(),
                "located_by": self.located_by, "ruled_out": self.ruled_out,
                "harmonic_kind": None if self.harmonic_kind is None
                else self.harmonic_kind.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], test: int, score: float) -> Visit:
        diagnosis = d.get("diagnosis")
        return cls(
            tests=tuple(int(t) for t in d.get("tests") or [test]),
            score=float(d.get("score", score) if d.get("score") is not None else score),
            common={j: CommonEvidence(e.get("ratio"), e.get("score"))
                    for j, e in (d.get("common_change") or {}).items()},
            excited=tuple(d.get("excited") or ()),
            diagnosis=None if not diagnosis else Diagnosis.from_dict(diagnosis),
            located_by=d.get("located_by") or ("signature" if diagnosis else "chain"),
            ruled_out=bool(d.get("ruled_out", False)),
            harmonic_kind=None if not d.get("harmonic_kind")
            else HarmonicKind.from_dict(d["harmonic_kind"]))


def trend_to_dict(tr: Trend | None) -> dict[str, Any] | None:
    """A trend in days for JSON (a crossing never reached is None)."""
    if tr is None:
        return None
    return {"slope_per_day": tr.slope, "slope_range_per_day": [tr.slope_low, tr.slope_high],
            "to_alert_days": finite_or_none(tr.to_alert),
            "to_alarm_days": finite_or_none(tr.to_alarm),
            "to_alarm_range_days": _floats(tr.to_alarm_range)}


def trend_from_dict(d: Mapping[str, Any] | None) -> Trend | None:
    if not d:
        return None
    lo, hi = d.get("slope_range_per_day") or (d["slope_per_day"], d["slope_per_day"])
    rng = d.get("to_alarm_range_days") or [None, None]
    return Trend(slope=float(d["slope_per_day"]), slope_low=float(lo), slope_high=float(hi),
                 to_alert=_inf(d.get("to_alert_days")), to_alarm=_inf(d.get("to_alarm_days")),
                 to_alarm_range=(_inf(rng[0]), _inf(rng[1])))


@dataclass(frozen=True)
class Assessment:
    """The engine's verdict on one test.

    Attributes
    ----------
    test : int
        Test id in the store.
    robot, excited_joint, recorded_at : str
        ``recorded_at`` is ISO 8601 with time zone.
    level : str
        One of ``O``, ``S``, ``H``, ``E`` (:data:`jointscope.monitor.assess.LEVELS`).
    score : float
        The test's change score (power mean of order 4 over sensors of the FRF score,
        those of ``engine.scored_rows``), baseline-normalised (≈ 1 healthy).
    located_joint : str or None
        The degraded joint, None if none is located.
    confidence : float
        Confidence of the location, in [0, 1].
    worst_sensor : str
    to_alarm_days : float or None
        Projected days to the alarm limit (0 if beyond, None if not rising or too few tests).
    joints : tuple of str
        The robot's joints from the base outwards.
    sensors : tuple of str
        Sensors in chain order; ``sensor_links`` (1-based link of each),
        ``sensor_positions`` [m from the link's proximal joint].
    frf_score, htf_score, indicator_score : tuple of float
        Per sensor: FRF change, H/G change, largest indicator z-score (NaN if none).
    worst_indicator : tuple of str
        Per sensor, the indicator with the largest z-score.
    jumps : mapping of str to float
        Per joint, the rise of the H/G score across it (the chain rule's evidence).
    trend : Trend or None
        Theil–Sen trend of this configuration's scores, time in days.
    limits : Limits
    warnings : tuple of str
        The test's analysis warnings.
    visit : Visit
    relative : mapping of str to tuple of (float or None)
        Baseline-relative indicators per sensor: ``rel_rms_ratio:<band>`` etc. of
        (H/G)/(H₀/G₀) (DESIGN.md), one value per sensor.
    fault_size : FaultSize or None
        The located fault's size in physical units with its 90 % interval
        (:mod:`jointscope.monitor.quantify`), where the model has a calibrated relation.
    fault_size_note : str
        Why a fault located by its signature has no size (e.g. outside the calibrated
        range); empty otherwise.
    size_trend : SizeTrend or None
        Theil–Sen trend of this fault's size over the configuration's sized tests, with
        the projection to the robot's limit for its kind.
    size_level : str or None
        The level the size alone calls for against the robot's ``[limits]`` in physical
        units (None: no size, or no limit for its kind); ``level`` is at least this.
    """

    test: int
    robot: str
    excited_joint: str
    recorded_at: str
    level: str
    score: float
    located_joint: str | None
    confidence: float
    worst_sensor: str
    to_alarm_days: float | None
    joints: tuple[str, ...]
    sensors: tuple[str, ...]
    sensor_links: tuple[int, ...]
    sensor_positions: tuple[float, ...]
    frf_score: tuple[float, ...]
    htf_score: tuple[float, ...]
    indicator_score: tuple[float, ...]
    worst_indicator: tuple[str, ...]
    jumps: Mapping[str, float]
    trend: Trend | None
    limits: Limits = field(default_factory=Limits)
    warnings: tuple[str, ...] = ()
    visit: Visit | None = None
    relative: Mapping[str, tuple[float | None, ...]] = field(default_factory=dict)
    fault_size: FaultSize | None = None
    fault_size_note: str = ""
    size_trend: SizeTrend | None = None
    size_level: str | None = None

    def __post_init__(self) -> None:
        if self.visit is None:  # a test on its own is a visit of one
            object.__setattr__(self, "visit", Visit((self.test,), self.score))

    @property
    def diagnosis(self) -> Diagnosis | None:
        """The signature diagnosis of the visit, None without a library for the model."""
        return self.visit.diagnosis

    @property
    def fault_kind(self) -> str | None:
        """'friction' or 'backlash' for a located fault: by its signature where it is
        located by the library, else by the harmonics of the joint's own test (None
        without them)."""
        return None if self.kind_method is None else (
            self.diagnosis.kind if self.kind_method == "signature"
            else self.visit.harmonic_kind.kind)

    @property
    def kind_method(self) -> str | None:
        """How :attr:`fault_kind` was named: "signature", "harmonics", or None (no kind)."""
        if self.located_joint is None:
            return None
        if self.location_method == "signature":
            return "signature" if self.diagnosis is not None else None
        return "harmonics" if self.visit.harmonic_kind is not None else None

    @property
    def common(self) -> Mapping[str, CommonEvidence]:
        """Per excited joint of the visit, its test's common-factor evidence."""
        return self.visit.common

    @property
    def location_method(self) -> str:
        """How the joint was (or would be) located: one of :data:`LOCATION_METHODS`."""
        return self.visit.located_by

    @property
    def to_excite(self) -> tuple[str, ...]:
        """Joints to excite at this visit to locate its change: an alerting visit that the
        chain rule had to decide, for lack of a test exciting these joints (a fault in a
        joint's drive shows as a common factor in that joint's own test)."""
        if (self.location_method != "chain" or not self.common
                or self.visit.score < self.limits.alert):
            return ()
        return tuple(j for j in self.joints if j not in self.common)

    @property
    def unrecognised_change(self) -> bool:
        """The visit changed beyond the alert limit in a way that points at no joint: the
        signature library recognises no fault and the common factor places none, or every
        joint was excited and none of the tests changed every sensor alike."""
        if self.visit.score < self.limits.alert or self.located_joint is not None:
            return False
        if self.visit.ruled_out:
            return True
        return self.diagnosis is not None and not self.diagnosis.recognised

    @property
    def meaning(self) -> str:
        return LEVEL_TEXT[self.level]

    @property
    def combined_score(self) -> tuple[float, ...]:
        """Per sensor, the larger of the FRF and H/G scores (shown on the chain figure)."""
        return tuple(float(v) for v in np.fmax(self.frf_score, self.htf_score))

    @property
    def worst_sensor_indicator(self) -> str | None:
        """The worst sensor's worst indicator (None if unknown)."""
        if self.worst_sensor not in self.sensors:
            return None
        return self.worst_indicator[self.sensors.index(self.worst_sensor)] or None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (NaN and infinity become None)."""
        return {
            "test": self.test, "robot": self.robot, "excited_joint": self.excited_joint,
            "recorded_at": self.recorded_at, "level": self.level, "meaning": self.meaning,
            "score": float(self.score), "located_joint": self.located_joint,
            "confidence": float(self.confidence), "worst_sensor": self.worst_sensor,
            "to_alarm_days": self.to_alarm_days, "joints": list(self.joints),
            "sensors": list(self.sensors), "sensor_links": list(self.sensor_links),
            "sensor_positions": list(self.sensor_positions),
            "frf_score": _floats(self.frf_score), "htf_score": _floats(self.htf_score),
            "indicator_score": _floats(self.indicator_score),
            "worst_indicator": list(self.worst_indicator), "jumps": dict(self.jumps),
            "trend": trend_to_dict(self.trend),
            "limits": {f.name: getattr(self.limits, f.name) for f in fields(Limits)},
            "warnings": list(self.warnings), "visit": self.visit.to_dict(),
            "relative": {k: _floats(v) for k, v in self.relative.items()},
            "fault_kind": self.fault_kind, "kind_by": self.kind_method,
            "located_by": self.location_method,
            "unrecognised_change": self.unrecognised_change,
            "to_excite": list(self.to_excite),
            "fault_size": None if self.fault_size is None else self.fault_size.to_dict(),
            "fault_size_note": self.fault_size_note,
            "size_trend": None if self.size_trend is None else self.size_trend.to_dict(),
            "size_level": self.size_level,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Assessment:
        """Read back :meth:`to_dict` (also the layout of earlier versions)."""
        test, score = int(d["test"]), float(d["score"])
        return cls(
            test=test, robot=d["robot"], excited_joint=d["excited_joint"],
            recorded_at=d["recorded_at"], level=d["level"], score=score,
            located_joint=d["located_joint"], confidence=float(d["confidence"]),
            worst_sensor=d["worst_sensor"], to_alarm_days=d["to_alarm_days"],
            joints=tuple(d["joints"]), sensors=tuple(d["sensors"]),
            sensor_links=tuple(int(v) for v in d["sensor_links"]),
            sensor_positions=_nan_tuple(d["sensor_positions"]),
            frf_score=_nan_tuple(d["frf_score"]), htf_score=_nan_tuple(d["htf_score"]),
            indicator_score=_nan_tuple(d["indicator_score"]),
            worst_indicator=tuple(d["worst_indicator"]), jumps=dict(d["jumps"]),
            trend=trend_from_dict(d.get("trend")), limits=Limits(**d.get("limits", {})),
            warnings=tuple(d.get("warnings", ())),
            visit=Visit.from_dict(d.get("visit") or d.get("session") or {}, test, score),
            relative={k: tuple(finite_or_none(x) for x in v)
                      for k, v in (d.get("relative") or {}).items()},
            fault_size=None if not d.get("fault_size") else FaultSize.from_dict(
                d["fault_size"]),
            fault_size_note=d.get("fault_size_note", ""),
            size_trend=None if not d.get("size_trend") else SizeTrend.from_dict(
                d["size_trend"]),
            size_level=d.get("size_level"),
        )

    def plot(self, jumps: bool = True):
        """The robot's chain with each sensor coloured by its combined change score and the
        located joint ringed, with the H/G rise across each joint unless ``jumps`` is false
        (a matplotlib Figure; needs the ``report`` extra)."""
        from jointscope.report.figures import chain

        return chain(self.joints, self.sensors, self.sensor_links, self.sensor_positions,
                     self.combined_score, alert=self.limits.alert, alarm=self.limits.alarm,
                     emergency=self.limits.emergency, located_joint=self.located_joint,
                     confidence=self.confidence if self.located_joint else None,
                     jumps=dict(self.jumps) if jumps else None,
                     title=f"{self.robot} test {self.test}: {self.level}")

    def _repr_html_(self) -> str | None:
        try:
            from jointscope.report.html import assessment_html
        except ImportError:  # no report extra: the notebook falls back to repr
            return None
        return assessment_html(self)


@dataclass(frozen=True)
class TestSummary:
    """A stored test's record.

    Attributes
    ----------
    id : int
    robot : str
    recorded_at : datetime.datetime
        Time zone aware.
    excited_joint : str
    posture : float
        [deg]
    config_key : str
        Identity of the test configuration (excited joint, posture, plan).
    plan : mapping
        The plan the test was analysed with (:meth:`TestPlan.to_dict` layout).
    metadata : mapping
        The recording's metadata.
    warnings : tuple of str
    recording_sha256 : str
    """

    __test__ = False  # not a pytest test class

    id: int
    robot: str
    recorded_at: Any  # datetime; Any keeps the dataclass free of a runtime import cycle
    excited_joint: str
    posture: float
    config_key: str
    plan: Mapping[str, Any]
    metadata: Mapping[str, Any]
    warnings: tuple[str, ...]
    recording_sha256: str

    def to_dict(self) -> dict[str, Any]:
        return {"test": self.id, "robot": self.robot,
                "recorded_at": self.recorded_at.isoformat(),
                "excited_joint": self.excited_joint, "posture": self.posture,
                "config_key": self.config_key, "plan": dict(self.plan),
                "metadata": dict(self.metadata), "warnings": list(self.warnings),
                "recording_sha256": self.recording_sha256}


@dataclass(frozen=True)
class StatusRow:
    """The latest condition of one robot's test configuration.

    ``assessment`` is None while the configuration has no baseline (or no assessed test),
    and after a repair until the new baseline is set (``repaired_at``: the repair's time).
    """

    robot: str
    config: str
    excited_joint: str
    assessment: Assessment | None
    repaired_at: str | None = None

    def to_dict(self) -> dict[str, Any]:
        a = self.assessment
        base = {"robot": self.robot, "config": self.config, "excited_joint": self.excited_joint}
        if self.repaired_at is not None:
            base["repaired_at"] = self.repaired_at
        if a is None:
            return {**base, "level": None}
        return {**base, "test": a.test, "recorded_at": a.recorded_at, "level": a.level,
                "meaning": a.meaning, "score": a.score, "located_joint": a.located_joint,
                "confidence": a.confidence, "worst_sensor": a.worst_sensor,
                "worst_indicator": a.worst_sensor_indicator, "fault_kind": a.fault_kind,
                "unrecognised_change": a.unrecognised_change,
                "located_by": a.location_method, "to_alarm_days": a.to_alarm_days,
                "fault_size": None if a.fault_size is None else a.fault_size.to_dict()}


@dataclass(frozen=True)
class IndicatorPoint:
    """One indicator at one sensor in one test.

    ``z`` is the robust z-score against the baseline of the test's configuration, None
    where it has none (or the value is undefined). ``in_baseline``: the test is one of that
    baseline's own tests, so its z measures the baseline's scatter, not a change.
    """

    test: int
    recorded_at: str
    excited_joint: str
    config: str
    value: float | None
    z: float | None
    in_baseline: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"test": self.test, "recorded_at": self.recorded_at,
                "excited_joint": self.excited_joint, "config": self.config,
                "value": finite_or_none(self.value), "z": finite_or_none(self.z),
                "in_baseline": self.in_baseline}


@dataclass(frozen=True)
class IndicatorTrend:
    """Theil–Sen trend of an indicator's |z| over the recent tests of one configuration."""

    config: str
    tests: int
    trend: Trend

    def to_dict(self) -> dict[str, Any]:
        return {"config": self.config, "tests": self.tests, **trend_to_dict(self.trend)}


#: What a maintenance team does about a fault of each kind at a joint.
KIND_ACTION = {
    "friction": "friction in the {joint} drive: check lubrication, seals and brake drag",
    "backlash": "backlash in the {joint} drive: check the gearhead for wear and the "
                "couplings for play",
    None: "a change in the {joint} drive: inspect it",
}
LEVEL_ACTION = {
    "S": "plan it for the next convenient stop",
    "H": "schedule the repair soon: failure is near",
    "E": "shut the robot down and repair it now",
}


@dataclass(frozen=True)
class Verdict:
    """A robot's condition in one line: its worst configuration's level, the joint and
    kind behind it, what to do, and the soonest projected alarm.

    Attributes
    ----------
    level : str or None
        The worst latest level of the robot's configurations; None before any assessment.
    joint, kind : str or None
        Of the assessment that sets the level.
    to_alarm_days : float or None
        The soonest projection over the configurations (0: beyond the alarm limit).
    action : str
        What to do, in words.
    assessment : Assessment or None
        The assessment that sets the level.
    """

    level: str | None
    joint: str | None
    kind: str | None
    to_alarm_days: float | None
    action: str
    assessment: Assessment | None

    def to_dict(self) -> dict[str, Any]:
        return {"level": self.level, "joint": self.joint, "kind": self.kind,
                "to_alarm_days": self.to_alarm_days, "action": self.action,
                "test": None if self.assessment is None else self.assessment.test}


def verdict(latest: Sequence[Assessment]) -> Verdict:
    """The verdict of a robot from the latest assessment of each of its configurations."""
    from jointscope.monitor.assess import LEVELS

    if not latest:
        return Verdict(None, None, None, None, "no assessment yet: set the baselines and "
                                               "test again", None)
    worst = max(latest, key=lambda a: (LEVELS.index(a.level), a.visit.score))
    alarms = [a.to_alarm_days for a in latest if a.to_alarm_days is not None]
    soonest = min(alarms) if alarms else None
    if worst.level == "O":
        action = "no defect: test again as scheduled"
        if soonest is not None and soonest < 30:
            action += f" (the score is rising: alarm projected in {soonest:.0f} days)"
    elif worst.located_joint is not None:
        what = KIND_ACTION[worst.fault_kind].format(joint=worst.located_joint)
        action = f"{what}; {LEVEL_ACTION[worst.level]}"
    elif worst.unrecognised_change:
        action = ("a change in none of the drives: check whether the payload, tooling or "
                  "structure changed before repairing; if it is the new normal, set a new "
                  f"baseline ({LEVEL_ACTION[worst.level]} if nothing changed)")
    else:
        action = "a change no joint could be put to: " + (
            f"excite the {' and '.join(worst.to_excite)} at the next visit to locate it; "
            if worst.to_excite else "inspect the robot; ") + LEVEL_ACTION[worst.level]
    return Verdict(worst.level, worst.located_joint, worst.fault_kind, soonest, action, worst)
