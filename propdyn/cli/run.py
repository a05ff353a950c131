"""`propdyn run SCENARIO`: simulate one scenario into a result file (and optionally a report).

Exit codes: 0 complete, 1 failed run (the result file says `failed` and why), 2 bad input
(nothing is written: the scenario is validated, and every output place checked, first),
130 / 143 interrupted by SIGINT / SIGTERM (a failed result with the samples so far).
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from propdyn.cli.app import freeze_long_lived
from propdyn.campaigns.single import MC_RUN_OPTION, select_mc_run
from propdyn.cli.errors import BAD_INPUT_EXIT, STRICT_OPTION, check_plausible, fail_bad_input
from propdyn.engine.output import RunStats
from propdyn.cli.outputs import (
    available_memory_bytes,
    free_bytes,
    report_folder,
    report_or_none,
    result_target,
)
from propdyn.results.hdf5 import (
    STATUS_COMPLETE,
    HDF5Sink,
    OutputPathError,
    ResultFileError,
    ResultWriteError,
    estimated_file_bytes,
    format_bytes,
    open_result,
    read_result,
    sample_count,
)
from propdyn.run_control import (
    CompileInterrupted,
    Interrupted,
    OneShotCheck,
    RunStopped,
    failure_sentence,
    hard_exit,
    interruptible_compiles,
    raise_on_signals,
    request_stop,
    run_stop_cleanups,
    stop_on_signals,
    stop_requested,
)
from propdyn.scenarios.errors import Problem, ScenarioError
from propdyn.scenarios.load import LoadedScenario, load_scenario

FAILED_RUN_EXIT = 1
PROGRESS_DELAY = 1.0  # [s] wall time before a bar appears: short runs stay one clean screen


def run(
    scenario: str = typer.Argument(..., metavar="SCENARIO",
                                   help="A built-in name (see `propdyn list`) or a TOML file."),
    output: str | None = typer.Option(  # str: a trailing "/" (a folder) must survive
        None, "-o", "--output", metavar="OUT.h5",
        help="Result file (default: <name>.h5 in this folder); a folder (or a name ending "
             "in /): <name>.h5 in it."),
    report: Path | None = typer.Option(None, "--report", metavar="DIR",
                                       help="Also write the report (PNG figures + PDF) here."),
    overrides: list[str] = typer.Option([], "--set", metavar="PATH=VALUE",
                                        help="Override a field, e.g. tank[0].mass=30."),
    quiet: bool = typer.Option(False, "--quiet", "-q", metavar="",
                               help="No progress bar and no summary (errors still shown)."),
    strict: bool = STRICT_OPTION,
    max_wall: float | None = typer.Option(
        None, "--max-wall", metavar="SECONDS", min=0.0,
        help="Stop the run (failed, with its samples so far) after this much wall time."),
    mc_run: int | None = MC_RUN_OPTION,
    debug: bool = typer.Option(False, "--debug", metavar="",
                               help="When an error fails the run, also print its Python "
                                    "traceback (kept in the failed result's `traceback` "
                                    "attribute)."),
    compare_mass_models: bool = typer.Option(
        False, "--compare-mass-models", metavar="",
        help="Run with the full and the quasi-static mass model: OUT-full.h5, "
             "OUT-quasi-static.h5 and their comparison report (--report DIR, default "
             "OUT-mass-models/)."),
) -> None:
    """Simulate SCENARIO and write its result file."""
    ignore_file_size_signal()
    with stop_on_signals():  # from the start: an early Ctrl-C is an exit 130, no traceback
        if compare_mass_models:
            from propdyn.mass_model_comparison import run_both

            return run_both(scenario, overrides, output, report, quiet, mc_run)
        _run(scenario, output, report, overrides, quiet, max_wall, mc_run, strict, debug)


def _run(scenario, output, report, overrides, quiet, max_wall, mc_run, strict,
         debug=False) -> None:
    try:
        loaded = select_mc_run(load_scenario(scenario, overrides), mc_run)
    except ScenarioError as err:
        fail_bad_input(err)
    if not check_plausible(loaded, strict):
        raise typer.Exit(BAD_INPUT_EXIT)
    out = output_path(output, loaded)
    if report is not None:
        _usage_guard(report_folder, report)
    sink = _usage_guard(HDF5Sink, out, loaded.toml_text, loaded.sha256,
                        {"scenario_source": loaded.source})
    started = time.perf_counter()

    def conclude(stopped: RunStopped | None) -> None:
        _conclude(sink, out, report, loaded, quiet, debug, started, stopped)

    with RunProgress(enabled=not quiet, t_end=loaded.scenario.simulation.duration,
                     max_wall=max_wall) as progress:
        sink.progress = progress.at
        sink.refuse_non_finite = True  # a complete result never holds nan or inf
        stopped = simulate_into(loaded, sink, progress, conclude)
    conclude(stopped)


def _conclude(sink: HDF5Sink, out: Path, report: Path | None, loaded: LoadedScenario,
              quiet: bool, debug: bool, started: float, stopped: RunStopped | None) -> None:
    """After the run: its report (unless stopped), the summary, the failure's line and exit
    code. Also called from the compile watchdog's thread (a stopped run: it ends by
    exit_now)."""
    if stopped:  # (a compile's spinner, stopped with it: put away before the summary)
        run_stop_cleanups()
    if sink.status is None:  # no result could be written at all (said already)
        raise typer.Exit(FAILED_RUN_EXIT)
    report_files = write_run_report(sink.path, report, loaded) if report and not stopped else []
    if not quiet:
        print_summary(sink.path, report_files, time.perf_counter() - started)
    if sink.status != STATUS_COMPLETE:
        kept = ("" if sink.replaced_nothing_complete else
                f"; the complete result already at {out} is untouched")
        typer.echo(f"run failed: {sink.message} (kept in {sink.path}, status 'failed'{kept})",
                   err=True)
        if debug:
            print_traceback(sink.path)
        if stopped:
            exit_now(stopped.exit_code)
        raise typer.Exit(FAILED_RUN_EXIT)


def print_traceback(path: Path) -> None:
    """--debug: the traceback of the error that failed the run, if it was one."""
    try:
        with open_result(path, allow_failed=True) as stored:
            text = str(stored.attrs.get("traceback", ""))
    except ResultFileError:
        text = ""
    typer.echo(text.rstrip() if text else "(no traceback: the run was stopped or failed by a "
               "check, not by an error)", err=True)


def exit_now(code: int) -> None:
    """Exit at once after a stop request, the result closed already (run_control.hard_exit:
    no interpreter teardown; a spinner on the terminal put away, the messages flushed)."""
    hard_exit(code)


def output_path(output: str | Path | None, loaded: LoadedScenario) -> Path:
    """The result path, checked before the run so that a bad one costs no simulation."""
    asked, _ = _usage_guard(result_target, output, loaded.scenario.name)
    return asked


def _usage_guard(action, *args):
    """Run `action`; an output place that cannot be had is bad input: exit 2."""
    try:
        return action(*args)
    except OutputPathError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(BAD_INPUT_EXIT) from None


def ignore_file_size_signal() -> None:
    """Past `ulimit -f` the kernel sends SIGXFSZ, which kills the process (no result); ignored,
    the write fails with EFBIG instead and the run ends as a failed result."""
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def simulate_into(loaded: LoadedScenario, sink: HDF5Sink, progress,
                  conclude=None) -> RunStopped | None:
    """Compile and run; any failure after validation ends as a `failed` result file. Returns
    the stop request (signal, budget) that ended the run, if one did. `conclude(stop)`, if
    given, ends the command (from another thread) when a signal comes while one long call
    into LLVM keeps this thread compiling (run_control's compile watchdog)."""
    try:  # importing numba takes a second: a signal meanwhile stops the run at once
        with raise_on_signals():
            from propdyn.engine.simulate import compile_model, simulate  # heavy: only for run
        freeze_long_lived()
    except Interrupted as stop:
        request_stop(str(stop), stop.exit_code)
        return _stopped(sink)
    try:
        model = compile_model(loaded.scenario, source=loaded.source)
    except ScenarioError as err:  # physically impossible, found while compiling: bad input
        fail_bad_input(err)
    except Exception as exc:  # a valid scenario the engine cannot build: a failed run
        _fail_if_open(sink, failure_sentence(exc))
        return None
    check_output_size(model, loaded, sink.path)
    if stop_requested() is not None:  # a signal while loading or compiling: no samples
        return _stopped(sink)
    try:  # a signal while the kernels compile (minutes when cold) stops at once
        abandon = None if conclude is None else (lambda stop: conclude(_stopped(sink)))
        with interruptible_compiles(lambda: not sink.has_samples, abandon):
            simulate(model, sink, progress=progress)
    except CompileInterrupted:
        return _stopped(sink)
    except RunStopped as stop:
        _fail_if_open(sink, stop.reason)
        return stop
    except ResultWriteError as exc:
        _fail_if_open(sink, str(exc.strerror))
    except Exception as exc:  # simulate has already marked the file failed; say so
        _fail_if_open(sink, failure_sentence(exc))
    return None


def _stopped(sink: HDF5Sink) -> RunStopped:
    """End a run stopped before its first sample: a failed result saying so."""
    stop = stop_requested()
    _fail_if_open(sink, f"{stop.reason} before the first sample")
    return stop


def check_output_size(model, loaded: LoadedScenario, out: Path) -> None:
    """Refuse (exit 2) a run whose samples cannot be stored on the result's disk, or whose
    time grid cannot be held in memory: the figures in the message."""
    from propdyn.engine.series import series_layout

    simulation = loaded.scenario.simulation
    samples = sample_count(simulation.duration, simulation.output_interval)
    size = estimated_file_bytes(series_layout(model), samples)
    free = free_bytes(out.parent)
    problems = []
    if size > free:
        problems.append(f"{samples:.4g} samples would take up to {format_bytes(size)}; the disk "
                        f"of {out.parent} has {format_bytes(free)} free")
    memory, needed = available_memory_bytes(), GRID_BYTES_PER_SAMPLE * samples
    if memory is not None and needed > memory:
        problems.append(f"the time grid of {samples:.4g} samples needs {format_bytes(needed)} "
                        f"of memory; {format_bytes(memory)} is available")
    if problems:
        fail_bad_input(ScenarioError(loaded.source, [
            Problem("simulation.output_interval", f"{p}: raise output_interval or shorten "
                                                  "the duration") for p in problems]))


GRID_BYTES_PER_SAMPLE = 24  # the engine's sample times: arange, append and unique (3 doubles)


def _fail_if_open(sink: HDF5Sink, message: str) -> None:
    if sink.closed:
        return
    try:
        sink.fail(message, RunStats(), {})
    except ResultWriteError as exc:
        typer.echo(f"run failed: {message}; {exc.strerror}", err=True)


def write_run_report(out: Path, report_dir: Path, loaded: LoadedScenario) -> list[Path]:
    """The report of a run; a signal meanwhile removes it and exits 130 / 143 (the result
    file, closed already, is kept)."""
    with report_or_none(report_dir):
        from propdyn.reports.document import write_report

        result = read_result(out, allow_failed=True)
        return write_report(result, report_dir, title=loaded.scenario.name)


class RunProgress:
    """A rich progress bar on stderr, shown only on a terminal and once a run has lasted
    PROGRESS_DELAY seconds; called by the engine as progress(t_now, t_end) after every bounded
    compiled call (segment ends included) and by the result file's writer with the time of
    each block of samples (`at`), so it moves during a long coast. Both calls also honour a stop request (signal, --max-wall): they run
    in Python between the engine's compiled calls, where raising RunStopped is safe."""

    def __init__(self, enabled: bool = True, console: Console | None = None,
                 t_end: float | None = None, max_wall: float | None = None):
        self.console = console or Console(stderr=True)
        self.enabled = enabled and self.console.is_terminal
        self.started = time.perf_counter()
        self.t_end = t_end
        self.t_now = 0.0
        self.max_wall = max_wall
        self._check = OneShotCheck()
        self._bar: Progress | None = None
        self._task = None

    def __enter__(self) -> RunProgress:
        return self

    def __exit__(self, *exc_info) -> None:
        if self._bar is not None:
            self._bar.stop()

    def __call__(self, t_now: float, t_end: float) -> None:
        self.t_end = t_end
        self.at(t_now)

    def at(self, t_now: float) -> None:
        self.t_now = max(self.t_now, t_now)
        if self.max_wall is not None and time.perf_counter() - self.started > self.max_wall:
            request_stop(f"wall-time budget of {self.max_wall:g} s (--max-wall) spent at "
                         f"t = {self.t_now:.9g} s", FAILED_RUN_EXIT)
        self._check()
        if not self.enabled or self.t_end is None:
            return
        if self._bar is None:
            if time.perf_counter() - self.started < PROGRESS_DELAY:
                return
            self._start(self.t_end)
        self._bar.update(self._task, completed=self.t_now)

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
