"""Pressure-fed propulsion in the engine (issue 16): the tank's pressure from its mass, the
thrust and flow from the feed pressure at every evaluation, events located exactly; each
proof against something independent (closed forms, scipy, finite differences,
conservation, Tsiolkovsky)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from propdyn.engine import pressure_formulas as pf
from propdyn.engine.effectors.contract import C, CDOT, MU, MUDOT, NU
from propdyn.engine.effectors.tanks import TK_MDDOT, TK_MDOT
from propdyn.engine.formulas import G0
from tests.engine.builders import (
    CLOSED_PAIRS, build, closed_system_drift, free_space, run, unit,
)

V, RHO, M0, P0, F0, ISP = 0.040, 1000.0, 30.0, 2.4e6, 100.0, 220.0
VG0 = V - M0 / RHO
RADIUS = (3 * V / (4 * math.pi)) ** (1 / 3)  # an emptying sphere of 40 l


def blowdown_craft(duration=2000.0, performance=None, exponent=1.0, ramp=None,
                   nozzle=(0.0, 0.0, -0.8), exhaust=(0.0, 0.0, -1.0), spin=(0.0, 0.0, 0.0),
                   burns=((0.0, 3000.0),), **sim):
    """A 100 kg craft, one 40 l emptying tank of 30 kg (rho 1000) blowing down from 2.4 MPa;
    by default thrust proportional to pressure (GMAT polynomial F = C2 P, 100 N at 2.4 MPa)
    at constant Isp."""
    doc = free_space(duration, output_interval=10.0, **sim)
    doc["hub"]["mass"] = 100.0
    doc["initial"]["attitude"]["omega_BN_B"] = list(spin)
    doc["tank"] = [{"name": "main", "model": "emptying", "mass": M0, "r_TB_B": [0.1, 0.05, 0.2],
                    "radius": RADIUS, "density": RHO,
                    "pressurisation": {"model": "blowdown", "pressure": P0,
                                       "polytropic_exponent": exponent}}]
    if performance is None:
        performance = {"model": "polynomial", "thrust_coefficients": [0.0, F0 / (P0 / 1e3)],
                       "isp_coefficients": [ISP]}
    thr = {"name": "main", "r_NB_B": list(nozzle), "exhaust_B": list(exhaust),
           "thrust": F0, "isp": ISP, "exit_radius": 0.02, "feed": {"main": 1.0},
           "performance": performance}
    if ramp:
        thr.update(model="ramping", ramp_time=ramp)
    doc["thruster"] = [thr]
    doc["burn"] = [{"thruster": "main", "start": s, "duration": d} for s, d in burns]
    return doc


def empty_time(r) -> float:
    [t] = [float(re.match(r"t=(\S+) s", e).group(1)) for e in r.stats.events
           if "empty" in e]
    return t


def closed_form_residual(m, t):
    """V m - m^2/(2 rho) - [V m0 - m0^2/(2 rho) - F0 Vg0 t/(Isp g0)], relative."""
    lhs = V * m - m**2 / (2 * RHO)
    rhs = V * M0 - M0**2 / (2 * RHO) - F0 * VG0 * t / (ISP * G0)
    return (lhs - rhs) / (V * M0)


T_EMPTY = (V * M0 - M0**2 / (2 * RHO)) * ISP * G0 / (F0 * VG0)


def test_isothermal_blowdown_mass_history_in_closed_form():
    r = run(blowdown_craft())
    m, t = r["tank/main/mass"], r.time
    firing = m > 0.0
    assert np.max(np.abs(closed_form_residual(m[firing], t[firing]))) < 1e-9
    assert empty_time(r) == pytest.approx(T_EMPTY, rel=5e-9)  # (9 digits in the event)
    assert np.all(m[t > T_EMPTY] == 0.0) and np.all(r["thruster/main/thrust"][t > T_EMPTY] == 0.0)
    # thrust proportional to pressure, at constant Isp
    on = firing & (t > 0.0)
    np.testing.assert_allclose(r["thruster/main/thrust"][on],
                               F0 * r["tank/main/pressure"][on] / P0, rtol=1e-12)
    np.testing.assert_allclose(r["thruster/main/isp"][on], ISP, rtol=1e-14)
    np.testing.assert_allclose(r["thruster/main/feed_pressure"][on], r["tank/main/pressure"][on],
                               rtol=1e-15)


def test_boyle_at_every_output_sample():
    r = run(blowdown_craft())
    m, p, vg = r["tank/main/mass"], r["tank/main/pressure"], r["tank/main/ullage_volume"]
    np.testing.assert_allclose(vg, V - m / RHO, rtol=1e-13)
    np.testing.assert_allclose(p * vg, P0 * VG0, rtol=1e-13)
    np.testing.assert_allclose(r["tank/main/gas_temperature"], 293.15, rtol=1e-15)
    assert p[-1] == pytest.approx(P0 * VG0 / V, rel=1e-12)  # empty: the whole tank is gas


def test_polytropic_blowdown_against_an_independent_scipy_integration():
    """n = 1.3, a table performance and a ramping throttle: the tank mass against scipy's
    solve_ivp of dm/dt = -F(p(m)) / (Isp(p(m)) g0) written from the pure formulas."""
    table = {"model": "table", "pressure": [0.2e6, 1.0e6, 2.5e6], "thrust": [20.0, 60.0, 110.0],
             "isp": [205.0, 215.0, 224.0]}
    doc = blowdown_craft(performance=table, exponent=1.3, ramp=2.0, burns=((5.0, 300.0),),
                         duration=400.0)
    r = run(doc)
    row = build(doc).tank[0].gas_parameters()

    def throttle(t):
        up = np.clip((t - 5.0) / 2.0, 0, 1) - np.clip((t - 305.0) / 2.0, 0, 1)
        return up

    def rate(t, m):
        p = pf.gas_state(pf.BLOWDOWN, row, m[0])[0]
        F, _, I, _ = pf.table_performance(p, table["pressure"], table["thrust"], table["isp"],
                                          3, False)
        return [-throttle(t) * F / (I * G0)]
    corners = [0.0, 5.0, 7.0, 305.0, 307.0, 400.0]
    m, t_ref, m_ref = [M0], [], []
    for a, b in zip(corners, corners[1:]):
        sol = solve_ivp(rate, (a, b), m, method="DOP853", rtol=1e-12, atol=1e-12,
                        dense_output=True)
        ts = r.time[(r.time >= a) & (r.time <= b)]
        if len(ts):
            t_ref += list(ts)
            m_ref += list(sol.sol(ts)[0])
        m = [sol.y[0, -1]]
    idx = np.searchsorted(r.time, t_ref)
    np.testing.assert_allclose(r["tank/main/mass"][idx], m_ref, rtol=0, atol=1e-9 * M0)
    # and the polytropic law at every sample
    vg = r["tank/main/ullage_volume"]
    np.testing.assert_allclose(r["tank/main/pressure"] * vg**1.3, P0 * VG0**1.3, rtol=1e-12)


def test_tsiolkovsky_per_burn_with_constant_isp():
    """Thrust varying with pressure, Isp constant: each burn's delta-v is c ln(m0/m1)."""
    doc = blowdown_craft(duration=1200.0, burns=((100.0, 200.0), (500.0, 300.0), (900.0, 200.0)))
    r = run(doc)
    c = ISP * G0
    for i, (s, d) in enumerate(((100.0, 200.0), (500.0, 300.0), (900.0, 200.0))):
        k0, k1 = np.searchsorted(r.time, [s, s + d])
        m0, m1 = r["hub/mass"][k0], r["hub/mass"][k1]
        dv = r["thruster/main/delta_v"][k1] - r["thruster/main/delta_v"][k0]
        assert dv == pytest.approx(c * math.log(m0 / m1), rel=1e-10)
        assert r.summary[f"burn_{i}_delta_v"] == pytest.approx(dv, rel=1e-12)
    # later burns, lower pressure: less thrust, less delta-v per second
    rates = [r.summary[f"burn_{i}_delta_v"] / d for i, d in enumerate((200.0, 300.0, 200.0))]
    assert rates[0] > rates[1] > rates[2]


def test_closed_system_momentum_with_pressure_dependent_thrust():
    """Off-axis, tilted nozzle, spinning craft, ramped burns (an impulsive switch, a tank
    running dry included, makes the internal flow's momentum jump, ERRATA 11): spacecraft +
    exhaust momentum conserved while the thrust falls with the pressure."""
    doc = blowdown_craft(duration=400.0, ramp=0.5, nozzle=(0.3, -0.2, -0.8),
                         burns=((10.0, 150.0), (200.0, 180.0)), atol=1e-14,
                         exhaust=(0.1, 0.0, -0.99498743710662), spin=(0.02, -0.01, 0.05),
                         performance={"model": "table", "pressure": [0.5e6, 2.5e6],
                                      "thrust": [30.0, 110.0], "isp": [210.0, 226.0]})
    r = run(doc)
    assert r["tank/main/pressure"][-1] < 0.8 * P0
    for inside, exhaust in CLOSED_PAIRS:
        drift, _ = closed_system_drift(r, inside, exhaust)
        assert drift < 1e-9, (inside, drift)


def test_flow_rate_chain_rule_against_finite_differences():
    """d mu/dt = (dmu/dp)(dp/dm)(dm/dt) (+ the throttle's own rate), and the tank's mddot:
    against central differences of mu and mdot along the state's derivative."""
    from propdyn.engine.compile import compile_model
    from propdyn.engine.stepping.segment import rhs
    from propdyn.engine.model import Segment, new_workspace
    # GMAT's temperature ratio T/T_ref is in Celsius: a warm gas keeps it positive
    table = {"model": "polynomial", "thrust_coefficients": [5.0, 0.03, 0.0, 0.0, 1e-5, 0.0,
                                                            0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                                            0.0, 0.0, 0.2, 1e-4],
             "isp_coefficients": [200.0, 0.01, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                  0.0, 0.0, 0.0, 0.1]}
    doc = blowdown_craft(performance=table, exponent=1.25)
    doc["tank"][0]["pressurisation"]["temperature_K"] = 400.0
    model = compile_model(build(doc))
    k = model.kernel
    x = model.x0.copy()
    x[model.layout.tanks] = 17.0
    seg = Segment(0.0, np.array([0.4]), np.array([0.01]), model.A0.copy(), model.pend_P0_B,
                  np.zeros(3), np.zeros(3), new_workspace(k))
    t = 3.0
    f = rhs(t, x, k, seg)
    mu, mudot = seg.work.fl.v[MU, 0], seg.work.fl.v[MUDOT, 0]
    mddot = seg.work.td.m[TK_MDDOT, 0]
    cdot = seg.work.fl.v[CDOT, 0]
    h = 1e-3
    rp, rm = rhs(t + h, x + h * f, k, seg), None
    mu_p, mdot_p, c_p = seg.work.fl.v[MU, 0], seg.work.td.m[TK_MDOT, 0], seg.work.fl.v[C, 0]
    rm = rhs(t - h, x - h * f, k, seg)
    mu_m, mdot_m, c_m = seg.work.fl.v[MU, 0], seg.work.td.m[TK_MDOT, 0], seg.work.fl.v[C, 0]
    assert rp is not None and rm is not None and mu > 0.0
    assert mudot == pytest.approx((mu_p - mu_m) / (2 * h), rel=1e-7)
    assert mddot == pytest.approx((mdot_p - mdot_m) / (2 * h), rel=1e-7)
    assert cdot == pytest.approx((c_p - c_m) / (2 * h), rel=1e-6)
    # the pressure-dependent part is not negligible here: without it the rate is off
    assert abs(mudot - 0.01 * seg.work.fl.v[NU, 0] / 0.4) > 1e-3 * abs(mudot)


def test_lockup_event_and_bottle():
    """Regulated then blow-down: constant thrust at the set pressure until lock-up, at
    (m0 - m_lock) / Q(p_set) after the burn starts, then blowing down; the bottle reaches
    the set pressure there."""
    doc = blowdown_craft(duration=2500.0, burns=((10.0, 3000.0),))
    doc["tank"][0]["pressurisation"] = {
        "model": "regulated_then_blowdown", "pressure": 1.5e6, "bottle_volume": 0.002,
        "bottle_pressure": 12e6}
    r = run(doc)
    row = build(doc).tank[0].gas_parameters()
    m_lock = pf.lockup_mass(row)
    Q = F0 * 1.5e6 / P0 / (ISP * G0)
    [t_lock] = [float(re.match(r"t=(\S+) s", e).group(1)) for e in r.stats.events
                if "lock-up" in e]
    assert t_lock == pytest.approx(10.0 + (M0 - m_lock) / Q, rel=5e-9)  # (9 digits)
    t, p, pb = r.time, r["tank/main/pressure"], r["tank/main/bottle_pressure"]
    before, after = t < t_lock, (t > t_lock) & (r["tank/main/mass"] > 0)
    np.testing.assert_allclose(p[before], 1.5e6, rtol=1e-15)
    assert np.all(pb[before] > 1.5e6) and np.all(p[after] < 1.5e6)
    np.testing.assert_allclose(pb[after], p[after], rtol=1e-15)
    assert empty_time(r) > t_lock


def test_closed_loop_path_matches_the_closed_form():
    """With a [control] law (the compiled closed loop) the blow-down is the same."""
    doc = blowdown_craft()
    doc["control"] = {"period": 1.0, "K": 0.5, "P": 3.0, "reference": "inertial"}
    r = run(doc)
    m, t = r["tank/main/mass"], r.time
    firing = m > 0.0
    assert np.max(np.abs(closed_form_residual(m[firing], t[firing]))) < 1e-9
    assert empty_time(r) == pytest.approx(T_EMPTY, rel=5e-9)  # (9 digits in the event)


def _acs_on_the_blowdown_tank(mapping_thrust):
    """The blow-down craft without its main burn: 8 ACS thrusters (pure couples about every
    axis) on the same tank, thrust proportional to pressure, de-tumbling under MRP feedback;
    impulsive, sampled at the ticks (a sample at a tick is taken after it). The tank is
    nearly full (0.5 l of gas), so the little the ACS spends lowers its pressure visibly."""
    doc = blowdown_craft(duration=120.0, spin=(0.1, -0.08, 0.06), burns=())
    doc["simulation"]["output_interval"] = 0.5
    doc["tank"][0]["mass"] = 39.5
    c2 = 20.0 / (P0 / 1e3)  # 20 N at 2.4 MPa (GMAT's kPa)
    acs = []
    for k, (x, y, z, ex, ey) in enumerate([(1, 1, 1, 1, -1), (1, 1, -1, -1, 1),
                                          (1, -1, 1, -1, -1), (1, -1, -1, 1, 1),
                                          (-1, 1, 1, 1, 1), (-1, 1, -1, -1, -1),
                                          (-1, -1, 1, -1, 1), (-1, -1, -1, 1, -1)]):
        acs.append({"name": f"acs{k + 1}", "r_NB_B": [0.5 * x, 0.5 * y, 0.6 * z],
                    "exhaust_B": unit([ex, ey, 0.0]), "thrust": 20.0, "isp": ISP,
                    "exit_radius": 0.005, "feed": {"main": 1.0},
                    "performance": {"model": "polynomial", "thrust_coefficients": [0.0, c2],
                                    "isp_coefficients": [ISP]}})
    doc["thruster"] = acs
    doc["control"] = {"period": 0.5, "K": 2.0, "P": 20.0, "reference": "inertial",
                      "thrusters": [a["name"] for a in acs], "mapping_thrust": mapping_thrust}
    return doc


@pytest.mark.parametrize("mapping_thrust, integrator", [
    ("rated", "dop853"), ("feed_pressure", "dop853"), ("feed_pressure", "rk45")])
def test_mapping_with_the_thrust_at_the_present_feed_pressure(mapping_thrust, integrator):
    """control.mapping_thrust: with "feed_pressure" the thrusters deliver the torque the
    mapping commanded (control/torque_mapped_B = D F, F the thrusts it solved for); with
    "rated" each gives the command scaled by F(p) / F_rated = p / P0 (it throttles as if
    at its rated thrust), so the delivered torque falls short by that ratio."""
    from propdyn.engine.compile import compile_model
    from propdyn.engine.simulate import simulate
    doc = _acs_on_the_blowdown_tank(mapping_thrust)
    doc["simulation"]["integrator"] = integrator  # rk45: scipy's stepper, ticked from Python
    model = compile_model(build(doc))
    D = model.flight_software.law.mapping.D
    r = simulate(model)
    thrusts = np.column_stack([r[f"thruster/acs{k}/thrust"] for k in range(1, 9)])
    delivered = thrusts @ D.T
    commanded = r["control/torque_mapped_B"]
    p = r["tank/main/pressure"]
    # the samples at ticks (the run's end is none: ticks are t_k < duration)
    ticks = np.isclose(r.time / 0.5, np.round(r.time / 0.5), rtol=0, atol=1e-9) & (r.time < 120.0)
    big = ticks & (np.linalg.norm(commanded, axis=1) > 1e-3)
    assert np.count_nonzero(big) > 50 and p[-1] < 0.98 * P0  # pressure fell: a visible gap
    ratio = 1.0 if mapping_thrust == "feed_pressure" else (p / P0)[:, None]
    np.testing.assert_allclose(delivered[big], (ratio * commanded)[big], rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(commanded)))
    assert r.summary["propellant_used_control_thrusters"] > 0.05  # the ACS drained the tank


@pytest.mark.parametrize("mapping_thrust", ["rated", "feed_pressure"])
def test_mapping_once_the_feed_is_empty(mapping_thrust):
    """The ACS tank runs dry while de-tumbling: from then on its thrusters give nothing.
    With "feed_pressure" the mapping knows it (full-throttle thrust 0: it commands no
    torque, throttles 0, nothing non-finite); with "rated" it keeps commanding torque that
    does not come."""
    doc = _acs_on_the_blowdown_tank(mapping_thrust)
    doc["tank"][0]["mass"] = 0.02  # a few seconds of ACS firing
    r = run(doc)
    assert r.status == "complete"
    [t_empty] = [float(re.match(r"t=(\S+) s", e).group(1)) for e in r.stats.events
                 if "empty" in e]
    assert 0.0 < t_empty < 100.0
    after = r.time > t_empty + 0.5  # from the first tick after it
    thrusts = np.column_stack([r[f"thruster/acs{k}/thrust"] for k in range(1, 9)])
    assert np.all(thrusts[after] == 0.0)
    commanded = np.linalg.norm(r["control/torque_mapped_B"][after], axis=1)
    assert np.all(np.isfinite(commanded))
    if mapping_thrust == "feed_pressure":
        assert np.all(commanded == 0.0)
    else:
        assert np.all(commanded > 1e-3)  # still tumbling: torque asked, none delivered
