"""The scenario schema: every rule of physical sense and consistency, one case each."""

from __future__ import annotations

import copy
import math

import pytest

from propdyn.scenarios.errors import ScenarioError
from propdyn.scenarios.load import scenario_from_data
from propdyn.scenarios.schema import (
    ByName,
    Scenario,
    field_value,
    format_field_path,
    parse_field_path,
    scenario_json_schema,
)

S2 = math.sqrt(0.5)


def full_scenario() -> dict:
    """A valid scenario using every section: five tank models, both thruster models."""
    return {
        "format": 1,
        "name": "everything",
        "description": "one of each",
        "simulation": {"duration": 100.0, "output_interval": 0.5, "integrator": "dop853",
                       "rtol": 1e-10, "atol": 1e-12, "mass_model": "full"},
        "environment": {"central_body": "earth"},
        "initial": {
            "orbit": {"a": 7000e3, "e": 0.001, "i_deg": 28.5, "raan_deg": 0.0,
                      "argp_deg": 0.0, "nu_deg": 0.0},
            "attitude": {"sigma_BN": [0.1, 0.0, 0.0], "omega_BN_B": [0.0, 0.01, 0.0]},
        },
        "hub": {"mass": 800.0, "r_BcB_B": [0.0, 0.0, 0.1],
                "inertia_Bc_B": [[400.0, 1.0, 0.0], [1.0, 350.0, 0.0], [0.0, 0.0, 300.0]]},
        "tank": [
            {"name": "cv", "model": "constant_volume", "mass": 40.0, "r_TB_B": [0.5, 0, 0],
             "radius": 0.4},
            {"name": "cd", "model": "constant_density", "mass": 30.0, "r_TB_B": [-0.5, 0, 0],
             "density": 1000.0},
            {"name": "em", "model": "emptying", "mass": 50.0, "r_TB_B": [0, 0.5, 0],
             "dcm_TB": [[1, 0, 0], [0, 0, 1], [0, -1, 0]], "radius": 0.3, "density": 1000.0},
            {"name": "ub", "model": "uniform_burn", "mass": 20.0, "r_TB_B": [0, -0.5, 0],
             "radius": 0.2, "half_height": 0.3},
            {"name": "cb", "model": "centrifugal_burn", "mass": 60.0, "r_TB_B": [0, 0, -0.5],
             "radius": 0.25, "half_height": 0.4, "density": 1200.0},
        ],
        "thruster": [
            {"name": "main", "r_NB_B": [0, 0, -1.0], "exhaust_B": [0, 0, -1.0],
             "thrust": 400.0, "isp": 230.0, "exit_radius": 0.05,
             "feed": {"cv": 0.5, "cb": 0.5}},
            {"name": "acs", "r_NB_B": [1.0, 0, 0], "exhaust_B": [S2, S2, 0.0], "thrust": 5.0,
             "isp": 200.0, "exit_radius": 0.01, "model": "ramping", "ramp_time": 0.05,
             "feed": {"em": 1.0}},
        ],
        "burn": [
            {"thruster": "main", "start": 10.0, "duration": 20.0, "throttle": 0.8},
            {"thruster": "main", "start": 30.0, "duration": 5.0},
            {"thruster": "acs", "start": 40.0, "duration": 1.0, "attitude": "velocity"},
        ],
        "valve": [{"time": 25.0, "thruster": "main", "feed": {"ub": 0.25, "cd": 0.75}}],
        "pendulum": [
            {"name": "p1", "mass": 10.0, "length": 0.3, "r_TB_B": [0.1, 0.1, 0.1],
             "p1_B": [S2, 0.0, S2], "p2_B": [0.0, 1.0, 0.0], "p3_B": [-S2, 0.0, S2],
             "damping": [[1.0, 0.1, 0.0], [0.1, 1.0, 0.0], [0.0, 0.0, 0.0]], "tank": "cv"},
        ],
        "control": {"period": 0.5, "K": 3.5, "P": 30.0, "reference": "inertial",
                    "thrusters": ["acs"], "max_torque": 2.0},
        "montecarlo": {"runs": 10, "seed": 7, "dispersion": [
            {"field": "initial.attitude.omega_BN_B", "distribution": "normal", "sigma": 0.01,
             "limit": 3.0},
            {"field": "tank[cv].mass", "distribution": "uniform", "low": 30.0, "high": 45.0},
        ]},
    }


def problems_of(doc: dict) -> list:
    with pytest.raises(ScenarioError) as caught:
        scenario_from_data(doc, "case.toml")
    return caught.value.problems


def assert_problem(doc: dict, path: str, words: str) -> None:
    found = problems_of(doc)
    matching = [p for p in found if p.path == path]
    assert matching, f"no problem at {path!r}; got {found}"
    assert any(words in p.reason for p in matching), f"{words!r} not in {matching}"


def test_the_full_scenario_is_valid():
    s = scenario_from_data(full_scenario())
    assert [t.model for t in s.tank] == ["constant_volume", "constant_density", "emptying",
                                         "uniform_burn", "centrifugal_burn"]
    assert s.thruster[1].ramp_time == 0.05 and s.thruster[0].model == "impulsive"
    assert s.simulation.duration == 100.0 and s.hub.inertia_Bc_B[0][1] == 1.0
    assert s.initial.orbit.uses_elements and s.initial.attitude.sigma_BN == (0.1, 0.0, 0.0)
    assert s.pendulum[0].tank == "cv" and s.valve[0].feed == {"ub": 0.25, "cd": 0.75}


def test_defaults_follow_the_contract():
    doc = full_scenario()
    for key in ("environment", "initial", "tank", "thruster", "burn", "valve", "pendulum",
                "control", "montecarlo"):
        del doc[key]
    s = scenario_from_data(doc)
    assert s.environment.central_body == "none" and s.environment.mu is None
    assert s.initial.orbit is None and s.initial.attitude.omega_BN_B == (0.0, 0.0, 0.0)
    assert s.tank == [] and s.control is None and s.montecarlo is None
    assert s.burn == [] and s.valve == [] and s.pendulum == [] and s.thruster == []


def test_earth_fixes_mu_and_radius_and_mu_can_be_overridden():
    s = scenario_from_data(full_scenario())
    assert s.environment.mu == 3.986004418e14 and s.environment.radius == 6378137.0
    assert s.environment.j2 == 0.0
    doc = full_scenario()
    doc["environment"] = {"central_body": "earth", "mu": 3.9e14, "j2": 1.08262668e-3}
    env = scenario_from_data(doc).environment
    assert env.mu == 3.9e14 and env.j2 == 1.08262668e-3 and env.radius == 6378137.0


def test_vectors_are_float_tuples_and_scalar_P_is_stored_per_axis():
    s = scenario_from_data(full_scenario())
    assert s.control.P == (30.0, 30.0, 30.0)
    assert all(isinstance(c, float) for c in s.tank[0].r_TB_B)
    assert isinstance(s.hub.inertia_Bc_B, tuple) and s.tank[2].dcm_TB[1] == (0.0, 0.0, 1.0)


def test_a_dumped_scenario_validates_to_the_same_scenario():
    s = scenario_from_data(full_scenario())
    assert Scenario.model_validate(s.model_dump(exclude_none=True)) == s


def test_full_mass_and_max_mass_flow():
    s = scenario_from_data(full_scenario())
    assert s.tank[2].full_mass == pytest.approx(1000.0 * 4 / 3 * math.pi * 0.3**3)
    assert s.tank[4].full_mass == pytest.approx(1200.0 * math.pi * 0.25**2 * 0.8)
    assert s.thruster[0].max_mass_flow == pytest.approx(400.0 / (230.0 * 9.80665))
    assert s.burn[0].end == 30.0


def test_every_problem_is_reported_at_once():
    doc = full_scenario()
    doc["hub"]["mass"] = -1.0
    doc["tank"][0]["radius"] = 0.0
    doc["thruster"][1]["exhaust_B"] = [1.0, 1.0, 0.0]
    doc["simulation"]["integrator"] = "euler"
    paths = {p.path for p in problems_of(doc)}
    assert {"hub.mass", "tank[0].radius", "thruster[1].exhaust_B",
            "simulation.integrator"} <= paths


def _set(path: str, value):
    def mutate(doc: dict) -> None:
        *parents, last = parse_field_path(path)
        node = doc
        for step in parents:
            node = node[step]
        node[last] = value
    return mutate


def _delete(path: str):
    def mutate(doc: dict) -> None:
        *parents, last = parse_field_path(path)
        node = doc
        for step in parents:
            node = node[step]
        del node[last]
    return mutate


def _both(*mutations):
    def mutate(doc: dict) -> None:
        for m in mutations:
            m(doc)
    return mutate


INVALID = [
    # unknown keys and types
    ("unknown top-level key", _set("colour", "red"), "colour", "unknown key"),
    ("unknown tank key", _set("tank[1].colour", 1), "tank[1].colour", "unknown key"),
    ("extra geometry", _set("tank[0].half_height", 0.5), "tank[0].half_height", "unknown key"),
    ("density on uniform burn", _set("tank[3].density", 1.0), "tank[3].density", "unknown"),
    ("missing geometry", _delete("tank[2].radius"), "tank[2].radius", "required"),
    ("missing density", _delete("tank[4].density"), "tank[4].density", "required"),
    ("unknown tank model", _set("tank[0].model", "balloon"), "tank[0].model", "unknown model"),
    ("missing tank model", _delete("tank[0].model"), "tank[0].model", "required"),
    ("string for a number", _set("hub.mass", "800"), "hub.mass", "expected a number"),
    ("bool for a number", _set("hub.mass", True), "hub.mass", "expected a number"),
    ("nan", _set("hub.mass", float("nan")), "hub.mass", "finite"),
    ("short vector", _set("hub.r_BcB_B", [0.0, 0.0]), "hub.r_BcB_B", "3 numbers"),
    ("long vector", _set("tank[0].r_TB_B", [0, 0, 0, 0]), "tank[0].r_TB_B", "3 numbers"),
    ("vector element", _set("tank[0].r_TB_B", [0, "x", 0]), "tank[0].r_TB_B[1]", "number"),
    ("2x2 matrix", _set("hub.inertia_Bc_B", [[1, 0], [0, 1]]), "hub.inertia_Bc_B", "3x3"),
    ("table for array", _set("tank", {"name": "x"}), "tank", "expected an array"),
    ("bad name", _set("tank[0].name", "main tank"), "tank[0].name", "letters, digits"),
    ("format 2", _set("format", 2), "format", "unsupported format"),
    ("no format", _delete("format"), "format", "required"),
    ("float format", _set("format", 1.0), "format", "integer"),
    # positive quantities
    ("negative tank mass", _set("tank[1].mass", -1.0), "tank[1].mass", "greater than 0"),
    ("zero radius", _set("tank[0].radius", 0.0), "tank[0].radius", "greater than 0"),
    ("negative thrust", _set("thruster[0].thrust", -4.0), "thruster[0].thrust", "greater"),
    ("zero isp", _set("thruster[0].isp", 0), "thruster[0].isp", "greater than 0"),
    ("zero duration", _set("simulation.duration", 0.0), "simulation.duration", "greater"),
    ("zero output", _set("simulation.output_interval", 0), "simulation.output_interval",
     "greater"),
    ("zero rtol", _set("simulation.rtol", 0.0), "simulation.rtol", "greater than 0"),
    ("negative pendulum length", _set("pendulum[0].length", -0.3), "pendulum[0].length",
     "greater"),
    # enumerations
    ("integrator", _set("simulation.integrator", "euler"), "simulation.integrator", "one of"),
    ("mass model", _set("simulation.mass_model", "none"), "simulation.mass_model", "one of"),
    ("rk4 without step", _set("simulation.integrator", "rk4"), "simulation.step", "rk4"),
    ("central body", _set("environment.central_body", "pluto"), "environment.central_body",
     "one of"),
    # hub inertia
    ("asymmetric inertia", _set("hub.inertia_Bc_B[0][1]", 2.0), "hub.inertia_Bc_B",
     "symmetric"),
    ("indefinite inertia", _set("hub.inertia_Bc_B[2][2]", -300.0), "hub.inertia_Bc_B",
     "positive-definite"),
    ("triangle inequality", _set("hub.inertia_Bc_B", [[100, 0, 0], [0, 100, 0], [0, 0, 300]]),
     "hub.inertia_Bc_B", "triangle inequality"),
    # unit vectors and frames
    ("non-unit exhaust", _set("thruster[0].exhaust_B", [0, 0, -1.001]), "thruster[0].exhaust_B",
     "unit vector"),
    ("non-unit p1", _set("pendulum[0].p1_B", [1.0, 0.0, 1.0]), "pendulum[0].p1_B", "unit"),
    ("frame not orthogonal", _set("pendulum[0].p2_B", [S2, S2, 0.0]), "pendulum[0].p2_B",
     "perpendicular"),
    ("left-handed frame", _set("pendulum[0].p3_B", [S2, 0.0, -S2]), "pendulum[0].p3_B",
     "right-handed"),
    ("dcm not orthonormal", _set("tank[2].dcm_TB", [[1, 0, 0], [0, 1, 0], [0, 0.1, 1]]),
     "tank[2].dcm_TB", "orthonormal"),
    ("dcm reflection", _set("tank[2].dcm_TB", [[1, 0, 0], [0, 1, 0], [0, 0, -1]]),
     "tank[2].dcm_TB", "determinant"),
    # damping
    ("asymmetric damping", _set("pendulum[0].damping[0][1]", 0.5), "pendulum[0].damping",
     "symmetric"),
    ("damping not PSD", _set("pendulum[0].damping", [[1, 0, 0], [0, -1, 0], [0, 0, 0]]),
     "pendulum[0].damping", "semi-definite"),
    # fill
    ("emptying overfilled", _set("tank[2].mass", 200.0), "tank[2].mass", "exceeds the full"),
    ("centrifugal overfilled", _set("tank[4].mass", 200.0), "tank[4].mass", "exceeds the full"),
    # feeds: columns of [A]
    ("feed does not sum to 1", _set("thruster[0].feed", {"cv": 0.5, "cb": 0.4}),
     "thruster[0].feed", "sum to 1"),
    ("share above 1", _set("thruster[0].feed", {"cv": 1.5, "cb": -0.5}), "thruster[0].feed.cv",
     "at most 1"),
    ("empty feed", _set("thruster[0].feed", {}), "thruster[0].feed", "at least one tank"),
    ("feed names no tank", _set("thruster[1].feed", {"nope": 1.0}), "thruster[1].feed.nope",
     "no tank named"),
    ("valve feed names no tank", _set("valve[0].feed", {"nope": 1.0}), "valve[0].feed.nope",
     "no tank named"),
    # names
    ("duplicate tank", _set("tank[1].name", "cv"), "tank[1].name", "duplicate"),
    ("duplicate thruster", _set("thruster[1].name", "main"), "thruster[1].name", "duplicate"),
    # thruster models
    ("ramping without ramp_time", _delete("thruster[1].ramp_time"), "thruster[1].ramp_time",
     "required"),
    ("impulsive with ramp_time", _set("thruster[0].ramp_time", 0.1), "thruster[0].ramp_time",
     "only for"),
    ("zero ramp time", _set("thruster[1].ramp_time", 0.0), "thruster[1].ramp_time", "greater"),
    # burns
    ("burn of unknown thruster", _set("burn[0].thruster", "nope"), "burn[0].thruster",
     "no thruster named"),
    ("negative start", _set("burn[0].start", -1.0), "burn[0].start", "at least 0"),
    ("overlapping burns", _set("burn[1].start", 29.0), "burn[1].start", "overlaps burn[0]"),
    ("zero throttle", _set("burn[0].throttle", 0.0), "burn[0].throttle", "greater than 0"),
    ("throttle above 1", _set("burn[0].throttle", 1.2), "burn[0].throttle", "at most 1"),
    ("attitude and direction", _set("burn[2].direction_N", [1.0, 0.0, 0.0]),
     "burn[2].direction_N", "not both"),
    ("non-unit burn direction", _set("burn[0].direction_N", [2.0, 0.0, 0.0]),
     "burn[0].direction_N", "unit vector"),
    ("unknown burn attitude", _set("burn[0].attitude", "sun"), "burn[0].attitude", "one of"),
    ("velocity burn without orbit", _both(_delete("initial.orbit"), _delete("environment")),
     "burn[2].attitude", "initial.orbit"),
    # valves
    ("valve of unknown thruster", _set("valve[0].thruster", "nope"), "valve[0].thruster",
     "no thruster"),
    ("valve after the end", _set("valve[0].time", 101.0), "valve[0].time", "after the end"),
    # pendulum
    ("pendulum of unknown tank", _set("pendulum[0].tank", "nope"), "pendulum[0].tank",
     "no tank named"),
    # orbit and environment
    ("orbit mixes forms", _set("initial.orbit.r_BN_N", [7e6, 0, 0]), "initial.orbit.r_BN_N",
     "not both"),
    ("orbit incomplete", _delete("initial.orbit.e"), "initial.orbit.e", "required"),
    ("empty orbit", _set("initial.orbit", {}), "initial.orbit", "classical elements"),
    ("cartesian orbit incomplete", _set("initial.orbit", {"r_BN_N": [7e6, 0, 0]}),
     "initial.orbit.v_BN_N", "required"),
    ("hyperbolic orbit", _set("initial.orbit.e", 1.2), "initial.orbit.e", "less than 1"),
    ("orbit inside the earth", _set("initial.orbit.a", 6000e3), "initial.orbit.a", "inside"),
    ("orbit in free space", _set("environment.central_body", "none"), "initial.orbit",
     "central body"),
    ("mu in free space", _both(_delete("initial.orbit"), _set("environment",
                                                              {"mu": 1e14})),
     "environment.mu", "free space"),
    # control
    ("control names unknown thruster", _set("control.thrusters", ["acs", "nope"]),
     "control.thrusters[1]", "no thruster named"),
    ("control lists a thruster twice", _set("control.thrusters", ["acs", "acs"]),
     "control.thrusters[1]", "twice"),
    ("zero K", _set("control.K", 0.0), "control.K", "greater than 0"),
    ("negative P", _set("control.P", [1.0, -1.0, 1.0]), "control.P[1]", "greater than 0"),
    ("zero period", _set("control.period", 0.0), "control.period", "greater than 0"),
    ("unknown law", _set("control.law", "pid"), "control.law", "one of"),
    ("spin without rate", _set("control.reference", "spin"), "control.omega_RN_N", "required"),
    ("sigma_RN for nadir", _both(_set("control.reference", "nadir"),
                                 _set("control.sigma_RN", [0.1, 0, 0])),
     "control.sigma_RN", "not used"),
    # montecarlo
    ("zero runs", _set("montecarlo.runs", 0), "montecarlo.runs", "at least 1"),
    ("unknown dispersed field", _set("montecarlo.dispersion[0].field", "hub.colour"),
     "montecarlo.dispersion[0].field", "not a field"),
    ("dispersed string", _set("montecarlo.dispersion[0].field", "simulation.integrator"),
     "montecarlo.dispersion[0].field", "not a number"),
    ("unknown distribution", _set("montecarlo.dispersion[0].distribution", "cauchy"),
     "montecarlo.dispersion[0].distribution", "unknown distribution"),
    ("low above high", _set("montecarlo.dispersion[1].low", 50.0), "montecarlo.dispersion[1].high",
     "greater than low"),
    ("vector sigma for a scalar", _both(_set("montecarlo.dispersion[0].field", "hub.mass"),
                                        _set("montecarlo.dispersion[0].sigma", [1, 1, 1])),
     "montecarlo.dispersion[0].sigma", "scalar"),
    ("limit on uniform", _set("montecarlo.dispersion[1].limit", 3.0),
     "montecarlo.dispersion[1].limit", "unknown key"),
]


@pytest.mark.parametrize("mutate, path, words", [c[1:] for c in INVALID],
                         ids=[c[0] for c in INVALID])
def test_invalid_scenario_names_the_field(mutate, path, words):
    doc = full_scenario()
    mutate(doc)
    assert_problem(doc, path, words)


def test_reasons_use_no_pydantic_jargon():
    for _, mutate, _, _ in INVALID:
        doc = full_scenario()
        mutate(doc)
        for problem in problems_of(doc):
            for jargon in ("Input should", "Value error", "Extra inputs", "pydantic",
                           "constant_volume.", "function-"):
                assert jargon not in problem.reason and jargon not in problem.path


VALID_VARIANTS = [
    ("burns may touch", _set("burn[1].start", 30.0)),
    ("full emptying tank", _set("tank[2].mass", 1000.0 * 4 / 3 * math.pi * 0.3**3)),
    ("flat-plate inertia", _set("hub.inertia_Bc_B", [[100, 0, 0], [0, 200, 0], [0, 0, 300]])),
    ("cartesian orbit", _set("initial.orbit", {"r_BN_N": [7e6, 0, 0],
                                               "v_BN_N": [0, 7.5e3, 0]})),
    ("P per axis", _set("control.P", [10.0, 20.0, 30.0])),
    ("spin reference", _both(_set("control.reference", "spin"),
                             _set("control.omega_RN_N", [0, 0, 0.1]))),
    ("ideal control torque", _set("control.thrusters", [])),
    ("rk4 with step", _both(_set("simulation.integrator", "rk4"), _set("simulation.step", 0.1))),
    ("quasi-static", _set("simulation.mass_model", "quasi-static")),
    ("unit vector within 1e-6", _set("thruster[0].exhaust_B", [0, 0, -1.0000009])),
    ("feed shares summing to 1", _set("thruster[0].feed", {"cv": 0.1, "cb": 0.2, "ub": 0.7})),
    ("dispersion by index", _set("montecarlo.dispersion[1].field", "tank[0].r_TB_B")),
    ("uniform vector bounds", _both(_set("montecarlo.dispersion[1].field", "tank[0].r_TB_B"),
                                    _set("montecarlo.dispersion[1].low", [0.4, -0.1, -0.1]),
                                    _set("montecarlo.dispersion[1].high", [0.6, 0.1, 0.1]))),
    ("direction burn", _both(_delete("burn[2].attitude"),
                             _set("burn[2].direction_N", [0.0, 1.0, 0.0]))),
    ("moon", _set("environment.central_body", "moon")),
]


@pytest.mark.parametrize("mutate", [c[1] for c in VALID_VARIANTS],
                         ids=[c[0] for c in VALID_VARIANTS])
def test_valid_variants(mutate):
    doc = full_scenario()
    mutate(doc)
    scenario_from_data(doc)


def test_ramp_down_belongs_to_its_burn():
    doc = full_scenario()
    doc["burn"].append({"thruster": "acs", "start": 41.02, "duration": 1.0})
    assert_problem(doc, "burn[3].start", "overlaps burn[2]")
    doc["burn"][3]["start"] = 41.05
    scenario_from_data(doc)


def test_field_paths():
    assert parse_field_path("tank[main].r_TB_B[2]") == ("tank", ByName("main"), "r_TB_B", 2)
    assert format_field_path(("tank", 0, "feed", "cv")) == "tank[0].feed.cv"
    assert format_field_path(parse_field_path("hub.inertia_Bc_B[0][1]")) == \
        "hub.inertia_Bc_B[0][1]"
    with pytest.raises(ValueError):
        parse_field_path("tank[0]..mass")
    s = scenario_from_data(full_scenario())
    assert field_value(s, "tank[cb].mass") == 60.0
    assert field_value(s, "initial.attitude.omega_BN_B") == (0.0, 0.01, 0.0)
    with pytest.raises(LookupError):
        field_value(s, "tank[9].mass")


def test_json_schema_covers_the_format():
    schema = scenario_json_schema()
    assert schema["$schema"].startswith("https://json-schema.org/")
    assert schema["additionalProperties"] is False
    assert set(schema["required"]) == {"format", "name", "simulation", "hub"}
    for key in ("tank", "thruster", "burn", "valve", "pendulum", "control", "montecarlo"):
        assert key in schema["properties"]
    assert {"ConstantVolumeTank", "CentrifugalBurnTank", "Thruster"} <= set(schema["$defs"])
    assert all(d.get("additionalProperties") is False for d in schema["$defs"].values()
               if d.get("type") == "object")


def test_the_model_is_immutable():
    s = scenario_from_data(full_scenario())
    with pytest.raises(Exception):
        s.hub.mass = 1.0  # type: ignore[misc]
    assert copy.deepcopy(s) == s


def test_burns_that_fit_up_to_rounding_are_accepted():
    doc = full_scenario()
    del doc["valve"], doc["montecarlo"]
    doc["simulation"]["duration"] = 0.3
    doc["burn"] = [{"thruster": "main", "start": 0.1, "duration": 0.2}]  # ends at 0.3 + 4e-17
    scenario_from_data(doc)
    doc["simulation"]["duration"] = 1.0
    doc["burn"].append({"thruster": "main", "start": 0.3, "duration": 0.5})  # touches it
    scenario_from_data(doc)
