"""Prescribed pointing of a burn (issue 13): an ideal attitude system slaves the hub.

In a burn with prescribed pointing and no [control] (Segment.point_mode != POINT_FREE),
sigma_BN, omega_BN and omegadot are those of the burn's reference frame at every instant
(dynamics.slaved_dynamics). The coupled system is then solved with omegadot given: rows 1-3
give a_B, rows 4-6 the torque the ideal attitude system must apply to the hub,
    tau = [C] a_B + [D] omegadot - f_rot,
reported as `control/prescribed_torque_B` (zero outside the pointed burns).

`aux` carries, from one pass of the dynamics to the next, what the slaved attitude needs
(named offsets below): the mass and its rate, the total thrust and its body rate, the slaving
torque, r_CN_N, and the slaved sigma_BN, omega_BN_B.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.effectors.contract import C, CDOT, MU, MUDOT
from propdyn.engine.effectors.hub import X
from propdyn.engine.gnc.references import velocity_frame
from propdyn.engine.layout import Field, Kind, field_offsets
from propdyn.engine.vec import put, solve_dense

# Segment.point_mode: free attitude; [BN] = point_R [PN](r_B, v_B) along the velocity;
# [BN] = point_R in a fixed direction
POINT_FREE, POINT_VELOCITY, POINT_FIXED = 0, 1, 2

OUTPUTS = (
    Field("control/prescribed_torque_B", (3,), "N m",
          "torque (a couple on the hub) an ideal attitude system must deliver for the "
          "prescribed pointing of the burns (zero outside them), body frame"),
)
KIND = Kind("", outputs=OUTPUTS)  # full paths, once per model
O = field_offsets("PointingOutputs", OUTPUTS)

# aux: m, mdot, F_B, Fdot_B, torque, r_CN_N, then the slaved sigma_BN, omega_BN_B
A_M, A_MDOT, A_F, A_FDOT, A_TORQUE, A_R_C, A_SIGMA, A_OMEGA, AUX_SIZE = (
    0, 1, 2, 5, 8, 11, 14, 17, 20)
SLAVE_DT = 1e-2  # [s] central difference of the reference rate along the path (O(dt^2))
# [m/s] a burn pointed along the velocity fails when |v_BN_N| falls to this (stepping/events):
# the velocity frame turns at about |a_perp| / |v| (1e4 rad/s under 1 g at this speed) and
# its rate, by central difference over +-SLAVE_DT, straddles the reversal of v long before
VELOCITY_FLOOR = 1e-3


@njit(cache=True)
def solve_slaved(system, omegadot_in, aux):
    """[A] a_B = f_trans - [B] omegadot (rows 1-3) and the slaving torque (rows 4-6) into
    aux; returns [a_B; omegadot]."""
    S, f = system.M, system.f
    rhs_t = np.empty(3)
    for a in range(3):
        rhs_t[a] = f[a] - (S[a, 3] * omegadot_in[0] + S[a, 4] * omegadot_in[1]
                           + S[a, 5] * omegadot_in[2])
    sol = np.empty(6)
    put(sol, 0, solve_dense(S[0:3, 0:3].copy(), rhs_t))
    put(sol, 3, omegadot_in)
    for a in range(3):
        aux[A_TORQUE + a] = -f[3 + a]
        for b in range(3):
            aux[A_TORQUE + a] += S[3 + a, b] * sol[b] + S[3 + a, 3 + b] * sol[3 + b]
    return sol


@njit(cache=True)
def record(thr, fl, m_sc, mdot_sc, r_CN_N, aux):
    """What slaved_dynamics needs for the jerk: m, mdot, the total thrust F_B and its body
    rate (eq. 27: F_j = -c_j mu_j e_j, so Fdot_j = -(c_j mudot_j + cdot_j mu_j) e_j; cdot
    is 0 unless the thruster is pressure-fed), r_CN_N."""
    aux[A_M], aux[A_MDOT] = m_sc, mdot_sc
    for j in range(thr.n):
        if fl.v[MU, j] != 0.0 or fl.v[MUDOT, j] != 0.0:
            s_Fdot = -(fl.v[C, j] * fl.v[MUDOT, j] + fl.v[CDOT, j] * fl.v[MU, j])
            for a in range(3):
                aux[A_F + a] += fl.F[j, a]
                aux[A_FDOT + a] += s_Fdot * thr.exhaust_B[j, a]
    put(aux, A_R_C, r_CN_N)


@njit(cache=True)
def slaved_attitude(x, seg, a_N):
    """[BN] and omega_BN_N of the burn's reference frame at state x (B's r, v; a_N: B's
    inertial acceleration). Fixed direction: [BN] = seg.point_R, omega = 0. Along the
    velocity: [BN] = [RP][PN], P = (v, h x v, h)/norms of B, omega = omega_PN
    (references.velocity_aligned, exact for any trajectory given the true a_N)."""
    if seg.point_mode == POINT_FIXED:
        return seg.point_R.copy(), np.zeros(3)
    PN, w_N = velocity_frame(x[X.r_BN_N:X.r_BN_N + 3], x[X.v_BN_N:X.v_BN_N + 3], a_N)
    return seg.point_R @ PN, w_N


@njit(cache=True)
def outputs(at, aux, prescribed, out):
    o = at.o_point + O.control_prescribed_torque_B
    for a in range(3):  # the slaving torque (zero unless prescribed)
        out[o + a] = aux[A_TORQUE + a] if prescribed else 0.0
