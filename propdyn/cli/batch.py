"""`propdyn batch FILES_OR_NAMES... -o DIR`: a campaign of runs (scenarios, sweeps, Monte Carlo).

Exit codes: 0 every run complete; 1 some run failed (the table says which and why); 2 bad
input or usage (nothing runs); 128 + the signal number when interrupted (SIGINT 130,
SIGTERM 143): the runs done are kept, `--resume` finishes the campaign.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from propdyn.campaigns.backends import BackendError, make_backend
from propdyn.campaigns.campaign import (
    RUNS_DIR,
    STATUS_COMPLETE,
    STATUS_FAILED,
    STATUS_NOT_RUN,
    CampaignError,
    CampaignSummary,
    StopRequest,
    Tally,
    campaign_identity,
    check_output_folder,
    check_room,
    plan_campaign,
    run_campaign,
)
from propdyn.campaigns.sweeps import parse_sweep
from propdyn.cli.errors import BAD_INPUT_EXIT, STRICT_OPTION, check_plausible, fail_bad_input
from propdyn.cli.outputs import report_or_none
from propdyn.run_control import Interrupted, raise_on_signals
from propdyn.scenarios.errors import ScenarioError
from propdyn.scenarios.load import load_scenario

FAILED_RUN_EXIT = 1
REPORT_DIR = "report"
FAILURES_SHOWN = 10  # in the closing summary; the table has them all


def batch(
    sources: list[str] = typer.Argument(..., metavar="FILES_OR_NAMES...",
                                        help="Scenario files or built-in names."),
    output: Path = typer.Option(..., "-o", "--output", metavar="DIR",
                                help="Campaign folder: runs/<run-id>.h5, campaign.csv, report/."),
    sweeps: list[str] = typer.Option([], "--sweep", metavar="PATH=V1,V2,...",
                                     help="Sweep a field over values; several --sweep: the grid."),
    overrides: list[str] = typer.Option([], "--set", metavar="PATH=VALUE",
                                        help="Override a field of every scenario first, as "
                                             "`run --set` does."),
    workers: int | None = typer.Option(None, "--workers", metavar="N", min=1,
                                       help="Local worker processes (default: every core)."),
    scheduler: str | None = typer.Option(None, "--scheduler", metavar="tcp://HOST:PORT",
                                         help="Submit to a running Dask cluster."),
    dask_local: int | None = typer.Option(None, "--dask-local", metavar="N", min=1,
                                          help="Start a local Dask cluster of N workers."),
    resume: bool = typer.Option(False, "--resume", metavar="",
                                help="Continue the same campaign in DIR: keep its complete runs."),
    report: bool = typer.Option(True, "--report/--no-report", metavar="",
                                help="Write the campaign report (histograms, scatter plots)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", metavar="",
                               help="No progress and no summary."),
    strict: bool = STRICT_OPTION,
) -> None:
    """Run every scenario x sweep point x Monte Carlo run into DIR."""
    try:
        plan = plan_campaign(sources, [parse_sweep(text) for text in sweeps], output, overrides)
        plausible = [check_plausible(load_scenario(s, overrides), strict) for s in sources]
    except ScenarioError as err:
        fail_bad_input(err)
    if not all(plausible):
        raise typer.Exit(BAD_INPUT_EXIT)
    identity = campaign_identity(plan, sources, sweeps, overrides)
    _usage_guard(check_output_folder, output, resume, identity)
    try:  # before any run or folder; writes (and removes) one empty result in a temp folder
        with raise_on_signals():
            warning = _usage_guard(check_room, plan, output, resume)
    except Interrupted as stop:
        typer.echo(f"propdyn: {stop}; nothing was written", err=True)
        raise typer.Exit(stop.exit_code) from None
    if warning:
        typer.echo(f"warning: {warning}", err=True)
    # from here on a signal is the campaign's: before the runs it stops them from starting,
    # after them it cannot cut the table or the summary short
    with StopRequest() as stop:
        summary, where = _run(plan, output, resume, quiet, stop, identity, workers, scheduler,
                              dask_local)
        if stop.requested and summary.interrupted_by is None:  # just after the last run
            summary.interrupted_by = stop.signum
        report_files = _write_report(summary, output) if report and _worth_a_report(summary) \
            else []
        if not quiet:
            print_summary(summary, output, report_files, where)
    raise typer.Exit(exit_code(summary))


def _run(plan, output: Path, resume: bool, quiet: bool, stop: StopRequest, identity,
         *backend_options):
    backend = _usage_guard(make_backend, *backend_options)
    where = backend.describe()
    try:
        with CampaignProgress(len(plan), where, enabled=not quiet) as progress:
            summary = _usage_guard(run_campaign, plan, output, backend, resume, progress, stop,
                                   identity)
    finally:
        backend.close()
    return summary, where


def _usage_guard(action, *args):
    """Run `action`; a backend or folder that cannot be had is bad usage: exit 2."""
    try:
        return action(*args)
    except (BackendError, CampaignError) as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(BAD_INPUT_EXIT) from None


def exit_code(summary: CampaignSummary) -> int:
    if summary.interrupted_by is not None:
        return 128 + summary.interrupted_by
    return FAILED_RUN_EXIT if summary.failed else 0


def _worth_a_report(summary: CampaignSummary) -> bool:
    return summary.interrupted_by is None and summary.count(STATUS_COMPLETE) > 0


def _write_report(summary: CampaignSummary, output: Path) -> list[Path]:
    """The campaign report; a signal meanwhile removes it and exits 130 / 143 (the runs and
    the table are written already)."""
    with report_or_none(output / REPORT_DIR):
        from propdyn.reports.campaign import write_campaign_report  # matplotlib: when needed

        return write_campaign_report(summary.rows, output / REPORT_DIR,
                                     title=f"campaign {output.name}")


class CampaignProgress:
    """Runs done, failed, running and the time left, on stderr: a live bar on a terminal,
    one line per finished run otherwise (logs of batch jobs and CI)."""

    def __init__(self, total: int, where: str, enabled: bool = True,
                 console: Console | None = None):
        self.console = console or Console(stderr=True)
        self.enabled = enabled
        self.live = enabled and self.console.is_terminal
        self.where = where
        self.total = total
        self._told_stopping = False
        self._bar = Progress(TextColumn("campaign"), BarColumn(), MofNCompleteColumn(),
                             TextColumn("{task.fields[counts]}"), TimeElapsedColumn(),
                             TextColumn("left {task.fields[eta]}"), console=self.console,
                             transient=True) if self.live else None
        self._task = self._bar.add_task("runs", total=total, counts="", eta="?") \
            if self._bar else None

    def __enter__(self) -> CampaignProgress:
        if self.enabled:
            self.console.print(f"{self.total} runs on {self.where}", highlight=False,
                               soft_wrap=True)
        if self._bar is not None:
            self._bar.start()
        return self

    def __exit__(self, *exc_info) -> None:
        if self._bar is not None:
            self._bar.stop()

    def __call__(self, tally: Tally, line: str | None) -> None:
        if not self.enabled:
            return
        self._tell_stopping(tally)
        if self._bar is not None:
            self._bar.update(self._task, completed=tally.done + tally.failed,
                             counts=_counts(tally), eta=_duration(tally.eta_seconds()))
            if line and line.split()[1] != STATUS_COMPLETE:  # failures stay above the bar
                self._bar.console.print(line, highlight=False, markup=False, soft_wrap=True)
        elif line:
            finished = tally.done + tally.failed
            self.console.print(f"[{finished:>{len(str(tally.total))}}/{tally.total}] {line} | "
                               f"{_counts(tally)}, left {_duration(tally.eta_seconds())}",
                               highlight=False, markup=False, soft_wrap=True)

    def _tell_stopping(self, tally: Tally) -> None:
        if tally.aborted:
            self.console.print(f"interrupted again: stopped the {tally.aborted} running "
                               "(their partial files removed)", highlight=False, markup=False,
                               soft_wrap=True)
        if tally.stopping and not self._told_stopping:
            self._told_stopping = True
            self.console.print(f"interrupted: no new runs; the {tally.running} running are "
                               "asked to stop (kept as failed, with their samples; on Dask "
                               "they finish); interrupt again to kill them now",
                               highlight=False, markup=False, soft_wrap=True)


def _counts(tally: Tally) -> str:
    return f"done {tally.done}, failed {tally.failed}, running {tally.running}"


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    if seconds < 10:
        return f"{seconds:.1f} s"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{seconds:02d}" if hours else f"{minutes}:{seconds:02d}"


def print_summary(summary: CampaignSummary, output: Path, report_files: list[Path],
                  where: str) -> None:
    """One screen: how many runs ended how, which failed and why, where the files are."""
    counts = (f"{len(summary.rows)} runs: {summary.count(STATUS_COMPLETE)} complete, "
              f"{summary.count(STATUS_FAILED)} failed")
    if summary.count(STATUS_NOT_RUN):
        counts += f", {summary.count(STATUS_NOT_RUN)} not run"
    kept = f"; {summary.skipped} kept from before" if summary.skipped else ""
    lines = [f"{counts}{kept} ({where}, {_duration(summary.elapsed)})"]
    lines += _failure_lines(summary)
    if summary.interrupted_by is not None:
        lines.append("interrupted: the same command with --resume finishes the campaign")
    lines += [f"table    {summary.table}", f"results  {output / RUNS_DIR}/"]
    if report_files:
        lines.append(f"report   {report_files[-1].parent}/ ({len(report_files) - 1} figures + "
                     f"{report_files[-1].name})")
    typer.echo("\n".join(lines))


def _failure_lines(summary: CampaignSummary) -> list[str]:
    failed = summary.failed
    lines = [f"failed   {row['run_id']}: {row['message']}" for row in failed[:FAILURES_SHOWN]]
    if len(failed) > FAILURES_SHOWN:
        lines.append(f"         ... and {len(failed) - FAILURES_SHOWN} more (see the table)")
    return lines


def register(app: typer.Typer) -> None:
    app.command("batch")(batch)
