"""Tanks: fuel bodies with a moving centre of mass and a changing inertia (seed 000 sec. 7).

A rigid effector: it declares its mass properties and their body rates; the contract turns
them into the coupled system's terms (contract.rigid_terms). The fuel's shape as a function
of its mass is the tank model's (tank_models.py); time derivatives follow by the chain rule
r' = r_m mdot, r'' = r_mm mdot^2 + r_m mddot, I' = I_m mdot. Mass rates (eqs. 58, 60, with
[A] constant over the segment): mdot_i = -sum_j A_ij nu_j, negative while feeding. A
pendulum that drains with a tank carries its share of that tank's propellant; the rest is
the tank's rigid part. A tank's gas (issue 16, effectors/pressurisation.py) is algebraic
in its mass (its parameters and data apart, m.pressure and the workspace's gas):
pressure, ullage and temperature are outputs, and the feed pressure of the
pressure-dependent thrusters.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from propdyn.engine.effectors.contract import (
    HP, IBP_W, MDOT, MR, NU, NUDOT, QP, QPP, H, M, Q,
)
from propdyn.engine.effectors.pressurisation import G_P, G_P_BOTTLE, G_T, G_V
from propdyn.engine.effectors.tank_models import fuel_properties
from propdyn.engine.layout import Field, Kind, field_offsets
from propdyn.engine.vec import congruence_into, put, tcross, tmv

STATE = (Field("mass", (), "kg", "propellant mass"),)
OUTPUTS = (
    Field("mass", (), "kg", "propellant mass"),
    Field("mass_rate", (), "kg/s", "rate of change of propellant mass (negative while feeding)"),
    Field("r_TcB_B", (3,), "m", "fuel centre of mass from B, body frame"),
    Field("pressure", (), "Pa", "tank (feed) pressure (0: not modelled)"),
    Field("ullage_volume", (), "m^3", "gas volume, tank volume - mass / density (0: "
                                      "regulated, not modelled)"),
    Field("gas_temperature", (), "K", "temperature of the tank's gas"),
    Field("bottle_pressure", (), "Pa", "pressurant bottle pressure (0: no bottle)"),
)
KIND = Kind("tank", state=STATE, outputs=OUTPUTS)
O = field_offsets("TankOutputs", OUTPUTS)


class TankParams(NamedTuple):
    n: int
    model: np.ndarray  # (n,) int64 tank-model code (formulas.TANK_MODELS)
    geometry: np.ndarray  # (n, 3) columns formulas.TANK_GEOMETRY: radius, half_height, density
    r_TB_B: np.ndarray  # (n, 3) tank centre
    dcm_TB: np.ndarray  # (n, 3, 3) [TB]: v_T = [TB] v_B
    rigid_share: np.ndarray  # (n,) share of the propellant not carried by pendulums


TK_MASS, TK_MDOT, TK_MDDOT = range(3)  # rows of TankData.m (few arrays: contract.py)


class TankData(NamedTuple):
    m: np.ndarray  # (3, n) rows TK_MASS propellant of the whole tank (clipped at 0), TK_MDOT,
    #                TK_MDDOT its rates
    r: np.ndarray  # (3, n, 3) rows: rigid fuel centre of mass Fc from B, its body rate, the
    #                second
    I: np.ndarray  # (2, n, 3, 3) rows: inertia about Fc (body frame), its body rate
    r_work: np.ndarray  # (3, 3) the tank model's r, dr/dm, d2r/dm2 (tank frame)
    I_work: np.ndarray  # (3, 3, 3) its I, dI/dm, d2I/dm2


def new_data(n: int) -> TankData:
    return TankData(np.zeros((3, n)), np.zeros((3, n, 3)), np.zeros((2, n, 3, 3)),
                    np.zeros((3, 3)), np.zeros((3, 3, 3)))


@njit(cache=True, inline="always")
def state(x, tk, at, A, fl, td):
    """Fills td: each tank's mass and rates, its rigid fuel's centre of mass and inertia."""
    r_T, r_m, r_mm = td.r_work[0], td.r_work[1], td.r_work[2]
    I_T, I_m, I_mm = td.I_work[0], td.I_work[1], td.I_work[2]
    for i in range(tk.n):
        mi = max(x[at.i_tank + i], 0.0)
        mdot = 0.0
        mddot = 0.0
        for j in range(fl.v.shape[1]):  # eqs. 58, 60 with constant [A] over the segment
            mdot -= A[i, j] * fl.v[NU, j]
            mddot -= A[i, j] * fl.v[NUDOT, j]
        td.m[TK_MASS, i], td.m[TK_MDOT, i], td.m[TK_MDDOT, i] = mi, mdot, mddot
        s = tk.rigid_share[i]  # the pendulums of this tank carry the rest
        mrdot, mrddot = s * mdot, s * mddot
        fuel_properties(tk.model[i], tk.geometry[i], s * mi, r_T, r_m, r_mm, I_T, I_m, I_mm)
        TB = tk.dcm_TB[i]
        r, rp, rpp = td.r[0, i], td.r[1, i], td.r[2, i]
        for a in range(3):  # T -> B, chain rule in the fuel mass
            r[a] = tk.r_TB_B[i, a]
            rp[a] = 0.0
            rpp[a] = 0.0
            for c in range(3):
                r[a] += TB[c, a] * r_T[c]
                rp[a] += TB[c, a] * r_m[c] * mrdot
                rpp[a] += TB[c, a] * (r_mm[c] * mrdot * mrdot + r_m[c] * mrddot)
        congruence_into(TB, I_T, 1.0, td.I[0, i])
        congruence_into(TB, I_m, mrdot, td.I[1, i])


@njit(cache=True, inline="always")
def mass_properties(tk, td, body, mp):
    """Per tank, rigid fuel of mass m_r at r (from B):
    q = m r, q' = mdot r + m r', q'' = mddot r + 2 mdot r' + m r''      (eqs. 16-21)
    I_B = I_Fc + m [r~][r~]^T                                           (eq. 45)
    I_B' = I_Fc' + mdot [r~][r~]^T + m ([r~][r'~]^T + [r'~][r~]^T)      (eq. 48, ERRATA 4)
    h = m r x r', h' = mdot r x r' + m r x r''                          (eqs. 37-38)"""
    omega, v = body.omega, mp.v
    w0, w1, w2 = omega[0], omega[1], omega[2]
    for i in range(tk.n):
        s = tk.rigid_share[i]
        mr, mrdot, mrddot = s * td.m[TK_MASS, i], s * td.m[TK_MDOT, i], s * td.m[TK_MDDOT, i]
        r, rp, rpp = td.r[0, i], td.r[1, i], td.r[2, i]
        I_Fc, Ip_Fc = td.I[0, i], td.I[1, i]
        rr = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        rw = r[0] * w0 + r[1] * w1 + r[2] * w2
        rpw = rp[0] * w0 + rp[1] * w1 + rp[2] * w2
        rrp = r[0] * rp[0] + r[1] * rp[1] + r[2] * rp[2]
        for a in range(3):
            v[Q, a] += mr * r[a]
            v[QP, a] += mrdot * r[a] + mr * rp[a]
            v[MR, a] += mrdot * r[a]
            v[QPP, a] += mrddot * r[a] + 2.0 * mrdot * rp[a] + mr * rpp[a]
            v[IBP_W, a] += (Ip_Fc[a, 0] * w0 + Ip_Fc[a, 1] * w1 + Ip_Fc[a, 2] * w2
                            + mrdot * (rr * omega[a] - r[a] * rw)
                            + mr * (2.0 * rrp * omega[a] - rp[a] * rw - r[a] * rpw))
            for c in range(3):
                mp.I_B[a, c] += I_Fc[a, c] - mr * r[a] * r[c] + (mr * rr if a == c else 0.0)
        c0, c1, c2 = tcross(r[0], r[1], r[2], rp[0], rp[1], rp[2])  # r x r'
        d0, d1, d2 = tcross(r[0], r[1], r[2], rpp[0], rpp[1], rpp[2])  # r x r''
        v[H, 0] += mr * c0
        v[H, 1] += mr * c1
        v[H, 2] += mr * c2
        v[HP, 0] += mrdot * c0 + mr * d0
        v[HP, 1] += mrdot * c1 + mr * d1
        v[HP, 2] += mrdot * c2 + mr * d2
        mp.s[M] += mr
        mp.s[MDOT] += mrdot


@njit(cache=True)
def momentum(tk, td, body, mom):
    """v_rel = omega x r + r': P += m v_rel, H += I_Fc omega + m r x v_rel,
    T += omega . I_Fc omega / 2 + m |v_rel|^2 / 2."""
    w0, w1, w2 = body.omega[0], body.omega[1], body.omega[2]
    for i in range(tk.n):  # (on scalars: numba compiles each array expression on its own)
        mr = tk.rigid_share[i] * td.m[TK_MASS, i]
        r, rp = td.r[0, i], td.r[1, i]
        k0, k1, k2 = tcross(w0, w1, w2, r[0], r[1], r[2])
        v0, v1, v2 = k0 + rp[0], k1 + rp[1], k2 + rp[2]
        I0, I1, I2 = tmv(td.I[0, i], w0, w1, w2)
        c0, c1, c2 = tcross(r[0], r[1], r[2], v0, v1, v2)
        mom.P[0] += mr * v0
        mom.P[1] += mr * v1
        mom.P[2] += mr * v2
        mom.H[0] += I0 + mr * c0
        mom.H[1] += I1 + mr * c1
        mom.H[2] += I2 + mr * c2
        mom.T[0] += 0.5 * (w0 * I0 + w1 * I1 + w2 * I2) + 0.5 * mr * (v0 * v0 + v1 * v1 + v2 * v2)


@njit(cache=True, inline="always")
def derivatives(tk, at, td, xdot):
    for i in range(tk.n):
        xdot[at.i_tank + i] = td.m[TK_MDOT, i]


@njit(cache=True)
def outputs(x, tk, at, td, gd, out):
    """gd: the tanks' gas (pressurisation.GasData, filled when outputs are wanted)."""
    for i in range(tk.n):
        o = at.o_tank + i * O.size
        out[o + O.mass] = max(x[at.i_tank + i], 0.0)
        out[o + O.mass_rate] = td.m[TK_MDOT, i]
        put(out, o + O.r_TcB_B, td.r[0, i])
        out[o + O.pressure] = gd.tank[G_P, i]
        out[o + O.ullage_volume] = gd.tank[G_V, i]
        out[o + O.gas_temperature] = gd.tank[G_T, i]
        out[o + O.bottle_pressure] = gd.tank[G_P_BOTTLE, i]
