"""Robot specs with joint-side sensors (the controller's encoders, velocities, efforts)."""

import pytest

from jointscope.errors import ConfigError
from jointscope.robot import RobotSpec

BASE = {"id": "r1", "joints": [{"name": "J1"}, {"name": "J2"}, {"name": "J3"}]}


def spec(sensors):
    return RobotSpec.from_dict({**BASE, "sensors": sensors})


def test_joint_side_sensors_sit_at_their_joint_in_chain_order():
    s = spec({"A": {"link": 2, "position": 0.3},
              "enc3": {"joint": "J3", "kind": "encoder", "resolution": 2.4e-5, "unit": "rad"},
              "cur2": {"joint": "J2", "kind": "effort", "unit": "A"},
              "vel1": {"joint": "J1", "kind": "velocity"}})
    assert [x.name for x in s.sensors_in_chain_order()] == ["vel1", "cur2", "A", "enc3"]
    enc = s.sensor("enc3")
    assert (enc.link, enc.position, enc.joint_side, enc.resolution) == (3, 0.0, True, 2.4e-5)
    assert not s.sensor("A").joint_side
    assert [x.name for x in s.joint_sensors] == ["vel1", "cur2", "enc3"]


def test_round_trip_and_old_specs_unchanged():
    old = {"A": {"link": 1, "position": 0.1}, "B": {"link": 3, "position": 0.6}}
    assert spec(old).to_dict()["sensors"] == old
    new = {**old, "e": {"joint": "J2", "kind": "encoder", "unit": "rad"}}
    s = spec(new)
    assert s.to_dict()["sensors"] == new
    assert RobotSpec.from_dict(s.to_dict()) == s


@pytest.mark.parametrize(("sensor", "match"), [
    ({"joint": "J9", "kind": "encoder"}, r"sensors\.x\.joint.*no joint 'J9'.*J1, J2, J3"),
    ({"joint": "J1", "kind": "strain"}, r"sensors\.x\.kind.*encoder, velocity, effort"),
    ({"joint": "J1"}, r"sensors\.x\.kind.*encoder, velocity, effort, got ''"),
    ({"kind": "effort"}, r"sensors\.x\.kind.*give its joint"),
    ({}, r"sensors\.x.*needs link = K.*or joint"),
    ({"link": 1, "unit": "V"}, r"resolution and unit are for sensors at a joint"),
    ({"joint": "J2", "kind": "encoder", "link": 1}, r"sits at link 2, position 0"),
    ({"joint": "J2", "kind": "encoder", "resolution": 0}, r"resolution.*positive"),
    ({"joint": "J2", "kind": "encoder", "resolution": "fine"}, r"resolution.*number"),
    ({"joint": 3, "kind": "encoder"}, r"sensors\.x\.joint"),
])
def test_bad_joint_side_sensors_name_the_key(sensor, match):
    with pytest.raises(ConfigError, match=match):
        spec({"x": sensor})


def test_the_analysis_follows_the_quantity_of_each_controller_signal():
    """Encoders as receptance, velocities as mobility, efforts as inertance, in one test."""
    from jointscope.analysis import analyze
    from jointscope.sim.scenario import Scenario

    rec = Scenario().with_overrides({"test.sensors": "both"}).simulate()
    result = analyze(rec)
    forms = {n: c.frf.form for n, c in result.channels.items()}
    assert forms["A"] == "inertance"
    assert forms["enc_elbow"] == "receptance" and forms["vel_elbow"] == "mobility"
    assert forms["eff_shoulder"] == forms["eff_elbow"] == "inertance"
    # The excited joint's own signals are coherent responses to its command.
    for name in ("enc_shoulder", "vel_shoulder", "eff_shoulder", "eff_elbow"):
        assert result.channels[name].mean_coherence > 0.9, name
