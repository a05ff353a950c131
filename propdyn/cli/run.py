"""`propdyn run SCENARIO`: simulate one scenario into a result file (and optionally a report).

Exit codes: 0 complete, 1 failed run (the result file says `failed` and why), 2 bad input
(nothing is written: the scenario is validated, and the output place checked, first).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from propdyn.campaigns.single import MC_RUN_OPTION, select_mc_run
from propdyn.cli.errors import BAD_INPUT_EXIT, fail_bad_input
from propdyn.engine.output import RunStats
from propdyn.results.hdf5 import STATUS_COMPLETE, HDF5Sink, open_result, read_result
from propdyn.scenarios.errors import ScenarioError
from propdyn.scenarios.load import LoadedScenario, load_scenario

FAILED_RUN_EXIT = 1
PROGRESS_DELAY = 1.0  # [s] wall time before a bar appears: short runs stay one clean screen


def run(
    scenario: str = typer.Argument(..., metavar="SCENARIO",
                                   help="A built-in name (see `propdyn list`) or a TOML file."),
    output: Path | None = typer.Option(None, "-o", "--output", metavar="OUT.h5",
                                       help="Result file (default: <name>.h5 in this folder)."),
    report: Path | None = typer.Option(None, "--report", metavar="DIR",
                                       help="Also write the report (PNG figures + PDF) here."),
    overrides: list[str] = typer.Option([], "--set", metavar="PATH=VALUE",
                                        help="Override a field, e.g. tank[0].mass=30."),
    quiet: bool = typer.Option(False, "--quiet", "-q",
                               help="No progress bar and no summary (errors still shown)."),
    mc_run: int | None = MC_RUN_OPTION,
) -> None:
    """Simulate SCENARIO and write its result file."""
    try:
        loaded = select_mc_run(load_scenario(scenario, overrides), mc_run)
    except ScenarioError as err:
        fail_bad_input(err)
    out = output_path(output, loaded)
    sink = HDF5Sink(out, loaded.toml_text, loaded.sha256, {"scenario_source": loaded.source})
    started = time.perf_counter()
    with RunProgress(enabled=not quiet) as progress:
        simulate_into(loaded, sink, progress)
    report_files = write_run_report(out, report, loaded) if report else []
    if not quiet:
        print_summary(out, report_files, time.perf_counter() - started)
    if sink.status != STATUS_COMPLETE:
        typer.echo(f"run failed: {sink.message} (kept in {out}, status 'failed')", err=True)
        raise typer.Exit(FAILED_RUN_EXIT)


def output_path(output: Path | None, loaded: LoadedScenario) -> Path:
    """The result path, checked before the run so that a bad one costs no simulation."""
    out = output if output is not None else Path.cwd() / f"{loaded.scenario.name}.h5"
    if out.is_dir():
        _bad_output(out, "is a directory; give a file name, e.g. -o run.h5")
    if not out.parent.is_dir():
        _bad_output(out, f"folder {out.parent} does not exist")
    if not os.access(out.parent, os.W_OK):
        _bad_output(out, f"folder {out.parent} is not writable")
    return out


def _bad_output(out: Path, reason: str) -> None:
    typer.echo(f"{out}: {reason}", err=True)
    raise typer.Exit(BAD_INPUT_EXIT)


def simulate_into(loaded: LoadedScenario, sink: HDF5Sink, progress) -> None:
    """Compile and run; any failure after validation ends as a `failed` result file."""
    from propdyn.engine.simulate import compile_model, simulate  # heavy (numba): only for run

    try:
        model = compile_model(loaded.scenario, source=loaded.source)
    except ScenarioError as err:  # physically impossible, found while compiling: bad input
        fail_bad_input(err)
    except Exception as exc:  # a valid scenario the engine cannot build: a failed run
        sink.fail(f"{type(exc).__name__}: {exc}", RunStats(), {})
        return
    try:
        simulate(model, sink, progress=progress)
    except KeyboardInterrupt:
        _fail_if_open(sink, "interrupted by the user")
    except Exception as exc:  # simulate has already marked the file failed; say so
        _fail_if_open(sink, f"{type(exc).__name__}: {exc}")


def _fail_if_open(sink: HDF5Sink, message: str) -> None:
    if not sink.closed:
        sink.fail(message, RunStats(), {})


def write_run_report(out: Path, report_dir: Path, loaded: LoadedScenario) -> list[Path]:
    from propdyn.reports.document import write_report

    result = read_result(out, allow_failed=True)
    return write_report(result, report_dir, title=loaded.scenario.name)


class RunProgress:
    """A rich progress bar on stderr, shown only on a terminal and once a run has lasted
    PROGRESS_DELAY seconds; called by the engine as progress(t_now, t_end)."""

    def __init__(self, enabled: bool = True, console: Console | None = None):
        self.console = console or Console(stderr=True)
        self.enabled = enabled and self.console.is_terminal
        self.started = time.perf_counter()
        self._bar: Progress | None = None
        self._task = None

    def __enter__(self) -> RunProgress:
        return self

    def __exit__(self, *exc_info) -> None:
        if self._bar is not None:
            self._bar.stop()

    def __call__(self, t_now: float, t_end: float) -> None:
        if not self.enabled:
            return
        if self._bar is None:
            if time.perf_counter() - self.started < PROGRESS_DELAY:
                return
            self._start(t_end)
        self._bar.update(self._task, completed=t_now)

    def _start(self, t_end: float) -> None:
        self._bar = Progress(TextColumn("simulating"), BarColumn(),
                             TextColumn("t = {task.completed:.6g} / {task.total:.6g} s"),
                             TimeElapsedColumn(), TimeRemainingColumn(),
                             console=self.console, transient=True)
        self._task = self._bar.add_task("run", total=t_end)
        self._bar.start()


def print_summary(out: Path, report_files: list[Path], elapsed: float) -> None:
    """One screen: how the run ended, its size and cost, the key figures, where the files are."""
    with open_result(out, allow_failed=True) as stored:
        attrs, summary = stored.attrs, stored.summary()
        n = stored.length()
        t_end = float(stored.read("time", slice(n - 1, n))[0]) if n else 0.0
    lines = [f"status          {attrs['status']}" + _message(attrs),
             f"simulated       {t_end:.6g} s ({n} samples)",
             f"steps           {attrs['steps']} ({attrs['rejected_steps']} rejected), "
             f"{attrs['rhs_evaluations']} rhs evaluations",
             f"wall time       {attrs['wall_seconds']:.3g} s simulating, {elapsed:.3g} s in all"]
    lines += _key_figure_lines(summary)
    lines += _event_lines(attrs, summary)
    lines += [f"result          {out}"]
    if report_files:
        lines += [f"report          {report_files[-1].parent}/ ({len(report_files) - 1} figures "
                  f"+ {report_files[-1].name})"]
    typer.echo("\n".join(lines))


def _message(attrs: dict) -> str:
    return f": {attrs['message']}" if attrs.get("message") else ""


def _key_figure_lines(summary: dict[str, float]) -> list[str]:
    lines = []
    for key, label, unit in (("final_mass", "final mass", "kg"),
                             ("propellant_used", "propellant used", "kg")):
        if key in summary:
            lines.append(f"{label:<16}{summary[key]:.6g} {unit}")
    errors = {key: value for key, value in summary.items() if "error" in key}
    if errors:
        lines.append("conservation    (worst relative change over the run)")
        width = max(len(key) for key in errors)
        lines += [f"  {key:<{width}}  {value:.3e}" for key, value in errors.items()]
    return lines


MAX_EVENT_LINES = 20


def _event_lines(attrs: dict, summary: dict[str, float]) -> list[str]:
    """The run's events (engine: `t=<s> s: <what>`, in time order) and the counted ones."""
    events = attrs.get("events", [])
    events = [events] if isinstance(events, str) else [str(e) for e in events]
    counts = [f"{summary[key]:.0f} {label}" for key, label in (
        ("pendulum_frame_switches", "pendulum frame switches"),
        ("control_saturated_ticks", "saturated control ticks")) if key in summary]
    head = f"events          {len(events)}, {attrs.get('segments', 0)} segments"
    lines = [head + "".join(f", {c}" for c in counts)]
    lines += [f"  {e}" for e in events[:MAX_EVENT_LINES]]
    if len(events) > MAX_EVENT_LINES:
        lines.append(f"  ... {len(events) - MAX_EVENT_LINES} more in the result's 'events'")
    return lines


def register(app: typer.Typer) -> None:
    app.command("run")(run)
