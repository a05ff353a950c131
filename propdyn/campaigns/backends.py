"""Where the runs of a campaign execute: a local process pool, or a Dask cluster.

Both backends run the same function on the same plain arguments, and a run does not depend
on which process runs it (its random stream comes from its index, not from the worker), so
the results are identical whatever the backend. No scheduling of our own: the campaign keeps
at most `slots` runs in flight and the pool or the cluster places them.

Dask is optional (`pip install "propdyn[dask]"`); it is imported only when asked for.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import signal
import threading
import uuid
from contextlib import contextmanager
from typing import Any, Callable, Iterable, Iterator

DASK_EXTRA_HINT = 'pip install "propdyn[dask]"'
DASK_CONNECT_TIMEOUT = "20s"


class BackendError(Exception):
    """A backend that cannot be had (bad options, missing extra, unreachable scheduler)."""


def available_cores() -> int:
    """Cores this process may use (the affinity mask, which batch schedulers set)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


STOP_SIGNAL_OF = {signal.SIGINT: signal.SIGUSR1, signal.SIGTERM: signal.SIGTERM}
REASON_OF = {signal.SIGUSR1: (signal.SIGINT, 130), signal.SIGTERM: (signal.SIGTERM, 143)}


def _request_stop(signum: int, frame: Any) -> None:
    """In a worker: the run in progress stops (failed, its samples kept) at the engine's
    next check; nothing is raised here (compiled code may be running)."""
    from propdyn import run_control

    stopped_by, exit_code = REASON_OF[signum]
    run_control.request_stop(run_control.signal_reason(stopped_by), exit_code)


def _worker_setup() -> None:
    """In each pool process: a Ctrl-C at the terminal reaches the whole process group, but
    only the campaign decides what an interruption does: it sends SIGUSR1 (for a SIGINT) or
    SIGTERM, and the run in progress ends as a failed result with its samples. SIGXFSZ is
    ignored: past `ulimit -f` the write fails and the run ends failed, not the process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for signum in REASON_OF:
        signal.signal(signum, _request_stop)
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


class LocalPool:
    """`concurrent.futures.ProcessPoolExecutor` with `workers` processes."""

    name = "local"

    def __init__(self, workers: int):
        if workers < 1:
            raise BackendError(f"--workers must be at least 1; got {workers}")
        self.slots = workers
        self._executor = self._new_executor()

    def _new_executor(self) -> cf.ProcessPoolExecutor:
        # spawn: a fresh interpreter per worker, never a fork of a parent that runs threads
        # (the progress display), whose locks a forked child could inherit held
        return cf.ProcessPoolExecutor(self.slots, mp_context=multiprocessing.get_context("spawn"),
                                      initializer=_worker_setup)

    def describe(self) -> str:
        return f"local pool, {self.slots} worker{'s' if self.slots > 1 else ''}"

    def submit(self, fn: Callable, task: Any, label: str) -> cf.Future:
        try:
            return self._executor.submit(fn, task)
        except cf.BrokenExecutor:  # a worker died (crash, OOM kill): go on with a new pool
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = self._new_executor()
            return self._executor.submit(fn, task)

    def wait_any(self, futures: Iterable[cf.Future], timeout: float) -> set[cf.Future]:
        return cf.wait(list(futures), timeout, cf.FIRST_COMPLETED).done

    def stop_runs(self, signum: int | None) -> None:
        """Ask the runs in progress to stop (see `_worker_setup`)."""
        stop_signal = STOP_SIGNAL_OF.get(signum or signal.SIGTERM, signal.SIGTERM)
        for process in list(getattr(self._executor, "_processes", {}).values()):
            try:
                os.kill(process.pid, stop_signal)
            except (ProcessLookupError, TypeError):  # gone already, or not started
                pass

    def abort(self) -> None:
        """Stop now: kill the workers (their runs leave only hidden partial files)."""
        processes = list(getattr(self._executor, "_processes", {}).values())
        self._executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.kill()
        for process in processes:
            process.join(5)

    def close(self) -> None:
        self._executor.shutdown(wait=True, cancel_futures=True)


class DaskBackend:
    """A `dask.distributed.Client` on a running scheduler, or on a LocalCluster it owns.

    Dask workers write the result files themselves: on a real cluster the output folder must
    be on a file system every worker sees (as with any batch system)."""

    name = "dask"

    def __init__(self, client: Any, cluster: Any = None):
        self._client = client
        self._cluster = cluster
        self.slots = max(1, sum(client.nthreads().values()))

    def describe(self) -> str:
        where = "local Dask cluster" if self._cluster is not None else "Dask cluster at " + \
            str(self._client.scheduler.address)
        return f"{where}, {self.slots} worker thread{'s' if self.slots > 1 else ''}"

    def submit(self, fn: Callable, task: Any, label: str) -> Any:
        # pure=False: two runs are never the same task, whatever their arguments
        return self._client.submit(fn, task, key=f"propdyn-{label}-{uuid.uuid4().hex[:8]}",
                                   pure=False)

    def wait_any(self, futures: Iterable[Any], timeout: float) -> set[Any]:
        from distributed import wait

        futures = list(futures)
        try:
            wait(futures, timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            pass
        return {f for f in futures if f.done()}

    def stop_runs(self, signum: int | None) -> None:
        """Dask workers are threads of other processes: a run there cannot be asked to stop
        safely, so the runs in progress finish (no new ones start)."""

    def abort(self) -> None:
        self._client.cancel(list(self._client.futures.values()), force=True)
        self.close()

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise BackendError(f"Dask is not installed: {DASK_EXTRA_HINT}") from None
    return distributed


def dask_scheduler(address: str) -> DaskBackend:
    distributed = _import_distributed()
    try:
        client = distributed.Client(address, timeout=DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise BackendError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    return DaskBackend(client)


def dask_local(workers: int) -> DaskBackend:
    if workers < 1:
        raise BackendError(f"--dask-local must be at least 1; got {workers}")
    distributed = _import_distributed()
    # one single-threaded process per worker, like the local pool; no dashboard (no port to
    # take, no bokeh needed)
    with _children_ignore_sigint():
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                           processes=True, dashboard_address=None,
                                           silence_logs=logging.ERROR)
    return DaskBackend(distributed.Client(cluster), cluster)


@contextmanager
def _children_ignore_sigint() -> Iterator[None]:
    """Processes started meanwhile inherit SIGINT ignored (an ignored signal stays ignored
    across exec, and then neither Python nor asyncio installs a handler): a Ctrl-C at the
    terminal, which reaches the whole process group, would otherwise kill the Dask nannies
    and workers, leaving the runs they held without an answer."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def make_backend(workers: int | None = None, scheduler: str | None = None,
                 local_dask: int | None = None) -> LocalPool | DaskBackend:
    """The backend the options ask for; the local pool on every core by default."""
    chosen = [flag for flag, value in (("--workers", workers), ("--scheduler", scheduler),
                                       ("--dask-local", local_dask)) if value is not None]
    if len(chosen) > 1:
        raise BackendError(f"{' and '.join(chosen)} exclude each other: choose one backend")
    if scheduler is not None:
        return dask_scheduler(scheduler)
    if local_dask is not None:
        return dask_local(local_dask)
    return LocalPool(workers if workers is not None else available_cores())
