"""Serial-robot scenarios (sim/serial_scenario.py) and `jointscope simulate` of them
(examples/ur5.toml, examples/panda.toml)."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from jointscope.errors import ConfigError
from jointscope.sim.serial_scenario import SerialScenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_the_examples_load_and_simulate_a_recording(name):
    sc = load_scenario(EXAMPLES / f"{name}.toml")
    assert isinstance(sc, SerialScenario)
    rec = sc.simulate()
    meta = rec.metadata
    assert meta["excited_joint"] == sc.test.excited and meta["robot_id"] == sc.robot.spec.id
    assert meta["posture_vector_deg"] == pytest.approx(list(sc.test.posture_deg))
    assert meta["recorded_at"].startswith("2026-01-05T08:00")
    assert rec.n_samples == sc.plan.n_samples
    peak = max(np.abs(rec.samples(s.name)).max() for s in sc.robot.spec.sensors)
    assert 0.05 < peak < 2.5  # the designed amplitude: well above noise, no clipping
    # The two-link scenarios still load as such.
    from jointscope.sim.scenario import Scenario

    assert isinstance(load_scenario(EXAMPLES / "healthy.toml"), Scenario)


def test_faults_change_the_test_and_repeats_move_in_time():
    sc = load_scenario(EXAMPLES / "ur5.toml")
    healthy = sc.simulate()
    worn = sc.with_overrides({"faults.friction.elbow_joint": 3.75}).simulate()
    assert np.abs(worn.samples("D") - healthy.samples("D")).max() > 0.02 * np.abs(
        healthy.samples("D")).max()
    later = sc.simulate(repeat_index=2)
    assert later.metadata["recorded_at"].startswith("2026-01-19")
    assert later.metadata["seed"] == sc.seed + 2


@pytest.mark.parametrize("override, message", [
    ({"test.excited": "knee"}, "no joint 'knee'"),
    ({"faults.backlash.ankle": 1e-4}, "faults.backlash.ankle"),
    ({"faults.friction.elbow_joint": -1.0}, "must be >= 0"),
    ({"test.posture_deg": [0.0, 0.0]}, "needs 6 angles"),
    ({"nuisance.sensor_noise": -1.0}, "nuisance.sensor_noise"),
])
def test_bad_keys_are_config_errors_naming_the_key(override, message):
    sc = load_scenario(EXAMPLES / "ur5.toml")
    with pytest.raises(ConfigError, match=message):
        sc.with_overrides(override)


def test_simulate_cli_writes_a_serial_recording(tmp_path):
    from typer.testing import CliRunner

    from jointscope import io
    from jointscope.cli import app

    out = tmp_path / "w.h5"
    res = CliRunner().invoke(app, ["simulate", str(EXAMPLES / "ur5.toml"), "-o", str(out),
                                   "--set", "test.excited=wrist_1_joint", "--repeat", "2"],
                             env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    recs = [io.read(tmp_path / f"w_{i:03d}.h5") for i in range(2)]
    assert [r.metadata["excited_joint"] for r in recs] == ["wrist_1_joint"] * 2
    res = CliRunner().invoke(app, ["simulate", str(EXAMPLES / "ur5.toml"), "-o", str(out),
                                   "--set", "test.excited=knee"], env={"COLUMNS": "200"})
    assert res.exit_code == 2 and "no joint 'knee'" in res.output
