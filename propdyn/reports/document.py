"""The run report: one PNG per figure the run has data for, and one PDF with a summary page
followed by the same figures. Given several results, the same figures with the runs
overlaid, their differences (two runs) and a side-by-side summary table.

Every page has one size (figures.PAGE_SIZE) and the same fixed margins.
"""

from __future__ import annotations

import os
from pathlib import Path
from functools import partial
from typing import Callable, Sequence

from matplotlib.figure import Figure

from propdyn.engine.output import Result
from propdyn.reports.figures import Run, figure_makers, members, new_figure, parse_scenario
from propdyn.reports.pages import save_pages
from propdyn.results.units import COUNT, is_count, summary_unit

PDF_NAME = "report.pdf"
SHOWN_KEY_FIGURES = ("final_mass", "propellant_used")  # on their own lines of the summary
MAX_EVENT_ROWS = 24
PNG_COMPRESSION = 3  # zlib level: files 20 % larger than level 6, encoded 40 % faster


def write_report(result: Result | Sequence[Result], out_dir: str | os.PathLike,
                 title: str | None = None, scenario_toml: str | None = None,
                 labels: Sequence[str] | None = None) -> list[Path]:
    """Write `<figure>.png` for each figure and `report.pdf`; return their paths (PNGs in
    report order, then the PDF). The scenario text defaults to the one stored in a result
    read from file (`StoredResult.scenario_toml`). A list of results gives the comparison
    report (`labels` name the runs; default: their scenario names, or file names)."""
    if isinstance(result, (list, tuple)):
        from propdyn.reports.comparison import write_comparison_report

        return write_comparison_report(result, out_dir, labels=labels, title=title)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    toml_text = scenario_toml if scenario_toml is not None else getattr(result, "scenario_toml", "")
    run = Run(result, scenario=parse_scenario(toml_text or ""))
    title = title or run.scenario.get("name") or "propdyn run"
    # each figure made where it is drawn (reports/parallel_pages.py: two processes)
    return save_figures(out_dir, figure_makers(run), partial(summary_page, run, title), title,
                        PDF_NAME)


def save_figures(out_dir: Path, figures: dict[str, Figure | Callable[[], Figure | None]],
                 first_page: Figure | list[Figure] | Callable[[], Figure], title: str,
                 pdf_name: str, workers: int | None = None) -> list[Path]:
    """`<name>.png` per figure, then one PDF: the first page(s), then the figures. A figure
    (or the first page) may be given as the function that makes it (None: no such figure),
    called where the page is drawn. The paths written (PNGs, then the PDF); `workers`: see
    pages.save_pages."""
    first = first_page if isinstance(first_page, list) else [first_page]
    pdf = out_dir / pdf_name
    # each figure drawn once, for its PNG and its PDF page (reports/pages.py)
    made = save_pages([_page(page, None) for page in first]
                      + [_page(figure, out_dir / f"{name}.png")
                         for name, figure in figures.items()],
                      pdf, metadata={"Title": title, "Creator": "propdyn"},
                      png_kwargs={"compress_level": PNG_COMPRESSION}, workers=workers)
    pngs = [out_dir / f"{name}.png" for name, done in zip(figures, made[len(first):]) if done]
    return [*pngs, pdf]


def _page(figure: Figure | Callable[[], Figure | None], png: Path | None):
    """A page for save_pages: (figure, png, in the PDF), or the function that makes it."""
    if not callable(figure):
        return figure, png, True
    return partial(_made_page, figure, png)


def _made_page(make: Callable[[], Figure | None], png: Path | None):
    figure = make()
    return None if figure is None else (figure, png, True)


# -- the summary page ---------------------------------------------------------------------------
def summary_page(run: Run | Result, title: str, scenario: dict | None = None) -> Figure:
    """Title and description; left: the run (status, duration, integrator, mass model, parts,
    integrator statistics); right: every key figure with its unit, then the events."""
    run = run if isinstance(run, Run) else Run(run, scenario=scenario or {})
    figure = new_figure("")
    # parse_math=False: a user's text ("a $\frac{$ b") is drawn as written, never as mathtext
    figure.text(0.05, 0.94, title, fontsize=18, weight="bold", parse_math=False)
    description = run.scenario.get("description", "")
    if description:
        # wrapped text measures its lines as mathtext whatever parse_math says: escape "$"
        figure.text(0.05, 0.905, description.replace("$", r"\$"), fontsize=11, style="italic",
                    wrap=True)
    left = _table(_run_rows(run) + [("", "")] + [("integrator statistics", "")]
                  + _stats_rows(run.result))
    figure.text(0.05, 0.86, "\n".join(left), fontsize=9, family="monospace", va="top",
                parse_math=False)
    right = _table(key_figure_rows(run.result)) + [""] + event_lines(run)
    figure.text(0.52, 0.86, "\n".join(right), fontsize=9, family="monospace", va="top",
                parse_math=False)
    return figure


def _table(rows: list[tuple[str, str]]) -> list[str]:
    width = max((len(label) for label, _ in rows), default=0)
    return [f"{label:<{width}}  {value}" if label else "" for label, value in rows]


def _run_rows(run: Run) -> list[tuple[str, str]]:
    result, scenario = run.result, run.scenario
    simulation = scenario.get("simulation", {})
    attrs = getattr(result, "attrs", {})
    rows = [
        ("scenario", str(scenario.get("name", "(unknown)"))),
        ("status", result.status + (f": {result.message}" if result.message else "")),
        ("duration", _seconds(simulation.get("duration"))),
        ("simulated", _seconds(float(result.time[-1] - result.time[0]))
         if len(result.time) else "nothing"),
        ("samples", f"{len(result.time)}"),
        ("integrator", str(simulation.get("integrator", "(default)"))),
        ("mass model", str(simulation.get("mass_model", "(default)"))),
        ("central body", str(scenario.get("environment", {}).get("central_body", "none"))),
        ("tanks", _names(result, "tank", "mass")),
        ("thrusters", _names(result, "thruster", "thrust")),
        ("pendulums", _names(result, "pendulum", "phi")),
    ]
    for key in ("created_utc", "propdyn_version", "scenario_sha256"):
        if key in attrs:
            text = str(attrs[key])  # a sha256 would run off the page: its prefix identifies it
            rows.append((key.replace("_", " "), text if len(text) <= 40 else text[:16] + "..."))
    return rows


def _names(result: Result, group: str, leaf: str) -> str:
    names = members(result, group, leaf)
    shown = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
    return f"{len(names)}" + (f" ({shown})" if names else "")


def key_figure_rows(result: Result) -> list[tuple[str, str]]:
    """The key figures with units: mass first, then the others in the engine's order,
    conservation errors last."""
    summary = dict(result.summary)
    if "final_mass" not in summary and "hub/mass" in result and len(result.time):
        summary["final_mass"] = float(result["hub/mass"][-1])
    rows = [("key figures", "")]
    rows += [(f"  {key}", format_value(key, summary.get(key))) for key in SHOWN_KEY_FIGURES]
    rows += [(f"  {key}", format_value(key, value)) for key, value in summary.items()
             if key not in SHOWN_KEY_FIGURES and not key.startswith("rel_error")]
    errors = [(f"  {key}", format_value(key, value)) for key, value in summary.items()
              if key.startswith("rel_error")]
    if errors:
        rows += [("", ""), ("conservation (worst relative change)", "")] + errors
    return rows


def event_lines(run: Run) -> list[str]:
    lines = ["events" if run.events else "events: none"]
    lines += [f"  t = {when:<12.6g} s  {what}" for when, what in run.events[:MAX_EVENT_ROWS]]
    if len(run.events) > MAX_EVENT_ROWS:
        lines.append(f"  ... and {len(run.events) - MAX_EVENT_ROWS} more")
    lines += ["", "burns (main engines)" if run.burns else "burns: none"]
    lines += [f"  {start:.6g} s to {end:.6g} s ({end - start:.4g} s)"
              for start, end in run.burns[:MAX_EVENT_ROWS]]
    return lines


def _stats_rows(result: Result) -> list[tuple[str, str]]:
    stats = result.stats
    return [("  wall time", _seconds(stats.wall_seconds)), ("  steps", f"{stats.steps}"),
            ("  rejected steps", f"{stats.rejected_steps}"),
            ("  rhs evaluations", f"{stats.rhs_evaluations}"),
            ("  segments", f"{stats.segments}")]


def format_value(key: str, value) -> str:
    """A key figure with its unit (counts as integers)."""
    if value is None:
        return "-"
    unit = summary_unit(key)
    if is_count(key) and value == value:
        return f"{int(round(value))}"
    text = _number(value)
    return f"{text} {unit}".strip() if unit not in ("", "-", COUNT) else text


def _number(value) -> str:
    value = float(value)
    return f"{value:.6g}" if abs(value) >= 1e-3 or value == 0 or value != value \
        else f"{value:.3e}"


def _seconds(value) -> str:
    if value is None:
        return "-"
    value = float(value)
    if value >= 3600:
        return f"{value:.6g} s ({value / 3600:.3g} h)"
    return f"{value:.6g} s"
