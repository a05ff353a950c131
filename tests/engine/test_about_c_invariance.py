"""Quantities about the centre of mass C while mass flows (issue 13, docs/results.md).

`conserved/rotational_energy` (T_C) and `conserved/rotational_angular_momentum_C_N` (H_C) are
about C: the same firing spacecraft placed anywhere and moving at any constant velocity in
free space must give the same values (Galilean invariance), T_C is a kinetic energy (>= 0),
and for an axisymmetric rocket whose propellant moves along its axis they are exactly
1/2 w.I_C w and [I_C] w. The closed-system checks (about N, with the exhaust) stay exact.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from builders import build, multi_tank_spacecraft
from test_slosh_engine import draining_craft
from propdyn.engine.gnc.mrp import mrp_to_dcm
from propdyn.engine.simulate import compile_model, simulate
from propdyn.scenarios.load import load_scenario

SHIFT_N = [7.0e6, -3.0e6, 2.0e6]  # [m]
BOOST_N = [1200.0, 7000.0, -3000.0]  # [m/s]


def run(doc):
    result = simulate(compile_model(build(doc)))
    assert result.status == "complete", result.message
    return result


def moved(doc, r_N=SHIFT_N, v_N=BOOST_N):
    """The same spacecraft started at r_N with velocity v_N (free space)."""
    doc = copy.deepcopy(doc)
    doc["initial"]["orbit"] = {"r_BN_N": list(r_N), "v_BN_N": list(v_N)}
    return doc


def firing_case(integrator: str = "rk4", case: str = "tanks") -> dict:
    """`tanks`: four tank models, two off-axis nozzles, one canted (builders.py); `pendulums`:
    two draining tanks whose propellant is partly carried by three slosh pendulums
    (test_slosh_engine.py). RK4 at a fixed step makes both runs take the same steps (the
    rotation does not depend on r_B, v_B in free space); DOP853 chooses its own."""
    if case == "pendulums":
        doc = draining_craft((0.2, 0.1), 0.5)
        doc["simulation"]["duration"] = 25.0
    else:
        doc = multi_tank_spacecraft(25.0)
    if integrator == "rk4":
        doc["simulation"].update(integrator="rk4", step=0.01)
    else:
        doc["simulation"].update(integrator="dop853", rtol=1e-12, atol=1e-14)
    return doc


def rel(a, b) -> float:
    scale = np.max(np.abs(b))
    return float(np.max(np.abs(a - b)) / scale)


@pytest.mark.parametrize("integrator,case", [("rk4", "tanks"), ("dop853", "tanks"),
                                              ("rk4", "pendulums"), ("dop853", "pendulums")])
def test_rotational_quantities_are_invariant_under_a_galilean_change_of_frame(integrator, case):
    base = run(firing_case(integrator, case))
    other = run(moved(firing_case(integrator, case)))
    assert np.ptp(base["hub/mass"]) > 3.0  # it really fires
    firing = base["hub/mass_rate"] < -1e-3
    assert firing.sum() > 10
    w_diff = rel(other["hub/omega_BN_B"], base["hub/omega_BN_B"])
    e_diff = rel(other["conserved/rotational_energy"], base["conserved/rotational_energy"])
    h_diff = rel(other["conserved/rotational_angular_momentum_C_N"],
                 base["conserved/rotational_angular_momentum_C_N"])
    print(f"\n{integrator}, {case}: moved minus base, relative: omega {w_diff:.1e}, "
          f"T_C {e_diff:.1e}, H_C {h_diff:.1e}")
    # the frame change is real: B's inertial state differs by orbital sizes
    assert np.min(np.linalg.norm(other["hub/r_BN_N"] - base["hub/r_BN_N"], axis=1)) > 1e6
    assert e_diff < 1e-9
    assert h_diff < 1e-9


@pytest.mark.parametrize("case", ["tanks", "pendulums"])
def test_rotational_energy_is_a_positive_kinetic_energy_while_firing(case):
    """T_C is a sum of squares (docs/results.md): positive at every sample, firing or not,
    wherever the spacecraft is and however fast it moves."""
    for doc in (firing_case("rk4", case), moved(firing_case("rk4", case))):
        r = run(doc)
        T = r["conserved/rotational_energy"]
        assert np.all(T > 0.0)


def test_rocket_about_c_is_the_rigid_body_formula_while_the_grain_burns():
    """The centrifugal rocket: every body's centre of mass and every nozzle on the spin axis
    z, so H_C = [I_C] w exactly and T_C = 1/2 w.I_C w + 1/2 sum_b m_b |r_b' - c'|^2 (axial
    slide of the grain's centre of mass, a few mJ here)."""
    for r_N, v_N in (([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]), ([7e6, 0.0, 0.0], [0.0, 7000.0, 0.0])):
        loaded = load_scenario("rocket-centrifugal", [f"initial.orbit.r_BN_N={list(r_N)}",
                                                      f"initial.orbit.v_BN_N={list(v_N)}"])
        r = simulate(compile_model(loaded.scenario, source=loaded.source))
        assert r.status == "complete"
        w = r["hub/omega_BN_B"]
        I_C = r["hub/inertia_C_B"]
        Iw_B = np.einsum("nij,nj->ni", I_C, w)
        BN = np.array([mrp_to_dcm(s) for s in r["hub/sigma_BN"]])
        H_rigid_N = np.einsum("nji,nj->ni", BN, Iw_B)
        T_rigid = 0.5 * np.einsum("ni,ni->n", w, Iw_B)
        H = r["conserved/rotational_angular_momentum_C_N"]
        T = r["conserved/rotational_energy"]
        burning = r["hub/mass_rate"] < -1.0
        assert burning.sum() > 1000
        assert np.max(np.linalg.norm(H - H_rigid_N, axis=1)) < 1e-10 * np.max(
            np.linalg.norm(H, axis=1))
        # the excess over the rigid formula is the grain's axial slide relative to C, from
        # finite differences of the stored centres of mass (hub fixed in B, mass 1000 kg)
        t = r.time
        c, r_g, m_g = r["hub/r_CB_B"], r["tank/grain/r_TcB_B"], r["tank/grain/mass"]
        cp, r_gp = np.gradient(c, t, axis=0), np.gradient(r_g, t, axis=0)
        slide = (0.5 * 1000.0 * np.sum(cp**2, axis=1)
                 + 0.5 * m_g * np.sum((r_gp - cp) ** 2, axis=1))
        excess = T - T_rigid
        assert np.all(excess > -1e-9 * T)  # the slide adds energy, never removes it
        steady = (t > 1.2) & (t < 45.8)  # full thrust, away from the ramp corners
        assert np.max(slide[steady]) > 1e-3  # not vacuous: a few mJ
        np.testing.assert_allclose(excess[steady], slide[steady], rtol=1e-6)
        assert np.max(np.abs(excess[t > 46.2])) < 1e-9 * np.max(T)  # burnt out: rigid
        i46 = np.argmin(np.abs(r.time - 46.0))
        print(f"\nrocket at r = {r_N}: t = 46 s, T_C = {T[i46]:.6f} J, "
              f"1/2 w.I_C w = {T_rigid[i46]:.6f} J")
