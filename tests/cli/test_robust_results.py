"""Result files that do not follow the layout (issue 14): `report` and `compare` refuse them
with exit 2 naming the dataset or attribute, never a traceback. The robust tier."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from console import propdyn

from propdyn.engine.output import RunStats, SeriesSpec
from propdyn.results.hdf5 import HDF5Sink

pytestmark = pytest.mark.robust
LAYOUT = {"hub/sigma_BN": SeriesSpec((3,), "-"), "hub/mass": SeriesSpec((), "kg")}


def good(path: Path) -> Path:
    time = np.linspace(0.0, 10.0, 51)
    sink = HDF5Sink(path, 'name = "x"\n', "0" * 64)
    sink.begin(LAYOUT)
    sink.append(time, {"hub/sigma_BN": np.zeros((51, 3)), "hub/mass": 100.0 - time})
    sink.finish(RunStats(steps=10), {"final_mass": 90.0})
    return path


def _summary_heavy(f):
    f["summary"].attrs["final_mass"] = "heavy"


def _steps_many(f):
    f.attrs["steps"] = "many"


def _sigma_flat(f):
    n = f["time"].shape[0]
    del f["hub/sigma_BN"]
    f["hub"].create_dataset("sigma_BN", data=np.zeros(n)).attrs["units"] = "-"


def _toml_not_utf8(f):
    f.attrs.create("scenario_toml", b"name = \"\xff\xfe\"", dtype=h5py.string_dtype("utf-8", 12))


def _text_dataset(f):
    n = f["time"].shape[0]
    del f["hub/mass"]
    f["hub"].create_dataset("mass", data=np.array(["a"] * n, dtype="S1")).attrs["units"] = "kg"


def _time_backwards(f):
    f["time"][30] = f["time"][29]  # a repeated instant: not strictly increasing


def _time_nan(f):
    f["time"][7] = np.nan


DAMAGE = {  # name: (how, words of the message)
    "summary_heavy": (_summary_heavy, "summary attribute 'final_mass' must be a number"),
    "steps_many": (_steps_many, "root attribute 'steps' must be an integer"),
    "sigma_flat": (_sigma_flat, "dataset /hub/sigma_BN has shape (51,); the layout wants (51, 3)"),
    "toml_not_utf8": (_toml_not_utf8, "'scenario_toml' is not UTF-8"),
    "text_dataset": (_text_dataset, "dataset /hub/mass holds |S1 values"),
    "time_backwards": (_time_backwards, "dataset /time is not strictly increasing: sample 30 "
                                        "(t = 5.8 s) does not follow sample 29 (t = 5.8 s)"),
    "time_nan": (_time_nan, "dataset /time holds a non-finite value at sample 7 (nan)"),
}


@pytest.mark.parametrize("name", DAMAGE)
def test_report_and_compare_refuse_a_file_off_the_layout(tmp_path: Path, name: str):
    damage, words = DAMAGE[name]
    bad = good(tmp_path / f"{name}.h5")
    with h5py.File(bad, "r+") as handle:
        damage(handle)
    reference = good(tmp_path / "reference.h5")
    for args in (["report", bad, "-o", tmp_path / "r"], ["compare", bad, reference]):
        done = propdyn(*args, cwd=tmp_path)
        assert done.returncode == 2, (args, done.stdout, done.stderr)
        assert words in done.stderr and "Traceback" not in done.stderr, done.stderr


def test_report_onto_its_own_result_file_is_refused(tmp_path: Path):
    result = good(tmp_path / "x.h5")
    before = result.read_bytes()
    done = propdyn("report", result, "-o", result, cwd=tmp_path)
    assert done.returncode == 2 and "is a file" in done.stderr, done.stderr
    assert result.read_bytes() == before


def test_report_quiet_prints_nothing(tmp_path: Path):
    done = propdyn("report", good(tmp_path / "x.h5"), "-q", "-o", tmp_path / "r", cwd=tmp_path)
    assert done.returncode == 0 and done.stdout == "" and (tmp_path / "r" / "report.pdf").exists()


@pytest.mark.parametrize("flag, value", [("--rtol", "nan"), ("--atol", "inf"), ("--rtol", "-1")])
def test_compare_refuses_tolerances_that_compare_nothing(tmp_path: Path, flag, value):
    a, b = good(tmp_path / "a.h5"), good(tmp_path / "b.h5")
    done = propdyn("compare", a, b, flag, value, cwd=tmp_path)
    assert done.returncode == 2 and flag in done.stderr and "Traceback" not in done.stderr


def test_dollar_signs_in_description_and_title_are_drawn_as_written(tmp_path: Path):
    path = tmp_path / "d.h5"
    time = np.linspace(0.0, 10.0, 51)
    sink = HDF5Sink(path, 'name = "x"\ndescription = "a $\\\\frac{$ b"\n', "0" * 64)
    sink.begin(LAYOUT)
    sink.append(time, {"hub/sigma_BN": np.zeros((51, 3)), "hub/mass": 100.0 - time})
    sink.finish(RunStats(steps=10), {"final_mass": 90.0})
    for extra in ([], ["--title", "cost $\\frac{$ 5"]):
        done = propdyn("report", path, "-o", tmp_path / "r", *extra, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        assert "Traceback" not in done.stderr and (tmp_path / "r" / "report.pdf").exists()
