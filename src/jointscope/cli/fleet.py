"""The maintenance commands: the database, robots, ingesting tests, baselines, condition,
history and reports, and deleting what should go (robots, tests, baselines). Every command
that takes a robot names it with ``--robot ID``.

A command that deletes asks first (on stderr, so that ``--json`` output stays clean);
``--yes`` skips the question. Declined, or with no answer, nothing is deleted and the exit
code is 1."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from jointscope.cli import render, robots
from jointscope.cli.common import (
    DbOption,
    JsonOption,
    MappingOption,
    RobotOption,
    SampleRateOption,
    _flag,
    _info,
    _load_plan,
    _progress,
    _read_input,
    _robot_arg,
    add_command,
    error_line,
    import_extra,
    new_app,
    note,
    pick_robot,
    read_mapping,
)
from jointscope.errors import ConfigError, JointscopeError


def register(app: typer.Typer) -> None:
    """Add this group's commands and sub-groups (db, robot, baseline) to the root app."""
    db_app = new_app(help="The maintenance database (SQLite file or PostgreSQL URL).")
    robot_app = new_app(help="Robots known to the maintenance database.")
    baseline_app = new_app(help="Baselines: a robot's healthy state.")
    test_app = new_app(help="Stored tests.")
    add_command(app, ingest)
    add_command(app, status)
    add_command(app, history)
    add_command(app, report)
    add_command(db_app, db_upgrade, "upgrade")
    add_command(robot_app, robot_add, "add")
    add_command(robot_app, robot_list, "list")
    add_command(robot_app, robot_remove, "remove")
    add_command(robot_app, robots.robot_init, "init")
    add_command(baseline_app, baseline_set, "set")
    add_command(baseline_app, baseline_list, "list")
    add_command(baseline_app, baseline_delete, "delete")
    add_command(test_app, test_delete, "delete")
    app.add_typer(db_app, name="db")
    app.add_typer(robot_app, name="robot")
    app.add_typer(baseline_app, name="baseline")
    app.add_typer(test_app, name="test")


def _service():
    """The maintenance service (needs the 'db' extra)."""
    return import_extra("jointscope.monitor.service", "db", "the database needs")


def _store(db: str | None):
    """The maintenance database of ``--db`` (or JOINTSCOPE_DB)."""
    return _service().open_store(db)


def db_upgrade(
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Create the database or migrate it to this version's schema.

    Safe to run again: an up-to-date database is left as it is. Examples:

      jointscope db upgrade

      jointscope db upgrade --db postgresql+psycopg://postgres@127.0.0.1/maintenance
    """
    store = _store(db)
    revision = store.upgrade()
    if json_out:  # the URL as shown everywhere: without its password
        render.print_json({"url": store.shown, "revision": revision})
    else:
        _info(f"{store.shown}: schema at revision {revision}")


def robot_add(
    spec_file: Annotated[Path, typer.Argument(help="Robot spec TOML (see examples/).")],
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Register a robot: joints in chain order, sensors on the links.

      jointscope robot add examples/robot_twin.toml

      jointscope robot add cell4.toml --db postgresql+psycopg://host/maint --json
    """
    from jointscope.robot import RobotSpec

    spec = RobotSpec.from_toml(spec_file)
    _service().add_robot(_store(db), spec)
    if json_out:
        render.print_json(spec.to_dict())
    else:
        _info(f"robot {spec.id}: {len(spec.joints)} joints, sensors "
              f"{', '.join(s.name for s in spec.sensors_in_chain_order())}")


def robot_list(
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """The registered robots with their joints, sensors and number of tests.

      jointscope robot list

      jointscope robot list --json
    """
    rows = _service().robot_listing(_store(db))
    if json_out:
        render.print_json({"robots": [r.to_dict() for r in rows]})
    else:
        render.print_robots(rows)


YesOption = Annotated[bool, _flag("--yes", "-y", help="Delete without asking.")]


def _confirm(question: str, yes: bool) -> None:
    """Ask ``question`` on stderr unless ``--yes``; declined or unanswered (end of input),
    nothing is deleted and the command exits with code 1."""
    if yes:
        return
    try:
        agreed = typer.confirm(question, default=False, err=True)
    except typer.Abort:  # end of input: no answer is no
        agreed = False
    if not agreed:
        note("nothing deleted")
        raise typer.Exit(1)


def robot_remove(
    robot: RobotOption = None,
    yes: YesOption = False,
    db: DbOption = None,
    json_out: JsonOption = False,
    robot_arg: Annotated[str | None, _robot_arg()] = None,
) -> None:
    """Remove a robot and everything stored of it.

    In one transaction: its tests, spectra, indicators, baselines and assessments, and its
    recordings (except those another robot's test has too). Asks first unless --yes.

      jointscope robot remove --robot twin-9

      jointscope robot remove --robot twin-9 --yes --json
    """
    robot = pick_robot(robot, robot_arg, required=True)
    service, store = _service(), _store(db)
    _confirm(render.robot_removal_question(service.robot_contents(store, robot)), yes)
    removed = service.remove_robot(store, robot)
    if json_out:
        render.print_json(removed.to_dict())
    else:
        render.robot_removal_line(removed)


def ingest(
    files: Annotated[list[Path], typer.Argument(help="Recordings to analyse and store.")],
    robot: Annotated[str | None, typer.Option(
        "--robot", metavar="ID", help="Robot id (default: the recording's 'robot_id').")
    ] = None,
    plan_file: Annotated[Path | None, typer.Option("--plan", help="Test plan TOML.")] = None,
    new_config: Annotated[
        bool, _flag("--new-config", help="Accept a test configuration that has no "
                    "baseline yet (its healthy tests).")
    ] = False,
    excited_joint: Annotated[str | None, typer.Option(
        "--excited-joint", metavar="NAME",
        help="The excited joint, where the recording does not say.")] = None,
    posture: Annotated[float | None, typer.Option(
        "--posture", metavar="DEG", help="The test posture [deg], where the recording does "
        "not say.")] = None,
    recorded_at: Annotated[str | None, typer.Option(
        "--recorded-at", metavar="TIME", help="When it was recorded (ISO 8601; without a "
        "zone: UTC; or 'now'), where the recording does not say.")] = None,
    channel_map: Annotated[str | None, typer.Option(
        "--channel-map", metavar="CH=SENSOR,...", help="Rename recording channels to the "
        "robot spec's sensors, e.g. acc1=A,acc2=B.")] = None,
    sample_rate: SampleRateOption = None,
    mapping_file: MappingOption = None,
    db: DbOption = None,
    json_out: Annotated[bool, _flag("--json", help="Print one JSON object per file, as "
                                                   "it is stored (JSON Lines).")] = False,
) -> None:
    """Analyse recordings, store them and assess them: each file in one transaction.

    A recording must say which joint was excited, at which posture and when (its metadata
    keys excited_joint, posture_deg, recorded_at; docs/format.md, "the ingest contract");
    where it does not, give --excited-joint, --posture, --recorded-at. Nothing is guessed: a
    batch of files without times must not become one visit. With a baseline for the test
    configuration, each test gets its condition level and located joint. Each file's
    result prints as it is committed; a file that fails (unknown sensor, duplicate,
    corrupt, missing key) prints an error and stores nothing; the others are stored. Exit
    code 2 if any failed. Examples:

      jointscope ingest healthy_*.h5 --robot twin-1 --new-config

      jointscope ingest week07.h5 --robot twin-1 --db postgresql+psycopg://host/maint

      jointscope ingest run.csv --robot cell4 --excited-joint J2 --posture 0 --recorded-at now

    The controller's own signals need no added sensors: a ROS 2 MCAP of JointState
    messages with --mapping ros2-joint-states (every joint's position, velocity and effort;
    the robot spec names them enc_<joint>, vel_<joint>, eff_<joint>), a UR RTDE log or the
    generic joint CSV (recognised by their column names; docs/format.md):

      jointscope ingest test.mcap --mapping ros2-joint-states --robot r1 --excited-joint J3
      --posture 0 --recorded-at now

      jointscope ingest rtde_log.csv --robot ur5-3 --posture 0 --recorded-at now
    """
    from jointscope.plan import TestPlan

    service, store = _service(), _store(db)
    if robot is not None:
        service.robot(store, robot)
    plan = TestPlan.from_toml(plan_file) if plan_file else None
    sensor_map = _channel_map(channel_map)
    read_options = _read_options(sample_rate, mapping_file)
    failed = 0
    with _progress(hidden=json_out or len(files) < 2) as progress:
        task = progress.add_task("ingesting", total=len(files))
        for path in files:
            try:
                outcome = service.ingest_file(
                    store, path, plan, robot_id=robot, new_config=new_config,
                    excited_joint=excited_joint, posture=posture, recorded_at=recorded_at,
                    sensor_map=sensor_map, read_options=read_options)
            except JointscopeError as exc:
                failed += 1
                if json_out:
                    render.print_json_line({"file": str(path), "error": str(exc)})
                else:
                    error_line(f"{path}: {exc}")
            else:
                if json_out:
                    render.print_json_line({"file": str(path), **outcome.to_dict()})
                else:
                    render.ingest_line(str(path), outcome)
            progress.advance(task)
    if failed:
        raise typer.Exit(2)


def _read_options(sample_rate: float | None, mapping_file: Path | None) -> dict[str, Any]:
    """The reader options of ``--sample-rate`` and ``--mapping`` (a preset's name or a TOML
    file of channel tables)."""
    options: dict[str, Any] = {}
    if sample_rate is not None:
        options["sample_rate"] = sample_rate
    if mapping_file is not None:
        options["mapping"] = read_mapping(mapping_file)
    return options


def _channel_map(text: str | None) -> dict[str, str] | None:
    if not text:
        return None
    out = {}
    for item in text.split(","):
        channel, sep, sensor = (part.strip() for part in item.partition("="))
        if not sep or not channel or not sensor:
            raise ConfigError(f"--channel-map expects CHANNEL=SENSOR[,...], got {item!r}")
        out[channel] = sensor
    return out


def baseline_set(
    robot: RobotOption = None,
    last: Annotated[int, typer.Option("--last", min=2, help="Use the last N tests.")] = 5,
    tests: Annotated[
        str | None, typer.Option("--tests", help="Comma-separated test ids instead.")
    ] = None,
    note: Annotated[str, typer.Option("--note", help="Why these tests (the audit "
                                      "log).")] = "",
    db: DbOption = None,
    json_out: JsonOption = False,
    robot_arg: Annotated[str | None, _robot_arg()] = None,
) -> None:
    """Make the baseline from healthy tests of one configuration (default: the last 5).

      jointscope baseline set --robot twin-1 --last 5

      jointscope baseline set --robot twin-1 --tests 3,4,5,6,7 --note "after the repair"
    """
    from jointscope.cli.maintenance import who

    robot = pick_robot(robot, robot_arg, required=True)
    try:
        ids = [int(t) for t in tests.split(",")] if tests else None
    except ValueError:
        raise ConfigError(f"--tests expects comma-separated test ids, got {tests!r}") from None
    store = _store(db)
    bid = _service().set_baseline(store, robot, ids, last=last, by=who(None), note=note)
    if json_out:
        render.print_json({"robot": robot, "baseline": bid})
    else:
        _info(f"baseline {bid} of {robot} set")


def baseline_list(
    robot: Annotated[str | None, typer.Option("--robot", metavar="ID",
                                              help="Robot id (default: all).")] = None,
    db: DbOption = None,
    json_out: JsonOption = False,
    robot_arg: Annotated[str | None, _robot_arg()] = None,
) -> None:
    """The baselines of each robot and test configuration.

    For each: the tests it was made from, how many assessments were made against it, and
    whether it is current (new tests are assessed against the newest of their
    configuration).

      jointscope baseline list

      jointscope baseline list --robot twin-1 --json
    """
    rows = _service().list_baselines(_store(db), pick_robot(robot, robot_arg, required=False))
    if json_out:
        render.print_json({"baselines": [b.to_dict() for b in rows]})
    else:
        render.print_baselines(rows)


def baseline_delete(
    baseline_id: Annotated[int, typer.Argument(
        metavar="ID", help="The baseline's id (see jointscope baseline list).")],
    yes: YesOption = False,
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Delete a baseline; its tests' assessments move to the previous one.

    In one transaction: the tests assessed against it (and its own tests) are re-assessed
    against the previous baseline of their configuration — if it was the first, the next
    one; with none left, their assessments are removed and they wait for a new baseline.
    Later tests of the configuration are re-assessed too (their trend). Asks first unless
    --yes.

      jointscope baseline delete 3

      jointscope baseline delete 3 --yes --json
    """
    service, store = _service(), _store(db)
    _confirm(render.baseline_deletion_question(service.baseline_entry(store, baseline_id)),
             yes)
    gone = service.delete_baseline(store, baseline_id)
    if json_out:
        render.print_json(gone.to_dict())
    else:
        render.baseline_deletion_line(gone)


def test_delete(
    test_id: Annotated[int, typer.Argument(metavar="ID", help="The test's id.")],
    with_baselines: Annotated[bool, _flag(
        "--with-baselines", help="Delete the baselines made from the test too (refused "
        "without).")] = False,
    yes: YesOption = False,
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Delete a stored test (and, with --with-baselines, the baselines made from it).

    In one transaction: its spectra, indicators, assessment and recording (unless another
    test has the same recording). A test a baseline was made from is deleted only with
    --with-baselines, and the baseline goes too. The later tests of its configuration and
    those of its visit are re-assessed. Asks first unless --yes.

      jointscope test delete 17

      jointscope test delete 2 --with-baselines --yes --json
    """
    service, store = _service(), _store(db)
    test = service.test_summary(store, test_id)
    made = service.baselines_of_test(store, test_id)
    if made and not with_baselines:
        service.delete_test(store, test_id)  # refused, with the reason, before asking
    _confirm(render.test_deletion_question(test, made), yes)
    gone = service.delete_test(store, test_id, with_baselines=with_baselines)
    if json_out:
        render.print_json(gone.to_dict())
    else:
        render.test_deletion_line(gone)


def status(
    robot: Annotated[str | None, typer.Option("--robot", metavar="ID",
                                              help="Robot id (default: all).")] = None,
    db: DbOption = None,
    json_out: JsonOption = False,
    robot_arg: Annotated[str | None, _robot_arg()] = None,
) -> None:
    """Condition of each robot and excited joint: level, located joint and fault kind, worst
    sensor and its worst indicator, projected days to alarm.

      jointscope status

      jointscope status --robot twin-1 --json
    """
    rows = _service().status(_store(db), pick_robot(robot, robot_arg, required=False))
    if json_out:
        render.print_json({"robots": [r.to_dict() for r in rows]})
    else:
        render.print_status(rows)


def history(
    sensor: Annotated[str, typer.Option("--sensor", help="Sensor name, e.g. C.")],
    robot: RobotOption = None,
    indicator: Annotated[
        str, typer.Option("--indicator", help="Indicator key, e.g. rms_ratio:0-30.")
    ] = "rms_ratio:0-30",
    db: DbOption = None,
    json_out: JsonOption = False,
    robot_arg: Annotated[str | None, _robot_arg()] = None,
) -> None:
    """One indicator at one sensor over the robot's tests, with its z-score against each
    test's baseline and the trend of |z| towards the alert and alarm limits.

      jointscope history --robot twin-1 --sensor C --indicator rms_ratio:0-30

      jointscope history --robot twin-1 --sensor A --indicator npr:full --json
    """
    robot = pick_robot(robot, robot_arg, required=True)
    service, store = _service(), _store(db)
    rows = service.indicator_history(store, robot, sensor, indicator)
    tr = service.indicator_trend(store, robot, sensor, indicator)
    if json_out:
        render.print_json({"robot": robot, "sensor": sensor, "indicator": indicator,
                           "tests": [r.to_dict() for r in rows],
                           "trend": None if tr is None else tr.to_dict()})
    else:
        render.print_history(robot, sensor, indicator, rows, tr)


def report(
    target: Annotated[
        str | None, typer.Argument(help="A stored test id, or a recording file to analyse.")
    ] = None,
    output: Annotated[Path, typer.Option("--output", "-o", help="HTML file to write.")] = Path(
        "report.html"),
    robot: Annotated[
        str | None, typer.Option("--robot", metavar="ID", help="Report on a robot instead: "
                                 "every test configuration's condition, trend and history.")
    ] = None,
    db: DbOption = None,
    plan_file: Annotated[
        Path | None, typer.Option("--plan", help="Test plan TOML for a FILE.")] = None,
    overrides: Annotated[
        list[str] | None, typer.Option("--set", help="Override a plan key (for a FILE).")
    ] = None,
    sample_rate: SampleRateOption = None,
    roles: Annotated[
        str | None, typer.Option("--roles", help="Column roles of a table.")] = None,
    mapping_file: MappingOption = None,
    json_out: JsonOption = False,
) -> None:
    """Write a self-contained HTML report (figures inline; opens with no network).

    For a stored test: its condition level, located joint, time to alarm, warnings, the
    chain coloured by change, the score trend, indicator tables laid out like the thesis's
    Tables 4.5-4.9, and per sensor the FRF/HTF, |H/G|, baseline and Nyquist figures. For a
    recording file: the same analysis without a baseline; for a file of FRFs (UFF 58 from a
    shaker test suite): their Hilbert-transform check. For --robot: every configuration's
    latest condition, trend with limits and projection, and history. The file is replaced
    only once the new report is complete. Examples:

      jointscope report 42 -o test42.html

      jointscope report week07.h5 -o week07.html

      jointscope report --robot twin-1 -o twin-1.html
    """
    html = import_extra("jointscope.report.html", "report", "reports need")
    if (target is None) == (robot is None):
        raise ConfigError("give either a TARGET (test id or file) or --robot ID")
    if robot is not None:
        with _store(db) as store:
            text = html.robot_report(store, robot)
        what = f"robot {robot}"
    elif Path(target).exists():
        from jointscope.analysis import analyze as run
        from jointscope.signal.frf import FRF

        plan = _load_plan(plan_file, overrides)
        obj = _read_input(Path(target), sample_rate, roles, mapping_file,
                          plan=plan if plan_file is not None else None)
        if isinstance(obj, FRF):  # FRFs from other software: the Hilbert check alone
            text = html.frf_report(obj, plan, Path(target).name)
        else:
            text = html.file_report(run(obj, plan), Path(target).name)
        what = target
    elif target.isdigit():
        with _store(db) as store:
            text = html.test_report(store, int(target))
        what = f"test {target}"
    else:
        raise ConfigError(f"{target!r} is neither a file nor a test id")
    size = html.write(text, output)
    if json_out:
        render.print_json({"report": str(output), "of": what, "bytes": size})
    else:
        _info(f"report of {what} written to {output} ({size / 1e6:.1f} MB)")
