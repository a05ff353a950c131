"""The campaign report: histograms and scatter plots from the table, PNG + PDF."""

from __future__ import annotations

import csv

from propdyn.campaigns.campaign import write_table
from propdyn.reports.campaign import (
    input_columns,
    metric_columns,
    read_table,
    write_campaign_report,
)


def rows(n: int = 20) -> list[dict]:
    made = []
    for k in range(n):
        row = {"run_id": f"run-{k:04d}", "status": "complete" if k != 3 else "failed",
               "message": "" if k != 3 else "invalid scenario: tank[0].mass: must be > 0",
               "scenario": "s", "mc_run": k, "tank[0].mass": 30.0 + k, "fixed": 1.0,
               "wall_seconds": 0.1 + 0.01 * k, "final_time": 3.0,
               "propellant_used": 0.3 + 0.001 * k, "rel_error_closed_linear_momentum":
               10.0 ** (-14 + k / 3), "final_angular_rate": 0.3 - 0.002 * k}
        made.append(row)
    return made


def test_the_table_round_trips_exactly_through_csv(tmp_path):
    write_table(rows(), tmp_path / "campaign.csv")
    back = read_table(tmp_path / "campaign.csv")
    assert back[5]["propellant_used"] == rows()[5]["propellant_used"]
    assert back[3]["status"] == "failed"
    with open(tmp_path / "campaign.csv", newline="") as handle:
        header = next(csv.reader(handle))
    assert header[:3] == ["run_id", "status", "message"]
    assert header.index("tank[0].mass") < header.index("wall_seconds") < \
        header.index("propellant_used")


def test_columns_that_vary_are_plotted_key_metrics_first():
    complete = [r for r in rows() if r["status"] == "complete"]
    assert input_columns(complete) == ["tank[0].mass"]  # not the run index, not a constant
    assert metric_columns(complete) == ["final_angular_rate", "propellant_used",
                                        "rel_error_closed_linear_momentum", "wall_seconds"]


def test_report_files(tmp_path):
    written = write_campaign_report(rows(), tmp_path / "report", "test campaign")
    assert [p.name for p in written] == ["metrics.png", "inputs.png", "metrics_vs_inputs.png",
                                         "campaign.pdf"]
    assert all(p.stat().st_size > 10_000 for p in written)
    assert written[-1].read_bytes().startswith(b"%PDF")


def test_a_campaign_with_nothing_varying_still_has_a_summary(tmp_path):
    flat = [{"run_id": "run-0000", "status": "complete", "message": "", "wall_seconds": 1.0}]
    written = write_campaign_report(flat, tmp_path)
    assert [p.name for p in written] == ["campaign.pdf"]


def test_pandas_reads_the_table_with_numeric_columns(tmp_path):
    pandas = __import__("pytest").importorskip("pandas")
    write_table(rows(), tmp_path / "campaign.csv")
    frame = pandas.read_csv(tmp_path / "campaign.csv")
    assert list(frame["run_id"])[:2] == ["run-0000", "run-0001"]
    assert frame["propellant_used"].dtype.kind == "f"
    assert frame.loc[5, "propellant_used"] == rows()[5]["propellant_used"]


def test_sweeps_get_line_plots_or_a_heat_map_and_monte_carlo_its_statistics(tmp_path):
    from propdyn.reports.campaign import campaign_figures, statistics_rows

    sweep = [{"run_id": f"run-{k}", "status": "complete", "message": "", "scenario": "s",
              "control.K": k + 1.0, "wall_seconds": 1.0, "propellant_used": 0.1 * k}
             for k in range(4)]
    assert list(campaign_figures(sweep)) == ["sweep"]
    axes = campaign_figures(sweep)["sweep"].axes[0]
    assert list(axes.get_xticks()) == [1.0, 2.0, 3.0, 4.0]  # a tick at each swept value
    grid = [{"run_id": f"run-{k}-{p}", "status": "complete", "message": "", "scenario": "s",
             "control.K": k + 1.0, "control.P": float(p), "wall_seconds": 1.0,
             "propellant_used": 0.1 * k + p} for k in range(3) for p in (5, 10)]
    figure = campaign_figures(grid)["sweep"]
    assert figure.axes[0].images  # a heat map
    written = write_campaign_report(rows(), tmp_path, "campaign out")
    assert b"s: campaign out" in written[-1].read_bytes()  # titled by the scenario
    complete = [r for r in rows() if r["status"] == "complete"]
    table = statistics_rows(complete, ["propellant_used"])
    assert "p1" in table[0] and "p99" in table[0] and "wall_seconds" not in "".join(table)
    values = sorted(r["propellant_used"] for r in complete)
    assert f"{sum(values) / len(values):.5g}" in table[1]


def test_angles_straddling_zero_are_wrapped_about_their_circular_mean():
    import numpy as np

    from propdyn.reports.campaign import wrapped_angles

    raan = np.array([359.0, 1.0, 358.0, 2.0])
    wrapped = wrapped_angles("final_raan_deg", raan)
    assert abs(np.mean(wrapped) % 360.0) < 1e-9 or abs(np.mean(wrapped) % 360.0 - 360) < 1e-9
    assert np.ptp(wrapped) == 4.0  # -2 .. 2 deg, not 1 .. 359
    assert np.array_equal(wrapped_angles("propellant_used", raan), raan)
