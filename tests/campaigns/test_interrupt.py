"""Proof 2: a campaign killed part way by a real signal resumes with --resume: it finishes,
no run is done twice (the files kept are untouched: same inode, same mtime, same creation
stamp), and no corrupt or partial file is kept. The runs in progress at the signal stop
within about a second as failed results ("interrupted"/"terminated") with their samples,
and --resume redoes them (issue 14).

`propdyn batch` runs in its own process group, as from a shell: SIGTERM goes to the campaign
process alone (a batch scheduler stopping the job), SIGINT to the whole group (Ctrl-C at a
terminal, which the workers leave to the campaign)."""

from __future__ import annotations

import csv
import importlib.util
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from campaign_cases import console_script, depletion_doc, propdyn, write_scenario

from propdyn.results.hdf5 import open_result

RUNS = 16
STARTUP_TIMEOUT = 900.0  # [s] a cold numba cache compiles the kernels in the first run


def start_batch(scenario: Path, out: Path, *backend) -> subprocess.Popen:
    backend = backend or ("--workers", "1")
    return subprocess.Popen([console_script(), "batch", str(scenario), "-o", str(out),
                             "--no-report", *map(str, backend)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def finished_files(out: Path) -> list[Path]:
    runs = out / "runs"
    return sorted(runs.glob("run-*.h5")) if runs.is_dir() else []


def wait_for_files(process: subprocess.Popen, out: Path, count: int) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while len(finished_files(out)) < count:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the campaign made no progress"
        time.sleep(0.05)


def wait_for_partial(process: subprocess.Popen, out: Path) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not list((out / "runs").glob(".*.partial-*.h5")):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no run started"
        time.sleep(0.01)


def stamps(files: list[Path]) -> dict[str, tuple]:
    """What would change if a run were done again: the file (inode), its mtime, its stamp."""
    found = {}
    for file in files:
        with open_result(file) as stored:
            created = stored.attrs["created_utc"]
        info = file.stat()
        found[file.name] = (info.st_ino, info.st_mtime_ns, created)
    return found


def table(out: Path) -> list[dict[str, str]]:
    with open(out / "campaign.csv", newline="") as handle:
        return list(csv.DictReader(handle))


STOPPED_WORDS = ("interrupted by SIGINT", "terminated by SIGTERM")


def assert_consistent(out: Path) -> None:
    """Every file at a final name is a complete result, or a run stopped by the signal
    (failed, saying so, with its samples; none only if it says it was stopped before its
    first sample: the next run can start just before the signal lands); no partial file
    is left."""
    assert not list((out / "runs").glob(".*")), "a partial file was left behind"
    for file in finished_files(out):
        with open_result(file, allow_failed=True) as stored:
            message = str(stored.attrs["message"])
            has_data = stored.length() > 0 or "before the first sample" in message
            assert stored.status == "complete" or (
                any(w in message for w in STOPPED_WORDS) and has_data), (
                file, stored.status, message)


def complete_files(out: Path) -> list[Path]:
    found = []
    for file in finished_files(out):
        with open_result(file, allow_failed=True) as stored:
            if stored.status == "complete":
                found.append(file)
    return found


def resume_and_check(scenario: Path, out: Path, kept: dict[str, tuple]) -> None:
    done = propdyn("batch", scenario, "-o", out, "--workers", "1", "--resume", "--no-report",
                   cwd=out.parent)
    assert done.returncode == 0, done.stderr
    assert f"{len(kept)} kept from before" in done.stdout
    assert_consistent(out)
    assert len(complete_files(out)) == RUNS
    after = stamps(finished_files(out))
    assert {name: after[name] for name in kept} == kept, "a completed run was done again"
    assert [row["status"] for row in table(out)] == ["complete"] * RUNS


@pytest.fixture(scope="module")
def slow_scenario(tmp_path_factory) -> Path:
    """Runs of about half a second each, so that a signal lands in the middle."""
    return write_scenario(tmp_path_factory.mktemp("slow"), depletion_doc(400.0, runs=RUNS))


def test_sigterm_stops_the_running_run_and_resume_completes(slow_scenario, tmp_path):
    out = tmp_path / "campaign"
    process = start_batch(slow_scenario, out)
    wait_for_files(process, out, 3)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 128 + signal.SIGTERM, stderr
    assert "Traceback" not in stderr
    assert_consistent(out)
    kept = stamps(complete_files(out))
    assert 3 <= len(kept) < RUNS
    rows = table(out)
    statuses = [row["status"] for row in rows]
    assert statuses.count("complete") == len(kept)
    stopped = [row for row in rows if row["status"] == "failed"]
    assert len(stopped) <= 1 and all("terminated by SIGTERM" in r["message"] for r in stopped)
    assert statuses.count("not_run") == RUNS - len(kept) - len(stopped)
    resume_and_check(slow_scenario, out, kept)


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                    reason='Dask not installed (pip install "propdyn[dask]")')
def test_ctrl_c_on_a_local_dask_cluster_lets_its_runs_finish(slow_scenario, tmp_path):
    """The Dask workers started for --dask-local leave Ctrl-C to the campaign too: their
    runs finish and are reported, and the campaign ends by itself."""
    out = tmp_path / "campaign"
    process = start_batch(slow_scenario, out, "--dask-local", "2")
    wait_for_files(process, out, 2)
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 128 + signal.SIGINT, stderr
    assert_consistent(out)
    kept = stamps(complete_files(out))
    assert [row["status"] for row in table(out)].count("complete") == len(kept) < RUNS
    resume_and_check(slow_scenario, out, kept)


def test_a_second_sigint_stops_the_running_run_and_leaves_no_partial_file(tmp_path):
    """Ctrl-C twice at a terminal (the whole process group): the run in progress is killed,
    its partial file removed; resume redoes it."""
    scenario = write_scenario(tmp_path, depletion_doc(3000.0, runs=RUNS))  # seconds per run
    out = tmp_path / "campaign"
    process = start_batch(scenario, out)
    wait_for_files(process, out, 1)
    wait_for_partial(process, out)  # a run has just started: it cannot end within 0.3 s
    os.killpg(process.pid, signal.SIGINT)
    time.sleep(0.3)
    os.killpg(process.pid, signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGINT, stderr
    assert "interrupted" in stdout + stderr and "Traceback" not in stderr
    assert_consistent(out)
    kept = stamps(complete_files(out))
    assert len(kept) < RUNS
    resume_and_check(scenario, out, kept)


@pytest.mark.robust
@pytest.mark.parametrize("signum, delay", [(signal.SIGINT, 0.0), (signal.SIGINT, 1.0),
                                           (signal.SIGTERM, 0.3), (signal.SIGTERM, 1.5)])
def test_a_signal_stops_each_running_run_within_a_second(tmp_path, signum, delay):
    """Two long runs on two workers; the signal (Ctrl-C to the process group, or SIGTERM to
    the campaign) stops both: each a failed result with its samples, within about a second."""
    doc = depletion_doc(1e5, runs=2)
    doc["simulation"]["output_interval"] = 0.01  # samples flow: blocks reach the file often
    scenario = write_scenario(tmp_path, doc)
    out = tmp_path / "campaign"
    process = start_batch(scenario, out, "--workers", "2")
    deadline = time.monotonic() + STARTUP_TIMEOUT
    partials = []
    while len(partials) < 2 or any(p.stat().st_size < 100_000 for p in partials if p.exists()):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the runs did not start"
        partials = list((out / "runs").glob(".*.partial-*.h5")) if (out / "runs").is_dir() \
            else []
        time.sleep(0.02)
    time.sleep(delay)
    sent = time.monotonic()
    if signum == signal.SIGINT:
        os.killpg(process.pid, signal.SIGINT)
    else:
        process.send_signal(signal.SIGTERM)
    while len(finished_files(out)) < 2:
        assert time.monotonic() - sent < 30, "the runs did not stop"
        time.sleep(0.01)
    took = time.monotonic() - sent
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signum, stderr
    assert took < 2.0, f"the runs stopped {took:.2f} s after the signal"
    word = "interrupted by SIGINT" if signum == signal.SIGINT else "terminated by SIGTERM"
    for row in table(out):
        assert row["status"] == "failed" and word in row["message"], row
    assert_consistent(out)
