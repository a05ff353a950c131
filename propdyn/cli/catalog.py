"""`propdyn list` and `propdyn show NAME`: the built-in scenarios."""

from __future__ import annotations

import tomllib

import typer

from propdyn.cli.errors import fail_bad_input
from propdyn.scenarios.builtins import builtin_file, builtin_names
from propdyn.scenarios.errors import ScenarioError


def builtin_description(name: str) -> str:
    data = tomllib.loads(builtin_file(name).read_text(encoding="utf-8"))
    return str(data.get("description", ""))


def list_builtins() -> None:
    """List the built-in scenarios with their descriptions."""
    names = builtin_names()
    width = max((len(n) for n in names), default=0)
    for name in names:
        typer.echo(f"{name:<{width}}  {builtin_description(name)}")


def show_builtin(name: str = typer.Argument(..., help="A name from `propdyn list`.")) -> None:
    """Print a built-in scenario's TOML (a starting point for your own)."""
    path = builtin_file(name)
    if path is None:  # the loader's own error, naming the built-ins (it needs the schema)
        from propdyn.scenarios.load import builtin_path

        try:
            path = builtin_path(name)
        except ScenarioError as err:
            fail_bad_input(err)
    typer.echo(path.read_text(encoding="utf-8"), nl=False)


def register(app: typer.Typer) -> None:
    app.command("list")(list_builtins)
    app.command("show")(show_builtin)
