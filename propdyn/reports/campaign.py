"""The campaign report: how the key metrics are spread over the runs, and what drives them.

From the rows of campaign.csv (or the table file itself): a histogram of each metric that
varies over the complete runs, a histogram of each input that varies (the dispersions as
drawn), and a scatter plot of each such input against the key metrics. One PNG per figure
and `campaign.pdf` with a summary page followed by the same figures. Plain `Figure` objects
on an Agg canvas, as the run report (no pyplot, no display).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, ScalarFormatter

from propdyn.reports.document import PNG_DPI, save_figures

PDF_NAME = "campaign.pdf"
# The metrics a GNC engineer looks at first, in this order; others follow as found.
KEY_METRICS = ("final_attitude_error_deg", "final_angular_rate", "propellant_used",
               "final_mass", "rel_error_closed_angular_momentum", "rel_error_closed_linear_momentum")
SCATTER_METRICS = 4  # columns of the scatter grid
MAX_PANELS = 16  # per histogram figure
NOT_INPUTS = ("scenario", "mc_run")  # identify a run; not a parameter to plot against
UNITS = {"final_attitude_error_deg": "deg", "final_angular_rate": "rad/s",
         "propellant_used": "kg", "final_mass": "kg", "initial_mass": "kg",
         "wall_seconds": "s", "final_time": "s"}


def read_table(path: str | os.PathLike) -> list[dict[str, Any]]:
    """campaign.csv as rows, numbers as floats (empty cells dropped), in column order."""
    with open(path, newline="", encoding="utf-8") as handle:
        return [{key: _parsed(text) for key, text in row.items() if text != ""}
                for row in csv.DictReader(handle)]


def _parsed(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return text


# -- which columns -------------------------------------------------------------------------------
def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _columns_between(rows: list[dict[str, Any]], after: str | None, before: str | None) -> list[str]:
    """Column names in first-seen order that lie after `after` and before `before` in a row."""
    names: dict[str, None] = {}
    for row in rows:
        keys = list(row)
        start = keys.index(after) + 1 if after in keys else 0
        stop = keys.index(before) if before in keys else len(keys)
        names.update(dict.fromkeys(keys[start:stop]))
    return list(names)


SAME_VALUE = 1e-12  # relative spread below which a column is constant up to rounding


def _varying(rows: list[dict[str, Any]], names: list[str]) -> list[str]:
    """The numeric columns that take more than one value (a constant has nothing to show,
    and one that varies in its last bits only, e.g. a final time, cannot be binned)."""
    keep = []
    for name in names:
        values = np.array([row[name] for row in rows if _is_number(row.get(name))], dtype=float)
        if len(values) > 1 and np.ptp(values) > SAME_VALUE * np.abs(values).max():
            keep.append(name)
    return keep


def input_columns(rows: list[dict[str, Any]]) -> list[str]:
    names = _columns_between(rows, "message", "wall_seconds")
    return _varying(rows, [n for n in names if n not in NOT_INPUTS])


def metric_columns(rows: list[dict[str, Any]]) -> list[str]:
    found = _varying(rows, [*_columns_between(rows, "wall_seconds", None), "wall_seconds"])
    key = [m for m in KEY_METRICS if m in found]
    return key + [m for m in found if m not in key]  # wall_seconds last: cost, not physics


def _values(rows: list[dict[str, Any]], name: str) -> np.ndarray:
    return np.array([row[name] if _is_number(row.get(name)) else np.nan for row in rows])


# -- figures -------------------------------------------------------------------------------------
def _new_figure(title: str, rows: int, cols: int, width: float = 11.0,
                height: float = 2.6) -> Figure:
    figure = Figure(figsize=(width, 1.0 + height * rows), dpi=PNG_DPI, layout="constrained")
    FigureCanvasAgg(figure)
    figure.suptitle(title, fontsize=13, parse_math=False)  # a folder name is drawn as written
    return figure


def _label(name: str) -> str:
    unit = UNITS.get(name)
    return f"{name} [{unit}]" if unit else name


def _log_scale(values: np.ndarray) -> bool:
    """Relative errors spread over decades: plotted on a log axis when all positive."""
    finite = values[np.isfinite(values)]
    return len(finite) > 1 and bool(np.all(finite > 0)) and finite.max() / finite.min() > 100


def histograms(rows: list[dict[str, Any]], names: list[str], title: str) -> Figure | None:
    names = names[:MAX_PANELS]
    if not names:
        return None
    cols = min(4, len(names))
    grid = math.ceil(len(names) / cols)
    figure = _new_figure(title, grid, cols)
    axes = np.atleast_1d(figure.subplots(grid, cols)).ravel()
    for ax, name in zip(axes, names):
        _histogram(ax, _values(rows, name), name)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    return figure


def _histogram(ax, values: np.ndarray, name: str) -> None:
    values = values[np.isfinite(values)]
    bins = max(5, min(30, int(math.sqrt(len(values))) + 1))
    if _log_scale(values):
        ax.hist(values, bins=np.geomspace(values.min(), values.max(), bins), color="C0")
        ax.set_xscale("log")
    else:
        ax.hist(values, bins=bins, color="C0")
    ax.set_xlabel(_label(name), fontsize=8)
    ax.set_ylabel("runs", fontsize=8)
    _readable_ticks(ax.xaxis, log=_log_scale(values))
    ax.set_title(f"mean {np.mean(values):.4g}, std {np.std(values):.3g}", fontsize=8)


def scatter_grid(rows: list[dict[str, Any]], inputs: list[str], metrics: list[str]) -> Figure | None:
    inputs, metrics = inputs[:MAX_PANELS // 2], metrics[:SCATTER_METRICS]
    if not inputs or not metrics:
        return None
    figure = _new_figure("metrics against the inputs", len(inputs), len(metrics), height=2.2)
    axes = np.array(figure.subplots(len(inputs), len(metrics), squeeze=False))
    for i, name in enumerate(inputs):
        for j, metric in enumerate(metrics):
            _scatter(axes[i, j], _values(rows, name), _values(rows, metric), name, metric)
    return figure


def _scatter(ax, x: np.ndarray, y: np.ndarray, x_name: str, y_name: str) -> None:
    ax.scatter(x, y, s=10, color="C0", alpha=0.8)
    if _log_scale(y):
        ax.set_yscale("log")
    _readable_ticks(ax.xaxis, log=False)
    _readable_ticks(ax.yaxis, log=_log_scale(y))
    ax.set_xlabel(_label(x_name), fontsize=8)
    ax.set_ylabel(_label(y_name), fontsize=8)  # each panel its own pair: label both


def _readable_ticks(axis, log: bool) -> None:
    """Few ticks, and a common offset/exponent when values differ only in late digits
    (a conservation error of 1.5600e-4 +- 1e-7 would print as overlapping long numbers)."""
    axis.set_tick_params(labelsize=7)
    if log:
        return
    axis.set_major_locator(MaxNLocator(4))
    formatter = ScalarFormatter(useOffset=True)
    formatter.set_powerlimits((-3, 4))
    axis.set_major_formatter(formatter)
    axis.get_offset_text().set_fontsize(7)


# -- the report ----------------------------------------------------------------------------------
def campaign_figures(rows: list[dict[str, Any]]) -> dict[str, Figure]:
    complete = [row for row in rows if row.get("status") == "complete"]
    inputs, metrics = input_columns(complete), metric_columns(complete)
    made = {"metrics": histograms(complete, metrics, "key metrics over the complete runs"),
            "inputs": histograms(complete, inputs, "inputs as run (dispersed and swept values)"),
            "metrics_vs_inputs": scatter_grid(complete, inputs, metrics)}
    return {name: figure for name, figure in made.items() if figure is not None}


def write_campaign_report(rows: list[dict[str, Any]], out_dir: str | os.PathLike,
                          title: str = "propdyn campaign") -> list[Path]:
    """`<figure>.png` for each figure and `campaign.pdf`; their paths (PNGs, then the PDF)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return save_figures(out_dir, campaign_figures(rows), summary_page(rows, title), title,
                        PDF_NAME)


def summary_page(rows: list[dict[str, Any]], title: str) -> Figure:
    figure = Figure(figsize=(8.27, 11.69))  # A4 portrait
    FigureCanvasAgg(figure)
    figure.text(0.08, 0.94, title, fontsize=18, weight="bold", parse_math=False)
    figure.text(0.08, 0.90, "\n".join(_summary_lines(rows)), fontsize=9, family="monospace",
                va="top")
    return figure


def _summary_lines(rows: list[dict[str, Any]]) -> list[str]:
    statuses: dict[str, int] = {}
    for row in rows:
        statuses[str(row.get("status"))] = statuses.get(str(row.get("status")), 0) + 1
    lines = [f"{len(rows)} runs: " + ", ".join(f"{n} {s}" for s, n in statuses.items()), ""]
    complete = [row for row in rows if row.get("status") == "complete"]
    for name in metric_columns(complete):
        v = _values(complete, name)
        lines.append(f"{_label(name):<44} min {np.nanmin(v):<11.4g} mean {np.nanmean(v):<11.4g} "
                     f"max {np.nanmax(v):.4g}")
    failed = [row for row in rows if row.get("status") == "failed"]
    if failed:
        lines += ["", "failed runs:"]
        lines += [f"  {row['run_id']}: {_wrapped(str(row.get('message', '')))}"
                  for row in failed[:30]]
    return lines


def _wrapped(text: str, width: int = 90) -> str:
    return text if len(text) <= width else text[:width - 3] + "..."
