"""The `detumble` built-in's `[montecarlo]` table (issue 17): the documented campaign exists,
every run of it is a valid scenario, and the table leaves the nominal run alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from propdyn.campaigns.montecarlo import montecarlo_run
from propdyn.engine.simulate import compile_model, simulate
from propdyn.scenarios.load import load_scenario, scenario_from_data
from propdyn.scenarios.schema import UNIT_TOLERANCE

THRUSTERS = [f"acs{k}" for k in range(1, 9)]


def test_every_run_is_valid_and_disperses_what_the_docs_say():
    loaded = load_scenario("detumble")
    mc = loaded.scenario.montecarlo
    assert mc.runs == 50
    fields = [d.field for d in mc.dispersion]
    assert fields == ["hub.inertia_Bc_B[0][0]", "hub.inertia_Bc_B[1][1]",
                      "hub.inertia_Bc_B[2][2]", "initial.attitude.omega_BN_B",
                      *[f"thruster[{name}].exhaust_B[2]" for name in THRUSTERS]]
    nominal = loaded.scenario
    tilts = []
    for k in range(mc.runs):
        run, values = montecarlo_run(loaded, k)  # raises ScenarioError on an invalid draw
        s = run.scenario
        assert s.montecarlo is None
        inertia = np.array(s.hub.inertia_Bc_B)
        assert np.array_equal(inertia, inertia.T)  # only the diagonal moves
        for i, sigma in enumerate((20.0, 17.5, 15.0)):
            assert abs(inertia[i, i] - nominal.hub.inertia_Bc_B[i][i]) <= 3 * sigma
        rate = np.array(s.initial.attitude.omega_BN_B) - nominal.initial.attitude.omega_BN_B
        assert np.all(np.abs(rate) <= 3 * 0.01) and np.any(rate != 0.0)
        for thruster, before in zip(s.thruster, nominal.thruster):
            e = np.array(thruster.exhaust_B)
            assert e[:2].tolist() == list(before.exhaust_B[:2])  # tilted out of plane only
            assert abs(np.linalg.norm(e) - 1.0) <= UNIT_TOLERANCE
            tilts.append(e[2])
    tilts = np.array(tilts)
    # the tilt is the misalignment angle: sigma 0.4 mrad, never beyond 3 sigma
    assert np.max(np.abs(tilts)) <= 1.2e-3
    assert 0.25e-3 < np.std(tilts) < 0.55e-3  # 400 draws of sigma 0.4 mrad
    assert math.degrees(1.2e-3) < 0.081


def test_the_table_leaves_the_nominal_run_unchanged():
    """`propdyn run detumble` without --mc-run simulates the nominal case, bit for bit."""
    short = ["simulation.duration=5.0"]
    with_table = load_scenario("detumble", short)
    data = with_table.data
    data.pop("montecarlo")
    without = scenario_from_data(data, "detumble without [montecarlo]")
    a = simulate(compile_model(with_table.scenario))
    b = simulate(compile_model(without))
    assert a.status == b.status == "complete"
    assert np.array_equal(a.time, b.time)
    for name in ("hub/omega_BN_B", "hub/sigma_BN", "hub/mass", "control/torque_B"):
        assert np.array_equal(a[name], b[name]), name
    assert a.summary == pytest.approx(b.summary, rel=0, abs=0, nan_ok=True)
