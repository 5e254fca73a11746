"""Rendering: every table and JSON document the commands print, and nothing else.

The commands compute plain data (dicts, lists, library results) and hand it to a function
here; a function either prints (``print_*``, ``*_lines``) or builds a Rich renderable that
the command shows (``demo_table``, for a live display). Tables go to stdout, and so does JSON
— pretty-printed, and parseable whatever the terminal.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from rich.table import Table

from jointscope.cli.common import result_line, ui

#: The condition levels, as a table caption.
LEVELS = "O no defect · S repair at the earliest convenience · H failure soon · E shut down now"


def print_json(data: Mapping[str, Any]) -> None:
    """One JSON document on stdout."""
    ui.out.print_json(json.dumps(data))


def _days(t: float | None, unit: str = "") -> str:
    """Projected days to alarm for a cell: '—' (none), 'now' or a whole number."""
    return "—" if t is None else ("now" if t == 0 else f"{t:.0f}{unit}")


def _pct(v: float | None, digits: int = 0) -> str:
    return "—" if v is None else f"{100 * v:.{digits}f} %"


# -- analysis ---------------------------------------------------------------------------------

def print_result_table(result, title: str) -> None:
    """Indicator table of a :class:`~jointscope.analysis.TestResult`, laid out like the
    thesis's Tables 4.5-4.9: a row per response channel, its mean coherence, then the
    indicators (dB columns with one decimal) and the lines each band's indicators used."""
    from jointscope.report.tables import fmt, lines_cell, lines_title, summary_bands, summary_keys

    keys = summary_keys(next(iter(result.channels.values())).indicators)
    bands = summary_bands(keys)
    t = result.plan.hilbert.min_line_coherence
    table = Table(title=title, title_justify="left", caption_justify="left",
                  caption=f"indicators over the lines with γ² ≥ {t:g} "
                          "(hilbert.min_line_coherence)")
    table.add_column("channel")
    table.add_column("coh", justify="right")
    for _, label in keys:
        table.add_column(label, justify="right")
    table.add_column(lines_title(bands), justify="right")
    for name, ch in result.channels.items():
        cells = [name, f"{ch.mean_coherence:.2f}"]
        cells += [fmt(ch.indicators[k], 1 if "dB" in label else 3) for k, label in keys]
        table.add_row(*cells, lines_cell(ch.n_lines, bands))
    ui.out.print(table)


def print_frf_check(source: str, frf, channels: Mapping[str, Mapping[str, Any]], *,
                    threshold: float | None = None) -> None:
    """Hilbert-check table of the FRFs (a :class:`~jointscope.signal.frf.FRF`) read from the
    file ``source``: ``channels`` is the JSON's ``{name: {"mean_coherence": value or None,
    "indicators": {key: value or None}, "n_lines": {band: n}, ...}}``; ``threshold`` the
    line coherence the indicators needed (when the file has coherence)."""
    from jointscope.report.tables import fmt, lines_cell, lines_title, summary_bands, summary_keys

    keys = summary_keys(next(iter(channels.values()))["indicators"])
    bands = summary_bands(keys)
    has_coherence = frf.coherence is not None
    caption = ("no coherence in the file: indicators over every line" if not has_coherence
               else f"indicators over the lines with γ² ≥ {threshold:g} "
                    "(hilbert.min_line_coherence)" if threshold is not None else None)
    table = Table(title=f"{source}: Hilbert check of {len(channels)} FRF(s), {frf.form}, "
                        f"{frf.f.size} lines to {frf.f[-1]:g} Hz", title_justify="left",
                  caption=caption, caption_justify="left")
    table.add_column("FRF")
    if has_coherence:
        table.add_column("coh", justify="right")
    for _, label in keys:
        table.add_column(label, justify="right")
    table.add_column(lines_title(bands), justify="right")
    for name, ch in channels.items():
        cells = [name] + ([fmt(ch.get("mean_coherence"), 2)] if has_coherence else [])
        cells += [fmt(ch["indicators"][k], 1 if "dB" in label else 3) for k, label in keys]
        table.add_row(*cells, lines_cell(ch.get("n_lines", {}), bands))
    ui.out.print(table)


def excitation_line(kind: str, samples: int, sample_rate: float, path: Path, check,
                    nperseg: int) -> None:
    """The one-line summary of a written excitation table and its spectrum ``check`` (a
    :class:`~jointscope.signal.excitation.SweepCheck`)."""
    lo, hi = check.band
    result_line(f"{kind}: {samples} samples at {sample_rate:g} Hz written to {path}; over "
                f"{lo:.3g}–{hi:.3g} Hz with {nperseg}-sample blocks: ripple "
                f"{check.ripple_db:.1f} dB, flatness {check.flatness:.2f}")


# -- fleet ------------------------------------------------------------------------------------

def print_robots(rows) -> None:
    """The registered robots (:class:`~jointscope.monitor.service.RobotListing`): id, model,
    joints in chain order, sensors, number of tests."""
    table = Table(title="robots", title_justify="left")
    for col in ("id", "model", "joints", "sensors", "tests"):
        table.add_column(col)
    for r in rows:
        table.add_row(r.id, r.model, " → ".join(r.joints), ", ".join(r.sensors), str(r.tests))
    ui.out.print(table)


def print_json_line(data: Mapping[str, Any]) -> None:
    """One JSON object on one line (JSON Lines), printed at once."""
    ui.out.file.write(json.dumps(data) + "\n")
    ui.out.file.flush()


def ingest_line(path: str, outcome) -> None:
    """One stored file: its test id and, once there is a baseline, its condition."""
    a = outcome.assessment
    lvl = "no baseline yet" if a is None else f"level {a.level}"
    where = f", located at the {a.located_joint}" if a is not None and a.located_joint else ""
    if a is not None and a.fault_kind:
        size = a.fault_size
        by = ", by its harmonics" if a.kind_method == "harmonics" else ""
        where += f" (looks like {a.fault_kind}{by}" + (
            f", about {size.value:.3g} {size.unit})" if size is not None else ")")
    if a is not None and a.size_level in ("S", "H"):
        limit = a.limits.size_limit(a.fault_size.kind)
        where += (f"; its size {'reaches' if a.size_level == 'H' else 'rises towards'} the "
                  f"robot's limit of {limit:.3g} {a.fault_size.unit}")
    again = " (stored before, assessed now)" if outcome.reassessed else ""
    result_line(f"{path}: stored as test {outcome.test} of {outcome.robot}{again}: "
                f"{lvl}{where}")


def print_status(rows) -> None:
    """Condition per robot and excited joint (:class:`~jointscope.monitor.results.
    StatusRow`)."""
    table = Table(title="condition", title_justify="left", caption=LEVELS,
                  caption_justify="left")
    for col in ("robot", "excited", "test", "level", "joint", "kind", "worst sensor, indicator",
                "alarm in"):
        table.add_column(col, overflow="fold")
    for r in rows:
        a = r.assessment
        if a is None:
            table.add_row(r.robot, r.excited_joint, "", "—", "no baseline yet", "", "", "")
            continue
        worst = a.worst_sensor_indicator
        table.add_row(r.robot, r.excited_joint, str(a.test), a.level,
                      a.located_joint or "—",
                      a.fault_kind or ("no known fault" if a.unrecognised_change else "—"),
                      a.worst_sensor + (f" {worst}" if worst else ""),
                      _days(a.to_alarm_days, " d"))
    ui.out.print(table)


def print_history(robot: str, sensor: str, indicator: str, rows, trend) -> None:
    """One indicator over a robot's tests with its z-scores (:class:`~jointscope.monitor.
    results.IndicatorPoint`); the |z| trend as the caption."""
    table = Table(title=f"{robot} · {sensor} · {indicator}", title_justify="left")
    for col in ("test", "recorded", "excited", "value", "z"):
        table.add_column(col, justify="right")
    for r in rows:
        z = "—" if r.z is None else f"{r.z:+.1f}"
        if r.in_baseline and r.z is not None:
            z = f"({z}, baseline)"
        table.add_row(str(r.test), r.recorded_at[:16].replace("T", " "), r.excited_joint,
                      "—" if r.value is None else f"{r.value:.4f}", z)
    if trend is not None:
        tr = trend.trend
        how = ("reached" if tr.to_alarm == 0 else "not approached" if not math.isfinite(tr.to_alarm)
               else f"in {tr.to_alarm:.0f} days")
        table.caption = (f"|z| trend over the last {tr.n_tests} tests of this configuration "
                         f"({tr.span:.0f} days): {tr.slope:+.3f}/day; alarm {how}")
    ui.out.print(table)


# -- managing the database --------------------------------------------------------------------

def _ids(ids: Iterable[int]) -> str:
    return ", ".join(map(str, ids)) or "none"


def print_baselines(rows) -> None:
    """The baselines (:class:`~jointscope.monitor.store.BaselineEntry`): id, robot, its
    configuration, the tests it was made from, the assessments made against it, and
    whether it is the one new tests are assessed against."""
    table = Table(title="baselines", title_justify="left",
                  caption="current: the baseline new tests of its configuration are assessed "
                          "against", caption_justify="left")
    for col in ("id", "robot", "excited", "posture", "made from tests", "created",
                "assessments", "current"):
        table.add_column(col, overflow="fold")
    for b in rows:
        table.add_row(str(b.id), b.robot, b.excited_joint or "—",
                      "—" if math.isnan(b.posture) else f"{b.posture:g}°", _ids(b.test_ids),
                      b.created_at.isoformat()[:16].replace("T", " "), str(b.assessments),
                      "yes" if b.current else "")
    ui.out.print(table)


def baseline_deletion_question(b) -> str:
    """The confirmation asked before deleting a baseline (a :class:`~jointscope.monitor.
    store.BaselineEntry`)."""
    return (f"Delete baseline {b.id} of {b.robot} ({b.excited_joint} excited, made from tests "
            f"{_ids(b.test_ids)})? Its {b.assessments} assessment(s) are re-assessed against "
            "the previous baseline of the configuration, or removed if it has no other")


def baseline_deletion_line(d) -> None:
    """What deleting a baseline did (:class:`~jointscope.monitor.service.BaselineDeletion`)."""
    b = d.baseline
    if d.replacement is None:
        then = (f"no baseline of its configuration is left: tests {_ids(d.unassessed)} wait "
                "for a new one (jointscope baseline set)")
    else:
        then = f"its configuration is now assessed against baseline {d.replacement}"
    again = f"; re-assessed tests {_ids(d.reassessed)}" if d.reassessed else ""
    result_line(f"baseline {b.id} of {b.robot} deleted; {then}{again}")


def test_deletion_question(test, baselines) -> str:
    """The confirmation asked before deleting a test (a :class:`~jointscope.monitor.
    results.TestSummary`) and the baselines made from it."""
    with_b = (f", and baseline(s) {_ids(b.id for b in baselines)} made from it"
              if baselines else "")
    return (f"Delete test {test.id} of {test.robot} ({test.excited_joint} excited, recorded "
            f"{test.recorded_at.isoformat()[:16].replace('T', ' ')}){with_b}?")


def test_deletion_line(d) -> None:
    """What deleting a test did (:class:`~jointscope.monitor.service.TestDeletion`)."""
    parts = [f"test {d.test.id} of {d.test.robot} deleted"]
    if not d.recording_deleted:
        parts.append("its recording stays (another test has it too)")
    for b in d.baselines:
        parts.append(f"baseline {b.baseline.id} deleted"
                     + (f", its tests now assessed against baseline {b.replacement}"
                        if b.replacement is not None
                        else f", tests {_ids(b.unassessed)} wait for a new baseline"))
    reassessed = sorted({i for b in d.baselines for i in b.reassessed} | set(d.reassessed))
    if reassessed:
        parts.append(f"re-assessed tests {_ids(reassessed)}")
    result_line("; ".join(parts))


def robot_removal_question(c) -> str:
    """The confirmation asked before removing a robot (its :class:`~jointscope.monitor.
    store.RobotContents`)."""
    kept = f"; {c.shared_recordings} shared with other robots stay" \
        if c.shared_recordings else ""
    return (f"Remove robot {c.robot} with its {c.tests} test(s), {c.baselines} baseline(s), "
            f"{c.assessments} assessment(s) and {c.recordings} recording(s){kept}?")


def robot_removal_line(c) -> None:
    """What removing a robot deleted (:class:`~jointscope.monitor.store.RobotContents`)."""
    kept = f"; {c.shared_recordings} recording(s) shared with other robots kept" \
        if c.shared_recordings else ""
    result_line(f"robot {c.robot} removed: {c.tests} test(s), {c.spectra} spectra, "
                f"{c.indicators} indicator values, {c.baselines} baseline(s), "
                f"{c.assessments} assessment(s), {c.recordings} recording(s){kept}")


# -- workflows --------------------------------------------------------------------------------

#: The fields of a demo week in ``jointscope demo --json``.
DEMO_FIELDS = ("week", "fault", "fault_level", "level", "score", "located_joint", "located_by",
               "fault_kind", "fault_size", "confidence", "to_alarm_days", "tests")


def demo_table(fault: str, model_free: bool, *, sensorless: bool = False) -> Table:
    """The empty table of the demo's weeks; :func:`add_demo_row` fills it as they come."""
    unit = "arcmin of gap" if fault == "elbow_backlash" else "N·m of added friction"
    how = ("; no fault signatures: located by the common factor, the kind by its harmonics"
           if model_free else "")
    if sensorless:
        how = ("; sensorless: the controller's encoders, velocities and motor efforts, "
               "read with the twin's library of those signals")
    table = Table(title=f"twin-1: {fault.replace('_', ' ')} growing weekly "
                        f"(baseline: 5 healthy visits{how}); the fault and its estimate "
                        f"(≈) in {unit}", title_justify="left")
    for col in ("week", "fault", "level", "score", "joint", "kind", "≈", "conf.",
                "alarm in"):
        table.add_column(col, justify="right")
    return table


def add_demo_row(table: Table, a: Mapping[str, Any]) -> None:
    """One week of ``run_demo`` as a row of :func:`demo_table`."""
    from jointscope.monitor.quantify import ARCMIN

    size = a.get("fault_size")
    truth = a["fault_level"] * (2 * ARCMIN if a.get("fault") == "elbow_backlash" else 1)
    table.add_row(str(a["week"]), f"{truth:.3g}", a["level"],
                  f"{a['score']:.1f}", a["located_joint"] or "—", a["fault_kind"] or "—",
                  "—" if not size else f"{size['value']:.2g}",  # the interval: report, JSON
                  f"{a['confidence']:.2f}" if a["located_joint"] else "—",
                  _days(a["to_alarm_days"]))


def demo_json(rows: Iterable[Mapping[str, Any]], database: str, report: str | None) -> None:
    """``jointscope demo --json``: the weeks, the database and the report written."""
    print_json({"weeks": [{k: r[k] for k in DEMO_FIELDS} for r in rows],
                "database": database, "report": report})


_SHORT = {"shoulder_friction": "shoulder friction", "elbow_friction": "elbow friction",
          "elbow_backlash": "elbow backlash"}


def print_detection(m: Mapping[str, Any]) -> None:
    """The detection benchmark's metrics: a row per fault and severity (with the thesis's
    method beside), then the healthy visits, Spearman per fault, the non-joint changes and
    the targets."""
    h = m["healthy"]
    sensors = m["suite"].get("response_set", "accelerometers")
    with_what = {"controller": " with the controller's signals only",
                 "both": " with accelerometers and the controller's signals"}.get(sensors, "")
    table = Table(title=f"detection on {m['suite']['n_robots']} "
                        f"{m['suite'].get('label', 'twin')} robots"
                        f"{m['suite'].get('variant', '')}{with_what} "
                        f"({m['seconds']:.0f} s); alert limit {m['alert']:g}",
                  title_justify="left")
    for col in ("fault", "severity", "AUROC", "detected", "located", "kind",
                "engine named", "common factor: located, of detected",
                "thesis: AUROC, det., loc."):
        table.add_column(col, justify="right")
    for fault, entry in m["faults"].items():
        for sev in ("low", "moderate", "high"):
            e = entry.get(sev)
            if e is None:
                continue
            t = e["thesis"]
            table.add_row(_SHORT.get(fault, fault), sev, f"{e['auroc']:.3f}",
                          _pct(e["detection"]), _pct(e["localisation"]),
                          _pct(e["classification"]) if e["classification"] is not None
                          else "n/a",
                          _pct(e.get("localisation_engine")),
                          f"{_pct(e.get('localisation_common'))}, "
                          f"{_pct(e.get('localisation_common_detected'))}",
                          "—" if t is None else
                          f"{t['auroc']:.2f}, {_pct(t['detection'])}, "
                          f"{_pct(t['localisation'])}")
    ui.out.print(table)
    strong = [e[sev] for e in m["faults"].values() for sev in ("moderate", "high") if sev in e]
    if strong:
        def pooled(key: str) -> float | None:
            if any(e.get(key) is None for e in strong):
                return None
            return sum(e[key] * e["sessions"] for e in strong) / sum(e["sessions"]
                                                                  for e in strong)

        result_line(f"moderate and high ({sum(e['sessions'] for e in strong)} visits): "
                    f"detected {_pct(pooled('detection'), 1)}, joint right "
                    f"{_pct(pooled('localisation'), 1)}, kind right "
                    f"{_pct(pooled('classification'), 1)}, the engine named the right "
                    f"joint in {_pct(pooled('localisation_engine'), 1)}")
    result_line(f"healthy visits: {h['sessions']}, false alarms {_pct(h['false_alarm_rate'])} "
                f"(95 % upper bound {100 * h['false_alarm_rate_upper95']:.1f} %) "
                f"(thesis method {_pct(h['thesis_false_alarm_rate'])}), score median "
                f"{h['score_median']:.2f}, max {h['score_max']:.2f}")
    for fault, entry in m["faults"].items():
        sp = entry["spearman"]
        thesis = sp["thesis_per_robot_mean"]
        result_line(f"{fault}: Spearman per robot {sp['per_robot_mean']:.2f} (thesis "
                    f"{'—' if thesis is None else f'{thesis:.2f}'}), pooled "
                    f"{sp['pooled']:.3f}")
    for name, c in m.get("changes", {}).items():
        result_line(f"{name.replace('_', ' ')} (not a joint fault): alerted "
                    f"{_pct(c['alerted'])}, named a joint fault "
                    f"{_pct(c['named_a_joint_fault'])} ("
                    + ("" if c["similarity_max"] is None
                       else f"best similarity {c['similarity_max']:.2f}; ")
                    + f"by the common factor {_pct(c.get('named_a_joint_common'))})")
    for kind, q in (m.get("quantify") or {}).items():
        if not q["estimated"]:
            result_line(f"{kind} size: no estimate (no size relation for this library)")
            continue
        spearman = "—" if q["spearman"] is None else f"{q['spearman']:.3f}"
        error = ("—" if q["median_relative_error"] is None
                 else f"{100 * q['median_relative_error']:.1f} %")
        result_line(f"{kind} size: estimated in {q['estimated']} of {q['visits']} visits, "
                    f"Spearman with the truth {spearman}; moderate and high "
                    f"({q['estimated_moderate_high']}): median error {error}, 90 % interval "
                    f"covers {_pct(q['coverage_90'])}"
                    + ("" if q.get("coverage_90_interval95") is None else
                       f" ({q['covered']} of {q['estimated_moderate_high']}; sampling "
                       f"interval {_pct(q['coverage_90_interval95'][0])}–"
                       f"{_pct(q['coverage_90_interval95'][1])})"))
    missed = [k for k, v in m["targets"]["checks"].items() if not v]
    result_line("targets: all met" if not missed else f"targets missed: {', '.join(missed)}")


# -- test design -------------------------------------------------------------------------------

def print_design(d) -> None:
    """The designed plan of :func:`jointscope.sim.design.design` and why: the resonances per
    sensor, the limits' use, the block setups tried, the expected coherence, the reasons."""
    ex, frf = d.plan.excitation, d.plan.frf
    posture = ", ".join(f"{v:g}" for v in d.posture)
    head = Table(title=f"Test plan: {d.robot}, joint {d.joint}, posture [{posture}] deg",
                 title_justify="left", show_header=False)
    head.add_column("")
    head.add_column("")
    head.add_row("sweep", f"{ex.mode} {ex.f_low:g} → {ex.f_high:g} Hz in {ex.duration:g} s, "
                 f"amplitude {ex.amplitude:g} {d.command_unit}")
    head.add_row("record", f"{d.plan.n_samples} samples at {d.plan.sample_rate:g} Hz")
    head.add_row("blocks", f"{frf.nperseg} × {frf.n_blocks}, overlap {frf.overlap:g}, "
                 f"df {d.plan.sample_rate / frf.nperseg:.3g} Hz; first excited line "
                 f"{d.first_line:.2f} Hz")
    ui.out.print(head)
    res = Table(title="Resonances each sensor sees (FRF peaks ≥ 3 dB)", title_justify="left")
    for col in ("sensor", "frequency [Hz]", "damping", f"|H| [V/({d.command_unit})]",
                "in band"):
        res.add_column(col, justify="left" if col == "sensor" else "right")
    for r in d.resonances:
        res.add_row(r.sensor, f"{r.frequency:.2f}",
                    "—" if r.damping is None else f"{100 * r.damping:.1f} %",
                    f"{r.magnitude:.3g}", "yes" if r.covered else "no")
    ui.out.print(res)
    lim = Table(title="Limits at the designed amplitude (peak = static + dynamic)",
                title_justify="left")
    for col in ("quantity", "of", "static", "peak", "limit", "use", ""):
        lim.add_column(col, justify="left" if col in ("quantity", "of", "") else "right",
                       no_wrap=col == "of")
    for q in d.limits:
        what, _, of = q.name.partition(" ")
        static = q.static if abs(q.static) > 1e-9 * max(abs(q.peak), 1e-300) else 0.0
        flag = "sets the amplitude" if q.binding else (
            ("load reverses" if q.reverses else "load not reversed") if q.kind == "gear"
            else "")
        limit = "—" if not math.isfinite(q.limit) else f"{q.limit:.4g} {q.unit}"
        lim.add_row(what, of, f"{static:.3g}", f"{q.peak:.3g} {q.unit}", limit,
                    "—" if not math.isfinite(q.limit) else f"{100 * q.use:.0f} %", flag)
    ui.out.print(lim)
    blk = Table(title="Block setups (sweep check)", title_justify="left")
    for col in ("nperseg", "blocks", "df [Hz]", "resolves", "drop-outs [Hz]", ""):
        blk.add_column(col, justify="right" if col in ("nperseg", "blocks", "df [Hz]")
                       else "left")
    for b in d.blocks:
        drops = ", ".join(f"{a:.2f}–{c:.2f}" for a, c in b.dropouts) or "none"
        blk.add_row(str(b.nperseg), str(b.n_blocks), f"{b.df:.3g}",
                    "yes" if b.resolves else "no", drops, "chosen" if b.chosen else "")
    ui.out.print(blk)
    coh = Table(title=f"Expected coherence over {d.first_line:.2f}–{ex.f_high:g} Hz "
                "(linear robot, sensor noise and A/D only)", title_justify="left")
    for col in ("sensor", "mean γ²", "lowest γ²", f"lines < {frf.min_coherence:g}"):
        coh.add_column(col, justify="left" if col == "sensor" else "right")
    for c in d.coherence:
        coh.add_row(c.sensor, f"{c.mean:.3f}", f"{c.minimum:.3f}", _pct(c.low_lines))
    ui.out.print(coh)
    for note in d.notes:
        ui.out.print(f"- {note}", markup=False, highlight=False, soft_wrap=True)
