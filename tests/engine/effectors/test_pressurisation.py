"""Pressure-fed propulsion physics (issue 16): tank gas laws, thruster performance against
feed pressure, and the tank-event finder, each against something independent of it."""

from __future__ import annotations

import math
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from propdyn.engine import pressure_formulas as pf
from propdyn.engine.effectors import pressurisation as pr
from propdyn.engine.effectors.pressurisation import pressure_params
from propdyn.engine.effectors.thrusters import ThrusterParams
from propdyn.engine.formulas import G0

# GMAT's default ChemicalTank: 1500 kPa, 0.75 m^3, 1260 kg/m^3, 756 kg (GMAT user guide)
GMAT_TANK = dict(volume=0.75, density=1260.0, pressure=1.5e6, temperature=293.15,
                 exponent=1.0, mass=756.0)


def gas_row(*args, **kw):
    return np.array(pf.gas_parameters(*args, **kw))


def bottle_row(exponent=1.0, temperature=293.15, bottle_temperature=293.15):
    """A 40 l tank, 30 kg of 1000 kg/m^3 propellant at 1.5 MPa, a 1 l bottle at 20 MPa."""
    return gas_row(0.040, 1000.0, 1.5e6, temperature, exponent, 30.0, 0.001, 20e6,
                   bottle_temperature)


@pytest.mark.parametrize("mass, kpa", [(600.0, 821.7), (378.0, 500.0), (100.0, 335.5)])
def test_gmat_default_tank(mass, kpa):
    row = gas_row(**GMAT_TANK)
    for state in (pf.gas_state, pr.gas_state):  # pure Python and compiled
        p = state(pf.BLOWDOWN, row, mass)[0]
        assert round(p / 1e3, 1) == kpa


@pytest.mark.parametrize("n", [1.0, 1.2, 5.0 / 3.0])
def test_blowdown_polytropic_law_at_every_mass(n):
    """p V_g^n constant (Boyle for n = 1), V_g = V - m/rho, and the ideal gas: p V_g / T."""
    row = gas_row(**{**GMAT_TANK, "exponent": n})
    vg0 = 0.75 - 756.0 / 1260.0
    for m in np.linspace(756.0, 0.0, 41):
        p, _, T, _, vg, _, _ = pr.gas_state(pf.BLOWDOWN, row, m)
        assert vg == pytest.approx(0.75 - m / 1260.0, rel=1e-15)
        assert p * vg**n == pytest.approx(1.5e6 * vg0**n, rel=1e-13)
        assert p * vg / T == pytest.approx(1.5e6 * vg0 / 293.15, rel=1e-13)


def _fd(f, m, h):
    return (f(m + h) - f(m - h)) / (2 * h)


@pytest.mark.parametrize("model, row, masses", [
    (pf.BLOWDOWN, gas_row(**{**GMAT_TANK, "exponent": 1.3}), [700.0, 300.0, 5.0]),
    (pf.REGULATED_THEN_BLOWDOWN, bottle_row(1.25, 290.0, 310.0), [29.0, 10.0, 2.0]),
    (pf.REGULATED_THEN_BLOWDOWN, bottle_row(1.0), [29.0, 3.0, 1.0]),
])
def test_mass_derivatives_by_finite_differences(model, row, masses):
    for m in masses:
        _, dp, _, dT, _, _, _ = pr.gas_state(model, row, m)
        p_of = lambda mm: pr.gas_state(model, row, mm)[0]  # noqa: E731
        T_of = lambda mm: pr.gas_state(model, row, mm)[2]  # noqa: E731
        assert dp == pytest.approx(_fd(p_of, m, 1e-4), rel=1e-7, abs=1e-6)
        assert dT == pytest.approx(_fd(T_of, m, 1e-4), rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("n, gamma", [(1.4, 1.4), (5.0 / 3.0, 5.0 / 3.0), (1.2, 1.4)])
def test_gas_energy_against_the_work_done(n, gamma):
    """First law for the expanding ullage: dU = dQ - p dV_g, U = N c_v T (ideal gas,
    c_v = R/(gamma-1)). Adiabatic (n = gamma): Delta U = -int p dV_g, by quadrature; any
    other n exchanges the polytropic heat Q = N c_v (gamma - n)/(1 - n) Delta T."""
    row = gas_row(**{**GMAT_TANK, "exponent": n})
    NR = 1.5e6 * (0.75 - 0.6) / 293.15  # N R from the initial state
    m0, m1 = 756.0, 40.0
    T0, T1 = (pr.gas_state(pf.BLOWDOWN, row, m)[2] for m in (m0, m1))
    dU = NR / (gamma - 1.0) * (T1 - T0)
    # dV_g = -dm / rho: W = int p dV_g = int_{m1}^{m0} p(m) dm / rho
    W = quad(lambda m: pr.gas_state(pf.BLOWDOWN, row, m)[0] / 1260.0, m1, m0,
             epsabs=0, epsrel=1e-13)[0]
    Q = NR / (gamma - 1.0) * (gamma - n) / (1.0 - n) * (T1 - T0)
    assert W > 0.0 and T1 < T0
    assert dU == pytest.approx(Q - W, rel=1e-10)


@pytest.mark.parametrize("n, T_b0", [(1.0, 293.15), (1.3, 330.0)])
def test_regulated_then_blowdown_gas_amount_and_lockup(n, T_b0):
    """Regulated: the tank at p_set, the gas amount N R = p_b V_b / T_b + p_set V_g / T0
    conserved; lock-up where the bottle reaches p_set; p continuous there and blowing down
    after, polytropically with the combined volume."""
    row = bottle_row(n, 293.15, T_b0)
    NR0 = 20e6 * 0.001 / T_b0 + 1.5e6 * row[pf.GAS_INITIAL_ULLAGE] / 293.15
    m_lock = pf.lockup_mass(row)
    assert 0.0 < m_lock < 30.0
    for m in np.linspace(30.0, m_lock, 25)[:-1]:
        p, dp, T, _, vg, p_b, T_b = pr.gas_state(pf.REGULATED_THEN_BLOWDOWN, row, m)
        assert (p, dp, T) == (1.5e6, 0.0, 293.15)
        assert p_b > 1.5e6
        assert p_b * 0.001 / T_b + p * vg / T == pytest.approx(NR0, rel=1e-12)
    p_b_lock = pr.gas_state(pf.REGULATED_THEN_BLOWDOWN, row, m_lock * (1 + 1e-12))[5]
    assert p_b_lock == pytest.approx(1.5e6, rel=1e-9)
    p_after = pr.gas_state(pf.REGULATED_THEN_BLOWDOWN, row, m_lock * (1 - 1e-12))[0]
    assert p_after == pytest.approx(1.5e6, rel=1e-9)
    vg_lock = 0.040 - m_lock / 1000.0
    for m in np.linspace(m_lock, 0.0, 9)[1:]:
        p, _, _, _, vg, p_b, _ = pr.gas_state(pf.REGULATED_THEN_BLOWDOWN, row, m)
        assert p < 1.5e6 and p_b == p
        assert p * (0.001 + vg)**n == pytest.approx(1.5e6 * (0.001 + vg_lock)**n, rel=1e-12)


def test_table_interpolation():
    ps = np.array([0.5e6, 1.0e6, 2.0e6, 0.0])  # padded: 3 rows used
    F = np.array([0.4, 0.7, 1.1, 0.0])
    I = np.array([210.0, 220.0, 225.0, 0.0])
    f = pr.table_performance
    assert f(1.0e6, ps, F, I, 3, False) == pytest.approx((0.7, 0.6e-6, 220.0, 20e-6))  # left segment
    assert f(1.5e6, ps, F, I, 3, False)[0] == pytest.approx(0.9)
    assert f(1.5e6, ps, F, I, 3, False)[2] == pytest.approx(222.5)
    assert f(0.5e6, ps, F, I, 3, False)[0] == pytest.approx(0.4)
    assert all(math.isnan(v) for v in f(0.4e6, ps, F, I, 3, False))
    assert all(math.isnan(v) for v in f(2.1e6, ps, F, I, 3, False))
    assert f(0.25e6, ps, F, I, 3, True)[0] == pytest.approx(0.25)  # end segment continued
    assert f(3.0e6, ps, F, I, 3, True)[2] == pytest.approx(230.0)


def _gmat_reference(c, P, T, Tr):
    """GMAT's ChemicalThruster formula written out again, term by term."""
    C = dict(enumerate(c, start=1))
    return (C[1] + C[2] * P + (C[3] + C[4] * P + C[5] * P**2 + C[6] * P**C[7]
                               + C[8] * P**C[9] + C[10] * P**C[11]
                               + C[12] * C[13]**(C[14] * P)) * (T / Tr)**(1 + C[15] + C[16] * P))


def test_gmat_polynomial_value_and_derivatives():
    c = np.array([1.0, 0.01, 0.5, 2e-4, -3e-8, 0.02, 0.8, 1e-3, 1.3, -0.1, 0.3, 0.7, 1.1,
                  2e-3, 0.05, 1e-5])
    for P, T in ((1500.0, 20.0), (300.0, 35.0), (820.0, 12.0)):
        v, dP, dT = pr.gmat_polynomial(c, P, T, 20.0)
        assert v == pytest.approx(_gmat_reference(c, P, T, 20.0), rel=1e-13)
        assert dP == pytest.approx(_fd(lambda x: _gmat_reference(c, x, T, 20.0), P, 1e-3),
                                   rel=1e-7)
        assert dT == pytest.approx(_fd(lambda x: _gmat_reference(c, P, x, 20.0), T, 1e-4),
                                   rel=1e-7)
    default = np.zeros(16)
    default[0] = 10.0  # GMAT's default thruster: C1 = 10 N, everything else 0
    assert pr.gmat_polynomial(default, 1234.0, -5.0, 20.0) == (10.0, 0.0, 0.0)


def thruster(model, thrust=1.0, isp=220.0, table=None, poly=None):
    """One thruster: its ThrusterParams and its PressureParams fields (the real types: a
    kernel's cache must never hold a test's types, or production runs could not load it)."""
    tab = np.zeros((1, 3, 4))
    n_pts = 0
    if table is not None:
        n_pts = len(table[0])
        tab[0, :, :n_pts] = table
    pol = np.zeros((1, 2, 16))
    if poly is not None:
        pol[0] = poly
    return ThrusterParams(
        n=1, r_NB_B=np.zeros((1, 3)), exhaust_B=np.array([[0.0, 0.0, -1.0]]),
        max_flow=np.array([thrust / (isp * G0)]), exhaust_speed=np.array([isp * G0]),
        disc_J_B=np.zeros((1, 3, 3)), pressure_fed=model != pf.PERF_CONSTANT), dict(
        perf_model=np.array([model], dtype=np.int64), table=tab,
        table_n=np.array([n_pts], dtype=np.int64), extrapolate=np.array([False]), poly=pol,
        t_ref=np.array([20.0]), orifice=np.zeros((1, 3)))


def test_full_throttle_flow_is_thrust_over_isp_g0_with_its_derivatives():
    poly = np.zeros((2, 16))
    poly[0, :5] = [0.2, 4e-4, 0.1, 1e-4, -2e-8]
    poly[0, 14], poly[0, 15] = 0.1, 1e-4  # temperature exponent 1 + C15 + C16 P
    poly[1, :4] = [200.0, 0.01, 10.0, 1e-3]
    poly[1, 14] = -0.05
    thr, perf = thruster(pf.PERF_POLYNOMIAL, poly=poly)
    ps = pressure(pf.BLOWDOWN, gas_row(**GMAT_TANK), perf)
    p, T = 1.2e6, 300.0
    Q, dQp, dQT, c, dcp, dcT = pr.full_throttle(thr, ps, 0, p, T)
    F = pr.gmat_polynomial(poly[0], p / 1e3, T - 273.15, 20.0)[0]
    I = pr.gmat_polynomial(poly[1], p / 1e3, T - 273.15, 20.0)[0]
    assert Q == pytest.approx(F / (I * G0), rel=1e-15) and c == pytest.approx(I * G0)
    at = lambda pp, TT, k: pr.full_throttle(thr, ps, 0, pp, TT)[k]  # noqa: E731
    assert dQp == pytest.approx(_fd(lambda x: at(x, T, 0), p, 10.0), rel=1e-7)
    assert dQT == pytest.approx(_fd(lambda x: at(p, x, 0), T, 1e-3), rel=1e-7)
    assert dcp == pytest.approx(_fd(lambda x: at(x, T, 3), p, 10.0), rel=1e-7)
    assert dcT == pytest.approx(_fd(lambda x: at(p, x, 3), T, 1e-3), rel=1e-7)


def pressure(model, row, perf):
    """PressureParams of one tank of gas model `model` (gas row `row`) and one thruster."""
    m_lock = pf.lockup_mass(row) if model == pf.REGULATED_THEN_BLOWDOWN else -1.0
    return pressure_params(gas_model=[model], gas=row.reshape(1, -1), lockup_mass=[m_lock],
                           **perf)


def test_blowdown_empty_instant_in_closed_form():
    """Isothermal blow-down, thrust proportional to p, constant Isp:
    V m - m^2/(2 rho) = V m0 - m0^2/(2 rho) - F0 Vg0 t/(Isp g0); empty at m = 0."""
    row = gas_row(**GMAT_TANK)
    F0, isp = 100.0, 230.0  # at p0; a two-row table through the origin: F = F0 p / p0
    thr, perf = thruster(pf.PERF_TABLE, table=[[0.0, 3e6], [0.0, 2 * F0], [isp, isp]])
    tk = pressure(pf.BLOWDOWN, row, perf)
    A = np.ones((1, 1))
    m0, V, rho, vg0 = 756.0, 0.75, 1260.0, 0.15
    t_empty = (V * m0 - m0**2 / (2 * rho)) * isp * G0 / (F0 * vg0)
    tau, who, kind = pr.next_tank_event(0.0, np.ones(1), np.zeros(1), A, np.array([m0]), tk,
                                        thr, np.zeros(1, dtype=bool), 1.5 * t_empty)
    assert (who, kind) == (0, pr.EVENT_EMPTY)
    assert tau == pytest.approx(t_empty, rel=1e-12)
    # outside the horizon: no event; half throttle: twice the time
    assert pr.next_tank_event(0.0, np.ones(1), np.zeros(1), A, np.array([m0]), tk, thr,
                              np.zeros(1, dtype=bool), 0.9 * t_empty)[1] == -1
    tau2 = pr.next_tank_event(0.0, np.full(1, 0.5), np.zeros(1), A, np.array([m0]), tk, thr,
                              np.zeros(1, dtype=bool), 3 * t_empty)[0]
    assert tau2 == pytest.approx(2 * t_empty, rel=1e-12)


@pytest.mark.parametrize("performance, rel", [
    ("polynomial", 1e-11),
    # a table's nodes are kinks of the flow, not located: the fixed RK4 steps lose order
    # across one (the engine's step control resolves them in the main integration)
    ("table", 2e-9),
])
def test_event_finder_matches_scipy_on_a_ramp_and_polytropic_gas(performance, rel):
    """A throttle ramp (affine in time) and a polytropic blow-down: the tank-empty instant
    against scipy's solve_ivp of the same tank-mass ODE with an event."""
    row = gas_row(**{**GMAT_TANK, "exponent": 1.3})
    if performance == "table":
        thr, perf = thruster(pf.PERF_TABLE, table=[[0.1e6, 0.6e6, 1.6e6], [20.0, 60.0, 110.0],
                                             [200.0, 215.0, 228.0]])
    else:
        poly = np.zeros((2, 16))
        poly[0, :3] = [15.0, 0.06, 0.0]  # F = 15 N + 0.06 N/kPa P
        poly[1, :2] = [205.0, 0.015]
        thr, perf = thruster(pf.PERF_POLYNOMIAL, poly=poly)
    tk = pressure(pf.BLOWDOWN, row, perf)
    a, b = np.array([0.2]), np.array([1e-4])

    def rate(t, m):
        p = pf.gas_state(pf.BLOWDOWN, row, max(m[0], 0.0))[0]
        if performance == "table":
            F, _, I, _ = pf.table_performance(p, perf["table"][0, 0], perf["table"][0, 1],
                                              perf["table"][0, 2], 3, False)
        else:
            F, I = (pf.gmat_polynomial(c, p / 1e3, 20.0, 20.0)[0] for c in perf["poly"][0])
        return [-(a[0] + b[0] * t) * F / (I * G0)]
    empty = lambda t, m: m[0]  # noqa: E731
    empty.terminal = True
    ref = solve_ivp(rate, (0.0, 1e6), [756.0], events=empty, rtol=1e-13, atol=1e-12,
                    method="DOP853").t_events[0][0]
    tau, who, _ = pr.next_tank_event(0.0, a, b, np.ones((1, 1)), np.array([756.0]), tk, thr,
                                     np.zeros(1, dtype=bool), 2 * ref)
    assert who == 0 and tau == pytest.approx(ref, rel=rel)


def test_lockup_instant():
    """While regulated the feed is at p_set: constant flow, so lock-up comes after
    (m0 - m_lock) / Q(p_set); then emptying follows the blow-down."""
    row = bottle_row(1.0)
    thr, perf = thruster(pf.PERF_TABLE, table=[[0.2e6, 2e6], [2.0, 20.0], [220.0, 220.0]])
    tk = pressure(pf.REGULATED_THEN_BLOWDOWN, row, perf)
    m_lock = pf.lockup_mass(row)
    Q = 15.0 / (220.0 * G0)  # F(1.5 MPa) = 15 N
    args = (np.ones(1), np.zeros(1), np.ones((1, 1)))
    tau, who, kind = pr.next_tank_event(0.0, *args, np.array([30.0]), tk, thr,
                                        np.zeros(1, dtype=bool), 1e5)
    assert (who, kind) == (0, pr.EVENT_LOCKUP)
    assert tau == pytest.approx((30.0 - m_lock) / Q, rel=1e-12)
    tau, who, kind = pr.next_tank_event(0.0, *args, np.array([m_lock]), tk, thr,
                                        np.zeros(1, dtype=bool), 1e5)
    assert (who, kind) == (0, pr.EVENT_EMPTY) and np.isfinite(tau)
    # the same with a pressure-independent thruster: closed form (affine flow)
    const, const_perf = thruster(pf.PERF_CONSTANT, thrust=15.0)
    tau_c, who_c, kind_c = pr.next_tank_event(0.0, *args, np.array([30.0]),
                                              pressure(pf.REGULATED_THEN_BLOWDOWN, row,
                                                       const_perf), const,
                                              np.zeros(1, dtype=bool), 1e5)
    assert (who_c, kind_c) == (0, pr.EVENT_LOCKUP)
    assert tau_c == pytest.approx((30.0 - m_lock) / Q, rel=1e-13)


def test_pressure_params_give_back_every_named_part():
    """PressureParams packs the named parts into few arrays (each array a compiled call
    passes costs): every part comes back from its place, per tank and per nozzle."""
    rng = np.random.default_rng(7)
    k = 4
    parts = dict(gas_model=[pf.BLOWDOWN, pf.REGULATED_THEN_BLOWDOWN],
                 gas=rng.random((2, len(pf.GAS_PARAMETERS))), lockup_mass=[-1.0, 12.5],
                 perf_model=[pf.PERF_CONSTANT, pf.PERF_TABLE, pf.PERF_POLYNOMIAL],
                 table=rng.random((3, 3, k)), table_n=[0, 4, 2],
                 extrapolate=[False, True, False], poly=rng.random((3, 2, 16)),
                 t_ref=[20.0, 25.0, 30.0], orifice=rng.random((3, 3)))
    ps = pr.pressure_params(**parts)
    for i in range(2):
        assert ps.gas_model[i] == parts["gas_model"][i]
        np.testing.assert_array_equal(ps.gas[i, :pr.GAS_LOCKUP], parts["gas"][i])
        assert ps.gas[i, pr.GAS_LOCKUP] == parts["lockup_mass"][i]
        assert pr.corner_mass(ps, i, pr.EVENT_LOCKUP) == parts["lockup_mass"][i]
    for j in range(3):
        np.testing.assert_array_equal(np.stack(pr.table_of(ps, j)), parts["table"][j])
        row = ps.perf[j]
        np.testing.assert_array_equal(row[pr.P_THRUST_POLY:pr.P_ISP_POLY], parts["poly"][j, 0])
        np.testing.assert_array_equal(row[pr.P_ISP_POLY:pr.P_TABLE], parts["poly"][j, 1])
        assert row[pr.P_T_REF] == parts["t_ref"][j]
        np.testing.assert_array_equal(row[pr.P_ORIFICE:pr.P_ORIFICE + 3], parts["orifice"][j])
        assert list(ps.perf_codes[j]) == [parts["perf_model"][j], parts["table_n"][j],
                                          int(parts["extrapolate"][j])]
