"""Pressure-fed propulsion in the kernel (issue 16): tank gas, feed pressure, thruster flows.

The closed forms are pure Python in pressure_formulas.py (the schema reads them); here they
are compiled. The tank's gas is algebraic in its propellant mass (no state of its own):
`gas_state` fills each tank's pressure, temperature and their mass derivatives into
TankData; `full_throttle` gives a thruster's full-throttle flow F / (Isp g0) and exhaust
speed Isp g0 at its feed pressure, with their pressure and temperature derivatives.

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

import numpy as np
from numba import njit

from propdyn.engine import pressure_formulas as pf
from propdyn.engine.formulas import G0
from propdyn.engine.pressure_formulas import (  # noqa: F401 - the codes are stated there once
    BLOWDOWN, CELSIUS_ZERO, PERF_CONSTANT, PERF_ORIFICE, PERF_POLYNOMIAL, PERF_TABLE,
    REGULATED, REGULATED_THEN_BLOWDOWN,
)
from propdyn.engine.schedule import first_empty_time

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


@njit(cache=True)
def fill_gas(x, tk, at, td):
    """Each tank's gas at its present mass (pressure_formulas.gas_state) into td."""
    for i in range(tk.n):
        m = max(x[at.i_tank + i], 0.0)
        (td.p[i], td.dp_dm[i], td.T[i], td.dT_dm[i], td.V_g[i], td.p_b[i],
         td.T_b[i]) = gas_state(tk.gas_model[i], tk.gas[i], m)


@njit(cache=True)
def full_throttle(thr, j, p, T):
    """(Q, dQ/dp, dQ/dT, c, dc/dp, dc/dT): full-throttle outflow Q = F / (Isp g0) (eq. 27)
    and exhaust speed c = Isp g0 of thruster j at feed pressure p [Pa] and temperature T [K].
    A leak through an orifice (PERF_ORIFICE): Q and its jet speed from the tank pressure
    (pressure_formulas.orifice_flow; an isotropic leak has no jet, c = 0)."""
    if thr.perf_model[j] == PERF_ORIFICE:
        o = thr.orifice[j]
        Q, Qp, v, vp = orifice_flow(o[0], o[1], o[2], p)
        jet = 1.0 if thr.exhaust_speed[j] > 0.0 else 0.0  # exhaust_speed 1: directed
        return Q, Qp, 0.0, jet * v, jet * vp, 0.0
    F, dF, dFT, I, dI, dIT = thrust_and_isp(
        thr.perf_model[j], thr.max_flow[j] * thr.exhaust_speed[j], thr.exhaust_speed[j] / G0,
        thr.table[j, 0], thr.table[j, 1], thr.table[j, 2], thr.table_n[j], thr.extrapolate[j],
        thr.poly[j, 0], thr.poly[j, 1], thr.t_ref[j], p, T)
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
def mass_rates(t, m, tk, thr, t0, thr_a, thr_b, A, p, T, dp, mdot):
    """mdot_i = -sum_j A_ij u_j(t) Q_j(p_j) of tank masses m (scratch p, T, dp of size n)."""
    for i in range(tk.n):
        p[i], dp[i], T[i], _, _, _, _ = gas_state(tk.gas_model[i], tk.gas[i], max(m[i], 0.0))
        mdot[i] = 0.0
    for j in range(thr.n):
        level = max(thr_a[j] + thr_b[j] * (t - t0), 0.0)
        if level == 0.0:
            continue
        s, pj, Tj = feed(A, j, p, T)
        if s == 0.0:
            continue
        Q = full_throttle(thr, j, pj, Tj)[0] if thr.perf_model[j] != PERF_CONSTANT \
            else thr.max_flow[j]
        for i in range(tk.n):
            mdot[i] -= A[i, j] * level * Q


@njit(cache=True)
def _rk4(t0, t_start, m0, tau, steps, tk, thr, a, b, A, work):
    """Tank masses at t_start + tau from m0 there (RK4, `steps` equal steps), throttles
    a + b (t - t0); work (9, n) scratch."""
    m, k1, k2, k3, k4, y = work[0], work[1], work[2], work[3], work[4], work[5]
    p, T, dp = work[6], work[7], work[8]
    m[:] = m0
    h = tau / steps
    t = t_start
    for _ in range(steps):
        mass_rates(t, m, tk, thr, t0, a, b, A, p, T, dp, k1)
        y[:] = m + 0.5 * h * k1
        mass_rates(t + 0.5 * h, y, tk, thr, t0, a, b, A, p, T, dp, k2)
        y[:] = m + 0.5 * h * k2
        mass_rates(t + 0.5 * h, y, tk, thr, t0, a, b, A, p, T, dp, k3)
        y[:] = m + h * k3
        mass_rates(t + h, y, tk, thr, t0, a, b, A, p, T, dp, k4)
        m += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        t += h
    return m


@njit(cache=True)
def _targets(m0, tk, empty, target, kind):
    """Per live tank, the next corner mass below its present mass: lock-up, else empty."""
    for i in range(tk.n):
        kind[i] = -1
        if empty[i]:
            continue
        if tk.gas_model[i] == REGULATED_THEN_BLOWDOWN and m0[i] > tk.lockup_mass[i] > 0.0:
            target[i], kind[i] = tk.lockup_mass[i], EVENT_LOCKUP
        else:
            target[i], kind[i] = 0.0, EVENT_EMPTY


@njit(cache=True)
def next_tank_event(t0, thr_a, thr_b, A, m0, tk, thr, empty, horizon):
    """(tau, tank, kind): the first instant within `horizon` of t0 at which a live tank
    reaches its next corner mass (kind EVENT_EMPTY or EVENT_LOCKUP), else (inf, -1, -1).
    Affine flows: closed form (first_empty_time on m - target). Pressure-dependent flows:
    the tank-mass ODE integrated (module note)."""
    n = tk.n
    target = np.zeros(n)
    kind = np.full(n, -1, dtype=np.int64)
    _targets(m0, tk, empty, target, kind)
    best, who = np.inf, -1
    if not thr.pressure_fed:
        nu = np.maximum(thr_a, 0.0) * thr.max_flow  # per unit share (thrusters.state)
        nudot = thr_b * thr.max_flow
        for i in range(n):
            if kind[i] < 0:
                continue
            tau = first_empty_time(m0[i] - target[i], -(A[i] @ nu), -(A[i] @ nudot), horizon)
            if tau < best:
                best, who = tau, i
        return best, who, (kind[who] if who >= 0 else -1)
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
        m = _rk4(t0, t0 + k * h, m, h, 1, tk, thr, thr_a, thr_b, A, work).copy()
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
            mt = _rk4(t0, t0, m0, tau, REFINE_STEPS, tk, thr, thr_a, thr_b, A, work)
            g = mt[i] - target[i]
            mass_rates(t0 + tau, mt, tk, thr, t0, thr_a, thr_b, A, work[6], work[7], work[8],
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


def corner_mass(tk, i: int, kind: int) -> float:
    """The mass a tank is set to at an event: 0 when empty, the lock-up mass at lock-up."""
    return 0.0 if kind == EVENT_EMPTY else float(tk.lockup_mass[i])

