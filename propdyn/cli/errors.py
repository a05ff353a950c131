"""How a command reports bad input: the problems on stderr, exit code 2, no traceback."""

from __future__ import annotations

from typing import TYPE_CHECKING, NoReturn

import typer

from propdyn.scenarios.errors import ScenarioError

if TYPE_CHECKING:  # the loader pulls in pydantic: `list`, `show` and `--help` never need it
    from propdyn.scenarios.load import LoadedScenario

STRICT_OPTION = typer.Option(False, "--strict", metavar="",
                             help="Treat plausibility warnings (likely unit slips) as errors.")

BAD_INPUT_EXIT = 2  # app.py: 0 success, 1 failed run or mismatch, 2 bad input or usage


def report_bad_input(err: ScenarioError) -> None:
    typer.echo(str(err), err=True)


def fail_bad_input(err: ScenarioError) -> NoReturn:
    report_bad_input(err)
    raise typer.Exit(BAD_INPUT_EXIT)


def check_plausible(loaded: LoadedScenario, strict: bool) -> bool:
    """Print the plausibility warnings of a scenario on stderr; with `strict` they are bad
    input (returns False, the caller exits 2). True when the scenario may run."""
    from propdyn.scenarios.plausibility import plausibility_warnings

    warnings = plausibility_warnings(loaded.scenario)
    if not warnings:
        return True
    if strict:
        report_bad_input(ScenarioError(loaded.source, [
            type(w)(w.path, f"{w.reason} (an error with --strict)") for w in warnings]))
        return False
    for warning in warnings:
        typer.echo(f"warning: {loaded.source}: {warning.path}: {warning.reason}", err=True)
    return True
