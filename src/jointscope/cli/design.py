"""Test design and signature libraries for a robot model: ``jointscope plan design`` and
``jointscope signatures build`` (registered by :func:`register`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from jointscope.cli import render
from jointscope.cli.common import JsonOption, _flag, _info, _progress, add_command, new_app
from jointscope.errors import ConfigError
from jointscope.files import write_atomically


def register(app: typer.Typer) -> None:
    plan_app = new_app(help="Test plans: design one from the robot's twin.")
    add_command(plan_app, plan_design, "design")
    app.add_typer(plan_app, name="plan")
    sig_app = new_app(help="Fault-signature libraries of robot models (friction vs backlash, "
                      "which joint).")
    add_command(sig_app, signatures_build, "build")
    app.add_typer(sig_app, name="signatures")


def _posture(text: str | None) -> list[float] | None:
    """'0,-30,60' → [0.0, -30.0, 60.0]."""
    if text is None:
        return None
    try:
        return [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise ConfigError(f"--posture takes joint angles in degrees separated by commas, "
                          f"got {text!r}") from None


def load_design_test(spec: Path, joint: str, posture: list[float] | None,
                     sample_rate: float):
    """The linear test of a robot spec: a serial robot if its drive file is beside it, the
    two-link twin for a spec of model 'twin-2link'."""
    from jointscope.robot import RobotSpec
    from jointscope.sim import design
    from jointscope.sim.twin import TWIN_MODEL
    from jointscope.sim.urdf import drives_path, load_robot

    if not spec.exists():
        raise ConfigError(f"no robot spec {spec}")
    if drives_path(spec).exists():
        robot = load_robot(spec)
        if posture is not None and len(posture) != robot.chain.n:
            raise ConfigError(f"--posture needs {robot.chain.n} angles (one per joint: "
                              f"{', '.join(robot.joint_names)}), got {len(posture)}")
        return design.serial_test(robot, robot.joint_names[robot.joint_index(joint)],
                                  posture, sample_rate)
    rs = RobotSpec.from_toml(spec)
    if rs.model != TWIN_MODEL:
        raise ConfigError(f"{spec}: no drive file {drives_path(spec).name} beside it (write "
                          "both with 'jointscope robot init --urdf'), and its model is not "
                          f"the built-in twin {TWIN_MODEL!r}")
    if joint not in rs.joint_names:
        raise ConfigError(f"robot {rs.id!r} has no joint {joint!r}; joints are "
                          f"{', '.join(rs.joint_names)}")
    if posture is not None and len(posture) != 1:
        raise ConfigError("--posture of the two-link twin is one angle: the elbow's [deg]")
    return design.twin_test(joint, posture[0] if posture else 0.0, sample_rate=sample_rate)


def plan_design(
    spec: Annotated[Path, typer.Argument(help="Robot spec (TOML) with its drive file beside "
                                         "it, as 'jointscope robot init' writes them, or "
                                         "the two-link twin's spec.", metavar="SPEC")],
    joint: Annotated[str, typer.Option("--joint", help="The joint to excite.",
                                       metavar="NAME")],
    posture: Annotated[str | None, typer.Option(
        "--posture", help="Joint angles in degrees, comma-separated, base to tip (default: the "
        "drive file's reference posture; the two-link twin: the elbow angle).",
        metavar="DEGS")] = None,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", help="Plan to write (default: SPEC's folder, "
        "<spec>.<joint>.plan.toml).", metavar="PLAN.toml")] = None,
    samples: Annotated[int, typer.Option("--samples", min=256, help="Record length in "
                                         "samples.")] = 4250,
    sample_rate: Annotated[float, typer.Option("--sample-rate", help="Control and sampling "
                                               "rate in Hz.")] = 125.0,
    force: Annotated[bool, _flag("--force", help="Overwrite an existing plan.")] = False,
    json_out: JsonOption = False,
) -> None:
    """Design a test plan for one joint from the robot's twin, and say why.

    From the twin's linear model at the posture: the resonances each sensor sees; a sweep
    band that covers them (0 Hz to 1.25 × the highest, at most the Nyquist limit); the
    largest sweep amplitude that keeps every motor torque (with the gravity torque it
    carries), the joint's speed and range and the sensors' A/D within their share of the
    limit; the block length that resolves the narrowest resonance without sweep-check
    drop-outs; and the coherence a linear robot would give. Also whether each gear's load
    reverses (else a backlash there cannot show). Writes the plan TOML that 'jointscope
    analyze --plan' reads. Examples:

      jointscope plan design examples/robots/ur5.toml --joint elbow_joint

      jointscope plan design panda.toml --joint panda_joint4 --posture 0,0,0,-90,0,90,45

      jointscope plan design examples/robot_twin.toml --joint elbow --json
    """
    from jointscope.sim.design import design, write_plan

    if not sample_rate > 0:
        raise ConfigError(f"--sample-rate must be positive, got {sample_rate:g}")
    test = load_design_test(spec, joint, _posture(posture), sample_rate)
    d = design(test, n_samples=samples)
    path = output or spec.with_name(f"{spec.stem}.{d.joint}.plan.toml")
    if path.exists() and not force:
        raise ConfigError(f"{path} exists: give --force to overwrite it")
    write_plan(d, path)
    if json_out:
        render.print_json({"plan_file": str(path), **d.to_dict()})
        return
    render.print_design(d)
    _info(f"plan written to {path}")


def signatures_build(
    spec: Annotated[Path, typer.Argument(help="Robot spec (TOML) with its drive file beside "
                                         "it.", metavar="SPEC")],
    robots: Annotated[int, typer.Option("--robots", min=1, help="Robots in the simulated "
                                        "training fleet (12: the UR5's shipped library, 8: "
                                        "the Panda's; fewer build faster and classify and "
                                        "size less surely).")] = 8,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Worker processes.")] = 1,
    posture: Annotated[str | None, typer.Option(
        "--posture", help="Joint angles in degrees of every test, comma-separated (default: the "
        "drive file's reference posture). Test the real robots at the same posture.",
        metavar="DEGS")] = None,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", help="Library file (default: <model>.signatures.npz beside SPEC).",
        metavar="FILE")] = None,
    joints: Annotated[str | None, typer.Option(
        "--joints", help="Only these joints, comma-separated: excited in each visit and "
        "given faults (default: every joint).", metavar="NAMES")] = None,
    sensors: Annotated[str, typer.Option(
        "--sensors", help="Response sensors of the fleet's tests: 'accelerometers' (the "
        "spec's), 'controller' (every joint's encoder, velocity and motor effort: for robots "
        "tested without added sensors) or 'both'.", metavar="SET")] = "accelerometers",
    size_scatter: Annotated[float, typer.Option(
        "--size-scatter", min=0.0, max=1.0, help="Scatter each training fault's size around "
        "its severity's (relative σ, log-normal), so that the size relations and their 90 % "
        "intervals are fitted on continuous sizes; 0: the severities' sizes exactly.",
        metavar="SIGMA")] = 0.2,  # monitor.quantify.TRAINING_SIZE_SCATTER (tested)
    install: Annotated[bool, _flag("--install", help="Also copy it to the user's library "
                                   "folder, which the engine always searches.")] = False,
    force: Annotated[bool, _flag("--force", help="Overwrite an existing library.")] = False,
    json_out: JsonOption = False,
) -> None:
    """Build a robot model's fault-signature library from a simulated fleet of its twin.

    Simulates ROBOTS scattered robots of the model (drive parameters ±5 %, sensor noise,
    amplitude jitter), each with 5 healthy visits for its baselines and, at every joint,
    added friction (2.5, 5, 10 % of the rated torque) and backlash (0.25, 0.5, 1 × a
    3 arcmin gear; each visit's size scattered around its severity's by --size-scatter)
    — a visit excites every joint with the plan 'jointscope plan design'
    makes for it — and keeps each fault's change pattern, per class and severity, in the
    library the engine classifies with (which joint, friction or backlash). The library
    also carries each fault's size relation (added friction in N·m, backlash gap in
    arcmin, with a 90 % interval), fitted on the same visits, and its recognition
    threshold: each robot is also simulated with a heavier tool and a heavier middle link
    (changes, not joint faults), and a change is taken for a fault only from a similarity
    above the closest they came (+0.1). Written as
    <model>.signatures.npz beside SPEC (<model>.controller.signatures.npz for --sensors
    controller); the engine finds it in
    the folders of $JOINTSCOPE_SIGNATURES and in the user's library folder (--install) and
    gives a robot, of its model's libraries whose sensors it has, the accelerometers' before
    the controller's. A 6-axis model with 8 robots: about 2300 tests, 10 minutes on 2
    cores. Examples:

      jointscope signatures build examples/robots/ur5.toml --posture 0,-90,0,-90,0,0 -j 2

      jointscope signatures build ur5.toml --sensors controller --posture 0,-90,0,-90,0,0

      jointscope signatures build panda.toml --robots 2 --install
    """
    import shutil
    import time

    from jointscope.monitor.signatures import (
        LIBRARY_PATH_ENV,
        SENSOR_SETS,
        library_file_name,
        train_library,
        user_library_dir,
    )
    from jointscope.sim.serial_fleet import SerialSuite
    from jointscope.sim.urdf import drives_path

    if not spec.exists():
        raise ConfigError(f"no robot spec {spec}")
    if not drives_path(spec).exists():
        raise ConfigError(f"{spec}: no drive file {drives_path(spec).name} beside it (write "
                          "both with 'jointscope robot init --urdf')")
    if sensors not in SENSOR_SETS:
        raise ConfigError(f"--sensors must be one of {', '.join(SENSOR_SETS)}, got "
                          f"{sensors!r}")
    angles = _posture(posture)
    chosen = tuple(j.strip() for j in joints.split(",") if j.strip()) if joints else ()
    suite = SerialSuite(str(spec), posture_deg=None if angles is None else tuple(angles),
                        n_robots=robots, n_holdout=0, seed=TRAINING_SEED,
                        excitations=chosen, fault_joints=chosen, response_set=sensors,
                        size_scatter=size_scatter)
    path = output or spec.with_name(library_file_name(suite.model, sensors))
    if path.exists() and not force:
        raise ConfigError(f"{path} exists: give --force to overwrite it")
    for joint in suite.excitations:
        suite.plan(joint)  # a posture the design refuses fails here, before the fleet
    start = time.perf_counter()
    total = suite.n_tests + suite.changes_only().n_tests
    with _progress(hidden=json_out) as progress:
        task = progress.add_task(f"simulating the {suite.model} fleet", total=total)
        lib = train_library(suite, workers=jobs, sizes=True, recognition=True,
                            on_test=lambda done, _: progress.update(task, completed=done))
    seconds = time.perf_counter() - start
    write_atomically(path, lib.to_bytes())
    installed = None
    if install:
        folder = user_library_dir()
        folder.mkdir(parents=True, exist_ok=True)
        installed = folder / library_file_name(suite.model, sensors)
        shutil.copyfile(path, installed)
    if json_out:
        render.print_json({"library": str(path), "installed": None if installed is None
                           else str(installed), "model": lib.model, "tests": total,
                           "robots": robots, "jobs": jobs, "seconds": round(seconds, 1),
                           "recognised": lib.recognised,
                           "classes": list(lib.faults), "sessions_per_class": lib.n_sessions,
                           "excitations": list(lib.excitations), "sensors": list(lib.sensors),
                           "sensor_set": sensors, "size_scatter": size_scatter,
                           "size_relations": 0 if lib.sizes is None else len(lib.sizes.relations),
                           "posture_deg": None if angles is None else angles})
        return
    _info(f"{lib.model}: {len(lib.faults)} fault classes from {lib.n_sessions} visits each "
          f"({total} tests in {seconds:.0f} s on {jobs} "
          f"{'process' if jobs == 1 else 'processes'}); a change is taken for one of them "
          f"from a similarity of {lib.recognised:.2f} (its non-fault changes stay below); "
          f"written to {path}")
    where = str(installed) if installed else (
        f"set {LIBRARY_PATH_ENV}={path.parent.resolve()} for the engine to use it (or "
        "--install)")
    _info(f"the engine finds it for model {lib.model!r}: {where}")


#: Seed of the training fleets (disjoint from the detection benchmark's robots and noise).
TRAINING_SEED = 777
