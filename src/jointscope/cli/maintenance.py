"""Alerts, acknowledgements, repairs and the audit log from the terminal (the dashboard's
and the API's maintenance actions; :mod:`jointscope.monitor.service`). Who acts is the
local user, recorded as ``NAME (CLI)`` unless ``--by`` names someone."""

from __future__ import annotations

import getpass
from datetime import UTC, datetime
from typing import Annotated

import typer

from jointscope.cli import render
from jointscope.cli.common import (
    DbOption,
    JsonOption,
    RobotOption,
    _flag,
    _info,
    _robot_arg,
    add_command,
    import_extra,
    new_app,
    pick_robot,
    ui,
)

ByOption = Annotated[str | None, typer.Option(
    "--by", metavar="NAME", help="Who, for the audit log (default: the local user, "
                                 "'NAME (CLI)').")]


def register(app: typer.Typer) -> None:
    """Add the alert group, repair and audit to the root app."""
    alert_app = new_app(help="Condition alerts: a configuration's run of tests above O.")
    add_command(alert_app, alert_list, "list")
    add_command(alert_app, alert_ack, "ack")
    app.add_typer(alert_app, name="alert")
    add_command(app, repair)
    add_command(app, audit)


def _service():
    return import_extra("jointscope.monitor.service", "db", "the database needs")


def who(by: str | None) -> str:
    """The name the audit log records for a command."""
    if by:
        return by
    try:
        return f"{getpass.getuser()} (CLI)"
    except (KeyError, OSError):
        return "CLI"


def _when(t: datetime) -> str:
    return t.astimezone(UTC).strftime("%Y-%m-%d %H:%M")


def alert_list(
    robot: Annotated[str | None, typer.Option("--robot", metavar="ID",
                                              help="Robot id (default: all).")] = None,
    closed: Annotated[bool, _flag("--closed", help="Also the closed ones (cleared, "
                                  "repaired).")] = False,
    db: DbOption = None,
    json_out: JsonOption = False,
    robot_arg: Annotated[str | None, _robot_arg()] = None,
) -> None:
    """Open alerts, worst level first, then oldest: robot, excitation, level, since when,
    their tests and who acknowledged them.

      jointscope alert list

      jointscope alert list --robot twin-1 --closed --json
    """
    service = _service()
    rows = service.alerts(service.open_store(db), pick_robot(robot, robot_arg, required=False),
                          include_closed=closed)
    now = datetime.now(UTC)
    if json_out:
        render.print_json({"alerts": [a.to_dict(now) for a in rows]})
        return
    from rich.table import Table

    table = Table(title="Alerts" if closed else "Open alerts", title_justify="left")
    for col in ("level", "robot", "excitation", "since (UTC)", "age [d]", "tests", "status",
                "acknowledged"):
        table.add_column(col)
    for a in rows:
        ack = a.acknowledged
        table.add_row(a.level, a.robot, a.excited_joint, _when(a.opened_at),
                      f"{a.age_days(now):.1f}", f"{a.first_test}…{a.latest_test}",
                      a.status, "no" if ack is None else f"{ack.by}, {_when(ack.at)}")
    ui.out.print(table if rows else "no alert")


def alert_ack(
    test: Annotated[int, typer.Argument(metavar="TEST", help="A test of the open alert.")],
    robot: RobotOption = None,
    note: Annotated[str, typer.Option("--note", help="What you saw or plan.")] = "",
    by: ByOption = None,
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Acknowledge the open alert a test is in, with a note.

      jointscope alert ack 41 --robot twin-1 --note "parts ordered"
    """
    robot = pick_robot(robot, None, required=True)
    service = _service()
    event = service.acknowledge_alert(service.open_store(db), robot, test, note, by=who(by))
    if json_out:
        render.print_json(event.to_dict())
    else:
        _info(f"alert of test {event.tests[0]} of {robot} acknowledged by {event.by}")


def repair(
    robot: RobotOption = None,
    config: Annotated[str | None, typer.Option(
        "--config", metavar="KEY", help="The configuration's key or a unique prefix (6+ "
        "characters; see jointscope status --json); default: the robot's only one.")] = None,
    note: Annotated[str, typer.Option("--note", help="What was repaired (required).")] = "",
    by: ByOption = None,
    db: DbOption = None,
    json_out: JsonOption = False,
    robot_arg: Annotated[str | None, _robot_arg()] = None,
) -> None:
    """Record a repair of a configuration's joint drive: it closes the open alert and
    retires the baseline; the tests after it wait for a new baseline made from them.

      jointscope repair --robot twin-1 --config 1247f1bb --note "elbow gearhead replaced"
    """
    from jointscope.errors import ConfigError

    robot = pick_robot(robot, robot_arg, required=True)
    service = _service()
    store = service.open_store(db)
    if config is None:
        keys = [r.config for r in service.status(store, robot)]
        if len(keys) != 1:
            raise ConfigError(f"robot {robot!r} has {len(keys)} test configurations: name "
                              "one with --config KEY")
        config = keys[0]
    event = service.record_repair(store, robot, config, note, by=who(by))
    if json_out:
        render.print_json(event.to_dict())
    else:
        _info(f"repair of {robot} ({event.config[:10]}) recorded; set a new baseline from "
              "the tests after it")


def audit(
    robot: Annotated[str | None, typer.Option("--robot", metavar="ID",
                                              help="Robot id (default: all).")] = None,
    limit: Annotated[int, typer.Option("--limit", min=1, help="Newest N events.")] = 50,
    db: DbOption = None,
    json_out: JsonOption = False,
    robot_arg: Annotated[str | None, _robot_arg()] = None,
) -> None:
    """The audit log, newest first: baselines set (which tests, why), alerts acknowledged,
    repairs recorded — who and when.

      jointscope audit --robot twin-1
    """
    service = _service()
    rows = service.maintenance_events(service.open_store(db),
                                      pick_robot(robot, robot_arg, required=False),
                                      limit=limit)
    if json_out:
        render.print_json({"events": [e.to_dict() for e in rows]})
        return
    from rich.table import Table

    table = Table(title="Audit log", title_justify="left")
    for col in ("when (UTC)", "who", "robot", "what", "config", "note"):
        table.add_column(col)
    for e in rows:
        what = {"baseline": f"baseline {e.baseline} from tests "
                            f"{', '.join(map(str, e.tests))}",
                "acknowledged": f"alert {e.level} of test {e.tests[0] if e.tests else '?'} "
                                "acknowledged",
                "repaired": "repair" + (f" (baseline {e.baseline} retired)" if e.baseline
                                        else "")}[e.kind]
        table.add_row(_when(e.at), e.by, e.robot, what, e.config[:10], e.note or "—")
    ui.out.print(table if rows else "nothing recorded yet")


__all__ = ["register", "who"]
