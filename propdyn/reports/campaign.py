"""The campaign report: how the key metrics are spread over the runs, and what drives them.

From the rows of campaign.csv (or the table file itself). Sweeps (no Monte Carlo): each
metric against the swept value (lines through the points, ticks at the values), a heat map
per metric for two swept fields. Monte Carlo: per metric a histogram with its empirical CDF
and the 5/50/95 % percentiles, the dispersions as drawn, and each input against the key
metrics; the summary page tables mean, sigma and the 1, 5, 50, 95, 99 % percentiles, lists
the dispersions, and gives the wall time as the campaign's cost (not as a metric). Angles in
degrees that straddle 0/360 are wrapped about their circular mean (no "mean RAAN 360").
One PNG per figure and `campaign.pdf`, pages of the run report's size, titled by the
scenario. Plain `Figure` objects on an Agg canvas (no pyplot, no display).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, ScalarFormatter

from propdyn.reports.document import save_figures
from propdyn.reports.figures import MARGINS, STYLE, new_figure
from propdyn.results.units import summary_unit

PDF_NAME = "campaign.pdf"
# The metrics a GNC engineer looks at first, in this order; others follow as found.
KEY_METRICS = ("final_attitude_error_deg", "final_angular_rate", "propellant_used",
               "final_mass", "rel_error_closed_angular_momentum", "rel_error_closed_linear_momentum")
SCATTER_METRICS = 4  # columns of the scatter grid
MAX_PANELS = 16  # per histogram figure
NOT_INPUTS = ("scenario", "mc_run")  # identify a run; not a parameter to plot against
PERCENTILES = (1, 5, 50, 95, 99)
COST = "wall_seconds"  # the campaign's cost: reported as such, not plotted as a metric
MAX_TICKS_AT_VALUES = 12  # a sweep of at most this many values gets a tick at each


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
def _grid_figure(title: str, panels: int, cols: int = 4, **grid):
    cols = max(1, min(cols, panels))
    rows = math.ceil(panels / cols)
    figure = new_figure(title)
    spacing = {"hspace": 0.55, "wspace": 0.35, **MARGINS, "right": 0.97, **grid}
    with rc_context(STYLE):
        axes = figure.subplots(rows, cols, squeeze=False, gridspec_kw=spacing).ravel()
    for ax in axes[panels:]:
        ax.set_visible(False)
    return figure, axes[:panels]


def _label(name: str) -> str:
    unit = summary_unit(name)
    return f"{name} [{unit}]" if unit not in ("", "-", "count") else name


def _log_scale(values: np.ndarray) -> bool:
    """Relative errors spread over decades: plotted on a log axis when all positive."""
    finite = values[np.isfinite(values)]
    return len(finite) > 1 and bool(np.all(finite > 0)) and finite.max() / finite.min() > 100


def wrapped_angles(name: str, values: np.ndarray) -> np.ndarray:
    """Angles [deg] that straddle 0/360 (a RAAN near 0) put within 180 deg of their circular
    mean, so that mean, sigma and histograms mean something; other columns unchanged."""
    finite = values[np.isfinite(values)]
    if not name.endswith("_deg") or not len(finite) or finite.min() < 0 or finite.max() > 360 \
            or np.ptp(finite) <= 180:
        return values
    radians = np.radians(finite)
    centre = np.degrees(np.arctan2(np.sin(radians).mean(), np.cos(radians).mean()))
    return (values - centre + 180.0) % 360.0 - 180.0 + centre


def metric_values(rows: list[dict[str, Any]], name: str) -> np.ndarray:
    return wrapped_angles(name, _values(rows, name))


def physics_metrics(rows: list[dict[str, Any]]) -> list[str]:
    return [name for name in metric_columns(rows) if name != COST]


def is_sweep(rows: list[dict[str, Any]]) -> bool:
    """No Monte Carlo run index: every row is one sweep point."""
    return not any("mc_run" in row for row in rows)


def histograms(rows: list[dict[str, Any]], names: list[str], title: str,
               ecdf: bool = True) -> Figure | None:
    """A histogram per column, with its empirical CDF (right axis) and the 5, 50 and 95 %
    percentiles (dashed)."""
    names = names[:MAX_PANELS]
    if not names:
        return None
    figure, axes = _grid_figure(title, len(names), wspace=0.6, right=0.94)
    for ax, name in zip(axes, names):
        _histogram(ax, metric_values(rows, name), name, ecdf)
    return figure


def _histogram(ax, values: np.ndarray, name: str, ecdf: bool) -> None:
    values = np.sort(values[np.isfinite(values)])
    bins = max(5, min(30, int(math.sqrt(len(values))) + 1))
    log = _log_scale(values)
    edges = np.geomspace(values.min(), values.max(), bins) if log else bins
    ax.hist(values, bins=edges, color="C0", alpha=0.75)
    if log:
        ax.set_xscale("log")
    for q in (5, 50, 95):
        ax.axvline(np.percentile(values, q), color="0.3", linestyle="--", linewidth=0.8)
    ax.set_xlabel(_label(name), fontsize=8)
    ax.set_ylabel("runs", fontsize=8)
    _readable_ticks(ax.xaxis, log=log, values=values)
    ax.set_title(f"mean {np.mean(values):.4g}, σ {np.std(values, ddof=1) if len(values) > 1 else 0:.3g}",
                 fontsize=8)
    if ecdf:
        cdf = ax.twinx()
        cdf.step(values, np.arange(1, len(values) + 1) / len(values), where="post", color="C3",
                 linewidth=1.0)
        cdf.set_ylim(0, 1.02)
        cdf.set_ylabel("ECDF", fontsize=7, color="C3")
        cdf.tick_params(labelsize=7, colors="C3")
        cdf.grid(False)


def scatter_grid(rows: list[dict[str, Any]], inputs: list[str], metrics: list[str]) -> Figure | None:
    inputs, metrics = inputs[:MAX_PANELS // 2], metrics[:SCATTER_METRICS]
    if not inputs or not metrics:
        return None
    figure, axes = _grid_figure("metrics against the inputs", len(inputs) * len(metrics),
                                cols=len(metrics))
    for k, (name, metric) in enumerate((i, m) for i in inputs for m in metrics):
        _scatter(axes[k], _values(rows, name), metric_values(rows, metric), name, metric)
    return figure


def _scatter(ax, x: np.ndarray, y: np.ndarray, x_name: str, y_name: str) -> None:
    ax.scatter(x, y, s=10, color="C0", alpha=0.8)
    if _log_scale(y):
        ax.set_yscale("log")
    _readable_ticks(ax.xaxis, log=False, values=x)
    _readable_ticks(ax.yaxis, log=_log_scale(y), values=y)
    ax.set_xlabel(_label(x_name), fontsize=8)
    ax.set_ylabel(_label(y_name), fontsize=8)  # each panel its own pair: label both


def sweep_lines(rows: list[dict[str, Any]], swept: str, metrics: list[str]) -> Figure | None:
    """Each metric against the swept value: points joined in order, a tick at each value."""
    metrics = metrics[:MAX_PANELS]
    if not metrics:
        return None
    x = _values(rows, swept)
    order = np.argsort(x)
    figure, axes = _grid_figure(f"metrics against the swept {swept}", len(metrics), cols=3)
    for ax, metric in zip(axes, metrics):
        y = metric_values(rows, metric)
        ax.plot(x[order], y[order], marker="o", markersize=4, color="C0")
        if _log_scale(y):
            ax.set_yscale("log")
        values = np.unique(x[np.isfinite(x)])
        if len(values) <= MAX_TICKS_AT_VALUES:
            ax.xaxis.set_major_locator(FixedLocator(values))
            ax.set_xticklabels([f"{v:.4g}" for v in values], rotation=45 if len(values) > 6
                               else 0, fontsize=7)
        else:
            _readable_ticks(ax.xaxis, log=False, values=x)
        _readable_ticks(ax.yaxis, log=_log_scale(y), values=y)
        ax.set_xlabel(_label(swept), fontsize=8)
        ax.set_ylabel(_label(metric), fontsize=8)
    return figure


def sweep_heat_maps(rows: list[dict[str, Any]], swept: list[str],
                    metrics: list[str]) -> Figure | None:
    """Two swept fields: one heat map per metric over the grid of their values."""
    metrics = metrics[:6]
    if len(swept) != 2 or not metrics:
        return None
    x, y = _values(rows, swept[0]), _values(rows, swept[1])
    xs, ys = np.unique(x[np.isfinite(x)]), np.unique(y[np.isfinite(y)])
    figure, axes = _grid_figure(f"metrics over {swept[0]} x {swept[1]}", len(metrics), cols=3)
    for ax, metric in zip(axes, metrics):
        z = metric_values(rows, metric)
        grid = np.full((len(ys), len(xs)), np.nan)
        for xv, yv, zv in zip(x, y, z):
            if np.isfinite(xv) and np.isfinite(yv):
                grid[np.searchsorted(ys, yv), np.searchsorted(xs, xv)] = zv
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [f"{v:.4g}" for v in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{v:.4g}" for v in ys], fontsize=7)
        if grid.size <= 64:
            digits = _digits(z)
            for (i, j), value in np.ndenumerate(grid):
                if np.isfinite(value):
                    ax.text(j, i, f"{value:.{digits}g}", ha="center", va="center", fontsize=6,
                            color="w")
        ax.set_xlabel(_label(swept[0]), fontsize=8)
        ax.set_ylabel(_label(swept[1]), fontsize=8)
        ax.set_title(_label(metric), fontsize=8)
        ax.grid(False)
        _readable_ticks(figure.colorbar(image, ax=ax, shrink=0.9).ax.yaxis, log=False, values=z)
    return figure


def _digits(values: np.ndarray) -> int:
    """Significant digits that tell the values apart (829.947 vs 829.943, not 830 and 830)."""
    finite = values[np.isfinite(values)]
    spread = np.ptp(finite) if len(finite) else 0.0
    if not len(finite) or spread == 0 or np.abs(finite).max() == 0:
        return 3
    return int(min(8, max(3, np.ceil(np.log10(np.abs(finite).max() / spread)) + 2)))


def _readable_ticks(axis, log: bool, values: np.ndarray | None = None) -> None:
    """Few ticks; very small or large values written in full on each tick ("2.1e-10"), not
    with an exponent label that collides with the axis label; never an offset."""
    axis.set_tick_params(labelsize=7)
    if log:
        return
    axis.set_major_locator(MaxNLocator(4))
    finite = np.abs(values[np.isfinite(values)]) if values is not None else np.array([])
    if len(finite) and (finite.max() < 1e-3 or finite.max() >= 1e5):
        axis.set_major_locator(MaxNLocator(3))
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
        return
    formatter = ScalarFormatter(useOffset=False)
    formatter.set_powerlimits((-3, 5))
    axis.set_major_formatter(formatter)
    axis.get_offset_text().set_fontsize(7)


# -- the report ----------------------------------------------------------------------------------
def campaign_figures(rows: list[dict[str, Any]]) -> dict[str, Figure]:
    complete = [row for row in rows if row.get("status") == "complete"]
    inputs, metrics = input_columns(complete), physics_metrics(complete)
    with rc_context(STYLE):
        if is_sweep(complete) and 1 <= len(inputs) <= 2:
            made = {"sweep": sweep_lines(complete, inputs[0], metrics) if len(inputs) == 1
                    else sweep_heat_maps(complete, inputs, metrics)}
        else:
            made = {"metrics": histograms(complete, metrics,
                                          "key metrics over the complete runs (histogram, ECDF, "
                                          "5/50/95 % dashed)"),
                    "inputs": histograms(complete, inputs, "inputs as run (dispersed and swept "
                                                           "values)", ecdf=False),
                    "metrics_vs_inputs": scatter_grid(complete, inputs, metrics)}
    return {name: figure for name, figure in made.items() if figure is not None}


def campaign_title(rows: list[dict[str, Any]], title: str) -> str:
    """Named by the scenario(s) run; the given title (the campaign folder) follows."""
    scenarios = list(dict.fromkeys(str(row["scenario"]) for row in rows if "scenario" in row))
    if not scenarios:
        return title
    named = ", ".join(scenarios[:3]) + (" ..." if len(scenarios) > 3 else "")
    return f"{named}: {title}" if title else named


def write_campaign_report(rows: list[dict[str, Any]], out_dir: str | os.PathLike,
                          title: str = "propdyn campaign") -> list[Path]:
    """`<figure>.png` for each figure and `campaign.pdf`; their paths (PNGs, then the PDF)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    title = campaign_title(rows, title)
    return save_figures(out_dir, campaign_figures(rows), summary_page(rows, title), title,
                        PDF_NAME)


def summary_page(rows: list[dict[str, Any]], title: str) -> Figure:
    figure = new_figure("")
    figure.text(0.05, 0.94, title, fontsize=16, weight="bold", parse_math=False)
    figure.text(0.05, 0.89, "\n".join(_summary_lines(rows)), fontsize=8, family="monospace",
                va="top")
    return figure


def statistics_rows(rows: list[dict[str, Any]], names: list[str]) -> list[str]:
    head = f"{'':<44} {'mean':>11} {'sigma':>10}" + "".join(f" {f'p{q}':>10}" for q in PERCENTILES)
    lines = [head]
    for name in names:
        v = metric_values(rows, name)
        v = v[np.isfinite(v)]
        if not len(v):
            continue
        sigma = np.std(v, ddof=1) if len(v) > 1 else 0.0
        cells = "".join(f" {p:>10.4g}" for p in np.percentile(v, PERCENTILES))
        lines.append(f"{_label(name)[:44]:<44} {np.mean(v):>11.5g} {sigma:>10.3g}{cells}")
    return lines


def _summary_lines(rows: list[dict[str, Any]]) -> list[str]:
    statuses: dict[str, int] = {}
    for row in rows:
        statuses[str(row.get("status"))] = statuses.get(str(row.get("status")), 0) + 1
    lines = [f"{len(rows)} runs: " + ", ".join(f"{n} {s}" for s, n in statuses.items())]
    cost = _values(rows, COST)
    cost = cost[np.isfinite(cost)]
    if len(cost):
        lines.append(f"cost: {cost.sum():.4g} s of wall time simulating, {cost.mean():.3g} s per "
                     f"run (max {cost.max():.3g} s)")
    complete = [row for row in rows if row.get("status") == "complete"]
    inputs = input_columns(complete)
    kind = "sweep" if is_sweep(complete) else "Monte Carlo"
    lines += ["", f"{kind}: statistics of the key metrics over the {len(complete)} complete runs"]
    lines += statistics_rows(complete, physics_metrics(complete))
    if inputs:
        lines += ["", "dispersed or swept inputs (as run)" + " " * 10
                  + f"{'min':>11} {'max':>11} {'mean':>11} {'sigma':>10}"]
        for name in inputs:
            v = _values(complete, name)
            v = v[np.isfinite(v)]
            lines.append(f"  {name[:42]:<42} {v.min():>11.5g} {v.max():>11.5g} {v.mean():>11.5g} "
                         f"{np.std(v, ddof=1) if len(v) > 1 else 0:>10.3g}")
    failed = [row for row in rows if row.get("status") == "failed"]
    if failed:
        lines += ["", "failed runs:"]
        lines += [f"  {row['run_id']}: {_wrapped(str(row.get('message', '')))}"
                  for row in failed[:20]]
    return lines


def _wrapped(text: str, width: int = 110) -> str:
    return text if len(text) <= width else text[:width - 3] + "..."
