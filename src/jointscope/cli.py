"""Command-line interface (Typer). Thin: every command calls the library.

Errors a user can cause print one line on stderr and exit with code 2.
"""

from __future__ import annotations

import functools
import json
import logging
import sys
import tomllib
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from jointscope import __version__
from jointscope.errors import ConfigError, JointscopeError

app = typer.Typer(
    name="jointscope",
    help=(
        "Predictive maintenance of robot joint drives: FRFs from a programmed sine sweep, "
        "their Hilbert transform, and nonlinearity indicators that reveal friction and "
        "backlash.\n\nExamples:\n\n"
        "  jointscope demo\n\n"
        "  jointscope analyze test.h5 --json\n\n"
        "  jointscope analyze arm.dat --sample-rate 125 --set frf.nperseg=256\n\n"
        "  jointscope simulate examples/healthy.toml -o test.h5 --repeat 5\n\n"
        "  jointscope ingest week*.h5 --robot twin-1 && jointscope status\n\n"
        "  jointscope report --robot twin-1 -o twin-1.html\n\n"
        "  jointscope bench detection"
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
out = Console()
err = Console(stderr=True)
#: Set by the global --quiet: no progress bars and no informational lines (results, tables
#: and JSON still print; errors always do).
_state = {"quiet": False}


def _flag(*names: str, help: str) -> Any:
    """A boolean option. (Typer 0.29 prints "<bool>" beside every flag unless told not to.)"""
    return typer.Option(*names, help=help, metavar="")


JsonOption = Annotated[bool, _flag("--json", help="Print JSON for scripts.")]

DbOption = Annotated[
    str | None,
    typer.Option("--db", envvar="JOINTSCOPE_DB",
                 help="Database URL (default sqlite:///jointscope.db), e.g. "
                      "postgresql+psycopg://user@host/db."),
]


def _info(message: str) -> None:
    if not _state["quiet"]:
        out.print(message, markup=False, highlight=False, soft_wrap=True)


def _progress(*, hidden: bool):
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeRemainingColumn(), console=err, transient=True,
                    disable=hidden or _state["quiet"])


def _fail(message: str) -> None:
    err.print(f"error: {message}", markup=False, highlight=False, soft_wrap=True)
    raise typer.Exit(2)


def friendly_errors(fn):
    """Turn jointscope errors (and unreadable files) into one line and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except JointscopeError as exc:
            _fail(str(exc))
        except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
            _fail(f"{exc.strerror}: {exc.filename}")

    return wrapper


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["frf.nperseg=256", "hilbert.method=kao"]`` → ``{"frf.nperseg": 256, ...}``."""
    overrides: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        overrides[key.strip()] = _parse_value(value.strip())
    return overrides


def _load_plan(plan_file: Path | None, overrides: list[str] | None):
    from jointscope.plan import TestPlan

    plan = TestPlan.from_toml(plan_file) if plan_file else TestPlan()
    changes = parse_overrides(overrides)
    return plan.with_overrides(changes) if changes else plan


@app.callback()
def _root(
    verbose: Annotated[bool, _flag("--verbose", "-v",
                                          help="Log what is being done (to stderr).")] = False,
    quiet: Annotated[bool, _flag("--quiet", "-q", help="No progress bars, warnings "
                                        "or notes; results and errors only.")] = False,
) -> None:
    """Global options."""
    if quiet and verbose:
        raise typer.BadParameter("--quiet and --verbose exclude each other")
    _state["quiet"] = quiet
    level = logging.ERROR if quiet else logging.INFO if verbose else logging.WARNING
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s", stream=sys.stderr,
                        force=True)


@app.command()
def version(
    json_out: JsonOption = False,
) -> None:
    """Print the version."""
    if json_out:
        out.print_json(json.dumps({"version": __version__}))
    else:
        out.print(__version__)


def print_result_table(result, title: str) -> None:
    """Indicator table laid out like the thesis's Tables 4.5-4.9."""
    from jointscope.report.tables import fmt, summary_keys

    keys = summary_keys(next(iter(result.channels.values())).indicators)
    table = Table(title=title, title_justify="left")
    table.add_column("channel")
    table.add_column("coh", justify="right")
    for _, label in keys:
        table.add_column(label, justify="right")
    for name, ch in result.channels.items():
        cells = [name, f"{ch.mean_coherence:.2f}"]
        cells += [fmt(ch.indicators[k], 1 if "dB" in label else 3) for k, label in keys]
        table.add_row(*cells)
    out.print(table)


def _read_input(file: Path, sample_rate: float | None, roles: str | None,
                mapping_file: Path | None):
    """Read a recording (or FRFs) in any supported format, with the table/MCAP options."""
    from jointscope import io

    fmt = io.detect(file)
    options: dict[str, Any] = {}
    if fmt == "table":
        options["sample_rate"] = sample_rate
        if roles:
            options["roles"] = [r.strip() for r in roles.split(",")]
    elif fmt == "mcap":
        from jointscope.config import read_toml

        if mapping_file is None:
            raise ConfigError("a ROS 2 recording needs --mapping MAPPING.toml (channel = "
                              "{topic = ..., field = ...})")
        options["mapping"] = read_toml(mapping_file, "mapping")
        options["sample_rate"] = sample_rate
    elif sample_rate is not None or roles:
        raise ConfigError("--sample-rate and --roles apply to plain tables only")
    return io.read(file, format=fmt, **options)


@app.command()
@friendly_errors
def analyze(
    file: Annotated[Path, typer.Argument(help="Recording: .h5 (native) or a plain table.")],
    json_out: JsonOption = False,
    plan_file: Annotated[
        Path | None, typer.Option("--plan", help="Test plan TOML (default: thesis plan).")
    ] = None,
    overrides: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a plan key, e.g. --set frf.nperseg=256."),
    ] = None,
    sample_rate: Annotated[
        float | None, typer.Option("--sample-rate", help="Sample rate [Hz] of a plain table.")
    ] = None,
    roles: Annotated[
        str | None,
        typer.Option("--roles", help="Column roles of a table, e.g. excitation,response."),
    ] = None,
    excitation: Annotated[
        str | None, typer.Option("--excitation", help="Excitation channel if several.")
    ] = None,
    mapping_file: Annotated[
        Path | None,
        typer.Option("--mapping", help="ROS 2 MCAP: TOML of channel = {topic, field, ...}."),
    ] = None,
) -> None:
    """Analyse a recording: FRF, Hilbert transform and indicators per response channel.

    Reads native .h5, plain tables (with --sample-rate or a FILE.toml sidecar), UFF 58
    (.uff: time histories, or FRFs for the Hilbert check alone) and ROS 2 .mcap (with
    --mapping, a TOML table per channel: topic, field, index, role, quantity, unit).

    Prints a table (coherence, rms_ratio over the full band and 0-30 Hz, the 20·log10|H/G|
    extremes over 10-20 Hz, peak ratio and noncausal power ratio) and the warnings;
    --json prints {"channels": {NAME: {"indicators": {...}, "warnings": [...]}}, ...}.
    Examples:

      jointscope analyze test.h5

      jointscope analyze arm.dat --sample-rate 125 --set frf.nperseg=256 --json

      jointscope analyze shaker.uff

      jointscope analyze run.mcap --mapping ros_channels.toml
    """
    from jointscope.analysis import analyze as run

    plan = _load_plan(plan_file, overrides)
    obj = _read_input(file, sample_rate, roles, mapping_file)
    from jointscope.signal.frf import FRF

    if isinstance(obj, FRF):  # FRFs measured by other software: the Hilbert check alone
        _print_frf_check(file, obj, plan, json_out)
        return
    result = run(obj, plan, excitation=excitation)
    if json_out:
        out.print_json(json.dumps(result.to_dict()))
        return
    print_result_table(result, f"{file.name}: excitation {result.excitation}, "
                               f"df = {result.f[1]:.4g} Hz")
    if not _state["quiet"]:
        for w in list(result.warnings) + [w for c in result.channels.values()
                                          for w in c.warnings]:
            err.print(f"warning: {w}", markup=False, highlight=False)


@app.command()
@friendly_errors
def simulate(
    scenario_file: Annotated[Path, typer.Argument(help="Scenario TOML (see examples/).")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Recording to write (.h5).")],
    overrides: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a scenario key, e.g. --set faults.elbow_friction=0.5"),
    ] = None,
    repeat: Annotated[
        int, typer.Option("--repeat", min=1, help="Write N recordings with successive seeds.")
    ] = 1,
    json_out: JsonOption = False,
) -> None:
    """Simulate excitation tests on the digital twin of the two-link arm.

    Writes one native recording, or with --repeat N the files NAME_000.h5 … NAME_{N-1}.h5
    with seeds seed, seed+1, …. Example:

      jointscope simulate examples/elbow_friction.toml -o worn.h5 --set seed=3 --repeat 10
    """
    from jointscope import io
    from jointscope.sim.scenario import Scenario

    scenario = Scenario.from_toml(scenario_file)
    changes = parse_overrides(overrides)
    if changes:
        scenario = scenario.with_overrides(changes)
    if output.suffix.lower() not in (".h5", ".hdf5", ".jsr"):
        raise ConfigError(f"output must be a native recording (.h5), got {output.name}")
    paths = [output] if repeat == 1 else [
        output.with_name(f"{output.stem}_{i:03d}{output.suffix}") for i in range(repeat)]
    written = []
    with _progress(hidden=json_out or repeat == 1) as progress:
        task = progress.add_task("simulating", total=repeat)
        for i, path in enumerate(paths):
            recording = scenario.simulate(repeat_index=i)
            io.write(recording, path)
            written.append({"path": str(path), "seed": recording.metadata["seed"]})
            progress.advance(task)
    if json_out:
        out.print_json(json.dumps({"scenario": scenario.name, "recordings": written}))
    else:
        what = paths[0] if repeat == 1 else f"{paths[0]} … {paths[-1]}"
        _info(f"{scenario.name}: {repeat} test(s) of {scenario.test.excited} excitation "
              f"written to {what}")


@app.command()
@friendly_errors
def demo(
    out_dir: Annotated[Path, typer.Option("--out", help="Folder for the database.")] = Path(
        "jointscope-demo"),
    weeks: Annotated[int, typer.Option("--weeks", min=1, help="Weekly visits after the "
                                       "baseline.")] = 12,
    fault: Annotated[str, typer.Option("--fault", help="elbow_friction, shoulder_friction or "
                                       "elbow_backlash.")] = "elbow_friction",
    json_out: JsonOption = False,
    with_report: Annotated[bool, _flag("--report/--no-report", help="Write the robot "
                                              "report (report.html in --out).")] = True,
    model_free: Annotated[bool, _flag(
        "--model-free", help="Register the twin as a robot model without fault signatures: "
        "the joint then comes from the test that changed every sensor alike, and no kind is "
        "named (what any other robot gets).")] = False,
) -> None:
    """The maintenance workflow on the digital twin, end to end.

    Five healthy visits make the baselines; then a visit a week while the fault grows. A
    visit is two tests, shoulder-excited and elbow-excited. Every test is simulated,
    analysed, stored and assessed: condition level (O no defect, S repair at the earliest
    convenience, H failure soon, E shut down now), the located joint and the fault's kind
    (friction or backlash, from its change signature), and the projected time to the alarm
    limit. The database stays in --out for 'jointscope status',
    with an HTML report of the robot beside it. Examples:

      jointscope demo

      jointscope demo --fault elbow_backlash --weeks 8 --out backlash-demo

      jointscope demo --model-free --out model-free-demo
    """
    from rich.live import Live

    from jointscope.monitor.demo import GROWTH, run_demo

    if fault not in GROWTH:
        raise ConfigError(f"--fault must be one of {', '.join(GROWTH)}, got {fault!r}")
    unit = "rad" if fault == "elbow_backlash" else "N·m"
    how = ("; no fault signatures: located by the common factor" if model_free else "")
    table = Table(title=f"twin-1: {fault.replace('_', ' ')} growing weekly "
                        f"(baseline: 5 healthy visits{how})", title_justify="left")
    for col in ("week", f"fault [{unit}]", "level", "score", "located joint", "kind",
                "confidence", "days to alarm"):
        table.add_column(col, justify="right")

    def add_row(a: dict) -> None:
        to_alarm = a["to_alarm_days"]
        table.add_row(str(a["week"]), f"{a['fault_level']:.3g}", a["level"],
                      f"{a['score']:.1f}", a["located_joint"] or "—", a["fault_kind"] or "—",
                      f"{a['confidence']:.2f}" if a["located_joint"] else "—",
                      "—" if to_alarm is None else ("now" if to_alarm == 0 else f"{to_alarm:.0f}"))

    if json_out:
        rows = run_demo(out_dir, weeks=weeks, fault=fault, model_free=model_free)
        report = _demo_report(out_dir) if with_report else None
        out.print_json(json.dumps({"weeks": [{k: r[k] for k in (
            "week", "fault_level", "level", "score", "located_joint", "located_by",
            "fault_kind", "confidence", "to_alarm_days", "tests")} for r in rows],
            "database": str(out_dir / "jointscope.db"),
            "report": None if report is None else str(report)}))
        return
    if _state["quiet"]:
        rows = run_demo(out_dir, weeks=weeks, fault=fault, model_free=model_free)
        for r in rows:
            add_row(r)
        out.print(table)
    else:
        with Live(table, console=out, auto_refresh=False) as live:
            def on_week(a: dict) -> None:
                add_row(a)
                live.refresh()

            run_demo(out_dir, weeks=weeks, fault=fault, on_week=on_week,
                     model_free=model_free)
    report = _demo_report(out_dir) if with_report else None
    db_path = out_dir / "jointscope.db"
    _info("")
    _info(f"database: {db_path}   (jointscope status --db sqlite:///{db_path})")
    if report is not None:
        _info(f"report:   {report}   (open it in a browser)")


def _demo_report(out_dir: Path) -> Path | None:
    """The robot report of the demo database, if the report extra is installed."""
    try:
        from jointscope.report import html
    except ImportError:
        _info("no report written: it needs the 'report' extra (pip install 'jointscope[report]')")
        return None
    from jointscope.monitor.store import Store

    path = out_dir / "report.html"
    with Store(f"sqlite:///{out_dir / 'jointscope.db'}") as store:
        html.write(html.robot_report(store, "twin-1"), path)
    return path


@app.command()
@friendly_errors
def excitation(
    kind: Annotated[str, typer.Argument(help="sweep, stepped or noise.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Command table: .csv, .json "
                                         "or .npy.")],
    sample_rate: Annotated[float, typer.Option("--sample-rate", help="Controller rate [Hz].")
                           ] = 125.0,
    duration: Annotated[float, typer.Option("--duration", help="Sweep cycle or noise length "
                                            "[s].")] = 30.0,
    f_low: Annotated[float, typer.Option("--f-low", help="[Hz]")] = 0.0,
    f_high: Annotated[float, typer.Option("--f-high", help="[Hz]")] = 60.0,
    amplitude: Annotated[float, typer.Option("--amplitude", help="Peak (sweep, stepped) or "
                                             "RMS (noise) [V].")] = 0.5,
    mode: Annotated[str, typer.Option("--mode", help="Sweep: up or up-down.")] = "up-down",
    samples: Annotated[int, typer.Option("--samples", help="Length of the table.")] = 4250,
    steps: Annotated[int, typer.Option("--steps", help="Stepped sine: number of steps.")] = 20,
    dwell: Annotated[float, typer.Option("--dwell", help="Stepped sine: seconds per step.")
                     ] = 2.0,
    seed: Annotated[int, typer.Option("--seed", help="Noise: random seed.")] = 0,
    nperseg: Annotated[int, typer.Option("--nperseg", help="Block length the check assumes.")
                       ] = 512,
    json_out: Annotated[bool, _flag("--json", help="Print the check as JSON.")] = False,
) -> None:
    """Write the excitation table a robot controller plays, and check its spectrum.

    The check reports the excitation's PSD flatness over the band for the FRF block setup
    (thesis §5.2) and warns of drop-outs. Example:

      jointscope excitation sweep -o sweep.csv --f-high 60 --duration 30 --mode up-down
    """
    import numpy as np

    from jointscope.signal import band_noise, stepped_sine, sweep, sweep_check

    fs = sample_rate
    if kind == "sweep":
        x = sweep(fs, duration, f_low=f_low, f_high=f_high, amplitude=amplitude, mode=mode,
                  cycles=samples / fs / duration)
    elif kind == "stepped":
        freqs = np.linspace(max(f_low, f_high / steps), f_high, steps)
        x = stepped_sine(fs, freqs, dwell, amplitude=amplitude)
    elif kind == "noise":
        x = band_noise(fs, samples / fs, f_low=f_low, f_high=f_high, amplitude=amplitude,
                       rng=np.random.default_rng(seed))
    else:
        raise ConfigError(f"excitation kind must be sweep, stepped or noise, got {kind!r}")
    suffix = output.suffix.lower()
    t = np.arange(x.size) / fs
    if suffix == ".csv":
        np.savetxt(output, np.column_stack([t, x]), delimiter=",", header="t_s,command_V",
                   comments="", fmt="%.10g")
    elif suffix == ".json":
        output.write_text(json.dumps({"sample_rate": fs, "unit": "V", "kind": kind,
                                      "command": x.tolist()}))
    elif suffix == ".npy":
        np.save(output, x)
    else:
        raise ConfigError(f"output must end in .csv, .json or .npy, got {output.name}")
    noverlap = int(np.floor(0.2 * nperseg))
    band = (max(f_low, fs / nperseg), min(f_high, fs / 2))
    check = sweep_check(x, fs, nperseg, noverlap, band=band,
                        discard=0)
    report = {"file": str(output), "samples": int(x.size), "band_hz": list(check.band),
              "ripple_db": round(check.ripple_db, 2), "flatness": round(check.flatness, 3),
              "dropouts_hz": check.dropouts, "warnings": check.warnings}
    if json_out:
        out.print_json(json.dumps(report))
        return
    out.print(f"{kind}: {x.size} samples at {fs:g} Hz written to {output}; over "
              f"{check.band[0]:.3g}–{check.band[1]:.3g} Hz with {nperseg}-sample blocks: "
              f"ripple {check.ripple_db:.1f} dB, flatness {check.flatness:.2f}")
    for w in check.warnings:
        err.print(f"warning: {w}", markup=False, highlight=False)


db_app = typer.Typer(help="The maintenance database (SQLite file or PostgreSQL URL).",
                     no_args_is_help=True)
robot_app = typer.Typer(help="Robots known to the maintenance database.", no_args_is_help=True)
app.add_typer(db_app, name="db")
app.add_typer(robot_app, name="robot")




def _store(db: str | None):
    try:
        from jointscope.monitor.store import Store
    except ImportError as exc:
        raise ConfigError(f"the database needs the 'db' extra ({exc.name} missing): "
                          "pip install 'jointscope[db]'") from None
    return Store(db)


@db_app.command("upgrade")
@friendly_errors
def db_upgrade(
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Create the database or migrate it to this version's schema.

    Safe to run again: an up-to-date database is left as it is. Example:

      jointscope db upgrade --db postgresql+psycopg://postgres@127.0.0.1/maintenance
    """
    store = _store(db)
    revision = store.upgrade()
    if json_out:
        out.print_json(json.dumps({"url": store.url, "revision": revision}))
    else:
        _info(f"{store.url}: schema at revision {revision}")


@robot_app.command("add")
@friendly_errors
def robot_add(
    spec_file: Annotated[Path, typer.Argument(help="Robot spec TOML (see examples/).")],
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Register a robot: joints in chain order, sensors on the links.

      jointscope robot add examples/robot_twin.toml
    """
    from jointscope.robot import RobotSpec

    spec = RobotSpec.from_toml(spec_file)
    _store(db).add_robot(spec)
    if json_out:
        out.print_json(json.dumps(spec.to_dict()))
    else:
        _info(f"robot {spec.id}: {len(spec.joints)} joints, sensors "
              f"{', '.join(s.name for s in spec.sensors_in_chain_order())}")


@robot_app.command("list")
@friendly_errors
def robot_list(
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """The registered robots with their joints, sensors and number of tests."""
    store = _store(db)
    rows = []
    for rid in store.robot_ids():
        spec = store.robot(rid)
        rows.append({"id": rid, "model": spec.model, "joints": spec.joint_names,
                     "sensors": [s.name for s in spec.sensors_in_chain_order()],
                     "tests": len(store.tests(rid))})
    if json_out:
        out.print_json(json.dumps({"robots": rows}))
        return
    table = Table(title="robots", title_justify="left")
    for col in ("id", "model", "joints", "sensors", "tests"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["id"], r["model"], " → ".join(r["joints"]), ", ".join(r["sensors"]),
                      str(r["tests"]))
    out.print(table)


@app.command()
@friendly_errors
def ingest(
    files: Annotated[list[Path], typer.Argument(help="Recordings to analyse and store.")],
    robot: Annotated[str, typer.Option("--robot", help="Robot id.")],
    plan_file: Annotated[Path | None, typer.Option("--plan", help="Test plan TOML.")] = None,
    new_config: Annotated[
        bool, typer.Option("--new-config", help="Accept a test configuration that has no "
                           "baseline yet (its healthy tests).")
    ] = False,
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Analyse recordings, store them (each in one transaction) and assess them.

    With a baseline for the test configuration, each test gets its condition level and
    located joint. A file that fails (unknown sensor, duplicate, corrupt) is reported and
    stores nothing; the others are stored. Exit code 2 if any failed. Examples:

      jointscope ingest healthy_*.h5 --robot twin-1 --new-config

      jointscope ingest week07.h5 --robot twin-1 --db postgresql+psycopg://host/maint
    """
    from jointscope.errors import JointscopeError
    from jointscope.monitor.store import ingest_file
    from jointscope.plan import TestPlan

    store = _store(db)
    store.robot(robot)
    plan = TestPlan.from_toml(plan_file) if plan_file else None
    done, failed = [], []
    with _progress(hidden=json_out or len(files) < 2) as progress:
        task = progress.add_task("ingesting", total=len(files))
        for path in files:
            try:
                test_id = ingest_file(store, robot, path, plan, new_config=new_config)
                assessment = store.assess(test_id)
                done.append({"file": str(path), "test": test_id,
                             "level": None if assessment is None else assessment.level,
                             "located_joint": None if assessment is None
                             else assessment.located_joint,
                             "fault_kind": None if assessment is None
                             else assessment.fault_kind,
                             "score": None if assessment is None else assessment.score})
            except JointscopeError as exc:
                failed.append({"file": str(path), "error": str(exc)})
            progress.advance(task)
    if json_out:
        out.print_json(json.dumps({"stored": done, "failed": failed}))
    else:
        for d in done:
            lvl = "no baseline yet" if d["level"] is None else f"level {d['level']}"
            where = f", located at the {d['located_joint']}" if d["located_joint"] else ""
            if d["fault_kind"]:
                where += f" (looks like {d['fault_kind']})"
            out.print(f"{d['file']}: stored as test {d['test']} of {robot}: {lvl}{where}")
        for f in failed:
            err.print(f"error: {f['file']}: {f['error']}", markup=False, highlight=False)
    if failed:
        raise typer.Exit(2)


baseline_app = typer.Typer(help="Baselines: a robot's healthy state.", no_args_is_help=True)
app.add_typer(baseline_app, name="baseline")


@baseline_app.command("set")
@friendly_errors
def baseline_set(
    robot: Annotated[str, typer.Argument(help="Robot id.")],
    last: Annotated[int, typer.Option("--last", min=2, help="Use the last N tests.")] = 5,
    tests: Annotated[
        str | None, typer.Option("--tests", help="Comma-separated test ids instead.")
    ] = None,
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Make the baseline from healthy tests of one configuration (default: the last 5).

      jointscope baseline set twin-1 --last 5

      jointscope baseline set twin-1 --tests 3,4,5,6,7
    """
    try:
        ids = [int(t) for t in tests.split(",")] if tests else None
    except ValueError:
        raise ConfigError(f"--tests expects comma-separated test ids, got {tests!r}") from None
    store = _store(db)
    bid = store.set_baseline(robot, ids, last=last)
    if json_out:
        out.print_json(json.dumps({"robot": robot, "baseline": bid}))
    else:
        _info(f"baseline {bid} of {robot} set")


@app.command()
@friendly_errors
def status(
    robot: Annotated[str | None, typer.Argument(help="Robot id (default: all).")] = None,
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Condition of each robot and excited joint: level, located joint and fault kind, worst
    sensor and its worst indicator, projected days to alarm.

      jointscope status

      jointscope status twin-1 --json
    """
    rows = _store(db).status(robot)
    if json_out:
        out.print_json(json.dumps({"robots": rows}))
        return
    table = Table(title="condition", title_justify="left",
                  caption="O no defect · S repair at the earliest convenience · "
                          "H failure soon · E shut down now", caption_justify="left")
    for col in ("robot", "excited", "test", "level", "joint", "kind", "worst sensor, indicator",
                "alarm in"):
        table.add_column(col, overflow="fold")
    for r in rows:
        if r["level"] is None:
            table.add_row(r["robot"], "", "", "—", "no baseline yet", "", "", "")
            continue
        t = r["to_alarm_days"]
        table.add_row(r["robot"], r["excited_joint"], str(r["test"]), r["level"],
                      r["located_joint"] or "—",
                      r["fault_kind"] or ("no known fault" if r["unrecognised_change"]
                                          else "—"),
                      r["worst_sensor"] + (f" {r['worst_indicator']}" if r["worst_indicator"]
                                           else ""),
                      "—" if t is None else ("now" if t == 0 else f"{t:.0f} d"))
    out.print(table)


@app.command()
@friendly_errors
def history(
    robot: Annotated[str, typer.Argument(help="Robot id.")],
    sensor: Annotated[str, typer.Option("--sensor", help="Sensor name, e.g. C.")],
    indicator: Annotated[
        str, typer.Option("--indicator", help="Indicator key, e.g. rms_ratio:0-30.")
    ] = "rms_ratio:0-30",
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """One indicator at one sensor over the robot's tests, with its z-score against each
    test's baseline and the trend of |z| towards the alert and alarm limits.

      jointscope history twin-1 --sensor C --indicator rms_ratio:0-30

      jointscope history twin-1 --sensor A --indicator npr:full --json
    """
    store = _store(db)
    rows = store.indicator_history(robot, sensor, indicator)
    tr = store.indicator_trend(robot, sensor, indicator)
    if json_out:
        out.print_json(json.dumps({"robot": robot, "sensor": sensor, "indicator": indicator,
                                   "tests": rows, "trend": tr}))
        return
    table = Table(title=f"{robot} · {sensor} · {indicator}", title_justify="left")
    for col in ("test", "recorded", "excited", "value", "z"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(str(r["test"]), r["recorded_at"][:16].replace("T", " "),
                      r["excited_joint"], "—" if r["value"] is None else f"{r['value']:.4f}",
                      "—" if r["z"] is None else f"{r['z']:+.1f}")
    if tr is not None:
        days = tr["to_alarm_days"]
        table.caption = (f"|z| trend over the last {min(tr['tests'], 5)} tests of this "
                         f"configuration: {tr['slope_per_day']:+.3f}/day; alarm "
                         + ("reached" if days == 0 else "not approached" if days is None
                            else f"in {days:.0f} days"))
    out.print(table)


@app.command()
@friendly_errors
def report(
    target: Annotated[
        str | None, typer.Argument(help="A stored test id, or a recording file to analyse.")
    ] = None,
    output: Annotated[Path, typer.Option("--output", "-o", help="HTML file to write.")] = Path(
        "report.html"),
    robot: Annotated[
        str | None, typer.Option("--robot", help="Report on a robot instead: every test "
                                 "configuration's condition, trend and history.")
    ] = None,
    db: DbOption = None,
    plan_file: Annotated[
        Path | None, typer.Option("--plan", help="Test plan TOML for a FILE.")] = None,
    overrides: Annotated[
        list[str] | None, typer.Option("--set", help="Override a plan key (for a FILE).")
    ] = None,
    sample_rate: Annotated[
        float | None, typer.Option("--sample-rate", help="Sample rate [Hz] of a plain table.")
    ] = None,
    roles: Annotated[
        str | None, typer.Option("--roles", help="Column roles of a table.")] = None,
    mapping_file: Annotated[
        Path | None, typer.Option("--mapping", help="ROS 2 MCAP channel mapping TOML.")
    ] = None,
    json_out: JsonOption = False,
) -> None:
    """Write a self-contained HTML report (figures inline; opens with no network).

    For a stored test: its condition level, located joint, time to alarm, warnings, the
    chain coloured by change, the score trend, indicator tables laid out like the thesis's
    Tables 4.5-4.9, and per sensor the FRF/HTF, |H/G|, baseline and Nyquist figures. For a
    recording file: the same analysis without a baseline; for a file of FRFs (UFF 58 from a
    shaker test suite): their Hilbert-transform check. For --robot: every configuration's latest
    condition, trend with limits and projection, and history. Examples:

      jointscope report 42 -o test42.html

      jointscope report week07.h5 -o week07.html

      jointscope report --robot twin-1 -o twin-1.html
    """
    try:
        from jointscope.report import html
    except ImportError as exc:
        raise ConfigError(f"reports need the 'report' extra ({exc.name} missing): "
                          "pip install 'jointscope[report]'") from None
    if (target is None) == (robot is None):
        raise ConfigError("give either a TARGET (test id or file) or --robot ID")
    if robot is not None:
        with _store(db) as store:
            text = html.robot_report(store, robot)
        what = f"robot {robot}"
    elif Path(target).exists():
        from jointscope.analysis import analyze as run
        from jointscope.signal.frf import FRF

        obj = _read_input(Path(target), sample_rate, roles, mapping_file)
        plan = _load_plan(plan_file, overrides)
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
        out.print_json(json.dumps({"report": str(output), "of": what, "bytes": size}))
    else:
        _info(f"report of {what} written to {output} ({size / 1e6:.1f} MB)")


bench_app = typer.Typer(help="Benchmarks of the method on the digital twin.",
                        no_args_is_help=True)
app.add_typer(bench_app, name="bench")


@bench_app.command("detection")
@friendly_errors
def bench_detection(
    reduced: Annotated[bool, _flag("--reduced", help="3 robots, 2 held-out healthy "
                                          "visits each (about 15 s; what CI runs).")] = False,
    robots: Annotated[int | None, typer.Option("--robots", min=2, help="Robots in the fleet "
                                               "(default 12).")] = None,
    posture: Annotated[float, typer.Option("--posture", help="Elbow angle [deg] of every "
                                           "test (the signatures are made at 0).")] = 0.0,
    excited: Annotated[str, typer.Option("--excited", help="Excited joints of a visit, "
                                         "comma-separated.")] = "shoulder,elbow",
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Write the metrics as "
                                                "JSON to this file.")] = None,
    model_free: Annotated[bool, _flag(
        "--model-free", help="Register the robots under a model without fault signatures: "
        "localisation by the common factor and the chain rule, no kind.")] = False,
    json_out: JsonOption = False,
) -> None:
    """Detection quality: a fleet of twin robots with friction and backlash at three
    severities, through ingest and assessment.

    Per fault type and severity: AUROC of the score against held-out healthy visits,
    detection at the alert limit, localisation, friction-versus-backlash classification,
    Spearman of score with severity — and the thesis's method (rms_ratio at location A
    against its baseline mean + 3σ) beside it. Exit code 1 if a target is missed. Examples:

      jointscope bench detection

      jointscope bench detection --reduced --json

      jointscope bench detection --model-free --excited shoulder
    """
    import dataclasses
    import time

    from jointscope.bench.detection import Suite, metrics, run

    suite = Suite.reduced() if reduced else Suite()
    if robots is not None:
        suite = dataclasses.replace(suite, n_robots=robots)
    if posture:
        suite = dataclasses.replace(suite, posture=posture)
    joints = tuple(j.strip() for j in excited.split(",") if j.strip())
    if not joints or any(j not in ("shoulder", "elbow") for j in joints):
        raise ConfigError(f"--excited takes shoulder and/or elbow, got {excited!r}")
    suite = dataclasses.replace(suite, excitations=joints, model_free=model_free)
    start = time.perf_counter()
    with _progress(hidden=json_out) as progress:
        task = progress.add_task("simulating, ingesting, assessing", total=suite.n_tests)
        rows = run(suite, on_test=lambda done, total: progress.update(task, completed=done))
    m = metrics(rows)
    m["seconds"] = time.perf_counter() - start
    m["suite"] = {k: v for k, v in dataclasses.asdict(suite).items() if k != "severities"}
    m["suite"]["severities"] = {k: dict(v) for k, v in suite.severities.items()}
    if output is not None:
        output.write_text(json.dumps(m, indent=1))
    if json_out:
        out.print_json(json.dumps(m))
    else:
        _print_detection(m)
    if not m["targets"]["all_met"]:
        raise typer.Exit(1)


def _print_detection(m: dict) -> None:
    h = m["healthy"]
    table = Table(title=f"detection on {m['suite']['n_robots']} twin robots "
                        f"({m['seconds']:.0f} s); alert limit {m['alert']:g}",
                  title_justify="left")
    for col in ("fault", "severity", "AUROC", "detected", "located", "kind",
                "common factor: located, of detected", "thesis: AUROC, det., loc."):
        table.add_column(col, justify="right")
    short = {"shoulder_friction": "shoulder friction", "elbow_friction": "elbow friction",
             "elbow_backlash": "elbow backlash"}

    def pct(v):
        return "—" if v is None else f"{100 * v:.0f} %"

    for fault, entry in m["faults"].items():
        for sev in ("low", "moderate", "high"):
            e = entry.get(sev)
            if e is None:
                continue
            t = e["thesis"]
            table.add_row(short.get(fault, fault), sev, f"{e['auroc']:.3f}",
                          pct(e["detection"]), pct(e["localisation"]),
                          pct(e["classification"]) if e["classification"] is not None
                          else "n/a",
                          f"{pct(e.get('localisation_common'))}, "
                          f"{pct(e.get('localisation_common_detected'))}",
                          "—" if t is None else
                          f"{t['auroc']:.2f}, {pct(t['detection'])}, {pct(t['localisation'])}")
    out.print(table)
    out.print(f"healthy visits: {h['sessions']}, false alarms {pct(h['false_alarm_rate'])} "
              f"(95 % upper bound {100 * h['false_alarm_rate_upper95']:.1f} %) "
              f"(thesis method {pct(h['thesis_false_alarm_rate'])}), score median "
              f"{h['score_median']:.2f}, max {h['score_max']:.2f}")
    for fault, entry in m["faults"].items():
        sp = entry["spearman"]
        thesis = sp["thesis_per_robot_mean"]
        out.print(f"{fault}: Spearman per robot {sp['per_robot_mean']:.2f} (thesis "
                  f"{'—' if thesis is None else f'{thesis:.2f}'}), pooled {sp['pooled']:.3f}")
    for name, c in m.get("changes", {}).items():
        out.print(f"{name.replace('_', ' ')} (not a joint fault): alerted {pct(c['alerted'])}, "
                  f"named a joint fault {pct(c['named_a_joint_fault'])} ("
                  + ("" if c["similarity_max"] is None
                     else f"best similarity {c['similarity_max']:.2f}; ")
                  + f"by the common factor {pct(c.get('named_a_joint_common'))})")
    missed = [k for k, v in m["targets"]["checks"].items() if not v]
    out.print("targets: all met" if not missed else f"targets missed: {', '.join(missed)}")


def _print_frf_check(file: Path, frf, plan, json_out: bool) -> None:
    import numpy as np

    from jointscope.analysis import hilbert_check

    batch = hilbert_check(frf, plan)
    n = 1 if np.ndim(frf.values) == 1 else np.shape(frf.values)[0]
    names = [f"frf{i}" for i in range(n)]

    def value(key: str, i: int) -> float | None:
        v = float(np.atleast_1d(batch.indicators[key])[i])
        return v if np.isfinite(v) else None

    if json_out:
        out.print_json(json.dumps({"source": str(file), "form": frf.form,
                                   "df": float(frf.f[1] - frf.f[0]),
                                   "channels": {nm: {"indicators": {k: value(k, i) for k in
                                                                    batch.indicators},
                                                     "warnings": []}
                                                for i, nm in enumerate(names)}}))
        return
    table = Table(title=f"{file.name}: Hilbert check of {n} FRF(s), {frf.form}, "
                        f"{frf.f.size} lines to {frf.f[-1]:g} Hz", title_justify="left")
    table.add_column("FRF")
    from jointscope.report.tables import fmt, summary_keys

    keys = summary_keys(batch.indicators)
    for _, label in keys:
        table.add_column(label, justify="right")
    for i, nm in enumerate(names):
        table.add_row(nm, *(fmt(value(k, i), 1 if "dB" in label else 3) for k, label in keys))
    out.print(table)


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
