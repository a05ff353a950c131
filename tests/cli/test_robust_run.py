"""`propdyn run` around the run (issue 14), through the real console script: output places,
failed re-runs, disk limits, interruption by signals. The robust tier: `-m robust`."""

from __future__ import annotations

import hashlib
import os
import signal
import stat
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from console import propdyn
from robust_cases import (
    EXIT_OF, coast, engine_checks_run_control, signal_and_wait, start, stored,
    wait_for_file, wait_for_partial, wait_for_samples, write_scenario,
)

pytestmark = pytest.mark.robust
STOP_WITHIN = 1.0  # [s] CPU spent from the signal to the exit (robust_cases.Stop: wall time on
# a shared machine measures its load)


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def partials(folder: Path) -> list[Path]:
    return list(folder.glob(".*.partial-*.h5"))


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    return write_scenario(tmp_path, coast(duration=2.0, output_interval=0.1))


# -- output places -------------------------------------------------------------------------------
@pytest.mark.parametrize("device", ["/dev/null", "/dev/zero"])
def test_a_device_is_refused_and_left_alone(tmp_path, scenario, device):
    before = os.stat(device)
    done = propdyn("run", scenario, "-q", "-o", device, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "character device" in done.stderr and "Traceback" not in done.stderr
    after = os.stat(device)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev


def test_a_fifo_is_refused_and_a_link_is_written_through(tmp_path, scenario):
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    done = propdyn("run", scenario, "-q", "-o", fifo, cwd=tmp_path)
    assert done.returncode == 2 and "FIFO" in done.stderr
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    (tmp_path / "real").mkdir()
    link = tmp_path / "link.h5"
    link.symlink_to(tmp_path / "real" / "target.h5")
    done = propdyn("run", scenario, "-q", "-o", link, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert link.is_symlink() and stored(tmp_path / "real" / "target.h5")[0] == "complete"


def test_a_folder_output_receives_name_h5(tmp_path, scenario):
    done = propdyn("run", scenario, "-q", "-o", "newdir/", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "newdir").is_dir()
    assert stored(tmp_path / "newdir" / "coast.h5")[0] == "complete"
    done = propdyn("run", scenario, "-q", "-o", "newdir", cwd=tmp_path)  # existing, no slash
    assert done.returncode == 0 and sorted(p.name for p in (tmp_path / "newdir").iterdir()) \
        == ["coast.h5"]


def test_every_output_place_is_checked_before_running(tmp_path, scenario):
    (tmp_path / "afile").write_text("not a folder")
    done = propdyn("run", scenario, "-q", "-o", "out.h5", "--report", "afile", cwd=tmp_path)
    assert done.returncode == 2 and "afile" in done.stderr and "is a file" in done.stderr
    assert not (tmp_path / "out.h5").exists() and not partials(tmp_path)
    done = propdyn("run", scenario, "-q", "-o", "nowhere/deeper/out.h5", cwd=tmp_path)
    assert done.returncode == 2 and "does not exist" in done.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused_before_running(tmp_path, scenario):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        for args in (["-o", locked / "out.h5"], ["-o", "out.h5", "--report", locked / "r"]):
            done = propdyn("run", scenario, "-q", *args, cwd=tmp_path)
            assert done.returncode == 2 and "not writable" in done.stderr, done.stderr
        assert not (tmp_path / "out.h5").exists()
    finally:
        locked.chmod(0o755)


def test_long_names(tmp_path):
    scenario = write_scenario(tmp_path, coast(duration=1.0, output_interval=0.5))
    long_ok = "a" * 250 + ".h5"  # 253 bytes: fits, though its hidden temporary name would not
    done = propdyn("run", scenario, "-q", "-o", long_ok, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert stored(tmp_path / long_ok)[0] == "complete" and not partials(tmp_path)
    done = propdyn("run", scenario, "-q", "-o", "b" * 260 + ".h5", cwd=tmp_path)
    assert done.returncode == 2 and "263 bytes" in done.stderr and "Traceback" not in done.stderr
    named = write_scenario(tmp_path, coast(duration=1.0, output_interval=0.5, name="n" * 300),
                           "named.toml")
    done = propdyn("run", named, "-q", cwd=tmp_path)
    assert done.returncode == 2 and "scenario name" in done.stderr, done.stderr


def test_stale_partial_files_are_cleaned(tmp_path, scenario):
    dead = subprocess.Popen(["true"])
    dead.wait()  # a pid no process has now
    stale = tmp_path / f".coast.partial-{dead.pid}.h5"
    stale.write_bytes(b"half a file")
    done = propdyn("run", scenario, "-q", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert not stale.exists() and stored(tmp_path / "coast.h5")[0] == "complete"


@pytest.mark.parametrize("limit_kib", [200, 1000])
def test_file_size_limit_leaves_a_failed_result(tmp_path, limit_kib):
    scenario = write_scenario(tmp_path, coast(duration=200.0, output_interval=0.01))
    done = subprocess.run(["bash", "-c", f'ulimit -f {limit_kib}; exec "$0" "$@"',
                           *_console(), "run", scenario, "-q", "-o", "out.h5"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert done.returncode == 1, (done.returncode, done.stderr[-2000:])
    assert "Traceback" not in done.stderr and "ulimit -f" in done.stderr
    status, message, samples = stored(tmp_path / "out.h5")
    assert status == "failed" and "file size limit" in message
    assert (tmp_path / "out.h5").stat().st_size <= limit_kib * 1024
    assert 0 < samples < 20001 if limit_kib >= 1000 else samples < 20001
    assert not partials(tmp_path)


def _console() -> list[str]:
    from console import console_script
    return [console_script()]


# -- interruption -------------------------------------------------------------------------------
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("delay", [0.0, 0.7, 2.0])
def test_a_signal_stops_the_run_within_a_second(tmp_path, signum, delay):
    """While samples flow (a block of samples reaches the result file every few tenths of a
    second here, so this passes with or without the engine's own checks). Not during the
    first compiled call, which loads the kernels (about 2 s here, uninterruptible)."""
    scenario = write_scenario(tmp_path, coast(duration=1e5, output_interval=0.01))
    process = start("run", scenario, "-q", "-o", "out.h5", cwd=tmp_path)
    wait_for_samples(tmp_path, process)
    time.sleep(delay)
    took, _, err = signal_and_wait(process, signum)
    assert process.returncode == EXIT_OF[signum], err
    assert took.within(STOP_WITHIN), took
    status, message, samples = stored(tmp_path / "out.h5")
    assert status == "failed" and ("SIGINT" if signum == signal.SIGINT else "SIGTERM") in message
    assert samples > 0 and "Traceback" not in err and not partials(tmp_path)


@pytest.mark.skipif(not engine_checks_run_control(),
                    reason="needs the engine's run_control.check() between compiled calls "
                           "(ENGINE, issue 14): a long coast with sparse samples is one "
                           "compiled call today")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_a_long_coast_with_sparse_samples(tmp_path, signum):
    scenario = write_scenario(tmp_path, coast(duration=1e9, output_interval=1e6))
    process = start("run", scenario, "-q", "-o", "out.h5", cwd=tmp_path)
    wait_for_partial(tmp_path, process)
    time.sleep(1.0)
    took, _, err = signal_and_wait(process, signum)
    assert process.returncode == EXIT_OF[signum], err
    assert took.within(STOP_WITHIN), took
    assert stored(tmp_path / "out.h5")[0] == "failed"


def test_a_failed_rerun_keeps_the_complete_result(tmp_path):
    scenario = write_scenario(tmp_path, coast(duration=2.0, output_interval=0.1))
    assert propdyn("run", scenario, "-q", "-o", "out.h5", cwd=tmp_path).returncode == 0
    before = sha(tmp_path / "out.h5")
    process = start("run", scenario, "-q", "-o", "out.h5", "--set",
                    "simulation.duration=1e5", "--set", "simulation.output_interval=0.01",
                    cwd=tmp_path)
    wait_for_partial(tmp_path, process)
    _, _, err = signal_and_wait(process, signal.SIGTERM)
    assert process.returncode == 143
    assert sha(tmp_path / "out.h5") == before  # untouched
    assert stored(tmp_path / "out.failed.h5")[0] == "failed"
    assert "out.failed.h5" in err and "untouched" in err


def test_max_wall_ends_a_run_as_failed_naming_the_budget(tmp_path):
    scenario = write_scenario(tmp_path, coast(duration=1e5, output_interval=0.01))
    done = propdyn("run", scenario, "-q", "--max-wall", "1", "-o", "out.h5", cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    status, message, samples = stored(tmp_path / "out.h5")
    assert status == "failed" and "--max-wall" in message and samples > 0


def test_progress_moves_with_each_block_of_samples(monkeypatch, tmp_path):
    """A 1e7 s coast is one segment: the bar follows the samples the result file receives,
    not only the segment ends (the engine calls progress at those)."""
    from io import StringIO

    import numpy as np
    from rich.console import Console

    from propdyn.cli import run as run_module
    from propdyn.engine.output import SeriesSpec
    from propdyn.results.hdf5 import HDF5Sink

    monkeypatch.setattr(run_module, "PROGRESS_DELAY", 0.0)
    terminal = Console(file=StringIO(), force_terminal=True, width=100)
    sink = HDF5Sink(tmp_path / "p.h5", 'name = "x"\n', "0" * 64)
    with run_module.RunProgress(console=terminal, t_end=1e7) as progress:
        sink.progress = progress.at
        sink.begin({"hub/mass": SeriesSpec((), "kg")})
        seen = []
        for start in (0.0, 2048.0, 4096.0):
            times = start + np.arange(2048.0)
            sink.append(times, {"hub/mass": np.ones(2048)})
            seen.append(progress._bar.tasks[0].completed)
    assert seen == [2047.0, 4095.0, 6143.0]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("delay", [0.3, 0.8, 1.5])
def test_a_signal_before_the_first_sample_exits_cleanly(tmp_path, signum, delay):
    """While Python starts, parses, validates and imports the engine: whatever the moment,
    exit 130 / 143 at once, no traceback, no partial file; a result, if any, says failed."""
    scenario = write_scenario(tmp_path, coast(duration=1e5, output_interval=0.01))
    process = start("run", scenario, "-q", "-o", "out.h5", cwd=tmp_path)
    time.sleep(delay)
    took, _, err = signal_and_wait(process, signum)
    assert process.returncode == EXIT_OF[signum], err
    assert "Traceback" not in err and not partials(tmp_path)
    assert took.within(STOP_WITHIN) or (tmp_path / "out.h5").exists()  # kernel loading: see above
    if (tmp_path / "out.h5").exists():
        status, message, _ = stored(tmp_path / "out.h5")
        assert status == "failed" and ("SIGINT" if signum == signal.SIGINT else "SIGTERM") \
            in message


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_kernels_compile_stops_at_once(tmp_path, signum):
    """An empty kernel cache: the first simulate compiles for minutes; a signal then stops
    the run at once (it used to wait for the whole compilation): a failed result without
    samples."""
    cache = tmp_path / "cache"
    env = {"NUMBA_CACHE_DIR": str(cache), "PROPDYN_CACHE_DIR": str(cache)}
    scenario = write_scenario(tmp_path, coast(duration=1.0, output_interval=0.5))
    process = start("run", scenario, "-q", "-o", "out.h5", cwd=tmp_path, env=env)
    wait_for_partial(tmp_path, process)
    time.sleep(3.0)  # numba is compiling the engine's kernels now (a cold compile takes minutes)
    assert process.poll() is None
    took, _, err = signal_and_wait(process, signum)
    assert process.returncode == EXIT_OF[signum], err
    assert took.within(STOP_WITHIN), took
    status, message, samples = stored(tmp_path / "out.h5")
    assert status == "failed" and "before the first sample" in message and samples == 0
    assert "Traceback" not in err and not partials(tmp_path)


# A report is drawn in a second or two by two processes (reports/parallel_pages.py): between
# the first PNG and the signal it could end whole (exit 0). The propdyn processes of the test
# below get this sitecustomize: a process that has handed a PNG to its encoder waits until that
# PNG is written, then sleeps, so the report cannot be complete when the signal comes. It only
# delays: it catches nothing and installs no signal handler, so the signal meets propdyn's own
# handling (raise_on_signals: Interrupted out of the sleep, where drawing would be; the forked
# worker: SIG_DFL and its parent's SIGKILL) exactly as it meets a page being drawn.
HOLD_AFTER_THE_FIRST_PNG = '''\
"""Written by tests/cli/test_robust_run.py (HOLD_AFTER_THE_FIRST_PNG): after its first PNG a
process draws nothing more; marks its steps beside this file; runs the sitecustomize it
shadows, if any."""
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
PATCHED = "propdyn.reports.pages"  # parallel_pages imports encode_png from it by name


def _mark(step):
    open(os.path.join(HERE, f"{step}-{os.getpid()}"), "w").close()


def _then_hold(encode_png):
    def encode_png_then_hold(*args, **kwargs):
        from concurrent.futures import wait

        written = encode_png(*args, **kwargs)
        wait([written])  # the PNG whole on disk
        _mark("held")
        starter = os.getppid()
        while os.getppid() == starter:  # until a signal ends it
            time.sleep(0.05)
        os._exit(1)  # orphaned (its starter killed): no process left behind
    return encode_png_then_hold


class _Patching:
    """The module's own loader, then encode_png wrapped."""

    def __init__(self, loader):
        self.loader = loader

    def __getattr__(self, name):
        return getattr(self.loader, name)

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        self.loader.exec_module(module)
        module.encode_png = _then_hold(module.encode_png)
        _mark("patched")


class _FindPages:
    """Finds PATCHED as the finders after it do, with the patching loader."""

    def find_spec(self, name, path=None, target=None):
        if name != PATCHED:
            return None
        for finder in sys.meta_path:
            if finder is not self and hasattr(finder, "find_spec"):
                spec = finder.find_spec(name, path, target)
                if spec is not None:
                    spec.loader = _Patching(spec.loader)
                    return spec
        return None


sys.meta_path.insert(0, _FindPages())


def _chain():
    from importlib.machinery import PathFinder
    from importlib.util import module_from_spec

    spec = PathFinder.find_spec("sitecustomize", [
        entry for entry in sys.path if os.path.abspath(entry or os.curdir) != HERE])
    if spec is not None:
        spec.loader.exec_module(module_from_spec(spec))


_chain()
'''


@pytest.fixture
def held_after_the_first_png(tmp_path: Path) -> Iterator[tuple[dict, Path, list]]:
    """(the environment of propdyn processes whose report stops after its first PNG, the
    folder of their marks, a list for them: those still running at the end are killed)."""
    folder = tmp_path / "hold"
    folder.mkdir()
    (folder / "sitecustomize.py").write_text(HOLD_AFTER_THE_FIRST_PNG, encoding="utf-8")
    before = os.environ.get("PYTHONPATH")  # kept after it (this checkout, say)
    env = {"PYTHONPATH": os.pathsep.join([str(folder), *([before] if before else [])])}
    started: list[subprocess.Popen] = []
    yield env, folder, started
    for process in started:
        if process.poll() is None:
            process.kill()
            process.communicate()


def wait_for_a_png(folder: Path, process: subprocess.Popen) -> None:
    wait_for_file(folder, "*.png", process, "no PNG was written")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_drawing_the_report_removes_it_and_keeps_the_result(
        tmp_path, signum, held_after_the_first_png):
    env, marks, started = held_after_the_first_png
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "mine.txt").write_text("not the report's")
    process = start("run", "rocket-uniform", "-q", "-o", "out.h5", "--report", "rep",
                    cwd=tmp_path, env=env)
    started.append(process)
    wait_for_a_png(tmp_path / "rep", process)
    took, _, err = signal_and_wait(process, signum)
    assert (marks / f"patched-{process.pid}").exists()  # held: it could not end first
    assert process.returncode == EXIT_OF[signum], err
    assert took.within(STOP_WITHIN), took
    assert "Traceback" not in err and "while drawing the report" in err
    assert sorted(p.name for p in (tmp_path / "rep").iterdir()) == ["mine.txt"]
    assert stored(tmp_path / "out.h5")[0] == "complete"
    again = start("report", "out.h5", "-o", "rep2", cwd=tmp_path, env=env)  # the report command
    started.append(again)
    wait_for_a_png(tmp_path / "rep2", again)
    _, _, err = signal_and_wait(again, signum)
    assert (marks / f"patched-{again.pid}").exists()
    assert again.returncode == EXIT_OF[signum] and "Traceback" not in err, err
    assert not (tmp_path / "rep2").exists()
