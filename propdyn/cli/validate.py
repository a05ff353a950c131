"""`propdyn validate FILE...`: check scenarios without running them."""

from __future__ import annotations

import typer

from propdyn.cli.errors import BAD_INPUT_EXIT, STRICT_OPTION, check_plausible, report_bad_input
from propdyn.scenarios.errors import ScenarioError
from propdyn.scenarios.load import load_scenario


def validate(
    sources: list[str] = typer.Argument(..., metavar="FILE...",
                                        help="Scenario files or built-in names."),
    overrides: list[str] = typer.Option([], "--set", metavar="PATH=VALUE",
                                        help="Override a field first, e.g. tank[0].mass=30."),
    strict: bool = STRICT_OPTION,
) -> None:
    """Validate scenario files: exit 0 if all are valid, 2 otherwise (every problem listed)."""
    all_valid = True
    for source in sources:
        try:
            loaded = load_scenario(source, overrides, building=_compile_notice)
        except ScenarioError as err:
            report_bad_input(err)
            all_valid = False
            continue
        if not check_plausible(loaded, strict):
            all_valid = False
            continue
        typer.echo(f"{loaded.source}: ok")
    if not all_valid:
        raise typer.Exit(BAD_INPUT_EXIT)


def _compile_notice():
    """While a [control] scenario's torque authority is checked on its model, which compiles
    kernels on an empty cache (about 20 s): the notice and spinner on a terminal."""
    from propdyn.cli.warmup import CompileNotice

    return CompileNotice(what="validate", record=True)


def register(app: typer.Typer) -> None:
    app.command("validate")(validate)
