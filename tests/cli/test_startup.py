"""Start-up: what each command imports, the kernel-cache check, the compile notice, warmup.

Imports are checked in a fresh interpreter (sys.modules), never by timing; the notice on a
real pseudo-terminal (pty) and in a pipe.
"""

from __future__ import annotations

import json
import os
import re
import pty
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from console import console_script
from propdyn import _jit_cache
from propdyn.cli.app import COMMANDS, load_command

HEAVY = ("numba", "llvmlite", "scipy", "h5py", "matplotlib", "dask")
REPO = Path(__file__).parents[2]


def isolated_env(tmp_path: Path, **extra: str) -> dict[str, str]:
    """An environment whose caches (kernels, schema) live in tmp_path only."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR",)}
    env.update(PROPDYN_CACHE_DIR=str(tmp_path / "cache"), **extra)
    return env


def modules_after(args: list[str], env: dict[str, str], cwd: Path) -> tuple[set[str], str]:
    """Run `propdyn ARGS` in a fresh interpreter; the top-level modules it imported."""
    code = ("import sys, json\n"
            "from propdyn.cli.app import main\n"
            f"sys.argv = ['propdyn', *{args!r}]\n"
            "try:\n    main()\nexcept SystemExit as exc:\n    code = exc.code\n"
            "else:\n    code = 0\n"
            "sys.stderr.write('\\nMODULES ' + json.dumps([code, sorted({m.split('.')[0] "
            "for m in sys.modules})]) + '\\n')\n")
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=300)
    tail = done.stderr.rsplit("MODULES ", 1)
    assert len(tail) == 2, done.stderr
    exit_code, modules = json.loads(tail[1])
    assert exit_code in (0, None), done.stderr
    return set(modules), done.stdout


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["list"], ["show", "gps-slosh"],
                                  ["warmup", "--help"]])
def test_fast_commands_import_nothing_heavy(args, tmp_path):
    modules, out = modules_after(args, isolated_env(tmp_path), tmp_path)
    assert out.strip()
    assert not modules & {"pydantic", *HEAVY}, sorted(modules & {"pydantic", *HEAVY})


def test_schema_is_built_once_then_read_without_pydantic(tmp_path):
    env = isolated_env(tmp_path)
    first_modules, first = modules_after(["schema"], env, tmp_path)
    assert "pydantic" in first_modules  # an empty cache: built from the models
    modules, second = modules_after(["schema"], env, tmp_path)
    assert not modules & {"pydantic", *HEAVY}
    from propdyn.scenarios.schema import scenario_json_schema

    assert json.loads(second) == json.loads(first) == scenario_json_schema()
    assert second == first


def test_validate_imports_no_numerics(tmp_path):
    modules, out = modules_after(["validate", "gps-slosh"], isolated_env(tmp_path), tmp_path)
    assert out.strip() == "builtin:gps-slosh: ok"
    assert not modules & set(HEAVY), sorted(modules & set(HEAVY))


@pytest.mark.parametrize("name", sorted({name for name, _, _ in COMMANDS}))
def test_listed_help_is_the_commands_own(name):
    """`propdyn --help` shows the table in app.py; it must say what each command says."""
    listed = {n: text for n, _, text in COMMANDS}[name]
    own = load_command(name).help.split("\n\n")[0]
    assert " ".join(own.split()) == listed


def test_help_lists_every_command_and_unknown_commands_still_fail(tmp_path):
    listing = subprocess.run([console_script(), "--help"], capture_output=True, text=True,
                             cwd=tmp_path, env=isolated_env(tmp_path), timeout=120)
    assert listing.returncode == 0
    for name, _, _ in COMMANDS:
        assert f" {name} " in listing.stdout
    typo = subprocess.run([console_script(), "lst"], capture_output=True, text=True,
                          cwd=tmp_path, env=isolated_env(tmp_path), timeout=120)
    assert typo.returncode == 2 and "No such command" in typo.stderr and "list" in typo.stderr


# ------------------------------------------------------------------ the kernel-cache check


def test_kernels_found_in_the_sources_are_numbas_cached_dispatchers():
    """Every cached dispatcher of the engine is found, and its index file is where numba
    itself (numba.core.caching) puts it, for the cache folder configured."""
    import importlib
    import inspect

    from numba.core.registry import CPUDispatcher

    cache_dir = _jit_cache.numba_cache_dir()
    found = {(k.source, k.name): k for k in _jit_cache.engine_kernels()}
    dispatchers = {}
    for path in sorted(_jit_cache.ENGINE_DIR.rglob("*.py")):
        module = importlib.import_module(
            "propdyn." + path.relative_to(_jit_cache.PACKAGE_DIR).with_suffix("")
            .as_posix().replace("/", "."))
        for name, obj in vars(module).items():
            if (isinstance(obj, CPUDispatcher) and obj._cache.__class__.__name__ == "FunctionCache"
                    and obj.targetoptions.get("inline", "never") == "never"
                    and Path(inspect.getfile(obj.py_func)) == path):
                dispatchers[(path, name)] = obj
    assert len(found) > 10
    assert set(found) == set(dispatchers)
    for key, kernel in found.items():
        assert kernel.index_path(cache_dir) == Path(dispatchers[key]._cache._cache_path) / \
            dispatchers[key]._cache._cache_file._index_name


TRIVIAL_KERNEL = "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"


def test_a_compiled_kernel_is_fresh_until_its_source_changes(tmp_path):
    engine = tmp_path / "src" / "engine"
    engine.mkdir(parents=True)
    source = engine / "trivial.py"
    source.write_text(TRIVIAL_KERNEL)
    cache = tmp_path / "numba"
    [kernel] = _jit_cache.engine_kernels(engine)
    version = _jit_cache._numba_version()
    assert not _jit_cache._is_fresh(kernel, cache, version, {})
    subprocess.run([sys.executable, "-c", "import trivial; trivial.twice(2)"], check=True,
                   cwd=engine, env={**os.environ, "NUMBA_CACHE_DIR": str(cache)}, timeout=300)
    assert _jit_cache._is_fresh(kernel, cache, version, {})
    assert not _jit_cache._is_fresh(kernel, cache, "0.0.0", {})  # another numba
    source.write_text(TRIVIAL_KERNEL.replace("2 * x", "x + x"))  # same lines, new source
    assert not _jit_cache._is_fresh(kernel, cache, version, {})


def test_cache_location_settable(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("PROPDYN_CACHE_DIR", str(tmp_path / "mine"))
    assert _jit_cache.numba_cache_dir().parent == tmp_path / "mine" / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba-own"))
    assert _jit_cache.numba_cache_dir() == tmp_path / "numba-own"  # the user's wins
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")
    assert _jit_cache.numba_cache_dir() is None  # numba's own __pycache__ beside the sources


def test_estimate_scales_the_time_recorded_here(tmp_path, monkeypatch):
    monkeypatch.setenv("PROPDYN_CACHE_DIR", str(tmp_path))
    kernels = _jit_cache.engine_kernels()
    status = _jit_cache.CacheStatus(None, kernels[:10], kernels[10:])
    share = (len(kernels) - 10) / len(kernels)
    for what in ("run", "warmup"):
        assert _jit_cache.estimated_compile_seconds(status, what) == pytest.approx(
            _jit_cache.DEFAULT_COMPILE_SECONDS[what] * share)
    # a run timed here from that state: 30 s, i.e. 30 / share from an empty cache
    _jit_cache.record_compile_seconds(30.0, status, "run")
    cold = _jit_cache.CacheStatus(None, [], kernels)
    assert _jit_cache.estimated_compile_seconds(cold) == pytest.approx(30.0 / share)
    assert _jit_cache.estimated_compile_seconds(cold, "warmup") == pytest.approx(
        _jit_cache.DEFAULT_COMPILE_SECONDS["warmup"])  # the other figure kept
    _jit_cache.record_compile_seconds(100.0, cold, "warmup")
    assert _jit_cache.estimated_compile_seconds(cold, "warmup") == pytest.approx(100.0)
    assert _jit_cache.estimated_compile_seconds(cold) == pytest.approx(30.0 / share)
    # every kernel cached, yet compiling: a new combination of effector kinds (its forms)
    warm = _jit_cache.CacheStatus(None, kernels, [])
    assert _jit_cache.estimated_compile_seconds(warm) == pytest.approx(
        30.0 / share * _jit_cache.NEW_FORMS_SHARE)


def test_each_kind_of_run_has_its_estimate_scaled_by_this_machines_speed(tmp_path,
                                                                         monkeypatch):
    """A closed loop compiles about three times what an open-loop run does: the notice's
    figure is per kind of run (engine.compile.compile_kind); a kind not yet timed here takes
    another kind's time here, scaled by the benchmark's figures of both."""
    monkeypatch.setenv("PROPDYN_CACHE_DIR", str(tmp_path))
    cold = _jit_cache.CacheStatus(None, [], _jit_cache.engine_kernels())
    defaults = _jit_cache.DEFAULT_COMPILE_SECONDS
    assert defaults["run"] < defaults["run:pointed"] < defaults["run:closed_loop"]
    for what in _jit_cache.RUN_KINDS:
        assert _jit_cache.estimated_compile_seconds(cold, what) == pytest.approx(defaults[what])
    _jit_cache.record_compile_seconds(20.0, cold, "run")  # a machine faster than the bench's
    assert _jit_cache.estimated_compile_seconds(cold, "run") == pytest.approx(20.0)
    assert _jit_cache.estimated_compile_seconds(cold, "run:closed_loop") == pytest.approx(
        20.0 * defaults["run:closed_loop"] / defaults["run"])
    _jit_cache.record_compile_seconds(100.0, cold, "run:closed_loop")
    assert _jit_cache.estimated_compile_seconds(cold, "run:closed_loop") == pytest.approx(100.0)
    assert _jit_cache.estimated_compile_seconds(cold, "run") == pytest.approx(20.0)
    assert _jit_cache.estimated_compile_seconds(cold, "warmup") == pytest.approx(
        defaults["warmup"])  # not a run: its own figure only
    # a file edited by hand or truncated: infinite or NaN figures are no figures (the notice
    # would fail rounding an infinite estimate)
    _jit_cache._times_path().write_text(
        '{"run": {"seconds": Infinity}, "run:closed_loop": {"seconds": NaN}}', encoding="utf-8")
    for what in _jit_cache.RUN_KINDS:
        assert _jit_cache.estimated_compile_seconds(cold, what) == pytest.approx(defaults[what])


def test_the_notice_knows_the_kind_of_run_the_command_loaded():
    """Loading a scenario notes its kind (before anything of it compiles: a [control]
    scenario's torque-authority check compiles already); the notice's estimate is that
    kind's, and `propdyn warmup`'s its own."""
    from propdyn.cli.warmup import CompileNotice
    from propdyn.scenarios.load import load_scenario

    kinds = {}
    for name in ("rocket-centrifugal", "gps-slosh", "blowdown-stationkeeping", "detumble",
                 "leo-to-geo"):
        scenario = load_scenario(name).scenario
        kinds[name] = _jit_cache.expected_run()
        assert _jit_cache.compile_kind(scenario) == kinds[name]
        assert CompileNotice().kind == kinds[name]
    assert kinds == {"rocket-centrifugal": "run", "gps-slosh": "run",
                     "blowdown-stationkeeping": "run:pointed", "detumble": "run:closed_loop",
                     "leo-to-geo": "run:closed_loop"}
    assert CompileNotice(what="warmup").kind == "warmup"


# ----------------------------------------------------------------------------- the notice


def run_on_pty(argv: list[str], env: dict[str, str], cwd: Path, timeout: float = 900,
               signal_after: tuple[str, float, int] | None = None) -> tuple[int, str]:
    """Run argv with a pseudo-terminal as stdin/stdout/stderr; its exit code and output.
    `signal_after` (text, seconds, signum): send signum that long after the text is shown."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: exec at once
        os.chdir(cwd)
        os.execve(argv[0], argv, env)
    chunks, deadline, signal_at = [], time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        if signal_after is not None and signal_at is None and \
                signal_after[0].encode() in b"".join(chunks):
            signal_at = time.monotonic() + signal_after[1]
        if signal_at is not None and time.monotonic() >= signal_at:
            os.kill(pid, signal_after[2])
            signal_after = signal_at = None
        ready, _, _ = select.select([fd], [], [], 0.1)
        if not ready:
            continue
        try:
            data = os.read(fd, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    else:
        os.kill(pid, 9)
    _, status = os.waitpid(pid, 0)
    os.close(fd)
    return os.waitstatus_to_exitcode(status), b"".join(chunks).decode(errors="replace")


NOTICE_SCRIPT = """
from numba import njit
from propdyn.cli.warmup import CompileNotice

with CompileNotice() as notice:
    @njit
    def f(x):
        return x + 1
    f(1)
print("compiled", notice.compiled)
"""


def test_notice_on_a_terminal_only(tmp_path):
    """A cold cache (empty folder) and a compilation: the notice once on a terminal; in a
    pipe (logs, CI) nothing, although the compilation is seen."""
    env = isolated_env(tmp_path, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    code, out = run_on_pty([sys.executable, "-c", NOTICE_SCRIPT], env, tmp_path)
    assert code == 0, out
    assert out.count("compiling numerical kernels, once, about ") == 1, out
    assert "compiled 1" in out
    piped = subprocess.run([sys.executable, "-c", NOTICE_SCRIPT], env=env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert piped.returncode == 0, piped.stderr
    assert "compiling" not in piped.stdout + piped.stderr
    assert "compiled 1" in piped.stdout


def test_a_stop_while_compiling_puts_the_spinner_away(tmp_path):
    """SIGTERM during a cold run's compile, on a terminal: the spinner's line is cleared
    before the summary (which was written after the spinner's text, on its line) and the
    cursor, hidden while it turned, is shown again (it stayed hidden in the user's shell)."""
    from robust_cases import coast, write_scenario

    scenario = write_scenario(tmp_path, coast(duration=1.0, output_interval=0.5))
    env = isolated_env(tmp_path, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    code, out = run_on_pty([console_script(), "run", str(scenario), "-o", "out.h5"], env,
                           tmp_path, signal_after=("compiling numerical kernels", 2.0,
                                                   signal.SIGTERM))
    assert code == 143, out
    assert out.rfind("\x1b[?25h") > out.rfind("\x1b[?25l") >= 0, repr(out[-300:])
    summary = out.index("status          failed: terminated by SIGTERM")
    assert "compiling" not in out[out.rfind("\n", 0, summary):summary], repr(out[-600:])


def test_validate_says_when_a_control_check_compiles(tmp_path):
    """A [control] scenario's torque-authority check builds its model: on an empty cache it
    compiled for about 20 s with nothing on the terminal; now the notice, once, then "ok"; the
    same command again (cache warm): no notice. (Without [control]: no numba at all, above.)"""
    env = isolated_env(tmp_path)
    code, out = run_on_pty([console_script(), "validate", "detumble"], env, tmp_path)
    assert code == 0, out
    assert out.count("compiling numerical kernels, once, about ") == 1, out
    assert out.rstrip().endswith("builtin:detumble: ok"), repr(out[-200:])
    code, again = run_on_pty([console_script(), "validate", "detumble"], env, tmp_path)
    assert code == 0 and "compiling" not in again and "builtin:detumble: ok" in again


def test_no_notice_and_no_numba_import_when_warm(tmp_path, monkeypatch):
    from propdyn.cli import warmup

    kernels = _jit_cache.engine_kernels()
    monkeypatch.setattr(_jit_cache, "cache_status",
                        lambda forms=(): _jit_cache.CacheStatus(None, kernels, []))
    with warmup.CompileNotice() as notice:
        pass
    assert notice._listener is None and notice.compiled == 0


# ------------------------------------------------------------------------------- warmup


def test_every_warmup_case_is_a_valid_scenario():
    """The warm-up's short cases cover every built-in with every integrator and load."""
    from propdyn.cli import warmup
    from propdyn.scenarios.builtins import builtin_names
    from propdyn.scenarios.load import load_scenario

    cases = warmup.warmup_cases()
    integrators = {integrator for integrator, _ in warmup.WARMUP_INTEGRATORS}
    assert {(n, load_scenario(n, o).scenario.simulation.integrator) for n, o in cases} == \
        {(n, i) for n in builtin_names() for i in integrators}


def test_dask_preload_warms_only_a_cold_cache(monkeypatch, tmp_path):
    """Warm: nothing. Cold: one process on a 1-CPU machine, else the jobs of `warmup`."""
    from propdyn.cli import warmup

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # (its warm-up lock)
    kernels = _jit_cache.engine_kernels()
    calls = []
    monkeypatch.setattr(warmup, "warm_kernels", lambda: calls.append("in-process"))
    monkeypatch.setattr(warmup, "warm_in_jobs", lambda groups: calls.append(len(groups)))
    monkeypatch.setattr(_jit_cache, "cache_status",
                        lambda forms=(): _jit_cache.CacheStatus(None, kernels, []))
    warmup.dask_setup(worker=None)
    assert calls == []
    monkeypatch.setattr(_jit_cache, "cache_status",
                        lambda forms=(): _jit_cache.CacheStatus(None, [], kernels))
    monkeypatch.setattr(warmup, "default_jobs", lambda: 1)
    warmup.dask_setup(worker=None)
    monkeypatch.setattr(warmup, "default_jobs", lambda: 2)
    warmup.dask_setup(worker=None)
    assert calls == ["in-process", 2]


def test_warmup_groups_split_the_builtins_once_keeping_shared_kernels_together():
    """Every built-in in exactly one group; those compiling the same kernels (the closed
    loops, the two rockets) in the same one; more jobs never a heavier critical path."""
    from propdyn.cli import warmup
    from propdyn.scenarios.builtins import builtin_names

    shares = []
    for jobs in (1, 2, 3, 8):
        groups = warmup.warmup_groups(jobs)
        flat = [name for group in groups for name in group]
        assert sorted(flat) == sorted(builtin_names()) and len(groups) <= jobs
        assert all(groups), groups
        for pair in (("detumble", "leo-to-geo"), ("rocket-centrifugal", "rocket-uniform")):
            assert any(set(pair) <= set(group) for group in groups), (pair, groups)
        shares.append(warmup.critical_share(groups))
    assert shares[0] == 1.0 and 0.5 <= shares[1] < 0.7  # (the closed loops: 90 of 195 s)
    assert shares == sorted(shares, reverse=True)


def test_warm_in_jobs_adds_up_its_jobs_and_says_which_failed(monkeypatch):
    from propdyn.cli import warmup

    monkeypatch.setattr(warmup, "JOB_CODE", "import sys, json; print('numba says hello'); "
                        "print(json.dumps({'cases': len(sys.argv) - 1, 'compiled': 7, "
                        "'seconds': 1.5}))")
    assert warmup.warm_in_jobs([["a", "b"], ["c"]]) == (3, 14)
    monkeypatch.setattr(warmup, "JOB_CODE", "import json; print(json.dumps({'cases': 2, "
                        "'compiled': 5})); print('Exception ignored in: <llvmlite ...>')")
    assert warmup.warm_in_jobs([["a"]]) == (2, 5)  # words after its summary: still read
    monkeypatch.setattr(warmup, "JOB_CODE", "import sys; sys.argv[1] == 'c' and "
                        "sys.exit('no such kernel'); print('{\"cases\": 1, \"compiled\": 1}')")
    with pytest.raises(warmup.JobFailed, match=r"job of c failed \(exit 1\): no such kernel"):
        warmup.warm_in_jobs([["a"], ["c"]])


def test_a_signal_while_the_jobs_warm_ends_them(monkeypatch):
    """Ctrl-C or SIGTERM to `warmup`: its jobs end with it (none left compiling)."""
    from propdyn import run_control
    from propdyn.cli import warmup

    started = []
    popen = subprocess.Popen

    def recording(*args, **kwargs):
        started.append(popen(*args, **kwargs))
        return started[-1]

    monkeypatch.setattr(warmup.subprocess, "Popen", recording)
    monkeypatch.setattr(warmup, "JOB_CODE", "import time; time.sleep(120)")
    threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGTERM)).start()
    with pytest.raises(run_control.Interrupted):
        with run_control.raise_on_signals():
            warmup.warm_in_jobs([["a"], ["b"]])
    assert len(started) == 2 and all(job.poll() is not None for job in started)


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_signal_stops_a_cold_warmup_at_once_and_says_what_stays(tmp_path, jobs):
    """SIGTERM a few seconds into a cold warm-up, in one process or in jobs: exit 143 within
    a second, saying that what was compiled stays cached (not "nothing was written")."""
    env = isolated_env(tmp_path)
    warming = subprocess.Popen([console_script(), "warmup", "--jobs", jobs], env=env,
                               cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    time.sleep(4.0)  # loading the built-ins, then compiling
    assert warming.poll() is None
    sent = time.monotonic()
    warming.send_signal(signal.SIGTERM)
    out, err = warming.communicate(timeout=60)
    assert warming.returncode == 143, err
    assert time.monotonic() - sent < 5.0  # (wall on a loaded machine; 0.05 s idle)
    assert "terminated by SIGTERM; the kernels compiled so far stay cached" in err, err
    assert "Traceback" not in err


def test_a_second_warmup_of_one_cache_waits_for_the_first(tmp_path, monkeypatch):
    """The cache's warm-up lock: a second process waits (and says so) until the first is done;
    it is the operating system's, so a killed holder frees it."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    code = ("from propdyn import _jit_cache\n"
            "with _jit_cache.warmup_lock(on_wait=lambda: print('waiting', flush=True)) as w:\n"
            "    print('held', w, flush=True)\n")
    with _jit_cache.warmup_lock() as waited:
        assert not waited
        second = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                  text=True, env=dict(os.environ))
        assert second.stdout.readline() == "waiting\n"
        time.sleep(0.3)
        assert second.poll() is None  # still waiting
    out, _ = second.communicate(timeout=60)
    assert out == "held True\n"
    hold = code + "    import time; time.sleep(60)\n"
    holder = subprocess.Popen([sys.executable, "-c", hold], stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ))
    assert holder.stdout.readline() == "held False\n"
    holder.kill()
    holder.wait()
    with _jit_cache.warmup_lock() as waited:
        assert not waited


def test_warmup_check_compiles_nothing(tmp_path):
    """Asking whether the cache is warm reads files only (it compiled a [control] built-in's
    mapping for 17 s and then counted those kernels as cached)."""
    env = isolated_env(tmp_path)
    started = time.perf_counter()
    check = subprocess.run([console_script(), "warmup", "--check"], env=env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert check.returncode == 1, check.stderr
    assert "before: 0 of " in check.stdout, check.stdout
    assert time.perf_counter() - started < 10.0
    assert not list((tmp_path / "cache").rglob("*.nbi"))


# ------------------------------------------------------------------------- warmup, slowly


@pytest.mark.slow
def test_two_concurrent_warmups_of_one_empty_cache_then_nothing_compiles(tmp_path):
    """Two `propdyn warmup` of the same empty cache at once (one on a terminal, one in a
    pipe): one compiles every kernel (in its jobs), the other waits for it, saying so, then
    compiles none; both succeed; the cache then holds every kernel and a third compiles none."""
    env = isolated_env(tmp_path)
    assert _cold_count(env) == _jit_cache.cache_status().total
    piped = subprocess.Popen([console_script(), "warmup"], env=env, cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    code, on_terminal = run_on_pty([console_script(), "warmup"], env, tmp_path)
    out, err = piped.communicate(timeout=900)
    assert code == 0, on_terminal
    assert piped.returncode == 0, err
    said = {"terminal": on_terminal, "pipe": out + err}
    waited = [where for where, text in said.items()
              if "another process is warming this cache: waiting for it" in text]
    assert len(waited) == 1, said
    compiled = "pipe" if waited == ["terminal"] else "terminal"
    assert "compiled 0 kernels" in said[waited[0]]
    assert re.search(r" in [\d.]+ s; compiled [1-9]\d* kernels", said[compiled])  # (in jobs or not)
    assert on_terminal.count("compiling numerical kernels, once, about ") == \
        (1 if compiled == "terminal" else 0)
    assert "compiling numerical kernels" not in err + out  # not in a pipe
    from propdyn.cli.warmup import warmup_forms

    total = _jit_cache.cache_status(warmup_forms()).total  # with the built-ins' dynamics forms
    assert total > _jit_cache.cache_status().total
    for text in (out, on_terminal):
        assert "after: {0} of {0} kernels cached".format(total) in text
    again = subprocess.run([console_script(), "warmup"], env=env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr
    assert "compiled 0 kernels" in again.stdout, again.stdout
    assert _cold_count(env) == 0
    check = subprocess.run([console_script(), "warmup", "--check"], env=env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert check.returncode == 0


def _cold_count(env: dict[str, str]) -> int:
    code = "from propdyn import _jit_cache; print(len(_jit_cache.cache_status().cold))"
    return int(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                              text=True, check=True, timeout=120).stdout)
