"""Pressure-fed propulsion in the kernel (issue 16): tank gas, feed pressure, thruster flows.

The closed forms are pure Python in pressure_formulas.py (the schema reads them); here they
are compiled. The parameters (`PressureParams`, the model's `m.pressure`) and the
per-evaluation data (`GasData`, the workspace's `gas`) are kept apart from the tanks' and
thrusters' own, so that the calls of the other roles carry none of their arrays. The tank's
gas is algebraic in its propellant mass (no state of its own): `fill_gas` fills each tank's
pressure, temperature and their mass derivatives into GasData; `full_throttle` gives a
thruster's full-throttle flow F / (Isp g0) and exhaust speed Isp g0 at its feed pressure,
with their pressure and temperature derivatives.

Feed of a thruster fed by several tanks through [A] (column j, empty tanks' rows zeroed):
    p_j = sum_i A_ij p_i / sum_i A_ij,   T_j = sum_i A_ij T_i / sum_i A_ij
the share-weighted mean of the live tanks' pressures and gas temperatures, as GMAT's
ChemicalThruster weights its tanks by MixRatio; each tank drains by its share (eq. 58).

Events: with pressure-dependent flow a tank's mass is no longer a quadratic in time within
a segment. The tank masses alone obey an ODE, mdot_i = -sum_j A_ij u_j(t) Q_j(p_j(m)), u_j
the affine throttle and Q_j the full-throttle flow: `next_tank_event` integrates it (RK4)
to find the first instant a tank reaches its next corner mass (empty, 0 kg, or regulator
lock-up, where dp/dm jumps) and locates that instant by Newton iteration on the integrated
mass. Where every flow is still affine (no pressure-dependent thruster) the closed form of
schedule.first_empty_time is kept.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from propdyn.engine import pressure_formulas as pf
from propdyn.engine.formulas import G0
from propdyn.engine.pressure_formulas import (  # noqa: F401 - the codes are stated there once
    BLOWDOWN, CELSIUS_ZERO, PERF_CONSTANT, PERF_ORIFICE, PERF_POLYNOMIAL, PERF_TABLE,
    REGULATED, REGULATED_THEN_BLOWDOWN,
)
from propdyn.engine.schedule import first_empty_time

# columns of PressureParams.gas beyond pressure_formulas.GAS_PARAMETERS, of .perf_codes and
# of .perf (few arrays: each array a compiled call passes costs, contract.py)
GAS_LOCKUP = len(pf.GAS_PARAMETERS)  # [kg] regulator lock-up mass (<= 0: none)
PC_MODEL, PC_TABLE_N, PC_EXTRAPOLATE = range(3)
P_T_REF = 0  # GMAT's reference temperature [Celsius]
P_ORIFICE = 1  # a leak's orifice: Cd A [m^2], density [kg/m^3], ambient pressure [Pa]
P_THRUST_POLY = 4  # GMAT's C1..C16
P_ISP_POLY = P_THRUST_POLY + pf.N_GMAT_COEFFICIENTS  # GMAT's K1..K16
P_TABLE = P_ISP_POLY + pf.N_GMAT_COEFFICIENTS  # then pressure [Pa], thrust [N], isp [s], k each


class PressureParams(NamedTuple):
    """Per tank the gas, per nozzle the performance against feed pressure (`pressure_params`
    packs them from their named parts)."""

    gas_model: np.ndarray  # (n_tank,) int64 pressure_formulas.PRESSURISATION_MODELS code
    gas: np.ndarray  # (n_tank, k + 1) columns pressure_formulas.GAS_PARAMETERS, GAS_LOCKUP
    perf_codes: np.ndarray  # (n_thr, 3) int64: PC_MODEL (PERF_CONSTANT, PERF_TABLE, ...),
    #                         PC_TABLE_N rows of the table used, PC_EXTRAPOLATE (0/1)
    perf: np.ndarray  # (n_thr, P_TABLE + 3 k) P_T_REF, P_ORIFICE (3), the GMAT
    #                   polynomials, the table (padded to k rows)


def pressure_params(gas_model, gas, lockup_mass, perf_model, table, table_n, extrapolate,
                    poly, t_ref, orifice) -> PressureParams:
    """From the named parts: per tank (n_tank rows) gas_model, gas (GAS_PARAMETERS) and
    lockup_mass; per nozzle (n_thr rows) perf_model, table (n_thr, 3, k: pressure, thrust,
    isp), table_n, extrapolate, poly (n_thr, 2, 16: C, K), t_ref, orifice (n_thr, 3)."""
    gas = np.asarray(gas, dtype=float)
    n_tank, n_thr = gas.shape[0], len(perf_model)
    table = np.asarray(table, dtype=float)  # (n_thr, 3, k)
    poly = np.asarray(poly, dtype=float).reshape(n_thr, 2 * pf.N_GMAT_COEFFICIENTS)
    perf = np.concatenate([np.asarray(t_ref, dtype=float).reshape(n_thr, 1),
                           np.asarray(orifice, dtype=float).reshape(n_thr, 3), poly,
                           table.reshape(n_thr, 3 * table.shape[-1])], axis=1)
    codes = np.stack([np.asarray(perf_model), np.asarray(table_n),
                      np.asarray(extrapolate)], axis=1).astype(np.int64).reshape(n_thr, 3)
    return PressureParams(
        gas_model=np.asarray(gas_model, dtype=np.int64).reshape(n_tank),
        gas=np.concatenate([gas, np.asarray(lockup_mass, dtype=float).reshape(n_tank, 1)],
                           axis=1),
        perf_codes=codes, perf=np.ascontiguousarray(perf))


@njit(cache=True, inline="always")
def table_of(ps, j):
    """(pressures, thrusts, isps) of nozzle j's table (padded rows beyond PC_TABLE_N)."""
    row = ps.perf[j]
    k = (row.shape[0] - P_TABLE) // 3
    return (row[P_TABLE:P_TABLE + k], row[P_TABLE + k:P_TABLE + 2 * k],
            row[P_TABLE + 2 * k:P_TABLE + 3 * k])


# rows of GasData.tank and columns of GasData.feed (few arrays: each array a compiled call
# passes costs, contract.py)
G_P, G_DP_DM, G_T, G_DT_DM, G_V, G_P_BOTTLE, G_T_BOTTLE, G_MDOT = range(8)
D_Q_P, D_Q_T, D_C_P, D_C_T = range(4)


class GasData(NamedTuple):
    """What one evaluation fills: each tank's gas (fill_gas), the feed derivatives."""

    tank: np.ndarray  # (8, n_tank) rows: G_P pressure [Pa], G_DP_DM [Pa/kg], G_T gas
    #                   temperature [K], G_DT_DM [K/kg], G_V ullage [m^3], G_P_BOTTLE bottle
    #                   pressure [Pa], G_T_BOTTLE its temperature [K], G_MDOT scratch: the
    #                   tank rates of the chain rule (thrusters.pressure_fed_flows)
    feed: np.ndarray  # (n_thr, 4) columns: derivatives of the full-throttle flow Q and the
    #                   exhaust speed c, D_Q_P dQ/dp, D_Q_T dQ/dT, D_C_P dc/dp, D_C_T dc/dT


def new_data(n_tank: int, n_thr: int) -> GasData:
    return GasData(np.zeros((8, n_tank)), np.zeros((n_thr, 4)))


gas_state = njit(cache=True)(pf.gas_state)
table_performance = njit(cache=True)(pf.table_performance)
orifice_flow = njit(cache=True)(pf.orifice_flow)
gmat_polynomial = njit(cache=True)(pf.gmat_polynomial)


@njit(cache=True)
def thrust_and_isp(model, thrust, isp, pressures, thrusts, isps, n_points, extrapolate,
                   c_thrust, k_isp, t_ref, p, T):
    """(F, dF/dp, dF/dT, Isp, dIsp/dp, dIsp/dT) of a thruster at full throttle at feed
    pressure p [Pa] and feed gas temperature T [K] (Pa and K for every model: the GMAT
    polynomial is given them in kPa and Celsius here; t_ref is in Celsius)."""
    if model == PERF_CONSTANT:
        return thrust, 0.0, 0.0, isp, 0.0, 0.0
    if model == PERF_TABLE:
        F, dF, I, dI = table_performance(p, pressures, thrusts, isps, n_points, extrapolate)
        return F, dF, 0.0, I, dI, 0.0
    P, T_c = p * 1e-3, T - CELSIUS_ZERO
    F, dF, dFT = gmat_polynomial(c_thrust, P, T_c, t_ref)
    I, dI, dIT = gmat_polynomial(k_isp, P, T_c, t_ref)
    return F, dF * 1e-3, dFT, I, dI * 1e-3, dIT

EVENT_EMPTY, EVENT_LOCKUP = 0, 1
DETECT_STEPS = 256  # RK4 steps over a segment to find which step an event falls in
REFINE_STEPS = 2048  # RK4 steps from the segment start to an event candidate (Newton)
NEWTON_ITERATIONS = 8


@njit(cache=True, inline="always")
def fill_gas(x, ps, at, gd):
    """Each tank's gas at its present mass (pressure_formulas.gas_state) into gd."""
    g = gd.tank
    for i in range(ps.gas_model.shape[0]):
        m = max(x[at.i_tank + i], 0.0)
        (g[G_P, i], g[G_DP_DM, i], g[G_T, i], g[G_DT_DM, i], g[G_V, i], g[G_P_BOTTLE, i],
         g[G_T_BOTTLE, i]) = gas_state(ps.gas_model[i], ps.gas[i], m)


@njit(cache=True)
def full_throttle(thr, ps, j, p, T):
    """(Q, dQ/dp, dQ/dT, c, dc/dp, dc/dT): full-throttle outflow Q = F / (Isp g0) (eq. 27)
    and exhaust speed c = Isp g0 of thruster j at feed pressure p [Pa] and temperature T [K].
    A leak through an orifice (PERF_ORIFICE): Q and its jet speed from the tank pressure
    (pressure_formulas.orifice_flow; an isotropic leak has no jet, c = 0)."""
    code, row = ps.perf_codes[j], ps.perf[j]
    if code[PC_MODEL] == PERF_ORIFICE:
        o = row[P_ORIFICE:P_ORIFICE + 3]
        Q, Qp, v, vp = orifice_flow(o[0], o[1], o[2], p)
        jet = 1.0 if thr.exhaust_speed[j] > 0.0 else 0.0  # exhaust_speed 1: directed
        return Q, Qp, 0.0, jet * v, jet * vp, 0.0
    pressures, thrusts, isps = table_of(ps, j)
    F, dF, dFT, I, dI, dIT = thrust_and_isp(
        code[PC_MODEL], thr.max_flow[j] * thr.exhaust_speed[j], thr.exhaust_speed[j] / G0,
        pressures, thrusts, isps, code[PC_TABLE_N], code[PC_EXTRAPOLATE] != 0,
        row[P_THRUST_POLY:P_ISP_POLY], row[P_ISP_POLY:P_TABLE], row[P_T_REF], p, T)
    Q = F / (I * G0)
    return Q, (dF * I - F * dI) / (I * I * G0), (dFT * I - F * dIT) / (I * I * G0), \
        I * G0, dI * G0, dIT * G0


@njit(cache=True)
def feed(A, j, p, T):
    """(sum of live shares, p_j, T_j): the share-weighted feed pressure and temperature."""
    s, ps, Ts = 0.0, 0.0, 0.0
    for i in range(A.shape[0]):
        a = A[i, j]
        if a != 0.0:
            s += a
            ps += a * p[i]
            Ts += a * T[i]
    if s == 0.0:
        return 0.0, 0.0, 0.0
    return s, ps / s, Ts / s


@njit(cache=True)
def mass_rates(t, m, ps, thr, t0, thr_a, thr_b, A, p, T, dp, mdot):
    """mdot_i = -sum_j A_ij u_j(t) Q_j(p_j) of tank masses m (scratch p, T, dp of size n)."""
    for i in range(ps.gas_model.shape[0]):
        p[i], dp[i], T[i], _, _, _, _ = gas_state(ps.gas_model[i], ps.gas[i], max(m[i], 0.0))
        mdot[i] = 0.0
    for j in range(thr.n):
        level = max(thr_a[j] + thr_b[j] * (t - t0), 0.0)
        if level == 0.0:
            continue
        s, pj, Tj = feed(A, j, p, T)
        if s == 0.0:
            continue
        if ps.perf_codes[j, PC_MODEL] != PERF_CONSTANT:
            Q = full_throttle(thr, ps, j, pj, Tj)[0]
        else:
            Q = thr.max_flow[j]
        for i in range(A.shape[0]):
            mdot[i] -= A[i, j] * level * Q


@njit(cache=True)
def _rk4(t0, t_start, m0, tau, steps, ps, thr, a, b, A, work):
    """Tank masses at t_start + tau from m0 there (RK4, `steps` equal steps), throttles
    a + b (t - t0); work (9, n) scratch."""
    m, k1, k2, k3, k4, y = work[0], work[1], work[2], work[3], work[4], work[5]
    p, T, dp = work[6], work[7], work[8]
    for i in range(len(m)):
        m[i] = m0[i]
    h = tau / steps
    t = t_start
    for _ in range(steps):
        mass_rates(t, m, ps, thr, t0, a, b, A, p, T, dp, k1)
        for i in range(len(m)):
            y[i] = m[i] + 0.5 * h * k1[i]
        mass_rates(t + 0.5 * h, y, ps, thr, t0, a, b, A, p, T, dp, k2)
        for i in range(len(m)):
            y[i] = m[i] + 0.5 * h * k2[i]
        mass_rates(t + 0.5 * h, y, ps, thr, t0, a, b, A, p, T, dp, k3)
        for i in range(len(m)):
            y[i] = m[i] + h * k3[i]
        mass_rates(t + h, y, ps, thr, t0, a, b, A, p, T, dp, k4)
        m += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        t += h
    return m


@njit(cache=True)
def _targets(m0, ps, empty, target, kind):
    """Per live tank, the next corner mass below its present mass: lock-up, else empty."""
    for i in range(m0.shape[0]):
        kind[i] = -1
        if empty[i]:
            continue
        lockup = ps.gas[i, GAS_LOCKUP]
        if ps.gas_model[i] == REGULATED_THEN_BLOWDOWN and m0[i] > lockup > 0.0:
            target[i], kind[i] = lockup, EVENT_LOCKUP
        else:
            target[i], kind[i] = 0.0, EVENT_EMPTY


@njit(cache=True)
def affine_tank_event(t0, thr_a, thr_b, A, m0, ps, thr, empty, horizon):
    """next_tank_event where every flow is affine in time (no pressure-fed nozzle): the
    closed form, first_empty_time on m - target. The engine calls it for models without
    pressure-fed nozzles (model.Kinds.pressure_fed), which then compile no tank-mass ODE."""
    n = m0.shape[0]
    target = np.zeros(n)
    kind = np.full(n, -1, dtype=np.int64)
    _targets(m0, ps, empty, target, kind)
    best, who = np.inf, -1
    nu = np.maximum(thr_a, 0.0) * thr.max_flow  # per unit share (thrusters.state)
    nudot = thr_b * thr.max_flow
    for i in range(n):
        if kind[i] < 0:
            continue
        tau = first_empty_time(m0[i] - target[i], -(A[i] @ nu), -(A[i] @ nudot), horizon)
        if tau < best:
            best, who = tau, i
    return best, who, (kind[who] if who >= 0 else -1)


@njit(cache=True)
def next_tank_event(t0, thr_a, thr_b, A, m0, ps, thr, empty, horizon):
    """(tau, tank, kind): the first instant within `horizon` of t0 at which a live tank
    reaches its next corner mass (kind EVENT_EMPTY or EVENT_LOCKUP), else (inf, -1, -1).
    Affine flows: closed form (`affine_tank_event`). Pressure-dependent flows: the
    tank-mass ODE integrated (module note)."""
    if not thr.pressure_fed:
        return affine_tank_event(t0, thr_a, thr_b, A, m0, ps, thr, empty, horizon)
    n = m0.shape[0]
    target = np.zeros(n)
    kind = np.full(n, -1, dtype=np.int64)
    _targets(m0, ps, empty, target, kind)
    best, who = np.inf, -1
    # pressure-dependent: is any live tank drained at all in this segment?
    drained = False
    for j in range(thr.n):
        if thr_a[j] > 0.0 or thr_b[j] != 0.0:
            for i in range(n):
                if kind[i] >= 0 and A[i, j] != 0.0:
                    drained = True
    if not drained or horizon <= 0.0:
        return np.inf, -1, -1
    for i in range(n):
        if kind[i] >= 0 and m0[i] - target[i] <= 0.0:
            return 0.0, i, kind[i]
    work = np.zeros((9, n))
    h = horizon / DETECT_STEPS
    m = m0.copy()
    k_hit = -1
    crossed = np.zeros(n, dtype=np.bool_)
    for k in range(DETECT_STEPS):
        # (np.int64: a literal argument would compile _rk4 once per value)
        m = _rk4(t0, t0 + k * h, m, h, np.int64(1), ps, thr, thr_a, thr_b, A, work).copy()
        for i in range(n):
            if kind[i] >= 0 and m[i] - target[i] <= 0.0:
                crossed[i] = True
                k_hit = k
        if k_hit >= 0:
            break
    if k_hit < 0:
        return np.inf, -1, -1
    # Newton on g_i(tau) = m_i(tau) - target_i for each tank that crosses in that step
    rate = np.zeros(n)
    for i in range(n):
        if not crossed[i]:
            continue
        tau = (k_hit + 0.5) * h
        for _ in range(NEWTON_ITERATIONS):
            mt = _rk4(t0, t0, m0, tau, np.int64(REFINE_STEPS), ps, thr, thr_a, thr_b, A, work)
            g = mt[i] - target[i]
            mass_rates(t0 + tau, mt, ps, thr, t0, thr_a, thr_b, A, work[6], work[7], work[8],
                       rate)
            if rate[i] >= 0.0:
                tau = np.inf
                break
            step = -g / rate[i]
            tau = min(max(tau + step, 0.0), horizon)
            if abs(step) <= 1e-15 * max(tau, 1.0):
                break
        if tau <= horizon and tau < best:
            best, who = tau, i
    if who < 0:
        return np.inf, -1, -1
    return best, who, kind[who]


def corner_mass(ps, i: int, kind: int) -> float:
    """The mass a tank is set to at an event: 0 when empty, the lock-up mass at lock-up."""
    return 0.0 if kind == EVENT_EMPTY else float(ps.gas[i, GAS_LOCKUP])

