"""`propdyn warmup`: compile every numerical kernel into the cache ahead of time; and the
notice shown on a terminal while kernels compile during any command.

The kernels are reached only through the engine's public functions: every built-in scenario,
cut to a few simulated seconds, with each integrator, goes through
propdyn.engine.simulate.compile_model and simulate (in memory). That compiles exactly the
specialisations real runs use; afterwards `_jit_cache.cache_status()` must find every cached
kernel of the engine (tests/cli/test_startup.py), so a kernel these runs do not reach shows up.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

import typer

from propdyn import _jit_cache, run_control
from propdyn.run_control import Interrupted, raise_on_signals

WARMUP_DURATION = 2.0  # [s] simulated per case (at least)
BURN_SECONDS = 0.5  # [s] each burn of a case, moved to start at 0.5, 3.5, ... s
BURN_SPACING = 3.0  # [s] from one burn's start to the next: room for 1 s ramps
WARMUP_INTEGRATORS = (("dop853", ()), ("rk45", ()), ("rk4", ("simulation.step=0.01",)))
NOTICE = "compiling numerical kernels, once, about {seconds} s"
SPINNER_GRACE = 0.25  # [s] between kernels compiled back to back the spinner keeps turning


def _console():
    from rich.console import Console

    return Console(stderr=True)


class CompileNotice:
    """While numba compiles in this process: on a terminal, NOTICE once and a spinner (also
    under --quiet; never in a pipe or a log). Counts the compilations and their time.

    Cheap when the cache is warm: the cache is checked from its files (no numba import) and
    nothing else happens. `listen=True` counts compilations whatever the check says.
    `what`: "run", "warmup" or "validate", whose last compile time on this machine the
    estimate scales (_jit_cache.estimated_compile_seconds); `record`: remember this one's on
    a clean exit; `scale`: the share of that estimate this process waits (`warmup --jobs`:
    the heaviest job's)."""

    def __init__(self, console=None, listen: bool = False, show: bool = True,
                 what: str = "run", record: bool = False, scale: float = 1.0):
        self.console = console
        self.scale = scale  # the share of the estimate this process waits (warmup --jobs)
        self.listen = listen
        self.show = show
        self.what = what
        self.record = record
        self.compiled = 0  # numba:compile events: one per kernel (and signature) compiled
        self.seconds = 0.0  # [s] wall time inside (outermost) compilations
        self.status: _jit_cache.CacheStatus | None = None
        self._depth = 0
        self._started = 0.0
        self._spinner = None
        self._unregister = None
        self._spun = False  # the spinner runs for the first burst of compilation only
        self._last_end = 0.0
        self._listener = None
        self._lock = threading.Lock()

    @property
    def kind(self) -> str:
        """What compiles: `what` ("warmup", "validate"), or for a run the kind of the run
        the command loaded (_jit_cache.expected_run)."""
        return _jit_cache.expected_run() if self.what == "run" else self.what

    def __enter__(self) -> CompileNotice:
        self.status = _jit_cache.cache_status()
        if not (self.status.is_cold or self.listen):
            return self
        from numba.core import event

        self._listener = _make_listener(self)
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, exc_type, *exc_info) -> None:
        if self._listener is not None:
            from numba.core import event

            event.unregister("numba:compile", self._listener)
            self._listener = None
        self._stop_spinner()
        if self.record and exc_type is None and self.seconds > 0 and self.status is not None:
            _jit_cache.record_compile_seconds(self.seconds, self.status, self.kind)

    # -- called by the listener (the compiling thread)
    def started(self) -> None:
        self._depth += 1
        if self._depth > 1:
            return
        self._started = time.perf_counter()
        if self.show and not self._spun:
            self._spun = True
            self._start_spinner()

    def ended(self) -> None:
        self.compiled += 1
        self._depth -= 1
        if self._depth > 0:
            return
        self._last_end = time.perf_counter()
        self.seconds += self._last_end - self._started
        if self._spinner is not None:
            timer = threading.Timer(SPINNER_GRACE, self._stop_if_idle)
            timer.daemon = True
            timer.start()

    # -- the terminal
    def _start_spinner(self) -> None:
        console = self.console if self.console is not None else _console()
        if not console.is_terminal:
            return
        seconds = _jit_cache.estimated_compile_seconds(self.status, self.kind) * self.scale
        console.print(NOTICE.format(seconds=_round(seconds)), highlight=False)
        self._spinner = console.status("compiling", spinner="dots")
        self._spinner.start()
        # a stop during the compile ends the command at once: put away before its last words
        self._unregister = run_control.on_stop(self._stop_spinner)

    def _stop_if_idle(self) -> None:
        if self._depth == 0 and time.perf_counter() - self._last_end >= 0.9 * SPINNER_GRACE:
            self._stop_spinner()

    def _stop_spinner(self) -> None:
        with self._lock:
            spinner, self._spinner = self._spinner, None
            unregister, self._unregister = self._unregister, None
        if spinner is not None:
            spinner.stop()
        if unregister is not None:
            unregister()


def _round(seconds: float) -> int:
    """A figure to the nearest 10 s (5 s below a minute): an estimate, shown as one."""
    step = 5 if seconds < 60 else 10
    return max(step, int(round(seconds / step)) * step)


def _make_listener(notice: CompileNotice):
    """A numba event listener (its base class needs numba, imported only when cold)."""
    from numba.core import event

    class CompileListener(event.Listener):
        def on_start(self, _event):
            notice.started()

        def on_end(self, _event):
            notice.ended()

    return CompileListener()


def warmup_cases() -> list[tuple[str, list[str]]]:
    """(built-in name, --set overrides): every built-in with every integrator, cut short;
    its burns moved into the short run (BURN_SECONDS each, BURN_SPACING apart)."""
    import tomllib

    from propdyn.scenarios.builtins import builtin_file, builtin_names

    cases = []
    for name in builtin_names():
        burns = tomllib.loads(builtin_file(name).read_text(encoding="utf-8")).get("burn", [])
        moved = [f"burn[{i}].{field}={value}" for i in range(len(burns)) for field, value in
                 (("start", BURN_SECONDS + BURN_SPACING * i), ("duration", BURN_SECONDS))]
        duration = max(WARMUP_DURATION, BURN_SPACING * len(burns) + 1.0)
        cases += [(name, [f"simulation.duration={duration}",
                          f'simulation.integrator="{integrator}"', *extra, *moved])
                  for integrator, extra in WARMUP_INTEGRATORS]
    return cases


def builtin_scenario(name: str):
    """Built-in `name`'s validated scenario, read as loading reads it but without the checks
    that build its model (a [control] scenario's torque authority compiles kernels: asking
    which kernels the warm-up needs must not compile them)."""
    from propdyn.scenarios.load import read_scenario

    return read_scenario(name).scenario


def warmup_forms() -> list[tuple[bool, bool, bool, bool, bool]]:
    """The forms of `dynamics` the warm-up compiles: those of every built-in (its kinds of
    effectors; the slaved passes of pointed burns, with or without [control])."""
    from propdyn.engine.compile import dynamics_forms

    forms = []
    for name in dict.fromkeys(name for name, _ in warmup_cases()):
        scenario = builtin_scenario(name)
        forms += dynamics_forms(scenario)
        if scenario.control is not None and scenario.has_pointed_burns:
            tanks, nozzles, pendulums, _, pressure_fed = forms[-1]  # _warm_prescribed_pointing's
            forms.append((tanks, nozzles, pendulums, True, pressure_fed))
    return list(dict.fromkeys(forms))


def warm_kernels(names: list[str] | None = None) -> int:
    """Run every warm-up case (of these built-ins only, if given), compiling what is not
    cached; the number of cases run."""
    from propdyn.engine.simulate import compile_model, simulate
    from propdyn.scenarios.load import load_scenario

    cases = [(name, overrides) for name, overrides in warmup_cases()
             if names is None or name in names]
    for name, overrides in cases:
        loaded = load_scenario(name, overrides)
        simulate(compile_model(loaded.scenario, source=loaded.source))
        if loaded.scenario.control is not None and loaded.scenario.has_pointed_burns:
            _warm_prescribed_pointing(loaded)
    return len(cases)


def warmup_groups(jobs: int) -> list[list[str]]:
    """The built-ins in at most `jobs` groups of about equal compile time, one per process:
    built-ins that compile the same kernels stay together (_shared_kernels); those sets
    filled in largest first, each into the lightest group."""
    shared = _shared_kernels()
    jobs = max(1, min(jobs, len(shared)))
    groups: list[tuple[float, list[str]]] = [(0.0, []) for _ in range(jobs)]
    for weight, names in shared:
        lightest = min(range(jobs), key=lambda job: groups[job][0])
        load, members = groups[lightest]
        groups[lightest] = (load + weight, members + names)
    return [members for _, members in groups]


def critical_share(groups: list[list[str]]) -> float:
    """The share of a one-process warm-up's time that `groups` compiled at once take: that of
    the heaviest group (the weights of warmup_groups)."""
    weights = [sum(weight for weight, names in _shared_kernels() if names[0] in group)
               for group in groups]
    return max(weights) / sum(weights) if sum(weights) > 0 else 1.0


def _shared_kernels() -> list[tuple[float, list[str]]]:
    """(weight, built-ins) of the sets of built-ins that compile the same kernels (the same
    kind of run, the same forms of `dynamics`), heaviest first; the weight is the benchmark's
    compile time of that kind (_jit_cache.DEFAULT_COMPILE_SECONDS)."""
    from propdyn.engine.compile import dynamics_forms

    shared: dict[tuple, list[str]] = {}
    for name in dict.fromkeys(name for name, _ in warmup_cases()):
        scenario = builtin_scenario(name)
        kind = _jit_cache.compile_kind(scenario)
        shared.setdefault((kind, tuple(dynamics_forms(scenario))), []).append(name)
    return sorted(((_jit_cache.DEFAULT_COMPILE_SECONDS[kind], names)
                   for (kind, _), names in shared.items()), key=lambda item: -item[0])


def default_jobs() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


JOB_CODE = "import sys; from propdyn.cli.warmup import warm_job; warm_job(sys.argv[1:])"


def warm_job(names: list[str]) -> None:
    """One process of `propdyn warmup --jobs N`: warm these built-ins, then print one JSON
    line (cases run, kernels compiled, seconds compiling). Ctrl-C is its parent's to handle
    (which then ends its jobs)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with CompileNotice(listen=True, show=False) as notice:
        cases = warm_kernels(names)
    print(json.dumps({"cases": cases, "compiled": notice.compiled,
                      "seconds": notice.seconds}), flush=True)


class JobFailed(Exception):
    """A warm-up job exited with an error (its last words in the message)."""


def warm_in_jobs(groups: list[list[str]]) -> tuple[int, int]:
    """Each group warmed by a process of its own, at once; (cases run, kernels compiled).
    A signal meanwhile (raise_on_signals in the caller) ends the jobs before it goes on."""
    logs = [tempfile.TemporaryFile(mode="w+") for _ in groups]
    jobs = [subprocess.Popen([sys.executable, "-c", JOB_CODE, *names], stdout=log,
                             stderr=subprocess.STDOUT, text=True)
            for names, log in zip(groups, logs)]
    try:
        while any(job.poll() is None for job in jobs):
            time.sleep(0.1)
    finally:
        for job in jobs:
            if job.poll() is None:
                job.kill()  # (numba writes each cache file whole or not at all)
                job.wait()
    cases = compiled = 0
    for job, log, names in zip(jobs, logs, groups):
        log.seek(0)
        lines = log.read().strip().splitlines()
        done = _job_summary(lines) if job.returncode == 0 else None
        if done is None:
            raise JobFailed(f"the warm-up job of {', '.join(names)} failed (exit "
                            f"{job.returncode}): " + "\n".join(lines[-20:]))
        cases, compiled = cases + done["cases"], compiled + done["compiled"]
    return cases, compiled


def _job_summary(lines: list[str]) -> dict | None:
    """warm_job's JSON line, the last one printed (a warning may follow it at the job's exit);
    None if there is none."""
    for line in reversed(lines):
        try:
            done = json.loads(line)
        except ValueError:
            continue
        if isinstance(done, dict) and {"cases", "compiled"} <= done.keys():
            return done
    return None


def _warm_prescribed_pointing(loaded) -> None:
    """The same case without [control]: its pointed burns slave the attitude to the reference
    (prescribed pointing), which reaches the kernels a controlled run never calls."""
    from propdyn.engine.simulate import compile_model, simulate
    from propdyn.scenarios.load import scenario_from_data

    data = loaded.data
    data.pop("control", None)
    scenario = scenario_from_data(data, f"{loaded.source} (without [control])")
    simulate(compile_model(scenario, source=loaded.source))


def dask_setup(worker=None) -> None:
    """`dask worker ... --preload propdyn.cli.warmup`: the worker warms the kernels on its
    machine's cache before it takes runs (nothing to do when that cache is warm). Of the
    workers of one cache the first warms it, on all the CPUs it may use; the others wait for
    it (the cache's warm-up lock), then find it warm."""
    with _jit_cache.warmup_lock():
        if not _jit_cache.cache_status(warmup_forms()).is_cold:
            return
        jobs = default_jobs()
        if jobs > 1:
            warm_in_jobs(warmup_groups(jobs))
        else:
            warm_kernels()


def warmup(
    check: bool = typer.Option(False, "--check",
                               help="Only say whether the cache is warm: exit 0 if so, 1 if not."),
    jobs: int | None = typer.Option(
        None, "--jobs", "-j", min=1, metavar="N",
        help="Compile in N processes at once (default: the CPUs this process may use; at most "
             "one per group of built-ins that share kernels)."),
) -> None:
    """Compile every numerical kernel into the cache now (CI images, cluster nodes)."""
    forms = warmup_forms()
    before = _jit_cache.cache_status(forms)
    where = before.cache_dir if before.cache_dir is not None else "__pycache__ beside the sources"
    typer.echo(f"kernel cache: {where}")
    typer.echo(f"before: {len(before.cached)} of {before.total} kernels cached")
    if check:
        raise typer.Exit(1 if before.is_cold else 0)
    with _jit_cache.warmup_lock(on_wait=_say_waiting) as waited:
        if waited:  # what the other process compiled is there now
            before = _jit_cache.cache_status(forms)
            typer.echo(f"then: {len(before.cached)} of {before.total} kernels cached")
        _warm(forms, before, default_jobs() if jobs is None else jobs)


def _exit_on_signal(signum: int, frame: object) -> None:
    _exit_cached(run_control.signal_reason(signum), run_control.exit_code_of(signum))


def _stopped_compiling(stop) -> None:
    """run_control's watchdog: one long LLVM call holds this process's compile (the handler
    runs only when it returns)."""
    _exit_cached(stop.reason, stop.exit_code)


def _exit_cached(reason: str, code: int) -> None:
    """A warm-up stopped (a signal): exit at once, saying what stays."""
    typer.echo(f"propdyn: {reason}; the kernels compiled so far stay cached", err=True)
    run_control.hard_exit(code)


def _say_waiting() -> None:
    typer.echo("another process is warming this cache: waiting for it", err=True)


def _warm(forms, before: _jit_cache.CacheStatus, jobs: int) -> None:
    groups = warmup_groups(jobs) if before.is_cold else [[]]
    share = critical_share(groups) if len(groups) > 1 else 1.0
    started = time.perf_counter()
    if len(groups) > 1:
        try:
            with CompileNotice(what="warmup", scale=share) as notice, raise_on_signals():
                notice.status = before
                notice.started()  # (the jobs compile: this process waits for them)
                cases, compiled = warm_in_jobs(groups)
                notice.ended()
        except JobFailed as failed:
            typer.echo(f"error: {failed}", err=True)
            raise typer.Exit(1) from None
        except Interrupted as stop:  # the jobs ended already
            _exit_cached(str(stop), stop.exit_code)
    else:
        with CompileNotice(listen=True, what="warmup") as notice, \
                run_control.on_signals(_exit_on_signal), \
                run_control.interruptible_compiles(lambda: True, _stopped_compiling):
            notice.status = before  # (with the forms: the share of kernels the warm-up compiles)
            cases = warm_kernels()
        compiled = notice.compiled
    elapsed = time.perf_counter() - started
    after = _jit_cache.cache_status(forms)
    if notice.seconds > 0 and before.cold:  # the notice's estimate, next time
        _jit_cache.record_compile_seconds(notice.seconds / share, before, "warmup")
    in_jobs = f" in {len(groups)} processes" if len(groups) > 1 else ""
    typer.echo(f"ran {cases} short cases (every built-in x {len(WARMUP_INTEGRATORS)} "
               f"integrators, a few simulated seconds each){in_jobs} in {elapsed:.1f} s; "
               f"compiled {compiled} kernels ({notice.seconds:.1f} s compiling)")
    typer.echo(f"after: {len(after.cached)} of {after.total} kernels cached")
    if after.cold:
        typer.echo("not reached by the warm-up (compiled by the first run that needs them): "
                   + ", ".join(k.label for k in after.cold), err=True)


def register(app: typer.Typer) -> None:
    app.command("warmup")(warmup)
