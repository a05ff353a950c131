"""`propdyn report A.h5 B.h5 --label ...` and `propdyn run --compare-mass-models` through the
installed console script."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from console import propdyn

from propdyn.engine.output import RunStats, SeriesSpec
from propdyn.results.hdf5 import HDF5Sink

LAYOUT = {"hub/omega_BN_B": SeriesSpec((3,), "rad/s"), "hub/mass": SeriesSpec((), "kg"),
          "hub/sigma_BN": SeriesSpec((3,), "-")}


def write_result(path, spin: float, rows: int = 501):
    time = np.linspace(0.0, 10.0 * rows / 501, rows)
    sink = HDF5Sink(path, 'name = "written-here"\n', "0" * 64)
    sink.begin(LAYOUT)
    sink.append(time, {"hub/omega_BN_B": np.column_stack([0 * time, 0 * time, spin + 0 * time]),
                       "hub/mass": 100.0 - time, "hub/sigma_BN": np.zeros((rows, 3))})
    sink.finish(RunStats(steps=10), {"final_mass": 90.0})
    return path


def test_report_of_two_results_with_labels(tmp_path):
    a, b = write_result(tmp_path / "a.h5", 2.0), write_result(tmp_path / "b.h5", 2.1)
    done = propdyn("report", a, b, "--label", "slow", "--label", "fast", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    folder = tmp_path / "a-comparison"
    assert (folder / "differences.png").exists() and (folder / "report.pdf").exists()
    assert "in " + str(folder) in done.stdout


def test_report_label_count_must_match_exit_2(tmp_path):
    a, b = write_result(tmp_path / "a.h5", 2.0), write_result(tmp_path / "b.h5", 2.1)
    done = propdyn("report", a, b, "--label", "only-one", "-o", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 2 and "--label" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_run_compare_mass_models_writes_both_results_and_the_report(tmp_path):
    done = propdyn("run", "rocket-uniform", "--compare-mass-models", "--set",
                   "simulation.duration=3.0", "--set", "burn[0].duration=1.5",
                   "-o", tmp_path / "ru.h5", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    for model in ("full", "quasi-static"):
        with h5py.File(tmp_path / f"ru-{model}.h5") as handle:
            assert f'mass_model = "{model}"' in handle.attrs["scenario_toml"]
    assert (tmp_path / "ru-mass-models" / "report.pdf").exists()
    assert "final spin rate omega_z" in done.stdout
