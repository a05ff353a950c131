"""Leaks (issue 16): constant rate or orifice, venting in a direction or isotropically, with
the momentum of what leaves booked exactly (spacecraft + exhaust is a closed system)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from propdyn.engine import pressure_formulas as pf
from tests.engine.builders import CLOSED_PAIRS, build, closed_system_drift, free_space, run

V, RHO, M0, P0 = 0.040, 1000.0, 30.0, 2.4e6
RADIUS = (3 * V / (4 * math.pi)) ** (1 / 3)


def leaking_craft(leak: dict, duration: float = 200.0) -> dict:
    doc = free_space(duration, output_interval=2.0, atol=1e-14)
    doc["hub"]["mass"] = 100.0
    doc["initial"]["attitude"]["omega_BN_B"] = [0.02, -0.01, 0.05]
    doc["tank"] = [{"name": "main", "model": "emptying", "mass": M0, "r_TB_B": [0.1, 0.05, 0.2],
                    "radius": RADIUS, "density": RHO,
                    "pressurisation": {"model": "blowdown", "pressure": P0}}]
    doc["leak"] = [{"name": "crack", "tank": "main", "r_LB_B": [0.3, -0.2, 0.25], **leak}]
    return doc


def test_constant_directed_leak_pushes_and_keeps_the_books():
    r = run(leaking_craft({"model": "constant", "rate": 0.01, "speed": 40.0,
                           "direction_B": [0.0, 0.6, 0.8]}))
    np.testing.assert_allclose(r["tank/main/mass"], M0 - 0.01 * r.time, rtol=1e-13)
    np.testing.assert_allclose(r["thruster/crack/thrust"], 0.4, rtol=1e-13)  # rate x speed
    for inside, exhaust in CLOSED_PAIRS:
        drift, _ = closed_system_drift(r, inside, exhaust)
        assert drift < 1e-9, (inside, drift)
    assert np.linalg.norm(r["hub/v_CN_N"][-1]) > 1e-3  # it pushed


def test_orifice_leak_follows_the_blowdown_pressure():
    cd, area = 0.61, 2e-6
    r = run(leaking_craft({"model": "orifice", "area": area, "discharge_coefficient": cd,
                           "direction_B": [1.0, 0.0, 0.0]}))
    p, rate = r["tank/main/pressure"], -r["thruster/crack/mass_rate"]
    np.testing.assert_allclose(rate, cd * area * np.sqrt(2 * RHO * p), rtol=1e-13)
    np.testing.assert_allclose(r["thruster/crack/thrust"], rate * np.sqrt(2 * p / RHO),
                               rtol=1e-12)
    # dm/dt = -Cd A sqrt(2 rho p0 Vg0 / (V - m/rho)): against an independent quadrature
    from scipy.integrate import solve_ivp
    row = build(leaking_craft({"model": "orifice", "area": area,
                               "direction_B": [1.0, 0.0, 0.0]})).tank[0].gas_parameters()
    sol = solve_ivp(lambda t, m: [-cd * area * math.sqrt(
        2 * RHO * pf.gas_state(pf.BLOWDOWN, row, m[0])[0])], (0.0, r.time[-1]), [M0],
        t_eval=r.time, rtol=1e-13, atol=1e-13, method="DOP853")
    np.testing.assert_allclose(r["tank/main/mass"], sol.y[0], rtol=0, atol=1e-9 * M0)
    for inside, exhaust in CLOSED_PAIRS:
        drift, _ = closed_system_drift(r, inside, exhaust)
        assert drift < 1e-9, (inside, drift)


def test_isotropic_leak_is_mass_loss_only():
    r = run(leaking_craft({"model": "orifice", "area": 2e-6, "isotropic": True}))
    assert np.all(r["thruster/crack/thrust"] == 0.0)
    assert r["tank/main/mass"][-1] < M0 - 0.5
    # no jet: what leaves carries only its own momentum (the local velocity of the vent)
    for inside, exhaust in CLOSED_PAIRS:
        drift, _ = closed_system_drift(r, inside, exhaust)
        assert drift < 1e-9, (inside, drift)


@pytest.mark.parametrize("leak, path, words", [
    ({"model": "constant", "rate": 0.01}, "leak[0].direction_B", "one of them"),
    ({"model": "constant", "isotropic": True}, "leak[0].rate", "required"),
    ({"model": "orifice", "isotropic": True, "rate": 1.0, "area": 1e-6}, "leak[0].rate",
     "only for"),
    ({"model": "constant", "rate": 0.01, "direction_B": [1, 0, 0]}, "leak[0].speed",
     "required"),
])
def test_leak_keys_are_checked(leak, path, words):
    from propdyn.scenarios.errors import ScenarioError
    from propdyn.scenarios.load import scenario_from_data
    with pytest.raises(ScenarioError) as info:
        scenario_from_data(leaking_craft(leak))
    found = {p.path: p.reason for p in info.value.problems}
    assert path in found and words in found[path], found


# ------------------------------------------------- a thruster's feed line leaking (issue 16)


def two_tank_line(leak: dict, valve: dict | None = None, pressures=(P0, P0),
                  densities=(RHO, RHO)) -> dict:
    """Two blow-down tanks feeding a thruster "main" 0.6 / 0.4 that never fires; its line
    leaks (`leak` without name, line and point)."""
    doc = leaking_craft({}, duration=200.0)
    doc["tank"] = [{"name": name, "model": "emptying", "mass": M0, "r_TB_B": r,
                    "radius": RADIUS, "density": rho,
                    "pressurisation": {"model": "blowdown", "pressure": p}}
                   for name, r, p, rho in zip(("a", "b"), ([0.1, 0.05, 0.2], [-0.2, 0.1, -0.1]),
                                              pressures, densities)]
    doc["thruster"] = [{"name": "main", "r_NB_B": [0.0, 0.0, -0.5], "exhaust_B": [0.0, 0.0, -1.0],
                        "thrust": 10.0, "isp": 220.0, "exit_radius": 0.02,
                        "feed": {"a": 0.6, "b": 0.4}}]
    doc["leak"] = [{"name": "crack", "line": "main", "r_LB_B": [0.3, -0.2, 0.25], **leak}]
    if valve is not None:
        doc["valve"] = [valve]
    return doc


DIRECTED = {"model": "constant", "rate": 0.01, "speed": 40.0, "direction_B": [0.0, 0.6, 0.8]}


def test_a_leaking_line_draws_from_its_thrusters_tanks_in_its_shares():
    r = run(two_tank_line(DIRECTED))
    np.testing.assert_allclose(r["tank/a/mass"], M0 - 0.6 * 0.01 * r.time, rtol=1e-13)
    np.testing.assert_allclose(r["tank/b/mass"], M0 - 0.4 * 0.01 * r.time, rtol=1e-13)
    np.testing.assert_allclose(r["thruster/crack/thrust"], 0.4, rtol=1e-13)
    assert np.all(r["thruster/main/thrust"] == 0.0)
    for inside, exhaust in CLOSED_PAIRS:
        drift, _ = closed_system_drift(r, inside, exhaust)
        assert drift < 1e-9, (inside, drift)


def test_a_leaking_line_follows_its_thrusters_valve():
    r = run(two_tank_line(DIRECTED, valve={"time": 100.0, "thruster": "main",
                                           "feed": {"b": 1.0}}))
    t = r.time
    np.testing.assert_allclose(r["tank/a/mass"], M0 - 0.006 * np.minimum(t, 100.0), rtol=1e-13)
    np.testing.assert_allclose(r["tank/b/mass"], M0 - 0.004 * np.minimum(t, 100.0)
                               - 0.01 * np.maximum(t - 100.0, 0.0), rtol=1e-13)
    valves = [e for e in r.stats.events if "valve" in e]
    assert len(valves) == 1 and "'main'" in valves[0], r.stats.events  # the user's switch only


def test_a_line_fed_by_one_tank_leaks_as_that_tank():
    line = two_tank_line(DIRECTED)
    line["thruster"][0]["feed"] = {"a": 1.0}
    tank = copy.deepcopy(line)
    tank["leak"][0].pop("line")
    tank["leak"][0]["tank"] = "a"
    r_line, r_tank = run(line), run(tank)
    for key in ("tank/a/mass", "tank/b/mass", "thruster/crack/thrust", "hub/r_BN_N",
                "hub/omega_BN_B", "conserved/angular_momentum_N"):
        np.testing.assert_array_equal(r_line[key], r_tank[key], err_msg=key)


def test_an_orifice_in_a_line_sees_the_share_weighted_feed_pressure():
    cd, area = 0.61, 2e-6
    r = run(two_tank_line({"model": "orifice", "area": area, "discharge_coefficient": cd,
                           "direction_B": [1.0, 0.0, 0.0]}, pressures=(2.4e6, 1.2e6)))
    p = 0.6 * r["tank/a/pressure"] + 0.4 * r["tank/b/pressure"]  # the line's feed pressure
    rate = -r["thruster/crack/mass_rate"]
    np.testing.assert_allclose(rate, cd * area * np.sqrt(2 * RHO * p), rtol=1e-12)
    np.testing.assert_allclose(r["thruster/crack/thrust"], rate * np.sqrt(2 * p / RHO),
                               rtol=1e-12)
    used_a, used_b = M0 - r["tank/a/mass"], M0 - r["tank/b/mass"]
    np.testing.assert_allclose(used_a * 0.4, used_b * 0.6, rtol=1e-12, atol=1e-15)
    assert used_a[-1] > 0.1
    for inside, exhaust in CLOSED_PAIRS:
        drift, _ = closed_system_drift(r, inside, exhaust)
        assert drift < 1e-9, (inside, drift)


@pytest.mark.parametrize("change, path, words", [
    (lambda d: d["leak"][0].update(tank="a"), "leak[0].tank", "one of them"),
    (lambda d: d["leak"][0].update(line="nozzle"), "leak[0].line", "no thruster named"),
    (lambda d: d["thruster"][0].update(feed_mode="mixture"), "leak[0].line", "give the leak "
                                                                           "the tank"),
    (lambda d: d["tank"][1].update(density=1200.0), "leak[0].line", "densities differ"),
])
def test_a_leaking_line_is_checked(change, path, words):
    from propdyn.scenarios.errors import ScenarioError
    from propdyn.scenarios.load import scenario_from_data
    doc = two_tank_line({"model": "orifice", "area": 1e-6, "direction_B": [1.0, 0.0, 0.0]})
    change(doc)
    with pytest.raises(ScenarioError) as info:
        scenario_from_data(doc)
    found = {p.path: p.reason for p in info.value.problems}
    assert path in found and words in found[path], found


@pytest.mark.parametrize("leak, fed", [
    ({"model": "orifice", "area": 2e-6, "direction_B": [0.0, 0.0, 1.0]}, True),
    ({"model": "constant", "rate": 0.01, "speed": 40.0, "direction_B": [0.0, 0.0, 1.0]}, None),
])
def test_an_orifice_leak_makes_the_model_pressure_fed(leak, fed):
    """An orifice's flow depends on the feed pressure: the model compiles the pressure-fed
    form of `dynamics` (and the tank-mass ODE of the events); a constant leak does not. The
    form said before compiling (the kernel-cache check, warm-up) is the one compiled."""
    from propdyn.engine.compile import compile_model, dynamics_forms

    scenario = build(leaking_craft(leak, duration=1.0))
    model = compile_model(scenario)
    assert model.kernel.kinds.pressure_fed is fed
    assert model.dynamics_forms == dynamics_forms(scenario) == [(True, True, False, False,
                                                                 bool(fed))]
