"""Prescribed burn pointing is exact at every instant (issue 13, part 2).

A burn with `attitude = "velocity"` or `direction_N` and no [control] slaves the attitude to
the burn's reference frame: sigma, omega and omegadot of the frame, the torque an ideal
attitude system needs stored as `control/prescribed_torque_B`. Proofs:
- a LEO -> GEO plan like the built-in one (same engine, orbit and burns; the centre of mass
  kept at B, so that the quasi-static model's translation is exactly a point mass) against
  an independent point-mass integration with scipy (thrust along the instantaneous
  velocity, then along the fixed direction; mass falling at F / (Isp g0)): 0.05 m after 24 h;
- the stored rate is the rate of the stored attitude (finite differences of [BN]);
- the stored torque is what Euler's equation asks for that motion, I w' + w x I w (w' by
  finite differences of the stored rate).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from builders import build, free_space
from propdyn.engine.gnc.mrp import mrp_to_dcm
from propdyn.engine.model import G0
from propdyn.engine.simulate import compile_model, simulate

MU = 3.986004418e14  # earth, as the schema's table
THRUST, ISP, RAMP = 20000.0, 320.0, 1.0
BURN1 = (0.0, 423.676)  # (start, duration) of the built-in leo-to-geo
BURN2 = (19150.267, 159.32)
DIRECTION2 = np.array([0.641497046, -0.641497065, 0.420669769])
DIRECTION2 = DIRECTION2 / np.linalg.norm(DIRECTION2)  # as the schema normalises it
DAY = 86400.0


def leo_to_geo(mass_model: str, duration: float = DAY, output_interval: float = 60.0) -> dict:
    doc = free_space(duration, rtol=1e-12, atol=1e-9, output_interval=output_interval,
                     mass_model=mass_model)
    doc["environment"] = {"central_body": "earth"}
    doc["initial"]["orbit"] = {"a": 6678137.0, "e": 0.0, "i_deg": 28.5, "raan_deg": 45.0,
                               "argp_deg": 0.0, "nu_deg": -15.106067}
    # any initial attitude: the first burn starts at t = 0 and slaves it at once
    doc["initial"]["attitude"] = {"sigma_BN": [0.1, 0.2, -0.3], "omega_BN_B": [0.0, 0.0, 0.0]}
    doc["hub"] = {"mass": 1150.0, "r_BcB_B": [0.0, 0.0, 0.0],
                  "inertia_Bc_B": [[2200.0, 0.0, 0.0], [0.0, 2200.0, 0.0], [0.0, 0.0, 1400.0]]}
    doc["tank"] = [{"name": "main", "model": "constant_volume", "mass": 3850.0,
                    "r_TB_B": [0.0, 0.0, 0.0], "radius": 0.95}]
    doc["thruster"] = [{"name": "main", "r_NB_B": [0.0, 0.0, -1.9], "exhaust_B": [0.0, 0.0, -1.0],
                        "thrust": THRUST, "isp": ISP, "exit_radius": 0.45, "model": "ramping",
                        "ramp_time": RAMP, "feed": {"main": 1.0}}]
    doc["burn"] = [{"thruster": "main", "start": BURN1[0], "duration": BURN1[1],
                    "attitude": "velocity"},
                   {"thruster": "main", "start": BURN2[0], "duration": BURN2[1],
                    "direction_N": DIRECTION2.tolist()}]
    return doc


def level(t, start, duration):
    return (np.clip((t - start) / RAMP, 0.0, 1.0)
            - np.clip((t - start - duration) / RAMP, 0.0, 1.0))


def point_mass(r0, v0, m0, t_end):
    """Independent: a point mass under two-body gravity, thrust along v (burn 1) and along
    DIRECTION2 (burn 2), mass rate -F / (Isp g0); integrated piecewise between the ramp
    corners (the thrust law is smooth inside each piece)."""
    def f(t, y):
        r, v, m = y[:3], y[3:6], y[6]
        u1, u2 = level(t, *BURN1), level(t, *BURN2)
        F = THRUST * (u1 + u2)
        d = v / np.linalg.norm(v) if u1 > 0.0 else DIRECTION2
        a = -MU * r / np.linalg.norm(r) ** 3 + (F / m) * d
        return np.concatenate([v, a, [-F / (ISP * G0)]])

    corners = sorted({0.0, t_end, *[s + k for s, d in (BURN1, BURN2)
                                    for k in (0.0, RAMP, d, d + RAMP)]})
    y = np.concatenate([r0, v0, [m0]])
    for lo, hi in zip(corners[:-1], corners[1:]):
        if hi > t_end or hi <= lo:
            continue
        y = solve_ivp(f, (lo, hi), y, method="DOP853", rtol=1e-13, atol=1e-10).y[:, -1]
    return y


def run(doc):
    r = simulate(compile_model(build(doc)))
    assert r.status == "complete", r.message
    return r


@pytest.mark.slow
def test_quasi_static_leo_to_geo_follows_the_point_mass_to_5_cm_after_a_day():
    r = run(leo_to_geo("quasi-static"))
    full = run(leo_to_geo("full"))
    np.testing.assert_array_equal(r["hub/r_CB_B"], 0.0)  # C stays at B: a point mass
    assert r.time[0] == 0.0 and r["hub/mass"][0] == 5000.0
    y = point_mass(r["hub/r_CN_N"][0], r["hub/v_CN_N"][0], r["hub/mass"][0], DAY)
    miss = np.linalg.norm(r["hub/r_CN_N"][-1] - y[:3])
    miss_v = np.linalg.norm(r["hub/v_CN_N"][-1] - y[3:6])
    full_miss = np.linalg.norm(full["hub/r_CN_N"][-1] - y[:3])
    full_miss_v = np.linalg.norm(full["hub/v_CN_N"][-1] - y[3:6])
    print(f"\nafter 24 h: quasi-static - point mass {miss:.3e} m, {miss_v:.3e} m/s; "
          f"full - point mass {full_miss:.3f} m, {full_miss_v:.3e} m/s; "
          f"mass {r['hub/mass'][-1]:.6f} vs {y[6]:.6f} kg; "
          f"|r| {np.linalg.norm(y[:3]) / 1e3:.1f} km")
    assert np.linalg.norm(y[:3]) > 4.0e7  # it reached GEO: the check is not vacuous
    assert miss < 0.05
    assert r["hub/mass"][-1] == pytest.approx(y[6], rel=1e-12)
    assert full_miss > 10 * miss  # the jet's Coriolis force is real physics


def test_slaved_attitude_rate_and_torque_are_those_of_the_reference():
    """Burn 1 alone (60 s, sampled at 0.05 s): the thrust axis is on the velocity at every
    sample, omega is the rate of the attitude, and the stored torque is I w' + w x I w."""
    r = run(leo_to_geo("quasi-static", duration=60.0, output_interval=0.05))
    t = r.time
    BN = np.array([mrp_to_dcm(s) for s in r["hub/sigma_BN"]])
    thrust_N = BN[:, 2, :]  # body z (the thrust direction) in N: third row of [BN]
    v = r["hub/v_BN_N"]
    cos = np.einsum("ni,ni->n", thrust_N, v) / np.linalg.norm(v, axis=1)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    assert np.max(angle) < 1e-7  # arccos near 1: this is round-off (1e-16 in cos)
    # omega from the attitude: [w~] = -[BN]' [BN]^T, central differences
    dBN = (BN[2:] - BN[:-2]) / (t[2:] - t[:-2])[:, None, None]
    W = -np.einsum("nij,nkj->nik", dBN, BN[1:-1])
    w_fd = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    w = r["hub/omega_BN_B"]
    assert np.linalg.norm(w[0]) > 1e-3  # turning with the velocity (~1.16e-3 rad/s)
    err = np.max(np.linalg.norm(w_fd - w[1:-1], axis=1)) / np.max(np.linalg.norm(w, axis=1))
    # the torque: Euler's equation for a body whose inertia about C = B is I (quasi-static:
    # no I' term), w' by central differences of the stored rate
    I = r["hub/inertia_C_B"]
    wdot = (w[2:] - w[:-2]) / (t[2:] - t[:-2])[:, None]
    wm = w[1:-1]
    Im = I[1:-1]
    tau_euler = np.einsum("nij,nj->ni", Im, wdot) + np.cross(wm, np.einsum("nij,nj->ni", Im, wm))
    tau = r["control/prescribed_torque_B"][1:-1]
    steady = (t[1:-1] > 1.5)  # away from the ramp corner at 1 s (w' jumps there)
    tau_err = np.max(np.linalg.norm(tau - tau_euler, axis=1)[steady]) / np.max(
        np.linalg.norm(tau[steady], axis=1))
    print(f"\nslaved: rate vs d[BN]/dt {err:.1e}, torque vs Euler {tau_err:.1e}, "
          f"|tau| {np.max(np.linalg.norm(tau, axis=1)):.3e} N m")
    assert err < 1e-6
    assert np.max(np.linalg.norm(tau, axis=1)) > 1e-5  # not vacuous
    assert tau_err < 1e-4


def test_fixed_direction_burn_needs_the_torque_of_the_offset_thrust():
    """direction_N with the nozzle off the centre of mass: omega = 0 throughout, and the
    torque holding the attitude cancels the thrust's torque about C: -(r_N - c) x F."""
    doc = free_space(20.0, output_interval=0.5)
    doc["tank"] = [{"name": "t", "model": "constant_volume", "mass": 100.0,
                    "r_TB_B": [0.05, 0.1, 0.2], "radius": 0.4}]
    doc["thruster"] = [{"name": "m", "r_NB_B": [0.1, -0.05, -1.0], "exhaust_B": [0.0, 0.0, -1.0],
                        "thrust": 200.0, "isp": 300.0, "exit_radius": 0.05, "feed": {"t": 1.0}}]
    d = np.array([0.2, 0.5, -0.8]) / np.linalg.norm([0.2, 0.5, -0.8])
    doc["burn"] = [{"thruster": "m", "start": 2.0, "duration": 15.0, "direction_N": d.tolist()}]
    doc["initial"]["orbit"] = {"r_BN_N": [0.0, 0.0, 0.0], "v_BN_N": [0.0, 0.0, 0.0]}
    r = run(doc)
    during = (r.time > 2.0) & (r.time < 17.0)
    assert np.max(np.abs(r["hub/omega_BN_B"][during])) == 0.0
    F_B = np.array([0.0, 0.0, 200.0])
    arm = np.array([0.1, -0.05, -1.0]) - r["hub/r_CB_B"][during]
    expected = -np.cross(arm, F_B)
    np.testing.assert_allclose(r["control/prescribed_torque_B"][during], expected,
                               rtol=1e-10, atol=1e-9)
    BN = np.array([mrp_to_dcm(s) for s in r["hub/sigma_BN"][during]])
    np.testing.assert_allclose(BN[:, 2, :], np.broadcast_to(d, (during.sum(), 3)), atol=1e-14)
    assert np.all(r["control/prescribed_torque_B"][r.time < 2.0] == 0.0)


def test_a_pointed_segment_without_its_frame_is_refused():
    """Segment.point_R None (a run without pointed burns) compiles no slaved passes: a
    segment built by hand with a point_mode but no point_R raises instead of leaving the
    derivative unwritten."""
    from propdyn.engine.compile import compile_model
    from propdyn.engine.model import POINT_FIXED, Segment, new_workspace
    from propdyn.engine.stepping.segment import rhs
    from tests.engine.builders import build, free_space
    model = compile_model(build(free_space(10.0)))
    k = model.kernel
    seg = Segment(0.0, np.zeros(0), np.zeros(0), model.A0.copy(), model.pend_P0_B,
                  np.zeros(3), np.zeros(3), new_workspace(k), POINT_FIXED)
    with pytest.raises(ValueError, match="needs point_R"):
        rhs(0.0, model.x0.copy(), k, seg)
