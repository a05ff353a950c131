"""What docs/scenario-format.md says about `[[pendulum]]`, checked on runs through the public
API (issue 17): the angles, the damping matrix, and a pendulum that belongs to a tank.

Each statement is checked against something built independently of the engine's formulas:
rotations composed by scipy, the energy balance of the damper, mass bookkeeping by hand.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.spatial.transform import Rotation

from propdyn.engine.simulate import compile_model, simulate
from propdyn.scenarios.load import scenario_from_data

# a pendulum frame P0 that is not aligned with B: rows p1, p2, p3 in B components
P0 = Rotation.from_rotvec([0.4, -0.9, 0.3]).as_matrix().T
HUB = {"mass": 500.0, "r_BcB_B": [0.05, -0.02, 0.01],
       "inertia_Bc_B": [[100.0, 2.0, 0.0], [2.0, 120.0, -1.0], [0.0, -1.0, 150.0]]}


def pendulum(name, **fields):
    return {"name": name, "mass": 40.0, "length": 0.4, "r_TB_B": [0.2, 0.1, 0.5],
            "p1_B": P0[0].tolist(), "p2_B": P0[1].tolist(), "p3_B": P0[2].tolist(), **fields}


def run(doc, duration, interval, **simulation):
    scenario = scenario_from_data({
        "format": 1, "name": "pendulum-doc",
        "simulation": {"duration": duration, "output_interval": interval, "rtol": 1e-12,
                       "atol": 1e-13, **simulation}, **doc}, "test")
    result = simulate(compile_model(scenario))
    assert result.status == "complete", result.message
    return result


ANGLES = [(0.0, 0.0), (0.7, 0.0), (0.0, 0.5), (0.7, -0.4), (-2.0, 0.6)]


def test_phi_about_p3_then_theta_about_the_turned_p2_rod_along_p1_at_zero():
    doc = {"hub": HUB, "pendulum": [pendulum(f"p{k}", phi=phi, theta=theta)
                                    for k, (phi, theta) in enumerate(ANGLES)]}
    result = run(doc, 0.1, 0.1)
    p1, p2, p3 = P0
    for k, (phi, theta) in enumerate(ANGLES):
        l_B = result[f"pendulum/p{k}/l_B"][0]
        turn_phi = Rotation.from_rotvec(phi * p3)  # first phi about p3 ...
        p2_turned = turn_phi.apply(p2)
        turn_theta = Rotation.from_rotvec(theta * p2_turned)  # ... then theta about p2'
        expected = 0.4 * turn_theta.apply(turn_phi.apply(p1))
        assert np.allclose(l_B, expected, rtol=0, atol=1e-14), (phi, theta)
        if theta > 0:  # a positive theta tilts the rod towards -p3
            assert l_B @ p3 < 0
    assert np.allclose(result["pendulum/p0/l_B"][0], 0.4 * p1, rtol=0, atol=1e-15)


def test_damping_acts_on_the_velocity_relative_to_the_hub_in_body_components():
    """Free space, no thrust: the rotational energy lost equals int r'^T [D] r' dt with r' the
    mass's velocity relative to the hub (d/dt of l_B as seen from B) and [D] in B components;
    the same [D] read in P0 components would give a different loss."""
    D = np.array([[30.0, 0.0, 4.0], [0.0, 0.0, 0.0], [4.0, 0.0, 6.0]])
    doc = {"hub": HUB, "initial": {"attitude": {"omega_BN_B": [0.05, -0.02, 0.1]}},
           "pendulum": [pendulum("p", phi=0.2, theta=0.1, phi_dot=0.5, theta_dot=-0.3,
                                 damping=D.tolist())]}
    dt = 0.002
    result = run(doc, 4.0, dt)
    l_B = result["pendulum/p/l_B"]
    rel_velocity = np.gradient(l_B, dt, axis=0, edge_order=2)
    lost_b = simpson(np.einsum("ni,ij,nj->n", rel_velocity, D, rel_velocity), dx=dt)
    v_P = rel_velocity @ P0.T  # the same velocities in P0 components
    lost_p = simpson(np.einsum("ni,ij,nj->n", v_P, D, v_P), dx=dt)
    energy = result["conserved/rotational_energy"]
    lost = energy[0] - energy[-1]
    assert lost > 0.01 * energy[0]  # the damper does work that matters
    assert lost == pytest.approx(lost_b, rel=1e-5)
    assert abs(lost_p - lost) > 0.1 * lost  # the P0 reading is not what the engine does


def test_a_pendulum_of_a_tank_is_part_of_its_mass_and_drains_with_it():
    """tank mass 100 kg with a 30 kg pendulum in it: the spacecraft holds 100 kg of propellant
    (not 130), and while the tank drains the pendulum keeps 30 % of what is left."""
    hub = {**HUB, "r_BcB_B": [0.0, 0.0, 0.0]}
    r_T = np.array([0.2, 0.1, 0.5])
    doc = {
        "hub": hub,
        "tank": [{"name": "main", "model": "constant_volume", "mass": 100.0,
                  "r_TB_B": r_T.tolist(), "radius": 0.4}],
        "thruster": [{"name": "main", "r_NB_B": [0.0, 0.0, -1.0], "exhaust_B": [0.0, 0.0, -1.0],
                      "thrust": 500.0, "isp": 200.0, "exit_radius": 0.05,
                      "feed": {"main": 1.0}}],
        "burn": [{"thruster": "main", "start": 1.0, "duration": 18.0}],
        "pendulum": [pendulum("p", mass=30.0, r_TB_B=r_T.tolist(), phi=0.3, theta=0.2,
                              tank="main")],
    }
    result = run(doc, 20.0, 0.5)
    tank = result["tank/main/mass"]
    assert tank[0] == 100.0
    assert result["hub/mass"][0] == pytest.approx(500.0 + 100.0, rel=1e-15)
    used = 500.0 / (200.0 * 9.80665) * 18.0  # Tsiolkovsky's mass flow over the burn
    assert tank[-1] == pytest.approx(100.0 - used, rel=1e-9)
    assert np.allclose(result["hub/mass"], 500.0 + tank, rtol=1e-14)
    # centre of mass by hand: the rigid 70 % at the tank centre (a constant-volume sphere),
    # the pendulum's 30 % of the tank's propellant at its mass point d + l_B
    l_B = result["pendulum/p/l_B"]
    assert np.allclose(np.linalg.norm(l_B, axis=1), 0.4, rtol=1e-12)
    first_moment = (0.7 * tank)[:, None] * r_T + (0.3 * tank)[:, None] * (r_T + l_B)
    expected_c = first_moment / (500.0 + tank)[:, None]
    assert np.allclose(result["hub/r_CB_B"], expected_c, rtol=0, atol=1e-12)
    moved = np.linalg.norm(l_B[-1] - l_B[0])
    assert moved > 1e-3  # the pendulum did move, so the check above sees where it is
