"""The thesis's §4.7 finding on the thesis rig (examples/thesis_rig.toml): friction across
the elbow raises the HT mismatch clearly at C, just beyond the elbow, while A, at the
shoulder, stays at its baseline (Tables 4.8, 4.9)."""

from pathlib import Path

import numpy as np
import pytest

from jointscope.analysis import analyze
from jointscope.sim.scenario import Scenario

RIG = Path(__file__).resolve().parents[2] / "examples" / "thesis_rig.toml"


@pytest.fixture(scope="module")
def table():
    """Mean over seeds 1-3 of rms_ratio at A and C per added elbow friction [N·m]."""
    rig = Scenario.from_toml(RIG)
    out = {}
    for friction in (0.0, 0.4, 1.0):
        results = [analyze(rig.with_overrides({"seed": s, "faults.elbow_friction": friction})
                           .simulate()) for s in (1, 2, 3)]
        for n in ("A", "C"):
            for k in ("rms_ratio:full", "rms_ratio:0-30"):
                out[(friction, n, k)] = float(np.mean([r.channels[n].indicators[k]
                                                       for r in results]))
    return out


def test_elbow_friction_raises_c_and_leaves_a_at_its_baseline(table):
    for level in (0.4, 1.0):
        # C: full band more than doubles (2.14 → 4.50, 4.61), below 30 Hz +33 % / +44 %.
        assert table[(level, "C", "rms_ratio:full")] > 1.8 * table[(0.0, "C", "rms_ratio:full")]
        assert table[(level, "C", "rms_ratio:0-30")] > 1.2 * table[(0.0, "C", "rms_ratio:0-30")]
        # A: within 15 % of its baseline in both bands (−11 %, −8 %).
        for key in ("rms_ratio:full", "rms_ratio:0-30"):
            assert table[(level, "A", key)] == pytest.approx(table[(0.0, "A", key)], rel=0.15)
