"""Maintenance events and condition alerts: pure, typed, no SQL.

A **maintenance event** is what a person did to one test configuration of a robot: set its
baseline (from which tests, and why), acknowledged its alert (with a note), recorded a
repair (with a note). Events are the audit log; the store only ever adds them
(:mod:`jointscope.monitor.journal`).

A **condition alert** is derived from a configuration's assessments, whatever alert
channels a deployment has: it opens with the first assessed test whose level is not O and
lasts while the following tests stay above O. It is closed

- ``cleared`` by the next test assessed O, or
- ``repaired`` by a repair recorded for the configuration.

A repair retires the configuration's baseline of the time (``baseline`` of the event):
tests assessed against it or an older one belong to before the repair; the tests after the
repair wait for a new baseline, made from them (the new healthy reference).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Literal

from jointscope.errors import StoreError
from jointscope.monitor.assess import LEVELS

#: The kinds of maintenance event.
EVENT_KINDS = ("baseline", "acknowledged", "repaired")
#: Longest note kept [characters].
MAX_NOTE = 2000

EventKind = Literal["baseline", "acknowledged", "repaired"]
AlertStatus = Literal["open", "cleared", "repaired"]


@dataclass(frozen=True)
class MaintenanceEvent:
    """One entry of the audit log.

    Attributes
    ----------
    id : int
    robot : str
    config : str
        The test configuration's key.
    kind : {"baseline", "acknowledged", "repaired"}
    at : datetime
        When it was recorded (time zone aware, UTC).
    by : str
        Who: a user's name, or an API token's id and name.
    note : str
        Why (the baseline), what was seen (the acknowledgement), what was done (the repair).
    tests : tuple of int
        ``baseline``: its tests; ``acknowledged``: the alert's first test.
    level : str or None
        ``acknowledged``: the alert's level when it was acknowledged.
    baseline : int or None
        ``baseline``: the baseline set; ``repaired``: the baseline the repair retired (None
        if the configuration had none).
    """

    id: int
    robot: str
    config: str
    kind: EventKind
    at: datetime
    by: str
    note: str
    tests: tuple[int, ...] = ()
    level: str | None = None
    baseline: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "robot": self.robot, "config": self.config,
                "kind": self.kind, "at": self.at.isoformat(), "by": self.by,
                "note": self.note, "tests": list(self.tests), "level": self.level,
                "baseline": self.baseline}


@dataclass(frozen=True)
class AssessedPoint:
    """What the alerts read of one assessed test of a configuration."""

    test: int
    recorded_at: datetime
    level: str
    baseline: int


@dataclass(frozen=True)
class ConditionAlert:
    """A run of a configuration's assessed tests above level O.

    Attributes
    ----------
    robot, config, excited_joint : str
    tests : tuple of int
        Its tests in recording order; the first opened it.
    opened_at : datetime
        When its first test was recorded.
    level : str
        The level of its newest test.
    worst : str
        The worst level of its tests.
    status : {"open", "cleared", "repaired"}
    closed_at : datetime or None
        The clearing test's recording time, or the repair's.
    repair : MaintenanceEvent or None
        The repair that closed it.
    acknowledged : MaintenanceEvent or None
        The newest acknowledgement.
    """

    robot: str
    config: str
    excited_joint: str
    tests: tuple[int, ...]
    opened_at: datetime
    level: str
    worst: str
    status: AlertStatus
    closed_at: datetime | None = None
    repair: MaintenanceEvent | None = None
    acknowledged: MaintenanceEvent | None = None

    @property
    def first_test(self) -> int:
        return self.tests[0]

    @property
    def latest_test(self) -> int:
        return self.tests[-1]

    def age_days(self, now: datetime) -> float:
        """Days from its opening to ``now`` (or to its closing)."""
        end = self.closed_at or now
        return max(0.0, (end - self.opened_at).total_seconds() / 86400)

    def to_dict(self, now: datetime | None = None) -> dict[str, Any]:
        out = {"robot": self.robot, "config": self.config,
               "excited_joint": self.excited_joint, "tests": list(self.tests),
               "first_test": self.first_test, "latest_test": self.latest_test,
               "opened_at": self.opened_at.isoformat(), "level": self.level,
               "worst": self.worst, "status": self.status,
               "closed_at": None if self.closed_at is None else self.closed_at.isoformat(),
               "repair": None if self.repair is None else self.repair.to_dict(),
               "acknowledged": None if self.acknowledged is None
               else self.acknowledged.to_dict()}
        if now is not None:
            out["age_days"] = self.age_days(now)
        return out


def _after(point: AssessedPoint, repair: MaintenanceEvent) -> bool:
    """The point belongs to the period after the repair."""
    if repair.baseline is not None:
        return point.baseline > repair.baseline
    return point.recorded_at > repair.at


def condition_alerts(robot: str, config: str, excited_joint: str,
                     points: Sequence[AssessedPoint],
                     events: Sequence[MaintenanceEvent]) -> list[ConditionAlert]:
    """The condition alerts of one configuration, oldest first.

    Parameters
    ----------
    points : sequence of AssessedPoint
        The configuration's assessed tests in recording order.
    events : sequence of MaintenanceEvent
        The configuration's events (any order; only acknowledgements and repairs count).
    """
    repairs = sorted((e for e in events if e.kind == "repaired"), key=lambda e: e.id)
    acks = sorted((e for e in events if e.kind == "acknowledged"), key=lambda e: e.id)

    def epoch(p: AssessedPoint) -> int:
        return sum(1 for r in repairs if _after(p, r))

    runs: list[list[AssessedPoint]] = []
    follow: list[AssessedPoint | None] = []  # the O test that ended a run, if any
    current: list[AssessedPoint] = []
    for p in points:
        if current and epoch(p) != epoch(current[0]):
            runs.append(current)
            follow.append(None)
            current = []
        if p.level == "O":
            if current:
                runs.append(current)
                follow.append(p)
                current = []
            continue
        current.append(p)
    if current:
        runs.append(current)
        follow.append(None)

    out = []
    for run, ended in zip(runs, follow, strict=True):
        e = epoch(run[0])
        ids = tuple(p.test for p in run)
        ack = next((a for a in reversed(acks) if a.tests and a.tests[0] in ids), None)
        repair = repairs[e] if e < len(repairs) else None
        if ended is not None:
            status, closed, by = "cleared", ended.recorded_at, None
        elif repair is not None:
            status, closed, by = "repaired", repair.at, repair
        else:
            status, closed, by = "open", None, None
        out.append(ConditionAlert(
            robot=robot, config=config, excited_joint=excited_joint, tests=ids,
            opened_at=run[0].recorded_at, level=run[-1].level,
            worst=max((p.level for p in run), key=LEVELS.index), status=status,
            closed_at=closed, repair=by, acknowledged=ack))
    return out


def awaiting_baseline(current_baseline: int | None,
                      events: Sequence[MaintenanceEvent]) -> MaintenanceEvent | None:
    """The repair whose new baseline a configuration still waits for (None if none): its
    newest repair, if no baseline was made after it."""
    repairs = [e for e in events if e.kind == "repaired"]
    if not repairs:
        return None
    last = max(repairs, key=lambda e: e.id)
    if current_baseline is None or (last.baseline is not None
                                    and current_baseline <= last.baseline):
        return last
    return None


def clean_note(note: str | None, *, required: bool = False, what: str = "note") -> str:
    """A note as stored: stripped, at most :data:`MAX_NOTE` characters; StoreError if
    ``required`` and empty, or too long (nothing is written then)."""
    text = (note or "").strip()
    if required and not text:
        raise StoreError(f"write a {what}")
    if len(text) > MAX_NOTE:
        raise StoreError(f"the {what} is {len(text)} characters long; at most {MAX_NOTE}")
    return text


__all__ = ["EVENT_KINDS", "MAX_NOTE", "AssessedPoint", "ConditionAlert", "MaintenanceEvent",
           "awaiting_baseline", "clean_note", "condition_alerts"]
