"""One function per figure: each takes one run or several (a `Result`, a `Run`, or a list of
them, overlaid) and returns a matplotlib Figure, or None when the runs lack what the figure
shows. `FIGURES` lists them in report order.

Figures are plain `matplotlib.figure.Figure` objects on an Agg canvas: no pyplot, so no global
figure registry to leak from and no display needed (batch machines, CI). Every figure has the
same size (one PDF page size), legends sit outside the axes, tick labels carry no offset, and
every time axis shows the burns (shaded) and the events (dotted lines) of the run.
"""

from __future__ import annotations

import re
import textwrap
import tomllib
from dataclasses import dataclass, field
from functools import partial
from typing import Callable, Sequence

import numpy as np
from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, MaxNLocator, NullFormatter

from propdyn.engine.output import Result
from propdyn.results.rotations import mrp_to_dcm, principal_angle_deg

PAGE_SIZE = (11.69, 8.27)  # [in] A4 landscape: every figure, so every PDF page, is this size
PAGE_DPI = 110
MAX_POINTS = 2000  # rows kept per curve: about two per pixel column of a full-width axes
COMPONENTS = ("x", "y", "z")
AXISYMMETRY_TOLERANCE = 1e-6
# X(0) below this fraction of max |X| is "zero" (roundoff of a body at rest or at N's origin):
# dividing by it would turn noise into huge relative variations.
NEGLIGIBLE_START = 1e-6
LOG_FLOOR = 1e-16  # below this fraction of a log panel's peak, values are drawn at the floor
RELATIVE_FLOOR = 1e-17  # relative errors: below double precision's resolution, nothing to see
LINESTYLES = ("-", "--", ":", "-.")
LEGEND_WIDTH = 30  # characters per legend line: longer labels wrap (the legend is outside)
SLOSH_ZOOM = 300.0  # [s] the slosh figure's zoomed window: the first five minutes
ON_FRACTION = 1e-3  # a thruster is firing above this fraction of its largest thrust
STYLE = {
    "axes.formatter.useoffset": False,  # "+8.299e2" offsets: never
    "axes.formatter.limits": (-4, 6),
    "axes.grid": True, "grid.alpha": 0.3, "axes.titlesize": 10, "axes.labelsize": 9.5,
    "legend.fontsize": 8, "legend.frameon": False, "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5, "lines.linewidth": 1.1,
}
BURN_COLOUR, EVENT_COLOUR = "tab:orange", "0.25"


# -- runs and their time axis --------------------------------------------------------------------
def parse_scenario(text: str) -> dict:
    """The scenario as run; a report is still worth writing when the text is absent or odd."""
    try:
        return tomllib.loads(text) if text else {}
    except tomllib.TOMLDecodeError:
        return {}


@dataclass
class Run:
    """One result with what every figure needs from it: its label, its scenario (parsed from
    the text stored in the result), its burn intervals and its events [s]."""

    result: Result
    label: str = ""
    scenario: dict = field(default_factory=dict)
    burns: list[tuple[float, float]] = field(init=False)
    events: list[tuple[float, str]] = field(init=False)

    def __post_init__(self) -> None:
        if not self.scenario:
            self.scenario = parse_scenario(getattr(self.result, "scenario_toml", "") or "")
        self.label = self.label or str(self.scenario.get("name", "run"))
        self.burns = burn_intervals(self.result, control_thrusters(self.scenario))
        self.events = run_events(self.result)

    def __contains__(self, name: str) -> bool:
        return name in self.result

    def __getitem__(self, name: str) -> np.ndarray:
        return self.result[name]

    @property
    def time(self) -> np.ndarray:
        return self.result.time


def as_runs(runs: Result | Run | Sequence[Result | Run]) -> list[Run]:
    items = list(runs) if isinstance(runs, (list, tuple)) else [runs]
    return [item if isinstance(item, Run) else Run(item) for item in items]


def control_thrusters(scenario: dict) -> list[str]:
    return list(scenario.get("control", {}).get("thrusters", []))


def burn_intervals(result: Result, acs: list[str]) -> list[tuple[float, float]]:
    """[start, end] of each firing of a thruster that is not an attitude-control one (the
    main engines: open-loop burns), from its thrust series."""
    if not len(result.time):
        return []
    firing = np.zeros(len(result.time), dtype=bool)
    for name in members(result, "thruster", "thrust"):
        if name not in acs:
            firing |= firing_samples(result[f"thruster/{name}/thrust"])
    return [(float(result.time[a]), float(result.time[b])) for a, b in _runs_of(firing)]


def firing_samples(thrust: np.ndarray) -> np.ndarray:
    """Samples where a thruster fires: above ON_FRACTION of its largest thrust."""
    thrust = _magnitude(thrust)
    peak = float(thrust.max(initial=0.0))
    return thrust > ON_FRACTION * peak if peak > 0 else np.zeros(len(thrust), dtype=bool)


def _runs_of(on: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) sample index of each run of True."""
    edges = np.diff(np.concatenate([[0], on.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), stops.tolist()))


EVENT_TEXT = re.compile(r"^\s*t\s*=\s*([-+0-9.eE]+)\s*s\s*:\s*(.*)$")
SHADED_EVENT = re.compile(r"^burn \d+ .*\b(start|stop)\b")  # burns are shaded, not lined


def run_events(result: Result) -> list[tuple[float, str]]:
    """(time, what) of each event: those the result records (`events`, e.g. "t=41.2 s: tank
    'main' empty"), else the instants the tanks run empty, found from the tank masses."""
    recorded = []
    for text in getattr(getattr(result, "stats", None), "events", []) or []:
        match = EVENT_TEXT.match(str(text))
        if match and not SHADED_EVENT.match(match.group(2)):
            recorded.append((float(match.group(1)), match.group(2).strip()))
    if recorded:
        return sorted(recorded)
    derived = []
    for tank in members(result, "tank", "mass"):
        mass = result[f"tank/{tank}/mass"]
        if len(mass) and mass[0] > 0:
            empty = np.flatnonzero(mass <= 1e-9 * mass[0])
            if len(empty):
                derived.append((float(result.time[empty[0]]), f"tank '{tank}' empty"))
    return sorted(derived)


def _time_scale(span: float) -> tuple[float, str]:
    """Seconds for short runs; minutes, hours or days when seconds would be unreadable."""
    if span > 2 * 86400:
        return 86400.0, "days"
    if span > 7200:
        return 3600.0, "h"
    if span > 1800:
        return 60.0, "min"
    return 1.0, "s"


def envelope_rows(values: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Rows to plot: the first, the last, and each bucket's minimum and maximum of every
    component. Fast oscillations (a spinning body's attitude) keep their envelope, where
    taking every k-th sample would alias them into slow false waves."""
    n = len(values)
    if n <= max_points:
        return np.arange(n)
    flat = values.reshape(n, -1)
    width = flat.shape[1]
    size = int(np.ceil(n * 2 * width / max_points))
    whole = (n // size) * size
    blocks = flat[:whole].reshape(-1, size, width)
    offsets = (np.arange(len(blocks)) * size)[:, None]
    picks = np.zeros(n, dtype=bool)
    picks[(blocks.argmin(axis=1) + offsets).ravel()] = True
    picks[(blocks.argmax(axis=1) + offsets).ravel()] = True
    if whole < n:
        tail = flat[whole:]
        picks[tail.argmin(axis=0) + whole] = picks[tail.argmax(axis=0) + whole] = True
    picks[0] = picks[-1] = True
    return np.flatnonzero(picks)  # sorted, unique: no np.unique sort


# Fixed margins (fractions of the page): the same on every page, room on the right for the
# legends. A layout engine (constrained/tight) would cost about half the drawing time.
MARGINS = {"left": 0.075, "right": 0.815, "bottom": 0.075, "top": 0.895}
SPACING = {"hspace": 0.12, "wspace": 0.45}  # panels sharing a time axis (inner labels hidden)
SPACING_LABELLED = {"hspace": 0.36, "wspace": 0.45}  # every panel with its own time labels


def new_figure(title: str) -> Figure:
    """A page-size figure on an Agg canvas."""
    figure = Figure(figsize=PAGE_SIZE, dpi=PAGE_DPI)
    FigureCanvasAgg(figure)
    figure.subplots_adjust(**MARGINS)
    figure.suptitle(title, fontsize=13, y=0.975, parse_math=False)
    return figure


class Page:
    """One figure for one or more runs: a common time scale, one colour per run (or, for a
    single run, per member: tank, thruster, component) and the burn/event marks."""

    def __init__(self, runs: list[Run], title: str):
        self.runs = runs
        spans = [float(run.time[-1] - run.time[0]) for run in runs if len(run.time)]
        self.scale, self.time_unit = _time_scale(max(spans, default=0.0))
        self.figure = new_figure(title)

    @property
    def overlay(self) -> bool:
        return len(self.runs) > 1

    def subplots(self, rows: int = 1, cols: int = 1, sharex: bool = False, **kwargs) -> list:
        spacing = SPACING if sharex or rows == 1 else SPACING_LABELLED
        grid = {**MARGINS, **spacing, **kwargs.pop("gridspec_kw", {})}
        if "width_ratios" in kwargs:
            grid["width_ratios"] = kwargs.pop("width_ratios")
        with rc_context(STYLE):
            axes = self.figure.subplots(rows, cols, squeeze=False, sharex=sharex,
                                        gridspec_kw=grid, **kwargs)
        return list(axes.ravel())

    def t(self, run: Run) -> np.ndarray:
        return run.time / self.scale

    def line(self, axes, k: int, values: np.ndarray, member: int = 0, label: str = "",
             time: np.ndarray | None = None, log: bool = False, floor: float | None = None,
             **kwargs):
        """Draw run k's `values` against time, thinned by envelope to MAX_POINTS rows. On a
        log axis, values below `floor` (default LOG_FLOOR of the peak) are drawn at it."""
        run = self.runs[k]
        t = self.t(run) if time is None else time
        values = np.asarray(values, dtype=float)
        if log:
            peak = float(np.nanmax(values, initial=0.0))
            lowest = peak * LOG_FLOOR if peak > 0 else LOG_FLOOR
            values = np.maximum(values, max(lowest, floor or 0.0))
        rows = envelope_rows(values)
        style = {"color": f"C{k if self.overlay else member}",
                 "linestyle": LINESTYLES[member % len(LINESTYLES)] if self.overlay else "-"}
        style.update(kwargs)
        name = label if not self.overlay else textwrap.fill(
            f"{run.label}: {label}" if label else run.label, LEGEND_WIDTH)
        return axes.plot(t[rows], values[rows], label=name or None, **style)

    def finish_time_axis(self, axes, xlabel: bool = True, marks: bool = True) -> None:
        """Time label; each run's burns shaded and events marked; legend outside the axes."""
        if xlabel:
            axes.set_xlabel(f"time [{self.time_unit}]")
        if marks:
            self.mark(axes)
        legend(axes)

    def finish_stack(self, panels) -> None:
        """A column of panels sharing the time axis: each finished, the time label on the
        bottom one, the events' names along the top one."""
        for axes in panels:
            self.finish_time_axis(axes, xlabel=axes is panels[-1])
        self.label_events(panels[0])

    def mark(self, axes) -> None:
        shaded: set[tuple[float, float]] = set()  # overlaid runs often burn alike: once
        for k, run in enumerate(self.runs):
            for start, end in run.burns:
                if (round(start, 6), round(end, 6)) in shaded:
                    continue
                shaded.add((round(start, 6), round(end, 6)))
                axes.axvspan(start / self.scale, end / self.scale, color=BURN_COLOUR,
                             alpha=0.12, linewidth=0, zorder=0)
            for when, _ in run.events:
                axes.axvline(when / self.scale, color=f"C{k}" if self.overlay else EVENT_COLOUR,
                             linestyle=":", linewidth=1.0, zorder=1)
        axes._propdyn_burns = bool(shaded)  # legend() adds a "burn" entry

    def label_events(self, axes) -> None:
        """The events' names, written once, along their lines in the top panel (wrapped
        into lines side by side where one line would run past the panel's foot, under the
        next panel)."""
        for k, run in enumerate(self.runs):
            for when, what in run.events:
                axes.annotate(_fit_height(what, axes, EVENT_FONTSIZE),
                              xy=(when / self.scale, 1.0), xycoords=("data", "axes fraction"),
                              xytext=(2, -3), textcoords="offset points", rotation=90,
                              va="top", ha="left", fontsize=EVENT_FONTSIZE,
                              color=f"C{k}" if self.overlay else EVENT_COLOUR,
                              bbox={"facecolor": "white", "alpha": 0.9, "linewidth": 0,
                                    "pad": 0.5})


EVENT_FONTSIZE = 7
CHAR_WIDTH_EM = 0.62  # a wide average character of the sans-serif face, in em


def _fit_height(text: str, axes, fontsize: float) -> str:
    """`text` wrapped so that each line, written upwards, fits the axes' height."""
    height_pt = axes.get_position().height * axes.figure.get_figheight() * 72.0
    width = max(12, int((height_pt - 8.0) / (CHAR_WIDTH_EM * fontsize)))
    return "\n".join(textwrap.wrap(text, width)) or text


def legend(axes) -> None:
    """Outside the axes, on the right: a legend never hides data."""
    handles, labels = axes.get_legend_handles_labels()
    if getattr(axes, "_propdyn_burns", False) and axes is axes.figure.axes[0]:
        handles.append(Patch(color=BURN_COLOUR, alpha=0.25))
        labels.append("burn")
    if handles:
        axes.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                    borderaxespad=0.0)


def unit_text(units: str) -> str:
    return units if units.strip() else "-"


def _has(runs: list[Run], *names: str) -> bool:
    return any(len(run.time) > 0 and all(name in run for name in names) for run in runs)


def _with(runs: list[Run], *names: str) -> list[tuple[int, Run]]:
    return [(k, run) for k, run in enumerate(runs)
            if len(run.time) > 0 and all(name in run for name in names)]


def members(result: Result, group: str, leaf: str) -> list[str]:
    """Names of the tanks/thrusters/pendulums that have `group/<name>/leaf`, in layout order."""
    found = []
    for series in result.layout:
        parts = series.split("/")
        if len(parts) == 3 and parts[0] == group and parts[2] == leaf:
            found.append(parts[1])
    return found


def _magnitude(values: np.ndarray) -> np.ndarray:
    return values if values.ndim == 1 else np.linalg.norm(values.reshape(len(values), -1), axis=1)


SUPERSCRIPTS = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def decade_label(value: float, _position=None) -> str:
    """10⁻¹² in plain Unicode: the default log labels are mathtext, whose parsing was the
    largest single cost of a report."""
    if value <= 0:
        return ""
    exponent = np.log10(value)
    if abs(exponent - round(exponent)) > 1e-6:
        return ""
    return "1" if round(exponent) == 0 else "10" + str(int(round(exponent))).translate(SUPERSCRIPTS)


def _log_axis(axes) -> None:
    axes.set_yscale("log")
    axes.yaxis.set_major_formatter(FuncFormatter(decade_label))
    axes.yaxis.set_minor_formatter(NullFormatter())
    axes.grid(True, which="major", alpha=0.3)


def fixed_title(axes, text: str, **kwargs) -> None:
    """A title at the top of the axes (y given): matplotlib then skips placing it above the
    axis' decorations, which lays out every tick label of the axes once more per draw. Only
    for axes with no offset text and no tick labels on top (log axes, thruster rows)."""
    axes.set_title(text, y=1.0, **kwargs)


def _spans_decades(values: np.ndarray, decades: float = 2.0) -> bool:
    positive = np.abs(values[np.isfinite(values)])
    positive = positive[positive > 0]
    return len(positive) > 1 and np.log10(positive.max() / positive.min()) > decades


# -- attitude -------------------------------------------------------------------------------------
def is_controlled(run: Run) -> bool:
    return "control/sigma_BR" in run


def attitude(runs) -> Figure | None:
    """Controlled runs: attitude error as an angle and rate error norm, on log axes. Free
    bodies: the angle of the spin axis from its initial inertial direction, and the nutation
    angle (spin axis to angular momentum)."""
    runs = as_runs(runs)
    if _has(runs, "control/sigma_BR"):
        return _attitude_errors(runs)
    if _has(runs, "hub/sigma_BN"):
        return _spin_axis(runs)
    return None


def _attitude_errors(runs: list[Run]) -> Figure:
    page = Page(runs, "Attitude control: pointing and rate errors (log scale)")
    error, rate = page.subplots(2, 1, sharex=True)
    for k, run in _with(runs, "control/sigma_BR"):
        page.line(error, k, principal_angle_deg(run["control/sigma_BR"]), log=True,
                  label="angle of σ_BR")
        if "control/omega_BR_B" in run:
            page.line(rate, k, np.degrees(_magnitude(run["control/omega_BR_B"])), log=True,
                      label="|ω_BR|")
    error.set_ylabel("attitude error [deg]")
    rate.set_ylabel("rate error [deg/s]")
    for axes in (error, rate):
        _log_axis(axes)
        page.finish_time_axis(axes, xlabel=axes is rate)
    page.label_events(error)
    return page.figure


def spin_axis_of(run: Run) -> int:
    """The body axis the run spins about: the one carrying most of the initial rate (b3 for a
    body starting at rest)."""
    if "hub/omega_BN_B" not in run or not np.any(run["hub/omega_BN_B"][0]):
        return 2
    return int(np.argmax(np.abs(run["hub/omega_BN_B"][0])))


def spin_axis_angles(run: Run) -> tuple[int, np.ndarray, np.ndarray | None]:
    """(axis, angle of b_axis from its initial direction in N [deg], nutation [deg] or None):
    b_N = [BN]^T e_axis; nutation = angle between e_axis and H_B = [I_C] omega (about C)."""
    axis = spin_axis_of(run)
    dcm = mrp_to_dcm(run["hub/sigma_BN"])
    b_N = dcm[:, axis, :]  # row `axis` of [BN] is b_axis in N components
    cone = np.degrees(np.arccos(np.clip(b_N @ b_N[0], -1.0, 1.0)))
    nutation = None
    if "hub/inertia_C_B" in run and "hub/omega_BN_B" in run:
        h_B = np.einsum("nij,nj->ni", run["hub/inertia_C_B"], run["hub/omega_BN_B"])
        norm = np.linalg.norm(h_B, axis=1)
        if norm.min() > 0:
            nutation = np.degrees(np.arccos(np.clip(h_B[:, axis] / norm, -1.0, 1.0)))
    return axis, cone, nutation


def _spin_axis(runs: list[Run]) -> Figure:
    page = Page(runs, "Attitude: spin axis direction and nutation")
    angles = [(k, *spin_axis_angles(run)) for k, run in _with(runs, "hub/sigma_BN")]
    with_nutation = any(nut is not None for *_, nut in angles)
    panels = page.subplots(1 + with_nutation, 1, sharex=True)
    for k, axis, cone, nut in angles:
        name = f"b{axis + 1}"
        page.line(panels[0], k, cone, label=f"{name} from its initial direction")
        if nut is not None:
            page.line(panels[1], k, nut, label=f"nutation: {name} to H_C")
    panels[0].set_ylabel("spin axis from its initial direction [deg]")
    if with_nutation:
        panels[1].set_ylabel("nutation angle [deg]")
    page.finish_stack(panels)
    return page.figure


def rates(runs) -> Figure | None:
    """Body rates omega_BN in B, deg/s, per component (zoomed where they are short-lived)."""
    runs = as_runs(runs)
    if not _has(runs, "hub/omega_BN_B"):
        return None
    page = Page(runs, "Body rates ω_BN in B")
    zooms, panels, window = zoomed_columns(page, runs, "hub/omega_BN_B", 1)
    for k, run in _with(runs, "hub/omega_BN_B"):
        omega = np.degrees(run["hub/omega_BN_B"])
        for j in range(3):
            _line_and_zoom(page, panels, zooms, window, 0, k, run, omega[:, j], member=j,
                           label=f"ω_{COMPONENTS[j]}")
    (zooms or panels)[0].set_ylabel("ω_BN [deg/s]")
    finish_zoomed(page, zooms, panels, window, what="where it turns")
    return page.figure


def is_axisymmetric_about_z(inertia: np.ndarray) -> bool:
    """I_xx = I_yy and no products of inertia: a body spinning about its z axis (a rocket)."""
    off_diagonal = inertia - np.diag(np.diag(inertia))
    scale = np.trace(inertia)
    return (abs(inertia[0, 0] - inertia[1, 1]) <= AXISYMMETRY_TOLERANCE * scale
            and np.abs(off_diagonal).max() <= AXISYMMETRY_TOLERANCE * scale)


def spin_and_transverse_rates(runs) -> Figure | None:
    """Spin omega_z and transverse rate sqrt(omega_x^2 + omega_y^2), for axisymmetric runs."""
    runs = [run for run in as_runs(runs) if _has([run], "hub/omega_BN_B", "hub/inertia_C_B")
            and is_axisymmetric_about_z(run["hub/inertia_C_B"][0])
            and not is_controlled(run)]  # a 3-axis stabilised craft has no spin to show
    if not runs:
        return None
    page = Page(runs, "Spin and transverse rates (axisymmetric body, spin axis b3)")
    spin, transverse = page.subplots(2, 1, sharex=True)
    for k, run in enumerate(runs):
        omega = np.degrees(run["hub/omega_BN_B"])
        page.line(spin, k, omega[:, 2], label="spin ω_z")
        page.line(transverse, k, np.hypot(omega[:, 0], omega[:, 1]), member=1,
                  label="transverse √(ω_x² + ω_y²)")
    spin.set_ylabel("spin rate [deg/s]")
    transverse.set_ylabel("transverse rate [deg/s]")
    page.finish_stack((spin, transverse))
    return page.figure


# -- orbit ----------------------------------------------------------------------------------------
def central_body(scenario: dict) -> tuple[float, float] | None:
    """(mu, radius) of the run's central body; None in free space."""
    env = scenario.get("environment", {})
    name = env.get("central_body", "none")
    if name == "none":
        return None
    from propdyn.scenarios.bodies import CENTRAL_BODIES  # the one table, without pydantic

    body = CENTRAL_BODIES.get(name)
    mu, radius = env.get("mu", body.mu if body else None), env.get("radius",
                                                                   body.radius if body else None)
    return (float(mu), float(radius)) if mu and radius else None


def _orbiting(runs: list[Run]) -> list[tuple[int, Run, float, float]]:
    found = []
    for k, run in _with(runs, "hub/r_CN_N", "hub/v_CN_N"):
        body = central_body(run.scenario)
        if body is not None:
            found.append((k, run, *body))
    return found


def orbit(runs) -> Figure | None:
    """Around a central body: the path of C in N (3D, with the body's centre) and the
    altitude above the body's equatorial radius."""
    runs = as_runs(runs)
    orbiting = _orbiting(runs)
    if not orbiting:
        return None
    page = Page(runs, "Orbit of the centre of mass C")
    grid = page.figure.add_gridspec(1, 2, **MARGINS, wspace=0.3)
    with rc_context(STYLE):
        path = page.figure.add_subplot(grid[0], projection="3d")
        altitude = page.figure.add_subplot(grid[1])
    points = [np.zeros((1, 3))]
    for k, run, _, radius in orbiting:
        r = run["hub/r_CN_N"] / 1000.0
        drawn = r[envelope_rows(r)]
        points.append(drawn)
        path.plot(*drawn.T, color=f"C{k}", linewidth=0.9, label=run.label if page.overlay else "C")
        path.scatter(*r[0], color="C2", s=12)
        path.scatter(*r[-1], color="C3", marker="x", s=14)
        page.line(altitude, k, np.linalg.norm(r, axis=1) - radius / 1000.0,
                  label="altitude" if not page.overlay else "")
    path.scatter(0, 0, 0, color="k", marker="+", label="body centre")
    for axis, name in zip((path.xaxis, path.yaxis, path.zaxis), "xyz"):
        axis.set_major_locator(MaxNLocator(4))
        axis.set_label_text(f"{name} [km]")
    path.tick_params(labelsize=7)
    _equal_cube(path, np.vstack(points))
    path.set_title("path in N (o start, x end)", fontsize=10)
    altitude.set_ylabel("altitude above the equatorial radius [km]")
    page.finish_time_axis(altitude)
    page.label_events(altitude)
    return page.figure


def trajectory(runs) -> Figure | None:
    """In free space, for runs that burn a main engine: how far C travels and how fast
    (attitude-control firings alone barely move C: nothing worth a page)."""
    runs = [run for run in as_runs(runs) if central_body(run.scenario) is None and run.burns]
    runs = [run for run in runs if _has([run], "hub/r_CN_N", "hub/v_CN_N")
            and np.ptp(run["hub/r_CN_N"], axis=0).max() > 0]
    if not runs:
        return None
    page = Page(runs, "Centre of mass C in free space: distance from its start and speed")
    distance, speed = page.subplots(2, 1, sharex=True)
    for k, run in enumerate(runs):
        r, v = run["hub/r_CN_N"], run["hub/v_CN_N"]
        page.line(distance, k, np.linalg.norm(r - r[0], axis=1), label="|r_C − r_C(0)|")
        page.line(speed, k, np.linalg.norm(v, axis=1), member=1, label="|v_CN|")
    distance.set_ylabel("distance [m]")
    speed.set_ylabel("speed [m/s]")
    page.finish_time_axis(distance, xlabel=False)
    page.finish_time_axis(speed)
    return page.figure


def _equal_cube(axes, points: np.ndarray) -> None:
    """Same scale on the three axes, so that an orbit looks like one."""
    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    half = max(float(np.ptp(points, axis=0).max()) / 2, 1e-9)
    axes.set_xlim(centre[0] - half, centre[0] + half)
    axes.set_ylim(centre[1] - half, centre[1] + half)
    axes.set_zlim(centre[2] - half, centre[2] + half)
    axes.set_box_aspect((1, 1, 1))


ELEMENT_PANELS = (("a", "semi-major axis a [km]"), ("e", "eccentricity e [-]"),
                  ("i", "inclination i [deg]"), ("raan", "RAAN Ω [deg]"),
                  ("argp", "argument of periapsis ω [deg]"))
ELEMENT_POINTS = 800  # samples whose elements are drawn (they change slowly but in burns)
DEFINED_E, DEFINED_I = 1e-3, 1e-3  # below these, periapsis / node directions are undefined


FLAT = 1e-5  # a series whose spread is below this fraction of its size is drawn as a change


def is_flat(values: np.ndarray) -> bool:
    """True when tick labels would need more than about five digits to tell values apart."""
    finite = values[np.isfinite(values)]
    if len(finite) < 2:
        return False
    size = float(np.abs(finite).max())
    return size > 0 and float(np.ptp(finite)) < FLAT * size


def osculating_elements(r_N: np.ndarray, v_N: np.ndarray, mu: float) -> dict[str, np.ndarray]:
    """a [km], e, i, RAAN, argp [deg] of each sample (propdyn.engine.orbits.rv_to_elements,
    S&J ch. 9). RAAN and argp are unwrapped (no jumps at 0/360 deg)."""
    from propdyn.engine.orbits import rv_to_elements

    elements = [rv_to_elements(r, v, mu) for r, v in zip(r_N, v_N)]
    out = {"a": np.array([el.a for el in elements]) / 1000.0,
           "e": np.array([el.e for el in elements]),
           "i": np.degrees([el.i for el in elements])}
    undefined = {"raan": out["i"] < np.degrees(DEFINED_I), "argp": out["e"] < DEFINED_E}
    for key in ("raan", "argp"):
        angle = np.array([getattr(el, key) for el in elements])
        angle[~undefined[key]] = np.unwrap(angle[~undefined[key]])
        angle[undefined[key]] = np.nan  # no node / no periapsis: nothing to draw
        out[key] = np.degrees(angle)
    return out


def elements(runs) -> Figure | None:
    """Osculating elements of C against time, those that are defined for the orbit."""
    runs = as_runs(runs)
    orbiting = _orbiting(runs)
    if not orbiting:
        return None
    computed = []
    for k, run, mu, _ in orbiting:
        rows = envelope_rows(run["hub/r_CN_N"], ELEMENT_POINTS)  # each costs a Python call
        computed.append((k, run, rows, osculating_elements(run["hub/r_CN_N"][rows],
                                                           run["hub/v_CN_N"][rows], mu)))
    shown = [key for key, _ in ELEMENT_PANELS
             if key in ("a", "e", "i")
             or any(np.isfinite(el[key]).any() for *_, el in computed)]
    page = Page(runs, "Osculating orbital elements of C")
    grid = page.subplots(3, 2, gridspec_kw={"hspace": 0.45, "wspace": 0.3})
    for axes, key in zip(grid, shown):
        label = dict(ELEMENT_PANELS)[key]
        first = computed[0][3][key]
        reference = first[np.isfinite(first)][0] if np.isfinite(first).any() else 0.0
        flat = all(is_flat(el[key]) for *_, el in computed)
        for k, run, rows, el in computed:
            page.line(axes, k, el[key] - reference if flat else el[key],
                      time=page.t(run)[rows])
        if flat:  # a nearly constant element: its change, readable without 12 digits
            symbol, _, unit = label.rpartition(" ")
            axes.set_title(f"{symbol} − {reference:.10g} {unit.strip('[]')}", fontsize=8,
                           loc="left", pad=14)  # above the axis' exponent label
            label = f"change {unit}"
        elif key in ("raan", "argp"):
            axes.set_title("drawn where defined", fontsize=8, loc="right")
        axes.set_ylabel(label)
        axes.yaxis.set_major_locator(MaxNLocator(5))
        page.finish_time_axis(axes, xlabel=True)
    for unused in grid[len(shown):]:
        unused.set_visible(False)
    return page.figure


# -- mass -----------------------------------------------------------------------------------------
def mass(runs) -> Figure | None:
    """Spacecraft mass, propellant per tank and cumulative delta-v; nothing for runs whose
    mass never changes."""
    runs = [run for run in as_runs(runs) if len(run.time) and (
        members(run.result, "tank", "mass")
        or ("hub/mass" in run and np.ptp(run["hub/mass"]) > 0))]
    if not runs:
        return None
    with_dv = [run for run in runs if members(run.result, "thruster", "delta_v")]
    page = Page(runs, "Mass, propellant and delta-v")
    axes = page.subplots(2 + bool(with_dv), 1, sharex=True)
    for k, run in enumerate(runs):
        if "hub/mass" in run:
            page.line(axes[0], k, run["hub/mass"], label="spacecraft", color="k"
                      if not page.overlay else f"C{k}")
        for j, tank in enumerate(members(run.result, "tank", "mass")):
            page.line(axes[1], k, run[f"tank/{tank}/mass"], member=j, label=f"tank {tank}")
        thrusters = members(run.result, "thruster", "delta_v")
        if thrusters:
            total = sum(run[f"thruster/{name}/delta_v"] for name in thrusters)
            page.line(axes[2], k, total, label="all thrusters")
    axes[0].set_ylabel("spacecraft mass [kg]")
    axes[1].set_ylabel("propellant [kg]")
    if with_dv:
        axes[2].set_ylabel("Δv = ∫ T/m dt [m/s]")
    page.finish_stack(axes)
    return page.figure


def mass_properties(runs) -> Figure | None:
    """Centre of mass r_CB_B and principal moments of inertia about C against time, for runs
    where they change."""
    runs = [run for run in as_runs(runs) if _has([run], "hub/r_CB_B", "hub/inertia_C_B")
            and (np.ptp(run["hub/inertia_C_B"], axis=0).max() > 0
                 or np.ptp(run["hub/r_CB_B"], axis=0).max() > 0)]
    if not runs:
        return None
    page = Page(runs, "Mass properties: centre of mass C in B and principal inertia about C")
    com, inertia = page.subplots(2, 1, sharex=True)
    for k, run in enumerate(runs):
        r = run["hub/r_CB_B"]
        for j in range(3):
            page.line(com, k, r[:, j], member=j, label=f"r_CB,{COMPONENTS[j]}")
        moments = np.linalg.eigvalsh(run["hub/inertia_C_B"])  # ascending, per sample
        for j in range(3):
            page.line(inertia, k, moments[:, j], member=j, label=f"I{j + 1}",
                      linestyle=LINESTYLES[j])  # equal moments (I_2 = I_3) stay visible
    com.set_ylabel("r_CB in B [m]")
    inertia.set_ylabel("principal moments [kg m²]")
    page.finish_stack((com, inertia))
    return page.figure


# -- thrust ---------------------------------------------------------------------------------------
def thrust(runs) -> Figure | None:
    """Main engines' thrust on one axis; attitude-control thrusters apart, one row each with
    their firing intervals and total on-time, over the span where they fire."""
    runs = [run for run in as_runs(runs) if members(run.result, "thruster", "thrust")
            and len(run.time)]
    if not runs:
        return None
    mains = [(k, run, [n for n in members(run.result, "thruster", "thrust")
                       if n not in control_thrusters(run.scenario)]) for k, run in enumerate(runs)]
    acs = [(k, run, [n for n in members(run.result, "thruster", "thrust")
                     if n in control_thrusters(run.scenario)]) for k, run in enumerate(runs)]
    has_main = any(names for *_, names in mains)
    has_acs = [(k, run, names) for k, run, names in acs if names]
    page = Page(runs, "Thrust: main engines" * has_main + " and " * (has_main and bool(has_acs))
                + "attitude-control thrusters" * bool(has_acs))
    panels = page.subplots(has_main + len(has_acs), 1,
                           gridspec_kw={"left": 0.13})  # room for "acs8  290 s on"
    if has_main:
        axes = panels.pop(0)
        for k, run, names in mains:
            for j, name in enumerate(names):
                page.line(axes, k, _magnitude(run[f"thruster/{name}/thrust"]), member=j,
                          label=name)
        axes.set_ylabel("thrust [N]")
        page.finish_time_axis(axes)
        page.label_events(axes)
    for axes, (k, run, names) in zip(panels, has_acs):
        _firing_rows(page, axes, run, names)
    return page.figure


def _firing_rows(page: Page, axes, run: Run, names: list[str]) -> None:
    t = page.t(run)
    step = np.diff(t, append=t[-1] if len(t) < 2 else 2 * t[-1] - t[-2])
    first, last = np.inf, -np.inf
    for row, name in enumerate(names):
        on = firing_samples(run[f"thruster/{name}/thrust"])
        bars = [(t[a], t[b] + step[b] - t[a]) for a, b in _runs_of(on)]
        axes.broken_barh(bars, (row - 0.35, 0.7), color=f"C{row % 10}", linewidth=0)
        on_time = float(np.sum(step[on])) * page.scale
        names[row] = f"{name}  {on_time:.3g} s on"
        if bars:
            first, last = min(first, bars[0][0]), max(last, bars[-1][0] + bars[-1][1])
    axes.set_yticks(range(len(names)), names, fontsize=8)
    axes.set_ylim(len(names) - 0.5, -0.5)
    axes.grid(False, axis="y")
    if np.isfinite(first):
        pad = 0.02 * max(last - first, step.max(initial=0))
        axes.set_xlim(first - pad, last + pad)
    fixed_title(axes, f"{run.label}: firing intervals (thrust > {ON_FRACTION:g} of each "
                   f"thruster's peak) and total on-time" if page.overlay else
                   "firing intervals and total on-time, over the span where they fire",
                   fontsize=9, loc="left")
    page.finish_time_axis(axes)


# -- slosh ----------------------------------------------------------------------------------------
def rest_direction(run: Run, name: str) -> np.ndarray:
    """The pendulum's rest direction in B: p1_B of the scenario (phi = theta = 0), else its
    initial direction."""
    for pendulum in run.scenario.get("pendulum", []):
        if pendulum.get("name") == name and "p1_B" in pendulum:
            p1 = np.asarray(pendulum["p1_B"], dtype=float)
            return p1 / np.linalg.norm(p1)
    l_B = run[f"pendulum/{name}/l_B"][0]
    return l_B / np.linalg.norm(l_B)


def deflection_deg(l_B: np.ndarray, rest_B: np.ndarray) -> np.ndarray:
    """Angle between the pendulum l_B and its rest direction: continuous, unlike phi and theta
    of the current pendulum frame, which jump at each frame switch."""
    unit = l_B / np.linalg.norm(l_B, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(unit @ rest_B, -1.0, 1.0)))


def slosh(runs) -> Figure | None:
    """Each pendulum's deflection from its rest direction: the first minutes beside the
    whole run."""
    runs = as_runs(runs)
    found = [(k, run, [n for n in members(run.result, "pendulum", "l_B")
                       if np.linalg.norm(run[f"pendulum/{n}/l_B"], axis=1).min() > 0])
             for k, run in enumerate(runs) if len(run.time)]
    found = [item for item in found if item[2]]
    if not found:
        return None
    page = Page(runs, "Propellant slosh: pendulum deflection from its rest direction")
    zoom, whole = page.subplots(1, 2, sharey=True, width_ratios=(1, 2),
                                gridspec_kw={"wspace": 0.08})
    for k, run, names in found:
        for j, name in enumerate(names):
            angle = deflection_deg(run[f"pendulum/{name}/l_B"], rest_direction(run, name))
            t = run.time
            early = t <= t[0] + SLOSH_ZOOM
            page.line(zoom, k, angle[early], member=j, time=t[early])
            page.line(whole, k, angle, member=j, label=name)
    span = min(SLOSH_ZOOM, float(max(run.time[-1] - run.time[0] for _, run, _ in found)))
    zoom.set_title(f"first {span:.0f} s", fontsize=10)
    zoom.set_xlabel("time [s]")
    zoom.set_ylabel("deflection from rest [deg]")
    whole.set_title("whole run", fontsize=10)
    _mark_seconds(page, zoom)
    page.finish_time_axis(whole)
    page.label_events(whole)
    return page.figure


def _mark_seconds(page: Page, axes) -> None:
    """Burns and events on an axis in seconds (the zoom), whatever the page's time unit."""
    scale, page.scale = page.scale, 1.0
    try:
        page.mark(axes)
    finally:
        page.scale = scale


# -- control --------------------------------------------------------------------------------------
def control(runs) -> Figure | None:
    """Commanded control torque (and the torque of the mapped thrusts, where stored), with a
    zoom on the span where the controller acts when that is short (`zoomed_columns`)."""
    runs = as_runs(runs)
    if not _has(runs, "control/torque_B"):
        return None
    mapped = _has(runs, "control/torque_mapped_B")
    page = Page(runs, "Attitude control: commanded torque L_r in B")
    keys = ["control/torque_B", "control/torque_mapped_B"][:1 + mapped]
    zooms, panels, window = zoomed_columns(page, runs, "control/torque_B", len(keys))
    for k, run in _with(runs, "control/torque_B"):
        for row, key in enumerate(keys):
            if key in run:
                for j in range(3):
                    _line_and_zoom(page, panels, zooms, window, row, k, run, run[key][:, j],
                                   member=j, label=f"L_{COMPONENTS[j]}")
    ylabels = ["commanded torque [N m]", "torque of mapped thrusts [N m]"]
    for row in range(len(keys)):
        (zooms or panels)[row].set_ylabel(ylabels[row])
    finish_zoomed(page, zooms, panels, window)
    return page.figure


def zoomed_columns(page: Page, runs, key: str, rows: int):
    """(zooms, panels, window): a column of `rows` time panels; when `key` is active over a
    short span only (`active_window`), a narrower column zoomed on it, in seconds, to its left
    (zooms empty otherwise)."""
    window = active_window([run for _, run in _with(runs, key)], key)
    if window is None:
        return [], page.subplots(rows, 1, sharex=True), None
    grid = page.subplots(rows, 2, sharex="col", sharey="row", width_ratios=(1, 2),
                         gridspec_kw={"wspace": 0.08})
    return grid[0::2], grid[1::2], window


def _line_and_zoom(page, panels, zooms, window, row, k, run, values, **style) -> None:
    page.line(panels[row], k, values, **style)
    if zooms:
        inside = (run.time >= window[0]) & (run.time <= window[1])
        page.line(zooms[row], k, values[inside], time=run.time[inside],
                  **{key: v for key, v in style.items() if key != "label"})


def finish_zoomed(page: Page, zooms, panels, window, what: str = "where it acts") -> None:
    if zooms:
        zooms[0].set_title(f"{what}: {window[0]:.0f} to {window[1]:.0f} s", fontsize=10)
        panels[0].set_title("whole run", fontsize=10)
        zooms[-1].set_xlabel("time [s]")
        for axes in zooms:
            _mark_seconds(page, axes)
            axes.set_xlim(*window)  # the burn shading elsewhere must not widen it
    page.finish_stack(panels)


ACTIVE_FRACTION = 1e-3  # a series acts while its norm is above this fraction of its peak
ZOOM_BELOW = 0.2  # the active span gets a zoomed column when it is less than this part of a run


def active_window(runs: list[Run], key: str) -> tuple[float, float] | None:
    """[t0, t1] in seconds spanning every sample where |key| exceeds ACTIVE_FRACTION of its
    peak, over all runs, padded by 5 %; None when that span is most of the runs (or empty)."""
    first, last, length = np.inf, -np.inf, 0.0
    for run in runs:
        norm = np.linalg.norm(run[key].reshape(len(run.time), -1), axis=1)
        if not len(norm) or norm.max() <= 0:
            continue
        on = np.flatnonzero(norm > ACTIVE_FRACTION * norm.max())
        first, last = min(first, run.time[on[0]]), max(last, run.time[on[-1]])
        length = max(length, float(run.time[-1] - run.time[0]))
    if not np.isfinite(first) or last - first >= ZOOM_BELOW * length:
        return None
    pad = 0.05 * max(last - first, 1e-3 * length)
    start = min(float(run.time[0]) for run in runs)
    end = max(float(run.time[-1]) for run in runs)
    return max(float(first - pad), start), min(float(last + pad), end)


# -- conservation ---------------------------------------------------------------------------------
CONSERVED_PANELS = (
    ("conserved/orbital_angular_momentum_N", "orbital angular momentum"),
    ("conserved/rotational_angular_momentum_C_N", "rotational angular momentum about C"),
    ("conserved/orbital_energy", "orbital energy"),
    ("conserved/rotational_energy", "rotational energy"),
)


def relative_error(values: np.ndarray) -> tuple[np.ndarray, str]:
    """|X(t) - X(0)| / |X(0)| (the norm of the change, relative to the quantity's scale; seed
    002 figs. 5-8 per component). When X(0) is negligible (a body starting at rest) that
    ratio is meaningless: divide by max |X(t)| instead, and say so in the returned label."""
    values = values.reshape(len(values), -1)
    change = np.linalg.norm(values - values[0], axis=1)
    initial = float(np.linalg.norm(values[0]))
    largest = float(np.linalg.norm(values, axis=1).max(initial=0.0))
    if initial > NEGLIGIBLE_START * largest:
        return change / initial, "|X − X₀| / |X₀|"
    if largest > 0:
        return change / largest, "|X − X₀| / max|X|"
    return change, "|X − X₀|"


def _error_panel(page: Page, axes, k: int, relative: np.ndarray, ylabel: str,
                 title: str) -> None:
    page.line(axes, k, relative, log=True, floor=RELATIVE_FLOOR)
    _log_axis(axes)
    fixed_title(axes, title, fontsize=10)
    axes.set_ylabel(ylabel)


def conservation(runs) -> Figure | None:
    """Relative change of orbital/rotational energy and angular momentum, log axes."""
    runs = as_runs(runs)
    panels = [panel for panel in CONSERVED_PANELS if _has(runs, panel[0])]
    if not panels:
        return None
    page = Page(runs, "Conservation: relative change of angular momentum and energy\n"
                      "(constant only without thrust, damping or external torque)")
    rows = (len(panels) + 1) // 2
    grid = page.subplots(rows, 2 if len(panels) > 1 else 1,
                         gridspec_kw={"hspace": 0.4, "top": 0.86})
    for axes, (name, title) in zip(grid, panels):
        for k, run in _with(runs, name):
            relative, ylabel = relative_error(run[name])
            if "/" not in ylabel:  # nothing to divide by: an absolute change, in its units
                ylabel = f"{ylabel} [{unit_text(run.result.units(name))}]"
            _error_panel(page, axes, k, relative, ylabel, title)
        page.finish_time_axis(axes, xlabel=True)
    for unused in grid[len(panels):]:
        unused.set_visible(False)
    return page.figure


def closed_system_momentum(runs) -> Figure | None:
    """Spacecraft plus exhaust: with no external force their total linear and angular momentum
    about N are constant; this shows their relative change. In orbit gravity changes the
    linear momentum (central gravity leaves the angular momentum about N alone), so a run
    around a body shows the angular momentum only."""
    runs = as_runs(runs)
    kinds = ("angular",) if any(central_body(run.scenario) for run in runs) else \
        ("linear", "angular")
    pairs = [(kind, f"conserved/{kind}_momentum_N", f"exhaust/{kind}_momentum_N")
             for kind in kinds]
    pairs = [pair for pair in pairs if _has(runs, pair[1], pair[2])]
    if not pairs:
        return None
    page = Page(runs, "Spacecraft + exhaust momentum (closed system: constant without "
                      "external forces)")
    grid = page.subplots(len(pairs), 1, sharex=True)
    for axes, (kind, inside, carried) in zip(grid, pairs):
        for k, run in _with(runs, inside, carried):
            relative, ylabel = closed_system_error(run[inside], run[carried])
            _error_panel(page, axes, k, relative, ylabel, f"{kind} momentum, spacecraft + exhaust")
        page.finish_time_axis(axes, xlabel=axes is grid[-1])
    return page.figure


def closed_system_error(inside: np.ndarray, carried: np.ndarray) -> tuple[np.ndarray, str]:
    """|change of the spacecraft + exhaust total| over the largest momentum the spacecraft
    carries: the total of a rocket starting at rest is zero, and even when it is not, the
    bookkeeping error is only meaningful against the momentum exchanged with the exhaust."""
    total = inside + carried
    change = np.linalg.norm(total - total[0], axis=1)
    scale = float(np.linalg.norm(inside, axis=1).max(initial=0.0))
    if scale == 0:
        return change, "|X − X₀|"
    return change / scale, "|X − X₀| / max|X_sc|"


def pressure(runs) -> Figure | None:
    """Pressure-fed propulsion (reports/pressure.py, which builds on Page)."""
    from propdyn.reports.pressure import pressure_fed
    return pressure_fed(runs)


FIGURES: dict[str, Callable[..., Figure | None]] = {
    "attitude": attitude,
    "rates": rates,
    "spin": spin_and_transverse_rates,
    "orbit": orbit,
    "elements": elements,
    "trajectory": trajectory,
    "mass": mass,
    "mass_properties": mass_properties,
    "thrust": thrust,
    "pressure": pressure,
    "slosh": slosh,
    "control": control,
    "conservation": conservation,
    "momentum": closed_system_momentum,
}


def figure_makers(runs) -> dict[str, Callable[[], Figure | None]]:
    """Each figure's function bound to the runs (and the report style), in report order: a
    report makes each where it draws it (reports/parallel_pages.py)."""
    runs = as_runs(runs)
    return {name: partial(_styled, make, runs) for name, make in FIGURES.items()}


def _styled(make: Callable[..., Figure | None], runs: list[Run]) -> Figure | None:
    with rc_context(STYLE):
        return make(runs)


def make_figures(runs) -> dict[str, Figure]:
    """Every figure the runs have data for, in report order."""
    return {name: figure for name, make in figure_makers(runs).items()
            if (figure := make()) is not None}
