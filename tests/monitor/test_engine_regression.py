"""The engine reproduces the pre-engine assessments.

``tests/data/engine_regression.json`` holds what ``Store.assess`` decided (commit in its
``commit`` key) for the reduced detection suite and the demo, with and without the twin's
signature library. The engine — called in memory by the benchmark, through the service and
the database by the demo — must give the same levels, joints, kinds and visits, and the
same scores to 1e-9 — to 1e-6 through the database, which keeps spectra in single precision
(``monitor.store.SPECTRUM_DTYPES``; measured: 1.7e-7 relative at most over the demo's weeks).

Only on a machine that computes the twin bit for bit as the recording machine did (the
fixture's ``platform_probe``, :func:`tests.helpers.platform_probe`): elsewhere the twin's
stick-slip turns last-bit differences into other, equally valid tests (measured 2026-12-22
on another CPU: healthy scores 0.7 % apart in the median, 7.7 % at most; 5 of 78 decisions
other, each at a score within 2 % of a level limit or a similarity near 0.7), and the
tests skip with that reason; ``record_engine_regression.py`` re-records there.
"""

import dataclasses
import json
from pathlib import Path

import pytest

from jointscope.workflows.demo import run_demo
from jointscope.workflows.detection import Suite, run

FIXTURE = json.loads((Path(__file__).resolve().parents[1] / "data"
                      / "engine_regression.json").read_text())
TOL = 1e-9
STORED_TOL = 1e-6


@pytest.fixture(scope="module", autouse=True)
def _same_platform():
    from tests.helpers import platform_probe

    if FIXTURE.get("platform_probe") != platform_probe():
        pytest.skip("this machine computes the twin's tests other than the machine that "
                    "recorded tests/data/engine_regression.json (platform_probe differs); "
                    "re-record it here with tests/data/record_engine_regression.py")


def _close(a, b, tol=TOL):
    if a is None or b is None:
        return a is None and b is None
    return a == pytest.approx(b, rel=tol, abs=tol)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["reduced", "reduced_model_free"])
def test_benchmark_engine_reproduces_the_store_assessments(name):
    suite = Suite.reduced()
    if name.endswith("model_free"):
        suite = dataclasses.replace(suite, model_free=True)
    rows = run(suite)
    expected = FIXTURE[name]
    assert len(rows) == len(expected)
    for row, old in zip(rows, expected, strict=True):
        assert (row.case.robot_id, row.case.excited, row.case.role, row.test) == (
            old["robot_id"], old["excited"], old["role"], old["test"])
        a, e = row.assessment, old["assessment"]
        if e is None:
            assert a is None
            continue
        where = f"{name} test {row.test}"
        assert (a.level, a.located_joint, a.fault_kind, a.worst_sensor, a.location_method,
                a.unrecognised_change, list(a.to_excite)) == (
            e["level"], e["located_joint"], e["fault_kind"], e["worst_sensor"],
            e["located_by"], e["unrecognised_change"], e["to_excite"]), where
        assert list(a.visit.tests) == e["visit_tests"], where
        assert _close(a.score, e["score"]) and _close(a.visit.score, e["visit_score"]), where
        assert _close(a.confidence, e["confidence"]), where
        assert _close(a.to_alarm_days, e["to_alarm_days"]), where
        for key in ("frf_score", "htf_score", "indicator_score"):
            assert all(_close(x, y) for x, y in zip(getattr(a, key), e[key], strict=True)), \
                (where, key)
        assert all(_close(a.jumps[j], v) for j, v in e["jumps"].items()), where
        for joint, ev in e["common_change"].items():
            assert _close(a.common[joint].ratio, ev["ratio"]), where
            assert _close(a.common[joint].score, ev["score"]), where
        d, ed = a.diagnosis, e["diagnosis"]
        assert (d is None) == (ed is None), where
        if d is not None:
            assert (d.fault, d.joint, d.kind, d.recognised) == (
                ed["fault"], ed["joint"], ed["kind"], ed["recognised"]), where
            assert _close(d.similarity, ed["similarity"]), where
            assert _close(d.confidence, ed["confidence"]), where
        if e["trend"] is None:
            assert a.trend is None, where
        else:
            assert _close(a.trend.slope, e["trend"]["slope_per_day"]), where


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demo", "demo_model_free"])
def test_demo_through_the_service_reproduces_the_store_assessments(name, tmp_path):
    rows = run_demo(tmp_path, model_free=name.endswith("model_free"))
    expected = FIXTURE[name]
    assert len(rows) == len(expected)
    for row, e in zip((r.to_dict() for r in rows), expected, strict=True):
        for key in ("week", "level", "located_joint", "located_by", "fault_kind", "tests"):
            assert row[key] == e[key], (name, row["week"], key)
        for key in ("fault_level", "score", "confidence", "to_alarm_days"):
            assert _close(row[key], e[key], STORED_TOL), (name, row["week"], key)
