"""What every command group shares: the consoles and the quiet state, one-line errors, the
progress bar, the option types, and reading a plan and an input file.

Output rules, the same in every command:

- results (tables, JSON, the lines a command exists to print) go to stdout and always print;
- notes, warnings and progress go to stderr and ``-q`` drops them; errors always print;
- every line that is not a table is printed whole (``soft_wrap``): on a pipe a long error or
  warning stays one line instead of being folded at 80 columns;
- ``NO_COLOR`` (any non-empty value) turns off every escape sequence, bold and italic too;
  on a pipe there are none anyway.
"""

from __future__ import annotations

import functools
import inspect
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, NoReturn, ParamSpec, TypeVar

import typer
from rich.console import Console
from typer.core import TyperCommand, TyperGroup

try:  # Typer 0.2x carries its own Click; earlier ones use Click itself
    from typer._click.exceptions import NoArgsIsHelpError, UsageError
except ImportError:  # pragma: no cover
    from click.exceptions import NoArgsIsHelpError, UsageError

from jointscope.config import parse_overrides
from jointscope.errors import ConfigError, JointscopeError

P = ParamSpec("P")
R = TypeVar("R")


def no_color() -> bool:
    """True if the environment asks for no colour (https://no-color.org: NO_COLOR non-empty)."""
    return os.environ.get("NO_COLOR", "") != ""


def make_console(*, stderr: bool) -> Console:
    """A console for stdout or stderr. Under NO_COLOR it has no colour system at all, so no
    escape sequence is written (Rich's own NO_COLOR handling drops colours but keeps bold)."""
    return Console(stderr=stderr, color_system=None if no_color() else "auto")


@dataclass
class Ui:
    """The output state of one invocation, set by the global options (:func:`configure`)."""

    #: -q: no progress bars, notes or warnings (results, tables, JSON and errors still print).
    quiet: bool = False
    #: -v: log what is being done (to stderr).
    verbose: bool = False
    out: Console = field(default_factory=lambda: make_console(stderr=False))
    err: Console = field(default_factory=lambda: make_console(stderr=True))


#: The one output state; the commands and the render functions print through it.
ui = Ui()


def configure(*, quiet: bool, verbose: bool) -> None:
    """Apply -q/-v (given before or after the command name; either place counts) and make
    fresh consoles, so that each invocation sees the current environment and streams."""
    quiet, verbose = quiet or ui.quiet, verbose or ui.verbose
    if quiet and verbose:
        raise typer.BadParameter("--quiet and --verbose exclude each other")
    ui.quiet, ui.verbose = quiet, verbose
    ui.out, ui.err = make_console(stderr=False), make_console(stderr=True)
    _log_to_stderr(logging.ERROR if quiet else logging.INFO if verbose else logging.WARNING)


#: The CLI's one log handler on the root logger (replaced by each invocation).
_log_handler: logging.Handler | None = None


def _log_to_stderr(level: int) -> None:
    """Log records of ``level`` and above as ``LEVEL: message`` lines on stderr; other
    handlers of the root logger (a test runner's, say) are left alone."""
    global _log_handler
    root = logging.getLogger()
    if _log_handler is not None:
        root.removeHandler(_log_handler)
    _log_handler = logging.StreamHandler(sys.stderr)
    _log_handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    _log_handler.setLevel(level)
    root.addHandler(_log_handler)
    if root.getEffectiveLevel() > level:
        root.setLevel(level)


def reset() -> None:
    """Forget the previous invocation's -q/-v (the root callback calls this first)."""
    ui.quiet = ui.verbose = False


def _line(console: Console, text: str) -> None:
    console.print(text, markup=False, highlight=False, soft_wrap=True)


def _one_line(text: str) -> str:
    """A message as one line: its own line breaks become '; '."""
    return "; ".join(part.strip() for part in text.splitlines() if part.strip())


def result_line(text: str) -> None:
    """A line of results on stdout, printed whole, even with -q."""
    _line(ui.out, text)


def _info(message: str) -> None:
    """A note on stdout (what was written where); -q drops it."""
    if not ui.quiet:
        _line(ui.out, message)


def note(message: str) -> None:
    """A note on stderr, beside results that may be JSON; -q drops it."""
    if not ui.quiet:
        _line(ui.err, f"note: {_one_line(message)}")


def warn(message: str) -> None:
    """A warning on stderr, one line; -q drops it."""
    if not ui.quiet:
        _line(ui.err, f"warning: {_one_line(message)}")


def error_line(message: str) -> None:
    """An error on stderr, one line, without exiting (e.g. one failed file of several)."""
    _line(ui.err, f"error: {_one_line(message)}")


def _fail(message: str) -> NoReturn:
    """Print ``error: message`` as one line on stderr and exit with code 2."""
    error_line(message)
    raise typer.Exit(2)


def friendly_errors(fn: Callable[P, R]) -> Callable[P, R]:
    """Turn jointscope errors (and files that cannot be opened or read) into one line and
    exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return fn(*args, **kwargs)
        except JointscopeError as exc:
            _fail(str(exc))
        except BrokenPipeError:
            raise  # the reader went away: Typer exits quietly
        except OSError as exc:  # missing, a directory, unreadable, a socket, a device error
            what = exc.strerror or str(exc) or type(exc).__name__
            _fail(f"{what}: {exc.filename}" if exc.filename else what)

    return wrapper


def _usage_error(exc: UsageError) -> NoReturn:
    """A usage error (unknown option, bad value, missing argument) as one ``error:`` line
    naming the help to read, exit code 2 — the same shape as every other error."""
    where = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
    _fail(f"{exc.format_message()}{where}")


def _flag(*names: str, help: str) -> Any:
    """A boolean option. (Typer 0.29 prints "<bool>" beside every flag unless told not to;
    :class:`Command` and :class:`Group` also clear it for the flags Typer adds itself.)"""
    return typer.Option(*names, help=help, metavar="")


def _plain_flags(params: list[Any]) -> list[Any]:
    """``params`` with no metavar beside a flag and no hidden argument in the usage line."""
    for param in params:
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""
    return params


class Command(TyperCommand):
    """A command whose --help shows nothing beside a flag (``--help`` included) and no
    hidden argument (the old positional robot id) in its usage line. (Its usage errors are
    raised while its group invokes it, and :class:`Group` prints them.)"""

    def get_params(self, ctx: Any) -> list[Any]:
        return _plain_flags(super().get_params(ctx))

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        hidden = {p.name for p in self.params if getattr(p, "hidden", False)}
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if param.name not in hidden:
                pieces.extend(param.get_usage_pieces(ctx))
        return pieces


class Group(TyperGroup):
    """A command group whose --help shows nothing beside a flag (--help, --version and the
    completion options included), and, under NO_COLOR, no escape sequence at all. Usage
    errors of the group and its commands print as one ``error:`` line, exit code 2."""

    def get_params(self, ctx: Any) -> list[Any]:
        return _plain_flags(super().get_params(ctx))

    def make_context(self, *args: Any, **kwargs: Any) -> Any:
        try:
            return super().make_context(*args, **kwargs)
        except NoArgsIsHelpError:
            raise  # not an error: the help is shown
        except UsageError as exc:
            _usage_error(exc)

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except NoArgsIsHelpError:
            raise
        except UsageError as exc:
            _usage_error(exc)

    def main(self, *args: Any, **kwargs: Any) -> Any:
        import typer.rich_utils

        # Typer's help and usage-error console: Rich's own NO_COLOR handling drops colours
        # but keeps bold; no colour system at all writes no escape sequence.
        saved = typer.rich_utils.COLOR_SYSTEM
        if no_color():
            typer.rich_utils.COLOR_SYSTEM = None
        try:
            return super().main(*args, **kwargs)
        finally:
            typer.rich_utils.COLOR_SYSTEM = saved


def import_extra(module: str, extra: str, what: str) -> Any:
    """``module``, or a ConfigError saying which extra to install (a missing dependency of
    an optional part is a user's fix, not a traceback): "reports need the 'report' extra
    (jinja2 missing): pip install 'jointscope[report]'"."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ConfigError(f"{what} the '{extra}' extra ({exc.name} missing): "
                          f"pip install 'jointscope[{extra}]'") from None


def new_app(**settings: Any) -> typer.Typer:
    """A Typer app (the root or a group) with the conventions of every jointscope group."""
    return typer.Typer(cls=Group, no_args_is_help=True, **settings)


def add_command(app: typer.Typer, fn: Callable[..., Any], name: str | None = None) -> None:
    """Register ``fn`` as a command of ``app``: one-line errors (:func:`friendly_errors`),
    -q/-v accepted after the command name (:func:`output_options`), plain flags in --help
    (:class:`Command`). The command's help is ``fn``'s docstring."""
    app.command(name, cls=Command, help=reflow(fn.__doc__))(
        output_options(friendly_errors(fn)))


def reflow(doc: str | None) -> str | None:
    """A docstring as help text: the lines of a prose paragraph joined (Typer would print
    the source's line breaks mid-sentence), examples (indented lines) kept as they are."""
    if not doc:
        return doc
    import inspect

    paragraphs = inspect.cleandoc(doc).split("\n\n")
    out = []
    for para in paragraphs:
        lines = para.splitlines()
        if any(line.startswith((" ", "\t")) for line in lines):
            out.append(para)
        else:
            out.append(" ".join(line.strip() for line in lines))
    return "\n\n".join(out)


QuietOption = Annotated[bool, _flag("--quiet", "-q", help="No progress bars, warnings or "
                                    "notes; results and errors only.")]
VerboseOption = Annotated[bool, _flag("--verbose", "-v",
                                      help="Log what is being done (to stderr).")]


def output_options(fn: Callable[..., R]) -> Callable[..., R]:
    """Give a command its own -q/--quiet and -v/--verbose, so they work after the command
    name too (``jointscope status -q``) and set the same state as the global ones.

    The options are added to the command's signature, which is what Typer reads."""
    sig = inspect.signature(fn, eval_str=True)
    extra = [inspect.Parameter("quiet", inspect.Parameter.KEYWORD_ONLY, default=False,
                               annotation=QuietOption),
             inspect.Parameter("verbose", inspect.Parameter.KEYWORD_ONLY, default=False,
                               annotation=VerboseOption)]
    params = list(sig.parameters.values())
    if any(p.name in ("quiet", "verbose") for p in params):
        raise TypeError(f"{fn.__name__}: quiet/verbose are added by output_options")

    @functools.wraps(fn)
    def wrapper(*args: Any, quiet: bool = False, verbose: bool = False, **kwargs: Any) -> R:
        if quiet or verbose:
            configure(quiet=quiet, verbose=verbose)
        return fn(*args, **kwargs)

    wrapper.__signature__ = sig.replace(parameters=[  # type: ignore[attr-defined]
        *(p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in params), *extra])
    return wrapper


JsonOption = Annotated[bool, _flag("--json", help="Print JSON for scripts.")]

DbOption = Annotated[
    str | None,
    typer.Option("--db", envvar="JOINTSCOPE_DB",
                 help="Database URL (default sqlite:///jointscope.db), e.g. "
                      "postgresql+psycopg://user@host/db."),
]

PlanOption = Annotated[
    Path | None, typer.Option("--plan", help="Test plan TOML (default: thesis plan).")]
SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a plan key, e.g. --set frf.nperseg=256.")]
SampleRateOption = Annotated[
    float | None, typer.Option("--sample-rate", help="Sample rate [Hz] of a plain table "
                               "(default: its sidecar, else the --plan's sample_rate).")]
MappingOption = Annotated[
    Path | None,
    typer.Option("--mapping", help="ROS 2 MCAP: a TOML of channel = {topic, field, ...}, or "
                                   "the preset ros2-joint-states (every joint's position, "
                                   "velocity and effort from /joint_states; docs/format.md).")]

#: ``--robot ID``: how every command that takes a robot names it. (Not required to Typer,
#: for the old positional form; :func:`pick_robot` asks for one.)
RobotOption = Annotated[str | None, typer.Option("--robot", metavar="ID",
                                                 help="Robot id (required).")]


def _robot_arg(help: str = "Robot id (old form of --robot).") -> Any:
    """The positional robot id of earlier versions: still accepted, not shown in --help."""
    return typer.Argument(help=help, hidden=True, show_default=False, metavar="")


def pick_robot(option: str | None, positional: str | None, *, required: bool) -> str | None:
    """The robot of ``--robot ID`` or of the old positional form (kept for old scripts)."""
    if option is not None and positional is not None and option != positional:
        raise ConfigError(f"two robots given: --robot {option} and {positional}")
    robot = option if option is not None else positional
    if robot is None and required:
        raise ConfigError("give the robot: --robot ID")
    return robot


@dataclass
class _LineTask:
    """One task of :class:`_LineProgress`: what it does, how much there is, how much is
    done, the tenths already printed, and when it started (``time.monotonic``)."""

    description: str
    total: float
    completed: float = 0.0
    printed_steps: int = 0
    started: float = field(default_factory=time.monotonic)


class _LineProgress:
    """Progress for a stderr that is not a terminal (a log file, CI): instead of a bar
    (which Rich cannot draw there), a line at every tenth of the work with the time taken
    and an estimate of the time left. The part of Rich's ``Progress`` the commands use."""

    STEPS = 10

    def __init__(self) -> None:
        self._tasks: list[_LineTask] = []

    def __enter__(self) -> _LineProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_task(self, description: str, total: float | None = None) -> int:
        self._tasks.append(_LineTask(description, total or 0.0))
        return len(self._tasks) - 1

    def advance(self, task: int, advance: float = 1) -> None:
        self.update(task, completed=self._tasks[task].completed + advance)

    def update(self, task: int, *, completed: float) -> None:
        t = self._tasks[task]
        t.completed = completed
        if not t.total:
            return
        step = int(self.STEPS * min(completed, t.total) / t.total)
        if step <= t.printed_steps:
            return
        t.printed_steps = step
        elapsed = time.monotonic() - t.started
        left = elapsed * (t.total - completed) / completed if completed < t.total else 0.0
        tail = "" if completed >= t.total else f", about {_duration(left)} left"
        ui.err.print(f"{t.description}: {completed:g}/{t.total:g} "
                     f"({100 * completed / t.total:.0f} %), {_duration(elapsed)}{tail}",
                     soft_wrap=True, highlight=False)


def _duration(seconds: float) -> str:
    """``42 s``, ``3 min 5 s``, ``1 h 02 min``."""
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def _progress(*, hidden: bool):
    """A transient progress bar on stderr (none with -q, or when ``hidden``); on a stderr
    that is not a terminal, a line at every tenth (:class:`_LineProgress`)."""
    if not (hidden or ui.quiet) and not ui.err.is_terminal:
        return _LineProgress()
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeRemainingColumn(), console=ui.err, transient=True,
                    disable=hidden or ui.quiet)


@contextmanager
def logs_held() -> Iterator[set[str]]:
    """Hold back the jointscope log records emitted inside the block, then pass them on
    except those whose message the command adds to the yielded set: the warnings it prints
    itself as ``warning: …``, which the library also logs (with -v they would show twice).
    """
    logger = logging.getLogger("jointscope")
    records: list[logging.LogRecord] = []

    class Hold(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    hold, propagate = Hold(), logger.propagate
    printed: set[str] = set()
    logger.addHandler(hold)
    logger.propagate = False
    try:
        yield printed
    finally:
        logger.removeHandler(hold)
        logger.propagate = propagate
        for record in records:
            if record.getMessage() not in printed:
                logger.handle(record)


def _load_plan(plan_file: Path | None, overrides: list[str] | None):
    """The test plan of ``--plan`` (default: the thesis plan) with the ``--set`` overrides."""
    from jointscope.plan import TestPlan

    plan = TestPlan.from_toml(plan_file) if plan_file else TestPlan()
    changes = parse_overrides(overrides)
    return plan.with_overrides(changes) if changes else plan


def read_mapping(mapping_file: Path) -> Any:
    """The MCAP mapping of ``--mapping``: a preset's name (``ros2-joint-states``), unless a
    file of that name exists, else the channel tables of a TOML file."""
    from jointscope.config import read_toml
    from jointscope.io.mcap_ros2 import PRESETS

    if str(mapping_file) in PRESETS and not mapping_file.exists():
        return str(mapping_file)
    return read_toml(mapping_file, "mapping")


def _read_input(file: Path, sample_rate: float | None, roles: str | None,
                mapping_file: Path | None, plan=None):
    """Read a recording (or FRFs) in any supported format, with the table/MCAP/UFF options.

    A plain table needs its sample rate: ``--sample-rate``, else its sidecar, else (when a
    ``--plan`` was given, passed here as ``plan``) the plan's ``sample_rate``, with a note.
    ``--roles`` (comma-separated, one per column or record) applies to plain tables and to
    the time histories of a UFF file; FRF records have no roles.
    """
    from jointscope import io
    from jointscope.recording import Recording

    fmt = io.detect(file)
    options: dict[str, Any] = {}
    role_list = [r.strip() for r in roles.split(",")] if roles else None
    if fmt == "table":
        if sample_rate is None and plan is not None:
            from jointscope.io.table import layout_of, sidecar

            # A controller log's time column gives its rate (--roles makes it a plain table).
            if (sidecar(file) or {}).get("sample_rate") is None and (
                    role_list or layout_of(file) is None):
                sample_rate = float(plan.sample_rate)
                note(f"{file.name}: a plain table has no sample rate; using the plan's "
                     f"sample_rate, {sample_rate:g} Hz")
        options["sample_rate"] = sample_rate
        if role_list:
            options["roles"] = role_list
    elif fmt == "mcap":

        if mapping_file is None:
            raise ConfigError("a ROS 2 recording needs --mapping MAPPING.toml (channel = "
                              "{topic = ..., field = ...})")
        if role_list:
            raise ConfigError("--roles applies to plain tables and UFF time histories only; "
                              "a ROS 2 recording takes each channel's role from --mapping")
        options["mapping"] = read_mapping(mapping_file)
        options["sample_rate"] = sample_rate
    elif sample_rate is not None:
        raise ConfigError(f"--sample-rate applies to plain tables only (and to ROS 2 "
                          f"recordings, as the rate to resample to); {file.name} carries "
                          "its own")
    elif role_list and fmt == "uff":
        options["roles"] = role_list
    elif role_list:
        raise ConfigError(f"--roles applies to plain tables and UFF time histories only; "
                          f"{file.name} names its channels' roles itself")
    obj = io.read(file, format=fmt, **options)
    if role_list and not isinstance(obj, Recording):
        raise ConfigError(f"--roles applies to time histories; {file.name} holds FRFs")
    return obj
