"""The comparison report of several runs: the run report's figures with the runs overlaid,
for two runs their differences against time, and a summary page tabling the key figures
side by side (`propdyn report A.h5 B.h5 ... -o DIR`, `propdyn run --compare-mass-models`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure

from propdyn.engine.output import Result
from propdyn.reports.document import PDF_NAME, format_value, save_figures
from propdyn.reports.figures import (
    STYLE, Page, Run, _log_axis, _spans_decades, make_figures, new_figure,
)
from propdyn.results.rotations import angle_between_deg, resample_attitude
from propdyn.results.units import summary_unit

MAX_TABLE_ROWS = 60


def run_labels(results: Sequence[Result], labels: Sequence[str] | None = None) -> list[str]:
    """The given labels, else the scenario names, made unique with the mass model (when the
    runs differ by it) or the file name."""
    if labels:
        if len(labels) != len(results):
            raise ValueError(f"{len(labels)} labels for {len(results)} results")
        return list(labels)
    runs = [Run(result) for result in results]
    names = [run.label for run in runs]
    if len(set(names)) == len(names):
        return names
    models = [str(run.scenario.get("simulation", {}).get("mass_model", "full")) for run in runs]
    if len(set(models)) == len(models):
        return [f"{name} ({model})" for name, model in zip(names, models)]
    stems = [Path(getattr(result, "path", "") or f"run{k}").stem for k, result in enumerate(results)]
    return stems if len(set(stems)) == len(stems) else [f"{n} #{k + 1}" for k, n in enumerate(names)]


def write_comparison_report(results: Sequence[Result], out_dir: str | os.PathLike,
                            labels: Sequence[str] | None = None,
                            title: str | None = None) -> list[Path]:
    """`<figure>.png` per figure (runs overlaid), `differences.png` for two runs, and
    `report.pdf` (the side-by-side summary first). Returns the paths (PNGs, then the PDF)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = [Run(result, label=label) for result, label in zip(results, run_labels(results, labels))]
    title = title or "Comparison: " + " vs ".join(run.label for run in runs)
    figures = make_figures(runs)
    if len(runs) == 2:
        with rc_context(STYLE):
            figure = differences(runs[0], runs[1])
        if figure is not None:
            figures = {"differences": figure, **figures}
    return save_figures(out_dir, figures, summary_table_page(runs, title), title, PDF_NAME)


# -- differences of two runs ---------------------------------------------------------------------
def common_times(a: Run, b: Run) -> np.ndarray:
    """A's sample times inside the span both runs cover (runs of different lengths compare
    over their common part)."""
    if not len(a.time) or not len(b.time):
        return np.array([])
    start, end = max(a.time[0], b.time[0]), min(a.time[-1], b.time[-1])
    return a.time[(a.time >= start) & (a.time <= end)]


def resampled(run: Run, name: str, at: np.ndarray) -> np.ndarray:
    values = run[name].reshape(len(run.time), -1)
    if len(run.time) == len(at) and np.array_equal(run.time, at):
        return values
    return np.column_stack([np.interp(at, run.time, values[:, k]) for k in range(values.shape[1])])


def difference_series(a: Run, b: Run) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, str]]]:
    """(times, {quantity: (|A - B| per sample, unit)}) for what both runs store: attitude as
    the angle of the rotation between them [deg], rates [deg/s], position of C [m], mass [kg]."""
    at = common_times(a, b)
    found: dict[str, tuple[np.ndarray, str]] = {}
    if not len(at):
        return at, found
    if "hub/sigma_BN" in a and "hub/sigma_BN" in b:
        sigma_a = resampled(a, "hub/sigma_BN", at)
        sigma_b = resample_attitude(b.time, b["hub/sigma_BN"], at)
        found["attitude difference (rotation angle)"] = (angle_between_deg(sigma_a, sigma_b), "deg")
    for name, quantity, unit, scale in (
            ("hub/omega_BN_B", "rate difference |ω_A − ω_B|", "deg/s", np.degrees(1.0)),
            ("hub/r_CN_N", "position difference |r_C,A − r_C,B|", "m", 1.0),
            ("hub/mass", "mass difference |m_A − m_B|", "kg", 1.0)):
        if name in a and name in b:
            delta = resampled(a, name, at) - resampled(b, name, at)
            found[quantity] = (np.linalg.norm(delta, axis=1) * scale, unit)
    return at, found


def differences(a: Run, b: Run) -> Figure | None:
    """|A - B| of attitude, rates, position and mass against time; log axes where the
    differences span decades."""
    at, found = difference_series(a, b)
    if not found:
        return None
    page = Page([a], f"Differences: {a.label} − {b.label}")  # time marks: A's burns, events
    panels = page.subplots(len(found), 1, sharex=True, gridspec_kw={"hspace": 0.3})
    for axes, (quantity, (values, unit)) in zip(panels, found.items()):
        log = _spans_decades(values)
        page.line(axes, 0, values, time=at / page.scale, log=log, color="C3")
        if log:
            _log_axis(axes)
        axes.set_title(quantity, fontsize=9, loc="left")
        axes.set_ylabel(f"[{unit}]")
        page.finish_time_axis(axes, xlabel=axes is panels[-1])
    return page.figure


# -- the side-by-side summary -------------------------------------------------------------------
def summary_table_page(runs: list[Run], title: str) -> Figure:
    """Every key figure of every run, one column per run, units in their own column, and for
    two runs the difference A - B."""
    figure = new_figure("")
    figure.text(0.05, 0.94, title, fontsize=16, weight="bold")
    keys: list[str] = []
    for run in runs:
        keys += [key for key in run.result.summary if key not in keys]
    header = ["key figure", "unit"] + [run.label for run in runs]
    rows = [["samples", ""] + [str(len(run.time)) for run in runs],
            ["status", ""] + [run.result.status for run in runs],
            ["mass model", ""] + [str(run.scenario.get("simulation", {}).get("mass_model", "-"))
                                  for run in runs],
            ["wall time", "s"] + [f"{run.result.stats.wall_seconds:.3g}" for run in runs]]
    for key in keys:
        values = [run.result.summary.get(key) for run in runs]
        unit = summary_unit(key)
        cells = [format_value(key, value).removesuffix(f" {unit}") if value is not None else "-"
                 for value in values]
        rows.append([key, unit if unit != "-" else ""] + cells)
    if len(runs) == 2:
        header.append("A − B")
        for row, key in zip(rows[4:], keys):
            a, b = (run.result.summary.get(key) for run in runs)
            row.append(f"{a - b:.4g}" if a is not None and b is not None else "-")
        for row in rows[:4]:
            row.append("")
    shown = rows[:MAX_TABLE_ROWS]
    widths = [max(len(str(row[c])) for row in [header] + shown) for c in range(len(header))]
    lines = ["  ".join(f"{cell:<{w}}" for cell, w in zip(header, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(f"{cell:<{w}}" for cell, w in zip(row, widths)) for row in shown]
    if len(rows) > MAX_TABLE_ROWS:
        lines.append(f"... and {len(rows) - MAX_TABLE_ROWS} more key figures")
    size = 8.5 if max(map(len, lines)) < 150 else 6.5
    figure.text(0.05, 0.9, "\n".join(lines), fontsize=size, family="monospace", va="top")
    for k, run in enumerate(runs):
        source = getattr(run.result, "path", None)
        if source is not None:
            figure.text(0.05, 0.04 + 0.018 * k, f"{run.label}: {source}", fontsize=7, color="0.3")
    return figure

