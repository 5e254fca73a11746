"""Command-line interface (Typer): the root app, its global options, and the command groups.

Thin: every command calls the library, then a function of :mod:`jointscope.cli.render`
prints the result. The groups live in their own modules — :mod:`.analysis` (analyze,
simulate, excitation), :mod:`.fleet` (db, robot, ingest, baseline, status, history,
report) and :mod:`.workflows` (demo, bench); :mod:`.common` holds what they share.

Errors a user can cause print one line on stderr and exit with code 2.
"""

from __future__ import annotations

from typing import Annotated

import typer

from jointscope import __version__
from jointscope.cli import (
    analysis,
    design,
    fleet,
    maintenance,
    render,
    server,
    users,
    workflows,
)
from jointscope.cli.common import (
    JsonOption,
    QuietOption,
    VerboseOption,
    add_command,
    configure,
    new_app,
    reset,
    ui,
)

app = new_app(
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
    add_completion=True,
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    """--version: print the version and exit before any command runs."""
    if value:
        configure(quiet=False, verbose=False)
        ui.out.print(__version__, markup=False, highlight=False)
        raise typer.Exit()


@app.callback()
def _root(
    verbose: VerboseOption = False,
    quiet: QuietOption = False,
    show_version: Annotated[bool, typer.Option(
        "--version", help="Print the version and exit.", metavar="", callback=_print_version,
        is_eager=True)] = False,
) -> None:
    """Global options (-q and -v are accepted after the command name too)."""
    reset()
    configure(quiet=quiet, verbose=verbose)


def version(
    json_out: JsonOption = False,
) -> None:
    """Print the version.

      jointscope version

      jointscope version --json
    """
    if json_out:
        render.print_json({"version": __version__})
    else:
        ui.out.print(__version__, markup=False, highlight=False)


add_command(app, version)
analysis.register(app)
workflows.register(app)
fleet.register(app)
design.register(app)
server.register(app)
users.register(app)
maintenance.register(app)


def main() -> None:
    """Console-script entry point."""
    app(prog_name="jointscope")


__all__ = ["app", "main"]
