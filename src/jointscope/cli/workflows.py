"""The end-to-end workflows on the digital twin: the maintenance demo and the benchmarks."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from jointscope.cli import render
from jointscope.cli.common import (
    JsonOption,
    _flag,
    _info,
    _progress,
    add_command,
    new_app,
    ui,
)
from jointscope.errors import ConfigError

if TYPE_CHECKING:
    from rich.status import Status
    from rich.table import Table

    from jointscope.workflows.demo import DemoWeek


def register(app: typer.Typer) -> None:
    """Add ``demo`` and the ``bench`` group to the root app."""
    add_command(app, demo)
    bench_app = new_app(help="Benchmarks of the method on the digital twin.")
    add_command(bench_app, bench_detection, "detection")
    app.add_typer(bench_app, name="bench")


def demo(
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="Folder for the database and "
                                          "the report.")] = Path("jointscope-demo"),
    weeks: Annotated[int, typer.Option("--weeks", min=1, help="Weekly visits after the "
                                       "baseline.")] = 12,
    fault: Annotated[str, typer.Option("--fault", help="elbow_friction, shoulder_friction or "
                                       "elbow_backlash.")] = "elbow_friction",
    json_out: JsonOption = False,
    with_report: Annotated[bool, _flag("--report/--no-report", help="Write the robot "
                                       "report (report.html in --out).")] = True,
    model_free: Annotated[bool, _flag(
        "--model-free", help="Register the twin as a robot model without fault signatures: "
        "the joint then comes from the test that changed every sensor alike and the kind from "
        "the harmonics of that test (what any other robot gets).")] = False,
    sensorless: Annotated[bool, _flag(
        "--sensorless", help="No accelerometers: the robot's sensors are its controller's "
        "own signals (each joint's encoder, velocity and motor current or torque), as a "
        "robot without added hardware records them; joint, kind and size then come from "
        "the twin's library of those signals.")] = False,
    serve: Annotated[bool, _flag(
        "--serve", help="Instead: start a local fleet service (SQLite in --out, in-process "
        "worker), upload a fleet of four twin robots with different faults through its API, "
        "print the dashboard's URL and a user to sign in as, and serve until Ctrl-C.")] = False,
    port: Annotated[int, typer.Option("--port", min=0, max=65535, help="--serve: the port on "
                                      "127.0.0.1 (0: any free one).")] = 8765,
    no_browser: Annotated[bool, _flag("--no-browser", help="--serve: do not open a "
                                      "browser.")] = False,
    serve_for: Annotated[float | None, typer.Option(
        "--serve-for", min=0, hidden=True, help="--serve: stop after this many seconds "
        "(for tests).")] = None,
) -> None:
    """The maintenance workflow on the digital twin, end to end.

    Five healthy visits make the baselines; then a visit a week while the fault grows. A
    visit is two tests, shoulder-excited and elbow-excited. Every test is simulated,
    analysed, stored and assessed: condition level (O no defect, S repair at the earliest
    convenience, H failure soon, E shut down now), the located joint and the fault's kind
    (friction or backlash, from its change signature), and the projected time to the alarm
    limit. A spinner on stderr runs while the baselines are simulated; then the table fills
    a row a week. The database stays in --out for 'jointscope status', with an HTML report
    of the robot beside it. Examples:

      jointscope demo

      jointscope demo --fault elbow_backlash --weeks 8 -o backlash-demo

      jointscope demo --model-free -o model-free-demo

      jointscope demo --sensorless -o sensorless-demo   (encoders and motor currents only)

      jointscope demo --serve   (the fleet in the browser's dashboard)
    """
    if serve:
        _serve_demo(out_dir, port=port, weeks=min(weeks, 4), open_browser=not no_browser,
                    serve_for=serve_for)
        return
    # The spinner starts before the imports, which take a second or two themselves.
    spinner = ui.err.status("simulating the 5 baseline visits…")
    if not (json_out or ui.quiet):
        spinner.start()
    try:
        from jointscope.workflows.demo import GROWTH, run_demo

        if fault not in GROWTH:
            raise ConfigError(f"--fault must be one of {', '.join(GROWTH)}, got {fault!r}")
        extra = {"sensorless": True} if sensorless else {}
        if json_out:
            rows = run_demo(out_dir, weeks=weeks, fault=fault, model_free=model_free,
                            **extra)
            report = _demo_report(out_dir) if with_report else None
            render.demo_json([r.to_dict() for r in rows], str(out_dir / "jointscope.db"),
                             None if report is None else str(report))
            return
        table = render.demo_table(fault, model_free, sensorless=sensorless)
        if ui.quiet:
            for row in run_demo(out_dir, weeks=weeks, fault=fault, model_free=model_free,
                                **extra):
                render.add_demo_row(table, row.to_dict())
            ui.out.print(table)
        else:
            _run_demo_live(table, spinner, out_dir, weeks=weeks, fault=fault,
                           model_free=model_free, **extra)
    finally:
        spinner.stop()
    report = _demo_report(out_dir, progress=not ui.quiet) if with_report else None
    db_path = out_dir / "jointscope.db"
    _info("")
    _info(f"database: {db_path}   (jointscope status --db sqlite:///{db_path})")
    if report is not None:
        _info(f"report:   {report}   (open it in a browser)")


def _serve_demo(out_dir: Path, **options: Any) -> None:
    """``demo --serve``: the fleet uploaded to a local service, its URL printed."""
    from jointscope.cli.common import import_extra

    import_extra("uvicorn", "server", "--serve needs")
    from jointscope.workflows.serve import serve_demo

    spinner = ui.err.status("starting the local fleet service…")
    spinner.start()

    def progress(text: str) -> None:
        spinner.update(f"simulating and uploading the fleet's tests through the API: {text}…")

    def ready(demo) -> None:
        spinner.stop()
        # soft_wrap: a long folder path is not broken across lines (scripts read these).
        ui.out.print(f"The demo fleet ({', '.join(demo.robots)}; {demo.tests} tests) is "
                     f"served at:\n\n  {demo.url}/fleet\n\nSign in as [bold]{demo.user}"
                     f"[/bold] with the password [bold]{demo.password}[/bold] "
                     f"(an engineer).\nData in {demo.folder}.\nCtrl-C stops the service.",
                     highlight=False, soft_wrap=True)

    try:
        serve_demo(out_dir, progress=progress, on_ready=ready, **options)
    finally:
        spinner.stop()
    _info("stopped.")


def _run_demo_live(table: Table, spinner: Status, out_dir: Path, **options: Any) -> None:
    """``run_demo`` with the table live, a row per week; the ``spinner`` (running since the
    command started) gives way to the table when the first week arrives."""
    from rich.live import Live

    from jointscope.workflows.demo import run_demo

    live = Live(table, console=ui.out, auto_refresh=False)

    def on_week(week: DemoWeek) -> None:
        if not live.is_started:
            spinner.stop()
            live.start()
        render.add_demo_row(table, week.to_dict())
        live.refresh()

    def on_baseline(done: int, total: int) -> None:
        spinner.update(f"simulating the baseline visits: test {done} of {total}…")

    try:
        run_demo(out_dir, on_week=on_week, on_baseline=on_baseline, **options)
    finally:
        live.stop()


def _demo_report(out_dir: Path, progress: bool = False) -> Path | None:
    """The robot report of the demo database, if the report extra is installed (with a
    spinner on stderr while it is written, if ``progress``)."""
    from contextlib import nullcontext

    try:
        from jointscope.report import html
    except ImportError:
        _info("no report written: it needs the 'report' extra (pip install 'jointscope[report]')")
        return None
    from jointscope.monitor.store import Store

    path = out_dir / "report.html"
    with ui.err.status("writing the report…") if progress else nullcontext(), \
            Store(f"sqlite:///{out_dir / 'jointscope.db'}") as store:
        html.write(html.robot_report(store, "twin-1"), path)
    return path


def bench_detection(
    reduced: Annotated[bool, _flag("--reduced", help="3 robots, 2 held-out healthy "
                                   "visits each (about 15 s; what CI runs).")] = False,
    robots: Annotated[int | None, typer.Option("--robots", min=2, help="Robots in the fleet "
                                               "(default 12).")] = None,
    posture: Annotated[str | None, typer.Option(
        "--posture", help="The twin: elbow angle in degrees of every test (the signatures are "
        "made at 0). A serial model: joint angles in degrees, comma-separated (default: the "
        "arm upright, as its library).", metavar="DEGS")] = None,
    model: Annotated[str | None, typer.Option(
        "--model", help="twin-2link (the two-link twin, the default), ur5 or panda "
        "(examples/robots), or the model of --spec.", metavar="NAME")] = None,
    spec: Annotated[Path | None, typer.Option(
        "--spec", help="Any serial robot model: its spec with the drive file beside it (its "
        "library, if built, beside it too).", metavar="SPEC")] = None,
    jobs: Annotated[int | None, typer.Option("--jobs", "-j", min=1, help="Worker processes "
                                             "(default: up to 2).")] = None,
    holdout: Annotated[int | None, typer.Option(
        "--holdout", min=1, help="A serial model: held-out healthy visits per robot (default "
        "15; keep robots × holdout ≥ 150 for the false-alarm target).")] = None,
    excited: Annotated[str, typer.Option("--excited", help="Excited joints of a visit, "
                                         "comma-separated.")] = "shoulder,elbow",
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Write the metrics as "
                                                "JSON to this file.")] = None,
    model_free: Annotated[bool, _flag(
        "--model-free", help="Register the robots under a model without fault signatures: "
        "localisation by the common factor and the chain rule, the kind by the harmonics "
        "rule.")] = False,
    sensors: Annotated[str, typer.Option(
        "--sensors", help="The robots' response sensors: accelerometers (the spec's), "
        "controller (each joint's encoder, velocity and motor effort: no added hardware) or "
        "both.", metavar="SET")] = "accelerometers",
    size_scatter: Annotated[float, typer.Option(
        "--size-scatter", min=0.0, max=1.0, help="Scatter each fault visit's size around its "
        "severity's (relative σ, log-normal; default 0: one size per severity). With 0.2 the "
        "true sizes are continuous, so the size estimates' Spearman can reach 1 (with three "
        "tied sizes it stays below about 0.9).", metavar="SIGMA")] = 0.0,
    json_out: JsonOption = False,
) -> None:
    """Detection quality: a fleet of twin robots with friction and backlash at three
    severities, through ingest and assessment.

    The two-link twin by default; --model ur5 or panda (or --spec) for a serial robot
    model: 10 robots, every joint excited in a visit, friction and backlash at every joint,
    15 held-out healthy visits per robot — assessed with the model's signature library
    ('jointscope signatures build') and model-free, from one simulation.

    Per fault type and severity: AUROC of the score against held-out healthy visits,
    detection at the alert limit, localisation, friction-versus-backlash classification,
    Spearman of score with severity — and the thesis's method (rms_ratio at location A
    against its baseline mean + 3σ) beside it. Exit code 1 if a target is missed. Examples:

      jointscope bench detection

      jointscope bench detection --reduced --json

      jointscope bench detection --model-free --excited shoulder

      jointscope bench detection --model ur5 -j 2 -o ur5-detection.json

      jointscope bench detection --sensors controller -j 1   (sensorless: the controller's
      signals alone)

      jointscope bench detection --size-scatter 0.2   (sizes scattered: the size estimates'
      Spearman against a continuous truth)
    """
    import dataclasses
    import json
    import time

    from jointscope.sim.twin import RESPONSE_SETS, TWIN_MODEL
    from jointscope.workflows.detection import Suite, metrics, run

    if sensors not in RESPONSE_SETS:
        raise ConfigError(f"--sensors must be one of {', '.join(RESPONSE_SETS)}, got "
                          f"{sensors!r}")
    model = model or TWIN_MODEL
    if spec is not None or model not in (TWIN_MODEL, "twin"):
        _bench_serial(model, spec, reduced=reduced, robots=robots, posture=posture,
                      jobs=jobs, output=output, json_out=json_out, holdout=holdout,
                      sensors=sensors, size_scatter=size_scatter)
        return
    suite = Suite.reduced() if reduced else Suite()
    if robots is not None:
        suite = dataclasses.replace(suite, n_robots=robots)
    if posture:
        try:
            angle = float(posture)
        except ValueError:
            raise ConfigError(f"--posture of the twin is the elbow angle [deg], got "
                              f"{posture!r}") from None
        suite = dataclasses.replace(suite, posture=angle)
    joints = tuple(j.strip() for j in excited.split(",") if j.strip())
    if not joints or any(j not in ("shoulder", "elbow") for j in joints):
        raise ConfigError(f"--excited takes shoulder and/or elbow, got {excited!r}")
    suite = dataclasses.replace(suite, excitations=joints, model_free=model_free,
                                response_set=sensors, size_scatter=size_scatter)
    start = time.perf_counter()
    with _progress(hidden=json_out) as progress:
        task = progress.add_task("simulating, ingesting, assessing", total=suite.n_tests)
        rows = run(suite, workers=jobs,
                   on_test=lambda done, total: progress.update(task, completed=done))
    m = metrics(rows, suite=suite)
    m["seconds"] = time.perf_counter() - start
    m["suite"] = {k: v for k, v in dataclasses.asdict(suite).items() if k != "severities"}
    m["suite"]["severities"] = {k: dict(v) for k, v in suite.severities.items()}
    if output is not None:
        output.write_text(json.dumps(m, indent=1))
    if json_out:
        render.print_json(m)
    else:
        render.print_detection(m)
    if not m["targets"]["all_met"]:
        raise typer.Exit(1)


#: The example models of ``bench detection --model``.
EXAMPLE_MODELS = ("ur5", "panda")


def _bench_serial(model: str, spec: Path | None, *, reduced: bool, robots: int | None,
                  posture: str | None, jobs: int | None, output: Path | None,
                  json_out: bool, holdout: int | None = None,
                  sensors: str = "accelerometers", size_scatter: float = 0.0) -> None:
    """``bench detection`` of a serial robot model: with its library and model-free."""
    import dataclasses
    import json
    import time

    from jointscope.sim.serial_fleet import SERIAL_CHANGES, SerialSuite
    from jointscope.workflows.detection import BENCH_POSTURES, run_serial

    if spec is None:
        if model not in EXAMPLE_MODELS:
            raise ConfigError(f"--model takes twin-2link, {' or '.join(EXAMPLE_MODELS)}; for "
                              "another robot give its spec with --spec")
        spec = Path(__file__).resolve().parents[3] / "examples" / "robots" / f"{model}.toml"
        if not spec.exists():
            raise ConfigError(f"the example robot {spec} is not here (a source checkout has "
                              "it); give the spec with --spec")
    if posture is not None:
        try:
            angles = tuple(float(v) for v in posture.split(",") if v.strip())
        except ValueError:
            raise ConfigError(f"--posture takes joint angles [deg] separated by commas, got "
                              f"{posture!r}") from None
    else:
        angles = BENCH_POSTURES.get(model if spec is None else spec.stem)
    suite = SerialSuite(str(spec), posture_deg=angles, n_robots=10, n_holdout=15,
                        response_set=sensors, size_scatter=size_scatter,
                        changes=tuple(SERIAL_CHANGES))
    if reduced:
        suite = dataclasses.replace(suite, n_robots=2, n_holdout=2)
    if robots is not None:
        suite = dataclasses.replace(suite, n_robots=robots)
    if holdout is not None:
        suite = dataclasses.replace(suite, n_holdout=holdout)
    for joint in suite.excitations:
        suite.plan(joint)  # a posture the design refuses fails here
    start = time.perf_counter()
    with _progress(hidden=json_out) as progress:
        task = progress.add_task(f"simulating, ingesting, assessing {suite.model}",
                                 total=suite.n_tests)
        out = run_serial(suite, workers=jobs,
                         on_test=lambda done, total: progress.update(task, completed=done))
    out["seconds"] = time.perf_counter() - start
    out["suite"] = {"spec": str(spec), "posture_deg": None if suite.posture_deg is None
                    else list(suite.posture_deg), "n_robots": suite.n_robots,
                    "n_baseline": suite.n_baseline, "n_holdout": suite.n_holdout,
                    "tests": suite.n_tests, "excitations": list(suite.excitations),
                    "severities": suite.severities, "seed": suite.seed, "jobs": jobs,
                    "sensors": sensors, "size_scatter": suite.size_scatter}
    if output is not None:
        output.write_text(json.dumps(out, indent=1))
    if json_out:
        render.print_json(out)
    else:
        for key, label in (("with_library", "with the model's library"),
                           ("model_free", "model-free")):
            m = out[key]
            if m is None:
                ui.out.print(f"{suite.model}: no signature library (build one with "
                             "'jointscope signatures build'); model-free only")
                continue
            m = {**m, "seconds": out["seconds"],
                 "suite": {"n_robots": suite.n_robots, "label": suite.model,
                           "variant": f", {label}"}}
            render.print_detection(m)
    first = out["with_library"] or out["model_free"]
    if not first["targets"]["all_met"]:
        raise typer.Exit(1)
