"""Detection benchmark: a fleet of twin robots through the maintenance engine.

The fleet (:class:`jointscope.sim.fleet.Suite`) is simulated and analysed on worker
processes; each robot's tests then go through the engine exactly as the maintenance service
would put them — the first ``n_baseline`` tests of each configuration make its baseline,
every later test is assessed by :func:`jointscope.monitor.engine.assess_test` with its
configuration's history and its visit's partner tests — but in memory, with no database.
Detection, localisation and classification are decided per visit (the tests of one
condition, one per excited joint). Nothing is mocked: the twin simulates,
:func:`jointscope.analysis.analyze` analyses, the engine decides.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from jointscope.monitor.assess import Limits, locate_common, robot_limits
from jointscope.monitor.engine import (
    EngineTest,
    PartnerTest,
    ScorePoint,
    assess_test,
    visit_partners,
)
from jointscope.monitor.quantify import size_in_unit, sizes_for
from jointscope.monitor.results import Assessment, finite_or_none
from jointscope.monitor.signatures import (
    UNMODELLED,
    SignatureLibrary,
    fleet_tests,
    library_for,
)
from jointscope.monitor.stack import TestArrays, baseline_of
from jointscope.sim.fleet import (
    SEVERITY_RANK,
    Case,
    Suite,
)
from jointscope.sim.twin import TWIN_MODEL

__all__ = ["BenchTest", "Suite", "metrics", "run", "sessions_of"]


@dataclass(frozen=True, eq=False)
class BenchTest:
    """One test of the benchmark: its case, its id, its assessment (None for a baseline
    test) and its indicators per sensor."""

    case: Case
    test: int
    assessment: Assessment | None
    indicators: Mapping[str, Mapping[str, float]]


def run(suite: Suite, *, workers: int | None = None,
        on_test: Callable[[int, int], None] | None = None) -> list[BenchTest]:
    """Simulate the suite and take every test through the engine; one row per test, in
    the suite's order (test ids count from 1 in that order, as a fresh store's would)."""
    return assess_fleet(suite, fleet_tests(suite, workers=workers, on_test=on_test),
                        model_free=suite.model_free)


def unmodelled(suite) -> str:
    """The model name a suite's robots are registered under to be assessed model-free."""
    return UNMODELLED if suite.model == TWIN_MODEL else f"unmodelled-{suite.model}"


def assess_fleet(suite, tests: Iterable, *, model_free: bool = False,
                 library: SignatureLibrary | None = None) -> list[BenchTest]:
    """Take a simulated fleet's analysed tests ((Case, TestResult) in the suite's order,
    :func:`jointscope.monitor.signatures.fleet_tests`) through the engine.

    ``model_free``: the robots are registered under a model without a library. Else the
    engine uses ``library`` if given, or the model's own (:func:`library_for`). One fleet
    simulated once can so be assessed both ways.
    """
    model = unmodelled(suite) if model_free else suite.model
    fleet = {r: _Robot(suite.robot_spec(r, model=model),
                       None if model_free else library) for r in range(suite.n_robots)}
    rows = []
    for test_id, (case, result) in enumerate(tests, 1):
        a = fleet[case.robot].take(test_id, case, result, suite.n_baseline)
        rows.append(BenchTest(case, test_id, a, {n: dict(ch.indicators)
                                                 for n, ch in result.channels.items()}))
    return rows


class _Robot:
    """One robot's state as the store would hold it: its baselines, the scores of each
    configuration's assessed tests, and its tests so far (for the visits)."""

    def __init__(self, spec, library: SignatureLibrary | None = None) -> None:
        self.spec = spec
        self.limits = robot_limits(spec)
        self.library = library if library is not None else library_for(spec)
        self.sizes = sizes_for(spec, self.library)
        self.sensors = [s.name for s in spec.sensors_in_chain_order()]
        self.healthy: dict[str, list[TestArrays]] = {}
        self.baselines: dict = {}
        self.history: dict[str, list[ScorePoint]] = {}
        self.tests: list[tuple[int, Case, TestArrays]] = []

    def take(self, test_id: int, case: Case, result, n_baseline: int) -> Assessment | None:
        arrays = TestArrays.from_result(result, self.sensors)
        key = case.excited  # one posture and plan per suite: the excited joint is the key
        assessment = None
        if case.role == "baseline":
            self.healthy.setdefault(key, []).append(arrays)
            if len(self.healthy[key]) == n_baseline:
                self.baselines[key] = baseline_of(self.healthy[key])
        else:
            candidates = [PartnerTest(i, c.excited, c.recorded_at, arr, self.baselines[c.excited])
                          for i, c, arr in self.tests
                          if c.excited != key and c.excited in self.baselines]
            assessment = assess_test(
                EngineTest(test_id, self.spec.id, case.excited, case.recorded_at, arrays,
                           result.plan.resolved_bands(float(arrays.f[-1])),
                           tuple(result.warnings)),
                self.baselines[key], spec=self.spec, limits=self.limits,
                history=self.history.get(key, []),
                partners=visit_partners(case.recorded_at, case.excited, candidates),
                library=self.library, sizes=self.sizes)
            self.history.setdefault(key, []).append(ScorePoint(case.recorded_at,
                                                               assessment.score))
        self.tests.append((test_id, case, arrays))
        return assessment


# -- metrics -------------------------------------------------------------------------------


def auroc(negative: Sequence[float], positive: Sequence[float]) -> float:
    """Area under the ROC curve: P(positive score > negative score), ties count half."""
    neg = np.asarray(negative, dtype=float)
    pos = np.asarray(positive, dtype=float)
    if neg.size == 0 or pos.size == 0:
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).mean()
    ties = (pos[:, None] == neg[None, :]).mean()
    return float(greater + 0.5 * ties)


def _clopper_pearson95(k: int, n: int, alternative: str) -> tuple[float, float]:
    """scipy's exact (Clopper–Pearson) 95 % interval of a rate seen k times in n."""
    from scipy.stats import binomtest

    ci = binomtest(k, n, alternative=alternative).proportion_ci(confidence_level=0.95,
                                                                method="exact")
    return float(ci.low), float(ci.high)


def _upper95(k: int, n: int) -> float:
    """One-sided 95 % Clopper–Pearson upper bound of a rate seen k times in n."""
    return _clopper_pearson95(k, n, "less")[1]


def _interval95(k: int, n: int) -> tuple[float, float]:
    """Two-sided 95 % Clopper–Pearson interval of a rate seen k times in n: how far a
    measured coverage may be from the true one by the sampling of n visits alone."""
    return _clopper_pearson95(k, n, "two-sided")


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman rank correlation (average ranks for ties)."""
    from scipy.stats import spearmanr

    if len(x) < 3 or len(set(x)) < 2 or len(set(y)) < 2:
        return float("nan")  # undefined: fewer than three points or one side constant
    return float(spearmanr(x, y).statistic)


#: The thesis's method, for comparison: rms_ratio below 30 Hz at location A of the
#: shoulder-excited test against a static limit of its baseline mean + 3σ; localised at the
#: elbow if location C's rise (in its baseline σ) exceeds A's (thesis §4.5.3).
THESIS_INDICATOR = "rms_ratio:0-30"
THESIS_LIMIT_SIGMA = 3.0

#: Targets of the benchmark (moderate and high severity).
TARGETS = {"false_alarm_rate": ("<=", 0.02), "detection": (">=", 0.95),
           "localisation": (">=", 0.95), "spearman": (">=", 0.9),
           "classification": (">=", 0.9)}


@dataclass(frozen=True)
class VisitOutcome:
    """What the engine (and the thesis's method) made of one assessed visit of the bench.

    ``candidate_joint`` is what the engine would name: the diagnosis's joint when its
    pattern is recognised, without a library the joint it located; ``common_joint`` is what
    the common factor alone names (method.md §8); ``kind`` is the diagnosis's kind when its
    pattern is recognised, else the kind the engine names (the harmonics rule's, for a
    joint located otherwise; ``has_kind``: a library or that rule gave one);
    ``thesis_score`` and ``thesis_joint`` are the thesis's method on the visit's
    shoulder-excited test.
    """

    robot: int
    session: int
    fault: str
    severity: str
    role: str
    score: float
    located_joint: str | None
    candidate_joint: str | None
    kind: str | None
    has_kind: bool
    common_joint: str | None
    similarity: float | None
    levels: tuple[str, ...]
    thesis_score: float
    thesis_joint: str | None
    #: The engine's size estimate and its 90 % interval, and the truth, in the fault's
    #: unit (N·m of added friction, arcmin of backlash gap); None where none was given.
    size: tuple[float, float, float] | None = None
    true_size: float | None = None


@dataclass(frozen=True)
class ThesisMethod:
    """The thesis's method on a suite: the test exciting ``excited``, rms_ratio below
    30 Hz at ``sensors`` against each robot's baseline mean + 3σ.

    Two-link arm (thesis §4.5.3): detection by sensor A, the elbow named if C rises more
    than A. Any serial robot (its generalisation): detection by the sensor that rises most,
    and the joint that moves that sensor's link named.
    """

    excited: str
    sensors: tuple[str, ...]
    #: The joint named when each sensor rises most (two-link: None, the A/C rule).
    sensor_joint: Mapping[str, str] | None = None

    @classmethod
    def of(cls, suite) -> ThesisMethod:
        if suite.model == TWIN_MODEL or not hasattr(suite, "robot"):
            # The thesis's sensors A and C; none on a sensorless fleet (no thesis figures).
            return cls("shoulder", ("A", "C") if "A" in suite.sensors else ())
        # The thesis's method reads accelerometers: the suite's link sensors (none for a
        # fleet of the controller's signals alone).
        spec = suite.robot_spec(0)
        joints = spec.joint_names
        links = [s for s in spec.sensors_in_chain_order() if not s.joint_side]
        return cls(suite.excitations[0], tuple(s.name for s in links),
                   {s.name: joints[s.link - 1] for s in links})

    def score(self, z: Mapping[str, float]) -> float:
        if not z:
            return float("nan")
        return z.get("A", float("nan")) if self.sensor_joint is None else max(z.values())

    def joint(self, z: Mapping[str, float]) -> str | None:
        if not z:
            return None
        if self.sensor_joint is None:
            return "elbow" if z.get("C", -np.inf) > z.get("A", -np.inf) else "shoulder"
        return self.sensor_joint[max(z, key=z.get)]


def sessions_of(rows: Sequence[BenchTest], suite=None) -> list[VisitOutcome]:
    """One record per assessed visit: its condition, score, diagnosis and the thesis
    method's z-scores (:class:`ThesisMethod`; ``suite`` default the two-link arm's). The
    visit's diagnosis is that of its last assessed test (which saw every test of the
    visit)."""
    thesis_method = ThesisMethod.of(suite) if suite is not None else ThesisMethod(
        "shoulder", ("A", "C"))
    kind_of = suite.fault_kind if suite is not None else Suite().fault_kind
    by: dict[tuple[int, int], list[BenchTest]] = {}
    base: dict[tuple[int, str, str], list[float]] = {}
    for r in rows:
        c = r.case
        if c.role == "baseline":
            if c.excited != thesis_method.excited:
                continue
            for sensor in thesis_method.sensors:
                base.setdefault((c.robot, c.excited, sensor), []).append(
                    r.indicators[sensor][THESIS_INDICATOR])
        else:
            by.setdefault((c.robot, c.session), []).append(r)
    out = []
    for (robot, session), tests in sorted(by.items()):
        a = max(tests, key=lambda t: len(t.assessment.visit.tests)).assessment
        d = a.diagnosis
        thesis = {}
        for t in tests:
            if t.case.excited != thesis_method.excited:
                continue
            for sensor in thesis_method.sensors:
                ref = np.asarray(base[(robot, thesis_method.excited, sensor)], dtype=float)
                sd = float(np.std(ref, ddof=1)) or 1e-12
                thesis[sensor] = (t.indicators[sensor][THESIS_INDICATOR] - ref.mean()) / sd
        recognised = d is not None and d.recognised
        first = tests[0].case
        fs = a.fault_size
        out.append(VisitOutcome(
            robot=robot, session=session, fault=first.fault, severity=first.severity,
            role=first.role, score=float(a.visit.score), located_joint=a.located_joint,
            candidate_joint=(d.joint if recognised else None) if d is not None
            else a.located_joint,
            kind=d.kind if recognised else a.fault_kind,
            has_kind=d is not None or a.kind_method is not None,
            common_joint=locate_common(a.joints, a.common, Limits()).joint,
            similarity=None if d is None else d.similarity,
            levels=tuple(t.assessment.level for t in tests),
            thesis_score=thesis_method.score(thesis),
            thesis_joint=thesis_method.joint(thesis),
            size=None if fs is None else (fs.value, fs.low, fs.high),
            true_size=_true_size(first, kind_of),
        ))
    return out


def _true_size(case: Case, kind_of: Callable[[str], str]) -> float | None:
    """A case's fault in the unit of its size estimate."""
    if case.role != "fault":
        return None
    return size_in_unit(kind_of(case.fault), case.value)


def size_metrics(ss: Sequence[VisitOutcome],
                 kind_of: Callable[[str], str] | None = None) -> dict[str, Any]:
    """Per fault kind, pooled over its faults: how the size estimates follow the truth.

    Spearman of estimate against true size over every visit that got an estimate; the
    median relative error and the 90 % interval's coverage at moderate and high severity,
    with the count it rests on and the coverage's own 95 % sampling interval (24 visits
    resolve a coverage to about ±12 points, so one visit more or less inside moves it 4).
    """
    kind_of = kind_of or Suite().fault_kind
    out: dict[str, Any] = {}
    for kind in ("friction", "backlash"):
        mine = [x for x in ss if x.role == "fault" and kind_of(x.fault) == kind]
        sized = [x for x in mine if x.size is not None]
        strong = [x for x in sized if x.severity in ("moderate", "high")]
        if not mine:
            continue
        rel = [abs(x.size[0] - x.true_size) / x.true_size for x in strong]
        covered = [x.size[1] <= x.true_size <= x.size[2] for x in strong]
        out[kind] = {
            "visits": len(mine), "estimated": len(sized),
            "estimated_moderate_high": len(strong),
            # None, not NaN (invalid JSON), where it is undefined: estimates all equal.
            "spearman": finite_or_none(spearman([x.true_size for x in sized],
                                                [x.size[0] for x in sized])),
            "median_relative_error": float(np.median(rel)) if rel else None,
            "coverage_90": float(np.mean(covered)) if covered else None,
            "covered": int(np.sum(covered)),
            "coverage_90_interval95": list(_interval95(int(np.sum(covered)), len(covered)))
            if covered else None,
        }
    return out


def metrics(rows: Sequence[BenchTest], alert: float = 3.0, suite=None) -> dict[str, Any]:
    """Detection quality per fault type and severity, ours and the thesis's side by side
    (``suite``: the fleet's, default the two-link arm's)."""
    suite = suite if suite is not None else Suite()
    ss = sessions_of(rows, suite)
    healthy = [x for x in ss if x.fault == "healthy"]
    h_ours = np.array([x.score for x in healthy])
    h_thesis = np.array([x.thesis_score for x in healthy])
    has_thesis = bool(np.isfinite(h_thesis).any())  # it needs the shoulder-excited test
    out: dict[str, Any] = {
        "alert": alert, "thesis_limit_sigma": THESIS_LIMIT_SIGMA,
        "healthy": {"sessions": len(healthy),
                    "false_alarm_rate": float(np.mean(h_ours >= alert)) if healthy else None,
                    "false_alarm_rate_upper95": _upper95(int(np.sum(h_ours >= alert)),
                                                         len(healthy)) if healthy else None,
                    "score_median": float(np.median(h_ours)) if healthy else None,
                    "score_max": float(h_ours.max()) if healthy else None,
                    "thesis_false_alarm_rate": float(np.mean(h_thesis >= THESIS_LIMIT_SIGMA))
                    if healthy and has_thesis else None},
        "faults": {},
    }
    first_healthy = {}
    for x in healthy:
        first_healthy.setdefault(x.robot, x)
    for fault in suite.faults:
        entry: dict[str, Any] = {}
        for sev in ("low", "moderate", "high"):
            pos = [x for x in ss if x.fault == fault and x.severity == sev]
            if not pos:
                continue
            sc = np.array([x.score for x in pos])
            th = np.array([x.thesis_score for x in pos])
            detected = sc >= alert
            located = np.array([x.candidate_joint == suite.fault_joint(fault) for x in pos])
            common = np.array([x.common_joint == suite.fault_joint(fault) for x in pos])
            entry[sev] = {
                "sessions": len(pos),
                "auroc": auroc(h_ours, sc), "detection": float(np.mean(detected)),
                "localisation": float(np.mean(located)),
                "localisation_detected": float(np.mean(located[detected])) if detected.any()
                else None,
                "classification": float(np.mean([x.kind == suite.fault_kind(fault)
                                                 for x in pos]))
                if any(x.has_kind for x in pos) else None,  # None: no kind named at all
                # The joint the engine names (signature, common factor, the controller's
                # signals or the chain rule; none below the alert limit): what the
                # maintenance team is told, where "localisation" is the library's alone.
                "localisation_engine": float(np.mean([x.located_joint == suite.fault_joint(fault)
                                                      for x in pos])),
                "localisation_common": float(np.mean(common)),
                "localisation_common_detected": float(np.mean(common[detected]))
                if detected.any() else None,
                "score_median": float(np.median(sc)),
                "thesis": None if not has_thesis else {
                    "auroc": auroc(h_thesis, th),
                    "detection": float(np.mean(th >= THESIS_LIMIT_SIGMA)),
                    "localisation": float(np.mean([x.thesis_joint == suite.fault_joint(fault)
                                                   for x in pos]))},
            }
        per_robot, per_robot_thesis = [], []
        for robot, h in first_healthy.items():
            mine = [h] + [x for x in ss if x.robot == robot and x.fault == fault]
            if len(mine) < 4:
                continue
            rank = [SEVERITY_RANK[x.severity] for x in mine]
            per_robot.append(spearman(rank, [x.score for x in mine]))
            if has_thesis:
                per_robot_thesis.append(spearman(rank, [x.thesis_score for x in mine]))
        faulty = [x for x in ss if x.fault == fault]
        entry["spearman"] = {
            "per_robot_mean": float(np.nanmean(per_robot)) if per_robot else None,
            "pooled": spearman([SEVERITY_RANK[x.severity] for x in faulty],
                               [x.score for x in faulty]),
            "thesis_per_robot_mean": float(np.nanmean(per_robot_thesis))
            if per_robot_thesis else None,
        }
        out["faults"][fault] = entry
    out["changes"] = {}
    for name in suite.changes:
        mine = [x for x in ss if x.fault == name]
        if mine:
            out["changes"][name] = {
                "sessions": len(mine),
                "alerted": float(np.mean([x.score >= alert for x in mine])),
                "named_a_joint_fault": float(np.mean([x.candidate_joint is not None
                                                      for x in mine])),
                "named_a_joint_common": float(np.mean([x.common_joint is not None
                                                       for x in mine])),
                "similarity_max": max((float(x.similarity) for x in mine
                                       if x.similarity is not None), default=None),
                "score_median": float(np.median([x.score for x in mine]))}
    out["quantify"] = size_metrics(ss, suite.fault_kind)
    out["targets"] = _check_targets(out, sizes=getattr(suite, "size_scatter", 0.0) > 0)
    return out


#: Issue 18's targets of the size estimates, per fault kind: Spearman with the truth, the
#: median relative error at moderate and high severity, the 90 % interval's coverage.
SIZE_TARGETS = {"spearman": 0.95, "median_relative_error": 0.25, "coverage_90": (0.85, 0.95)}


def _size_checks(quantify: Mapping[str, Any]) -> dict[str, bool]:
    """The size estimates against :data:`SIZE_TARGETS`, per kind that has estimates."""
    checks = {}
    for kind, q in quantify.items():
        if not q["estimated"]:
            continue  # a library without size relations: nothing to judge
        low, high = SIZE_TARGETS["coverage_90"]
        checks[f"size:{kind}:spearman"] = (q["spearman"] is not None
                                           and q["spearman"] >= SIZE_TARGETS["spearman"])
        checks[f"size:{kind}:median_error"] = (
            q["median_relative_error"] is not None
            and q["median_relative_error"] <= SIZE_TARGETS["median_relative_error"])
        checks[f"size:{kind}:coverage"] = (q["coverage_90"] is not None
                                           and low <= q["coverage_90"] <= high)
    return checks


def _check_targets(m: Mapping[str, Any], *, sizes: bool = False) -> dict[str, Any]:
    """Every target met or not. ``sizes``: also the size estimates' (only with continuous
    true sizes, ``--size-scatter``: with three tied sizes Spearman stays below about 0.9
    and the truths sit at the training sizes)."""
    def ok(name: str, value: float | None) -> bool:
        op, bound = TARGETS[name]
        return value is not None and (value <= bound if op == "<=" else value >= bound)

    checks = {"false_alarm_rate": ok("false_alarm_rate", m["healthy"]["false_alarm_rate"])}
    for fault, entry in m["faults"].items():
        for sev in ("moderate", "high"):
            if sev not in entry:
                continue
            e = entry[sev]
            for name in ("detection", "localisation", "classification"):
                if name == "classification" and e[name] is None:
                    continue  # no library and no harmonics: no kind is named
                checks[f"{fault}:{sev}:{name}"] = ok(name, e[name])
        checks[f"{fault}:spearman"] = ok("spearman", entry["spearman"]["per_robot_mean"])
    if sizes:
        checks.update(_size_checks(m.get("quantify") or {}))
    return {"all_met": all(checks.values()), "checks": checks}


# -- any serial robot model ------------------------------------------------------------------

#: The test posture of each example model's benchmark and library [deg]: the arm upright,
#: where the gears carry little gravity load, so that a backlash in any gear can show
#: (docs/validation.md; at the stretched-out reference posture the UR5's shoulder lift and
#: elbow gears stay on their loaded flank).
BENCH_POSTURES = {"ur5": (0.0, -90.0, 0.0, -90.0, 0.0, 0.0),
                  "panda": (0.0, -5.0, 0.0, -10.0, 0.0, 131.0, 0.0)}


def model_library(suite) -> tuple[SignatureLibrary | None, str | None]:
    """A serial suite's signature library and where it came from: of the model's files beside
    its spec (``jointscope signatures build``, one per sensor set), the first whose sensors
    the suite's robots have in ``LIBRARY_PREFERENCE``; else :func:`library_for`'s; (None,
    None)."""
    from pathlib import Path

    from jointscope.monitor.signatures import LIBRARY_PREFERENCE, library_file_name, read_library

    have = set(suite.robot_spec(0).sensor_names)
    for sensors in LIBRARY_PREFERENCE:
        path = Path(suite.spec).with_name(library_file_name(suite.model, sensors))
        if path.is_file() and set((lib := read_library(path)).sensors) <= have:
            return lib, str(path)
    lib = library_for(suite.robot_spec(0))
    return lib, (None if lib is None else "library_for")


def run_serial(suite, *, workers: int | None = None,
               on_test: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """The detection benchmark of a serial robot model: its fleet simulated once, then
    assessed with the model's library (if it has one) and model-free.

    Returns
    -------
    dict
        ``{"model", "library_file", "with_library": metrics or None, "model_free":
        metrics}`` (each as :func:`metrics`).
    """
    library, source = model_library(suite)
    tests = list(fleet_tests(suite, workers=workers, on_test=on_test))
    # A cache: a full or read-only temporary folder costs nothing else.
    with contextlib.suppress(OSError):
        keep_tests(tests, kept_path(suite))
    out: dict[str, Any] = {"model": suite.model, "library_file": source}
    out["with_library"] = None if library is None else metrics(
        assess_fleet(suite, tests, library=library), suite=suite)
    out["model_free"] = metrics(assess_fleet(suite, tests, model_free=True), suite=suite)
    return out


def kept_path(suite):
    """Where :func:`run_serial` keeps a fleet's analysed tests (FRFs and coherence per
    test): ``<tmp>/jointscope-bench/<model>-<seed>-<robots>.npz`` (``…-controller.npz``,
    ``…-both.npz`` for the other sensor sets, ``…-sizes0.2.npz`` with scattered sizes),
    for studies of the same fleet without simulating it again (:func:`load_kept`)."""
    import tempfile
    from pathlib import Path

    sensors = getattr(suite, "response_set", "accelerometers")
    tail = "" if sensors == "accelerometers" else f"-{sensors}"
    if suite.size_scatter > 0:
        tail += f"-sizes{suite.size_scatter:g}"
    return (Path(tempfile.gettempdir()) / "jointscope-bench"
            / f"{suite.model}-{suite.seed}-{suite.n_robots}{tail}.npz")


def keep_tests(tests, path) -> None:
    """Write (Case, TestResult) pairs' FRFs (complex64) and coherence (float32), by excited
    joint (each joint's plan has its own lines)."""
    import dataclasses as dc
    import json
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cases = [dc.asdict(c) for c, _ in tests]
    names = list(tests[0][1].channels)
    arrays = {}
    joints = sorted({c.excited for c, _ in tests})
    for k, joint in enumerate(joints):
        mine = [r for c, r in tests if c.excited == joint]
        arrays[f"f{k}"] = mine[0].f
        arrays[f"frf{k}"] = np.array([[r.channels[n].frf.values for n in names]
                                      for r in mine], dtype=np.complex64)
        arrays[f"coh{k}"] = np.array([[r.channels[n].frf.coherence for n in names]
                                      for r in mine], dtype=np.float32)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, meta=np.array(json.dumps(
            {"cases": cases, "sensors": names, "joints": joints})), **arrays)
    tmp.replace(path)


def load_kept(path) -> tuple[list[Case], list[str], dict[str, tuple]]:
    """:func:`keep_tests`' file: (cases, sensors, {excited joint: (f, frf, coherence)}),
    each joint's arrays in the order of its cases."""
    import json

    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        by = {j: (z[f"f{k}"], z[f"frf{k}"], z[f"coh{k}"])
              for k, j in enumerate(meta["joints"])}
    return [Case(**c) for c in meta["cases"]], meta["sensors"], by
