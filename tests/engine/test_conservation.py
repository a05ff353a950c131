"""Proofs 2-4 of the engine: closed systems conserve, Tsiolkovsky holds, exhaust bookkeeping closes."""

from __future__ import annotations

import numpy as np
import pytest

from builders import (
    CLOSED_PAIRS, closed_system_drift, free_space, multi_tank_spacecraft, rel_drift, run,
)
from propdyn.engine.model import G0


def test_torque_free_tumbling_body_conserves_energy_and_momentum():
    doc = free_space(1000.0, rtol=1e-13, atol=1e-14, output_interval=10.0)
    doc["hub"]["r_BcB_B"] = [0.2, -0.1, 0.3]  # B away from the centre of mass
    doc["hub"]["inertia_Bc_B"] = [[300.0, 10.0, -4.0], [10.0, 250.0, 6.0], [-4.0, 6.0, 200.0]]
    doc["initial"]["attitude"] = {"sigma_BN": [0.3, -0.1, 0.2], "omega_BN_B": [0.3, -0.2, 0.5]}
    r = run(doc)
    assert rel_drift(r["conserved/rotational_energy"]) < 1e-11
    assert rel_drift(r["conserved/rotational_angular_momentum_C_N"]) < 1e-11
    # the tumble is real: omega moves in the body frame
    assert np.ptp(r["hub/omega_BN_B"][:, 0]) > 0.05
    # |sigma| stays on the short set
    assert np.max(np.linalg.norm(r["hub/sigma_BN"], axis=1)) <= 1.0 + 1e-12


def test_keplerian_orbit_conserves_energy_and_angular_momentum():
    doc = free_space(1.0, rtol=1e-13, atol=1e-9)
    a, e = 8000e3, 0.1
    mu = 3.986004418e14
    period = 2 * np.pi * np.sqrt(a**3 / mu)
    doc["simulation"].update(duration=period, output_interval=period / 200)
    doc["environment"] = {"central_body": "earth"}
    doc["initial"]["orbit"] = {"a": a, "e": e, "i_deg": 30.0, "raan_deg": 40.0,
                               "argp_deg": 60.0, "nu_deg": 0.0}
    r = run(doc)
    assert rel_drift(r["conserved/orbital_energy"]) < 1e-11
    assert rel_drift(r["conserved/orbital_angular_momentum_N"]) < 1e-11
    # one period brings it back to the start
    assert np.linalg.norm(r["hub/r_BN_N"][-1] - r["hub/r_BN_N"][0]) < 1e-3


def test_tsiolkovsky_burn_through_centre_of_mass():
    doc = free_space(120.0, rtol=1e-13, atol=1e-12)
    doc["tank"] = [{"name": "t", "model": "uniform_burn", "mass": 300.0, "r_TB_B": [0, 0, 0],
                    "radius": 0.5, "half_height": 0.6}]
    doc["thruster"] = [{"name": "m", "r_NB_B": [0, 0, -1.5], "exhaust_B": [0, 0, -1],
                        "thrust": 2000.0, "isp": 310.0, "exit_radius": 0.2, "feed": {"t": 1.0}}]
    doc["burn"] = [{"thruster": "m", "start": 10.0, "duration": 100.0}]
    r = run(doc)
    m0, mf = r["hub/mass"][0], r["hub/mass"][-1]
    dv = np.linalg.norm(r["hub/v_CN_N"][-1] - r["hub/v_CN_N"][0])
    expected = 310.0 * G0 * np.log(m0 / mf)
    assert mf < m0 - 50.0
    assert abs(dv - expected) / expected < 1e-9
    # and the thruster's own int T/m dt says the same
    assert abs(r["thruster/m/delta_v"][-1] - expected) / expected < 1e-9


@pytest.mark.parametrize("rtol", [1e-12])
def test_closed_system_momentum_with_exhaust(rtol):
    """Proof of the whole formulation: spacecraft + exhaust is closed (ramping thrusters)."""
    r = run(multi_tank_spacecraft(30.0, rtol=rtol, atol=rtol * 1e-2))
    assert r["hub/mass"][0] - r["hub/mass"][-1] > 3.0
    spin_change = np.ptp(r["hub/omega_BN_B"], axis=0).max()
    assert spin_change > 1e-3  # the firing really disturbs the spacecraft
    for inside, out in CLOSED_PAIRS:
        err, scale = closed_system_drift(r, inside, out)
        assert err < 1e-9, (inside, err)
        # the exhaust really carries a lot away: the check is not vacuous
        assert np.linalg.norm(r[out][-1]) > 0.1 * scale


def test_impulsive_switch_jump_only_at_switches():
    """ERRATA 11: with impulsive thrusters the internal-flow momentum appears at once at a
    switch; between switches the closed system is conserved."""
    r = run(multi_tank_spacecraft(30.0, model="impulsive", rtol=1e-12, atol=1e-14))
    t = r.time
    total = r["conserved/angular_momentum_N"] + r["exhaust/angular_momentum_N"]
    scale = np.max(np.linalg.norm(r["conserved/angular_momentum_N"], axis=1))
    switches = [1.0, 4.0, 19.0, 21.0]
    edges = [0.0, *switches, 30.0]
    jumps = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        inside = (t > lo + 1e-9) & (t < hi - 1e-9)
        if inside.sum() >= 2:
            block = total[inside]
            assert np.max(np.linalg.norm(block - block[0], axis=1)) / scale < 1e-9
            jumps.append(block[0])
    assert np.linalg.norm(total[-1] - total[0]) / scale > 1e-6  # the jumps are there


def test_j2_orbit_conserves_energy_and_polar_angular_momentum():
    """J2 is conservative and axisymmetric about n3: energy (with the J2 potential) and the
    n3 component of angular momentum are conserved; the other components precess."""
    doc = free_space(1.0, rtol=1e-13, atol=1e-9)
    a = 7500e3
    period = 2 * np.pi * np.sqrt(a**3 / 3.986004418e14)
    doc["simulation"].update(duration=period, output_interval=period / 100)
    doc["environment"] = {"central_body": "earth", "j2": 1.08262668e-3}
    doc["initial"]["orbit"] = {"a": a, "e": 0.05, "i_deg": 50.0, "raan_deg": 20.0,
                               "argp_deg": 30.0, "nu_deg": 0.0}
    r = run(doc)
    assert rel_drift(r["conserved/orbital_energy"]) < 1e-11
    h = r["conserved/orbital_angular_momentum_N"]
    assert np.max(np.abs(h[:, 2] - h[0, 2])) / np.linalg.norm(h[0]) < 1e-11
    assert np.max(np.linalg.norm(h[:, :2] - h[0, :2], axis=1)) / np.linalg.norm(h[0]) > 1e-5
