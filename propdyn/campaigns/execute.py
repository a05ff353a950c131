"""Execute a planned campaign on a backend, keeping its output folder consistent.

See campaign.py for the folder's layout and what an interruption or `--resume` does.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import signal
import threading
import time
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from propdyn.campaigns.plan import RUNS_DIR, PlannedRun, RunTask, _reason
from propdyn.campaigns.table import FIRST_COLUMNS, TABLE_NAME, result_row, write_table
from propdyn.engine.output import RunStats
from propdyn import run_control
from propdyn.results.hdf5 import (
    STATUS_COMPLETE,
    STATUS_FAILED,
    HDF5Sink,
    ResultFileError,
    ResultWriteError,
    open_result,
)
from propdyn.scenarios.errors import ScenarioError
from propdyn.scenarios.load import scenario_from_data

LOCK_NAME = ".propdyn-campaign.lock"
STATUS_NOT_RUN = "not_run"  # planned, but the campaign was interrupted before it ran
TABLE_WRITE_INTERVAL = 2.0  # [s] rewrite campaign.csv at most this often while running
POLL_INTERVAL = 0.25  # [s] how often the loop looks at signals and refreshes progress


class CampaignError(Exception):
    """The campaign cannot start (the output folder is in use or holds another campaign)."""


@dataclass(frozen=True)
class RunOutcome:
    run_id: str
    status: str
    message: str


def execute_run(task: RunTask) -> RunOutcome:
    """Simulate one run into its result file. Runs in a worker process (pool or Dask); never
    raises for a failed run: the file says `failed` and why."""
    from propdyn.engine.simulate import compile_model, simulate  # numba: workers only

    run_control.reset()  # a stop request is for the run it came during (see backends.py)
    sink = HDF5Sink(task.result_path, task.scenario_toml, task.scenario_sha256, task.attrs)
    check = run_control.OneShotCheck()  # in Python between compiled calls: safe to raise
    sink.progress = check
    sink.refuse_non_finite = True  # a complete result never holds nan or inf
    try:
        scenario = scenario_from_data(tomllib.loads(task.scenario_toml), task.run_id)
        model = compile_model(scenario)
        check()
        simulate(model, sink, progress=check)
    except run_control.RunStopped as stop:
        _fail_if_open(sink, stop.reason)
    except ScenarioError as err:  # physically impossible, found while compiling
        _fail_if_open(sink, _reason(err))
    except ResultWriteError as exc:
        _fail_if_open(sink, str(exc.strerror))
    except Exception as exc:  # simulate marks the file failed before raising
        _fail_if_open(sink, f"{type(exc).__name__}: {exc}")
    return RunOutcome(task.run_id, str(sink.status), sink.message)


def _fail_if_open(sink: HDF5Sink, message: str) -> None:
    if not sink.closed:
        try:
            sink.fail(message, RunStats(), {})
        except ResultWriteError:  # not even a small failed file fits: the row says why
            pass


def is_complete(task: RunTask) -> bool:
    """A result to keep on --resume: complete, readable to its last sample, and made from
    the same scenario text (a changed scenario or a half-written file is redone)."""
    try:
        with open_result(task.result_path) as stored:
            if stored.attrs["scenario_sha256"] != task.scenario_sha256:
                return False
            n = stored.length()
            for name in ("time", *stored.layout):
                stored.read(name, slice(max(n - 1, 0), n))
    except ResultFileError:
        return False
    return True


class StopRequest:
    """SIGINT/SIGTERM during a campaign: the first stops submitting (running runs finish),
    the second stops now. Installed only in the main thread (where signals are delivered)."""

    def __init__(self) -> None:
        self.count = 0
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}
        self._depth = 0

    @property
    def requested(self) -> bool:
        return self.count > 0

    @property
    def immediate(self) -> bool:
        return self.count > 1

    def _handle(self, signum: int, frame: Any) -> None:
        self.count += 1
        self.signum = self.signum or signum

    def __enter__(self) -> StopRequest:
        self._depth += 1
        if self._depth == 1 and threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self._depth -= 1
        if self._depth == 0:  # the outermost `with` (a caller's) restores the handlers
            for signum, handler in self._previous.items():
                signal.signal(signum, handler)
            self._previous.clear()


# ------------------------------------------------------------------------------ execution


@dataclass
class CampaignSummary:
    rows: list[dict[str, Any]]
    table: Path
    skipped: int = 0  # complete results kept by --resume
    interrupted_by: int | None = None  # the signal that stopped the campaign
    elapsed: float = 0.0  # [s] wall time of the campaign

    def count(self, status: str) -> int:
        return sum(row["status"] == status for row in self.rows)

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [row for row in self.rows if row["status"] == STATUS_FAILED]


@dataclass
class Tally:
    """What the progress display shows; `finished_before` runs (kept by --resume, or invalid
    and never started) took no time here, so they do not enter the estimate of time left."""

    total: int
    done: int = 0
    failed: int = 0
    running: int = 0
    finished_before: int = 0
    stopping: bool = False  # an interruption was asked for: no new runs start
    aborted: int = 0  # runs killed by a second interruption
    started: float = field(default_factory=time.perf_counter)

    def eta_seconds(self) -> float | None:
        finished_here = self.done + self.failed - self.finished_before
        if finished_here <= 0:
            return None
        remaining = self.total - self.done - self.failed
        return (time.perf_counter() - self.started) / finished_here * remaining


Progress = Callable[[Tally, str | None], None]  # (tally, line about the run that just ended)


def run_campaign(plan: list[PlannedRun], out_dir: Path, backend, resume: bool = False,
                 progress: Progress | None = None, stop: StopRequest | None = None,
                 identity: dict[str, Any] | None = None) -> CampaignSummary:
    """Execute the plan on the backend into `out_dir`; see the module docstring. `stop`: a
    StopRequest the caller entered already (so that a signal before or after the runs is
    handled too); by default one is installed for the runs. `identity` (campaign_identity):
    kept in the folder; a --resume of another campaign is refused."""
    progress = progress or (lambda tally, line: None)
    started = time.perf_counter()
    with _campaign_folder(out_dir, resume, identity), (stop or StopRequest()) as stop:
        rows = {run.run_id: _first_row(run) for run in plan}
        todo = [run for run in plan if run.task is not None]
        kept = [run for run in todo if is_complete(run.task)] if resume else []
        for run in kept:
            rows[run.run_id] = _row(run, result_row(Path(run.task.result_path)))
        todo = [run for run in todo if run not in kept]
        tally = _initial_tally(rows, len(kept))
        table = out_dir / TABLE_NAME
        write_table(list(rows.values()), table)
        _execute(todo, rows, backend, stop, tally, progress, table)
        write_table(list(rows.values()), table)
    return CampaignSummary(list(rows.values()), table, len(kept), stop.signum,
                           time.perf_counter() - started)


def _first_row(run: PlannedRun) -> dict[str, Any]:
    if run.task is None:
        return _row(run, {"status": STATUS_FAILED, "message": run.problem})
    return _row(run, {"status": STATUS_NOT_RUN, "message": ""})


def _row(run: PlannedRun, outcome: dict[str, Any]) -> dict[str, Any]:
    head = {"run_id": run.run_id, "status": outcome["status"], "message": outcome["message"]}
    rest = {k: v for k, v in outcome.items() if k not in FIRST_COLUMNS}
    return {**head, **run.inputs, "wall_seconds": rest.pop("wall_seconds", None), **rest}


def _initial_tally(rows: dict[str, dict[str, Any]], kept: int) -> Tally:
    failed = sum(row["status"] == STATUS_FAILED for row in rows.values())
    return Tally(total=len(rows), done=kept, failed=failed, finished_before=kept + failed)


def _execute(todo: list[PlannedRun], rows: dict[str, dict[str, Any]], backend, stop: StopRequest,
             tally: Tally, progress: Progress, table: Path) -> None:
    pending = list(todo)
    in_flight: dict[Any, PlannedRun] = {}
    last_write = time.perf_counter()
    _submit(pending, in_flight, backend, stop)
    tally.running = len(in_flight)
    progress(tally, None)
    while in_flight:
        if stop.requested:  # each poll: a run that started just then hears it too
            backend.stop_runs(stop.signum)
        if stop.immediate:
            _abort(backend, in_flight)
            tally.aborted, tally.running = len(in_flight), 0
            progress(tally, None)
            return
        ended = []
        for future in backend.wait_any(in_flight, POLL_INTERVAL):
            run = in_flight.pop(future)
            rows[run.run_id] = _row(run, _collect(future, run, stop.requested))
            _count(tally, rows[run.run_id])
            ended.append(_run_line(rows[run.run_id]))
        _submit(pending, in_flight, backend, stop)  # before reporting: `running` is current
        tally.running, tally.stopping = len(in_flight), stop.requested
        for line in ended:
            progress(tally, line)
        progress(tally, None)
        if time.perf_counter() - last_write > TABLE_WRITE_INTERVAL:
            write_table(list(rows.values()), table)
            last_write = time.perf_counter()


def _submit(pending: list[PlannedRun], in_flight: dict[Any, PlannedRun], backend,
            stop: StopRequest) -> None:
    """Keep the backend's slots busy, and no more: a stop then leaves nothing queued."""
    while pending and not stop.requested and len(in_flight) < backend.slots:
        run = pending.pop(0)
        in_flight[backend.submit(execute_run, run.task, run.run_id)] = run


def _collect(future, run: PlannedRun, stopping: bool) -> dict[str, Any]:
    """The row of a run that came back: from its file, or why the worker gave none."""
    try:
        outcome = future.result()
    except BaseException as exc:  # a dead worker, a cancelled task, a cluster gone
        _remove_partials(Path(run.task.result_path))
        if stopping:  # e.g. Ctrl-C reached the Dask workers too: not the run's fault
            return {"status": STATUS_NOT_RUN, "message": "interrupted"}
        return {"status": STATUS_FAILED, "message": f"no result from the worker: "
                                                    f"{type(exc).__name__}: {exc}"}
    row = result_row(Path(run.task.result_path))
    if outcome.status != STATUS_COMPLETE and not row.get("message"):
        row["message"] = outcome.message
    return row


def _count(tally: Tally, row: dict[str, Any]) -> None:
    if row["status"] == STATUS_COMPLETE:
        tally.done += 1
    elif row["status"] == STATUS_FAILED:
        tally.failed += 1


def _run_line(row: dict[str, Any]) -> str:
    wall = row.get("wall_seconds")
    took = f" in {wall:.3g} s" if isinstance(wall, float) else ""
    why = f": {row['message']}" if row["message"] else ""
    return f"{row['run_id']} {row['status']}{took}{why}"


def _abort(backend, in_flight: dict[Any, PlannedRun]) -> None:
    """Kill the running runs; their hidden partial files go, their rows stay `not_run`."""
    backend.abort()
    for run in in_flight.values():
        _remove_partials(Path(run.task.result_path))


def _remove_partials(final: Path) -> None:
    for partial in final.parent.glob(f".{final.stem}.partial-*.h5"):
        partial.unlink(missing_ok=True)


# ------------------------------------------------------------------------- output folder


@contextmanager
def _campaign_folder(out_dir: Path, resume: bool,
                     identity: dict[str, Any] | None = None) -> Iterator[None]:
    """The folder, locked for this campaign, with no partial file left from an earlier one."""
    runs = out_dir / RUNS_DIR
    runs.mkdir(parents=True, exist_ok=True)
    with open(out_dir / LOCK_NAME, "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CampaignError(f"{out_dir}: another campaign is writing to this folder") \
                from None
        check_output_folder(out_dir, resume, identity)
        if identity is not None:
            _write_identity(out_dir / IDENTITY_NAME, identity)
        for partial in runs.glob(".*.partial-*.h5"):  # a killed writer's: never a result
            partial.unlink(missing_ok=True)
        yield


IDENTITY_NAME = "campaign.json"


def campaign_identity(plan: list[PlannedRun], sources: list[str], sweeps: list[str],
                      overrides: list[str]) -> dict[str, Any]:
    """What makes a campaign itself: the exact scenario text of every run (so its scenarios,
    sweeps, overrides and Monte Carlo draws), hashed; and the command's words, to name it."""
    runs = [(run.run_id, run.task.scenario_sha256 if run.task else run.problem) for run in plan]
    digest = hashlib.sha256(json.dumps(runs).encode("utf-8")).hexdigest()
    return {"identity": digest, "scenarios": list(sources), "sweeps": list(sweeps),
            "set": list(overrides), "runs": len(plan)}


def describe_identity(identity: dict[str, Any]) -> str:
    words = [", ".join(identity.get("scenarios", [])) or "?"]
    words += [f"--sweep {s}" for s in identity.get("sweeps", [])]
    words += [f"--set {s}" for s in identity.get("set", [])]
    return (f"{' '.join(words)} ({identity.get('runs', '?')} runs, identity "
            f"{str(identity.get('identity', '?'))[:12]})")


def _check_identity(out_dir: Path, identity: dict[str, Any] | None) -> None:
    stored_path = out_dir / IDENTITY_NAME
    if identity is None or not stored_path.is_file():
        return  # a folder from before identities: its runs are checked one by one
    try:
        stored = json.loads(stored_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CampaignError(f"{stored_path}: unreadable ({exc}); not resuming an unknown "
                            "campaign") from None
    if stored.get("identity") != identity["identity"]:
        raise CampaignError(f"{out_dir}: holds another campaign, {describe_identity(stored)}; "
                            f"this one is {describe_identity(identity)}. --resume continues "
                            "the same campaign only: choose another folder")


def check_output_folder(out_dir: Path, resume: bool,
                        identity: dict[str, Any] | None = None) -> None:
    """Refuse, before anything runs, a folder that cannot take this campaign."""
    if out_dir.exists() and not out_dir.is_dir():
        raise CampaignError(f"{out_dir}: is a file; give a folder for the campaign")
    if not resume and out_dir.is_dir() and _holds_results(out_dir):
        raise CampaignError(f"{out_dir}: already holds a campaign; --resume to continue it "
                            f"(its complete runs are kept), or choose another folder")
    parent = out_dir if out_dir.is_dir() else _existing_parent(out_dir)
    if not os.access(parent, os.W_OK):
        raise CampaignError(f"{out_dir}: folder {parent} is not writable")
    if resume and out_dir.is_dir():
        _check_identity(out_dir, identity)


def _write_identity(path: Path, identity: dict[str, Any]) -> None:
    temporary = path.with_name(f".{path.name}.partial-{os.getpid()}")
    temporary.write_text(json.dumps(identity, indent=1) + "\n", encoding="utf-8")
    os.replace(temporary, path)


def _existing_parent(path: Path) -> Path:
    path = path.absolute()
    while not path.exists():
        path = path.parent
    return path


def _holds_results(out_dir: Path) -> bool:
    return (out_dir / TABLE_NAME).exists() or any((out_dir / RUNS_DIR).glob("*.h5"))
