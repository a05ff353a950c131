"""`propdyn run`, `report` and `compare` through the installed console script (subprocess).

The `run` tests need the engine and the scenario loader; they skip, saying why, while either
module is missing, and run by themselves once both exist. `report` and `compare` are tested on
result files written here with the HDF5 sink, so they need neither.
"""

from __future__ import annotations

import importlib.util
import subprocess
import tomllib
from io import StringIO
from pathlib import Path

import h5py
import numpy as np
import pytest
from console import propdyn

from propdyn.engine.output import RunStats, SeriesSpec
from propdyn.results.hdf5 import HDF5Sink, read_result

SCENARIO = "rocket-centrifugal"
SHORT = ["--set", "simulation.duration=3.0", "--set", "simulation.output_interval=0.05",
         "--set", "burn[0].duration=1.5"]  # a short run that still burns and coasts


def _missing(*modules: str) -> list[str]:
    found = []
    for name in modules:
        try:
            if importlib.util.find_spec(name) is None:
                found.append(name)
        except ModuleNotFoundError:
            found.append(name)
    return found


_MISSING = _missing("propdyn.engine.simulate", "propdyn.scenarios.load")
needs_engine = pytest.mark.skipif(
    bool(_MISSING), reason=f"`propdyn run` needs {', '.join(_MISSING)} (not landed yet)")




def no_traceback(done: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in done.stderr + done.stdout


def h5_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.suffix == ".h5")


# -- result files written here (no engine needed) ----------------------------------------------
LAYOUT = {"hub/omega_BN_B": SeriesSpec((3,), "rad/s"), "hub/mass": SeriesSpec((), "kg"),
          "hub/sigma_BN": SeriesSpec((3,), "-"), "tank/main/mass": SeriesSpec((), "kg")}


def write_result(path: Path, spin: float = 2.0, status: str = "complete") -> Path:
    time = np.linspace(0.0, 10.0, 501)
    data = {"hub/omega_BN_B": np.column_stack([0.1 * np.cos(time), 0.1 * np.sin(time),
                                               spin + 0 * time]),
            "hub/mass": 100.0 - time, "hub/sigma_BN": np.zeros((501, 3)),
            "tank/main/mass": 20.0 - time}
    sink = HDF5Sink(path, 'name = "written-here"\n', "0" * 64)
    sink.begin(LAYOUT)
    sink.append(time, data)
    if status == "complete":
        sink.finish(RunStats(steps=10), {"final_mass": 90.0})
    else:
        sink.fail("step size underflow", RunStats(), {})
    return path


def truncated(path: Path, source: Path) -> Path:
    raw = source.read_bytes()
    path.write_bytes(raw[: len(raw) // 3])
    return path


def not_hdf5(path: Path) -> Path:
    path.write_text("time,mass\n0,1\n")
    return path


# -- propdyn report -----------------------------------------------------------------------------
def test_report_writes_figures_and_pdf(tmp_path):
    result = write_result(tmp_path / "run.h5")
    done = propdyn("report", result, "-o", tmp_path / "rep", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    names = sorted(p.name for p in (tmp_path / "rep").iterdir())
    assert names == ["attitude.png", "mass.png", "rates.png", "report.pdf"]
    assert (tmp_path / "rep" / "report.pdf").read_bytes()[:5] == b"%PDF-"


def test_report_default_folder_and_failed_runs(tmp_path):
    write_result(tmp_path / "broken.h5", status="failed")
    done = propdyn("report", "broken.h5", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "failed run: step size underflow" in done.stderr
    assert (tmp_path / "broken-report" / "report.pdf").exists()


@pytest.mark.parametrize("damage", ["truncated", "not_hdf5", "missing"])
def test_report_on_unusable_file_exits_2(tmp_path, damage):
    good = write_result(tmp_path / "good.h5")
    bad = {"truncated": lambda: truncated(tmp_path / "bad.h5", good),
           "not_hdf5": lambda: not_hdf5(tmp_path / "bad.h5"),
           "missing": lambda: tmp_path / "bad.h5"}[damage]()
    done = propdyn("report", bad, cwd=tmp_path)
    assert done.returncode == 2
    reason = {"truncated": "truncated or corrupt", "not_hdf5": "not an HDF5 file",
              "missing": "no such file"}[damage]
    assert "bad.h5" in done.stderr and reason in done.stderr
    no_traceback(done)
    assert not (tmp_path / "bad-report").exists()


# -- propdyn compare ----------------------------------------------------------------------------
def test_compare_identical_exits_0(tmp_path):
    a, b = write_result(tmp_path / "a.h5"), write_result(tmp_path / "b.h5")
    done = propdyn("compare", a, b, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "datasets match" in done.stdout


def test_compare_mismatch_exits_1_naming_the_dataset(tmp_path):
    a, b = write_result(tmp_path / "a.h5"), write_result(tmp_path / "b.h5", spin=2.001)
    done = propdyn("compare", a, b, cwd=tmp_path)
    assert done.returncode == 1
    assert "hub/omega_BN_B" in done.stderr and "MISMATCH" in done.stderr
    assert "hub/omega_BN_B" in done.stdout and "4.998e-04" in done.stdout  # 0.001 / 2.001
    loose = propdyn("compare", a, b, "--rtol", "1e-3", cwd=tmp_path)
    assert loose.returncode == 0, loose.stdout


def test_compare_missing_dataset_is_a_mismatch(tmp_path):
    a = write_result(tmp_path / "a.h5")
    b = write_result(tmp_path / "b.h5")
    with h5py.File(b, "a") as f:
        del f["tank/main"]
    done = propdyn("compare", a, b, cwd=tmp_path)
    assert done.returncode == 1 and "tank/main/mass" in done.stderr
    assert "only in A" in done.stdout


@pytest.mark.parametrize("damage", ["truncated", "not_hdf5", "failed"])
def test_compare_unusable_file_exits_2(tmp_path, damage):
    good = write_result(tmp_path / "good.h5")
    bad = {"truncated": lambda: truncated(tmp_path / "bad.h5", good),
           "not_hdf5": lambda: not_hdf5(tmp_path / "bad.h5"),
           "failed": lambda: write_result(tmp_path / "bad.h5", status="failed")}[damage]()
    done = propdyn("compare", good, bad, cwd=tmp_path)
    assert done.returncode == 2
    reason = {"truncated": "truncated or corrupt", "not_hdf5": "not an HDF5 file",
              "failed": "status is 'failed'"}[damage]
    assert "bad.h5" in done.stderr and reason in done.stderr
    no_traceback(done)


# -- propdyn run (needs the engine) -------------------------------------------------------------
@needs_engine
def test_run_writes_result_report_and_summary(tmp_path):
    done = propdyn("run", SCENARIO, "-o", "out.h5", "--report", "rep", *SHORT, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    result = read_result(tmp_path / "out.h5")
    assert result.status == "complete" and result.time[-1] == pytest.approx(3.0)
    assert tomllib.loads(result.scenario_toml)["simulation"]["duration"] == 3.0  # as run
    assert result.attrs["scenario_source"] == f"builtin:{SCENARIO}"
    for line in ("status          complete", "final mass", "wall time", "conservation",
                 "result", "report"):
        assert line in done.stdout
    assert done.stderr == ""  # no progress bar when stderr is not a terminal
    pngs = {p.stem for p in (tmp_path / "rep").glob("*.png")}
    assert {"attitude", "rates", "spin", "mass", "thrust", "conservation"} <= pngs
    assert (tmp_path / "rep" / "report.pdf").read_bytes()[:5] == b"%PDF-"
    assert h5_files(tmp_path) == ["out.h5"]  # the temporary file was renamed


@needs_engine
def test_run_default_output_name_and_quiet(tmp_path):
    done = propdyn("run", SCENARIO, "--quiet", *SHORT, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "" and done.stderr == ""
    assert h5_files(tmp_path) == [f"{SCENARIO}.h5"]


@needs_engine
def test_run_is_reproducible_and_compare_sees_a_change(tmp_path):
    assert propdyn("run", SCENARIO, "-q", "-o", "a.h5", *SHORT, cwd=tmp_path).returncode == 0
    assert propdyn("run", SCENARIO, "-q", "-o", "b.h5", *SHORT, cwd=tmp_path).returncode == 0
    other = [*SHORT, "--set", "initial.attitude.omega_BN_B=[0.1, 0.0, 6.1]"]
    assert propdyn("run", SCENARIO, "-q", "-o", "c.h5", *other, cwd=tmp_path).returncode == 0
    same = propdyn("compare", "a.h5", "b.h5", "--rtol", "0", "--atol", "0", cwd=tmp_path)
    assert same.returncode == 0, same.stdout
    changed = propdyn("compare", "a.h5", "c.h5", cwd=tmp_path)
    assert changed.returncode == 1 and "hub/omega_BN_B" in changed.stderr


@needs_engine
@pytest.mark.parametrize("args, reason", [
    (["no-such-scenario"], "no built-in scenario named 'no-such-scenario'"),
    ([SCENARIO, "--set", "simulation.duration=-1"], "simulation.duration"),
    ([SCENARIO, "--set", "tank[0].nonsense=1"], "tank[0]"),
    ([SCENARIO, "-o", "missing-folder/out.h5"], "does not exist"),
])
def test_run_bad_input_exits_2_and_writes_nothing(tmp_path, args, reason):
    done = propdyn("run", *args, cwd=tmp_path)
    assert done.returncode == 2
    assert reason in done.stderr
    no_traceback(done)
    assert list(tmp_path.iterdir()) == []  # no result, no temporary file


@needs_engine
def test_run_bad_scenario_file_exits_2(tmp_path):
    (tmp_path / "broken.toml").write_text("format = 1\nname = \n")
    done = propdyn("run", "broken.toml", cwd=tmp_path)
    assert done.returncode == 2 and "broken.toml" in done.stderr
    assert h5_files(tmp_path) == []


# -- failure paths of `run`, in process (a failing engine is faked) ------------------------------
@needs_engine
def test_failed_run_exits_1_and_keeps_a_failed_file(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import propdyn.engine.simulate as engine
    from propdyn.cli.app import app

    def half_then_crash(model, sink, progress=None):
        sink.begin(LAYOUT)
        time = np.linspace(0.0, 1.0, 11)
        sink.append(time, {"hub/omega_BN_B": np.zeros((11, 3)), "hub/mass": time,
                           "hub/sigma_BN": np.zeros((11, 3)), "tank/main/mass": time})
        sink.fail("FloatingPointError: boom", RunStats(), {})
        raise FloatingPointError("boom")

    monkeypatch.setattr(engine, "simulate", half_then_crash)
    monkeypatch.chdir(tmp_path)
    done = CliRunner().invoke(app, ["run", SCENARIO, "-o", "x.h5", "--report", "rep"])
    assert done.exit_code == 1, done.output
    stored = read_result(tmp_path / "x.h5", allow_failed=True)
    assert stored.status == "failed" and "boom" in stored.message
    assert stored.time.shape == (11,)
    assert (tmp_path / "rep" / "report.pdf").exists()
    assert h5_files(tmp_path) == ["x.h5"]


@needs_engine
def test_engine_error_before_the_first_sample_still_leaves_a_failed_file(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import propdyn.engine.simulate as engine
    from propdyn.cli.app import app

    def cannot_build(scenario, source=None):
        raise NotImplementedError("effector not wired yet")

    monkeypatch.setattr(engine, "compile_model", cannot_build)
    monkeypatch.chdir(tmp_path)
    done = CliRunner().invoke(app, ["run", SCENARIO, "-q"])
    assert done.exit_code == 1
    stored = read_result(tmp_path / f"{SCENARIO}.h5", allow_failed=True)
    # a sentence for the user (no Python class name); the traceback kept for a bug report
    assert stored.message == "not supported by this version of propdyn: effector not wired yet"
    assert "NotImplementedError" in stored.attrs["traceback"]
    assert "Traceback" not in done.output and "NotImplementedError" not in done.output
    debug = CliRunner().invoke(app, ["run", SCENARIO, "-q", "--debug", "-o", "debug.h5"])
    assert debug.exit_code == 1
    assert "Traceback" in debug.output and "NotImplementedError: effector not wired yet" in \
        debug.output and "cannot_build" in debug.output  # where it was raised


@needs_engine
def test_progress_bar_only_on_a_terminal_after_a_delay(monkeypatch):
    from rich.console import Console

    from propdyn.cli import run as run_module

    quiet_console = Console(file=StringIO(), force_terminal=False)
    assert not run_module.RunProgress(console=quiet_console).enabled
    terminal = Console(file=StringIO(), force_terminal=True, width=100)
    assert not run_module.RunProgress(enabled=False, console=terminal).enabled
    progress = run_module.RunProgress(console=terminal)
    progress(0.5, 10.0)  # within the first second: nothing shown yet
    assert progress._bar is None
    monkeypatch.setattr(run_module, "PROGRESS_DELAY", 0.0)
    with progress:
        progress(5.0, 10.0)
        assert progress._bar is not None
