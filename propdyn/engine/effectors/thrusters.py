"""Thrusters (nozzles): outflow, thrust, the nozzle terms of the coupled system, and the
exhaust bookkeeping that closes the system (eqs. 22-27, 52-54; ERRATA 1, 3).

Mass-flow convention (ERRATA 1): `mu_j >= 0` is the outflow of nozzle j, tank i loses
`mu_ij = A_ij mu_j` (eq. 58). Thrust `F_j = -c_j mu_j e_j`, c_j = Isp_j g0: opposite the
exhaust. A pressure-dependent thruster (issue 16, effectors/pressurisation.py) takes its
full-throttle flow Q_j and c_j from its feed pressure at every evaluation; its flow then
depends on the state (the tank masses), and its rate follows by the chain rule.

State: the exhaust's linear momentum P_exh_N and angular momentum about N H_exh_N (shared),
then per thruster (stored field by field) the mass it expelled and int T/m dt: quadratures
that nothing else depends on (the step control leaves them out, compiled_stepping.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from propdyn.engine.effectors.contract import (
    C, CDOT, FLOW_ROWS, MU, MUDOT, NU, NUDOT, ROT, TRANS, Flows,
)
from propdyn.engine.effectors.hub import X as HUB
from propdyn.engine.effectors.pressurisation import (
    D_C_P, D_C_T, D_Q_P, D_Q_T, G_DP_DM, G_DT_DM, G_MDOT, G_P, G_T, PC_MODEL, PERF_CONSTANT,
    feed, fill_gas, full_throttle,
)
from propdyn.engine.formulas import G0
from propdyn.engine.layout import Field, Kind, field_offsets
from propdyn.engine.vec import add3, tcross, tmtv, tmv

SHARED_STATE = (
    Field("P_exh_N", (3,), "kg m/s", "linear momentum carried away by the exhaust"),
    Field("H_exh_N", (3,), "kg m^2/s", "angular momentum about N carried away by the exhaust"),
)
STATE = (  # per thruster, stored field by field (all masses, then all delta-v)
    Field("propellant_used", (), "kg", "mass expelled by this nozzle since t = 0"),
    Field("delta_v", (), "m/s", "integral of thrust / spacecraft mass since t = 0"),
)
OUTPUTS = (
    Field("thrust", (), "N", "thrust magnitude"),
    Field("mass_rate", (), "kg/s", "rate of change of spacecraft mass through this nozzle (<= 0)"),
    Field("propellant_used", (), "kg", "mass expelled by this nozzle since t = 0"),
    Field("delta_v", (), "m/s", "integral of thrust / spacecraft mass since t = 0"),
    Field("isp", (), "s", "specific impulse at the present feed (the rated isp when constant)"),
    Field("feed_pressure", (), "Pa", "share-weighted feed pressure of the live tanks (0: "
                                     "not modelled, or no live tank)"),
)
KIND = Kind("thruster", state=STATE, shared_state=SHARED_STATE, outputs=OUTPUTS,
            field_major=True)
XS = field_offsets("ExhaustState", SHARED_STATE)  # from m.at.i_exh
S = field_offsets("ThrusterState", STATE)  # field-major: field k of thruster j at k n + j
O = field_offsets("ThrusterOutputs", OUTPUTS)


class ThrusterParams(NamedTuple):
    n: int
    r_NB_B: np.ndarray  # (n, 3) nozzle exit centre
    exhaust_B: np.ndarray  # (n, 3) unit exhaust direction (thrust acts opposite)
    max_flow: np.ndarray  # (n,) full-throttle outflow T / (Isp g0) [kg/s]
    exhaust_speed: np.ndarray  # (n,) Isp g0 [m/s]
    disc_J_B: np.ndarray  # (n, 3, 3) nozzle-disc second moment per unit mass (eq. 54)
    pressure_fed: bool  # any thruster's flow depends on its feed pressure (m.pressure)


def new_data(n: int) -> Flows:
    return Flows(np.zeros((FLOW_ROWS, n)), np.zeros((n, 3)))


@njit(cache=True, inline="always")
def state(t, thr, t0, thr_a, thr_b, A, fl):
    """Per nozzle: `nu`, the flow each unit share of [A] delivers, and the outflow
    `mu = nu * feed`, feed = sum of the live shares: a nozzle loses the feed of an empty
    tank (its row of [A] is zeroed), the other tanks keep supplying their share. The
    segment's throttles are thr_a + thr_b (t - t0). A pressure-fed thruster's full flow
    and exhaust speed come from its feed: `pressure_fed_flows`, called after this in the
    models that have one (dynamics' PRESSURE_FED)."""
    for j in range(thr.n):
        feed = 0.0
        for i in range(A.shape[0]):
            feed += A[i, j]
        # affine over the whole closed segment: a ramp starting at t0 has level 0 there but
        # its slope already (deciding the slope from the level would put a jump inside the
        # first step); the clip only absorbs round-off at a ramp's end
        level = max(thr_a[j] + thr_b[j] * (t - t0), 0.0)
        fl.v[NU, j] = level * thr.max_flow[j]
        fl.v[NUDOT, j] = thr_b[j] * thr.max_flow[j]
        fl.v[C, j] = thr.exhaust_speed[j]
        fl.v[CDOT, j] = 0.0
        fl.v[MU, j] = fl.v[NU, j] * feed
        fl.v[MUDOT, j] = fl.v[NUDOT, j] * feed
        fl.F[j, 0], fl.F[j, 1], fl.F[j, 2] = 0.0, 0.0, 0.0


@njit(cache=True)
def full_thrusts(x, thr, ps, at, A, gd, idx, out):
    """out[k]: the thrust thruster idx[k] gives at full throttle now, c_j Q_j sum_i A_ij
    (eqs. 27, 58: `state` at throttle 1), at its present feed pressure (the tanks' gas from
    their masses in x, written into gd), or rated when its performance is constant; 0 when
    none of its tanks is live."""
    fill_gas(x, ps, at, gd)
    for k in range(idx.size):
        j = idx[k]
        s, p, T = feed(A, j, gd.tank[G_P], gd.tank[G_T])
        if s == 0.0:
            out[k] = 0.0
        elif ps.perf_codes[j, PC_MODEL] == PERF_CONSTANT:
            out[k] = thr.max_flow[j] * thr.exhaust_speed[j] * s
        else:
            Q, _, _, c, _, _ = full_throttle(thr, ps, j, p, T)
            out[k] = c * Q * s


@njit(cache=True)
def pressure_fed_flows(t, thr, ps, t0, thr_a, thr_b, A, fl, gd):
    """Flows of the pressure-dependent thrusters at the feed (pressurisation.feed), then
    their rates by the chain rule: with Q_j(p_j, T_j) the full-throttle flow,
        nu_j = u_j Q_j,  mdot_i = -sum_j A_ij nu_j                          (eqs. 58, 60)
        dp_j/dt = sum_i A_ij (dp_i/dm_i) mdot_i / sum_i A_ij   (likewise T_j)
        nudot_j = u_j' Q_j + u_j (Q_p dp_j/dt + Q_T dT_j/dt),  cdot_j = c_p p_j' + c_T T_j'
    (u_j = thr_a + thr_b (t - t0) the throttle). nudot carries the state dependence into
    every term that uses the flow's rate: the tanks' r'' (eq. 60), the nozzle terms of
    eq. 26 and the flow lines' h'."""
    n_tank = A.shape[0]
    for j in range(thr.n):
        s, p, T = feed(A, j, gd.tank[G_P], gd.tank[G_T])
        if ps.perf_codes[j, PC_MODEL] == PERF_CONSTANT or s == 0.0:
            continue
        Q, Qp, QT, c, cp, cT = full_throttle(thr, ps, j, p, T)
        level = max(thr_a[j] + thr_b[j] * (t - t0), 0.0)
        fl.v[NU, j] = level * Q
        fl.v[NUDOT, j] = thr_b[j] * Q
        fl.v[C, j] = c
        d = gd.feed[j]
        d[D_Q_P], d[D_Q_T], d[D_C_P], d[D_C_T] = Qp, QT, cp, cT
    mdot, dp_dm, dT_dm = gd.tank[G_MDOT], gd.tank[G_DP_DM], gd.tank[G_DT_DM]
    for i in range(n_tank):
        mdot[i] = 0.0
        for j in range(thr.n):
            mdot[i] -= A[i, j] * fl.v[NU, j]
    for j in range(thr.n):
        if ps.perf_codes[j, PC_MODEL] == PERF_CONSTANT:
            continue
        s, pdot, Tdot = 0.0, 0.0, 0.0
        for i in range(n_tank):
            if A[i, j] != 0.0:
                s += A[i, j]
                pdot += A[i, j] * dp_dm[i] * mdot[i]
                Tdot += A[i, j] * dT_dm[i] * mdot[i]
        if s == 0.0:
            continue
        pdot, Tdot = pdot / s, Tdot / s
        level = max(thr_a[j] + thr_b[j] * (t - t0), 0.0)
        d = gd.feed[j]
        fl.v[NUDOT, j] += level * (d[D_Q_P] * pdot + d[D_Q_T] * Tdot)
        fl.v[CDOT, j] = d[D_C_P] * pdot + d[D_C_T] * Tdot
        fl.v[MU, j] = fl.v[NU, j] * s
        fl.v[MUDOT, j] = fl.v[NUDOT, j] * s


@njit(cache=True, inline="always")
def coupled_terms(thr, fl, body, system):
    """Thrust and its torque about B (eqs. 27, 52); with the full mass model the nozzle
    terms of eq. 26 (ERRATA 3) and the nozzle part of [K] (eqs. 53-54):
    K_noz w = mu ([rN~][rN~]^T + J) w = mu (|rN|^2 w - rN (rN.w) + J w)."""
    f = system.f
    w0, w1, w2 = body.omega[0], body.omega[1], body.omega[2]
    for j in range(thr.n):
        if fl.v[MU, j] == 0.0 and fl.v[MUDOT, j] == 0.0:
            continue
        n0, n1, n2 = thr.r_NB_B[j, 0], thr.r_NB_B[j, 1], thr.r_NB_B[j, 2]
        s_F = -fl.v[C, j] * fl.v[MU, j]  # eq. 27, ERRATA 1: opposite the exhaust
        e = thr.exhaust_B[j]
        F0, F1, F2 = s_F * e[0], s_F * e[1], s_F * e[2]
        fl.F[j, 0], fl.F[j, 1], fl.F[j, 2] = F0, F1, F2
        add3(f, TRANS, 1.0, F0, F1, F2)
        t0, t1, t2 = tcross(n0, n1, n2, F0, F1, F2)  # eq. 52: thrust torque about B
        add3(f, ROT, 1.0, t0, t1, t2)
        if body.full:
            add3(f, TRANS, -fl.v[MUDOT, j], n0, n1, n2)
            t0, t1, t2 = tcross(w0, w1, w2, n0, n1, n2)
            add3(f, TRANS, -2.0 * fl.v[MU, j], t0, t1, t2)
            rn2 = n0 * n0 + n1 * n1 + n2 * n2
            rnw = n0 * w0 + n1 * w1 + n2 * w2
            J0, J1, J2 = tmv(thr.disc_J_B[j], w0, w1, w2)
            add3(f, ROT, -fl.v[MU, j], rn2 * w0 - n0 * rnw + J0, rn2 * w1 - n1 * rnw + J1,
                 rn2 * w2 - n2 * rnw + J2)


@njit(cache=True, inline="always")
def derivatives(x, thr, at, fl, body, m_sc, xdot):
    """What leaves through each nozzle exit: exit velocity v_B + [NB](w x r_N + c e),
    momentum and angular momentum about N at the exit centre, plus the exit disc's spin
    (eq. 54); mass expelled and int T/m dt per thruster (closed-system check, docs)."""
    e_ = at.i_exh
    i_thr = at.i_thr
    for k in range(e_, at.n_state):
        xdot[k] = 0.0
    w0, w1, w2 = body.omega[0], body.omega[1], body.omega[2]
    BN = body.BN
    for j in range(thr.n):
        mu = fl.v[MU, j]
        if mu == 0.0:
            continue
        rN = thr.r_NB_B[j]
        ce = fl.v[C, j]
        e = thr.exhaust_B[j]
        x0, x1, x2 = tcross(w0, w1, w2, rN[0], rN[1], rN[2])
        v0, v1, v2 = tmtv(BN, x0 + ce * e[0], x1 + ce * e[1], x2 + ce * e[2])
        v = HUB.v_BN_N
        v0, v1, v2 = v0 + x[v], v1 + x[v + 1], v2 + x[v + 2]  # exit velocity, inertial
        p0, p1, p2 = tmtv(BN, rN[0], rN[1], rN[2])
        r = HUB.r_BN_N
        p0, p1, p2 = p0 + x[r], p1 + x[r + 1], p2 + x[r + 2]  # exit centre from N
        J0, J1, J2 = tmv(thr.disc_J_B[j], w0, w1, w2)
        J0, J1, J2 = tmtv(BN, J0, J1, J2)
        add3(xdot, e_ + XS.P_exh_N, mu, v0, v1, v2)
        l0, l1, l2 = tcross(p0, p1, p2, v0, v1, v2)
        add3(xdot, e_ + XS.H_exh_N, mu, l0 + J0, l1 + J1, l2 + J2)
        xdot[i_thr + S.propellant_used * thr.n + j] = mu
        xdot[i_thr + S.delta_v * thr.n + j] = ce * mu / m_sc


@njit(cache=True)
def outflow_moment(thr, fl, c):
    """X_B = sum_j mu_j (r_Nj - c): the momentum of the internal flow not carried by C."""
    X_B = np.zeros(3)
    for j in range(thr.n):
        if fl.v[MU, j] != 0.0:
            X_B += fl.v[MU, j] * (thr.r_NB_B[j] - c)
    return X_B


@njit(cache=True)
def exhaust_momenta(x, at):
    """(P_exh_N, H_exh_N): what the exhaust carried away so far."""
    e = at.i_exh
    return x[e + XS.P_exh_N:e + XS.P_exh_N + 3], x[e + XS.H_exh_N:e + XS.H_exh_N + 3]


@njit(cache=True)
def outputs(x, thr, at, fl, A, gd, out):
    for j in range(thr.n):
        o = at.o_thr + j * O.size
        out[o + O.thrust] = np.sqrt(fl.F[j] @ fl.F[j])
        out[o + O.mass_rate] = -fl.v[MU, j]
        out[o + O.propellant_used] = x[at.i_thr + S.propellant_used * thr.n + j]
        out[o + O.delta_v] = x[at.i_thr + S.delta_v * thr.n + j]
        out[o + O.isp] = fl.v[C, j] / G0
        s, p, _ = feed(A, j, gd.tank[G_P], gd.tank[G_T])
        out[o + O.feed_pressure] = p if s != 0.0 else 0.0
