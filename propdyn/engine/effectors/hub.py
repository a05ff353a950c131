"""The hub: the rigid body B whose motion the coupled system solves for, and the spacecraft
totals it reports (mass properties about C, momenta, the seed-002 conserved quantities).

State: r_BN_N, v_BN_N, sigma_BN, omega_BN_B. The hub is a rigid effector (eqs. 44, 16):
constant mass, centre of mass and inertia.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from propdyn.engine.effectors.contract import M, MDOT, MR, Q, QP, ROT, TRANS
from propdyn.engine.gnc.mrp import mrp_kinematics
from propdyn.engine.layout import Field, Kind, field_offsets
from propdyn.engine.vec import add3, put, set3, tcross, tmtv, tmv

STATE = (
    Field("r_BN_N", (3,), "m", "position of body origin B from N, inertial frame"),
    Field("v_BN_N", (3,), "m/s", "inertial velocity of B, inertial frame"),
    Field("sigma_BN", (3,), "-", "MRP attitude of B relative to N (shadow set when |sigma| > 1)"),
    Field("omega_BN_B", (3,), "rad/s", "angular velocity of B relative to N, body frame"),
)
OUTPUTS = (  # the spacecraft's own series, full paths, in the result's order
    Field("hub/r_BN_N", (3,), "m", "position of body origin B from N, inertial frame"),
    Field("hub/v_BN_N", (3,), "m/s", "inertial velocity of B, inertial frame"),
    Field("hub/sigma_BN", (3,), "-", "MRP attitude of B relative to N (|sigma| <= 1)"),
    Field("hub/omega_BN_B", (3,), "rad/s", "angular velocity of B relative to N, body frame"),
    Field("hub/r_CN_N", (3,), "m", "spacecraft centre of mass C from N, inertial frame"),
    Field("hub/v_CN_N", (3,), "m/s", "inertial velocity of C"),
    Field("hub/mass", (), "kg", "whole spacecraft mass"),
    Field("hub/r_CB_B", (3,), "m", "centre of mass C from B, body frame"),
    Field("hub/inertia_C_B", (3, 3), "kg m^2", "whole spacecraft inertia about C, body frame"),
    Field("conserved/orbital_energy", (), "J", "1/2 m |v_C|^2 + m Phi(r_C)"),
    Field("conserved/rotational_energy", (), "J", "kinetic energy about C (seed 002 eq. 69)"),
    Field("conserved/orbital_angular_momentum_N", (3,), "kg m^2/s", "m r_C x v_C"),
    Field("conserved/rotational_angular_momentum_C_N", (3,), "kg m^2/s",
          "angular momentum about C (seed 002 eq. 71), internal flow included"),
    Field("conserved/linear_momentum_N", (3,), "kg m/s",
          "linear momentum of everything inside the spacecraft, internal flow included"),
    Field("conserved/angular_momentum_N", (3,), "kg m^2/s",
          "angular momentum about N of everything inside the spacecraft"),
    Field("exhaust/linear_momentum_N", (3,), "kg m/s",
          "linear momentum carried away by the exhaust"),
    Field("exhaust/angular_momentum_N", (3,), "kg m^2/s",
          "angular momentum about N carried away by the exhaust"),
    Field("hub/mass_rate", (), "kg/s", "rate of change of the spacecraft mass"),
)
KIND = Kind("hub", state=STATE, outputs=OUTPUTS)
X = field_offsets("HubState", STATE)  # X.sigma_BN == 6: offsets in the state vector
O = field_offsets("HubOutputs", OUTPUTS)  # O.r_CB_B: offsets in the diagnostics row


class HubParams(NamedTuple):
    mass: float
    r_BcB_B: np.ndarray  # (3,) hub centre of mass from B
    I_Bc_B: np.ndarray  # (3, 3) about the hub centre of mass


@njit(cache=True)
def _inertia_about_B(hub):
    """eq. 44: I_B = I_Bc + m [r~][r~]^T."""
    mh, rh = hub.mass, hub.r_BcB_B
    rh2 = rh[0] * rh[0] + rh[1] * rh[1] + rh[2] * rh[2]
    Ih = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            Ih[a, b] = hub.I_Bc_B[a, b] - mh * rh[a] * rh[b] + (mh * rh2 if a == b else 0.0)
    return Ih


@njit(cache=True, inline="always")
def mass_properties(hub, mp):
    """Rigid and of constant mass: m, q = m r_Bc (eq. 16), I_B (eq. 44); no rates."""
    Ih = _inertia_about_B(hub)
    for a in range(3):
        mp.v[Q, a] += hub.mass * hub.r_BcB_B[a]
        for b in range(3):
            mp.I_B[a, b] += Ih[a, b]
    mp.s[M] += hub.mass


@njit(cache=True)
def momentum(hub, body, mom):
    """v_rel = omega x r_Bc: P += m v_rel, H += I_B omega, T += omega . I_B omega / 2."""
    w, r = body.omega, hub.r_BcB_B
    h0, h1, h2 = tmv(_inertia_about_B(hub), w[0], w[1], w[2])
    k0, k1, k2 = tcross(w[0], w[1], w[2], r[0], r[1], r[2])
    mom.P[0] += hub.mass * k0
    mom.P[1] += hub.mass * k1
    mom.P[2] += hub.mass * k2
    mom.H[0] += h0
    mom.H[1] += h1
    mom.H[2] += h2
    mom.T[0] += 0.5 * (w[0] * h0 + w[1] * h1 + w[2] * h2)


@njit(cache=True, inline="always")
def held_commands(force_B, torque_B, system):
    """Ideal control force and torque held over the segment, applied to the hub."""
    add3(system.f, TRANS, 1.0, force_B[0], force_B[1], force_B[2])
    add3(system.f, ROT, 1.0, torque_B[0], torque_B[1], torque_B[2])


@njit(cache=True, inline="always")
def derivatives(x, body, sol, g_N, xdot):
    """r' = v; v' = [NB] a_B + g(r_C) (gravity at C, docs/engine.md); sigma' (eq. 65 of
    seed 000's MRP kinematics); omega' from the solve."""
    a0, a1, a2 = tmtv(body.BN, sol[0], sol[1], sol[2])
    for a in range(3):
        xdot[X.r_BN_N + a] = x[X.v_BN_N + a]
        xdot[X.omega_BN_B + a] = sol[3 + a]
    xdot[X.v_BN_N] = a0 + g_N[0]
    xdot[X.v_BN_N + 1] = a1 + g_N[1]
    xdot[X.v_BN_N + 2] = a2 + g_N[2]
    put(xdot, X.sigma_BN, mrp_kinematics(x[X.sigma_BN:X.sigma_BN + 3], body.omega))


@njit(cache=True)
def outputs(x, body, mp, mom, X_B, r_CN_N, U_per_mass, exhaust_P, exhaust_H, out):
    """The spacecraft's series (docs/results.md, `conserved/*` while mass flows). Body
    components; c = r_CB, cdot = omega x c + c' (inertial rate of c); bodies b (hub, rigid
    fuel of each tank, pendulums) with mass rates mdot_b at r_b.
      X = p - m v_C = sum_j mu_j (r_Nj - c)            (outflow: bodies + internal flow lines)
      Y = P_bodies - m v_C = -sum_b mdot_b (r_b - c)    (bodies only; X = Y = 0 without flow)
      H_C = H_B - m c x cdot - c x X = H_N - r_C x p    (about C: no r_B, no v_B)
      T_C = T_B - m |cdot|^2 / 2 - cdot . Y = sum_b 1/2 m_b |v_b - v_C|^2 + 1/2 w.I_b w >= 0
    The quantities about C are formed from small body-frame terms directly: taking
    H_N - m r_C x v_C or T - m v_C^2 / 2 in orbit would lose them to cancellation. H_N
    itself (closed-system check) is H_orb + [NB](H_B - m c x cdot) + r_B x X_N."""
    # (on scalars, each line the same arithmetic in the same order as its vector form in
    # the comment: numba compiles an array expression into a loop of its own, about 2.5 s
    # of a cold compile for this function; issue 12)
    m_sc, mdot = mp.s[M], mp.s[MDOT]
    w, BN, q, qp, mr = body.omega, body.BN, mp.v[Q], mp.v[QP], mp.v[MR]
    c0, c1, c2 = q[0] / m_sc, q[1] / m_sc, q[2] / m_sc  # c = q / m
    # Y_B = mdot c - sum_b mdot_b r_b: -sum_b mdot_b (r_b - c), exactly zero without flow
    Y0, Y1, Y2 = mdot * c0 - mr[0], mdot * c1 - mr[1], mdot * c2 - mr[2]
    # c' from (m c)' = m c' + mdot c (eq. 20); cdot = omega x c + c', body components
    k0, k1, k2 = tcross(w[0], w[1], w[2], c0, c1, c2)
    d0 = k0 + (qp[0] - mdot * c0) / m_sc
    d1 = k1 + (qp[1] - mdot * c1) / m_sc
    d2 = k2 + (qp[2] - mdot * c2) / m_sc
    u0, u1, u2 = tmtv(BN, d0, d1, d2)  # v_C = v_B + [NB] cdot
    v0, v1, v2 = x[X.v_BN_N] + u0, x[X.v_BN_N + 1] + u1, x[X.v_BN_N + 2] + u2
    X0, X1, X2 = tmtv(BN, X_B[0], X_B[1], X_B[2])  # X_N
    k0, k1, k2 = tcross(c0, c1, c2, d0, d1, d2)  # H_Bc = H_B - m c x cdot
    h0, h1, h2 = mom.H[0] - m_sc * k0, mom.H[1] - m_sc * k1, mom.H[2] - m_sc * k2
    k0, k1, k2 = tcross(c0, c1, c2, X_B[0], X_B[1], X_B[2])
    # about C (seed 002 eqs. 71-72, flow included): [NB](H_Bc - c x X_B)
    R0, R1, R2 = tmtv(BN, h0 - k0, h1 - k1, h2 - k2)
    # about C (eqs. 69-70): T_B - m |cdot|^2 / 2 - cdot . Y_B
    T_rot = (mom.T[0] - 0.5 * m_sc * (d0 * d0 + d1 * d1 + d2 * d2)
             - (d0 * Y0 + d1 * Y1 + d2 * Y2))
    T_orb = 0.5 * m_sc * (v0 * v0 + v1 * v1 + v2 * v2)
    r0, r1, r2 = r_CN_N[0], r_CN_N[1], r_CN_N[2]
    k0, k1, k2 = tcross(r0, r1, r2, v0, v1, v2)
    o0, o1, o2 = m_sc * k0, m_sc * k1, m_sc * k2  # H_orb = m r_C x v_C
    # H_N = H_orb + [NB] H_Bc + r_B x X_N  (= H_orb + H_rot_N + r_C x X_N)
    a0, a1, a2 = tmtv(BN, h0, h1, h2)
    k0, k1, k2 = tcross(x[X.r_BN_N], x[X.r_BN_N + 1], x[X.r_BN_N + 2], X0, X1, X2)

    put(out, O.r_BN_N, x[X.r_BN_N:X.omega_BN_B + 3])
    put(out, O.r_CN_N, r_CN_N)
    set3(out, O.v_CN_N, v0, v1, v2)
    out[O.mass] = m_sc
    set3(out, O.r_CB_B, c0, c1, c2)
    d = c0 * c0 + c1 * c1 + c2 * c2  # I_C = I_B - m [c~][c~]^T = I_B - m (|c|^2 1 - c c^T)
    for i, ci in enumerate((c0, c1, c2)):
        for j, cj in enumerate((c0, c1, c2)):
            s_ij = -cj * ci + d if i == j else -cj * ci
            out[O.inertia_C_B + 3 * i + j] = mp.I_B[i, j] - m_sc * s_ij
    out[O.conserved_orbital_energy] = T_orb + m_sc * U_per_mass  # Basilisk totOrbEnergy
    out[O.conserved_rotational_energy] = T_rot
    set3(out, O.conserved_orbital_angular_momentum_N, o0, o1, o2)
    set3(out, O.conserved_rotational_angular_momentum_C_N, R0, R1, R2)
    # everything inside the spacecraft, flow included: p = m v_C + X_N, H_N
    set3(out, O.conserved_linear_momentum_N, m_sc * v0 + X0, m_sc * v1 + X1, m_sc * v2 + X2)
    set3(out, O.conserved_angular_momentum_N, (o0 + a0) + k0, (o1 + a1) + k1, (o2 + a2) + k2)
    put(out, O.exhaust_linear_momentum_N, exhaust_P)
    put(out, O.exhaust_angular_momentum_N, exhaust_H)
    out[O.mass_rate] = mdot
