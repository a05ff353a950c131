"""`propdyn report RESULT.h5 [MORE.h5 ...] [-o DIR]`: the figures (PNG) and the PDF report of a
result, or the comparison report of several (runs overlaid, differences, side-by-side table)."""

from __future__ import annotations

from pathlib import Path
from typing import NoReturn

import typer

from propdyn.cli.errors import BAD_INPUT_EXIT
from propdyn.cli.outputs import report_folder, report_or_none
from propdyn.results.hdf5 import OutputPathError, ResultFileError, read_result


def fail_unreadable(err: ResultFileError) -> NoReturn:
    """An unusable result file is bad input: its name and the reason, exit 2, no traceback."""
    typer.echo(f"error: {err}", err=True)
    raise typer.Exit(BAD_INPUT_EXIT)


def report(
    result_files: list[Path] = typer.Argument(..., metavar="RESULT.h5 [MORE.h5 ...]",
                                              help="A result file, or several to compare."),
    out_dir: Path | None = typer.Option(
        None, "-o", "--output", metavar="DIR",
        help="Folder for the report (default: <RESULT>-report, or <FIRST>-comparison)."),
    title: str | None = typer.Option(None, help="Report title (default: the scenario name)."),
    labels: list[str] = typer.Option([], "--label", metavar="TEXT",
                                     help="Name of each run in a comparison, in file order "
                                          "(repeat: --label full --label quasi-static)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", metavar="",
                               help="No message unless an error."),
) -> None:
    """Write one PNG per figure and report.pdf (failed runs too: their data up to the end).

    Several results: the same figures with the runs overlaid, for two runs their differences
    (attitude angle, rates, position, mass), and a side-by-side table of the key figures.
    """
    import gc

    # a short-lived process that makes many small objects (matplotlib's artists, ticks,
    # text): fewer collections of the youngest generation, and none of the modules imported
    gc.set_threshold(20_000, 20, 20)
    from propdyn.reports.document import write_report  # matplotlib: only when needed

    gc.freeze()

    if labels and len(labels) != len(result_files):
        typer.echo(f"error: --label: {len(labels)} labels for {len(result_files)} result "
                   "files; give one per file, in order", err=True)
        raise typer.Exit(BAD_INPUT_EXIT)
    results = []
    for result_file in result_files:
        try:
            results.append(read_result(result_file, allow_failed=True))
        except ResultFileError as err:
            fail_unreadable(err)
    first = result_files[0]
    suffix = "report" if len(results) == 1 else "comparison"
    out_dir = out_dir if out_dir is not None else first.with_name(f"{first.stem}-{suffix}")
    try:  # before drawing anything: `-o RESULT.h5` (a file) or a read-only folder is exit 2
        report_folder(out_dir)
    except OutputPathError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(BAD_INPUT_EXIT) from None
    with report_or_none(out_dir):  # a signal: the partial report removed, exit 130 / 143
        if len(results) == 1:
            written = write_report(results[0], out_dir, title)
        else:
            written = write_report(results, out_dir, title, labels=labels or None)
    if quiet:
        return
    for result_file, result in zip(result_files, results):
        if result.status != "complete":
            typer.echo(f"note: {result_file} is a {result.status} run: {result.message}", err=True)
    typer.echo(f"{len(written) - 1} figures + {written[-1].name} in {out_dir}")


def register(app: typer.Typer) -> None:
    app.command("report")(report)
