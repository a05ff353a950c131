"""`propdyn report RESULT.h5 [-o DIR]`: the figures (PNG) and the PDF report of a result."""

from __future__ import annotations

from pathlib import Path
from typing import NoReturn

import typer

from propdyn.cli.errors import BAD_INPUT_EXIT
from propdyn.cli.outputs import report_folder
from propdyn.results.hdf5 import OutputPathError, ResultFileError, read_result


def fail_unreadable(err: ResultFileError) -> NoReturn:
    """An unusable result file is bad input: its name and the reason, exit 2, no traceback."""
    typer.echo(f"error: {err}", err=True)
    raise typer.Exit(BAD_INPUT_EXIT)


def report(
    result_file: Path = typer.Argument(..., metavar="RESULT.h5", help="A result file."),
    out_dir: Path | None = typer.Option(None, "-o", "--output", metavar="DIR",
                                        help="Folder for the report (default: <RESULT>-report)."),
    title: str | None = typer.Option(None, help="Report title (default: the scenario name)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", metavar="",
                               help="No message unless an error."),
) -> None:
    """Write one PNG per figure and report.pdf (failed runs too: their data up to the end)."""
    from propdyn.reports.document import write_report  # matplotlib: only when needed

    try:
        result = read_result(result_file, allow_failed=True)
    except ResultFileError as err:
        fail_unreadable(err)
    out_dir = out_dir if out_dir is not None else result_file.with_name(
        f"{result_file.stem}-report")
    try:  # before drawing anything: `-o RESULT.h5` (a file) or a read-only folder is exit 2
        report_folder(out_dir)
    except OutputPathError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(BAD_INPUT_EXIT) from None
    written = write_report(result, out_dir, title)
    if quiet:
        return
    if result.status != "complete":
        typer.echo(f"note: {result_file} is a {result.status} run: {result.message}", err=True)
    typer.echo(f"{len(written) - 1} figures + {written[-1].name} in {out_dir}")


def register(app: typer.Typer) -> None:
    app.command("report")(report)
