"""`propdyn compare A.h5 B.h5`: dataset by dataset, B the reference (numpy.allclose);
attitudes as the rotation angle between them."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from propdyn.cli.errors import BAD_INPUT_EXIT
from propdyn.cli.report import fail_unreadable
from propdyn.results.compare import (
    DEFAULT_ATOL, DEFAULT_RTOL, ComparisonReport, DatasetComparison, compare_results,
)
from propdyn.results.hdf5 import ResultFileError

MISMATCH_EXIT = 1


def compare(
    a: Path = typer.Argument(..., metavar="A.h5", help="The result to check."),
    b: Path = typer.Argument(..., metavar="B.h5", help="The reference result."),
    rtol: float = typer.Option(DEFAULT_RTOL, help="Relative tolerance (of |B|)."),
    atol: float = typer.Option(DEFAULT_ATOL, help="Absolute tolerance, in each dataset's units."),
    all_datasets: bool = typer.Option(False, "--all", help="List matching datasets too."),
) -> None:
    """Compare two result files dataset by dataset (B is the reference).

    Elements match when |A-B| <= atol + rtol |B|. Exit 0: all match; 1: a mismatch.

    Exit 2: a file is unreadable or not a complete run.
    """
    for flag, value in (("--rtol", rtol), ("--atol", atol)):
        if not math.isfinite(value) or value < 0:
            typer.echo(f"error: {flag} must be a finite number >= 0; got {value}", err=True)
            raise typer.Exit(BAD_INPUT_EXIT)
    try:
        comparison = compare_results(a, b, rtol=rtol, atol=atol)
    except ResultFileError as err:
        fail_unreadable(err)
    typer.echo(format_report(comparison, all_datasets))
    if not comparison.ok:
        listed = [d for d in comparison.mismatches
                  if d.name != "time" and not comparison.only_longer(d)]
        head = [length_line(comparison)] if comparison.lengths else []
        names = ", ".join(d.name for d in listed)
        tail = [f"{len(listed)} dataset(s): {names}"] if listed else []
        typer.echo("MISMATCH in " + "; ".join(head + tail), err=True)
        raise typer.Exit(MISMATCH_EXIT)


def length_line(comparison: ComparisonReport) -> str:
    n_a, n_b = comparison.lengths
    series = sum(comparison.only_longer(d) for d in comparison.datasets)
    return (f"different lengths: A has {n_a} samples, B has {n_b}; its {series} time series "
            "are not compared sample by sample")


def format_report(comparison: ComparisonReport, all_datasets: bool = False) -> str:
    """A table of the worst differences, mismatches first."""
    shown = comparison.datasets if all_datasets else comparison.mismatches
    if comparison.lengths:  # one line says it, not one row per series
        shown = [d for d in shown if d.name != "time" and not comparison.only_longer(d)]
    lines = [f"A: {comparison.a}", f"B: {comparison.b} (reference)",
             f"rtol {comparison.rtol:g}, atol {comparison.atol:g}: "
             f"{len(comparison.datasets) - len(comparison.mismatches)} of "
             f"{len(comparison.datasets)} datasets match"]
    lines += [f"note: {note}" for note in comparison.notes]
    if comparison.lengths:
        lines.append(length_line(comparison))
    if shown:
        width = max(len(d.name) for d in shown)
        lines.append(f"{'dataset':<{width}}  {'status':<14}  {'max |A-B|':>10}  "
                     f"{'max rel':>10}  {'bad/total':>15}  units")
        lines += [_row(d, width) for d in sorted(shown, key=lambda d: d.ok)]
    worst = _worst(comparison)
    if worst is not None and worst.max_rel > 0:
        lines.append(f"largest relative difference: {worst.max_rel:.3e} in {worst.name}")
    return "\n".join(lines)


def _row(d: DatasetComparison, width: int) -> str:
    if d.shape_a is None and d.shape_b is None and d.status != "match":
        return f"{d.name:<{width}}  {d.status:<14}  {'':>10}  {'':>10}  {'':>15}  {d.units}"
    if d.shape_a != d.shape_b:
        return f"{d.name:<{width}}  {d.status:<14}  shapes {d.shape_a} vs {d.shape_b}"
    return (f"{d.name:<{width}}  {d.status:<14}  {d.max_abs:>10.3e}  {d.max_rel:>10.3e}  "
            f"{f'{d.mismatched}/{d.elements}':>15}  {d.units}")


def _worst(comparison: ComparisonReport) -> DatasetComparison | None:
    compared = [d for d in comparison.datasets if d.elements]
    return max(compared, key=lambda d: d.max_rel, default=None)


def register(app: typer.Typer) -> None:
    app.command("compare")(compare)
