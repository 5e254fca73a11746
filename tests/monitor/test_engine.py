"""The engine on constructed arrays: which joint it names, and when it names none."""

from datetime import UTC, datetime, timedelta

import numpy as np
import pytest

from jointscope.monitor.assess import Limits
from jointscope.monitor.engine import EngineTest, PartnerTest, assess_test, visit_partners
from jointscope.monitor.signatures import DEFAULT_EDGES, build_library
from jointscope.monitor.stack import TestArrays, baseline_of
from jointscope.robot import RobotSpec

SPEC = RobotSpec.from_dict({
    "id": "r", "model": "m", "joints": [{"name": "shoulder"}, {"name": "elbow"}],
    "sensors": {"A": {"link": 1, "position": 0.1}, "B": {"link": 1, "position": 0.6},
                "C": {"link": 2, "position": 0.1}, "D": {"link": 2, "position": 0.6}}})
F = np.arange(0, 62.5, 0.25)
T0 = datetime(2026, 3, 2, 8, tzinfo=UTC)


def arrays(rng, log_change=0.0, htf_change=(0.0, 0.0, 0.0, 0.0)):
    """A test: FRF magnitude 1·e^(noise + log_change), H = G·e^(htf_change) per sensor."""
    noise = 0.02 * rng.standard_normal((4, F.size))
    frf = np.exp(noise + log_change).astype(complex)
    htf = frf * np.exp(np.asarray(htf_change)[:, None])
    return TestArrays(("A", "B", "C", "D"), ("x",), F, frf, htf, np.ones((4, F.size)),
                      np.zeros((4, 1)))


@pytest.fixture
def base():
    rng = np.random.default_rng(1)
    return baseline_of([arrays(rng) for _ in range(5)])


def engine_test(a, excited="shoulder", when=T0, id=10):
    return EngineTest(id, "r", excited, when, a, {"full": (0.0, 62.25)})


def test_a_quiet_visit_names_no_joint_even_when_the_chain_rule_would(base):
    """Field defect: an O-level test named a located joint (and a kind)."""
    rng = np.random.default_rng(2)
    # The FRFs are unchanged (score ≈ 1: level O), but H/G changed beyond the chain's
    # min_jump across the elbow: the chain rule alone would name the elbow.
    a = assess_test(engine_test(arrays(rng, htf_change=(0, 0, 0.5, 0.5))), base, spec=SPEC,
                    limits=Limits())
    assert a.level == "O" and a.jumps["elbow"] > Limits().min_jump
    assert a.located_joint is None and a.fault_kind is None and a.confidence == 0.0


def test_an_unrecognised_change_is_placed_by_the_common_factor(base):
    """Field defect: every elbow fault of another two-link simulator alerted as
    "unrecognised" with no joint, though its common-factor evidence named the elbow."""
    n = (len(DEFAULT_EDGES) - 1) * 4
    # A library whose only patterns alternate in sign from band to band: a change shared by
    # every line and sensor looks like none of them.
    alternating = np.tile([1.0, -1.0], n)[:n]
    lib = build_library("m", ["A", "B", "C", "D"], ["shoulder", "elbow"],
                        [("elbow_friction", "elbow", "friction",
                          {"shoulder": alternating, "elbow": -alternating})])
    rng = np.random.default_rng(3)
    test = engine_test(arrays(rng, log_change=0.3))  # every sensor ×1.35: a common factor
    a = assess_test(test, base, spec=SPEC, limits=Limits(), library=lib)
    assert a.level in "SHE" and not a.diagnosis.recognised
    assert a.located_joint == "shoulder" and a.location_method == "common factor"
    assert a.fault_kind is None and not a.unrecognised_change
    assert 0 < a.confidence <= 1
    # A change that is unlike at each sensor: neither method places it; the question
    # about payload, tooling or structure stays.
    unlike = np.zeros((4, F.size))
    unlike[0], unlike[2] = 0.4, -0.4
    b = assess_test(engine_test(arrays(rng, log_change=unlike)), base, spec=SPEC,
                    limits=Limits(), library=lib)
    assert b.level in "SHE" and b.located_joint is None and b.unrecognised_change


def test_a_visit_pairs_each_test_with_the_nearest_of_each_other_configuration(base):
    """Field defect: a test was paired with the lowest-id test in the window."""
    rng = np.random.default_rng(4)
    far = PartnerTest(1, "elbow", T0 - timedelta(hours=11), arrays(rng), base)
    near = PartnerTest(2, "elbow", T0 + timedelta(minutes=30), arrays(rng), base)
    outside = PartnerTest(3, "wrist", T0 + timedelta(hours=13), arrays(rng), base)
    own = PartnerTest(4, "shoulder", T0, arrays(rng), base)
    chosen = visit_partners(T0, "shoulder", [far, near, outside, own])
    assert [p.id for p in chosen] == [2]
    a = assess_test(engine_test(arrays(rng)), base, spec=SPEC, limits=Limits(),
                    partners=chosen)
    assert a.visit.tests == (10, 2) and a.visit.excited == ("shoulder", "elbow")


HF = np.arange(1.0, 40.0, 2.0)  # harmonic bands' centres [Hz]


def with_harmonics(a, rng, third=(0.0, 0.0, 0.0, 0.0, 0.0)):
    """``a`` with flat first harmonics (G = 1 everywhere), small 2nd and 3rd ones, and
    ``third`` added to each sensor's third harmonic (NaN where 3f is beyond the bands)."""
    n = len(a.sensors)
    z = np.ones((n, HF.size, 3), dtype=complex)
    z[..., 1:] = 1e-3 * (rng.standard_normal((n, HF.size, 2))
                         + 1j * rng.standard_normal((n, HF.size, 2)))
    z[..., 2] += np.asarray(third[:n])[:, None]
    z[:, HF[-1] < 3 * HF, 2] = np.nan
    z[:, HF[-1] < 2 * HF, 1] = np.nan
    return TestArrays(a.sensors, a.indicator_names, a.f, a.frf, a.htf, a.coherence,
                      a.indicators, HF, z)


def test_without_a_library_the_kind_comes_from_the_link_sensors_harmonics():
    """A joint located by the common factor gets its kind from its own test's harmonics —
    read at the link sensors only (method.md §11): the controller's effort E carries the
    friction torque itself, and here says the opposite."""
    spec = RobotSpec.from_dict({
        "id": "r", "model": "m", "joints": [{"name": "shoulder"}, {"name": "elbow"}],
        "sensors": {"A": {"link": 1, "position": 0.1}, "B": {"link": 1, "position": 0.6},
                    "C": {"link": 2, "position": 0.1}, "D": {"link": 2, "position": 0.6},
                    "E": {"joint": "shoulder", "kind": "effort"}}})
    rng = np.random.default_rng(9)

    def five(log_change=0.0):
        a = arrays(rng, log_change)
        return TestArrays(("A", "B", "C", "D", "E"), a.indicator_names, F,
                          np.vstack([a.frf, a.frf[:1]]), np.vstack([a.htf, a.htf[:1]]),
                          np.ones((5, F.size)), np.zeros((5, 1)))

    base = baseline_of([with_harmonics(five(), rng) for _ in range(5)])
    assert base.harmonic_mean.shape == (5, HF.size, 3)
    # A friction torque's third harmonic: along +G(3f) at every link sensor.
    test = engine_test(with_harmonics(five(0.3), rng, third=(0.05, 0.05, 0.05, 0.05, -1.0)))
    a = assess_test(test, base, spec=spec, limits=Limits())
    assert a.location_method == "common factor" and a.located_joint == "shoulder"
    assert a.fault_kind == "friction" and a.kind_method == "harmonics"
    assert a.visit.harmonic_kind.phase == pytest.approx(1.0, abs=0.01)
    assert a.to_dict()["kind_by"] == "harmonics"
    # Turned into the other half-plane: a gap.
    test = engine_test(with_harmonics(five(0.3), rng, third=(-0.05, -0.05, -0.05, -0.05, 1.0)))
    assert assess_test(test, base, spec=spec, limits=Limits()).fault_kind == "backlash"
    # Without harmonics (a test stored before them) the joint is named, the kind not.
    a = assess_test(engine_test(five(0.3)), base, spec=spec, limits=Limits())
    assert a.located_joint == "shoulder" and a.fault_kind is None and a.kind_method is None
