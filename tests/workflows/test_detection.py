"""The detection benchmark's reduced suite runs end to end and meets its targets (CI)."""

import json

import pytest

from jointscope.sim.fleet import Suite, cases, fault_value
from jointscope.workflows.detection import auroc, metrics, run, spearman


def test_auroc_and_spearman_against_hand_results():
    assert auroc([1, 2, 3], [4, 5]) == 1.0
    assert auroc([1, 2, 3], [0, 0.5]) == 0.0
    assert auroc([1, 2], [2, 3]) == pytest.approx((1 + 0.5 + 1 + 1) / 4)
    from jointscope.workflows.detection import _upper95

    assert _upper95(0, 180) == pytest.approx(1 - 0.05 ** (1 / 180))  # 1.65 %
    assert _upper95(0, 180) < 0.02 < _upper95(0, 60)
    assert spearman([0, 1, 2, 3], [1.0, 2.0, 5.0, 9.0]) == pytest.approx(1.0)
    assert spearman([0, 1, 2, 3], [9.0, 5.0, 2.0, 1.0]) == pytest.approx(-1.0)


def test_severities_are_physical_and_the_suite_is_complete():
    assert fault_value("shoulder_friction", 0.05) == pytest.approx(1.0)  # 5 % of 20 N·m
    assert fault_value("elbow_friction", 0.05) == pytest.approx(0.2)  # 5 % of 4 N·m
    assert fault_value("elbow_backlash", 1.0) == pytest.approx(4.363e-4, rel=1e-3)  # 3 arcmin
    s = Suite.reduced()
    all_cases = cases(s)
    assert len(all_cases) == s.n_tests == 3 * 2 * (5 + 2 + 9 + 2)
    assert len({c.seed for c in all_cases}) == len(all_cases)  # every test its own noise


def test_scattered_sizes_are_continuous_around_the_severity_and_one_per_visit():
    import dataclasses

    import numpy as np

    s = dataclasses.replace(Suite(n_holdout=0), size_scatter=0.2)
    plain = {(c.robot, c.session, c.excited): c.value for c in cases(Suite(n_holdout=0))}
    ratios = {}
    for c in cases(s):
        if c.role != "fault":
            assert c.value == plain[(c.robot, c.session, c.excited)]  # healthy, changes: as is
            continue
        ratios.setdefault((c.robot, c.session), set()).add(c.value / plain[
            (c.robot, c.session, c.excited)])
    assert all(len(r) == 1 for r in ratios.values())  # the visit's tests share its size
    log = np.log([r.pop() for r in ratios.values()])  # 12 robots x 9 visits
    assert len(log) == 108 and len(set(log.round(12))) == 108
    # σ of 108 draws of N(0, 0.2): within 0.2 ± 3 x 0.2/√216 (±0.041), mean within ±0.058.
    assert abs(log.std(ddof=1) - 0.2) < 0.041 and abs(log.mean()) < 0.058


@pytest.fixture(scope="module")
def reduced_rows():
    return run(Suite.reduced())


@pytest.mark.slow
def test_reduced_suite_meets_the_targets(reduced_rows):
    m = metrics(reduced_rows)
    json.dumps(m)  # JSON-ready
    assert m["healthy"]["sessions"] == 6 and m["healthy"]["false_alarm_rate"] == 0.0
    assert m["targets"]["all_met"], [k for k, v in m["targets"]["checks"].items() if not v]
    for fault, entry in m["faults"].items():
        for sev in ("moderate", "high"):
            assert entry[sev]["auroc"] == 1.0, (fault, sev)
    # A heavier payload or a softer link alerts (the dynamics changed) but is not named a
    # joint fault: its pattern matches no signature.
    for name, c in m["changes"].items():
        assert c["alerted"] == 1.0 and c["named_a_joint_fault"] == 0.0, name
    # The size in physical units (issue 18): within 25 % in the median at moderate and
    # high severity, every such visit estimated.
    for kind, q in m["quantify"].items():
        assert q["estimated_moderate_high"] == q["visits"] * 2 // 3, kind
        assert q["median_relative_error"] <= 0.25, (kind, q)
        assert q["spearman"] >= 0.85, (kind, q)
    # The thesis's single-sensor rms_ratio separates much worse (validation.md).
    thesis = [e[s]["thesis"]["auroc"] for e in m["faults"].values() for s in ("moderate", "high")]
    assert sum(thesis) / len(thesis) < 0.8


@pytest.mark.slow
def test_reduced_suite_without_signatures_locates_by_the_common_factor():
    """The same fleet registered under a model without signatures: the joint of every
    moderate and high fault from the common factor (and the chain rule), its kind from the
    harmonics of the joint's own test, and the non-fault changes named no joint."""
    import dataclasses

    rows = run(dataclasses.replace(Suite.reduced(), model_free=True))
    m = metrics(rows)
    json.dumps(m)
    assert m["targets"]["all_met"], [k for k, v in m["targets"]["checks"].items() if not v]
    for fault, entry in m["faults"].items():
        for sev in ("moderate", "high"):
            e = entry[sev]
            assert e["localisation"] == 1.0 and e["classification"] == 1.0, (fault, sev)
    assert any(k.endswith(":classification") for k in m["targets"]["checks"])
    for name, c in m["changes"].items():
        # The common factor names no joint for a non-fault change. The chain rule it falls
        # back on can, where one of the visit's tests changed unlike but stayed just below
        # the alert limit (not cleared): on one machine robot 1's softer link 2 gave its
        # shoulder-excited test 2.98 and the chain named the shoulder, on another it cleared
        # both joints — so at most one visit of the three (the full benchmark: 0 of 12 on
        # both machines, validation.md).
        assert c["alerted"] == 1.0 and c["named_a_joint_common"] == 0.0, name
        assert c["named_a_joint_fault"] <= 1 / 3, name
        assert c["similarity_max"] is None
    assessed = [r.assessment for r in rows if r.assessment is not None]
    assert all(a.diagnosis is None for a in assessed)
    assert {a.location_method for a in assessed} <= {"common factor", "chain"}


@pytest.mark.slow
def test_every_rest_test_was_assessed_with_its_visit(reduced_rows):
    assessed = [r for r in reduced_rows if r.case.role != "baseline"]
    assert all(r.assessment is not None for r in assessed)
    elbow = [r for r in assessed if r.case.excited == "elbow"]
    assert all(len(r.assessment.visit.tests) == 2 for r in elbow)
    assert all(r.assessment.diagnosis is not None for r in elbow)
    # A change the library does not recognise is placed by the common factor (which rules
    # out every joint for the payload and link changes, so those name none).
    assert {r.assessment.location_method for r in elbow} == {"signature", "common factor"}
    for r in elbow:
        a = r.assessment
        if a.location_method == "common factor":
            assert not a.diagnosis.recognised and r.case.role == "change"
            assert a.located_joint is None and a.unrecognised_change


@pytest.mark.slow
def test_the_benchmark_needs_no_database():
    """The benchmark calls the engine directly: running it imports no SQLAlchemy."""
    import subprocess
    import sys

    code = ("import sys, dataclasses\n"
            "from jointscope.workflows.detection import run, Suite\n"
            "s = dataclasses.replace(Suite.reduced(), n_robots=2, n_holdout=1,\n"
            "                        severities={'elbow_friction': {'high': 0.1}}, changes=())\n"
            "rows = run(s, workers=1)\n"
            "assert all(r.assessment is not None for r in rows if r.case.role != 'baseline')\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in"
            " ('sqlalchemy', 'alembic')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_size_metrics_against_hand_results_and_null_where_undefined():
    import json

    from jointscope.workflows.detection import VisitOutcome, size_metrics

    def visit(sev, truth, estimate):
        return VisitOutcome(0, 0, "elbow_backlash", sev, "fault", 5.0, "elbow", "elbow",
                            "backlash", True, "elbow", 0.9, ("S",), 1.0, None,
                            size=(estimate, 0.9 * estimate, 1.1 * estimate), true_size=truth)

    ss = [visit("low", 0.7, 0.8), visit("moderate", 1.5, 1.4), visit("high", 3.0, 3.6),
          visit("high", 2.8, 3.7)]
    m = size_metrics(ss)["backlash"]
    assert m["spearman"] == pytest.approx(0.8)  # one swap among four (1 - 6·2/60)
    # Moderate and high: errors 1/15, 0.2, 0.9/2.8; only 1.4 ± 10 % holds its truth.
    assert m["median_relative_error"] == pytest.approx(0.2)
    assert m["coverage_90"] == pytest.approx(1 / 3)
    # 1 of 3 covered: the Clopper-Pearson bounds are the rates at which seeing at least
    # (at most) one of three has probability 2.5 % (binomial tails, exact).
    from scipy.stats import binom

    assert m["covered"] == 1
    lo, hi = m["coverage_90_interval95"]
    assert 1 - binom.cdf(0, 3, lo) == pytest.approx(0.025, rel=1e-9)
    assert binom.cdf(1, 3, hi) == pytest.approx(0.025, rel=1e-9)
    assert (m["visits"], m["estimated"], m["estimated_moderate_high"]) == (4, 4, 3)
    tied = size_metrics([visit(s, t, 1.0) for s, t in (("low", 1), ("moderate", 2),
                                                         ("high", 3))])
    assert tied["backlash"]["spearman"] is None
    json.dumps(tied, allow_nan=False)  # valid JSON


def test_size_targets_per_kind_judged_only_with_continuous_sizes():
    from jointscope.workflows.detection import _check_targets

    def q(spearman, error, coverage, estimated=40):
        return {"visits": 48, "estimated": estimated, "estimated_moderate_high": 24,
                "spearman": spearman, "median_relative_error": error,
                "coverage_90": coverage}

    m = {"healthy": {"false_alarm_rate": 0.0}, "faults": {},
         "quantify": {"friction": q(0.96, 0.05, 0.95), "backlash": q(0.94, 0.26, 0.96),
                      "other": q(None, None, None, estimated=0)}}
    checks = _check_targets(m, sizes=True)["checks"]
    # The band's edges count as in it; a kind with no estimate (no relation) is not judged.
    assert checks["size:friction:spearman"] and checks["size:friction:coverage"]
    assert checks["size:friction:median_error"]
    assert not checks["size:backlash:spearman"] and not checks["size:backlash:median_error"]
    assert not checks["size:backlash:coverage"]
    assert not any(k.startswith("size:other") for k in checks)
    # Tied true sizes (no --size-scatter): the sizes are reported but not judged.
    assert not any(k.startswith("size:") for k in _check_targets(m)["checks"])
