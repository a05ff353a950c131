"""The comparison report of several runs: overlays, differences of two runs (checked against
differences made on purpose), the side-by-side table, and `propdyn report A B --label`."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from propdyn.reports import figures
from propdyn.reports.comparison import (
    difference_series, run_labels, write_comparison_report,
)
from propdyn.reports.document import PDF_NAME
from propdyn.results.hdf5 import HDF5Sink, read_result
from test_reports import STATS, SUMMARY, full_layout, samples, synthetic_result


def test_differences_are_the_ones_made_on_purpose():
    a, b = synthetic_result(), synthetic_result()
    turn = Rotation.from_rotvec([0.0, 0.0, np.radians(2.0)])  # B turned by 2 deg about b3
    b.series["hub/sigma_BN"] = (Rotation.from_mrp(a["hub/sigma_BN"]) * turn).as_mrp()
    b.series["hub/omega_BN_B"] = a["hub/omega_BN_B"] + [0.0, 0.0, 0.01]
    b.series["hub/r_CN_N"] = a["hub/r_CN_N"] + [3.0, 4.0, 0.0]
    b.series["hub/mass"] = a["hub/mass"] - 0.5
    at, found = difference_series(figures.Run(a, "A"), figures.Run(b, "B"))
    assert len(at) == len(a.time)
    values = {name.split()[0]: series for name, (series, _) in found.items()}
    np.testing.assert_allclose(values["attitude"], 2.0, atol=1e-9)
    np.testing.assert_allclose(values["rate"], np.degrees(0.01), rtol=1e-12)
    np.testing.assert_allclose(values["position"], 5.0, rtol=1e-9)
    np.testing.assert_allclose(values["mass"], 0.5, rtol=1e-12)


def test_runs_of_different_lengths_differ_over_their_common_span():
    long, short = synthetic_result(seconds=600.0, rows=3001), synthetic_result(seconds=300.0,
                                                                               rows=1501)
    at, found = difference_series(figures.Run(long, "A"), figures.Run(short, "B"))
    assert at[-1] == 300.0
    assert max(series.max() for series, _ in found.values()) < 1e-9  # same motion


def test_comparison_report_overlays_tables_and_differences(tmp_path):
    paths = []
    for model in ("full", "quasi-static"):
        path = tmp_path / f"{model}.h5"
        sink = HDF5Sink(path, f'name = "case"\n[simulation]\nmass_model = "{model}"\n', "0" * 64)
        sink.begin(full_layout())
        time = np.linspace(0.0, 100.0, 201)
        sink.append(time, samples(time, full_layout()))
        sink.finish(STATS, SUMMARY)
        paths.append(path)
    results = [read_result(path) for path in paths]
    assert run_labels(results) == ["case (full)", "case (quasi-static)"]
    written = write_comparison_report(results, tmp_path / "report")
    names = [path.stem for path in written]
    assert names[0] == "differences" and "attitude" in names and written[-1].name == PDF_NAME
    rates = figures.rates([figures.Run(r, label) for r, label in zip(results, ["A", "B"])])
    labels = [text.get_text() for text in rates.axes[0].get_legend().get_texts()]
    assert any(label.startswith("A") for label in labels) and any(label.startswith("B")
                                                                  for label in labels)
    assert b"Comparison: case" in (tmp_path / "report" / PDF_NAME).read_bytes()  # PDF title
