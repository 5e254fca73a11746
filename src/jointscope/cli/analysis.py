"""The commands on single tests: analyze a recording, simulate one on the twin, write the
excitation a controller plays."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from jointscope.cli import render
from jointscope.cli.common import (
    JsonOption,
    MappingOption,
    PlanOption,
    SampleRateOption,
    SetOption,
    _flag,
    _info,
    _load_plan,
    _progress,
    _read_input,
    add_command,
    logs_held,
    note,
    warn,
)
from jointscope.config import parse_overrides
from jointscope.errors import ConfigError
from jointscope.files import write_atomically


def register(app: typer.Typer) -> None:
    """Add this group's commands to the root app."""
    add_command(app, analyze)
    add_command(app, simulate)
    add_command(app, excitation)


def analyze(
    file: Annotated[Path, typer.Argument(help="Recording: .h5 (native) or a plain table.")],
    json_out: JsonOption = False,
    plan_file: PlanOption = None,
    overrides: SetOption = None,
    sample_rate: SampleRateOption = None,
    roles: Annotated[
        str | None,
        typer.Option("--roles", help="Roles of a table's columns or a UFF file's time "
                                     "records, e.g. excitation,response."),
    ] = None,
    excitation: Annotated[
        str | None, typer.Option("--excitation", help="Excitation channel if several.")
    ] = None,
    mapping_file: MappingOption = None,
) -> None:
    """Analyse a recording: FRF, Hilbert transform and indicators per response channel.

    Reads native .h5, plain tables (with --sample-rate, a FILE.toml sidecar, or the
    sample_rate of the --plan), UFF 58 (.uff: time histories, their roles with --roles, or
    FRFs for the Hilbert check alone, over the plan's bands that fit their range) and ROS 2
    .mcap (with --mapping, a TOML table per channel: topic, field, index, role, quantity,
    unit).

    Prints a table (coherence, rms_ratio over the full band and 0-30 Hz, the 20·log10|H/G|
    extremes over 10-20 Hz, peak ratio, noncausal power ratio and the lines each band's
    indicators used: those with coherence of at least hilbert.min_line_coherence) and the
    warnings; --json prints {"channels": {NAME: {"indicators": {...}, "n_lines": {...},
    "warnings": [...]}}, ...}. Examples:

      jointscope analyze test.h5

      jointscope analyze arm.dat --sample-rate 125 --set frf.nperseg=256 --json

      jointscope analyze arm.dat --plan arm-plan.toml

      jointscope analyze shaker.uff

      jointscope analyze run.mcap --mapping ros_channels.toml
    """
    from jointscope.analysis import analyze as run
    from jointscope.signal.frf import FRF

    plan = _load_plan(plan_file, overrides)
    obj = _read_input(file, sample_rate, roles, mapping_file,
                      plan=plan if plan_file is not None else None)
    if isinstance(obj, FRF):  # FRFs measured by other software: the Hilbert check alone
        check = _frf_check(file, obj, plan)
        if list(check["bands"]) != list(plan.bands):
            note(f"the plan's bands {', '.join(b for b in plan.bands if b not in check['bands'])}"
                 f" do not fit the FRF's lines to {obj.f[-1]:.4g} Hz: left out (choose bands "
                 "with --set 'bands={name=[low, high]}')")
        if json_out:
            render.print_json(check)
            return
        render.print_frf_check(file.name, obj, check["channels"],
                               threshold=plan.hilbert.min_line_coherence)
        for w in dict.fromkeys([*check["warnings"], *(w for c in check["channels"].values()
                                                     for w in c["warnings"])]):
            warn(w)
        return
    with logs_held() as printed:
        result = run(obj, plan, excitation=excitation)
        warnings = [*result.warnings, *(w for c in result.channels.values() for w in c.warnings)]
        if not json_out:
            printed.update(warnings)  # printed below, so not logged as well (with -v)
    if json_out:
        render.print_json(result.to_dict())
        return
    render.print_result_table(result, f"{file.name}: excitation {result.excitation}, "
                                      f"df = {result.f[1]:.4g} Hz")
    for w in warnings:
        warn(w)


def _frf_check(file: Path, frf, plan) -> dict[str, Any]:
    """The Hilbert check of FRFs read from a file, as ``analyze --json`` prints it: per FRF
    its mean coherence (None if the file has none), indicators, lines used per band and
    warnings; the warnings that hold for all of them; the bands used."""
    import numpy as np

    from jointscope.analysis import coherence_warning, hilbert_check

    batch = hilbert_check(frf, plan)
    n = 1 if np.ndim(frf.values) == 1 else np.shape(frf.values)[0]
    coherence = None if frf.coherence is None else np.atleast_2d(frf.coherence)
    valid = np.atleast_2d(batch.valid)

    def value(key: str, i: int) -> float | None:
        v = float(np.atleast_1d(batch.indicators[key])[i])
        return v if np.isfinite(v) else None

    channels = {}
    for i in range(n):
        name = f"frf{i}"
        coh = None if coherence is None else coherence[i]
        w = coherence_warning(name, frf.f, coh, valid[i], batch.bands, plan)
        channels[name] = {
            "mean_coherence": None if coh is None else float(np.mean(coh[frf.f > 0])),
            "indicators": {k: value(k, i) for k in batch.indicators},
            "n_lines": {k: int(np.atleast_1d(v)[i]) for k, v in batch.n_lines.items()},
            "warnings": [] if w is None else [w],
        }
    return {"source": str(file), "form": frf.form, "df": float(frf.f[1] - frf.f[0]),
            "bands": {k: list(v) for k, v in batch.bands.items()},
            "warnings": list(batch.warnings), "channels": channels}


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
    """Simulate excitation tests on a digital twin: the two-link arm, or any serial robot
    (a scenario that names its robot spec, e.g. examples/ur5.toml).

    Writes one native recording, or with --repeat N the files NAME_000.h5 … NAME_{N-1}.h5
    with seeds seed, seed+1, …. Examples:

      jointscope simulate examples/healthy.toml -o healthy.h5

      jointscope simulate examples/elbow_friction.toml -o worn.h5 --set seed=3 --repeat 10

      jointscope simulate examples/ur5.toml -o ur5.h5 --set test.excited=wrist_1_joint
    """
    from jointscope import io
    from jointscope.sim.serial_scenario import load_scenario

    scenario = load_scenario(scenario_file)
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
        render.print_json({"scenario": scenario.name, "recordings": written})
    else:
        what = paths[0] if repeat == 1 else f"{paths[0]} … {paths[-1]}"
        _info(f"{scenario.name}: {repeat} test(s) of {scenario.test.excited} excitation "
              f"written to {what}")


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
    (thesis §5.2) and warns of drop-outs. Examples:

      jointscope excitation sweep -o sweep.csv --f-high 60 --duration 30 --mode up-down

      jointscope excitation noise -o noise.npy --f-high 50 --amplitude 0.25 --json
    """
    import io
    import json

    import numpy as np

    from jointscope.plan import FrfSettings
    from jointscope.signal import (
        band_noise,
        first_excited_line,
        stepped_sine,
        sweep,
        sweep_check,
    )

    fs = sample_rate
    for name, value in (("--sample-rate", fs), ("--duration", duration), ("--samples", samples),
                        ("--nperseg", nperseg)):
        if not value > 0:
            raise ConfigError(f"{name} must be positive, got {value:g}")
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
    buf = io.BytesIO()
    if suffix == ".csv":
        np.savetxt(buf, np.column_stack([t, x]), delimiter=",", header="t_s,command_V",
                   comments="", fmt="%.10g")
    elif suffix == ".json":
        buf.write(json.dumps({"sample_rate": fs, "unit": "V", "kind": kind,
                              "command": x.tolist()}).encode())
    elif suffix == ".npy":
        np.save(buf, x)
    else:
        raise ConfigError(f"output must end in .csv, .json or .npy, got {output.name}")
    write_atomically(output, buf.getvalue())
    noverlap = int(np.floor(0.2 * nperseg))
    # Check the blocks the analysis will take (the plan's discard, as many as fit), from the
    # first line the sweep excites by design (first_excited_line): below it the spectrum is
    # low whatever the blocks.
    lowest = (first_excited_line(fs, nperseg, f_low=f_low, f_high=f_high, duration=duration,
                                 mode=mode) if kind == "sweep" else fs / nperseg)
    band = (max(f_low, lowest), min(f_high, fs / 2))
    check = sweep_check(x, fs, nperseg, noverlap, band=band, discard=FrfSettings().discard)
    report = {"file": str(output), "samples": int(x.size), "band_hz": list(check.band),
              "ripple_db": round(check.ripple_db, 2), "flatness": round(check.flatness, 3),
              "dropouts_hz": check.dropouts, "warnings": check.warnings}
    if json_out:
        render.print_json(report)
        return
    render.excitation_line(kind, x.size, fs, output, check, nperseg)
    for w in check.warnings:
        warn(w)

