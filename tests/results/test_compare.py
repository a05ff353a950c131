"""Comparing two result files: tolerances, worst differences, missing datasets, shapes."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from propdyn.engine.output import RunStats, SeriesSpec
from propdyn.results import compare as compare_module
from propdyn.results.compare import (
    MATCH, MISMATCH, ONLY_IN_A, ONLY_IN_B, SHAPE, UNITS, compare_results,
)
from propdyn.results.hdf5 import HDF5Sink, ResultFileError

BASE_LAYOUT = {
    "hub/mass": SeriesSpec((), "kg"),
    "hub/r_BN_N": SeriesSpec((3,), "m"),
    "control/torque_B": SeriesSpec((3,), "N m"),
}


def write(path, layout=None, rows=100, edit=None, summary=None, status="complete",
          toml="name = 'x'\n"):
    """A result file; `edit(data)` perturbs the series before they are written."""
    layout = BASE_LAYOUT if layout is None else layout
    time = np.linspace(0.0, 10.0, rows)
    data = {name: np.outer(1.0 + time, np.ones(spec.shape)).reshape(rows, *spec.shape)
            for name, spec in layout.items()}
    data["control/torque_B"] = np.zeros((rows, 3)) if "control/torque_B" in data else None
    data = {k: v for k, v in data.items() if v is not None}
    if edit:
        edit(data)
    sink = HDF5Sink(path, toml, "0" * 64)
    sink.begin(layout)
    sink.append(time, data)
    summary = {"final_mass": 11.0} if summary is None else summary
    if status == "complete":
        sink.finish(RunStats(), summary)
    else:
        sink.fail("boom", RunStats(), summary)
    return path


def by_name(report):
    return {d.name: d for d in report.datasets}


def test_identical_files_match(tmp_path):
    report = compare_results(write(tmp_path / "a.h5"), write(tmp_path / "b.h5"))
    assert report.ok and not report.mismatches
    names = by_name(report)
    assert set(names) == {"time", *BASE_LAYOUT, "summary/final_mass"}
    assert all(d.status == MATCH and d.max_abs == 0.0 for d in report.datasets)
    assert names["hub/r_BN_N"].elements == 300


def test_worst_differences_and_tolerance(tmp_path):
    def nudge(data):
        data["hub/r_BN_N"][40, 1] += 1e-3  # the value there is 1 + t[40]
        data["hub/r_BN_N"][10, 0] += 1e-5
    a, b = write(tmp_path / "a.h5", edit=nudge), write(tmp_path / "b.h5")
    series = by_name(compare_results(a, b))["hub/r_BN_N"]
    assert series.status == MISMATCH and series.mismatched == 2
    assert series.max_abs == pytest.approx(1e-3)
    assert series.max_rel == pytest.approx(1e-3 / (1.0 + np.linspace(0, 10, 100)[40]))
    loose = compare_results(a, b, rtol=1e-3, atol=0.0)
    assert loose.ok
    assert by_name(loose)["hub/r_BN_N"].max_abs == pytest.approx(1e-3)  # still reported


def test_allclose_semantics_per_element(tmp_path):
    """atol rescues values near zero, where a relative tolerance cannot."""
    def tiny(data):
        data["control/torque_B"][5] = 1e-12
    a, b = write(tmp_path / "a.h5", edit=tiny), write(tmp_path / "b.h5")
    assert not compare_results(a, b, rtol=1e-6, atol=0.0).ok
    report = compare_results(a, b, rtol=1e-6, atol=1e-9)
    assert report.ok
    torque = by_name(report)["control/torque_B"]
    assert torque.max_abs == pytest.approx(1e-12) and torque.max_rel == 0.0  # b is zero there


def test_reference_is_the_second_file(tmp_path):
    """|a-b| <= atol + rtol |b|: b = 1, a = 1.5 passes rtol 0.5; swapped, |b| = 1.5 also
    passes, so use a = 2, b = 1 (fails: 1 > 0.5) vs a = 1, b = 2 (passes: 1 <= 1)."""
    layout = {"hub/mass": SeriesSpec((), "kg")}
    one = write(tmp_path / "one.h5", layout, summary={})
    two = write(tmp_path / "two.h5", layout, summary={},
                edit=lambda d: d.__setitem__("hub/mass", 2 * d["hub/mass"]))
    assert not compare_results(two, one, rtol=0.5, atol=0.0).ok
    assert by_name(compare_results(one, two, rtol=0.5, atol=0.0))["hub/mass"].ok


def test_nan_matches_nan_only(tmp_path):
    def nan(data):
        data["hub/mass"][3] = np.nan
    both = compare_results(write(tmp_path / "a.h5", edit=nan), write(tmp_path / "b.h5", edit=nan))
    assert both.ok
    one = by_name(compare_results(tmp_path / "a.h5", write(tmp_path / "c.h5")))["hub/mass"]
    assert one.status == MISMATCH and one.max_abs == np.inf


def test_missing_datasets_both_ways(tmp_path):
    extra = {**BASE_LAYOUT, "tank/main/mass": SeriesSpec((), "kg")}
    a = write(tmp_path / "a.h5", extra, summary={"final_mass": 1.0, "propellant_used": 2.0})
    b = write(tmp_path / "b.h5", summary={"final_mass": 1.0, "rel_energy_error": 0.0})
    names = by_name(compare_results(a, b))
    assert names["tank/main/mass"].status == ONLY_IN_A
    assert names["summary/propellant_used"].status == ONLY_IN_A
    assert names["summary/rel_energy_error"].status == ONLY_IN_B
    assert names["hub/mass"].status == MATCH


def test_shape_and_length_mismatch(tmp_path):
    wide = {**BASE_LAYOUT, "hub/mass": SeriesSpec((3,), "kg")}
    names = by_name(compare_results(write(tmp_path / "a.h5", wide), write(tmp_path / "b.h5")))
    assert names["hub/mass"].status == SHAPE
    assert (names["hub/mass"].shape_a, names["hub/mass"].shape_b) == ((100, 3), (100,))
    longer = by_name(compare_results(write(tmp_path / "c.h5", rows=101), tmp_path / "b.h5"))
    assert longer["time"].status == SHAPE and longer["hub/r_BN_N"].status == SHAPE


def test_units_mismatch(tmp_path):
    km = {**BASE_LAYOUT, "hub/r_BN_N": SeriesSpec((3,), "km")}
    names = by_name(compare_results(write(tmp_path / "a.h5", km), write(tmp_path / "b.h5")))
    assert names["hub/r_BN_N"].status == UNITS and names["hub/r_BN_N"].units == "km vs m"


def test_summary_values_compared(tmp_path):
    a = write(tmp_path / "a.h5", summary={"final_mass": 11.0})
    b = write(tmp_path / "b.h5", summary={"final_mass": 11.5})
    final = by_name(compare_results(a, b))["summary/final_mass"]
    assert final.status == MISMATCH and final.max_abs == pytest.approx(0.5)


def test_provenance_differences_are_notes_not_mismatches(tmp_path):
    report = compare_results(write(tmp_path / "a.h5"), write(tmp_path / "b.h5", toml="other"))
    assert report.ok  # same sha in this helper: notes only when they differ
    with h5py.File(tmp_path / "b.h5", "a") as f:
        f.attrs["scenario_sha256"] = "1" * 64
    report = compare_results(tmp_path / "a.h5", tmp_path / "b.h5")
    assert report.ok and any("scenario_sha256 differs" in n for n in report.notes)


def test_blocks_cover_every_sample(tmp_path, monkeypatch):
    monkeypatch.setattr(compare_module, "BLOCK_ROWS", 7)
    def late(data):
        data["hub/mass"][-1] += 1.0
    series = by_name(compare_results(write(tmp_path / "a.h5", edit=late),
                                     write(tmp_path / "b.h5")))["hub/mass"]
    assert series.mismatched == 1 and series.elements == 100


def test_unreadable_or_failed_files_raise(tmp_path):
    good = write(tmp_path / "good.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
    with pytest.raises(ResultFileError, match="junk.h5"):
        compare_results(good, junk)
    failed = write(tmp_path / "failed.h5", status="failed")
    with pytest.raises(ResultFileError, match="failed.h5: run status is 'failed'"):
        compare_results(failed, good)


ATTITUDE = {**BASE_LAYOUT, "hub/sigma_BN": SeriesSpec((3,), "-")}


def test_attitude_is_compared_as_the_rotation_angle(tmp_path):
    """sigma and its shadow set are one attitude (components differ by up to 2): a match;
    a turn by 1e-4 rad is a 1e-4 rad difference, whatever the components do."""
    from scipy.spatial.transform import Rotation

    sigma = Rotation.random(100, random_state=1).as_mrp()

    def stored(data):
        data["hub/sigma_BN"] = sigma.copy()

    def shadowed(data):
        data["hub/sigma_BN"] = -sigma / np.einsum("ij,ij->i", sigma, sigma)[:, None]

    def turned(data):
        data["hub/sigma_BN"] = (Rotation.from_mrp(sigma)
                                * Rotation.from_rotvec([1e-4, 0.0, 0.0])).as_mrp()

    reference = write(tmp_path / "ref.h5", ATTITUDE, edit=stored)
    same = by_name(compare_results(write(tmp_path / "s.h5", ATTITUDE, edit=shadowed),
                                   reference))["hub/sigma_BN"]
    assert same.status == MATCH and same.max_abs < 1e-12
    assert same.units == compare_module.ROTATION_ANGLE
    moved = by_name(compare_results(write(tmp_path / "t.h5", ATTITUDE, edit=turned),
                                    reference))["hub/sigma_BN"]
    assert moved.status == MISMATCH and moved.mismatched == 100
    assert moved.max_abs == pytest.approx(1e-4, rel=1e-6)


def test_different_lengths_are_one_line_not_a_row_per_series(tmp_path):
    from propdyn.cli.compare import format_report

    report = compare_results(write(tmp_path / "a.h5", rows=101), write(tmp_path / "b.h5"))
    assert report.lengths == (101, 100)
    text = format_report(report)
    assert "different lengths: A has 101 samples, B has 100" in text
    assert "shapes" not in text and "hub/r_BN_N" not in text
