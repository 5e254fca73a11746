"""Figures render for linear, friction and backlash tests without warnings."""

import warnings

import pytest

pytest.importorskip("matplotlib", reason="figures need the 'report' extra (matplotlib)")

from jointscope.analysis import analyze
from jointscope.report import figures
from jointscope.sim.scenario import Scenario

CASES = {
    "linear": {},
    "friction": {"faults.shoulder_friction": 2.0},
    "backlash": {"faults.elbow_backlash": 1e-3},
}


@pytest.fixture(scope="module")
def results():
    return {k: analyze(Scenario(seed=3).with_overrides(v).simulate()) for k, v in CASES.items()}


@pytest.mark.parametrize("case", list(CASES))
def test_every_figure_renders_without_warnings(results, case, tmp_path):
    res = results[case]
    ch = res.channels["C"]
    f, G, H = ch.frf.f, ch.frf.values, ch.htf
    bands = res.plan.resolved_bands(res.sample_rate / 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        made = [
            figures.frf_htf(f, G, H, title=f"{case}: C", coherence=ch.frf.coherence),
            figures.ratio_db(f, G, H, bands, title=f"{case}: C"),
            figures.nyquist(G, H, title=f"{case}: C"),
            figures.baseline_overlay(f, G, [results["linear"].channels["C"].frf.values]),
        ]
        for i, fig in enumerate(made):
            path = tmp_path / f"{case}_{i}.png"
            fig.savefig(path, dpi=80)
            assert path.stat().st_size > 10_000  # a drawn figure, not an empty canvas
    for fig in made:
        assert fig.axes and all(ax.get_xlabel() or ax.get_ylabel() for ax in fig.axes)
        assert any(ax.get_legend() is not None for ax in fig.axes)


def test_importing_the_core_does_not_load_matplotlib():
    import subprocess
    import sys

    code = "import sys, jointscope.analysis; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False"
