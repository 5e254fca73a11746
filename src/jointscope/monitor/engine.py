"""The maintenance engine: one pure function from a test and its context to an assessment.

:func:`assess_test` takes everything the decision needs — the test's stacked arrays, its
configuration's baseline, the scores of that configuration's earlier tests, the visit's
partner tests (the other configurations' tests recorded near it, with their baselines), the
robot spec, the limits and the robot model's signature library — and returns the typed
:class:`~jointscope.monitor.results.Assessment`. It reads no database and no file: the store,
the fleet service's workers and the detection benchmark all call this one function
(``monitor.service`` loads its inputs and saves its result).

The decision, in order:

1. scores per sensor against the baseline (``baseline.score_test``); the test's score is
   their power mean of order 4 (``Scores.overall``);
2. the visit: its tests, its score (the largest of its tests'), per test the common-factor
   evidence, and — with a library for the robot model — the signature diagnosis;
3. the trend of the configuration's scores (Theil–Sen) and the condition level;
4. the joint: by the signature library where there is one, else by the common factor, else
   by the chain rule (``assess`` module docstring) — over the link sensors only: the
   controller's own signals (joint-side sensors) enter the scores, the common factor and
   the library, but have no place along the structure for the chain rule (method.md §10).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime, timedelta

import numpy as np

from jointscope.monitor.assess import (
    Limits,
    level,
    locate,
    locate_common,
    locate_joint_side,
    size_level,
    size_trend,
    trend,
    worse,
)
from jointscope.monitor.baseline import (
    Baseline,
    common_change_against,
    relative_indicators,
    score_test,
)
from jointscope.monitor.kind import HarmonicKind, harmonic_kind
from jointscope.monitor.quantify import FaultSize, SizeModel, estimate_size
from jointscope.monitor.results import Assessment, CommonEvidence, Visit, finite_or_none
from jointscope.monitor.signatures import SignatureLibrary, change_features
from jointscope.monitor.stack import TestArrays
from jointscope.robot import RobotSpec
from jointscope.signal.harmonics import ORDERS

#: Tests of one robot recorded within this many hours of each other form one maintenance
#: visit: their scores and signatures are combined.
VISIT_HOURS = 12.0


def aware(t: datetime) -> datetime:
    """A time zone aware time (naive times are UTC)."""
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


@dataclass(frozen=True, eq=False)
class EngineTest:
    """The test to assess.

    Attributes
    ----------
    id : int
    robot : str
    excited_joint : str
    recorded_at : datetime
    arrays : TestArrays
        Its spectra and indicators (any sensor order; the baseline's is used).
    bands : mapping of str to (float, float)
        The plan's bands with their edges resolved [Hz], for the relative indicators.
    warnings : tuple of str
        The analysis's warnings, passed through to the assessment.
    """

    id: int
    robot: str
    excited_joint: str
    recorded_at: datetime
    arrays: TestArrays
    bands: Mapping[str, tuple[float, float]]
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class PartnerTest:
    """A test of another configuration of the same robot, with its own baseline."""

    id: int
    excited_joint: str
    recorded_at: datetime
    arrays: TestArrays
    baseline: Baseline


@dataclass(frozen=True)
class ScorePoint:
    """An earlier assessed test of the same configuration: when, its score, and the size of
    the fault located in it (None if none was sized)."""

    recorded_at: datetime
    score: float
    fault_size: FaultSize | None = None


def visit_partners(recorded_at: datetime, excited_joint: str,
                   candidates: Sequence[PartnerTest],
                   hours: float = VISIT_HOURS) -> list[PartnerTest]:
    """The partners of a test's visit: per other excited joint, the candidate nearest in time
    within ``hours`` (ties: the lower id). Candidates exciting the test's own joint are left
    out."""
    t0 = aware(recorded_at)
    window = timedelta(hours=hours)
    best: dict[str, PartnerTest] = {}
    for c in sorted(candidates, key=lambda c: (abs(aware(c.recorded_at) - t0), c.id)):
        if c.excited_joint == excited_joint or c.excited_joint in best:
            continue
        if abs(aware(c.recorded_at) - t0) <= window:
            best[c.excited_joint] = c
    return sorted(best.values(), key=lambda c: c.id)


def assess_test(
    test: EngineTest,
    baseline: Baseline,
    *,
    spec: RobotSpec,
    limits: Limits,
    history: Sequence[ScorePoint] = (),
    partners: Sequence[PartnerTest] = (),
    library: SignatureLibrary | None = None,
    sizes: SizeModel | None = None,
) -> Assessment:
    """Assess one test against its configuration's baseline.

    Parameters
    ----------
    test : EngineTest
    baseline : Baseline
        The baseline of the test's configuration.
    spec : RobotSpec
        The robot: joints in chain order and where its sensors are.
    limits : Limits
    history : sequence of ScorePoint
        The configuration's earlier assessed tests, oldest first (the trend's points).
    partners : sequence of PartnerTest
        The visit's other tests (see :func:`visit_partners`), at most one per excited joint.
    library : SignatureLibrary, optional
        The robot model's fault signatures; without one the joint comes from the common
        factor or the chain rule, and the kind from the harmonics of the joint's own test
        (:func:`~jointscope.monitor.kind.harmonic_kind`; none without them).
    sizes : SizeModel, optional
        The model's size relations (:mod:`jointscope.monitor.quantify`): a fault located
        by its signature then gets its size in physical units.

    Returns
    -------
    Assessment
        With ``test.id`` as its test.
    """
    arrays = test.arrays.select(baseline.sensors)
    sc = score_test(baseline, arrays.indicators, arrays.frf, arrays.htf, arrays.coherence)
    score = sc.overall_of(scored_rows(spec, baseline.sensors, test.excited_joint))
    worst = int(np.nanargmax(np.where(np.isfinite(sc.frf), sc.frf, -np.inf)))
    links = [spec.sensor(n).link for n in baseline.sensors]
    # The chain rule and the common factor read how a change spreads along the structure:
    # link sensors only. The controller's signals (joint-side sensors) see each drive
    # through its control loop; they have a rule of their own (method.md §10).
    on_links, at_joints = _sides(spec, baseline.sensors)
    chain = locate(spec.joint_names, [links[i] for i in on_links],
                   np.asarray(sc.htf)[on_links], limits)
    visit, features, joint_scores = _visit(test, arrays, baseline, score, sc.frf, partners,
                                           library, spec)
    joint_side = (locate_joint_side(spec.joint_names, joint_scores, limits)
                  if len(at_joints) > 1 else None)
    days, tr = _trend(test.recorded_at, history, score, limits)
    interval = float(np.median(np.diff(days))) if len(days) > 1 else 1.0
    lvl = level(score, limits, tr, test_interval=max(interval, 1e-9))
    visit, located, confidence = _locate(visit, chain, spec, limits, len(on_links),
                                         joint_side)
    if located is not None and visit.located_by != "signature":
        visit = replace(visit, harmonic_kind=_harmonic_kind(located, test, arrays, baseline,
                                                            partners, spec))
    size, size_note = None, ""
    if located is not None and visit.located_by == "signature" and library is not None:
        if sizes is None:
            size_note = "no size relation for this robot model"
        else:
            estimate = estimate_size(visit.diagnosis, features, library, sizes)
            size, size_note = estimate.size, estimate.reason
    st = None if size is None else size_trend(
        days, [p.fault_size for p in history] + [size], limits)
    by_size = size_level(size, st, limits, test_interval=max(interval, 1e-9))
    lvl = worse(lvl, by_size)
    relative = relative_indicators(arrays.f, arrays.frf, arrays.htf, baseline, dict(test.bands))
    return Assessment(
        test=test.id, robot=test.robot, excited_joint=test.excited_joint,
        recorded_at=aware(test.recorded_at).isoformat(), level=lvl, score=score,
        located_joint=located, confidence=confidence, worst_sensor=baseline.sensors[worst],
        to_alarm_days=None if tr is None else finite_or_none(tr.to_alarm),
        joints=tuple(spec.joint_names), sensors=tuple(baseline.sensors),
        sensor_links=tuple(links),
        sensor_positions=tuple(spec.sensor(n).position for n in baseline.sensors),
        frf_score=tuple(float(v) for v in sc.frf), htf_score=tuple(float(v) for v in sc.htf),
        indicator_score=tuple(float(v) for v in sc.indicators),
        worst_indicator=tuple(sc.worst_indicator), jumps=chain.jumps, trend=tr,
        limits=limits, warnings=tuple(test.warnings), visit=visit, fault_size=size,
        fault_size_note=size_note, size_trend=st, size_level=by_size,
        relative={k: tuple(finite_or_none(v) for v in values)
                  for k, values in relative.items()})


def _trend(recorded_at: datetime, history: Sequence[ScorePoint], score: float,
           limits: Limits):
    """Days of the trend's points relative to this test (0), and the Theil–Sen trend."""
    t0 = aware(recorded_at)
    days = [(aware(p.recorded_at) - t0).total_seconds() / 86400 for p in history] + [0.0]
    return days, trend(days, [p.score for p in history] + [score], limits,
                       min_span=limits.min_trend_days)


#: Kinds of the excited joint's own controller signals a test's score leaves out.
TRACKING_KINDS = ("encoder", "velocity")


def scored_rows(spec: RobotSpec, sensors: Sequence[str], excited_joint: str) -> list[int]:
    """The positions of ``sensors`` a test's score is the mean over: all but the excited
    joint's own encoder and velocity.

    Why: the excited joint's velocity loop makes those two track the command — their FRF
    is about 1 within the loop's bandwidth and scatters from test to test less than the
    floor of the baseline's σ — so they score about 0.35 when healthy instead of 1, also
    with a fault at the joint, and averaged in they pull every test's score down by a
    factor the alert limit was not set for. On the two-link twin's controller signals
    (method.md §10) moderate backlash then scores a median 4.1 instead of 3.3, healthy
    visits 0.94 instead of 0.80. Still analysed, shown, and read by the library and the
    localisation rules. A robot with no other sensor keeps them.
    """
    rows = []
    for i, name in enumerate(sensors):
        s = spec.sensor(name)
        if not (s.joint_side and s.joint == excited_joint and s.kind in TRACKING_KINDS):
            rows.append(i)
    return rows or list(range(len(sensors)))  # a robot with nothing else: all of them


def _sides(spec: RobotSpec, sensors: Sequence[str]) -> tuple[list[int], dict[str, list[int]]]:
    """Of ``sensors``: the positions of the link sensors, and per joint those of its
    joint-side sensors (the controller's signals)."""
    on_links: list[int] = []
    at_joints: dict[str, list[int]] = {}
    for i, name in enumerate(sensors):
        s = spec.sensor(name)
        if s.joint_side:
            at_joints.setdefault(s.joint, []).append(i)
        else:
            on_links.append(i)
    return on_links, at_joints


def _joint_scores(frf_scores, at_joints: Mapping[str, list[int]]) -> dict[str, float]:
    """Per joint, the largest change score of its own signals."""
    v = np.asarray(frf_scores, dtype=float)
    return {j: float(np.nanmax(np.where(np.isfinite(v[rows]), v[rows], -np.inf)))
            for j, rows in at_joints.items()}


def _visit(test: EngineTest, arrays: TestArrays, baseline: Baseline, score: float,
           frf_scores, partners: Sequence[PartnerTest], library: SignatureLibrary | None,
           spec: RobotSpec):
    """The visit's tests, score, common-factor evidence and signature diagnosis; its
    change features per excitation (empty without a usable library); and per test, per
    joint with joint-side sensors, the largest change score of its signals."""
    # A library applies where the robot has its sensors (a mixed set: its accelerometers).
    usable = library is not None and set(library.sensors) <= set(baseline.sensors)
    features = {}
    if usable:
        features[test.excited_joint] = _features(arrays, baseline, library)
    tests, scores, excited = [test.id], [score], [test.excited_joint]
    on_links, at_joints = _sides(spec, baseline.sensors)
    common = {test.excited_joint: _evidence(baseline, arrays, score, on_links)}
    joint_scores = [_joint_scores(frf_scores, at_joints)] if at_joints else []
    for p in partners:
        if p.excited_joint in common:
            continue
        o = p.arrays.select(p.baseline.sensors)
        o_sc = score_test(p.baseline, o.indicators, o.frf, o.htf, o.coherence)
        o_score = o_sc.overall_of(scored_rows(spec, p.baseline.sensors, p.excited_joint))
        tests.append(p.id)
        excited.append(p.excited_joint)
        scores.append(o_score)
        o_links, o_joints = _sides(spec, p.baseline.sensors)
        common[p.excited_joint] = _evidence(p.baseline, o, o_score, o_links)
        if o_joints:
            joint_scores.append(_joint_scores(o_sc.frf, o_joints))
        if usable and set(library.sensors) <= set(p.baseline.sensors):
            features[p.excited_joint] = _features(o, p.baseline, library)
    diagnosis = None
    if usable and any(e in features for e in library.excitations):
        diagnosis = library.classify(features)
    return (Visit(tests=tuple(tests), score=float(np.nanmax(scores)), common=common,
                  excited=tuple(excited),
                  diagnosis=diagnosis, located_by="signature" if diagnosis else "chain"),
            features, joint_scores)


def _harmonic_kind(joint: str, test: EngineTest, arrays: TestArrays, baseline: Baseline,
                   partners: Sequence[PartnerTest], spec: RobotSpec) -> HarmonicKind | None:
    """The harmonics rule on the link sensors of the visit's test that excites ``joint``
    (None if no test does, it has no link sensors, or it or its baseline lacks harmonics): a
    joint's friction or gap distorts the motion it drives, so only its own test carries the
    fault's harmonics (method.md §11).

    Link sensors only: the rule reads a friction torque as a command error seen through
    the loop's response at the structure. The controller's effort carries that torque
    directly, and on the two-link twin's controller signals the rule calls elbow friction
    backlash (validation.md)."""
    if test.excited_joint != joint:
        own = [p for p in partners if p.excited_joint == joint]
        if not own:
            return None
        arrays, baseline = own[0].arrays.select(own[0].baseline.sensors), own[0].baseline
    links = [n for n in baseline.sensors if not spec.sensor(n).joint_side]
    if arrays.harmonics is None or not links:
        return None
    if len(links) < len(baseline.sensors):
        arrays, baseline = arrays.select(links), baseline.select(links)
    return harmonic_kind(arrays.harmonic_f, arrays.harmonics, baseline, ORDERS)


def _features(arrays: TestArrays, baseline: Baseline, library: SignatureLibrary) -> np.ndarray:
    """A test's change features over the library's sensors."""
    if tuple(baseline.sensors) != library.sensors:
        arrays, baseline = arrays.select(library.sensors), baseline.select(library.sensors)
    return change_features(arrays.f, arrays.frf, arrays.coherence, baseline, library.edges)


def _evidence(baseline: Baseline, arrays: TestArrays, score: float,
              on_links: Sequence[int]) -> CommonEvidence:
    """The common-factor evidence of a test over its link sensors (none with fewer than
    two: one sensor's change is always "alike")."""
    if len(on_links) < 2:
        return CommonEvidence(ratio=None, score=finite_or_none(score))
    rows = None if len(on_links) == len(baseline.sensors) else on_links
    ratio = common_change_against(baseline, arrays.f, arrays.frf, arrays.coherence, rows=rows)
    return CommonEvidence(ratio=finite_or_none(ratio), score=finite_or_none(score))


def _locate(visit: Visit, chain, spec: RobotSpec, limits: Limits,
            n_sensors: int, joint_side=None) -> tuple[Visit, str | None, float]:
    """The located joint and its confidence, and the visit saying how it was found.

    A joint is named only for a visit that alerts (its score at least the alert limit):
    below it the evidence is noise. The signature library decides where it recognises the
    change; where it does not, or without a library, the common factor over the link
    sensors (``n_sensors`` of them; method.md §8); where the visit's tests cannot decide
    that, the rule of the controller's signals (``joint_side``, method.md §10) if the robot
    has them, else the chain rule.
    """
    alerts = visit.score >= limits.alert
    d = visit.diagnosis
    if d is not None and d.recognised:
        located = d.joint if alerts else None
        return replace(visit, located_by="signature"), located, d.confidence if alerts else 0.0
    common = locate_common(spec.joint_names, visit.common, limits, n_sensors)
    if common.joint is not None or common.ruled_out:
        return (replace(visit, located_by="common factor", ruled_out=common.ruled_out),
                common.joint, common.confidence)
    if d is not None:
        # The library does not recognise the change and the common factor cannot place it:
        # a change that looks like none of the joint faults (payload, tooling, structure).
        # It alerts, but names no joint — unless the controller's signals put it at the
        # joint the library's closest signature is of: two readings agree (a fault smaller
        # than the library's, say); the kind is then the harmonics rule's.
        if (joint_side is not None and joint_side.joint is not None and alerts
                and joint_side.joint == d.joint):
            return (replace(visit, located_by="joint signals"), joint_side.joint,
                    joint_side.confidence)
        return replace(visit, located_by="signature"), None, 0.0
    if joint_side is not None and joint_side.joint is not None and alerts:
        return replace(visit, located_by="joint signals"), joint_side.joint, \
            joint_side.confidence
    # The visit's tests cannot decide: the chain rule on the H/G scores, unless it names a
    # joint whose own test cleared it.
    visit = replace(visit, located_by="chain")
    if not alerts or chain.joint in common.excluded:
        return visit, None, 0.0
    return visit, chain.joint, chain.confidence
