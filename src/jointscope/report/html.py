"""Self-contained HTML reports (Jinja2): per test, per robot, per analysed file, and the
notebook displays of TestResult and Assessment.

A report is one file: its CSS is inline and every figure is a PNG embedded as a ``data:``
URI, so it opens anywhere with no network and can be attached to a work order. Needs the
``report`` extra (matplotlib, Jinja2).
"""

from __future__ import annotations

import base64
import io
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import numpy as np
from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

from jointscope import __version__
from jointscope.monitor.assess import LEVEL_TEXT
from jointscope.monitor.results import Assessment, TestSummary, verdict
from jointscope.monitor.stack import SensorSpectra
from jointscope.report import figures
from jointscope.report.tables import SUMMARY_TITLES, fmt, summary_keys

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from jointscope.analysis import TestResult
    from jointscope.monitor.store import Store

#: Resolution of the embedded figures [dots per inch]: sharp on screen, ~50 kB each.
DPI = 90


def _to_alarm_text(a: Assessment) -> str:
    t = a.to_alarm_days
    if t is None:
        return "not rising (no projected crossing)" if a.trend else "— (too few tests)"
    if t == 0:
        return "alarm limit reached"
    text = f"{t:.0f} days"
    lo, hi = a.trend.to_alarm_range if a.trend is not None else (np.inf, np.inf)
    if np.isfinite(lo):
        text += f" (range {lo:.0f}–{fmt(hi, 0) if np.isfinite(hi) else '∞'})"
    return text


def _score_rows(a: Assessment) -> list[dict[str, str]]:
    return [{"sensor": s, "link": str(link), "frf": fmt(fr, 2), "htf": fmt(h, 2),
             "ind": fmt(i, 1), "worst": w}
            for s, link, fr, h, i, w in zip(a.sensors, a.sensor_links, a.frf_score,
                                            a.htf_score, a.indicator_score, a.worst_indicator,
                                            strict=True)]


_env = Environment(
    loader=PackageLoader("jointscope.report", "templates"),
    autoescape=select_autoescape(enabled_extensions=("html", "j2"), default=True),
    undefined=StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
)
_env.filters["num"] = fmt
_env.filters["to_alarm_text"] = _to_alarm_text
_env.filters["score_rows"] = _score_rows


def _render(template: str, **context: Any) -> str:
    return _env.get_template(template).render(
        version=__version__, generated=datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        **context)


_env.globals["level_text"] = LEVEL_TEXT


class _Figures:
    """Figures rendered to embedded PNGs, with ids unique within one report."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self, fig: Figure, caption: str) -> dict[str, Any]:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI)
        w, h = (round(float(v) * DPI) for v in fig.get_size_inches())
        self.count += 1
        return {"id": f"fig{self.count}", "caption": caption, "width": w, "height": h,
                "src": "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()}


def indicator_table(per_sensor: Mapping[str, Mapping[str, float | None]], *, caption: str,
                    keys: Sequence[tuple[str, str]] | None = None,
                    row_label: str = "sensor") -> dict[str, Any]:
    """A table laid out like the thesis's Tables 4.5–4.9: a row per sensor (or per test),
    the RMS ratios and the 10–20 Hz |H/G| extremes as columns."""
    first = next(iter(per_sensor.values()), {})
    keys = list(keys) if keys is not None else summary_keys(first)
    return {"caption": caption, "row_label": row_label,
            "columns": [SUMMARY_TITLES.get(k, label) for k, label in keys],
            "rows": [(name, [fmt(values.get(k), 1 if "db" in k else 3) for k, _ in keys])
                     for name, values in per_sensor.items()]}


def _all_indicators(per_sensor: Mapping[str, Mapping[str, float | None]]) -> dict[str, Any]:
    names = sorted({k for v in per_sensor.values() for k in v})
    return indicator_table(per_sensor, caption="All indicators", keys=[(k, k) for k in names])


def _sensor_figures(render: _Figures, name: str, spectra: SensorSpectra,
                    indicators: Mapping[str, float | None], bands, *,
                    baseline: Sequence[np.ndarray] = (), nyquist: bool = True) -> list[dict]:
    f, G, H, form = spectra.f, spectra.frf, spectra.htf, spectra.form
    made = [
        render(figures.frf_htf(f, G, H, title=f"sensor {name}: FRF and Hilbert transform",
                               form=form, coherence=spectra.coherence),
               f"Sensor {name}: FRF G and its Hilbert transform H, magnitude and phase; "
               "coherence below (thesis Figs. 4.14, 4.19)."),
        render(figures.ratio_db(f, G, H, bands, indicators=indicators,
                                title=f"sensor {name}: |H/G|"),
               f"Sensor {name}: 20·log10|H/G| with each band's max, min and RMS ratio "
               "(thesis Figs. 4.15, 4.20). 0 dB everywhere means linear."),
    ]
    if len(baseline):
        made.append(render(figures.baseline_overlay(f, G, baseline,
                                                    title=f"sensor {name}: against baseline",
                                                    form=form),
                           f"Sensor {name}: this test's FRF over the baseline's healthy tests."))
    if nyquist:
        made.append(render(figures.nyquist(G, H, title=f"sensor {name}: Nyquist", form=form),
                           f"Sensor {name}: Nyquist plot of G and H."))
    return made


def _plan_table(plan: Mapping[str, Any]) -> dict[str, Any]:
    rows = []

    def walk(prefix: str, node: Mapping[str, Any]) -> None:
        for key, value in node.items():
            name = f"{prefix}{key}"
            if isinstance(value, Mapping) and key != "bands":
                walk(f"{name}.", value)
            elif isinstance(value, Mapping):
                rows.append((name, [", ".join(f"{b} = {v[0]:g}–{v[1]}" if v[1] == "nyquist"
                                              else f"{b} = {v[0]:g}–{v[1]:g} Hz"
                                              for b, v in value.items())]))
            else:
                rows.append((name, [str(value)]))

    walk("", plan)
    return {"caption": "Plan of this test (thesis defaults unless changed)",
            "row_label": "key", "columns": ["value"], "rows": rows}


def _trend_figure(render: _Figures, history: Sequence[Assessment], title: str) -> dict:
    last = history[-1]
    fig = figures.score_trend(
        [datetime.fromisoformat(a.recorded_at) for a in history], [a.score for a in history],
        alert=last.limits.alert, alarm=last.limits.alarm, emergency=last.limits.emergency,
        levels=[a.level for a in history], trend=last.trend, title=title)
    return render(fig, "Change score of each test (power mean of order 4 over the sensors "
                       "of the FRF score, in baseline σ) against the alert and alarm "
                       "limits; the dotted line projects the robust (Theil–Sen) trend to the "
                       "alarm limit (past it, to the emergency limit).")


def _chain_figure(render: _Figures, a: Assessment) -> dict:
    how = {"signature": "located from the visit's change signature",
           "common factor": "located as the joint whose own test changed every sensor alike",
           "joint signals": "located as the joint whose own controller signals (encoder, "
                            "velocity, effort) changed most",
           "chain": "located by the chain rule (most distal significant H/G rise)",
           }[a.location_method]
    ringed = (f"the joint {how} is ringed" if a.located_joint is not None
              else "no joint is located")
    if a.location_method == "chain":
        return render(a.plot(), "The chain from the base: each sensor coloured by its change "
                                "score (the larger of its FRF and H/G scores; green below "
                                f"alert, amber, orange, red beyond emergency); {ringed}; each "
                                "joint shows the rise of the H/G score across it, the chain "
                                "rule's evidence.")
    # Located otherwise: the H/G rise across a joint is not the evidence, and shown beside
    # the located joint (a negative rise at it, say) it would only confuse.
    return render(a.plot(jumps=False), "The chain from the base: each sensor coloured by its "
                                       "change score (the larger of its FRF and H/G scores; "
                                       "green below alert, amber, orange, red beyond "
                                       f"emergency); {ringed}.")


def test_report(store: Store, test_id: int) -> str:
    """The report of one stored test: summary, location, trend, indicators, figures."""
    from jointscope.monitor import service  # the db extra, only for stored tests
    from jointscope.plan import TestPlan

    info = service.test_summary(store, test_id)
    a = service.assessment(store, test_id)
    spec = service.robot(store, info.robot)
    render = _Figures()
    per_sensor = service.indicators(store, test_id)
    order = [s.name for s in spec.sensors_in_chain_order() if s.name in per_sensor]
    per_sensor = {n: per_sensor[n] for n in order}
    plan = TestPlan.from_dict(info.plan)
    baseline_ids = [t for t in service.baseline_tests(store, test_id) if t != test_id]
    sensors = []
    for name in order:
        spectra = service.spectra(store, test_id, name)
        bands = plan.resolved_bands(float(spectra.f[-1]))
        base = [service.spectra(store, t, name).frf for t in baseline_ids]
        base = [b for b in base if b.shape == spectra.frf.shape]
        where = spec.sensor(name)
        location = (f"joint {where.joint} ({where.kind})" if where.joint_side
                    else f"link {where.link}, {where.position:g} m")
        sensors.append({"name": name, "location": location,
                        "figures": _sensor_figures(render, name, spectra, per_sensor[name],
                                                   bands, baseline=base)})
    trend_fig = None
    if a is not None:
        history = [h for h in service.assessments(store, info.robot, info.config_key)
                   if h.recorded_at <= a.recorded_at]
        trend_fig = _trend_figure(render, history, f"{info.robot}: "
                                                   f"{info.excited_joint} excitation")
    return _render(
        "test.html.j2",
        title=f"{info.robot} · test {test_id} · {info.recorded_at.isoformat()[:10]}",
        assessment=a, info=_test_info_rows(info, spec, baseline_ids),
        warnings=list(info.warnings),
        chain_figure=None if a is None else _chain_figure(render, a),
        trend_figure=trend_fig,
        indicator_table=indicator_table(
            per_sensor, caption="Ratio between HTF and FRF per sensor "
                                "(laid out like thesis Tables 4.5–4.9)"),
        all_indicators=_all_indicators(per_sensor), sensors=sensors,
        relative_table=_relative_table(a), plan_table=_plan_table(info.plan))


def _relative_table(a: Assessment | None) -> dict[str, Any] | None:
    """The baseline-relative indicators, (H/G)/(H₀/G₀), a row per sensor."""
    if a is None or not a.relative:
        return None
    keys = [k for k in a.relative if k.startswith(("rel_rms_ratio:", "rel_ratio_db_span:"))]
    per_sensor = {s: {k: a.relative[k][i] for k in keys} for i, s in enumerate(a.sensors)}
    titles = [(k, k.replace("rel_rms_ratio:", "RMS ratio ").replace(
        "rel_ratio_db_span:", "span [dB] ") + (" Hz" if k[-1].isdigit() else " band"))
        for k in keys]
    return indicator_table(per_sensor, keys=titles,
                           caption="Relative to the baseline: the same indicators of "
                                   "(H/G)/(H₀/G₀) — 0 and 0 dB mean unchanged")


def _test_info_rows(info: TestSummary, spec, baseline_ids: Sequence[int]):
    rows = [("robot", f"{info.robot}" + (f" ({spec.model})" if spec.model else "")),
            ("recorded", info.recorded_at.isoformat().replace("T", " ")),
            ("excited joint", info.excited_joint),
            ("posture", f"{info.posture:g}°"),
            ("baseline", "tests " + ", ".join(map(str, baseline_ids)) if baseline_ids
             else "none"),
            ("recording", f"sha256 {info.recording_sha256[:16]}…")]
    return rows


def robot_report(store: Store, robot_id: str, *, max_rows: int = 20) -> str:
    """The report of one robot: per test configuration its latest assessment, the score
    trend with limits and projection, the history, indicator tables over the tests and the
    latest test's figures."""
    from jointscope.monitor import service  # the db extra, only for stored tests
    from jointscope.plan import TestPlan

    spec = service.robot(store, robot_id)
    tests = service.tests(store, robot_id)
    render = _Figures()
    configs = []
    for key in dict.fromkeys(t.config_key for t in tests):
        of_config = [t for t in tests if t.config_key == key]
        history = service.assessments(store, robot_id, key)
        entry: dict[str, Any] = {"excited_joint": of_config[0].excited_joint,
                                 "posture": f"{of_config[0].posture:g}",
                                 "n_tests": len(of_config), "assessments": history[-max_rows:],
                                 "latest": history[-1] if history else None}
        if history:
            latest = history[-1]
            entry["trend_figure"] = _trend_figure(
                render, history, f"{robot_id}: {entry['excited_joint']} excitation")
            entry["chain_figure"] = _chain_figure(render, latest)
            by_test = {a.test: service.indicators(store, a.test) for a in history[-max_rows:]}
            entry["indicator_tables"] = [
                indicator_table({f"{t} · {a.recorded_at[:10]} · {a.level}": by_test[t]
                                 .get(sensor, {})
                                 for t, a in ((a.test, a) for a in history[-max_rows:])},
                                caption=f"Sensor {sensor}: ratio between HTF and FRF per test "
                                        "(laid out like thesis Table 4.5)",
                                row_label="test")
                for sensor in dict.fromkeys([latest.worst_sensor, *latest.sensors])]
            plan = TestPlan.from_dict(service.test_summary(store, latest.test).plan)
            figs = []
            for name in dict.fromkeys([latest.worst_sensor, *latest.sensors]):
                spectra = service.spectra(store, latest.test, name)
                figs += _sensor_figures(render, name, spectra, by_test[latest.test][name],
                                        plan.resolved_bands(float(spectra.f[-1])),
                                        nyquist=False)[:2]
            entry["figures"] = figs
        configs.append(entry)
    return _render("robot.html.j2", title=f"{robot_id}" + (f" ({spec.model})" if spec.model
                                                            else "") + " · condition report",
                   configs=configs,
                   verdict=verdict([c["latest"] for c in configs if c["latest"] is not None]))


def file_report(result: TestResult, source: str) -> str:
    """The report of an analysed recording that is not in a store: indicators, warnings and
    the figures of every sensor (no baseline, so no level)."""
    render = _Figures()
    per_sensor = {n: ch.indicators for n, ch in result.channels.items()}
    sensors = []
    for name, ch in result.channels.items():
        spectra = SensorSpectra(ch.frf.f, ch.frf.values, ch.htf, ch.frf.coherence,
                                ch.frf.form)
        sensors.append({"name": name, "location": ch.location,
                        "figures": _sensor_figures(render, name, spectra, ch.indicators,
                                                   result.bands)})
    warnings = list(result.warnings) + [f"{n}: {w}" for n, ch in result.channels.items()
                                        for w in ch.warnings]
    info = [("source", source), ("excitation channel", result.excitation),
            ("sample rate", f"{result.sample_rate:g} Hz"),
            ("line spacing", f"{result.f[1] - result.f[0]:.4g} Hz")]
    info += [(k.replace("_", " "), str(v)) for k, v in result.metadata.items()
             if isinstance(v, str | int | float)]
    return _render("test.html.j2", title=f"{source} · Hilbert-transform analysis",
                   assessment=None, info=info, warnings=warnings, chain_figure=None,
                   not_assessed="not assessed: this report analyses the file alone; ingest "
                                "it (jointscope ingest) to compare it with its robot's "
                                "baseline",
                   trend_figure=None,
                   indicator_table=indicator_table(
                       per_sensor, caption="Ratio between HTF and FRF per sensor "
                                           "(laid out like thesis Tables 4.5–4.9)"),
                   all_indicators=_all_indicators(per_sensor), sensors=sensors,
                   relative_table=None, plan_table=_plan_table(result.plan.to_dict()))


def frf_report(frf, plan=None, source: str = "FRFs", names: Sequence[str] | None = None) -> str:
    """The Hilbert-transform check of FRFs measured by other software (e.g. read from UFF):
    per FRF the indicators and the FRF/HTF, |H/G| and Nyquist figures (no baseline).

    Parameters
    ----------
    frf : FRF
        ``values`` of shape (n_freq,) or (n_frf, n_freq).
    plan : TestPlan, optional
        Hilbert method and bands (default: the thesis's).
    """
    from jointscope.analysis import hilbert_check
    from jointscope.plan import TestPlan

    plan = plan or TestPlan()
    batch = hilbert_check(frf, plan)
    values = np.atleast_2d(frf.values)
    htf = np.atleast_2d(batch.htf)
    coh = None if frf.coherence is None else np.atleast_2d(frf.coherence)
    names = list(names) if names else [f"frf{i}" for i in range(values.shape[0])]
    per = {n: {k: float(np.atleast_1d(v)[i]) for k, v in batch.indicators.items()}
           for i, n in enumerate(names)}
    render = _Figures()
    sensors = []
    for i, name in enumerate(names):
        spectra = SensorSpectra(frf.f, values[i], htf[i], None if coh is None else coh[i],
                                frf.form)
        sensors.append({"name": name, "location": "", "figures": _sensor_figures(
            render, name, spectra, per[name], batch.bands)})
    info = [("source", source), ("FRFs", str(len(names))), ("form", frf.form),
            ("lines", f"{frf.f.size} to {frf.f[-1]:g} Hz, df = {frf.f[1] - frf.f[0]:.4g} Hz"),
            ("coherence", "given" if coh is not None else "not in the file")]
    return _render("test.html.j2", title=f"{source} · Hilbert-transform check", assessment=None,
                   not_assessed="not assessed: FRFs from a file are checked for linearity "
                                "alone (no baseline)",
                   info=info, warnings=[], chain_figure=None, trend_figure=None,
                   indicator_table=indicator_table(
                       per, caption="Ratio between HTF and FRF per FRF (laid out like "
                                    "thesis Tables 4.5–4.9)", row_label="FRF"),
                   all_indicators=_all_indicators(per), sensors=sensors, relative_table=None,
                   plan_table=_plan_table(plan.to_dict()))


def result_html(result: TestResult) -> str:
    """Notebook display of a TestResult: the indicator table and the warnings."""
    per_sensor = {n: ch.indicators for n, ch in result.channels.items()}
    warnings = list(result.warnings) + [f"{n}: {w}" for n, ch in result.channels.items()
                                        for w in ch.warnings]
    return _env.get_template("result.html.j2").render(
        heading=f"TestResult: {len(result.channels)} channel(s), excitation "
                f"{result.excitation}, df = {result.f[1] - result.f[0]:.4g} Hz",
        indicator_table=indicator_table(per_sensor, caption="Ratio between HTF and FRF"),
        warnings=warnings)


def assessment_html(a: Assessment) -> str:
    """Notebook display of an Assessment: summary, scores and the chain figure."""
    return _env.get_template("assessment.html.j2").render(
        heading=f"Assessment of test {a.test} of {a.robot} ({a.excited_joint} excitation, "
                f"{a.recorded_at[:10]})",
        assessment=a, info=[], chain_figure=_chain_figure(_Figures(), a))


def write(html: str, path) -> int:
    """Write a report as UTF-8, atomically; returns its size [bytes].

    The report goes to a temporary file in the same folder, which then takes the place of
    ``path`` in one step (``os.replace``). A reader sees the old report or the new one,
    never part of one, and a failure (disk full, interrupted) leaves the old file as it was
    and no partial file behind. An existing report keeps its permissions; a new one is
    readable by its owner only (mode 0600, whatever the umask allows beyond): a report
    shows a robot's condition and its recordings' metadata.
    """
    import os
    import secrets
    from pathlib import Path

    path = Path(path)
    data = html.encode("utf-8")
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    # O_EXCL: never write through someone else's file; mode 0o600 (the umask can only
    # narrow it): owner only until the owner shares it.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0),
                 0o600)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if path.exists():
            os.chmod(tmp, path.stat().st_mode & 0o7777)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return len(data)


__all__ = ["assessment_html", "file_report", "frf_report", "indicator_table", "result_html",
           "robot_report", "test_report", "write"]
