"""The pressure-fed propulsion page (reports/pressure.py) on a short blow-down run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from propdyn.engine.formulas import G0
from propdyn.reports.figures import Run
from propdyn.reports.pressure import performance_at, pressure_fed, regulated_delta_v
from propdyn.scenarios.toml_writer import dump_toml
from tests.engine.builders import free_space, run

TABLE = {"model": "table", "pressure": [0.5e6, 1.5e6, 2.5e6], "thrust": [1.5, 3.0, 4.2],
         "isp": [212.0, 222.0, 228.0]}


def blowdown_doc() -> dict:
    doc = free_space(1500.0, output_interval=5.0)
    doc["hub"]["mass"] = 60.0
    doc["tank"] = [{"name": "n2h4", "model": "emptying", "mass": 7.0, "r_TB_B": [0, 0, 0.05],
                    "radius": 0.134, "density": 1004.0,
                    "pressurisation": {"model": "blowdown", "pressure": 2.4e6}}]
    doc["thruster"] = [{"name": "main", "r_NB_B": [0, 0, -0.3], "exhaust_B": [0, 0, -1],
                        "thrust": 4.0, "isp": 228.0, "exit_radius": 0.005,
                        "feed": {"n2h4": 1.0}, "performance": TABLE}]
    doc["burn"] = [{"thruster": "main", "start": 10.0 + 500.0 * k, "duration": 400.0}
                   for k in range(3)]
    return doc


@pytest.fixture(scope="module")
def blowdown_run():
    doc = blowdown_doc()
    result = run(doc)
    result.scenario_toml = dump_toml(doc)
    return Run(result)


def test_regulated_comparison_is_tsiolkovsky_at_the_initial_pressure(blowdown_run):
    rows = regulated_delta_v(blowdown_run)
    assert [r[0] for r in rows] == [0, 1, 2]
    F0, I0 = performance_at(blowdown_doc()["thruster"][0], 2.4e6, 293.15)
    assert F0 == pytest.approx(3.0 + 0.9 * 1.2, rel=1e-12) and I0 == pytest.approx(227.4)
    m, c, Q = 67.0, I0 * G0, F0 / (I0 * G0)
    for _, flown, regulated, p0 in rows:
        assert p0 == 2.4e6
        assert regulated == pytest.approx(c * math.log(m / (m - Q * 400.0)), rel=1e-12)
        m -= Q * 400.0
    flown = [r[1] for r in rows]
    assert flown[0] > flown[1] > flown[2]  # the pressure falls: less thrust each burn
    assert all(f < r for _, f, r, _ in rows)


def test_pressure_page_is_drawn(blowdown_run, tmp_path):
    figure = pressure_fed(blowdown_run)
    assert figure is not None
    labels = [a.get_ylabel() for a in figure.axes]
    assert labels[:4] == ["pressure [MPa]", "thrust [N]", "Isp while firing [s]",
                          "delta-v [m/s]"]
    figure.savefig(tmp_path / "pressure.png")
    assert (tmp_path / "pressure.png").stat().st_size > 10_000
    p = blowdown_run["tank/n2h4/pressure"]
    assert np.all(np.diff(p) <= 0.0) and p[0] == 2.4e6
