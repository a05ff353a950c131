"""Spherical-pendulum propellant slosh (seed 002), as plain jitted kernels on float64 arrays.

Model: pendulum j is a point mass m on a massless rigid rod of length l, pivoting about the
tank centre T (`d_B` = r_T/B). Its frame P0 is fixed in B (`P_B`: 3x3, ROWS = p1, p2, p3 in B
components) and the rod direction is (eq. 6)
    e = cos(phi) cos(theta) p1 + sin(phi) cos(theta) p2 - sin(theta) p3,   r_Pc/B = d + l e.
The state of one pendulum is `y4 = (phi, theta, phi_dot, theta_dot)`.

Unit vectors used throughout (derived from eq. 6; they are the seed's projection axes):
    u_phi   = de/dphi / cos(theta) = -sin(phi) p1 + cos(phi) p2      (p2' of eq. 37)
    u_theta = de/dtheta = -sin(theta)(cos(phi) p1 + sin(phi) p2) - cos(theta) p3
(e, u_theta, u_phi) is a right-handed orthonormal triad, and r' = l (cos(theta) phi_dot u_phi
+ theta_dot u_theta) (eq. 7).

Contract (docs/engine.md): the hub solves M [a_B; omegadot] = f for the NON-gravitational
acceleration a_B of B. Gravity acts alike on every mass, so a pendulum sees a_B only.

Pendulum equation (eqs. 27-42, re-derived): the rod force is along e, so the torque balance
about T, m l x a_P = l x F (eqs. 33-34), is the tangential part of m a_P = F, with the point's
inertial (non-gravitational) acceleration (eq. 19)
    a_P = a_B + omegadot x r + kappa + r'',   kappa = omega x (omega x r) + 2 omega x r'
and F = -D r' the damper force on the mass (ERRATA 12: its torque about T is -l x (D l')).
Projecting on u_phi and u_theta gives (derived; equal to eqs. 41-42 divided by m l cos(theta)
and m l):
    phi_ddot   = a_phi . a_B + b_phi . omegadot + c_phi        (eqs. 45-48)
    theta_ddot = a_theta . a_B + b_theta . omegadot + c_theta  (eqs. 51-54)
    a_phi = -u_phi / (l cos theta),   b_phi = -(r x u_phi) / (l cos theta),
    c_phi = -u_phi . (kappa + w - F/m) / (l cos theta),
    a_theta = -u_theta / l,   b_theta = -(r x u_theta) / l,
    c_theta = -u_theta . (kappa + w - F/m) / l,
where w is the velocity-squared part of r'' (eq. 8). The seed's b vectors use [l~]([l~]+[d~])
= [l~][r~]; they agree with the above. Garbled in the seed and corrected here: eqs. 36 and 48
have 2 omega x l for 2 omega x l'; eq. 42 has [w~][w~][w~] d for [w~][w~] d; eq. 52 lacks the
prime and the tilde of p2'^T [l~]; eq. 28 omits the damper's moment arm (ERRATA 12).

System terms (derived from eqs. 14 and 26, replacing the garbled eqs. 55-63): the point mass
contributes m a_P to the translational equation and r x m a_P to the rotational one (about B);
the damper and the rod act between mass and hub and cancel in both sums (the damper's
reaction on the hub acts at the hub point under the mass, or as the couple l x (D l'): the
totals are the same, and the power lost is l'.D l' >= 0). With
r'' = rho_phi phi_ddot + rho_theta theta_ddot + w, rho_phi = l cos(theta) u_phi,
rho_theta = l u_theta:
    A_j = m (1 + rho_phi a_phi^T + rho_theta a_theta^T)      (= m e e^T)
    B_j = m (-[r~] + rho_phi b_phi^T + rho_theta b_theta^T)  (= -m e e^T [r~])
    C_j = [r~] A_j,   D_j = [r~] B_j,
    f_j = -m (kappa + w + rho_phi c_phi + rho_theta c_theta),   f_rot_j = r x f_j.
The velocity part r x (-m kappa) equals the contract's -omega x (I_B omega) - I_B' omega
- omega x h with the MINUS sign on I_B' omega (ERRATA 13; checked in the tests).

Variable mass (derived): the mass leaves the point mass at r_Pc with zero velocity relative to
it, so the point itself obeys m a_P = F (no reaction force, no torque): the pendulum equation
and A..D, f above hold unchanged with the current m. What happens to the mass next decides the
mass-rate terms:
  * it leaves the spacecraft there (shed with the point's velocity): NO mass-rate terms
    (call with mass_dot = mass_ddot = 0);
  * it joins the internal flow to a nozzle (the engine's full mass model, ERRATA 10): pass
    mass_dot, mass_ddot; the pendulum then adds the contract's terms for q = m r, i.e.
    f_trans -= 2 mdot v_rel + mddot r and f_rot -= mdot r x v_rel (v_rel = omega x r + r'),
    and the flow line to the nozzle must start at r_Pc (momentum mu (r_N - r_Pc), angular
    momentum mu r_Pc x r_N about B, mu = -mdot).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from propdyn.engine.effectors.contract import M, MDOT, MR, Q, QP
from propdyn.engine.effectors.tanks import TK_MASS, TK_MDDOT, TK_MDOT
from propdyn.engine.layout import Field, Kind, field_offsets
from propdyn.engine.vec import cross as _cross, put, tcross

COEF_SIZE = 14  # a_phi(3), b_phi(3), c_phi, a_theta(3), b_theta(3), c_theta
SWITCH_THETA = np.pi / 4.0  # seed, "Reference system change": switch when |theta| reaches pi/4

STATE = (
    Field("phi", (), "rad", "pendulum angle phi in its current frame"),
    Field("theta", (), "rad", "pendulum angle theta in its current frame"),
    Field("phi_dot", (), "rad/s", "rate of phi"),
    Field("theta_dot", (), "rad/s", "rate of theta"),
)
OUTPUTS = (*STATE,
           Field("l_B", (3,), "m", "pendulum vector from the pivot to the slosh mass, body frame"))
KIND = Kind("pendulum", state=STATE, outputs=OUTPUTS)
Y = field_offsets("PendulumState", STATE)  # Y.theta == 1 within a pendulum's block
O = field_offsets("PendulumOutputs", OUTPUTS)


class PendulumParams(NamedTuple):
    n: int
    mass: np.ndarray  # (n,)
    length: np.ndarray  # (n,)
    d_B: np.ndarray  # (n, 3) pivot (tank centre) r_TB_B
    damping_B: np.ndarray  # (n, 3, 3)
    tank: np.ndarray  # (n,) int64 index of the tank it drains with, -1 if none
    share: np.ndarray  # (n,) share of its tank's propellant this pendulum carries


class PendulumData(NamedTuple):
    mass: np.ndarray  # (n,) current mass (drains with its tank)
    mdot: np.ndarray
    mddot: np.ndarray
    r: np.ndarray  # (n, 3) r_Pc/B
    rp: np.ndarray  # (n, 3) its body rate
    coef: np.ndarray  # (n, COEF_SIZE) filled by coupled_terms



@njit(cache=True)
def pendulum_basis(y4, P_B):
    """(e, u_phi, u_theta) in B components (eq. 6 and its angle derivatives, see module doc)."""
    cphi, sphi = np.cos(y4[0]), np.sin(y4[0])
    cth, sth = np.cos(y4[1]), np.sin(y4[1])
    e, u_phi, u_theta = np.empty(3), np.empty(3), np.empty(3)
    for k in range(3):  # (element loops: numba compiles each array expression alone)
        p1, p2, p3 = P_B[0, k], P_B[1, k], P_B[2, k]
        e[k] = cth * cphi * p1 + cth * sphi * p2 - sth * p3  # eq. 6
        u_phi[k] = -sphi * p1 + cphi * p2  # eq. 37 (p2')
        u_theta[k] = -sth * cphi * p1 - sth * sphi * p2 - cth * p3  # derived: de/dtheta
    return e, u_phi, u_theta


@njit(cache=True)
def pendulum_kinematics(y4, length, d_B, P_B, out_r, out_rp):
    """out_r = r_Pc/B (eq. 6), out_rp = r'_Pc/B (eq. 7), both in B components."""
    e, u_phi, u_theta = pendulum_basis(y4, P_B)
    rate_phi = length * np.cos(y4[1]) * y4[2]
    rate_theta = length * y4[3]
    for k in range(3):
        out_r[k] = d_B[k] + length * e[k]
        out_rp[k] = rate_phi * u_phi[k] + rate_theta * u_theta[k]


@njit(cache=True)
def _velocity_squared_acceleration(y4, length, P_B, e, u_phi):
    """w: the part of r'' not multiplying phi_ddot, theta_ddot (eq. 8)."""
    cphi, sphi = np.cos(y4[0]), np.sin(y4[0])
    cth, sth = np.cos(y4[1]), np.sin(y4[1])
    phid, thd = y4[2], y4[3]
    w = np.empty(3)
    for k in range(3):
        d2e_dphi2 = -cth * (cphi * P_B[0, k] + sphi * P_B[1, k])  # derived from eq. 6
        d2e_dphidtheta = -sth * u_phi[k]
        d2e_dtheta2 = -e[k]
        w[k] = length * (phid * phid * d2e_dphi2 + 2.0 * phid * thd * d2e_dphidtheta
                         + thd * thd * d2e_dtheta2)
    return w


@njit(cache=True)
def _store_coefficients(coef, k0, u, scale, r, g):
    """coef[k0:k0+7] = a, b, c of one angle: a = -u s, b = -(r x u) s, c = -(u . g) s."""
    r_x_u = _cross(r, u)
    for k in range(3):
        coef[k0 + k] = -u[k] * scale
        coef[k0 + 3 + k] = -r_x_u[k] * scale
    coef[k0 + 6] = -(u[0] * g[0] + u[1] * g[1] + u[2] * g[2]) * scale


@njit(cache=True)
def _add_point_mass_rows(M, f, mass, r, rho_phi, rho_theta, w, kappa, coef):
    """Adds m a_P (translation) and r x m a_P (rotation about B), eqs. 14/26 re-derived."""
    A_j = np.zeros((3, 3))
    B_j = np.zeros((3, 3))
    f_j = np.empty(3)
    for i in range(3):
        A_j[i, i] = mass
        for k in range(3):
            A_j[i, k] += mass * (rho_phi[i] * coef[k] + rho_theta[i] * coef[7 + k])
            B_j[i, k] = mass * (rho_phi[i] * coef[3 + k] + rho_theta[i] * coef[10 + k])
        f_j[i] = -mass * (kappa[i] + w[i] + rho_phi[i] * coef[6] + rho_theta[i] * coef[13])
    # -m [r~] (the omegadot x r term of a_P)
    B_j[0, 1] += mass * r[2]
    B_j[0, 2] -= mass * r[1]
    B_j[1, 0] -= mass * r[2]
    B_j[1, 2] += mass * r[0]
    B_j[2, 0] += mass * r[1]
    B_j[2, 1] -= mass * r[0]
    for k in range(3):
        r_x_A = tcross(r[0], r[1], r[2], A_j[0, k], A_j[1, k], A_j[2, k])
        r_x_B = tcross(r[0], r[1], r[2], B_j[0, k], B_j[1, k], B_j[2, k])
        for i in range(3):
            M[i, k] += A_j[i, k]
            M[i, 3 + k] += B_j[i, k]
            M[3 + i, k] += r_x_A[i]
            M[3 + i, 3 + k] += r_x_B[i]
    r_x_f = _cross(r, f_j)
    for i in range(3):
        f[i] += f_j[i]
        f[3 + i] += r_x_f[i]


@njit(cache=True)
def _relative_motion(y4, length, d_B, P_B, omega):
    """r = r_Pc/B, v_rel = omega x r + r' and r x v_rel (B components): the point mass's
    motion relative to B's translation."""
    r = np.empty(3)
    rp = np.empty(3)
    pendulum_kinematics(y4, length, d_B, P_B, r, rp)
    v_rel = _cross(omega, r)
    for i in range(3):  # (element loops here: numba compiles each array expression alone)
        v_rel[i] += rp[i]
    return r, v_rel, _cross(r, v_rel)


@njit(cache=True)
def add_pendulum_mass_flow_terms(y4, mass_dot, mass_ddot, length, d_B, P_B, omega, f):
    """Contract mass-rate terms of q = m r for mass flowing on to a nozzle (see module doc).

    derived: -2 omega x q' - q'' and -I_B' omega - h' - omega x h of docs/engine.md, mass-rate
    parts only: f_trans -= 2 mdot v_rel + mddot r,  f_rot -= mdot r x v_rel.
    """
    r, v_rel, r_x_v = _relative_motion(y4, length, d_B, P_B, omega)
    for i in range(3):
        f[i] -= 2.0 * mass_dot * v_rel[i] + mass_ddot * r[i]
        f[3 + i] -= mass_dot * r_x_v[i]


@njit(cache=True)
def add_pendulum_terms(y4, mass, length, d_B, P_B, D_B, omega, M, f, coef,
                       mass_dot=0.0, mass_ddot=0.0):
    """Adds this pendulum (point mass m at r_Pc) to M [a_B; omegadot] = f; fills coef[14].

    coef = a_phi(3), b_phi(3), c_phi, a_theta(3), b_theta(3), c_theta (eqs. 45-54, re-derived,
    damping with its moment arm, ERRATA 12). mass_dot/mass_ddot: see the module doc (0 when the
    mass is shed at the pendulum point; the pendulum's rates when it flows on to a nozzle).
    """
    e, u_phi, u_theta = pendulum_basis(y4, P_B)
    r = np.empty(3)
    rp = np.empty(3)
    pendulum_kinematics(y4, length, d_B, P_B, r, rp)
    cth = np.cos(y4[1])
    damper_force = np.empty(3)  # on the mass; torque about T is -l x (D l') (eq. 28, ERRATA 12)
    for i in range(3):
        damper_force[i] = -(D_B[i, 0] * rp[0] + D_B[i, 1] * rp[1] + D_B[i, 2] * rp[2])
    kappa = _cross(omega, _cross(omega, r))  # + 2 omega x r' (eq. 19)
    w_x_rp = _cross(omega, rp)
    w = _velocity_squared_acceleration(y4, length, P_B, e, u_phi)  # eq. 8
    g = np.empty(3)
    rho_phi, rho_theta = np.empty(3), np.empty(3)
    for i in range(3):  # (element loops: numba compiles each array expression alone)
        kappa[i] += 2.0 * w_x_rp[i]
        g[i] = kappa[i] + w[i] - damper_force[i] / mass
        rho_phi[i] = length * cth * u_phi[i]  # dr/dphi (eq. 7)
        rho_theta[i] = length * u_theta[i]  # dr/dtheta (eq. 7)
    # eqs. 46-48, then 52-54 (derived); np.int64: a literal would compile it once per value
    _store_coefficients(coef, np.int64(0), u_phi, 1.0 / (length * cth), r, g)
    _store_coefficients(coef, np.int64(7), u_theta, 1.0 / length, r, g)
    _add_point_mass_rows(M, f, mass, r, rho_phi, rho_theta, w, kappa, coef)
    if mass_dot != 0.0 or mass_ddot != 0.0:
        add_pendulum_mass_flow_terms(y4, mass_dot, mass_ddot, length, d_B, P_B, omega, f)


@njit(cache=True)
def pendulum_accelerations(coef, a_B, omegadot):
    """(phi_ddot, theta_ddot) from the solved a_B, omegadot (eqs. 67-68)."""
    phi_ddot = coef[6]
    theta_ddot = coef[13]
    for k in range(3):
        phi_ddot += coef[k] * a_B[k] + coef[3 + k] * omegadot[k]
        theta_ddot += coef[7 + k] * a_B[k] + coef[10 + k] * omegadot[k]
    return phi_ddot, theta_ddot


@njit(cache=True)
def add_pendulum_momentum(y4, mass, length, d_B, P_B, omega, P_acc, H_acc, T_acc):
    """P_acc += m v_rel, H_acc += r x m v_rel, T_acc[0] += m |v_rel|^2 / 2 (docs/engine.md).

    v_rel = omega x r + r' (B components). T_acc is a length-1 array (numba cannot add to a
    float in place). For the mass leaving at the pendulum point, call it with mass = -mdot: it
    gives the rates at which momentum and energy leave relative to B's translation.
    """
    _, v_rel, r_x_v = _relative_motion(y4, length, d_B, P_B, omega)
    for k in range(3):
        P_acc[k] += mass * v_rel[k]
        H_acc[k] += mass * r_x_v[k]
    T_acc[0] += 0.5 * mass * (v_rel[0] ** 2 + v_rel[1] ** 2 + v_rel[2] ** 2)


@njit(cache=True)
def add_pendulum_mass_properties(y4, mass, length, d_B, P_B, q_acc, I_acc):
    """q_acc += m r (first moment about B), I_acc += m [r~][r~]^T (inertia about B)."""
    r = np.empty(3)
    rp = np.empty(3)
    pendulum_kinematics(y4, length, d_B, P_B, r, rp)
    r2 = r[0] ** 2 + r[1] ** 2 + r[2] ** 2
    for i in range(3):
        q_acc[i] += mass * r[i]
        for k in range(3):
            I_acc[i, k] -= mass * r[i] * r[k]
        I_acc[i, i] += mass * r2


@njit(cache=True)
def frame_switch(y4, length, P_B):
    """(new_P_B, new_y4): new p1 along the rod, angles 0, rates from l' (eqs. 73-74).

    The new frame is P0 turned by phi about p3, then by theta about p2' (seed, Fig. 4):
    rows (e, u_phi, -u_theta). l and l' are unchanged (ERRATA 15).
    """
    e, u_phi, u_theta = pendulum_basis(y4, P_B)
    new_P = np.empty((3, 3))
    for a in range(3):
        new_P[0, a] = e[a]
        new_P[1, a] = u_phi[a]
        new_P[2, a] = -u_theta[a]
    r = np.empty(3)
    rp = np.empty(3)
    pendulum_kinematics(y4, length, np.zeros(3), P_B, r, rp)
    new_y4 = np.zeros(4)
    new_y4[2] = (rp @ new_P[1]) / length  # eq. 73
    new_y4[3] = -(rp @ new_P[2]) / length  # eq. 74
    return new_P, new_y4


# ------------------------------------------------------------------ the effector's roles


@njit(cache=True)
def _y4(x, at, k):
    o = at.i_pend + Y.size * k
    return x[o:o + Y.size]


def new_data(n: int) -> PendulumData:
    return PendulumData(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 3)),
                        np.zeros((n, 3)), np.zeros((n, COEF_SIZE)))


@njit(cache=True, inline="always")
def state(x, pend, at, P_B, td, pd):
    """Fills pd: masses (a pendulum with a tank carries a fixed share of its propellant),
    r, r'; the coefficients zeroed (a drained pendulum keeps 0)."""
    for k in range(pend.n):
        pd.mass[k] = pend.mass[k]
        pd.mdot[k] = 0.0
        pd.mddot[k] = 0.0
        pd.coef[k, :] = 0.0
        tank = pend.tank[k]
        if tank >= 0:  # drains with its tank
            pd.mass[k] = pend.share[k] * td.m[TK_MASS, tank]
            pd.mdot[k] = pend.share[k] * td.m[TK_MDOT, tank]
            pd.mddot[k] = pend.share[k] * td.m[TK_MDDOT, tank]
        pendulum_kinematics(_y4(x, at, k), pend.length[k], pend.d_B[k], P_B[k], pd.r[k],
                            pd.rp[k])


@njit(cache=True, inline="always")
def coupled_terms(x, pend, at, P_B, pd, body, system):
    """Each live pendulum's point-mass rows (add_pendulum_terms); with the full mass model
    and a tank, the mass-rate terms of its propellant flowing on to the nozzles. A drained
    pendulum has no mass and no dynamics: its coefficients stay 0."""
    for k in range(pend.n):
        if pd.mass[k] <= 0.0:
            continue
        y4, L, d, frame = _y4(x, at, k), pend.length[k], pend.d_B[k], P_B[k]
        add_pendulum_terms(y4, pd.mass[k], L, d, frame, pend.damping_B[k], body.omega,
                           system.M, system.f, pd.coef[k])
        if body.full and pend.tank[k] >= 0:
            add_pendulum_mass_flow_terms(y4, pd.mdot[k], pd.mddot[k], L, d, frame, body.omega,
                                         system.f)


@njit(cache=True, inline="always")
def mass_properties(x, pend, at, P_B, pd, mp):
    for k in range(pend.n):
        mk = pd.mass[k]
        if mk <= 0.0:
            continue
        add_pendulum_mass_properties(_y4(x, at, k), mk, pend.length[k], pend.d_B[k], P_B[k],
                                     mp.v[Q], mp.I_B)
        mp.s[M] += mk
        mp.s[MDOT] += pd.mdot[k]
        for a in range(3):
            mp.v[QP, a] += pd.mdot[k] * pd.r[k, a] + mk * pd.rp[k, a]
            mp.v[MR, a] += pd.mdot[k] * pd.r[k, a]


@njit(cache=True)
def momentum(x, pend, at, P_B, pd, body, mom):
    for k in range(pend.n):
        if pd.mass[k] > 0.0:
            add_pendulum_momentum(_y4(x, at, k), pd.mass[k], pend.length[k], pend.d_B[k],
                                  P_B[k], body.omega, mom.P, mom.H, mom.T)


@njit(cache=True, inline="always")
def derivatives(x, pend, at, pd, td, sol, xdot):
    """Angles' rates, and (phi_ddot, theta_ddot) from the solved a_B, omegadot (eqs. 67-68);
    a pendulum drained with its tank freezes."""
    for k in range(pend.n):
        o = at.i_pend + Y.size * k
        phi_ddot, theta_ddot = pendulum_accelerations(pd.coef[k], sol[0:3], sol[3:6])
        drained = pend.tank[k] >= 0 and td.m[TK_MASS, pend.tank[k]] <= 0.0
        xdot[o + Y.phi] = 0.0 if drained else x[o + Y.phi_dot]
        xdot[o + Y.theta] = 0.0 if drained else x[o + Y.theta_dot]
        xdot[o + Y.phi_dot] = phi_ddot
        xdot[o + Y.theta_dot] = theta_ddot


@njit(cache=True)
def outputs(x, pend, at, pd, out):
    for k in range(pend.n):
        o = at.o_pend + k * O.size
        put(out, o, _y4(x, at, k))
        put(out, o + O.l_B, pd.r[k] - pend.d_B[k])  # from the pivot to the mass
