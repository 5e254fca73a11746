"""The maintenance events' rows (migration 0006): added and read in the caller's unit of
work (:class:`~jointscope.monitor.store.Repository`'s session), typed on the way out."""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from jointscope.monitor.maintenance import EVENT_KINDS, MaintenanceEvent
from jointscope.monitor.schema import MaintenanceEventRow


def _aware(t: datetime) -> datetime:
    return t.astimezone(UTC) if t.tzinfo is not None else t.replace(tzinfo=UTC)


def _event(r: MaintenanceEventRow) -> MaintenanceEvent:
    return MaintenanceEvent(id=r.id, robot=r.robot_id, config=r.config_key, kind=r.kind,
                            at=_aware(r.at), by=r.by, note=r.note,
                            tests=tuple(int(i) for i in json.loads(r.tests or "[]")),
                            level=r.level, baseline=r.baseline_id)


def add(s: Session, robot: str, config: str, kind: str, by: str, note: str = "", *,
        tests: Sequence[int] = (), level: str | None = None, baseline: int | None = None,
        at: datetime | None = None) -> MaintenanceEvent:
    """Add one event (flushed, not committed: the caller's transaction decides)."""
    if kind not in EVENT_KINDS:
        raise ValueError(f"unknown event kind {kind!r}")
    row = MaintenanceEventRow(robot_id=robot, config_key=config, kind=kind,
                              at=_aware(at or datetime.now(UTC)), by=by[:200] or "unknown",
                              note=note, tests=json.dumps([int(t) for t in tests]),
                              level=level, baseline_id=baseline)
    s.add(row)
    s.flush()
    return _event(row)


def events(s: Session, robot: str | None = None, config: str | None = None,
           kinds: Sequence[str] | None = None, limit: int | None = None
           ) -> list[MaintenanceEvent]:
    """Events, newest first (of one robot, one configuration, some kinds)."""
    q = select(MaintenanceEventRow).order_by(MaintenanceEventRow.id.desc())
    if robot is not None:
        q = q.where(MaintenanceEventRow.robot_id == robot)
    if config is not None:
        q = q.where(MaintenanceEventRow.config_key == config)
    if kinds is not None:
        q = q.where(MaintenanceEventRow.kind.in_(list(kinds)))
    if limit is not None:
        q = q.limit(limit)
    return [_event(r) for r in s.scalars(q)]


def retired(s: Session, robot: str, config: str, baseline_id: int) -> bool:
    """A repair of the configuration retired this baseline (or a newer one)."""
    return s.scalar(select(MaintenanceEventRow.id).where(
        MaintenanceEventRow.robot_id == robot, MaintenanceEventRow.config_key == config,
        MaintenanceEventRow.kind == "repaired",
        MaintenanceEventRow.baseline_id >= baseline_id).limit(1)) is not None


__all__ = ["add", "events", "retired"]
