"""The end-to-end maintenance demo on the digital twin (``jointscope demo``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from jointscope import io
from jointscope.analysis import analyze
from jointscope.monitor.store import Store
from jointscope.robot import RobotSpec
from jointscope.sim.scenario import Scenario

ROBOT = {
    "id": "twin-1", "model": "twin-2link",
    "joints": [{"name": "shoulder"}, {"name": "elbow"}],
    "sensors": {"A": {"link": 1, "position": 0.1}, "B": {"link": 1, "position": 0.65},
                "C": {"link": 2, "position": 0.05}, "D": {"link": 2, "position": 0.6}},
}


#: Weekly growth of each fault in the demo [N·m or rad].
GROWTH = {"shoulder_friction": 0.15, "elbow_friction": 0.1, "elbow_backlash": 1e-4}


def run_demo(out_dir: Path, weeks: int = 12, fault: str = "shoulder_friction",
             growth: float | None = None,
             on_week: Callable[[dict], None] | None = None) -> list[dict]:
    """Five healthy baseline tests, then weekly tests while ``fault`` grows by ``growth``
    per week; every test is ingested and assessed. Returns the weekly assessments."""
    growth = GROWTH[fault] if growth is None else growth
    out_dir.mkdir(parents=True, exist_ok=True)
    db = out_dir / "jointscope.db"
    for suffix in ("", "-wal", "-shm"):
        Path(f"{db}{suffix}").unlink(missing_ok=True)  # a fresh run each time
    store = Store(f"sqlite:///{db}")
    store.upgrade()
    if "twin-1" not in store.robot_ids():
        store.add_robot(RobotSpec.from_dict(ROBOT))
    base = Scenario(name="demo", seed=1000, recorded_at="2026-01-05T08:00:00+00:00").with_overrides(
        {"nuisance.parameter_scatter": 0.02, "nuisance.amplitude_jitter": 0.01})
    tmp = out_dir / "recordings"
    tmp.mkdir(exist_ok=True)

    def ingest(scenario: Scenario, index: int) -> int:
        rec = scenario.simulate(repeat_index=index)
        path = tmp / f"test_{index:03d}.h5"
        io.write(rec, path)
        return store.ingest("twin-1", analyze(rec), path.read_bytes(), new_config=index < 5)

    try:
        return _weeks(store, base, ingest, weeks, fault, growth, on_week)
    finally:
        store.close()


def _weeks(store, base, ingest, weeks, fault, growth, on_week) -> list[dict]:
    baseline_ids = [ingest(base, i) for i in range(5)]
    store.set_baseline("twin-1", baseline_ids)
    rows = []
    for week in range(1, weeks + 1):
        level_now = growth * week
        scenario = base.with_overrides({f"faults.{fault}": level_now})
        test_id = ingest(scenario, 4 + week)
        a = store.assess(test_id)
        a = {**a.to_dict(), "week": week, "fault_level": level_now}
        rows.append(a)
        if on_week:
            on_week(a)
    return rows
