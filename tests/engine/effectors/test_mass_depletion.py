"""Proofs 5-8 of the engine, plus the tank-empty event, ramps and valves."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from builders import free_space, multi_tank_spacecraft, run
from propdyn.engine.gnc.mrp import mrp_to_dcm
from propdyn.engine.model import G0


# ----------------------------------------------------------------------------- fig. 3, eq. 55

HUB_I33 = 200.0
GRAIN_MASS = 300.0


def spinning_cylinder(tank_radius: float, exit_radius: float, mass_model: str = "full") -> dict:
    """A cylinder spinning about its axis, a uniform-burn grain on the axis, an axial nozzle."""
    doc = free_space(40.0, rtol=1e-13, atol=1e-14, mass_model=mass_model)
    doc["hub"]["inertia_Bc_B"] = [[400.0, 0, 0], [0, 400.0, 0], [0, 0, HUB_I33]]
    doc["initial"]["attitude"]["omega_BN_B"] = [0.0, 0.0, 2.0]
    doc["tank"] = [{"name": "grain", "model": "uniform_burn", "mass": GRAIN_MASS,
                    "r_TB_B": [0, 0, 0.3], "radius": tank_radius, "half_height": 0.8}]
    doc["thruster"] = [{"name": "aft", "r_NB_B": [0, 0, -1.5], "exhaust_B": [0, 0, -1],
                        "thrust": 5000.0, "isp": 250.0, "exit_radius": exit_radius,
                        "feed": {"grain": 1.0}}]
    doc["burn"] = [{"thruster": "aft", "start": 5.0, "duration": 30.0}]
    return doc


def closed_form_spin(t, tank_radius, exit_radius, omega0):
    """From eq. 55 about the axis: I33 w' = -K33 w, K33 = mu (Re^2/2 - R^2/2) (eqs. 53-54,
    102), I33 = I_hub + m R^2/2 with m = m0 - mu t  =>  w = w0 (I33/I33_0)^((Re^2-R^2)/R^2)."""
    mu = 5000.0 / (250.0 * G0)
    burn_t = np.clip(t - 5.0, 0.0, 30.0)
    I33 = HUB_I33 + (GRAIN_MASS - mu * burn_t) * tank_radius**2 / 2
    I33_0 = HUB_I33 + GRAIN_MASS * tank_radius**2 / 2
    return omega0 * (I33 / I33_0) ** ((exit_radius**2 - tank_radius**2) / tank_radius**2)


@pytest.mark.parametrize("tank_radius, exit_radius, trend", [
    (0.5, 0.2, "up"), (0.3, 0.3, "hold"), (0.2, 0.5, "down")])
def test_fig3_spin_up_hold_down_matches_closed_form(tank_radius, exit_radius, trend):
    r = run(spinning_cylinder(tank_radius, exit_radius))
    w = r["hub/omega_BN_B"][:, 2]
    expected = closed_form_spin(r.time, tank_radius, exit_radius, 2.0)
    assert np.max(np.abs(w - expected) / expected) < 1e-9
    change = w[-1] - w[0]
    if trend == "up":
        assert change > 1e-2
    elif trend == "down":
        assert change < -1e-2
    else:
        assert abs(change) < 1e-10


def test_quasi_static_misses_the_spin_change_full_model_shows():
    full = run(spinning_cylinder(0.5, 0.2, "full"))
    quasi = run(spinning_cylinder(0.5, 0.2, "quasi-static"))
    assert abs(quasi["hub/omega_BN_B"][-1, 2] - 2.0) < 1e-10  # no [K]: spin unchanged
    assert full["hub/omega_BN_B"][-1, 2] - quasi["hub/omega_BN_B"][-1, 2] > 1e-2
    # both burn the same propellant: mass bookkeeping is not what differs
    assert abs(full["hub/mass"][-1] - quasi["hub/mass"][-1]) < 1e-9


def test_full_and_quasi_static_agree_without_firing():
    doc = multi_tank_spacecraft(10.0)
    doc["burn"] = []
    quasi = copy.deepcopy(doc)
    quasi["simulation"]["mass_model"] = "quasi-static"
    a, b = run(doc), run(quasi)
    for name in ("hub/omega_BN_B", "hub/sigma_BN", "hub/r_CN_N"):
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-13)


# ----------------------------------------------------------------------- eqs. 61-62 mixing

A_EQ62 = np.array([[1, 1, 0, 0, 0], [0, 0, 0, 0.3, 1], [0, 0, 1, 0.7, 0]])


def three_tank_five_nozzle() -> dict:
    doc = free_space(10.0)
    doc["tank"] = [{"name": f"t{i + 1}", "model": "constant_volume", "mass": 50.0,
                    "r_TB_B": [0.3 * i, 0.1, 0.0], "radius": 0.3} for i in range(3)]
    doc["thruster"] = []
    for j in range(5):
        feed = {f"t{i + 1}": float(A_EQ62[i, j]) for i in range(3) if A_EQ62[i, j] > 0}
        doc["thruster"].append({"name": f"n{j + 1}", "r_NB_B": [0.2 * j, -0.5, -1.0],
                                "exhaust_B": [0, 0, -1], "thrust": 100.0 * (j + 1),
                                "isp": 200.0, "exit_radius": 0.03, "feed": feed})
    doc["burn"] = [{"thruster": f"n{j + 1}", "start": 1.0, "duration": 5.0} for j in range(5)]
    return doc


def test_eq62_tank_mass_rates():
    r = run(three_tank_five_nozzle())
    firing = (r.time > 1.5) & (r.time < 5.5)
    mdot_noz = np.array([r[f"thruster/n{j + 1}/mass_rate"][firing] for j in range(5)])
    mdot_tank = np.array([r[f"tank/t{i + 1}/mass_rate"][firing] for i in range(3)])
    np.testing.assert_allclose(mdot_tank, A_EQ62 @ mdot_noz, rtol=1e-14)
    expected = -np.arange(1, 6) * 100.0 / (200.0 * G0)
    np.testing.assert_allclose(mdot_noz[:, 0], expected, rtol=1e-14)
    # eq. 59: the tanks lose exactly what the nozzles expel
    used = sum(r[f"thruster/n{j + 1}/propellant_used"][-1] for j in range(5))
    assert abs(used - (r["hub/mass"][0] - r["hub/mass"][-1])) < 1e-10


def test_mixing_column_not_summing_to_one_is_rejected(tmp_path):
    from propdyn.scenarios.errors import ScenarioError
    from propdyn.scenarios.load import dump_toml, load_scenario

    doc = three_tank_five_nozzle()
    doc["thruster"][3]["feed"] = {"t2": 0.3, "t3": 0.6}
    path = tmp_path / "bad_mixing.toml"
    path.write_text(dump_toml(doc))
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    text = str(err.value)
    assert "bad_mixing.toml" in text and "thruster[3].feed" in text


# --------------------------------------------------------------------- invariance in B

def shifted(doc: dict, d: np.ndarray) -> dict:
    """The same spacecraft with its body origin at B' = B + d (d in body axes)."""
    out = copy.deepcopy(doc)
    move = lambda v: (np.asarray(v, float) - d).tolist()  # noqa: E731
    out["hub"]["r_BcB_B"] = move(doc["hub"]["r_BcB_B"])
    for tank in out["tank"]:
        tank["r_TB_B"] = move(tank["r_TB_B"])
    for thr in out["thruster"]:
        thr["r_NB_B"] = move(thr["r_NB_B"])
    return out


def moved_initial_state(sigma, omega, d):
    """B' = B + d starts at r_B'N = r_BN + [NB] d with v_B' = v_B + [NB](omega x d). In free
    space translation does not act on rotation, so starting B' at rest at N instead shifts
    its whole path by that constant position plus that constant velocity times t."""
    NB = mrp_to_dcm(np.asarray(sigma, float)).T
    return NB @ d, NB @ np.cross(omega, d)


def test_moving_B_changes_neither_rotation_nor_centre_of_mass_path():
    """ERRATA 10: seed eq. 37 fails this; the internal-flow momentum term restores it."""
    doc = multi_tank_spacecraft(25.0, rtol=1e-12, atol=1e-14)
    att = doc["initial"]["attitude"]
    d = np.array([0.9, -0.6, 1.3])
    a = run(doc)
    b = run(shifted(doc, d))
    r0, v0 = moved_initial_state(att["sigma_BN"], att["omega_BN_B"], d)
    r_C_b = b["hub/r_CN_N"] + r0 + np.outer(b.time, v0)
    w_scale = np.max(np.abs(a["hub/omega_BN_B"]))
    assert np.max(np.abs(a["hub/omega_BN_B"] - b["hub/omega_BN_B"])) / w_scale < 1e-9
    path_scale = np.max(np.linalg.norm(a["hub/r_CN_N"] - a["hub/r_CN_N"][0], axis=1))
    assert path_scale > 0.05  # the centre of mass really moves
    assert np.max(np.linalg.norm(a["hub/r_CN_N"] - r_C_b, axis=1)) / path_scale < 1e-9
    np.testing.assert_allclose(a["hub/sigma_BN"], b["hub/sigma_BN"], atol=1e-9)


# -------------------------------------------------------------- tank empty, ramps, valves

def test_tank_runs_dry_exactly_and_its_nozzle_loses_that_feed():
    doc = free_space(60.0, output_interval=0.25)
    doc["tank"] = [{"name": "small", "model": "constant_volume", "mass": 2.0, "r_TB_B": [0, 0, 0.5],
                    "radius": 0.2},
                   {"name": "big", "model": "constant_volume", "mass": 50.0, "r_TB_B": [0, 0, -0.5],
                    "radius": 0.4}]
    doc["thruster"] = [{"name": "m", "r_NB_B": [0, 0, -1], "exhaust_B": [0, 0, -1],
                        "thrust": 500.0, "isp": 250.0, "exit_radius": 0.05,
                        "feed": {"small": 0.5, "big": 0.5}}]
    doc["burn"] = [{"thruster": "m", "start": 0.0, "duration": 50.0}]
    r = run(doc)
    flow = 500.0 / (250.0 * G0)
    t_empty = 2.0 / (0.5 * flow)
    small = r["tank/small/mass"]
    assert np.all(small >= 0.0)
    assert np.all(small[r.time >= t_empty] == 0.0)
    assert any("small" in e and "empty" in e for e in r.stats.events)
    thrust = r["thruster/m/thrust"]
    assert np.allclose(thrust[(r.time > 1) & (r.time < t_empty - 0.5)], 500.0, rtol=1e-14)
    assert np.allclose(thrust[(r.time > t_empty + 0.1) & (r.time < 49.5)], 250.0, rtol=1e-14)
    used_big = 50.0 - r["tank/big/mass"][-1]
    assert abs(used_big - (0.5 * flow * t_empty + 0.5 * flow * (50.0 - t_empty))) < 1e-9


def test_ramping_burn_delivers_throttle_times_duration():
    doc = free_space(12.0, output_interval=0.01)
    doc["tank"] = [{"name": "t", "model": "constant_volume", "mass": 50.0, "r_TB_B": [0, 0, 0],
                    "radius": 0.3}]
    doc["thruster"] = [{"name": "m", "r_NB_B": [0, 0, -1], "exhaust_B": [0, 0, -1],
                        "thrust": 400.0, "isp": 200.0, "exit_radius": 0.05, "model": "ramping",
                        "ramp_time": 0.5, "feed": {"t": 1.0}}]
    doc["burn"] = [{"thruster": "m", "start": 1.0, "duration": 6.0, "throttle": 0.8}]
    r = run(doc)
    flow = 0.8 * 400.0 / (200.0 * G0)
    assert abs(r["thruster/m/propellant_used"][-1] - flow * 6.0) < 1e-10
    thrust = r["thruster/m/thrust"]
    # ERRATA 7: half way up the ramp, half the thrust; ramp down after the valve closes
    at = lambda t: thrust[np.argmin(np.abs(r.time - t))]  # noqa: E731
    assert abs(at(1.25) - 160.0) < 1e-9 and abs(at(4.0) - 320.0) < 1e-9
    assert abs(at(7.25) - 160.0) < 1e-9 and at(7.6) == 0.0


def test_valve_switch_changes_the_feeding_tank():
    doc = three_tank_five_nozzle()
    doc["burn"] = [{"thruster": "n1", "start": 1.0, "duration": 8.0}]
    doc["valve"] = [{"time": 5.0, "thruster": "n1", "feed": {"t3": 1.0}}]
    r = run(doc)
    before = (r.time > 1.5) & (r.time < 4.5)
    after = (r.time > 5.5) & (r.time < 8.5)
    assert np.all(r["tank/t1/mass_rate"][before] < 0) and np.all(r["tank/t3/mass_rate"][before] == 0)
    assert np.all(r["tank/t1/mass_rate"][after] == 0) and np.all(r["tank/t3/mass_rate"][after] < 0)
