"""The run report: one PNG per figure the run has data for, and one PDF with a summary page
followed by the same figures."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from propdyn.engine.output import Result
from propdyn.reports.figures import FIGURES, members

PDF_NAME = "report.pdf"
SHOWN_KEY_FIGURES = ("final_mass", "propellant_used")  # on their own lines of the summary
PNG_DPI = 110


def write_report(result: Result, out_dir: str | os.PathLike, title: str | None = None,
                 scenario_toml: str | None = None) -> list[Path]:
    """Write `<figure>.png` for each figure and `report.pdf`; return their paths (PNGs in
    report order, then the PDF). The scenario text defaults to the one stored in a result
    read from file (`StoredResult.scenario_toml`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    toml_text = scenario_toml if scenario_toml is not None else getattr(result, "scenario_toml", "")
    scenario = _parse_scenario(toml_text)
    title = title or scenario.get("name") or "propdyn run"
    figures = {name: figure for name, make in FIGURES.items()
               if (figure := make(result)) is not None}
    return save_figures(out_dir, figures, summary_page(result, title, scenario), title, PDF_NAME)


def save_figures(out_dir: Path, figures: dict[str, Figure], first_page: Figure, title: str,
                 pdf_name: str) -> list[Path]:
    """`<name>.png` per figure, then one PDF: the first page, then the figures. The paths
    written (PNGs, then the PDF)."""
    written = []
    for name, figure in figures.items():
        written.append(out_dir / f"{name}.png")
        figure.savefig(written[-1], dpi=PNG_DPI)
    written.append(out_dir / pdf_name)
    with PdfPages(written[-1], metadata={"Title": title, "Creator": "propdyn"}) as pdf:
        pdf.savefig(first_page)
        for figure in figures.values():
            pdf.savefig(figure)
    return written


def _parse_scenario(text: str) -> dict:
    """The scenario as run; a report is still worth writing when the text is absent or odd."""
    try:
        return tomllib.loads(text) if text else {}
    except tomllib.TOMLDecodeError:
        return {}


# -- the summary page ---------------------------------------------------------------------------
def summary_page(result: Result, title: str, scenario: dict) -> Figure:
    figure = Figure(figsize=(8.27, 11.69))  # A4 portrait
    FigureCanvasAgg(figure)
    # parse_math=False: a user's text ("a $\frac{$ b") is drawn as written, never as mathtext
    figure.text(0.08, 0.94, title, fontsize=18, weight="bold", parse_math=False)
    description = scenario.get("description", "")
    if description:
        # wrapped text measures its lines as mathtext whatever parse_math says: escape "$"
        figure.text(0.08, 0.91, description.replace("$", r"\$"), fontsize=11, style="italic",
                    wrap=True)
    lines = _summary_lines(result, scenario)
    figure.text(0.08, 0.87, "\n".join(lines), fontsize=9.5, family="monospace", va="top",
                parse_math=False)
    return figure


def _summary_lines(result: Result, scenario: dict) -> list[str]:
    rows = _run_rows(result, scenario) + [("", "")] + _figure_rows(result)
    rows += [("", ""), ("integrator statistics", "")] + _stats_rows(result)
    others = [(f"  {key}", _number(value)) for key, value in result.summary.items()
              if key not in SHOWN_KEY_FIGURES and "error" not in key]
    if others:
        rows += [("", ""), ("other key figures", "")] + others
    width = max(len(label) for label, _ in rows)
    return [f"{label:<{width}}  {value}" if label else "" for label, value in rows]


def _run_rows(result: Result, scenario: dict) -> list[tuple[str, str]]:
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
    return f"{len(names)}" + (f" ({', '.join(names)})" if names else "")


def _figure_rows(result: Result) -> list[tuple[str, str]]:
    summary = result.summary
    final_mass = summary.get("final_mass")
    if final_mass is None and "hub/mass" in result and len(result.time):
        final_mass = float(result["hub/mass"][-1])
    rows = [("final mass", _number(final_mass, "kg")),
            ("propellant used", _number(summary.get("propellant_used"), "kg"))]
    errors = [(key, value) for key, value in summary.items() if "error" in key]
    rows += [("conservation", "worst relative change over the run" if errors
              else "(none reported)")]
    rows += [(f"  {key}", _number(value)) for key, value in errors]
    return rows


def _stats_rows(result: Result) -> list[tuple[str, str]]:
    stats = result.stats
    return [("  wall time", _seconds(stats.wall_seconds)), ("  steps", f"{stats.steps}"),
            ("  rejected steps", f"{stats.rejected_steps}"),
            ("  rhs evaluations", f"{stats.rhs_evaluations}"),
            ("  segments", f"{stats.segments}")]


def _number(value, unit: str = "") -> str:
    if value is None:
        return "-"
    text = f"{value:.6g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.3e}"
    return f"{text} {unit}".strip()


def _seconds(value) -> str:
    if value is None:
        return "-"
    value = float(value)
    if value >= 3600:
        return f"{value:.6g} s ({value / 3600:.3g} h)"
    return f"{value:.6g} s"
