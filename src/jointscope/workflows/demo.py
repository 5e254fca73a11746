"""The end-to-end maintenance demo on the digital twin (``jointscope demo``).

Everything goes through the maintenance service, as a plant's recordings would: each test is
simulated, written as a native recording file, then read, analysed, stored and assessed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any

from jointscope import io
from jointscope.monitor import service
from jointscope.monitor.assess import LEVELS
from jointscope.monitor.results import Assessment
from jointscope.monitor.signatures import UNMODELLED
from jointscope.sim.fleet import FLEET_START
from jointscope.sim.scenario import Scenario
from jointscope.sim.twin import TWIN_MODEL, twin_robot_spec

ROBOT_ID = "twin-1"
EXCITED = ("shoulder", "elbow")
START = FLEET_START
BASELINE_VISITS = 5

#: Weekly growth of each fault in the demo [N·m or rad].
GROWTH = {"shoulder_friction": 0.15, "elbow_friction": 0.065, "elbow_backlash": 1e-4}
#: The same with the controller's signals (``sensorless``): they see friction at about a
#: fifth of the size the accelerometers need, backlash no better (validation.md), so
#: friction grows 5 × slower for the levels still to climb week by week.
SENSORLESS_GROWTH = {k: v if k == "elbow_backlash" else v / 5 for k, v in GROWTH.items()}


@dataclass(frozen=True)
class DemoWeek:
    """One weekly visit of the demo.

    Attributes
    ----------
    week : int
        1 for the first visit after the baseline.
    fault : str
        The fault that grows (a key of :data:`GROWTH`).
    fault_level : float
        The fault's size this week [N·m or rad].
    level : str
        The visit's level: the worse of its tests'.
    to_alarm_days : float or None
        The sooner of its tests' projections.
    assessment : Assessment
        The visit's last assessment (which saw both tests).
    tests : tuple of int
    """

    week: int
    fault: str
    fault_level: float
    level: str
    to_alarm_days: float | None
    assessment: Assessment
    tests: tuple[int, ...]

    def to_dict(self) -> dict[str, Any]:
        a = self.assessment
        return {"week": self.week, "test": a.test, "fault": self.fault,
                "fault_level": self.fault_level, "level": self.level,
                "fault_size": None if a.fault_size is None else a.fault_size.to_dict(),
                "score": a.visit.score, "located_joint": a.located_joint,
                "located_by": a.location_method, "fault_kind": a.fault_kind,
                "confidence": a.confidence, "to_alarm_days": self.to_alarm_days,
                "tests": list(self.tests)}


def run_demo(out_dir: Path, weeks: int = 12, fault: str = "elbow_friction",
             growth: float | None = None,
             on_week: Callable[[DemoWeek], None] | None = None,
             model_free: bool = False,
             on_baseline: Callable[[int, int], None] | None = None,
             sensorless: bool = False) -> list[DemoWeek]:
    """Five healthy baseline visits, then a visit a week while ``fault`` grows by ``growth``
    per week. A visit is two tests an hour apart, shoulder-excited then elbow-excited; both
    are ingested and assessed, and the second assessment combines the visit. Returns one
    row per week. ``model_free`` registers the twin under a robot model without fault
    signatures, so the joint comes from the common factor (method.md §8) and the kind from
    the harmonics of the joint's own test (§11). ``on_baseline(done, total)`` reports the
    baseline tests as they are stored.
    ``sensorless``: no accelerometers — the robot spec's sensors and the recordings'
    responses are the controller's own signals (each joint's encoder, velocity and motor
    effort; method.md §10), read with the twin's library of those signals (joint, kind
    and size)."""
    if growth is None:
        growth = (SENSORLESS_GROWTH if sensorless else GROWTH)[fault]
    out_dir.mkdir(parents=True, exist_ok=True)
    db = out_dir / "jointscope.db"
    for suffix in ("", "-wal", "-shm"):
        Path(f"{db}{suffix}").unlink(missing_ok=True)  # a fresh run each time
    store = service.open_store(f"sqlite:///{db}")
    store.upgrade()
    sensors = "controller" if sensorless else "accelerometers"
    service.add_robot(store, twin_robot_spec(ROBOT_ID, UNMODELLED if model_free
                                             else TWIN_MODEL, sensors=sensors))
    base = Scenario(name="demo", seed=1000).with_overrides(
        {"nuisance.parameter_scatter": 0.01, "nuisance.amplitude_jitter": 0.01,
         "test.sensors": sensors})
    tmp = out_dir / "recordings"
    tmp.mkdir(exist_ok=True)

    def ingest(scenario: Scenario, index: int, excited: str) -> service.IngestOutcome:
        # Visit `index` is `index` weeks after the first; the elbow test an hour later.
        when = START + timedelta(days=7 * index, hours=1 if excited == "elbow" else 0)
        rec = scenario.with_overrides({
            "test.excited": excited, "seed": 1000 + 2 * index + (excited == "elbow"),
            "recorded_at": when.isoformat()}).simulate()
        path = tmp / f"test_{index:03d}_{excited}.h5"
        io.write(rec, path)
        return service.ingest_file(store, path, robot_id=ROBOT_ID,
                                   new_config=index < BASELINE_VISITS)

    try:
        total = BASELINE_VISITS * len(EXCITED)
        for e, excited in enumerate(EXCITED):
            ids = []
            for i in range(BASELINE_VISITS):
                ids.append(ingest(base, i, excited).test)
                if on_baseline:
                    on_baseline(e * BASELINE_VISITS + i + 1, total)
            service.set_baseline(store, ROBOT_ID, ids)
        rows = []
        for week in range(1, weeks + 1):
            level_now = growth * week
            scenario = base.with_overrides({f"faults.{fault}": level_now})
            visit = [ingest(scenario, BASELINE_VISITS - 1 + week, excited).assessment
                     for excited in EXCITED]
            alarms = [a.to_alarm_days for a in visit if a.to_alarm_days is not None]
            row = DemoWeek(week=week, fault=fault, fault_level=level_now,
                           level=max((a.level for a in visit), key=LEVELS.index),
                           to_alarm_days=min(alarms) if alarms else None,
                           assessment=visit[-1], tests=tuple(a.test for a in visit))
            rows.append(row)
            if on_week:
                on_week(row)
        return rows
    finally:
        store.close()
