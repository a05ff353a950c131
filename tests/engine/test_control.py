"""Closed-loop proofs of the flight software (issue 4, proofs 2 and 3), through the engine.

The force-mapping proofs (proof 1) are in gnc/test_force_mapping.py and the feedback law on its
own in gnc/test_feedback.py; here the law, the references, the mapping and the zero-order hold
run inside `simulate`, on the engine's dynamics.
"""

from __future__ import annotations

import copy
import math
import subprocess
import sys

import numpy as np
import pytest

from builders import build, free_space, run
from propdyn.engine.flight_software.spec import thrust_alignment
from propdyn.engine.gnc.feedback import lyapunov, mrp_feedback, tracking_errors
from propdyn.engine.gnc.force_mapping import torque_directions
from propdyn.engine.gnc.mrp import mrp_to_dcm
from propdyn.engine.model import G0
from propdyn.engine.simulate import compile_model
from propdyn.scenarios.errors import ScenarioError
from propdyn.scenarios.load import dump_toml

INERTIA = [[30.0, 1.0, 0.5], [1.0, 25.0, -0.7], [0.5, -0.7, 20.0]]
SIGMA_RN = [0.1, 0.2, -0.1]
K, P = 4.0, [7.0, 8.0, 9.0]


def ideal_torque_body(period: float = 0.1, duration: float = 120.0) -> dict:
    """A rigid body (no tanks) tumbling towards an inertial hold under an ideal torque."""
    doc = free_space(duration, output_interval=period / 2, rtol=1e-12, atol=1e-14)
    doc["hub"]["inertia_Bc_B"] = INERTIA
    doc["initial"]["attitude"] = {"sigma_BN": [0.3, -0.4, 0.5], "omega_BN_B": [0.2, -0.3, 0.25]}
    doc["control"] = {"period": period, "K": K, "P": P, "reference": "inertial",
                      "sigma_RN": SIGMA_RN}
    return doc


def on_ticks(result, period):
    """Samples at tick instants (the end of the run is none: ticks are before it)."""
    phase = result.time / period
    return (np.abs(phase - np.round(phase)) < 1e-9) & (result.time < result.time[-1])


def cube_thrusters(thrust=10.0, isp=220.0, model="impulsive", feed=None) -> list[dict]:
    """8 thrusters at the corners of a box, tangential in the xy plane: pure couples."""
    out = []
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                g = np.array([-sy, sx, 0.0]) * sz / math.sqrt(2)
                thr = {"name": f"acs{len(out) + 1}", "r_NB_B": [0.9 * sx, 0.8 * sy, 1.0 * sz],
                       "exhaust_B": (-g).tolist(), "thrust": thrust, "isp": isp,
                       "exit_radius": 0.01, "model": model, "feed": feed or {"acs": 1.0}}
                if model == "ramping":
                    thr["ramp_time"] = 0.02
                out.append(thr)
    return out


def thruster_detumble(isp=220.0, model="impulsive", duration=120.0) -> dict:
    doc = free_space(duration, output_interval=0.25, rtol=1e-11, atol=1e-13)
    doc["hub"]["inertia_Bc_B"] = [[400.0, 10.0, -5.0], [10.0, 350.0, 8.0], [-5.0, 8.0, 300.0]]
    doc["initial"]["attitude"] = {"sigma_BN": [0.2, -0.1, 0.3], "omega_BN_B": [0.1, -0.05, 0.08]}
    doc["tank"] = [{"name": "acs", "model": "constant_volume", "mass": 40.0,
                    "r_TB_B": [0.1, 0.3, 0.2], "radius": 0.3}]
    doc["thruster"] = cube_thrusters(isp=isp, model=model)
    doc["control"] = {"period": 0.25, "K": 30.0, "P": 100.0, "reference": "inertial",
                      "thrusters": [t["name"] for t in doc["thruster"]]}
    return doc


# ------------------------------------------------------------- proof 2: rigid body, ideal torque

def test_lyapunov_function_never_increases_with_ideal_torque():
    period = 0.1
    r = run(ideal_torque_body(period))
    V = np.array([lyapunov(*tracking_errors(s, w, SIGMA_RN, np.zeros(3)), INERTIA, K)
                  for s, w in zip(r["hub/sigma_BN"], r["hub/omega_BN_B"])])
    assert V[-1] < 1e-9 * V[0]  # converged to the hold
    assert np.all(np.diff(V) <= 1e-13 * V[0])  # between every pair of samples


def test_held_torque_is_eq63_of_the_state_at_its_tick():
    period = 0.1
    r = run(ideal_torque_body(period, duration=10.0))
    ticks = on_ticks(r, period)
    assert ticks.sum() == 100
    for i in np.flatnonzero(ticks):
        sigma_BR, omega_BR_B = tracking_errors(r["hub/sigma_BN"][i], r["hub/omega_BN_B"][i],
                                               SIGMA_RN, np.zeros(3))
        np.testing.assert_allclose(r["control/sigma_BR"][i], sigma_BR, atol=1e-15)
        np.testing.assert_allclose(r["control/omega_BR_B"][i], omega_BR_B, atol=1e-15)
        np.testing.assert_allclose(r["control/torque_B"][i], mrp_feedback(sigma_BR, omega_BR_B, K, P),
                                   atol=1e-13)
    # held in between: the sample half way to the next tick shows the same command
    between = np.flatnonzero(ticks)[:-1] + 1
    np.testing.assert_array_equal(r["control/torque_B"][between], r["control/torque_B"][between - 1])
    np.testing.assert_array_equal(r["control/torque_mapped_B"], r["control/torque_B"])


def test_max_torque_limits_each_component():
    doc = ideal_torque_body(0.1, duration=20.0)
    doc["control"]["max_torque"] = 0.5
    r = run(doc)
    assert np.max(np.abs(r["control/torque_B"])) == pytest.approx(0.5, rel=1e-12)


def test_nadir_reference_is_reached_in_orbit():
    """The Hill frame turns at the orbit rate about the orbit normal; with the body's
    principal axis 3 on that normal no steady torque is needed, so the error vanishes."""
    doc = free_space(2000.0, output_interval=10.0, rtol=1e-11, atol=1e-12)
    doc["environment"] = {"central_body": "earth"}
    doc["initial"]["orbit"] = {"a": 7.0e6, "e": 0.0, "i_deg": 40.0, "raan_deg": 30.0,
                               "argp_deg": 0.0, "nu_deg": 10.0}
    doc["hub"]["inertia_Bc_B"] = [[30.0, 0, 0], [0, 25.0, 0], [0, 0, 20.0]]
    doc["control"] = {"period": 1.0, "K": 4.0, "P": 12.0, "reference": "nadir"}
    r = run(doc)
    BN = mrp_to_dcm(r["hub/sigma_BN"][-1])
    r_hat = r["hub/r_BN_N"][-1] / np.linalg.norm(r["hub/r_BN_N"][-1])
    assert BN.T[:, 0] @ r_hat > 1 - 1e-12  # body axis 1 points to the zenith
    assert np.linalg.norm(r["control/sigma_BR"][-1]) < 1e-8


def test_detumble_converges_with_thrusters_without_depletion():
    """Isp 1e9 s: the thrusters expel ~nothing, the body stays rigid; impulsive thrusters,
    so at a tick the thrust sampled is the new command and [D] F = the mapped torque."""
    r = run(thruster_detumble(isp=1e9))
    assert r["hub/mass"][0] - r["hub/mass"][-1] < 1e-7
    w = np.linalg.norm(r["hub/omega_BN_B"], axis=1)
    assert w[0] > 0.13 and w[-1] < 1e-6
    assert r.summary["detumble_time"] < 80.0
    assert np.linalg.norm(r["control/sigma_BR"][-1]) < 1e-6
    doc = thruster_detumble()
    r_N = np.array([t["r_NB_B"] for t in doc["thruster"]])
    g_B = -np.array([t["exhaust_B"] for t in doc["thruster"]])
    c0 = r["hub/r_CB_B"][0]
    F = np.array([r[f"thruster/acs{j}/thrust"] for j in range(1, 9)]).T
    torque = F @ torque_directions(r_N - c0, g_B).T
    np.testing.assert_allclose(torque, r["control/torque_mapped_B"], atol=1e-12)
    assert np.max(F) == pytest.approx(10.0, rel=1e-12)  # saturated at first
    assert np.max(np.abs(F @ g_B)) < 1e-12  # pure couples: no net force


# --------------------------------------------------------- proof 3: de-tumble with depletion

def exact_propellant_from_thrust_samples(r, names, period, ramp, max_flow):
    """Ramping thrusters with samples on the ticks: between ticks k and k+1 the level goes
    linearly from L_k (sampled at k: continuous) to L_k+1 (sampled at k+1: reached after
    `ramp`, then held), so the expelled mass over the run follows exactly."""
    total = 0.0
    for name in names:
        L = r[f"thruster/{name}/thrust"] / (max_flow * G0 * 220.0)
        total += max_flow * np.sum(0.5 * (L[:-1] + L[1:]) * ramp + L[1:] * (period - ramp))
    return total


def test_detumble_with_depletion_propellant_and_closed_system_momentum():
    doc = thruster_detumble(model="ramping", duration=60.0)
    r = run(doc)
    names = [t["name"] for t in doc["thruster"]]
    used = r["hub/mass"][0] - r["hub/mass"][-1]
    assert used > 0.05
    expelled = sum(r[f"thruster/{n}/propellant_used"][-1] for n in names)
    assert expelled == pytest.approx(used, rel=1e-12)
    assert r.summary["propellant_used_control_thrusters"] == pytest.approx(used, rel=1e-12)
    max_flow = 10.0 / (220.0 * G0)
    assert np.all(on_ticks(r, 0.25)[:-1])  # every sample is a tick instant
    assert exact_propellant_from_thrust_samples(r, names, 0.25, 0.02, max_flow) == \
        pytest.approx(used, rel=1e-10)
    # spacecraft + exhaust: closed (free space, ramping nozzles: no switching jumps)
    for what, size in (("angular_momentum_N", "conserved/angular_momentum_N"),
                       ("linear_momentum_N", "conserved/linear_momentum_N")):
        total = r[f"conserved/{what}"] + r[f"exhaust/{what}"]
        scale = np.max(np.linalg.norm(r[size], axis=1))
        assert np.max(np.linalg.norm(total - total[0], axis=1)) < 1e-12 * scale
    assert r.summary["rel_error_closed_angular_momentum"] < 1e-12


# ------------------------------------------------------------------ actuation and pointing

def test_burn_wins_over_the_controller_on_a_shared_thruster():
    doc = thruster_detumble(duration=10.0)
    doc["burn"] = [{"thruster": "acs1", "start": 2.0, "duration": 3.0, "throttle": 0.3}]
    r = run(doc)
    during = (r.time > 2.0) & (r.time < 5.0)
    np.testing.assert_allclose(r["thruster/acs1/thrust"][during], 3.0, rtol=1e-12)
    assert np.any(r["thruster/acs1/thrust"][r.time < 2.0] != 3.0)


def test_layout_without_torque_about_an_axis_is_rejected_at_load(tmp_path):
    doc = thruster_detumble(duration=5.0)
    spots = [[0.9, 0, 0], [-0.9, 0, 0], [0, 0.8, 0], [0, -0.8, 0]]
    for j, thr in enumerate(doc["thruster"]):  # up and down from 4 points of the xy plane
        thr["r_NB_B"] = spots[j // 2]
        thr["exhaust_B"] = [0.0, 0.0, 1.0 if j % 2 else -1.0]
    with pytest.raises(ScenarioError) as err:
        compile_model(build(doc), source="bad_layout.toml")
    text = str(err.value)
    assert "bad_layout.toml" in text and "control.thrusters" in text and "body axis 2" in text
    path = tmp_path / "bad_layout.toml"
    path.write_text(dump_toml(doc))
    cli = subprocess.run([sys.executable, "-m", "propdyn", "run", str(path), "-o",
                          str(tmp_path / "out.h5"), "-q"], capture_output=True, text=True)
    assert cli.returncode == 2 and "body axis 2" in cli.stderr
    assert not (tmp_path / "out.h5").exists()


def test_thrust_alignment_puts_axis_1_on_the_thrust_direction():
    rng = np.random.default_rng(4)
    for g in [*rng.normal(size=(20, 3)), [1.0, 0, 0], [-1.0, 0, 0], [0, 0, 1.0]]:
        RP = thrust_alignment(np.asarray(g))
        np.testing.assert_allclose(RP @ RP.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(RP) == pytest.approx(1.0)
        np.testing.assert_allclose(RP[:, 0], np.asarray(g) / np.linalg.norm(g), atol=1e-14)


def pointed_burn_in_orbit(attitude: dict, with_control: bool) -> dict:
    doc = free_space(120.0, output_interval=1.0, rtol=1e-11, atol=1e-12)
    doc["environment"] = {"central_body": "earth"}
    doc["initial"]["orbit"] = {"a": 7.0e6, "e": 0.01, "i_deg": 30.0, "raan_deg": 40.0,
                               "argp_deg": 20.0, "nu_deg": 5.0}
    doc["initial"]["attitude"] = {"sigma_BN": [0.4, 0.1, -0.3], "omega_BN_B": [0.01, 0.0, 0.02]}
    doc["hub"]["inertia_Bc_B"] = [[300.0, 0, 0], [0, 300.0, 0], [0, 0, 200.0]]
    doc["tank"] = [{"name": "main", "model": "constant_volume", "mass": 200.0,
                    "r_TB_B": [0, 0, 0], "radius": 0.5}]
    doc["thruster"] = [{"name": "engine", "r_NB_B": [0, 0, -1.0], "exhaust_B": [0, 0, -1.0],
                        "thrust": 400.0, "isp": 300.0, "exit_radius": 0.05, "feed": {"main": 1.0}}]
    doc["burn"] = [{"thruster": "engine", "start": 20.0, "duration": 80.0, **attitude}]
    if with_control:
        doc["control"] = {"period": 0.5, "K": 100.0, "P": 180.0, "reference": "inertial"}
    return doc


def thrust_angle_deg(r, reference_N):
    BN = np.array([mrp_to_dcm(s) for s in r["hub/sigma_BN"]])
    g_N = np.einsum("nji,j->ni", BN, [0.0, 0.0, 1.0])  # [NB] g_B
    cos = np.einsum("ni,ni->n", g_N, reference_N / np.linalg.norm(reference_N, axis=-1, keepdims=True))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


@pytest.mark.parametrize("with_control", [False, True])
def test_burn_along_fixed_direction(with_control):
    d = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    r = run(pointed_burn_in_orbit({"direction_N": d.tolist()}, with_control))
    during = (r.time >= 20.0) & (r.time < 100.0)
    angle = thrust_angle_deg(r, np.broadcast_to(d, (len(r.time), 3)))[during]
    if with_control:  # slews from the initial attitude, then holds it
        assert np.max(angle[r.time[during] > 80.0]) < 1e-3
    else:  # prescribed: set at each reset, and no torque acts in between
        assert np.max(angle) < 1e-9
        assert "control/torque_B" not in r


def test_prescribed_burn_along_the_velocity_gives_the_tsiolkovsky_delta_v():
    r = run(pointed_burn_in_orbit({"attitude": "velocity"}, with_control=False))
    during = (r.time >= 20.0) & (r.time < 100.0)
    angle = thrust_angle_deg(r, r["hub/v_BN_N"])[during]
    assert np.max(angle) < 1e-3  # free rotation between 0.8 s resets: second order
    s = r.summary
    assert s["burn_0_propellant"] == pytest.approx(s["burn_0_tsiolkovsky_propellant"], rel=1e-12)
    assert s["burn_0_delta_v"] == pytest.approx(300.0 * G0 * math.log(700.0 / (700.0 - 400.0 * 80.0 / (300.0 * G0))), rel=1e-12)


def test_runs_without_flight_software_have_no_control_series():
    doc = pointed_burn_in_orbit({}, with_control=False)
    r = run(doc)
    assert not any(name.startswith("control/") for name in r.series)
    assert "prescribed_attitude_resets" not in r.summary


def test_quasi_static_changes_only_the_variable_mass_terms():
    full = run(thruster_detumble(model="ramping", duration=60.0))
    doc = thruster_detumble(model="ramping", duration=60.0)
    doc["simulation"]["mass_model"] = "quasi-static"
    quasi = run(doc)
    dt = quasi.summary["detumble_time"] - full.summary["detumble_time"]
    dm = quasi.summary["propellant_used"] - full.summary["propellant_used"]
    print(f"\nde-tumble, quasi-static minus full: time {dt:+.3e} s, propellant {dm:+.3e} kg")
    assert dt != 0.0 and abs(dt) < 1.0
    assert dm != 0.0 and abs(dm) < 1e-2 * full.summary["propellant_used"]


def test_compile_reports_the_scenario_name_by_default():
    doc = copy.deepcopy(thruster_detumble(duration=5.0))
    doc["control"]["thrusters"] = ["acs1", "acs2"]
    with pytest.raises(ScenarioError, match="scenario 'test'"):
        compile_model(build(doc))
