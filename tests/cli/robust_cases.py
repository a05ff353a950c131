"""Shared pieces of the robust tier: a small scenario, a console-script runner that can be
signalled, the engine-hook probe."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import time
from pathlib import Path
from typing import NamedTuple

import h5py
from console import console_script

from propdyn.scenarios.toml_writer import dump_toml

ENGINE_DIR = Path(__file__).resolve().parents[2] / "propdyn" / "engine"


def engine_checks_run_control() -> bool:
    """True once the engine calls run_control.check() between its compiled calls (ENGINE's
    hook); before that a stop request is seen only when Python code runs (a segment's end,
    a block of samples handed to the result file)."""
    return any("run_control" in path.read_text(encoding="utf-8")
               for path in ENGINE_DIR.rglob("*.py"))


def coast(duration: float = 20.0, output_interval: float = 0.01, name: str = "coast") -> dict:
    """A tumbling point mass on a low Earth orbit: no burns, one long segment."""
    return {
        "format": 1, "name": name,
        "simulation": {"duration": duration, "output_interval": output_interval},
        "environment": {"central_body": "earth"},
        "initial": {"orbit": {"a": 7.0e6, "e": 0.001, "i_deg": 30.0, "raan_deg": 10.0,
                              "argp_deg": 20.0, "nu_deg": 0.0},
                    "attitude": {"omega_BN_B": [0.01, 0.02, 0.03]}},
        "hub": {"mass": 100.0, "inertia_Bc_B": [[10.0, 0, 0], [0, 12.0, 0], [0, 0, 14.0]]},
    }


def write_scenario(folder: Path, data: dict, name: str = "scenario.toml") -> Path:
    path = folder / name
    path.write_text(dump_toml(data), encoding="utf-8")
    return path


def _as_in_a_terminal() -> None:
    """SIGINT as a foreground command gets it: a job started with `&` or nohup (a CI runner)
    passes SIGINT on ignored, and propdyn rightly leaves an ignored signal ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(*args, cwd: Path, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([console_script(), *map(str, args)], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, **(env or {})}, preexec_fn=_as_in_a_terminal)


def wait_for_file(folder: Path, pattern: str, process: subprocess.Popen, never: str,
                  timeout: float = 600) -> None:
    """Until a file matching `pattern` is in `folder`, the process still running (`never`:
    the failure message at the timeout)."""
    deadline = time.monotonic() + timeout
    while not list(folder.glob(pattern)):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, never
        time.sleep(0.02)


def wait_for_partial(folder: Path, process: subprocess.Popen, timeout: float = 600) -> None:
    """Until the run has begun writing (its hidden temporary result file exists)."""
    wait_for_file(folder, ".*.partial-*.h5", process, "the run never started writing", timeout)


def wait_for_samples(folder: Path, process: subprocess.Popen, timeout: float = 600) -> None:
    """Until samples reach the temporary result file: it has grown twice past its first size
    (the first growth can be the datasets' creation, before any block of samples is flushed)."""
    wait_for_partial(folder, process, timeout)
    partial = list(folder.glob(".*.partial-*.h5"))[0]
    deadline = time.monotonic() + timeout
    for _ in range(2):
        size = partial.stat().st_size
        while partial.exists() and partial.stat().st_size == size:
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "no samples were written"
            time.sleep(0.02)


class Stop(NamedTuple):
    """How long a process took to end after a signal: wall seconds, and the CPU seconds it
    spent after the signal. On a shared 2-core machine at load 10 a process gets a fifth of a
    core, so wall time measures the load as much as the stop; the CPU spent after the signal
    is what the stop costs (a process that ignores the signal keeps spending it)."""
    wall: float
    cpu: float

    def within(self, seconds: float, hang: float = 10.0) -> bool:
        """At most `seconds` of CPU after the signal, and ended within `hang` s of wall."""
        return self.cpu < seconds and self.wall < hang

    def __str__(self) -> str:
        return f"stopped {self.wall:.2f} s (wall) after the signal, {self.cpu:.2f} s of CPU"


def cpu_seconds(pid: int) -> float:
    """CPU seconds (user + system) a running process has used so far (/proc/<pid>/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def signal_and_wait(process: subprocess.Popen, signum: int, timeout: float = 60):
    """Send `signum`; (Stop, stdout, stderr). The process's whole CPU time comes from the
    rusage of the reaped child (this test process reaps no other child meanwhile)."""
    before = _children_cpu()
    at_signal = cpu_seconds(process.pid)
    sent = time.monotonic()
    process.send_signal(signum)
    out, err = process.communicate(timeout=timeout)
    wall = time.monotonic() - sent
    return Stop(wall, max(0.0, _children_cpu() - before - at_signal)), out, err


def stored(path: Path) -> tuple[str, str, int]:
    """(status, message, samples) of a result file, read with h5py directly."""
    with h5py.File(path, "r") as handle:
        return (str(handle.attrs["status"]), str(handle.attrs["message"]),
                int(handle["time"].shape[0]))


EXIT_OF = {signal.SIGINT: 130, signal.SIGTERM: 143}
