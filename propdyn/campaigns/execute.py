"""Execute a planned campaign on a backend, keeping its output folder consistent.

See campaign.py for the folder's layout and what an interruption or `--resume` does.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import signal
import tempfile
import threading
import time
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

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
    estimated_file_bytes,
    format_bytes,
    open_result,
    sample_count,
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
        _fail_if_open(sink, run_control.failure_sentence(exc))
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
    kept: int = 0  # complete results kept by --resume
    started: float = field(default_factory=time.perf_counter)

    def eta_seconds(self) -> float | None:
        finished_here = self.done + self.failed - self.finished_before
        if finished_here <= 0:
            return None
        remaining = self.total - self.done - self.failed
        return (time.perf_counter() - self.started) / finished_here * remaining


Progress = Callable[[Tally, str | None], None]  # (tally, line about the run that just ended)


def run_campaign(plan: Sequence[PlannedRun], out_dir: Path, backend, resume: bool = False,
                 progress: Progress | None = None, stop: StopRequest | None = None,
                 identity: dict[str, Any] | None = None) -> CampaignSummary:
    """Execute the plan on the backend into `out_dir`; see the module docstring. `stop`: a
    StopRequest the caller entered already (so that a signal before or after the runs is
    handled too); by default one is installed for the runs. `identity` (campaign_identity):
    kept in the folder; a --resume of another campaign is refused. The plan is read in order,
    one run at a time, as slots free up (a CampaignPlan builds each run then)."""
    progress = progress or (lambda tally, line: None)
    started = time.perf_counter()
    with _campaign_folder(out_dir, resume, identity), (stop or StopRequest()) as stop:
        table = _Table(plan, out_dir / TABLE_NAME)
        tally = Tally(total=len(plan))
        table.write(final=False)
        _execute(plan, table, backend, stop, tally, progress, resume)
        rows = table.write(final=True)
    return CampaignSummary(rows, table.path, tally.kept, stop.signum,
                           time.perf_counter() - started)


class _Table:
    """The rows of the runs reached so far (the others are `not_run`), and campaign.csv.
    While running, the file lists the runs reached; at the end, every run of the plan."""

    def __init__(self, plan: Sequence[PlannedRun], path: Path):
        self.plan = plan
        self.path = path
        self.rows: dict[int, dict[str, Any]] = {}  # by index in the plan
        self._next_write = 0.0
        self._took = 0.0

    def set(self, index: int, row: dict[str, Any]) -> None:
        self.rows[index] = row

    def write_if_due(self) -> None:
        """At most every TABLE_WRITE_INTERVAL, and never more than a tenth of the time."""
        if time.perf_counter() >= self._next_write:
            self.write(final=False)

    def write(self, final: bool) -> list[dict[str, Any]]:
        began = time.perf_counter()
        rows = [self._row(i) for i in range(len(self.plan))] if final else \
            [self.rows[i] for i in sorted(self.rows)]
        write_table(rows, self.path)
        self._took = time.perf_counter() - began
        self._next_write = time.perf_counter() + max(TABLE_WRITE_INTERVAL, 10 * self._took)
        return rows

    def _row(self, index: int) -> dict[str, Any]:
        if index in self.rows:
            return self.rows[index]
        inputs_of = getattr(self.plan, "inputs_of", None)
        if inputs_of is not None:  # without building the run's scenario
            run_id, inputs = inputs_of(index)
            return _row_of(run_id, inputs, {"status": STATUS_NOT_RUN, "message": ""})
        return _first_row(self.plan[index])


def _first_row(run: PlannedRun) -> dict[str, Any]:
    if run.task is None:
        return _row(run, {"status": STATUS_FAILED, "message": run.problem})
    return _row(run, {"status": STATUS_NOT_RUN, "message": ""})


def _row(run: PlannedRun, outcome: dict[str, Any]) -> dict[str, Any]:
    return _row_of(run.run_id, run.inputs, outcome)


def _row_of(run_id: str, inputs: dict[str, Any], outcome: dict[str, Any]) -> dict[str, Any]:
    head = {"run_id": run_id, "status": outcome["status"], "message": outcome["message"]}
    rest = {k: v for k, v in outcome.items() if k not in FIRST_COLUMNS}
    return {**head, **inputs, "wall_seconds": rest.pop("wall_seconds", None), **rest}


def _execute(plan: Sequence[PlannedRun], table: _Table, backend, stop: StopRequest,
             tally: Tally, progress: Progress, resume: bool) -> None:
    pending = iter(range(len(plan)))
    in_flight: dict[Any, tuple[int, PlannedRun]] = {}
    _submit(plan, pending, in_flight, table, backend, stop, tally, resume)
    tally.running = len(in_flight)
    progress(tally, None)
    while in_flight:
        if stop.requested:  # each poll: a run that started just then hears it too
            backend.stop_runs(stop.signum)
        if stop.immediate:
            _abort(backend, [run for _, run in in_flight.values()])
            tally.aborted, tally.running = len(in_flight), 0
            progress(tally, None)
            return
        ended = []
        for future in backend.wait_any(in_flight, POLL_INTERVAL):
            index, run = in_flight.pop(future)
            row = _row(run, _collect(future, run, stop.requested))
            table.set(index, row)
            _count(tally, row)
            ended.append(_run_line(row))
        _submit(plan, pending, in_flight, table, backend, stop, tally, resume)
        tally.running, tally.stopping = len(in_flight), stop.requested
        for line in ended:
            progress(tally, line)
        progress(tally, None)
        table.write_if_due()


def _submit(plan: Sequence[PlannedRun], pending: Iterator[int],
            in_flight: dict[Any, tuple[int, PlannedRun]], table: _Table, backend,
            stop: StopRequest, tally: Tally, resume: bool) -> None:
    """Keep the backend's slots busy, and no more: a stop then leaves nothing queued. Runs
    that need no worker (invalid, or complete already on --resume) are settled here."""
    while not stop.requested and len(in_flight) < backend.slots:
        index = next(pending, None)
        if index is None:
            return
        run = plan[index]
        if run.task is None:  # its scenario is invalid: failed, without a worker
            table.set(index, _first_row(run))
            tally.failed += 1
            tally.finished_before += 1
        elif resume and is_complete(run.task):
            table.set(index, _row(run, result_row(Path(run.task.result_path))))
            tally.done += 1
            tally.kept += 1
            tally.finished_before += 1
        else:
            in_flight[backend.submit(execute_run, run.task, run.run_id)] = (index, run)


def _collect(future, run: PlannedRun, stopping: bool) -> dict[str, Any]:
    """The row of a run that came back: from its file, or why the worker gave none."""
    try:
        outcome = future.result()
    except BaseException as exc:  # a dead worker, a cancelled task, a cluster gone
        _remove_partials(Path(run.task.result_path))
        if stopping:  # e.g. Ctrl-C reached the Dask workers too: not the run's fault
            return {"status": STATUS_NOT_RUN, "message": "interrupted"}
        return {"status": STATUS_FAILED, "message": "no result from the worker: "
                                                    + _worker_loss(exc)}
    row = result_row(Path(run.task.result_path))
    if outcome.status != STATUS_COMPLETE and not row.get("message"):
        row["message"] = outcome.message
    return row


def _worker_loss(exc: BaseException) -> str:
    """Why a worker gave no result, in words (a pool's BrokenProcessPool, Dask's errors)."""
    if "Broken" in type(exc).__name__:
        return ("its process died (killed, out of memory or crashed) before the run "
                "ended")
    return run_control.failure_sentence(exc)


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


def _abort(backend, running: list[PlannedRun]) -> None:
    """Kill the running runs; their hidden partial files go, their rows stay `not_run`."""
    backend.abort()
    for run in running:
        _remove_partials(Path(run.task.result_path))


def _remove_partials(final: Path) -> None:
    for partial in final.parent.glob(f".{final.stem}.partial-*.h5"):
        partial.unlink(missing_ok=True)


# ---------------------------------------------------------------------------- disk room


@dataclass(frozen=True)
class RoomNeeded:
    """What a campaign's results take on disk: at least (each file's fixed part, measured by
    writing an empty result of the same layout) and at most (plus every sample
    uncompressed), against what the folder's disk has free."""

    runs: int
    least: int  # [bytes]
    most: int  # [bytes]
    free: int  # [bytes]
    folder: Path

    def describe(self, bound: int) -> str:
        return (f"{self.runs} runs take {'at least' if bound == self.least else 'up to'} "
                f"{format_bytes(bound)} (each result at least {format_bytes(self.least / self.runs)}"
                f", up to {format_bytes(self.most / self.runs)} on average); the disk of "
                f"{self.folder} has {format_bytes(self.free)} free")


def room_needed(plan: Sequence[PlannedRun], out_dir: Path, resume: bool = False) -> RoomNeeded:
    """Estimate the campaign's results against the free disk (nothing is run; the layout of
    each scenario comes from compiling its model, which is cheap)."""
    scenarios = getattr(plan, "scenarios", None)
    if scenarios is None:  # a list of runs: their own scenarios
        counts = [(scenario_from_data(tomllib.loads(run.task.scenario_toml), run.run_id),
                   run.task.scenario_toml, 1) for run in plan if run.task is not None]
    else:
        counts = [(nominal.scenario, nominal.toml_text, plan.points * per_point)
                  for nominal, per_point in zip(scenarios, plan.runs_per_point)]
    least = most = 0
    for scenario, text, runs in counts:
        fixed, samples = _result_bytes(scenario, text)
        least += runs * fixed
        most += runs * (fixed + samples)
    if resume:  # complete runs are on disk already
        kept = sum(f.stat().st_size for f in (out_dir / RUNS_DIR).glob("*.h5")) \
            if (out_dir / RUNS_DIR).is_dir() else 0
        least, most = max(0, least - kept), max(0, most - kept)
    folder = _existing_parent(out_dir)
    return RoomNeeded(max(len(plan), 1), least, most, shutil.disk_usage(folder).free, folder)


def _result_bytes(scenario, text: str) -> tuple[int, int]:
    """(bytes of a result file holding no sample, bytes of its samples uncompressed)."""
    from propdyn.engine.compile import compile_model  # numba: only when a campaign starts
    from propdyn.engine.series import series_layout

    try:
        layout = series_layout(compile_model(scenario))
    except Exception:  # noqa: BLE001 - a scenario the engine refuses: its runs will say why
        return 0, 0
    simulation = scenario.simulation
    with tempfile.TemporaryDirectory(prefix="propdyn-size-") as folder:
        sink = HDF5Sink(Path(folder) / "empty.h5", text, "0" * 64)
        sink.begin(layout)
        sink.finish(RunStats(), {})
        fixed = sink.path.stat().st_size
    return fixed, estimated_file_bytes(layout, sample_count(simulation.duration,
                                                            simulation.output_interval))


def check_room(plan: Sequence[PlannedRun], out_dir: Path, resume: bool = False) -> str:
    """CampaignError if the results cannot fit on the disk even at their smallest (the figures
    in the message); a warning (returned, "" if none) if they may not fit at their largest."""
    room = room_needed(plan, out_dir, resume)
    if room.least > room.free:
        raise CampaignError(f"{out_dir}: the results cannot be stored: {room.describe(room.least)}"
                            ". Fewer runs (montecarlo.runs, --sweep), a longer "
                            "simulation.output_interval or another disk")
    if room.most > room.free:
        return (f"{out_dir}: the results may not fit: {room.describe(room.most)}; runs that "
                "find the disk full end failed (their samples so far kept)")
    return ""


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


def campaign_identity(plan: Sequence[PlannedRun], sources: list[str], sweeps: list[str],
                      overrides: list[str]) -> dict[str, Any]:
    """What makes a campaign itself: the exact text of each scenario (after --set, so with
    its Monte Carlo table and seed) and each sweep's values, hashed; with the command's words,
    to name it. Every run follows from these, so no run is built to compute it."""
    scenarios = getattr(plan, "scenarios", None)
    if scenarios is not None:  # a CampaignPlan
        made_of = {"scenarios": [(s.source, s.sha256) for s in scenarios],
                   "sweeps": [(s.path, list(s.texts)) for s in plan.sweeps],
                   "runs": len(plan)}
    else:  # a list of runs: each run's scenario text
        made_of = {"runs": [(run.run_id, run.task.scenario_sha256 if run.task else run.problem)
                            for run in plan]}
    digest = hashlib.sha256(json.dumps(made_of).encode("utf-8")).hexdigest()
    return {"identity": digest, "identity_of": IDENTITY_KIND, "scenarios": list(sources),
            "sweeps": list(sweeps), "set": list(overrides), "runs": len(plan)}


IDENTITY_KIND = "scenario texts and sweep values (propdyn 2)"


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
    if stored.get("identity_of") != identity.get("identity_of"):
        return  # an identity of another kind (an older propdyn's): checked run by run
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
