"""The guidance-and-control built-ins: `detumble` and `leo-to-geo` (issue 4, proofs 3 and 4)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import leo_to_geo_design
from propdyn.engine.simulate import compile_model, simulate
from propdyn.scenarios.load import builtin_path, load_scenario, scenario_from_data

GEO_A = 42164e3


def run_builtin(name, overrides=()):
    loaded = load_scenario(name, list(overrides))
    result = simulate(compile_model(loaded.scenario, source=loaded.source))
    assert result.status == "complete", result.message
    return result


def builtin_data(name):
    return tomllib.loads(builtin_path(name).read_text())


# ------------------------------------------------------------------------------- detumble

def test_detumble_builtin_reaches_inertial_hold():
    r = run_builtin("detumble")
    s = r.summary
    w = np.linalg.norm(r["hub/omega_BN_B"], axis=1)
    assert w[0] == pytest.approx(math.sqrt(0.1**2 + 0.05**2 + 0.08**2))
    t_below = r.time[np.argmax(w < math.radians(0.1))]
    assert s["detumble_time"] <= t_below and s["detumble_time"] > t_below - 0.25
    assert s["final_angle_to_reference_deg"] < 1e-6
    assert 0.0 < s["propellant_used"] < 0.5
    assert s["propellant_used_control_thrusters"] == pytest.approx(s["propellant_used"], rel=1e-12)
    assert s["rel_error_closed_angular_momentum"] < 1e-12
    assert s["rel_error_closed_linear_momentum"] < 1e-12
    data = builtin_data("detumble")
    assert len(data["control"]["thrusters"]) >= 8 and data["tank"]


def test_detumble_quasi_static_difference_is_reported():
    full = run_builtin("detumble").summary
    quasi = run_builtin("detumble", ["simulation.mass_model=quasi-static"]).summary
    lines = [f"{key:18s} full {full[key]:.9g}  quasi-static {quasi[key]:.9g}  "
             f"difference {quasi[key] - full[key]:+.3e}"
             for key in ("detumble_time", "propellant_used")]
    print("\ndetumble, full vs quasi-static mass model:\n  " + "\n  ".join(lines))
    assert quasi["detumble_time"] != full["detumble_time"]
    assert abs(quasi["detumble_time"] - full["detumble_time"]) < 0.1
    assert abs(quasi["propellant_used"] / full["propellant_used"] - 1.0) < 1e-2


# ----------------------------------------------------------------------------- leo-to-geo

def test_leo_to_geo_burns_are_the_computed_design():
    """The TOML's burns and initial orbit are the point-mass design (rounded as written)."""
    d = leo_to_geo_design.design()
    data = builtin_data("leo-to-geo")
    burn1, burn2 = data["burn"]
    assert burn1["start"] == 0.0 and burn1["attitude"] == "velocity"
    assert burn1["duration"] == pytest.approx(d.burn1_duration, abs=5e-4)
    assert burn2["start"] == pytest.approx(d.burn2_start, abs=5e-4)
    assert burn2["duration"] == pytest.approx(d.burn2_duration, abs=5e-4)
    np.testing.assert_allclose(burn2["direction_N"], d.burn2_direction_N, atol=1e-9)
    orbit = data["initial"]["orbit"]
    assert orbit["nu_deg"] == pytest.approx(d.nu0_deg, abs=5e-7)
    assert orbit["raan_deg"] == pytest.approx(math.degrees(leo_to_geo_design.RAAN))
    assert abs(d.final_a / GEO_A - 1) < 1e-4 and d.final_e < 1e-3 and d.final_i_deg < 0.01
    assert d.burn1_duration > d.burn1_tsiolkovsky  # the finite-burn loss of burn 1


def check_transfer(s: dict, main_tolerance: float) -> None:
    assert abs(s["final_a"] / GEO_A - 1.0) < 0.005
    assert s["final_e"] < 0.005
    assert s["final_i_deg"] < 0.5
    for i in (0, 1):  # Tsiolkovsky of the main engine with its own int T/m dt
        assert s[f"burn_{i}_propellant"] == pytest.approx(s[f"burn_{i}_tsiolkovsky_propellant"],
                                                          rel=main_tolerance)
    assert s["finite_burn_loss"] > 0.0
    assert s["delta_v_burns"] == pytest.approx(s["impulsive_delta_v"] + s["finite_burn_loss"])
    assert s["impulsive_delta_v_optimal_split"] < s["impulsive_delta_v"]
    assert s["burn_1_plane_change_deg"] == pytest.approx(28.5, abs=0.5)


@pytest.mark.slow
def test_leo_to_geo_builtin_ends_near_geo():
    r = run_builtin("leo-to-geo")
    s = r.summary
    check_transfer(s, main_tolerance=1e-6)
    # the ACS fires during the burns too: an exact bracket for the main engine's propellant,
    # (m0 - A)(1 - exp(-dv/c)) <= P <= m0 (1 - exp(-dv/c)), A the ACS propellant of the burn
    for i in (0, 1):
        acs = s[f"burn_{i}_propellant_all_thrusters"] - s[f"burn_{i}_propellant"]
        upper = s[f"burn_{i}_tsiolkovsky_propellant"]
        lower = upper * (1 - acs / s[f"burn_{i}_start_mass"])
        assert lower - 1e-9 <= s[f"burn_{i}_propellant"] <= upper + 1e-9
    acs_total = s["propellant_used_control_thrusters"]
    assert 0.0 < acs_total < 5.0
    assert s["propellant_used"] == pytest.approx(acs_total + s["propellant_used_other_thrusters"])
    assert s["impulsive_propellant"] < s["propellant_used_burns"]
    print(f"\nleo-to-geo: a {s['final_a'] / 1e3:.3f} km, e {s['final_e']:.2e}, "
          f"i {s['final_i_deg']:.4f} deg; dv {s['delta_v_burns']:.3f} m/s vs impulsive "
          f"{s['impulsive_delta_v']:.3f} (loss {s['finite_burn_loss']:.3f}); ACS {acs_total:.4f} kg")


@pytest.mark.slow
def test_leo_to_geo_with_prescribed_attitude_matches_the_design():
    """Orbit-only study: no [control], the burns' pointing is prescribed; nothing but the main
    engine fires, so Tsiolkovsky holds to the integration accuracy, and the point-mass design
    is reproduced (the remaining difference: C is a few cm off B, the ramps are identical)."""
    data = builtin_data("leo-to-geo")
    del data["control"]
    r = simulate(compile_model(scenario_from_data(data, "leo-to-geo (prescribed)", [])))
    assert r.status == "complete", r.message
    s = r.summary
    check_transfer(s, main_tolerance=1e-10)
    d = leo_to_geo_design.design()
    assert s["final_a"] == pytest.approx(d.final_a, abs=2e3)
    assert s["final_e"] == pytest.approx(d.final_e, abs=1e-4)
    assert s["final_mass"] == pytest.approx(d.final_mass, rel=1e-6)
