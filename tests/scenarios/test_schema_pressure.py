"""Scenario keys of pressure-fed propulsion (issue 16): [tank.pressurisation] and
[thruster.performance], each rule one case, with the field path and reason."""

from __future__ import annotations

import copy

import pytest

from propdyn.engine import pressure_formulas as pf
from propdyn.scenarios.errors import ScenarioError
from propdyn.scenarios.load import scenario_from_data


def blowdown_doc() -> dict:
    """A 40 l emptying tank (radius from the volume), monopropellant at 2.4 MPa."""
    radius = (0.040 * 3 / (4 * 3.141592653589793)) ** (1 / 3)
    return {
        "format": 1, "name": "bd", "simulation": {"duration": 10.0},
        "environment": {"central_body": "none"},
        "hub": {"mass": 100.0, "inertia_Bc_B": [[10.0, 0, 0], [0, 10.0, 0], [0, 0, 10.0]]},
        "tank": [{"name": "main", "model": "emptying", "mass": 30.0, "r_TB_B": [0, 0, 0],
                  "radius": radius, "density": 1000.0,
                  "pressurisation": {"model": "blowdown", "pressure": 2.4e6}}],
        "thruster": [{"name": "t", "r_NB_B": [0, 0, -0.5], "exhaust_B": [0, 0, -1],
                      "thrust": 1.0, "isp": 220.0, "exit_radius": 0.01, "feed": {"main": 1.0},
                      "performance": {"model": "table", "pressure": [0.5e6, 2.5e6],
                                      "thrust": [0.4, 1.1], "isp": [212.0, 224.0]}}],
    }


def problems(doc) -> dict[str, str]:
    with pytest.raises(ScenarioError) as info:
        scenario_from_data(doc)
    return {p.path: p.reason for p in info.value.problems}


def test_valid_blowdown_and_its_gas_row():
    s = scenario_from_data(blowdown_doc())
    tank = s.tank[0]
    row = tank.gas_parameters()
    assert row[pf.GAS_VOLUME] == pytest.approx(0.040, rel=1e-12)  # from the sphere
    assert row[pf.GAS_DENSITY] == 1000.0  # from the tank
    assert row[pf.GAS_INITIAL_ULLAGE] == pytest.approx(0.010, rel=1e-12)
    low, high = tank.pressure_range()
    assert high == 2.4e6 and low == pytest.approx(2.4e6 * 0.010 / 0.040)
    assert s.thruster[0].performance.model == "table"


def test_defaults_keep_todays_behaviour():
    doc = blowdown_doc()
    del doc["tank"][0]["pressurisation"], doc["thruster"][0]["performance"]
    s = scenario_from_data(doc)
    assert s.tank[0].pressurisation.model == "regulated"
    assert s.tank[0].pressurisation.pressure is None
    assert s.thruster[0].performance.model == "constant"


def _with(mutate):
    doc = blowdown_doc()
    mutate(doc)
    return doc


def _gas(**kw):
    return lambda d: d["tank"][0]["pressurisation"].update(kw)


def _perf(**kw):
    return lambda d: d["thruster"][0]["performance"].update(kw)


def _regulated_tank(d):
    d["tank"][0]["pressurisation"] = {"model": "regulated"}


def _constant_density(d):
    t = d["tank"][0]
    del t["radius"]
    t["model"] = "constant_density"


INVALID = [
    ("overfull", _gas(volume=0.02), "tank[0].pressurisation", "no room for gas"),
    ("no volume", _constant_density, "tank[0].pressurisation.volume", "no fixed volume"),
    ("exponent", _gas(polytropic_exponent=2.0), "tank[0].pressurisation.polytropic_exponent",
     "at most"),
    ("blowdown without pressure", lambda d: d["tank"][0]["pressurisation"].pop("pressure"),
     "tank[0].pressurisation.pressure", "required"),
    ("bottle below set", lambda d: d["tank"][0].update(pressurisation={
        "model": "regulated_then_blowdown", "pressure": 2e6, "bottle_volume": 0.001,
        "bottle_pressure": 1e6}), "tank[0].pressurisation."
     "bottle_pressure", "must exceed"),
    ("unknown model", _gas(model="pumped"), "tank[0].pressurisation.model", ""),
    ("table too short", _perf(pressure=[0.7e6, 2.5e6]), "thruster[0].performance.pressure",
     "extrapolate = true"),
    ("table lengths", _perf(isp=[200.0, 210.0, 220.0]), "thruster[0].performance.isp",
     "one value per pressure"),
    ("table not ascending", _perf(pressure=[2.5e6, 0.5e6]),
     "thruster[0].performance.pressure", "increase"),
    ("extrapolated thrust negative", _perf(pressure=[2.0e6, 2.5e6], thrust=[0.1, 1.0],
                                           extrapolate=True),
     "thruster[0].performance", "must be positive"),
    ("feed without pressure", _regulated_tank, "thruster[0].performance", "state none"),
    ("polynomial negative", lambda d: d["thruster"][0].update(performance={
        "model": "polynomial", "thrust_coefficients": [-5.0, 0.001],
        "isp_coefficients": [220.0]}), "thruster[0].performance", "must be positive"),
    ("too many coefficients", lambda d: d["thruster"][0].update(performance={
        "model": "polynomial", "thrust_coefficients": [1.0] * 17, "isp_coefficients": [220.0]}),
     "thruster[0].performance.thrust_coefficients", "at most 16"),
]


@pytest.mark.parametrize("mutate, path, words", [c[1:] for c in INVALID],
                         ids=[c[0] for c in INVALID])
def test_invalid_pressure_keys_name_the_field(mutate, path, words):
    found = problems(_with(mutate))
    assert path in found, found
    assert words in found[path]


def test_extrapolation_and_polynomial_accepted():
    scenario_from_data(_with(_perf(pressure=[0.7e6, 2.5e6], extrapolate=True)))
    s = scenario_from_data(_with(lambda d: d["thruster"][0].update(performance={
        "model": "polynomial", "thrust_coefficients": [0.1, 4e-4],
        "isp_coefficients": [210.0, 5e-3]})))
    c, k = s.thruster[0].performance.coefficients()
    assert len(c) == len(k) == 16 and c[:2] == [0.1, 4e-4] and k[2:] == [0.0] * 14
    s = scenario_from_data(_with(lambda d: d["tank"][0].update(pressurisation={
        "model": "regulated_then_blowdown", "pressure": 2.4e6, "bottle_volume": 0.002,
        "bottle_pressure": 20e6, "bottle_temperature_K": 300.0})))
    assert 0.0 < pf.lockup_mass(s.tank[0].gas_parameters()) < 30.0
