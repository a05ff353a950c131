"""The hot kernel: state derivative of the whole spacecraft, and the diagnostics it implies.

One jitted function, `dynamics`, does arithmetic on the arrays of `KernelModel` and `Segment`
only. It follows docs/engine.md: every effector adds its terms to the coupled 6x6 system
    [A B; C D] [a_B; omegadot] = [f_trans; f_rot]
(translation eq. 26/29, rotation eq. 55, in back-substitution form), the hub solves it, and
each effector then forms its own state derivatives.

Mass-flow convention (ERRATA 1): `mu_j >= 0` is the outflow of nozzle j, tank i loses
`mu_ij = A_ij mu_j` (eq. 58); `mdot` of a tank is negative while firing.
Internal flow (ERRATA 10): propellant leaving tank i for nozzle j is carried along the
straight segment from the tank's fuel centre of mass Fc_i to the nozzle exit N_j. With a
steady mass flow mu_ij along it, the segment holds linear momentum mu_ij (r_Nj - r_Fci) and
angular momentum about B mu_ij r_Fci x r_Nj, whatever the speed along it (massless line).
Without that term the attitude motion would depend on where B is put.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.effectors.gravity import gravity_acceleration, gravity_potential
from propdyn.engine.effectors.pendulums import (
    COEF_SIZE, add_pendulum_mass_flow_terms, add_pendulum_mass_properties, add_pendulum_momentum,
    add_pendulum_terms, pendulum_accelerations, pendulum_kinematics,
)
from propdyn.engine.effectors.tank_models import fuel_properties
from propdyn.engine.gnc.mrp import dcm_to_mrp, mrp_kinematics, mrp_to_dcm
from propdyn.engine.gnc.references import velocity_frame
from propdyn.engine.model import MASS_MODEL_FULL, POINT_FIXED, POINT_FREE
from propdyn.engine.vec import (
    add3, add_skew, congruence_into, cross, mtv, mv, skew_sq_T, solve_dense, tcross, tmtv, tmv,
)

# Flat diagnostics vector: a hub block, then per tank, per thruster, per pendulum blocks.
OUT_HUB = 52
OUT_PER_TANK = 5
OUT_PER_THR = 4
OUT_PER_PEND = 7


OUT_TAIL = 3  # after the per-effector blocks: the torque of slaved pointing (series.py)


def output_size(n_tank: int, n_thr: int, n_pend: int) -> int:
    return (OUT_HUB + OUT_PER_TANK * n_tank + OUT_PER_THR * n_thr + OUT_PER_PEND * n_pend
            + OUT_TAIL)


@njit(cache=True)
def nozzle_flows(t, m, seg, nu, nudot, mu, mudot):
    """Per nozzle: `nu`, the flow each unit share of [A] delivers (throttle x full flow), and
    the outflow `mu = nu * feed`, feed = sum of the live shares: a nozzle loses the feed of an
    empty tank (its row of [A] is zeroed), the other tanks keep supplying their share."""
    for j in range(m.n_thr):
        feed = 0.0
        for i in range(m.n_tank):
            feed += seg.A[i, j]
        # affine over the whole closed segment: a ramp starting at t0 has level 0 there but
        # its slope already (deciding the slope from the level would put a jump inside the
        # first step); the clip only absorbs round-off at a ramp's end
        level = max(seg.thr_a[j] + seg.thr_b[j] * (t - seg.t0), 0.0)
        nu[j] = level * m.thr_max_flow[j]
        nudot[j] = seg.thr_b[j] * m.thr_max_flow[j]
        mu[j] = nu[j] * feed
        mudot[j] = nudot[j] * feed


@njit(cache=True, inline="always")
def _add_flow_line(share, mu_ij, mudot_ij, r_src, rp_src, rN, h_flow, hp_flow, P_mom, H_B,
                   want_out):
    """A straight flow line from a source (fuel centre of mass, or a pendulum) to nozzle exit
    N carrying `share` of mu_ij (ERRATA 10): angular momentum about B share mu_ij r x r_N,
    its body rate, and (diagnostics) linear momentum share mu_ij (r_N - r)."""
    m_ = share * mu_ij
    md = share * mudot_ij
    c0, c1, c2 = tcross(r_src[0], r_src[1], r_src[2], rN[0], rN[1], rN[2])
    d0, d1, d2 = tcross(rp_src[0], rp_src[1], rp_src[2], rN[0], rN[1], rN[2])
    add3(h_flow, 0, m_, c0, c1, c2)
    hp_flow[0] += md * c0 + m_ * d0
    hp_flow[1] += md * c1 + m_ * d1
    hp_flow[2] += md * c2 + m_ * d2
    if want_out:
        add3(P_mom, 0, m_, rN[0] - r_src[0], rN[1] - r_src[1], rN[2] - r_src[2])
        add3(H_B, 0, m_, c0, c1, c2)


@njit(cache=True)
def _add_tank_terms(mr, mrdot, mrddot, r, rp, rpp, I_Fc, Ip_Fc, omega, full, M, f, q, qp, I_B):
    """One tank's fuel body in the coupled system (docs/engine.md), written out so that no
    temporary arrays are made: this runs for every tank in every evaluation.

    q = m r, q' = mdot r + m r', q'' = mddot r + 2 mdot r' + m r''      (eqs. 16-21)
    I_B = I_Fc + m [r~][r~]^T                                           (eq. 45)
    I_B' = I_Fc' + mdot [r~][r~]^T + m ([r~][r'~]^T + [r'~][r~]^T)      (eq. 48, ERRATA 4)
    h = m r x r', h' = mdot r x r' + m r x r''                          (eqs. 37-38)
    f_trans -= w x (w x q) [+ 2 w x q' + q''],  f_rot -= w x (I_B w) [+ I_B' w + h' + w x h]
    """
    w0, w1, w2 = omega[0], omega[1], omega[2]
    rr = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    rw = r[0] * w0 + r[1] * w1 + r[2] * w2
    rpw = rp[0] * w0 + rp[1] * w1 + rp[2] * w2
    rrp = r[0] * rp[0] + r[1] * rp[1] + r[2] * rp[2]
    IBw = np.empty(3)  # I_B omega
    IBpw = np.empty(3)  # I_B' omega
    q_i = np.empty(3)
    qp_i = np.empty(3)
    qpp_i = np.empty(3)  # (scratch: a handful per tank, not per term)
    for a in range(3):
        IBw[a] = (I_Fc[a, 0] * w0 + I_Fc[a, 1] * w1 + I_Fc[a, 2] * w2
                  + mr * (rr * omega[a] - r[a] * rw))
        IBpw[a] = (Ip_Fc[a, 0] * w0 + Ip_Fc[a, 1] * w1 + Ip_Fc[a, 2] * w2
                   + mrdot * (rr * omega[a] - r[a] * rw)
                   + mr * (2.0 * rrp * omega[a] - rp[a] * rw - r[a] * rpw))
        q_i[a] = mr * r[a]
        qp_i[a] = mrdot * r[a] + mr * rp[a]
        qpp_i[a] = mrddot * r[a] + 2.0 * mrdot * rp[a] + mr * rpp[a]
        q[a] += q_i[a]
        qp[a] += qp_i[a]
        M[a, a] += mr
        for c in range(3):
            I_ac = I_Fc[a, c] - mr * r[a] * r[c]
            if a == c:
                I_ac += mr * rr
            M[3 + a, 3 + c] += I_ac
            I_B[a, c] += I_ac
    add_skew(M, r, -mr, 0, 3)
    add_skew(M, r, mr, 3, 0)
    u0, u1, u2 = tcross(w0, w1, w2, q_i[0], q_i[1], q_i[2])
    t0_, t1_, t2_ = tcross(w0, w1, w2, u0, u1, u2)
    add3(f, 0, -1.0, t0_, t1_, t2_)
    t0_, t1_, t2_ = tcross(w0, w1, w2, IBw[0], IBw[1], IBw[2])
    add3(f, 3, -1.0, t0_, t1_, t2_)
    if full:  # the mass-variation terms of eqs. 29 and 55 ([K] part from the tanks)
        c0, c1, c2 = tcross(r[0], r[1], r[2], rp[0], rp[1], rp[2])  # r x r'
        d0, d1, d2 = tcross(r[0], r[1], r[2], rpp[0], rpp[1], rpp[2])  # r x r''
        t0_, t1_, t2_ = tcross(w0, w1, w2, qp_i[0], qp_i[1], qp_i[2])
        add3(f, 0, -2.0, t0_, t1_, t2_)
        add3(f, 0, -1.0, qpp_i[0], qpp_i[1], qpp_i[2])
        add3(f, 3, -1.0, IBpw[0], IBpw[1], IBpw[2])
        add3(f, 3, -1.0, mrdot * c0 + mr * d0, mrdot * c1 + mr * d1, mrdot * c2 + mr * d2)
        t0_, t1_, t2_ = tcross(w0, w1, w2, c0, c1, c2)
        add3(f, 3, -mr, t0_, t1_, t2_)


@njit(cache=True)
def dynamics(t, x, m, seg, xdot, out, want_out):
    """xdot = f(t, x); when `want_out`, also fill the diagnostics vector `out`.
    In a burn with prescribed pointing (seg.point_mode) the attitude is slaved to the
    burn's reference (`slaved_dynamics`); otherwise every state is integrated."""
    if seg.point_mode == POINT_FREE:  # (aux and omegadot_in unused: empty)
        _dynamics(t, x, m, seg, xdot, out, want_out, False, np.empty(0), np.empty(0))
    else:
        slaved_dynamics(t, x, m, seg, xdot, out, want_out, np.zeros(AUX_SIZE))


@njit(cache=True)
def _dynamics(t, x, m, seg, xdot, out, want_out, prescribed, omegadot_in, aux):
    """The coupled dynamics. With `prescribed`, omegadot is `omegadot_in` (the attitude is
    slaved): rows 1-3 give a_B for it, rows 4-6 the torque an ideal attitude system must
    apply to the hub, tau = [C] a_B + [D] omegadot - f_rot, stored in aux[8:11]. aux also
    gets m_sc, mdot_sc, the total thrust F_B and its body rate, r_CN_N (slaved_dynamics)."""
    full = m.mass_model == MASS_MODEL_FULL
    omega = x[9:12]
    BN = mrp_to_dcm(x[6:9])

    nu = np.empty(m.n_thr)
    nudot = np.empty(m.n_thr)
    mu = np.empty(m.n_thr)
    mudot = np.empty(m.n_thr)
    nozzle_flows(t, m, seg, nu, nudot, mu, mudot)

    M = np.zeros((6, 6))
    f = np.zeros(6)
    # mass properties and momenta relative to B's translation (docs/engine.md)
    m_sc = 0.0
    mdot_sc = 0.0
    q = np.zeros(3)
    qp = np.zeros(3)
    I_B = np.zeros((3, 3))
    P_mom = np.zeros(3)
    H_B = np.zeros(3)
    T_B = 0.0
    mdot_r = np.zeros(3)  # sum over bodies of mdot_b r_b (for the outflow's Y, docs/results.md)

    # --- rigid hub: eqs. 44, 16 (constant mass and centre of mass)
    w0, w1, w2 = omega[0], omega[1], omega[2]
    mh = m.hub_mass
    rh = m.r_BcB_B
    rh2 = rh[0] * rh[0] + rh[1] * rh[1] + rh[2] * rh[2]
    Ih = np.empty((3, 3))
    for a in range(3):
        for b in range(3):  # eq. 44
            Ih[a, b] = m.I_hub_Bc_B[a, b] - mh * rh[a] * rh[b] + (mh * rh2 if a == b else 0.0)
            M[3 + a, 3 + b] += Ih[a, b]
            I_B[a, b] += Ih[a, b]
        M[a, a] += mh
        q[a] += mh * rh[a]
    add_skew(M, rh, -mh, 0, 3)
    add_skew(M, rh, mh, 3, 0)
    u0, u1, u2 = tcross(w0, w1, w2, mh * rh[0], mh * rh[1], mh * rh[2])
    t0_, t1_, t2_ = tcross(w0, w1, w2, u0, u1, u2)
    add3(f, 0, -1.0, t0_, t1_, t2_)
    h0, h1, h2 = tmv(Ih, w0, w1, w2)
    t0_, t1_, t2_ = tcross(w0, w1, w2, h0, h1, h2)
    add3(f, 3, -1.0, t0_, t1_, t2_)
    m_sc += mh
    if want_out:
        v = cross(omega, rh)
        P_mom += mh * v
        H_B += mv(Ih, omega)
        T_B += 0.5 * (omega @ mv(Ih, omega))

    # --- tanks: fuel bodies with moving centre of mass and changing inertia (sec. 7)
    r_T = np.empty(3)
    r_m = np.empty(3)
    r_mm = np.empty(3)
    I_T = np.empty((3, 3))
    I_m = np.empty((3, 3))
    I_mm = np.empty((3, 3))
    r_Fc = np.zeros((m.n_tank, 3))  # fuel centre of mass in B, kept for the flow terms
    rp_Fc = np.zeros((m.n_tank, 3))
    rpp_Fc = np.empty(3)
    I_Fc = np.empty((3, 3))
    Ip_Fc = np.empty((3, 3))
    tank_m = np.zeros(m.n_tank)
    tank_mdot = np.zeros(m.n_tank)
    tank_mddot = np.zeros(m.n_tank)
    rigid_shares = np.ones(m.n_tank)
    for i in range(m.n_tank):
        mi = x[m.i_tank + i]
        if mi < 0.0:
            mi = 0.0
        mdot = 0.0
        mddot = 0.0
        for j in range(m.n_thr):  # eqs. 58, 60 with constant [A] over the segment
            mdot -= seg.A[i, j] * nu[j]
            mddot -= seg.A[i, j] * nudot[j]
        tank_m[i] = mi
        tank_mdot[i] = mdot
        tank_mddot[i] = mddot
        # the pendulums of this tank carry their share of its propellant
        rigid_share = 1.0
        for k in range(m.n_pend):
            if m.pend_tank[k] == i:
                rigid_share -= m.pend_share[k]
        rigid_shares[i] = rigid_share
        mr = rigid_share * mi
        mrdot = rigid_share * mdot
        mrddot = rigid_share * mddot
        fuel_properties(m.tank_model[i], m.tank_params[i], mr, r_T, r_m, r_mm, I_T, I_m, I_mm)
        TB = m.tank_dcm_TB[i]
        r, rp, rpp = r_Fc[i], rp_Fc[i], rpp_Fc  # fuel centre of mass and its body rates
        for a in range(3):  # T -> B, chain rule in the fuel mass
            r[a] = m.tank_r_TB_B[i, a]
            rp[a] = 0.0
            rpp[a] = 0.0
            for c in range(3):
                r[a] += TB[c, a] * r_T[c]
                rp[a] += TB[c, a] * r_m[c] * mrdot
                rpp[a] += TB[c, a] * (r_mm[c] * mrdot * mrdot + r_m[c] * mrddot)
        congruence_into(TB, I_T, 1.0, I_Fc)
        congruence_into(TB, I_m, mrdot, Ip_Fc)
        _add_tank_terms(mr, mrdot, mrddot, r, rp, rpp, I_Fc, Ip_Fc, omega, full, M, f, q, qp,
                        I_B)
        m_sc += mr
        mdot_sc += mrdot
        mdot_r += mrdot * r
        if want_out:
            v = cross(omega, r) + rp
            P_mom += mr * v
            H_B += mv(I_Fc, omega) + mr * cross(r, v)
            T_B += 0.5 * (omega @ mv(I_Fc, omega)) + 0.5 * mr * (v @ v)

    # --- pendulums (seed 002): slosh masses coupled to the hub, their terms into M and f
    coef = np.empty((m.n_pend, COEF_SIZE))
    r_P = np.zeros((m.n_pend, 3))
    rp_P = np.zeros((m.n_pend, 3))
    for k in range(m.n_pend):
        y4 = x[m.i_pend + 4 * k:m.i_pend + 4 * k + 4]
        frame = seg.pend_P_B[k]
        L = m.pend_length[k]
        d = m.pend_d_B[k]
        tank = m.pend_tank[k]
        mk, mkdot, mkddot = m.pend_mass[k], 0.0, 0.0
        if tank >= 0:  # drains with its tank: a fixed share of that tank's propellant
            mk = m.pend_share[k] * tank_m[tank]
            mkdot = m.pend_share[k] * tank_mdot[tank]
            mkddot = m.pend_share[k] * tank_mddot[tank]
        if mk <= 0.0:  # drained with its tank: no mass, no dynamics; the angles freeze
            coef[k, :] = 0.0
            pendulum_kinematics(y4, L, d, frame, r_P[k], rp_P[k])
            continue
        add_pendulum_terms(y4, mk, L, d, frame, m.pend_damping_B[k], omega, M, f, coef[k])
        if full and tank >= 0:  # its propellant flows on to the nozzles (pendulums.py)
            add_pendulum_mass_flow_terms(y4, mkdot, mkddot, L, d, frame, omega, f)
        pendulum_kinematics(y4, L, d, frame, r_P[k], rp_P[k])
        add_pendulum_mass_properties(y4, mk, L, d, frame, q, I_B)
        m_sc += mk
        mdot_sc += mkdot
        mdot_r += mkdot * r_P[k]
        qp += mkdot * r_P[k] + mk * rp_P[k]
        if want_out:
            T_acc = np.zeros(1)
            add_pendulum_momentum(y4, mk, L, d, frame, omega, P_mom, H_B, T_acc)
            T_B += T_acc[0]

    # --- internal flow from tanks to nozzles (ERRATA 10), then the nozzles (eqs. 22-27, 52-54)
    # Each source of a tank's outflow (its rigid fuel, its pendulums) starts its own line.
    h_flow = np.zeros(3)
    hp_flow = np.zeros(3)
    F_thr = np.zeros((m.n_thr, 3))
    for j in range(m.n_thr):
        rN = m.thr_r_NB_B[j]
        n0, n1, n2 = rN[0], rN[1], rN[2]
        for i in range(m.n_tank):
            mu_ij = seg.A[i, j] * nu[j]
            mudot_ij = seg.A[i, j] * nudot[j]
            if mu_ij == 0.0 and mudot_ij == 0.0:
                continue
            _add_flow_line(rigid_shares[i], mu_ij, mudot_ij, r_Fc[i], rp_Fc[i], rN, h_flow,
                           hp_flow, P_mom, H_B, want_out)
            for k in range(m.n_pend):
                if m.pend_tank[k] == i:
                    _add_flow_line(m.pend_share[k], mu_ij, mudot_ij, r_P[k], rp_P[k], rN,
                                   h_flow, hp_flow, P_mom, H_B, want_out)
        if mu[j] == 0.0 and mudot[j] == 0.0:
            continue
        s_F = -m.thr_exhaust_speed[j] * mu[j]  # eq. 27, ERRATA 1: opposite the exhaust
        e = m.thr_exhaust_B[j]
        F0, F1, F2 = s_F * e[0], s_F * e[1], s_F * e[2]
        F_thr[j, 0], F_thr[j, 1], F_thr[j, 2] = F0, F1, F2
        add3(f, 0, 1.0, F0, F1, F2)
        t0_, t1_, t2_ = tcross(n0, n1, n2, F0, F1, F2)  # eq. 52: thrust torque about B
        add3(f, 3, 1.0, t0_, t1_, t2_)
        if full:
            # eq. 26 nozzle terms (ERRATA 3), and the nozzle part of [K] (eqs. 53-54):
            # K_noz w = mu ([rN~][rN~]^T + J) w = mu (|rN|^2 w - rN (rN.w) + J w)
            add3(f, 0, -mudot[j], n0, n1, n2)
            t0_, t1_, t2_ = tcross(w0, w1, w2, n0, n1, n2)
            add3(f, 0, -2.0 * mu[j], t0_, t1_, t2_)
            rn2 = n0 * n0 + n1 * n1 + n2 * n2
            rnw = n0 * w0 + n1 * w1 + n2 * w2
            J0, J1, J2 = tmv(m.thr_disc_J_B[j], w0, w1, w2)
            add3(f, 3, -mu[j], rn2 * w0 - n0 * rnw + J0, rn2 * w1 - n1 * rnw + J1,
                 rn2 * w2 - n2 * rnw + J2)
    if full:
        add3(f, 3, -1.0, hp_flow[0], hp_flow[1], hp_flow[2])
        t0_, t1_, t2_ = tcross(w0, w1, w2, h_flow[0], h_flow[1], h_flow[2])
        add3(f, 3, -1.0, t0_, t1_, t2_)

    # --- held control commands (ideal actuators), applied to the hub
    add3(f, 0, 1.0, seg.force_B[0], seg.force_B[1], seg.force_B[2])
    add3(f, 3, 1.0, seg.torque_B[0], seg.torque_B[1], seg.torque_B[2])

    # --- solve the coupled system for the non-gravitational acceleration of B and omegadot
    if prescribed:
        rhs_t = np.empty(3)
        for a in range(3):
            rhs_t[a] = f[a] - (M[a, 3] * omegadot_in[0] + M[a, 4] * omegadot_in[1]
                               + M[a, 5] * omegadot_in[2])
        sol = np.empty(6)
        sol[0:3] = solve_dense(M[0:3, 0:3].copy(), rhs_t)
        sol[3:6] = omegadot_in
        for a in range(3):
            aux[8 + a] = -f[3 + a]
            for b in range(3):
                aux[8 + a] += M[3 + a, b] * sol[b] + M[3 + a, 3 + b] * sol[3 + b]
    else:
        sol = solve_dense(M, f)
    a_B = sol[0:3]
    omegadot = sol[3:6]
    if prescribed:  # what slaved_dynamics needs for the jerk
        aux[0], aux[1] = m_sc, mdot_sc
        for j in range(m.n_thr):
            if mu[j] != 0.0 or mudot[j] != 0.0:
                s_Fdot = -m.thr_exhaust_speed[j] * mudot[j]
                for a in range(3):
                    aux[2 + a] += F_thr[j, a]
                    aux[5 + a] += s_Fdot * m.thr_exhaust_B[j, a]

    c0, c1, c2 = tmtv(BN, q[0] / m_sc, q[1] / m_sc, q[2] / m_sc)
    r_CN_N = np.empty(3)
    r_CN_N[0], r_CN_N[1], r_CN_N[2] = x[0] + c0, x[1] + c1, x[2] + c2
    if prescribed:
        aux[11:14] = r_CN_N
    g_N = gravity_acceleration(m.gravity_model, m.mu, m.j2, m.r_eq, r_CN_N)

    a0, a1, a2 = tmtv(BN, sol[0], sol[1], sol[2])
    for a in range(3):
        xdot[a] = x[3 + a]
        xdot[9 + a] = sol[3 + a]
    xdot[3], xdot[4], xdot[5] = a0 + g_N[0], a1 + g_N[1], a2 + g_N[2]
    xdot[6:9] = mrp_kinematics(x[6:9], omega)
    for i in range(m.n_tank):
        xdot[m.i_tank + i] = tank_mdot[i]
    for k in range(m.n_pend):
        o = m.i_pend + 4 * k
        phi_ddot, theta_ddot = pendulum_accelerations(coef[k], a_B, omegadot)
        drained = m.pend_tank[k] >= 0 and tank_m[m.pend_tank[k]] <= 0.0
        xdot[o] = 0.0 if drained else x[o + 2]
        xdot[o + 1] = 0.0 if drained else x[o + 3]
        xdot[o + 2] = phi_ddot
        xdot[o + 3] = theta_ddot

    # --- exhaust bookkeeping: what leaves through each nozzle exit (closed-system check)
    e = m.i_exh
    for k in range(6 + 2 * m.n_thr):
        xdot[e + k] = 0.0
    for j in range(m.n_thr):
        if mu[j] == 0.0:
            continue
        rN = m.thr_r_NB_B[j]
        ce = m.thr_exhaust_speed[j]
        e_ = m.thr_exhaust_B[j]
        x0_, x1_, x2_ = tcross(w0, w1, w2, rN[0], rN[1], rN[2])
        v0, v1, v2 = tmtv(BN, x0_ + ce * e_[0], x1_ + ce * e_[1], x2_ + ce * e_[2])
        v0, v1, v2 = v0 + x[3], v1 + x[4], v2 + x[5]  # exit velocity, inertial
        p0, p1, p2 = tmtv(BN, rN[0], rN[1], rN[2])
        p0, p1, p2 = p0 + x[0], p1 + x[1], p2 + x[2]  # exit centre from N
        J0, J1, J2 = tmv(m.thr_disc_J_B[j], w0, w1, w2)
        J0, J1, J2 = tmtv(BN, J0, J1, J2)
        add3(xdot, e, mu[j], v0, v1, v2)
        l0, l1, l2 = tcross(p0, p1, p2, v0, v1, v2)
        add3(xdot, e + 3, mu[j], l0 + J0, l1 + J1, l2 + J2)
        xdot[e + 6 + j] = mu[j]
        xdot[e + 6 + m.n_thr + j] = ce * mu[j] / m_sc

    if want_out:
        _fill_outputs(x, m, mu, F_thr, tank_mdot, r_Fc, r_P, m_sc, mdot_sc, mdot_r, q, qp, I_B,
                      P_mom, H_B, T_B, BN, omega, r_CN_N, out)
        n_o = out.shape[0]
        for a in range(3):  # the slaving torque (zero unless prescribed)
            out[n_o - 3 + a] = aux[8 + a] if prescribed else 0.0


AUX_SIZE = 20  # m, mdot, F_B, Fdot_B, torque, r_CN_N, then the slaved sigma_BN, omega_BN_B
SLAVE_DT = 1e-2  # [s] central difference of the reference rate along the path (O(dt^2))


@njit(cache=True)
def slaved_attitude(t, x, m, seg, a_N):
    """[BN] and omega_BN_N of the burn's reference frame at state x (B's r, v; a_N: B's
    inertial acceleration). Fixed direction: [BN] = seg.point_R, omega = 0. Along the
    velocity: [BN] = [RP][PN], P = (v, h x v, h)/norms of B, omega = omega_PN
    (references.velocity_aligned, exact for any trajectory given the true a_N)."""
    if seg.point_mode == POINT_FIXED:
        return seg.point_R.copy(), np.zeros(3)
    PN, w_N = velocity_frame(x[0:3], x[3:6], a_N)
    return seg.point_R @ PN, w_N


@njit(cache=True)
def slaved_dynamics(t, x, m, seg, xdot, out, want_out, aux):
    """Prescribed pointing (issue 13): while the burn is on, sigma_BN, omega_BN and
    omegadot are those of the reference frame at every instant; the rotational state is
    not integrated (xdot[6:12] = 0; the caller sets it to the reference at the segment's
    end). Along the velocity, omega needs B's acceleration a_N, which depends (weakly:
    jet Coriolis, omega x (omega x c)) on omega: one pass with a_N = gravity at B, whose
    error in omega is of the non-thrust part of a_N only (thrust along e1 turns no axis),
    then the final pass with the a_N it gives (the fixed point's contraction is ~1e-6).
    omegadot_N: central difference of omega_PN(r, v, a) along r' = v, v' = a, a' = j over
    +-SLAVE_DT, with the jerk j = G(r_C) v + d/dt(F_N / m) (gravity gradient along v, the
    thrust's rate and turning; the rates of the small non-thrust accelerations left out)."""
    y = x.copy()
    if seg.point_mode == POINT_FIXED:
        y[6:9] = dcm_to_mrp(seg.point_R)
        y[9:12] = 0.0
        _dynamics(t, y, m, seg, xdot, out, want_out, True, np.zeros(3), aux)
    else:
        r, v = x[0:3], x[3:6]
        g_B = gravity_acceleration(m.gravity_model, m.mu, m.j2, m.r_eq, r)
        BN, w_N = slaved_attitude(t, x, m, seg, g_B)
        y[6:9] = dcm_to_mrp(BN)
        y[9:12] = mv(BN, w_N)
        _dynamics(t, y, m, seg, xdot, out, False, True, np.zeros(3), aux)
        a_N = xdot[3:6].copy()
        BN, w_N = slaved_attitude(t, x, m, seg, a_N)
        w_B = mv(BN, w_N)
        # jerk: gravity gradient at C along v, and d/dt of the thrust acceleration F_N / m
        r_C = aux[11:14].copy()
        h = SLAVE_DT
        g_p = gravity_acceleration(m.gravity_model, m.mu, m.j2, m.r_eq, r_C + h * v)
        g_m = gravity_acceleration(m.gravity_model, m.mu, m.j2, m.r_eq, r_C - h * v)
        m_sc, mdot_sc = aux[0], aux[1]
        F_B, Fdot_B = aux[2:5].copy(), aux[5:8].copy()
        a_ng_B = mv(BN, a_N - gravity_acceleration(m.gravity_model, m.mu, m.j2, m.r_eq, r_C))
        jd_B = Fdot_B / m_sc - F_B * (mdot_sc / (m_sc * m_sc)) + cross(w_B, a_ng_B)
        j_N = (g_p - g_m) / (2.0 * h) + mtv(BN, jd_B)
        _, w_p = slaved_attitude(t, np.concatenate((r + h * v, v + h * a_N)), m, seg,
                                 a_N + h * j_N)
        _, w_m = slaved_attitude(t, np.concatenate((r - h * v, v - h * a_N)), m, seg,
                                 a_N - h * j_N)
        y[6:9] = dcm_to_mrp(BN)
        y[9:12] = w_B
        aux[:] = 0.0
        _dynamics(t, y, m, seg, xdot, out, want_out, True, mv(BN, (w_p - w_m) / (2.0 * h)),
                  aux)
    for a in range(6, 12):
        xdot[a] = 0.0
        aux[14 + a - 6] = y[a]


@njit(cache=True)
def slaved_state(t, x, m, seg):
    """x with its rotational state set to the slaved one (at a segment's end)."""
    aux = np.zeros(AUX_SIZE)
    slaved_dynamics(t, x, m, seg, np.empty_like(x), np.empty(0), False, aux)
    y = x.copy()
    y[6:12] = aux[14:20]
    return y


@njit(cache=True)
def _fill_outputs(x, m, mu, F_thr, tank_mdot, r_Fc, r_P, m_sc, mdot_sc, mdot_r, q, qp, I_B, P_B,
                  H_B, T_B, BN, omega, r_CN_N, out):
    """The diagnostics (docs/results.md, `conserved/*` while mass flows). Body components;
    c = r_CB, cdot = omega x c + c' (inertial rate of c); bodies b (hub, rigid fuel of each
    tank, pendulums) with mass rates mdot_b at r_b.
      X = p - m v_C = sum_j mu_j (r_Nj - c)            (outflow: bodies + internal flow lines)
      Y = P_bodies - m v_C = -sum_b mdot_b (r_b - c)    (bodies only; X = Y = 0 without flow)
      H_C = H_B - m c x cdot - c x X = H_N - r_C x p    (about C: no r_B, no v_B)
      T_C = T_B - m |cdot|^2 / 2 - cdot . Y = sum_b 1/2 m_b |v_b - v_C|^2 + 1/2 w.I_b w >= 0
    H_N itself (closed-system check) is formed exactly as before the fix."""
    c = q / m_sc
    X_B = np.zeros(3)
    for j in range(m.n_thr):
        if mu[j] != 0.0:
            X_B += mu[j] * (m.thr_r_NB_B[j] - c)
    Y_B = mdot_sc * c - mdot_r  # -sum_b mdot_b (r_b - c): exactly zero without flow
    cp = (qp - mdot_sc * c) / m_sc  # c' from (m c)' = m c' + mdot c (eq. 20)
    r_B_N = x[0:3]
    v_B_N = x[3:6]
    cdot = cross(omega, c) + cp  # inertial rate of c, body components
    v_CN_N = v_B_N + mtv(BN, cdot)
    I_C = I_B - m_sc * skew_sq_T(c, c)
    # The quantities about C are formed from small body-frame terms directly: taking
    # H_N - m r_C x v_C or T - m v_C^2 / 2 in orbit would lose them to cancellation.
    X_N = mtv(BN, X_B)
    H_Bc = H_B - m_sc * cross(c, cdot)
    H_rot_N = mtv(BN, H_Bc - cross(c, X_B))  # about C (seed 002 eqs. 71-72, flow included)
    T_rot = T_B - 0.5 * m_sc * (cdot @ cdot) - cdot @ Y_B  # about C (eqs. 69-70)
    T_orb = 0.5 * m_sc * (v_CN_N @ v_CN_N)
    U = m_sc * gravity_potential(m.gravity_model, m.mu, m.j2, m.r_eq, r_CN_N)
    H_orb = m_sc * cross(r_CN_N, v_CN_N)
    H_N = H_orb + mtv(BN, H_Bc) + cross(r_B_N, X_N)  # = H_orb + H_rot_N + r_C x X_N

    out[0:12] = x[0:12]
    out[12:15] = r_CN_N
    out[15:18] = v_CN_N
    out[18] = m_sc
    out[19:22] = c
    out[22:31] = I_C.ravel()
    out[31] = T_orb + U  # orbital energy (seed 002, Basilisk totOrbEnergy)
    out[32] = T_rot  # rotational energy about C
    out[33:36] = H_orb  # orbital angular momentum about N
    out[36:39] = H_rot_N  # rotational angular momentum about C
    out[39:42] = m_sc * v_CN_N + X_N  # everything inside the spacecraft, flow included
    out[42:45] = H_N  # about N
    out[45:48] = x[m.i_exh:m.i_exh + 3]
    out[48:51] = x[m.i_exh + 3:m.i_exh + 6]
    out[51] = mdot_sc
    o = OUT_HUB
    for i in range(m.n_tank):
        out[o] = max(x[m.i_tank + i], 0.0)
        out[o + 1] = tank_mdot[i]
        out[o + 2:o + 5] = r_Fc[i]
        o += OUT_PER_TANK
    for j in range(m.n_thr):
        out[o] = np.sqrt(F_thr[j] @ F_thr[j])
        out[o + 1] = -mu[j]
        out[o + 2] = x[m.i_exh + 6 + j]
        out[o + 3] = x[m.i_exh + 6 + m.n_thr + j]
        o += OUT_PER_THR
    for k in range(m.n_pend):
        out[o:o + 4] = x[m.i_pend + 4 * k:m.i_pend + 4 * k + 4]
        out[o + 4:o + 7] = r_P[k] - m.pend_d_B[k]  # l: from the pivot to the slosh mass
        o += OUT_PER_PEND
