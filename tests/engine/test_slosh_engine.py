"""Issue 3 proofs THROUGH THE ENGINE: spherical-pendulum slosh (seed 002) in `simulate`.

tests/engine/effectors/test_pendulums.py proves the pendulum kernels with a test-local hub;
here every run goes through the scenario schema, `compile_model` and `simulate`, and is
judged from the result's series alone:

1. the GPS case of the paper (built-in `gps-slosh`) over one full orbit: orbital and
   rotational energy and angular momentum to 1e-10 (DOP853), fourth order with RK4;
2. PSD damping: rotational energy falls monotonically by exactly the damper's work, angular
   momentum holds;
3. pendulums in two tanks draining through ramping thrusters: mass bookkeeping exact, the
   closed system (spacecraft + exhaust) conserves momentum, the same mass leaves whatever
   the partition between a tank's rigid part and its pendulums;
4. many pendulum-frame switches: energy, momentum, l and l' continuous across them;
5. an analytic limit: the small-oscillation frequency of a pendulum behind a hub pushed by a
   real thruster, with the effective-mass and finite-hub-inertia corrections, to 1e-6.

Independent check of the rotational quantities. The engine's diagnostics are one
implementation of eqs. 69-72; `about_c` below computes the angular momentum about C and the
kinetic energy about C again from the STATE series only (attitude, hub rate, pendulum angles,
rates and l_B), with this file's own mass properties. The pendulum frame, which the engine
re-bases at every switch and does not output, is recovered from the samples: between two
switches it is fixed, and l_B = l P^T e(phi, theta) for every sample of such a run (a
Kabsch fit, exact to round-off, checked sample by sample).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.interpolate import CubicSpline

from builders import (
    CLOSED_PAIRS, build, closed_system_drift, free_space, rel_drift, rotation, run, unit,
)
from propdyn.engine.model import G0
from propdyn.engine.simulate import compile_model
from propdyn.scenarios.load import load_scenario

MU_EARTH = 3.986004418e14  # [m^3/s^2] propdyn's earth (schema.CENTRAL_BODIES)
A_GPS = 26560.6e3  # [m] seed 002
ORBIT = float(2.0 * np.pi * np.sqrt(A_GPS**3 / MU_EARTH))  # one period, 43079.217... s
GPS_HUB = {"mass": 3400.0, "r_BcB_B": [0.0, 0.0, 0.0],
           "inertia_Bc_B": np.diag([2688.8333333333335, 4193.333333333333,
                                    5046.166666666666])}


# ------------------------------------------------------------------------------ helpers
def gps(**simulation) -> dict:
    """The built-in gps-slosh scenario as a TOML dict, with [simulation] entries replaced."""
    doc = load_scenario("gps-slosh").data
    doc["simulation"].update(simulation)
    if doc["simulation"].get("integrator") == "rk4":
        doc["simulation"].pop("rtol", None)
        doc["simulation"].pop("atol", None)
    return doc


def mrp_to_dcm(s) -> np.ndarray:
    """[BN] from sigma_BN (Schaub & Junkins eq. 3.153)."""
    s = np.asarray(s, float)
    st = np.array([[0.0, -s[2], s[1]], [s[2], 0.0, -s[0]], [-s[1], s[0], 0.0]])
    s2 = s @ s
    return np.eye(3) + (8.0 * st @ st - 4.0 * (1.0 - s2) * st) / (1.0 + s2) ** 2


def _rod_unit_in_P(phi, theta):
    """e in P components (seed eq. 6) and the unit vectors along phi and theta."""
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    e = np.stack([ct * cp, ct * sp, -st], axis=-1)
    u_phi = np.stack([-sp, cp, np.zeros_like(phi)], axis=-1)
    u_theta = np.stack([-st * cp, -st * sp, -ct], axis=-1)
    return e, u_phi, u_theta


def rod_frames(result, name: str, length: float, tol: float = 1e-9):
    """Per sample, the pendulum frame P (rows p1, p2, p3 in B), NaN where it cannot be fixed.

    Consecutive samples share a frame when the angle between their rods is the same in P
    (from the angles) and in B (from l_B). Each run of such samples gets the rotation that
    maps e(phi, theta) onto l_B / l (Kabsch); it must reproduce every sample of the run to
    round-off. Returns (P, number of runs)."""
    phi, theta = result[f"pendulum/{name}/phi"], result[f"pendulum/{name}/theta"]
    e_P = _rod_unit_in_P(phi, theta)[0]
    e_B = result[f"pendulum/{name}/l_B"] / length
    same = np.abs(np.sum(e_P[1:] * e_P[:-1], 1) - np.sum(e_B[1:] * e_B[:-1], 1)) < tol
    edges = [0, *(np.flatnonzero(~same) + 1), len(phi)]
    P = np.full((len(phi), 3, 3), np.nan)
    for a, b in zip(edges[:-1], edges[1:]):
        if b - a < 2:
            continue
        U, S, Vt = np.linalg.svd(e_P[a:b].T @ e_B[a:b])
        if S[1] < 1e-3 * S[0]:  # the run's rods all but parallel: the roll is undetermined
            continue
        R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
        assert np.abs(e_P[a:b] @ R - e_B[a:b]).max() < 1e-12, "a run mixes two frames"
        P[a:b] = R
    return P, len(edges) - 1


def rod_rate_B(result, name: str, length: float, P) -> np.ndarray:
    """l' in B (seed eq. 7) from the angle rates and the recovered frame."""
    phi, theta = result[f"pendulum/{name}/phi"], result[f"pendulum/{name}/theta"]
    _, u_phi, u_theta = _rod_unit_in_P(phi, theta)
    rate_P = length * (np.cos(theta) * result[f"pendulum/{name}/phi_dot"])[:, None] * u_phi \
        + length * result[f"pendulum/{name}/theta_dot"][:, None] * u_theta
    return np.einsum("kij,ki->kj", P, rate_P)


def about_c(result, hub: dict, pendulums: list[dict]):
    """(H about C in N, kinetic energy about C, covered samples), from the states only.

    hub: mass, r_BcB_B, inertia_Bc_B; pendulums: name, mass, length, r_TB_B (rigid hub plus
    point masses: no tanks). Returns NaN where a pendulum frame could not be recovered."""
    n = len(result.time)
    omega, sigma = result["hub/omega_BN_B"], result["hub/sigma_BN"]
    bodies = [(hub["mass"], np.tile(np.asarray(hub["r_BcB_B"], float), (n, 1)), np.zeros((n, 3)))]
    for p in pendulums:
        P, _ = rod_frames(result, p["name"], p["length"])
        r = np.asarray(p["r_TB_B"], float) + result[f"pendulum/{p['name']}/l_B"]
        bodies.append((p["mass"], r, rod_rate_B(result, p["name"], p["length"], P)))
    m = sum(b[0] for b in bodies)
    c = sum(b[0] * b[1] for b in bodies) / m
    cp = sum(b[0] * b[2] for b in bodies) / m
    I_hub = np.asarray(hub["inertia_Bc_B"], float)
    H_N, T = np.empty((n, 3)), np.empty(n)
    for k in range(n):
        h = I_hub @ omega[k]
        t = 0.5 * omega[k] @ I_hub @ omega[k]
        for mass, r, rp in bodies:
            rho = r[k] - c[k]
            v = np.cross(omega[k], rho) + rp[k] - cp[k]
            h = h + mass * np.cross(rho, v)
            t += 0.5 * mass * v @ v
        H_N[k] = mrp_to_dcm(sigma[k]).T @ h
        T[k] = t
    covered = np.isfinite(T)
    return H_N, T, covered


def gps_about_c(result):
    return about_c(result, GPS_HUB, [{"name": "p1", "mass": 500.0, "length": 0.3,
                                      "r_TB_B": [0.1, 0.1, 0.1]}])


# ---------------------------------------------------------------- 1. the GPS case, one orbit
@pytest.fixture(scope="module")
def gps_orbit():
    t0 = time.perf_counter()
    result = run(gps(duration=ORBIT, rtol=1e-13, atol=1e-15))
    return result, time.perf_counter() - t0


def test_gps_one_full_orbit_conserves_energy_and_momentum(gps_orbit):
    """No damping, no thrust, DOP853 at rtol 1e-13: the four seed-002 quantities to 1e-10
    over exactly one period. The rotational angular momentum is judged from the states
    (about_c): the engine's own series carries a round-off floor in orbit (next test)."""
    r, wall = gps_orbit
    H_C, T_C, covered = gps_about_c(r)
    errors = {
        "orbital energy": rel_drift(r["conserved/orbital_energy"]),
        "orbital angular momentum": rel_drift(r["conserved/orbital_angular_momentum_N"]),
        "rotational energy": rel_drift(r["conserved/rotational_energy"]),
        "rotational energy (states)": rel_drift(T_C),
        "rotational angular momentum about C (states)": rel_drift(H_C),
    }
    print(f"\nGPS, one orbit ({ORBIT:.3f} s) in {wall:.2f} s, {r.stats.rhs_evaluations} RHS, "
          f"{r.summary['pendulum_frame_switches']:.0f} frame switches: "
          + ", ".join(f"{k} {v:.1e}" for k, v in errors.items()))
    assert r.time[-1] == ORBIT and covered.all()
    for name, err in errors.items():
        assert err <= 1e-10, (name, err)
    # the independent quantities are the engine's (same definitions, eqs. 69-72), up to the
    # engine's round-off floor in orbit
    assert np.abs(T_C / r["conserved/rotational_energy"] - 1).max() < 1e-10
    assert np.linalg.norm(H_C - r["conserved/rotational_angular_momentum_C_N"], axis=1).max() \
        < 1e-8 * np.linalg.norm(H_C[0])
    # not vacuous: the slosh trades energy with the hub and sweeps through its frames
    omega, I_hub = r["hub/omega_BN_B"], GPS_HUB["inertia_Bc_B"]
    T_hub = 0.5 * np.einsum("ki,ij,kj->k", omega, I_hub, omega)
    assert np.ptp(T_hub) > 0.02 * T_C[0]
    assert r.summary["pendulum_frame_switches"] >= 50
    # one period brings the centre of mass back to its start (one orbit, not about one)
    r_C = r["hub/r_CN_N"]
    assert np.linalg.norm(r_C[-1] - r_C[0]) < 1e-6 * np.linalg.norm(r_C[0])


def test_engine_rotational_angular_momentum_series_to_1e_10_in_orbit(gps_orbit):
    r, _ = gps_orbit
    assert rel_drift(r["conserved/rotational_angular_momentum_C_N"]) <= 1e-10


def _rk4_errors(step: float, span: float) -> dict:
    r = run(gps(duration=span, integrator="rk4", step=step, output_interval=32.0))
    H_C, _, covered = gps_about_c(r)
    assert covered.all()
    return {"rotational energy": rel_drift(r["conserved/rotational_energy"]),
            "orbital energy": rel_drift(r["conserved/orbital_energy"]),
            "rotational angular momentum (states)": rel_drift(H_C)}


def test_gps_rk4_error_falls_at_fourth_order():
    """RK4 over 3200 s of the GPS case (every step lands on the 32 s samples, so the steps
    are exactly h): the conservation errors fall as h^4. The rotational quantities are fitted
    at h = 4, 8, 16 s, the orbital energy (slow: its errors are ~1e-14 there) at 8, 16, 32 s;
    each error is checked to stand well above the round-off floor (the error at h = 1 s)."""
    steps = np.array([1.0, 4.0, 8.0, 16.0, 32.0])
    errors = [_rk4_errors(h, 3200.0) for h in steps]
    fits = {"rotational energy": slice(1, 4), "rotational angular momentum (states)": slice(1, 4),
            "orbital energy": slice(2, 5)}
    for name, sl in fits.items():
        e = np.array([err[name] for err in errors])
        slope = np.polyfit(np.log(steps[sl]), np.log(e[sl]), 1)[0]
        print(f"\nRK4 {name}: errors {e[sl]} at h = {steps[sl]} s (floor {e[0]:.1e}), "
              f"fitted slope {slope:.3f}")
        assert e[sl][0] > 20.0 * e[0]  # far above the round-off floor
        assert 3.6 <= slope <= 4.4, (name, slope)


@pytest.mark.slow
def test_gps_rk4_at_a_tenth_of_a_second_one_orbit():
    """The paper's fixed-step setting: RK4 at 0.1 s over one full orbit, 1e-10 as well."""
    r = run(gps(duration=ORBIT, integrator="rk4", step=0.1))
    H_C, T_C, covered = gps_about_c(r)
    errors = [rel_drift(r["conserved/orbital_energy"]),
              rel_drift(r["conserved/orbital_angular_momentum_N"]),
              rel_drift(r["conserved/rotational_energy"]), rel_drift(H_C)]
    print(f"\nRK4 0.1 s, one orbit: {errors}, {r.stats.wall_seconds:.1f} s")
    assert covered.all() and max(errors) <= 1e-10


# ------------------------------------------------------------------------------ 2. damping
DAMPING_G = np.array([[0.8, 0.1, -0.2], [0.0, 0.5, 0.3], [0.2, -0.1, 0.4]])
DAMPING_AXIS = np.array([1.0, -2.0, 0.5]) / np.sqrt(5.25)
SECOND = {"name": "p2", "mass": 150.0, "length": 0.2, "r_TB_B": [-0.3, 0.2, -0.1],
          "p1_B": unit([0, 1, 1]), "p2_B": unit([0, -1, 1]), "p3_B": [1.0, 0.0, 0.0],
          "phi_dot": 0.02, "theta_dot": -0.03}


def test_damping_dissipates_monotonically_by_the_dampers_work_momentum_holds():
    """The GPS case in orbit with a full-rank PSD damper on its pendulum and a second
    pendulum with a rank-1 (semi-definite) damper: the rotational energy falls at every
    sample, by exactly the work of the dampers (quadrature of l'.D l' from the states), the
    angular momentum about C and the orbital quantities hold to 1e-10."""
    D1 = 20.0 * DAMPING_G @ DAMPING_G.T
    D2 = 14.0 * np.outer(DAMPING_AXIS, DAMPING_AXIS)
    doc = gps(duration=6000.0, output_interval=0.5, rtol=1e-13, atol=1e-15)
    doc["pendulum"][0]["damping"] = D1.tolist()
    doc["pendulum"].append({**SECOND, "damping": D2.tolist()})
    r = run(doc)
    pendulums = [{"name": "p1", "mass": 500.0, "length": 0.3, "r_TB_B": [0.1, 0.1, 0.1]},
                 {k: SECOND[k] for k in ("name", "mass", "length", "r_TB_B")}]
    H_C, T_C, covered = about_c(r, GPS_HUB, pendulums)
    assert covered.all()
    power = np.zeros(len(r.time))
    for p, D in zip(pendulums, (D1, D2)):
        lp = rod_rate_B(r, p["name"], p["length"], rod_frames(r, p["name"], p["length"])[0])
        power += np.einsum("ki,ij,kj->k", lp, D, lp)
    dissipated = simpson(power, x=r.time)
    T_engine = r["conserved/rotational_energy"]
    drop = T_C[0] - T_C[-1]
    print(f"\ndamped GPS, 6000 s: T {T_C[0]:.6f} -> {T_C[-1]:.6f} J, damper work "
          f"{dissipated:.9f} J vs drop {drop:.9f} J, largest rise (states) "
          f"{np.diff(T_C).max():.1e} J, (engine) {np.diff(T_engine).max():.1e} J, "
          f"H_C {rel_drift(H_C):.1e}")
    assert drop > 0.03 * T_C[0]
    assert np.diff(T_C).max() <= 1e-13 * T_C[0]  # monotonic, to round-off
    assert np.diff(T_engine).max() <= 1e-10 * T_C[0]  # the engine's series (floor ~3e-11)
    assert abs(dissipated - drop) <= 1e-6 * drop
    assert rel_drift(H_C) <= 1e-10
    assert rel_drift(r["conserved/orbital_energy"]) <= 1e-10
    assert rel_drift(r["conserved/orbital_angular_momentum_N"]) <= 1e-10


# --------------------------------------------------------------- 3. draining, two tanks
OX0, FU0 = 80.0, 50.0  # initial propellant [kg]
MAIN = {"thrust": 3000.0, "isp": 220.0, "start": 2.0, "duration": 25.0, "throttle": 0.9,
        "feed": {"ox": 0.7, "fu": 0.3}}
SIDE = {"thrust": 40.0, "isp": 180.0, "start": 5.0, "duration": 20.0, "throttle": 0.6,
        "feed": {"fu": 1.0}}
RAMP = 0.5


def draining_craft(ox_shares, fu_share) -> dict:
    """Spinning, free space; tank `ox` (constant volume) carries two pendulums, tank `fu`
    (uniform burn, rotated) one; `main` draws on both, `side` on `fu`; ramping thrusters."""
    doc = free_space(32.0, output_interval=0.25, rtol=1e-12, atol=1e-14)
    doc["hub"] = {"mass": 600.0, "r_BcB_B": [0.1, -0.05, 0.02],
                  "inertia_Bc_B": [[320.0, 8.0, -3.0], [8.0, 280.0, 5.0], [-3.0, 5.0, 240.0]]}
    doc["initial"]["attitude"] = {"sigma_BN": [0.05, -0.1, 0.2],
                                  "omega_BN_B": [0.03, -0.02, 0.15]}
    doc["tank"] = [
        {"name": "ox", "model": "constant_volume", "mass": OX0, "r_TB_B": [0.4, 0.2, -0.3],
         "radius": 0.35},
        {"name": "fu", "model": "uniform_burn", "mass": FU0, "r_TB_B": [-0.35, -0.1, 0.25],
         "dcm_TB": rotation([1, -1, 0.5], 0.6), "radius": 0.25, "half_height": 0.4},
    ]
    doc["pendulum"] = [
        {"name": "ox1", "tank": "ox", "mass": ox_shares[0] * OX0, "length": 0.25,
         "r_TB_B": [0.4, 0.2, -0.3], "p1_B": [0.0, 0.0, -1.0], "p2_B": [0.0, 1.0, 0.0],
         "p3_B": [1.0, 0.0, 0.0], "phi": 0.2, "theta": -0.1, "phi_dot": 0.3, "theta_dot": 0.1},
        {"name": "ox2", "tank": "ox", "mass": ox_shares[1] * OX0, "length": 0.15,
         "r_TB_B": [0.4, 0.2, -0.3], "p1_B": unit([1, 1, 0]), "p2_B": unit([-1, 1, 0]),
         "p3_B": [0.0, 0.0, 1.0], "phi": -0.3, "theta": 0.2, "phi_dot": -0.2,
         "theta_dot": 0.4},
        {"name": "fu1", "tank": "fu", "mass": fu_share * FU0, "length": 0.2,
         "r_TB_B": [-0.35, -0.1, 0.25], "p1_B": [1.0, 0.0, 0.0], "p2_B": [0.0, 1.0, 0.0],
         "p3_B": [0.0, 0.0, 1.0], "phi": 0.1, "theta": 0.3, "phi_dot": 0.5,
         "theta_dot": -0.2},
    ]
    ramp = {"model": "ramping", "ramp_time": RAMP}
    doc["thruster"] = [
        {"name": "main", "r_NB_B": [0.08, -0.03, -1.3], "exhaust_B": unit([0.05, 0.02, -1.0]),
         "thrust": MAIN["thrust"], "isp": MAIN["isp"], "exit_radius": 0.1,
         "feed": MAIN["feed"], **ramp},
        {"name": "side", "r_NB_B": [0.5, 0.6, 0.1], "exhaust_B": [0.0, 1.0, 0.0],
         "thrust": SIDE["thrust"], "isp": SIDE["isp"], "exit_radius": 0.03,
         "feed": SIDE["feed"], **ramp},
    ]
    doc["burn"] = [{"thruster": name, "start": b["start"], "duration": b["duration"],
                    "throttle": b["throttle"]} for name, b in (("main", MAIN), ("side", SIDE))]
    return doc


def burned(burn: dict, t) -> np.ndarray:
    """Closed form of the mass expelled by a ramping burn up to t: the level ramps up over
    RAMP from the start and down over RAMP from the end (schedule.py, ERRATA 7)."""
    flow = burn["throttle"] * burn["thrust"] / (burn["isp"] * G0)

    def ramp_integral(s):
        s = np.clip(s, 0.0, None)
        return np.where(s < RAMP, s * s / (2.0 * RAMP), s - 0.5 * RAMP)

    t = np.asarray(t, float)
    return flow * (ramp_integral(t - burn["start"])
                   - ramp_integral(t - burn["start"] - burn["duration"]))


def mass_properties(r, doc) -> tuple[np.ndarray, np.ndarray]:
    """c and the inertia about C from the hub, each tank's rigid part and each pendulum,
    the pendulum masses taken as their share of their tank's CURRENT propellant."""
    hub = doc["hub"]
    n = len(r.time)
    tanks = {t["name"]: t for t in doc["tank"]}
    carried = {name: sum(p["mass"] for p in doc["pendulum"] if p["tank"] == name) / t["mass"]
               for name, t in tanks.items()}
    parts = []  # (mass (n,), position in B (n, 3), inertia about own centre in B (n, 3, 3))
    parts.append((np.full(n, hub["mass"]), np.tile(hub["r_BcB_B"], (n, 1)),
                  np.tile(np.asarray(hub["inertia_Bc_B"], float), (n, 1, 1))))
    for name, t in tanks.items():
        m_rigid = (1.0 - carried[name]) * r[f"tank/{name}/mass"]
        if t["model"] == "constant_volume":
            I_T = np.diag([0.4 * t["radius"] ** 2] * 3)
        else:  # uniform_burn, seed 000 eqs. 101-103
            a11 = t["radius"] ** 2 / 4 + t["half_height"] ** 2 / 3
            I_T = np.diag([a11, a11, t["radius"] ** 2 / 2])
        TB = np.asarray(t.get("dcm_TB", np.eye(3)), float)
        I_B = TB.T @ I_T @ TB  # v_T = [TB] v_B
        parts.append((m_rigid, r[f"tank/{name}/r_TcB_B"], m_rigid[:, None, None] * I_B))
    for p in doc["pendulum"]:
        m_p = p["mass"] / tanks[p["tank"]]["mass"] * r[f"tank/{p['tank']}/mass"]
        parts.append((m_p, np.asarray(p["r_TB_B"]) + r[f"pendulum/{p['name']}/l_B"],
                      np.zeros((n, 3, 3))))
    m = sum(part[0] for part in parts)
    c = sum(part[0][:, None] * part[1] for part in parts) / m[:, None]
    I_C = np.zeros((n, 3, 3))
    for mass, pos, I_own in parts:
        rho = pos - c
        I_C += I_own + mass[:, None, None] * (np.einsum("ki,ki->k", rho, rho)[:, None, None]
                                              * np.eye(3) - np.einsum("ki,kj->kij", rho, rho))
    return c, I_C


@pytest.fixture(scope="module")
def two_partitions():
    few = ((0.2, 0.1), 0.5)  # the pendulums carry 30 % of `ox` and half of `fu`
    all_ = ((0.6, 0.4), 0.9)  # ... all of `ox` (no rigid part left) and 90 % of `fu`
    docs = [draining_craft(*few), draining_craft(*all_)]
    return [(doc, run(doc)) for doc in docs]


@pytest.mark.parametrize("which", [0, 1])
def test_draining_pendulums_mass_bookkeeping_is_exact(two_partitions, which):
    doc, r = two_partitions[which]
    t = r.time
    used = {"main": burned(MAIN, t), "side": burned(SIDE, t)}
    m0 = doc["hub"]["mass"] + OX0 + FU0
    # each nozzle expelled the closed-form integral of its ramped flow, at every sample
    for name in used:
        assert np.abs(r[f"thruster/{name}/propellant_used"] - used[name]).max() < 1e-12 * m0
    # each tank lost its share of what its nozzles burned ([A] columns)
    ox = OX0 - MAIN["feed"]["ox"] * used["main"]
    fu = FU0 - MAIN["feed"]["fu"] * used["main"] - used["side"]
    assert np.abs(r["tank/ox/mass"] - ox).max() < 1e-12 * m0
    assert np.abs(r["tank/fu/mass"] - fu).max() < 1e-12 * m0
    # the spacecraft mass: hub + tanks (pendulums included in their tank), and it falls at
    # the rate the nozzles burn
    assert np.abs(r["hub/mass"] - (doc["hub"]["mass"] + ox + fu)).max() < 1e-12 * m0
    rates = r["thruster/main/mass_rate"] + r["thruster/side/mass_rate"]
    assert np.abs(r["hub/mass_rate"] - rates).max() < 1e-12 * np.abs(rates).max()
    assert r["hub/mass"][0] - r["hub/mass"][-1] > 25.0  # a real drain (a third of `ox`)
    # the pendulum masses shrink with their tank: the centre of mass and the inertia about C
    # rebuilt with pendulum mass = share x tank propellant are the engine's
    c, I_C = mass_properties(r, doc)
    assert np.abs(r["hub/r_CB_B"] - c).max() < 1e-12
    assert np.abs(r["hub/inertia_C_B"] - I_C).max() < 1e-10 * np.abs(I_C).max()
    # ... and would not be with constant pendulum masses (the check can fail)
    c_frozen = _centre_with_constant_pendulum_masses(r, doc)
    assert np.abs(r["hub/r_CB_B"] - c_frozen).max() > 1e-4


def _centre_with_constant_pendulum_masses(r, doc):
    m = doc["hub"]["mass"] * np.ones(len(r.time))
    q = doc["hub"]["mass"] * np.tile(doc["hub"]["r_BcB_B"], (len(r.time), 1))
    for t in doc["tank"]:
        share = sum(p["mass"] for p in doc["pendulum"] if p["tank"] == t["name"]) / t["mass"]
        m_rigid = r[f"tank/{t['name']}/mass"] - share * t["mass"]
        m = m + m_rigid
        q = q + m_rigid[:, None] * r[f"tank/{t['name']}/r_TcB_B"]
    for p in doc["pendulum"]:
        m = m + p["mass"]
        q = q + p["mass"] * (np.asarray(p["r_TB_B"]) + r[f"pendulum/{p['name']}/l_B"])
    return q / m[:, None]


@pytest.mark.parametrize("which", [0, 1])
def test_draining_pendulums_closed_system_conserves_momentum(two_partitions, which):
    """Spacecraft (flow lines from each pendulum and rigid part included) + exhaust: linear
    and angular momentum about N constant to 1e-9, as tests/engine/test_conservation.py."""
    _, r = two_partitions[which]
    for inside, out in CLOSED_PAIRS:
        err, scale = closed_system_drift(r, inside, out)
        print(f"\npartition {which}: {inside} + exhaust, drift {err:.1e}")
        assert err < 1e-9, (inside, err)
        assert np.linalg.norm(r[out][-1]) > 0.1 * scale  # the exhaust carries a lot away
    assert np.ptp(r["hub/omega_BN_B"], axis=0).max() > 1e-3  # the firing disturbs it
    assert r.summary["pendulum_frame_switches"] > 0


def test_the_same_mass_leaves_whatever_the_partition(two_partitions):
    (_, a), (_, b) = two_partitions
    assert np.array_equal(a.time, b.time)
    scale = a["hub/mass"][0]
    assert np.abs(a["hub/mass"] - b["hub/mass"]).max() < 1e-12 * scale
    for name in ("main", "side"):
        assert np.abs(a[f"thruster/{name}/propellant_used"]
                      - b[f"thruster/{name}/propellant_used"]).max() < 1e-12 * scale
    # while the motion differs (the partition matters to the dynamics, not to the mass)
    assert np.abs(a["hub/omega_BN_B"] - b["hub/omega_BN_B"]).max() > 1e-4


def _dry_tank_model():
    doc = free_space(40.0, output_interval=0.5)
    doc["tank"] = [{"name": "a", "model": "constant_volume", "mass": 10.0,
                    "r_TB_B": [0.3, 0.1, -0.2], "radius": 0.3}]
    doc["thruster"] = [{"name": "m", "r_NB_B": [0.0, 0.0, -1.0], "exhaust_B": [0.0, 0.0, -1.0],
                        "thrust": 1000.0, "isp": 200.0, "exit_radius": 0.05,
                        "feed": {"a": 1.0}, "model": "ramping", "ramp_time": 0.5}]
    doc["burn"] = [{"thruster": "m", "start": 1.0, "duration": 30.0}]  # empties at ~20.9 s
    doc["pendulum"] = [{"name": "p", "mass": 4.0, "length": 0.2, "r_TB_B": [0.3, 0.1, -0.2],
                        "p1_B": [0.0, 0.0, -1.0], "p2_B": [0.0, 1.0, 0.0],
                        "p3_B": [1.0, 0.0, 0.0], "phi": 0.1, "theta": 0.05, "tank": "a"}]
    return doc


def test_state_derivative_stays_finite_when_a_pendulums_tank_is_empty():
    from propdyn.engine.stepping.segment import rhs
    from propdyn.engine.simulate import _Run

    model = compile_model(build(_dry_tank_model()))
    run_ = _Run(model)
    x = model.x0.copy()
    x[model.kernel.i_tank] = 0.0  # what simulate does at the tank-empty event
    run_.empty[0] = True
    xdot = rhs(25.0, x, model.kernel, run_.segment(25.0, 31.0))
    assert np.isfinite(xdot).all()


_HANG_PROBE = textwrap.dedent("""
    import numpy as np
    from propdyn.engine.simulate import compile_model, simulate
    from propdyn.scenarios.load import load_scenario
    model = compile_model(load_scenario("gps-slosh", ["simulation.duration=100.0"]).scenario)
    model.x0[9] = np.nan  # any NaN in the state derivative
    result = simulate(model)
    print("returned", result.status)
""")


@pytest.mark.slow
def test_a_nan_derivative_ends_the_run_instead_of_hanging():
    try:
        out = subprocess.run([sys.executable, "-c", _HANG_PROBE], capture_output=True,
                             text=True, timeout=45, env=os.environ.copy())
    except subprocess.TimeoutExpired:
        pytest.fail("simulate() did not return within 45 s on a NaN state")
    assert "returned failed" in out.stdout, out.stdout + out.stderr


# ------------------------------------------------------------------- 4. many frame switches
def switching_craft(integrator: str) -> dict:
    """The GPS hub and pendulum in free space, hub tumbling at ~1.4 rad/s, rod swinging at
    2 rad/s: the pendulum frame is re-based every ~0.3 s."""
    doc = gps(duration=120.0, output_interval=0.005, integrator=integrator,
              **({"step": 0.005} if integrator == "rk4" else {"rtol": 1e-12, "atol": 1e-14}))
    doc["environment"] = {"central_body": "none"}
    doc["initial"].pop("orbit")
    doc["initial"]["attitude"]["omega_BN_B"] = [1.0, -0.6, 0.8]
    doc["pendulum"][0].update(phi_dot=0.7, theta_dot=2.0)
    return doc


@pytest.mark.parametrize("integrator, tol, tol_p", [("dop853", 1e-10, 1e-10), ("rk4", 1e-8, 1e-7)])
def test_many_frame_switches_keep_energy_momentum_l_and_l_prime_continuous(integrator, tol,
                                                                           tol_p):
    """Free space, ~110 switches in 120 s, sampled every 5 ms: rotational energy, angular
    momentum about C and linear momentum conserved (so continuous across every switch),
    the same from the states with l' rebuilt from the post-switch rates, and l, l' smooth
    (no jump anywhere) while the angles jump at each switch (ERRATA 15)."""
    r = run(switching_craft(integrator))
    switches = r.summary["pendulum_frame_switches"]
    theta = r["pendulum/p1/theta"]
    resets = np.flatnonzero(np.abs(np.diff(theta)) > 0.2)  # sample pairs across a switch
    H_C, T_C, covered = gps_about_c(r)
    P, runs = rod_frames(r, "p1", 0.3)
    l = r["pendulum/p1/l_B"]
    lp = rod_rate_B(r, "p1", 0.3, P)
    # sixth differences of a smooth series at 5 ms are ~1e-10 here; a jump d adds up to 20 d
    d6_l = np.abs(np.diff(l, 6, axis=0)).max()
    d6_lp = np.nanmax(np.abs(np.diff(lp, 6, axis=0)))
    energy = r["conserved/rotational_energy"]
    momentum = r["conserved/rotational_angular_momentum_C_N"]
    jump_T = np.abs(energy[resets + 1] - energy[resets]).max() / energy[0]
    jump_H = np.linalg.norm(momentum[resets + 1] - momentum[resets], axis=1).max() \
        / np.linalg.norm(momentum[0])
    print(f"\n{integrator}: {switches:.0f} switches ({len(resets)} seen between samples, "
          f"{runs} frame runs), drift T {rel_drift(energy):.1e} H {rel_drift(momentum):.1e} "
          f"(states: T {rel_drift(T_C[covered]):.1e} H {rel_drift(H_C[covered]):.1e}), "
          f"largest jump across a switch T {jump_T:.1e} H {jump_H:.1e}, 6th differences "
          f"l {d6_l:.1e} m, l' {d6_lp:.1e} m/s, coverage {covered.mean():.3f}")
    assert switches >= 100 and len(resets) >= 0.9 * switches
    # energy and momentum: conserved over the run, so nothing jumps at a switch
    assert rel_drift(energy) <= tol and rel_drift(momentum) <= tol
    assert rel_drift(r["conserved/linear_momentum_N"]) <= tol_p
    assert jump_T <= tol and jump_H <= tol
    # the same from the states: l' rebuilt from the post-switch rates (eqs. 73-74)
    assert covered.mean() > 0.95
    assert rel_drift(T_C[covered]) <= tol and rel_drift(H_C[covered]) <= tol
    # l and l' are continuous: no jump of more than ~1e-10 m (m/s) anywhere
    assert d6_l <= 1e-9 and d6_lp <= 5e-9
    # while the angles jump at every switch (the series are not trivially smooth)
    assert np.abs(np.diff(theta)).max() > 0.5


# -------------------------------------------------------- 5. an analytic limit, under thrust
def thrust_pendulum_frequency(M: float, J: float, m: float, L: float, D: float, F: float):
    """Small planar oscillation of a pendulum behind a free hub pushed by a BODY-FIXED thrust
    F through the hub's centre of mass (derived here; test_pendulums.py has the inertially
    fixed force).

    Hub: mass M, inertia J about its centre of mass (swing axis); pivot at D < 0 behind it on
    the thrust axis; point mass m on a rod of length L. Axial acceleration a0 = F/(M+m), rod
    tension k = m a0. Linearised, with psi the hub angle, alpha the absolute rod angle, y the
    lateral position of the hub centre:
        M y''                    = F psi - k alpha     (the thrust turns with the hub)
        J psi''                  = k D (psi - alpha)   (rod force at the pivot)
        m (y'' + D psi'' - L alpha'') = k alpha
    Eliminating y'': J m L w^4 = w^2 (J b + k m D (D - L)), b = m F / M, i.e. a zero mode
    (the hub may point anywhere) and
        w^2 = (F / L) [1/M + m D (D - L) / ((M + m) J)],
    which for J -> inf is the effective-mass law w^2 = F / (M L) = (a0/L) (M + m)/M.
    The rod angle in the hub, phi = alpha - psi, has no zero-mode part: it oscillates at w.
    """
    return np.sqrt(F / L * (1.0 / M + m * D * (D - L) / ((M + m) * J)))


def inertial_force_frequency(M, J, m, L, D, F):
    """test_pendulums.py's closed form (inertially fixed force), for contrast."""
    k, mu = m * F / (M + m), M * m / (M + m)
    a, b, c = J * mu * L, k * (mu * D * L - mu * D * D - J), -k * k * D
    return np.sqrt((-b + np.sqrt(b * b - 4 * a * c)) / (2 * a))


@pytest.mark.parametrize("J", [4.0, 1e12])
def test_small_oscillation_frequency_under_real_thrust(J):
    """A real thruster on the hub's axis pushes hub + pendulum; the measured frequency of the
    rod angle (30 periods, spline zero crossings) matches the closed form to 1e-6. The tank
    (constant volume, at the hub's centre of mass) is part of the hub; Isp = 1e9 s makes the
    propellant burned over the run negligible (checked)."""
    M_hub, m, L, D, F = 20.0, 4.0, 0.5, -0.4, 12.0
    m_tank, R_tank = 2.0, 0.2
    M = M_hub + m_tank
    J_rigid = J + 0.4 * m_tank * R_tank**2  # constant-volume sphere about its centre
    w = thrust_pendulum_frequency(M, J_rigid, m, L, D, F)
    period = 2 * np.pi / w
    rc = [0.3, -0.2, 0.15]  # B away from the hub's centre of mass
    doc = free_space(30.5 * period, rtol=1e-12, atol=1e-14, output_interval=period / 64)
    doc["hub"] = {"mass": M_hub, "r_BcB_B": rc,
                  "inertia_Bc_B": [[0.6 * J, 0.0, 0.0], [0.0, 0.7 * J, 0.0], [0.0, 0.0, J]]}
    doc["tank"] = [{"name": "t", "model": "constant_volume", "mass": m_tank, "r_TB_B": rc,
                    "radius": R_tank}]
    doc["thruster"] = [{"name": "push", "r_NB_B": [rc[0] - 1.0, rc[1], rc[2]],
                        "exhaust_B": [-1.0, 0.0, 0.0], "thrust": F, "isp": 1e9,
                        "exit_radius": 0.05, "feed": {"t": 1.0}}]
    doc["burn"] = [{"thruster": "push", "start": 0.0, "duration": 30.5 * period}]
    doc["pendulum"] = [{"name": "p", "mass": m, "length": L, "r_TB_B": [rc[0] + D, rc[1], rc[2]],
                        "p1_B": [-1.0, 0.0, 0.0], "p2_B": [0.0, -1.0, 0.0],
                        "p3_B": [0.0, 0.0, 1.0], "phi": 1e-4}]
    r = run(doc)
    spline = CubicSpline(r.time, r["pendulum/p/phi"])
    up = [t for t in spline.roots(extrapolate=False) if spline(t, 1) > 0]
    measured = 2 * np.pi * (len(up) - 1) / (up[-1] - up[0])
    print(f"\nJ={J:g}: w closed form {w:.12f}, measured {measured:.12f} rad/s, rel "
          f"{abs(measured / w - 1):.1e}; J->inf law {np.sqrt(F / (M * L)):.6f}, "
          f"inertial-force form {inertial_force_frequency(M, J_rigid, m, L, D, F):.6f}")
    assert len(up) >= 30
    assert abs(measured / w - 1) <= 1e-6
    assert r.summary["propellant_used"] < 1e-8 * (M + m)  # the mass change is negligible
    assert np.abs(r["pendulum/p/theta"]).max() < 1e-12  # planar
    assert np.linalg.norm(r["hub/v_CN_N"][-1]) > 50.0  # the thrust really pushes
    if J < 1e6:  # the finite-inertia term and the body-fixed thrust matter at 1e-6
        assert abs(np.sqrt(F / (M * L)) / w - 1) > 1e-2
        assert abs(inertial_force_frequency(M, J_rigid, m, L, D, F) / w - 1) > 1e-2
    else:
        assert abs(np.sqrt(F / (M * L)) / w - 1) < 1e-9
