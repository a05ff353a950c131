"""Proofs of the spherical-pendulum slosh kernels (seed 002, ERRATA 12-15).

A minimal rigid hub is built HERE (docs/engine.md hub terms), the pendulum kernels are added to
its 6x6 system, and the whole is integrated with DOP853 at rtol = atol = 1e-12 in free space.
Momentum and energy are computed independently of the kernels: from the positions and
velocities of the hub centre of mass and of each point mass, with this file's own pendulum
kinematics (a product of elementary rotations, not eqs. 6-7 of the kernel).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import propdyn  # noqa: F401  (configures numba's cache directory before numba is imported)
from numba import njit
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from propdyn.engine.effectors.pendulums import (
    SWITCH_THETA,
    _velocity_squared_acceleration,
    add_pendulum_mass_properties,
    add_pendulum_momentum,
    add_pendulum_terms,
    frame_switch,
    pendulum_accelerations,
    pendulum_basis,
    pendulum_kinematics,
)
from propdyn.scenarios.schema import _damping as schema_damping
from propdyn.scenarios.schema import _rotation as schema_rotation

TOL = 1e-12  # DOP853 rtol = atol
N_EXTRA = 8  # E_dissipated, P_out (3), H_out (3), E_out


# ---------------------------------------------------------------- test-only helpers (numba)
@njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def _tilde(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@njit(cache=True)
def _mrp_to_dcm(s):
    """[BN] from sigma_BN (Schaub & Junkins eq. 3.153)."""
    s2 = s @ s
    st = _tilde(s)
    return np.eye(3) + (8.0 * st @ st - 4.0 * (1.0 - s2) * st) / (1.0 + s2) ** 2


@njit(cache=True)
def _mrp_rate(s, w):
    s2 = s @ s
    return 0.25 * (((1.0 - s2) * np.eye(3) + 2.0 * _tilde(s) + 2.0 * np.outer(s, s)) @ w)


@njit(cache=True)
def _rot3(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@njit(cache=True)
def _rot2(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@njit(cache=True)
def _drot3(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])


@njit(cache=True)
def _drot2(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[-s, 0.0, c], [0.0, 0.0, 0.0], [-c, 0.0, -s]])


@njit(cache=True)
def point_state(y4, length, d, P):
    """Independent kinematics: rod = P^T R3(phi) R2(theta) (l, 0, 0); r' by the product rule."""
    x1 = np.array([length, 0.0, 0.0])
    r = d + P.T @ (_rot3(y4[0]) @ (_rot2(y4[1]) @ x1))
    rp = P.T @ (y4[2] * (_drot3(y4[0]) @ (_rot2(y4[1]) @ x1))
                + y4[3] * (_rot3(y4[0]) @ (_drot2(y4[1]) @ x1)))
    return r, rp


@njit(cache=True)
def hub_rhs(x, hub_mass, r_c, I_c, F_N, p_len, p_d, p_P, p_D, p_drain, flow, r_noz, v_ex,
            e_ex, xdot):
    """Rigid hub + pendulums in free space; state: hub (12), y4 per pendulum, masses, extras.

    flow = 0: a draining pendulum sheds its mass at its own point with the point's velocity;
    flow = 1: the mass flows along a massless line from the pendulum point to the nozzle r_noz
    and leaves there with exhaust speed v_ex along e_ex (thrust opposite), as in the engine's
    full mass model (ERRATA 10).
    """
    n = p_len.shape[0]
    i_y, i_m, i_x = 12, 12 + 4 * n, 12 + 5 * n
    omega = x[9:12]
    BN = _mrp_to_dcm(x[6:9])
    NB = BN.T
    M = np.zeros((6, 6))
    f = np.zeros(6)
    # hub (docs/engine.md): A += m 1, B += -m [r~], C += m [r~], D += I_B
    I_B = I_c + hub_mass * (_tilde(r_c) @ _tilde(r_c).T)
    M[0:3, 0:3] += hub_mass * np.eye(3)
    M[0:3, 3:6] += -hub_mass * _tilde(r_c)
    M[3:6, 0:3] += hub_mass * _tilde(r_c)
    M[3:6, 3:6] += I_B
    f[0:3] += -_cross(omega, _cross(omega, hub_mass * r_c))
    f[3:6] += -_cross(omega, I_B @ omega)
    F_B = BN @ F_N  # external force through the hub centre of mass
    f[0:3] += F_B
    f[3:6] += _cross(r_c, F_B)
    coef = np.zeros((n, 14))
    mu_tot = 0.0
    mudot_tot = 0.0
    for j in range(n):
        y4 = x[i_y + 4 * j:i_y + 4 * j + 4]
        m = x[i_m + j]
        mdot = -m * p_drain[j]
        mddot = m * p_drain[j] ** 2
        if flow == 1:
            add_pendulum_terms(y4, m, p_len[j], p_d[j], p_P[j], p_D[j], omega, M, f, coef[j],
                               mdot, mddot)
            # flow line from the pendulum point to the nozzle: h = mu r_P x r_N (ERRATA 10)
            r, rp = point_state(y4, p_len[j], p_d[j], p_P[j])
            h = -mdot * _cross(r, r_noz)
            hp = -mddot * _cross(r, r_noz) - mdot * _cross(rp, r_noz)
            f[3:6] -= hp + _cross(omega, h)
            mu_tot -= mdot
            mudot_tot -= mddot
        else:
            add_pendulum_terms(y4, m, p_len[j], p_d[j], p_P[j], p_D[j], omega, M, f, coef[j])
    if flow == 1:  # nozzle: thrust and the nozzle terms of the contract (eqs. 26-27, 52-54)
        F_thr = -v_ex * mu_tot * e_ex
        f[0:3] += F_thr - mudot_tot * r_noz - 2.0 * mu_tot * _cross(omega, r_noz)
        f[3:6] += _cross(r_noz, F_thr) - mu_tot * _cross(r_noz, _cross(omega, r_noz))
    sol = np.linalg.solve(M, f)
    a_B = sol[0:3]
    omegadot = sol[3:6]
    xdot[0:3] = x[3:6]
    xdot[3:6] = NB @ a_B
    xdot[6:9] = _mrp_rate(x[6:9], omega)
    xdot[9:12] = omegadot
    xdot[i_x:i_x + N_EXTRA] = 0.0
    r_B = x[0:3]
    v_B = x[3:6]
    for j in range(n):
        k = i_y + 4 * j
        phi_dd, theta_dd = pendulum_accelerations(coef[j], a_B, omegadot)
        xdot[k] = x[k + 2]
        xdot[k + 1] = x[k + 3]
        xdot[k + 2] = phi_dd
        xdot[k + 3] = theta_dd
        m = x[i_m + j]
        mdot = -m * p_drain[j]
        xdot[i_m + j] = mdot
        # what leaves, and what the damper dissipates, from this file's own kinematics
        r, rp = point_state(x[k:k + 4], p_len[j], p_d[j], p_P[j])
        xdot[i_x] += rp @ (p_D[j] @ rp)
        if flow == 0 and mdot != 0.0:
            v_P = v_B + NB @ (_cross(omega, r) + rp)
            xdot[i_x + 1:i_x + 4] += -mdot * v_P
            xdot[i_x + 4:i_x + 7] += -mdot * _cross(r_B + NB @ r, v_P)
            xdot[i_x + 7] += -0.5 * mdot * (v_P @ v_P)
    if flow == 1 and mu_tot != 0.0:
        v_exit = v_B + NB @ (_cross(omega, r_noz) + v_ex * e_ex)
        xdot[i_x + 1:i_x + 4] += mu_tot * v_exit
        xdot[i_x + 4:i_x + 7] += mu_tot * _cross(r_B + NB @ r_noz, v_exit)
        xdot[i_x + 7] += 0.5 * mu_tot * (v_exit @ v_exit)


# ---------------------------------------------------------------- scenario and driver
class Craft:
    """Hub and pendulum parameters; `P` (frames) changes at frame switches."""

    def __init__(self, n_pend, damping=None, drain=None, force_N=(0.0, 0.0, 0.0), flow=0,
                 v_ex=0.0):
        self.hub_mass = 150.0
        self.r_c = np.array([0.12, -0.07, 0.2])
        self.I_c = np.array([[30.0, 1.5, -0.8], [1.5, 25.0, 0.6], [-0.8, 0.6, 20.0]])
        self.F_N = np.array(force_N, dtype=float)
        masses = np.array([12.0, 7.0, 9.0])[:n_pend]
        self.length = np.array([0.35, 0.5, 0.25])[:n_pend]
        self.d = np.array([[0.5, 0.2, -0.1], [-0.4, 0.3, 0.25], [0.1, -0.6, 0.4]])[:n_pend]
        self.P = np.array([Rotation.random(random_state=s).as_matrix() for s in (3, 5, 7)])[
            :n_pend].copy()
        for P in self.P:
            schema_rotation(P)  # rows p1, p2, p3: a proper rotation
        self.D = np.zeros((n_pend, 3, 3)) if damping is None else np.array(damping, float)
        for D in self.D:
            schema_damping(D)
        self.drain = np.zeros(n_pend) if drain is None else np.array(drain, float)
        self.flow = flow
        self.r_noz = np.array([0.05, -0.1, -0.9])
        self.v_ex = v_ex
        self.e_ex = np.array([0.0, 0.0, -1.0])
        self.n = n_pend
        y4s = np.array([[0.3, -0.2, 0.4, -0.3], [-1.0, 0.5, -0.2, 0.6], [2.0, 0.1, 0.5, 0.1]])
        self.x0 = np.concatenate([[1.0, -2.0, 0.5], [0.2, -0.1, 0.05], [0.1, -0.2, 0.3],
                                  [0.2, -0.15, 0.3], y4s[:n_pend].ravel(), masses,
                                  np.zeros(N_EXTRA)])

    def y4(self, x, j):
        return x[12 + 4 * j:16 + 4 * j]

    def rhs(self, t, x):
        xdot = np.empty_like(x)
        hub_rhs(x, self.hub_mass, self.r_c, self.I_c, self.F_N, self.length, self.d, self.P,
                self.D, self.drain, self.flow, self.r_noz, self.v_ex, self.e_ex, xdot)
        return xdot

    def totals(self, x, P):
        """Independent p_N, H_N (about N), T of everything (hub, points, line, what left)."""
        n = self.n
        r_B, v_B, omega = x[0:3], x[3:6], x[9:12]
        NB = _mrp_to_dcm(x[6:9]).T
        r_h = r_B + NB @ self.r_c
        v_h = v_B + NB @ np.cross(omega, self.r_c)
        p = self.hub_mass * v_h
        H = self.hub_mass * np.cross(r_h, v_h) + NB @ (self.I_c @ omega)
        T = 0.5 * self.hub_mass * v_h @ v_h + 0.5 * omega @ self.I_c @ omega
        for j in range(n):
            m = x[12 + 4 * n + j]
            r, rp = point_state(self.y4(x, j), self.length[j], self.d[j], P[j])
            r_N = r_B + NB @ r
            v_N = v_B + NB @ (np.cross(omega, r) + rp)
            p = p + m * v_N
            H = H + m * np.cross(r_N, v_N)
            T += 0.5 * m * v_N @ v_N
            if self.flow == 1:  # massless line r_P -> r_noz carrying mu = -mdot
                mu = m * self.drain[j]
                p_line = mu * (NB @ (self.r_noz - r))
                p = p + p_line
                H = H + np.cross(r_B, p_line) + NB @ (mu * np.cross(r, self.r_noz))
        i_x = 12 + 5 * n
        return (p + x[i_x + 1:i_x + 4], H + x[i_x + 4:i_x + 7], T, x[i_x], x[i_x + 7])

    def center_of_mass(self, x, P):
        """(r_C/N, total mass) of hub and pendulums."""
        n = self.n
        NB = _mrp_to_dcm(x[6:9]).T
        m_tot = self.hub_mass
        q = self.hub_mass * (x[0:3] + NB @ self.r_c)
        for j in range(n):
            m = x[12 + 4 * n + j]
            r = point_state(self.y4(x, j), self.length[j], self.d[j], P[j])[0]
            q = q + m * (x[0:3] + NB @ r)
            m_tot += m
        return q / m_tot, m_tot


def simulate(craft, t_end, n_out=400, switching=True, extra_events=(), max_step=np.inf):
    """DOP853 from 0 to t_end; restarts at pendulum-frame switches and MRP shadow switches.

    Returns samples [(t, x, P)], switch records [(t, j, x_before, P_before, x_after, P_after)],
    the times of the extra (non-terminal) events, and the number of restarts.
    """
    n = craft.n
    grid = np.linspace(0.0, t_end, n_out + 1)

    def theta_event(j):
        ev = lambda t, x: abs(x[13 + 4 * j]) - SWITCH_THETA  # noqa: E731
        ev.terminal, ev.direction = True, 1.0
        return ev

    def shadow_event(t, x):
        return x[6:9] @ x[6:9] - 1.0

    shadow_event.terminal, shadow_event.direction = True, 1.0
    events = ([theta_event(j) for j in range(n)] if switching else []) + [shadow_event]
    events += list(extra_events)
    t, x = 0.0, craft.x0.copy()
    samples = [(0.0, x.copy(), craft.P.copy())]
    switches, extra_times, restarts = [], [[] for _ in extra_events], 0
    while t < t_end:
        sol = solve_ivp(craft.rhs, (t, t_end), x, method="DOP853", rtol=TOL, atol=TOL,
                        t_eval=grid[grid > t], events=events, max_step=max_step)
        assert sol.status >= 0, sol.message
        if len(sol.t):
            samples += [(ti, xi.copy(), craft.P.copy()) for ti, xi in zip(sol.t, sol.y.T)]
        for k in range(len(extra_events)):
            extra_times[k] += list(sol.t_events[len(events) - len(extra_events) + k])
        if sol.status == 0:
            break
        restarts += 1
        fired = [k for k in range(len(events) - len(extra_events)) if sol.t_events[k].size]
        k = fired[0]
        t, x = sol.t_events[k][0], sol.y_events[k][0].copy()
        if events[k] is shadow_event:
            x[6:9] = -x[6:9] / (x[6:9] @ x[6:9])  # shadow set (seed 000 eq. 66)
            continue
        j = k
        x_before, P_before = x.copy(), craft.P.copy()
        new_P, new_y4 = frame_switch(craft.y4(x, j), craft.length[j], craft.P[j])
        craft.P[j] = new_P
        x[12 + 4 * j:16 + 4 * j] = new_y4
        switches.append((t, j, x_before, P_before, x.copy(), craft.P.copy()))
    return samples, switches, extra_times, restarts


def drift(craft, samples):
    """Largest relative change of p, H about N and T (T + dissipated + carried away)."""
    p0, H0, T0, Ed0, Eo0 = craft.totals(samples[0][1], samples[0][2])
    dp = dH = dT = 0.0
    for _, x, P in samples:
        p, H, T, Ed, Eo = craft.totals(x, P)
        dp = max(dp, np.linalg.norm(p - p0) / np.linalg.norm(p0))
        dH = max(dH, np.linalg.norm(H - H0) / np.linalg.norm(H0))
        dT = max(dT, abs(T + Ed + Eo - T0 - Ed0 - Eo0) / T0)
    return dp, dH, dT


# ---------------------------------------------------------------- unit proofs (fast)
def _random_case(seed):
    rng = np.random.default_rng(seed)
    y4 = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-0.7, 0.7), *rng.normal(size=2)])
    P = Rotation.random(random_state=seed).as_matrix()
    return y4, rng.uniform(0.1, 1.0), rng.normal(size=3), P, rng


@pytest.mark.parametrize("seed", range(5))
def test_kinematics_match_rotation_product_and_finite_differences(seed):
    y4, L, d, P, _ = _random_case(seed)
    r, rp = np.empty(3), np.empty(3)
    pendulum_kinematics(y4, L, d, P, r, rp)
    r_ref, rp_ref = point_state(y4, L, d, P)
    assert np.allclose(r, r_ref, rtol=0, atol=1e-14) and np.allclose(rp, rp_ref, 0, 1e-14)
    # eq. 7 = d/dt eq. 6 and eq. 8 = d2/dt2 eq. 6, by central differences along a parabola
    acc = np.array([0.7, -1.3])
    h = 1e-4

    def r_at(t):
        ang = y4[:2] + y4[2:] * t + 0.5 * acc * t * t
        return point_state(np.array([*ang, 0.0, 0.0]), L, d, P)[0]

    assert np.allclose((r_at(h / 10) - r_at(-h / 10)) / (h / 5), rp, rtol=0, atol=1e-8)
    rpp_fd = (r_at(h) - 2 * r_at(0.0) + r_at(-h)) / h**2
    e, u_phi, u_theta = pendulum_basis(y4, P)
    rpp = (L * np.cos(y4[1]) * u_phi * acc[0] + L * u_theta * acc[1]
           + _velocity_squared_acceleration(y4, L, P, e, u_phi))
    assert np.allclose(rpp_fd, rpp, rtol=0, atol=1e-6)
    # (e, u_theta, u_phi) orthonormal, right-handed
    assert np.allclose(np.array([e, u_theta, u_phi]) @ np.array([e, u_theta, u_phi]).T,
                       np.eye(3), atol=1e-14)
    assert np.allclose(np.cross(e, u_theta), u_phi, atol=1e-14)


@pytest.mark.parametrize("seed", range(5))
def test_system_terms_closed_forms_and_newton(seed):
    """A_j = m e e^T, B_j = -m e e^T [r~], M symmetric; the solved motion obeys m a_P = F_t."""
    y4, L, d, P, rng = _random_case(seed)
    m, omega = rng.uniform(1, 10), rng.normal(size=3)
    G = rng.normal(size=(3, 3))
    D = G @ G.T
    M, f, coef = np.zeros((6, 6)), np.zeros(6), np.zeros(14)
    add_pendulum_terms(y4, m, L, d, P, D, omega, M, f, coef)
    e = pendulum_basis(y4, P)[0]
    r, rp = point_state(y4, L, d, P)
    ee = np.outer(e, e)
    assert np.allclose(M[0:3, 0:3], m * ee, atol=1e-13)
    assert np.allclose(M[0:3, 3:6], -m * ee @ _tilde(r), atol=1e-13)
    assert np.allclose(M, M.T, atol=1e-13)
    # any a_B, omegadot: the angle accelerations make the mass obey Newton tangentially,
    # and the pendulum's rows are exactly m a_P and r x m a_P (computed here by finite
    # differences of the independent kinematics, not by the kernel)
    a_B, omegadot = rng.normal(size=3), rng.normal(size=3)
    phi_dd, theta_dd = pendulum_accelerations(coef, a_B, omegadot)
    h = 1e-4

    def r_at(t):
        ang = y4[:2] + y4[2:] * t + 0.5 * np.array([phi_dd, theta_dd]) * t * t
        return point_state(np.array([*ang, 0.0, 0.0]), L, d, P)[0]

    rpp = (r_at(h) - 2 * r_at(0.0) + r_at(-h)) / h**2
    a_P = (a_B + np.cross(omegadot, r) + np.cross(omega, np.cross(omega, r))
           + 2 * np.cross(omega, rp) + rpp)
    F_damper = -D @ rp
    tangential = (np.eye(3) - ee) @ (m * a_P - F_damper)
    assert np.abs(tangential).max() < 1e-6 * m * np.abs(a_P).max()
    lhs = M @ np.concatenate([a_B, omegadot]) - f
    assert np.allclose(lhs[0:3], m * a_P, atol=1e-6 * m * np.abs(a_P).max())
    assert np.allclose(lhs[3:6], np.cross(r, m * a_P), atol=1e-6 * m * np.abs(a_P).max())


@pytest.mark.parametrize("seed", range(3))
def test_rotational_velocity_terms_carry_minus_I_prime(seed):
    """ERRATA 13: r x m kappa = omega x (I_B omega) + I_B' omega + omega x h for a point mass."""
    rng = np.random.default_rng(seed)
    r, rp, omega, m = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), 2.5
    kappa = np.cross(omega, np.cross(omega, r)) + 2 * np.cross(omega, rp)
    I_B = m * _tilde(r) @ _tilde(r).T
    I_Bp = -m * (_tilde(rp) @ _tilde(r) + _tilde(r) @ _tilde(rp))  # eq. 23
    h = m * np.cross(r, rp)
    assert np.allclose(np.cross(r, m * kappa),
                       np.cross(omega, I_B @ omega) + I_Bp @ omega + np.cross(omega, h))


@pytest.mark.parametrize("seed", range(6))
def test_frame_switch_keeps_l_and_l_prime(seed):
    y4, L, d, P, _ = _random_case(seed)
    y4[1] = SWITCH_THETA * (1 if seed % 2 else -1)
    new_P, new_y4 = frame_switch(y4, L, P)
    assert np.allclose(new_P @ new_P.T, np.eye(3), atol=1e-14) and np.linalg.det(new_P) > 0
    assert new_y4[0] == 0.0 and new_y4[1] == 0.0
    r, rp = point_state(y4, L, d, P)
    r2, rp2 = point_state(new_y4, L, d, new_P)
    assert np.abs(r2 - r).max() < 1e-15 * 10 and np.abs(rp2 - rp).max() < 1e-14
    # new frame = P0 turned by phi about p3, then by theta about p2' (seed Fig. 4)
    R1 = Rotation.from_rotvec(y4[0] * P[2])
    p2p = R1.apply(P[1])
    R2 = Rotation.from_rotvec(y4[1] * p2p) * R1
    assert np.allclose(new_P, R2.apply(P), atol=1e-14)


def test_momentum_and_mass_property_kernels():
    y4, L, d, P, rng = _random_case(11)
    m, omega = 3.3, rng.normal(size=3)
    Pa, Ha, Ta = np.zeros(3), np.zeros(3), np.zeros(1)
    add_pendulum_momentum(y4, m, L, d, P, omega, Pa, Ha, Ta)
    r, rp = point_state(y4, L, d, P)
    v = np.cross(omega, r) + rp
    assert np.allclose(Pa, m * v) and np.allclose(Ha, m * np.cross(r, v))
    assert np.isclose(Ta[0], 0.5 * m * v @ v)
    q, I = np.zeros(3), np.zeros((3, 3))
    add_pendulum_mass_properties(y4, m, L, d, P, q, I)
    assert np.allclose(q, m * r) and np.allclose(I, m * (r @ r * np.eye(3) - np.outer(r, r)))


def test_validation_rejects_bad_damping_and_frames():
    """The scenario schema's checks (one place for them) on the engine's inputs."""
    schema_damping(np.diag([1.0, 0.0, 2.0]))
    with pytest.raises(ValueError, match="symmetric"):
        schema_damping([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="semi-definite"):
        schema_damping(np.diag([1.0, -0.1, 1.0]))
    with pytest.raises(ValueError, match="reflection"):  # not right-handed
        schema_rotation(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="orthonormal"):
        schema_rotation(np.diag([1.0, 2.0, 1.0]))


# ---------------------------------------------------------------- integration proofs
@pytest.mark.parametrize("n_pend", [1, 2, 3])
def test_conservation_free_tumbling(n_pend):
    """No damping: p, H about N and T conserved to 1e-10 (hub tumbling, frames switching)."""
    craft = Craft(n_pend)
    t0 = time.perf_counter()
    samples, switches, _, restarts = simulate(craft, 200.0)
    dp, dH, dT = drift(craft, samples)
    print(f"\n{n_pend} pendulum(s), 200 s: dp {dp:.1e} dH {dH:.1e} dT {dT:.1e}, "
          f"{len(switches)} frame switches, {restarts} restarts, "
          f"{time.perf_counter() - t0:.1f} s")
    assert max(dp, dH, dT) < 1e-10


@pytest.mark.slow
def test_conservation_very_long_run():
    """3 pendulums, 3000 s (about 190 hub tumbles, ~1900 frame switches): p, T and the
    angular momentum about the centre of mass C (eqs. 71-72) to 1e-10. H about N also holds
    to ~1e-9 there; its extra drift is r_C x p from the integration error of the position."""
    craft = Craft(3)
    t0 = time.perf_counter()
    samples, switches, _, _ = simulate(craft, 3000.0, n_out=600)
    dp, dH, dT = drift(craft, samples)
    p0, H0, *_ = craft.totals(samples[0][1], samples[0][2])
    rC0, m_tot = craft.center_of_mass(samples[0][1], samples[0][2])
    HC0 = H0 - np.cross(rC0, p0)
    dHC = dC = 0.0
    for t, x, P in samples:
        p, H, *_ = craft.totals(x, P)
        rC = craft.center_of_mass(x, P)[0]
        dHC = max(dHC, np.linalg.norm(H - np.cross(rC, p) - HC0) / np.linalg.norm(HC0))
        dC = max(dC, np.linalg.norm(rC - rC0 - p0 / m_tot * t))
    print(f"\n3 pendulums, 3000 s: dp {dp:.1e} dT {dT:.1e} dH_C {dHC:.1e} (dH_N {dH:.1e}, "
          f"centre-of-mass path error {dC:.1e} m), {len(switches)} switches, "
          f"{time.perf_counter() - t0:.1f} s")
    assert max(dp, dT, dHC) < 1e-10 and dH < 1e-8


def test_damping_dissipates_and_conserves_momentum():
    """PSD damping (one full-rank, one rank-1 matrix): T decreases monotonically, T + the
    dissipated energy (quadrature of l'.D l') is constant, p and H are conserved."""
    G = np.array([[0.8, 0.1, -0.2], [0.0, 0.5, 0.3], [0.2, -0.1, 0.4]])
    n = np.array([1.0, -2.0, 0.5]) / np.sqrt(5.25)
    craft = Craft(2, damping=[G @ G.T, 0.7 * np.outer(n, n)])
    samples, switches, _, _ = simulate(craft, 100.0, n_out=1000)
    T = np.array([craft.totals(x, P)[2] for _, x, P in samples])
    dp, dH, dT = drift(craft, samples)
    print(f"\ndamped, 100 s: T {T[0]:.4f} -> {T[-1]:.4f} J, max rise "
          f"{np.diff(T).max():.1e} J, dp {dp:.1e} dH {dH:.1e} d(T+E_diss) {dT:.1e}")
    assert T[-1] < T[0] - 1e-3 * T[0]
    assert np.diff(T).max() <= 1e-12 * T[0]
    assert max(dp, dH, dT) < 1e-10


def test_frame_switches_are_continuous_and_swinging_round_works():
    """A fast pendulum swings round and round: many switches at |theta| = pi/4, l, l', p, H, T
    continuous across each, conservation over the whole run."""
    craft = Craft(2)
    craft.x0[12:16] = [0.2, 0.1, 0.3, 2.5]  # mostly a theta swing: goes all the way round
    samples, switches, _, _ = simulate(craft, 60.0)
    swept = sum(1 for s in switches if s[1] == 0) * SWITCH_THETA
    jumps = []
    for t, j, xb, Pb, xa, Pa in switches:
        rb, rpb = point_state(craft.y4(xb, j), craft.length[j], craft.d[j], Pb[j])
        ra, rpa = point_state(craft.y4(xa, j), craft.length[j], craft.d[j], Pa[j])
        assert np.abs(ra - rb).max() < 1e-12 and np.abs(rpa - rpb).max() < 1e-12
        pb, Hb, Tb, _, _ = craft.totals(xb, Pb)
        pa, Ha, Ta, _, _ = craft.totals(xa, Pa)
        jumps.append(max(np.linalg.norm(pa - pb) / np.linalg.norm(pb),
                         np.linalg.norm(Ha - Hb) / np.linalg.norm(Hb), abs(Ta - Tb) / Tb))
    dp, dH, dT = drift(craft, samples)
    print(f"\n{len(switches)} switches, pendulum 0 swept >= {swept / (2 * np.pi):.1f} turns, "
          f"largest jump {max(jumps):.1e}, dp {dp:.1e} dH {dH:.1e} dT {dT:.1e}")
    assert swept > 4 * np.pi and max(jumps) < 1e-14 and max(dp, dH, dT) < 1e-10


def _small_oscillation_frequencies(M, J, m, L, D, F):
    """Planar small oscillations of a pendulum trailing a free hub pushed by F at its com.

    derived: in the frame accelerating with a0 = F/(M+m) the pseudo-potential is
    V = m a0 (D cos psi - L cos alpha) (pivot at D < 0 along the push axis from the hub com,
    psi hub angle, alpha absolute rod angle), the kinetic energy 1/2 mu (D psi' - L alpha')^2
    + 1/2 J psi'^2 with the effective mass mu = M m / (M+m). det(S - w^2 K) = 0 gives
    J mu L w^4 + k (mu D L - mu D^2 - J) w^2 - k^2 D = 0,  k = m a0.
    For J -> inf: w^2 = k / (mu L) = F / (M L) = (a0 / L) (M + m) / M.
    Returns [(w, (psi, alpha) mode shape)] for the roots.
    """
    k, mu = m * F / (M + m), M * m / (M + m)
    a, b, c = J * mu * L, k * (mu * D * L - mu * D * D - J), -k * k * D
    roots = [(-b + s * np.sqrt(b * b - 4 * a * c)) / (2 * a) for s in (-1.0, 1.0)]
    return [(np.sqrt(w2), np.array([w2 * mu * D * L, k * D + w2 * (mu * D * D + J)]))
            for w2 in roots]


@pytest.mark.parametrize("J", [4.0, 1e12])
def test_small_oscillation_frequency_under_thrust(J):
    """Measured frequency of each normal mode = closed form to 1e-6 (finite hub mass, m_eff)."""
    M, m, L, Dx, F = 20.0, 4.0, 0.5, -0.4, 12.0
    modes = _small_oscillation_frequencies(M, J, m, L, Dx, F)
    if J > 1e6:
        modes = modes[1:]  # the pendulum mode (the other is the hub's, w ~ 1/sqrt(J))
        assert np.isclose(modes[0][0] ** 2, F / (M * L), rtol=1e-9)  # the m_eff law
    for w, shape in modes:
        craft = Craft(1, force_N=(F, 0.0, 0.0))
        craft.hub_mass = M
        craft.I_c = np.diag([1.0, 2.0, J])
        craft.r_c = np.array([0.3, -0.2, 0.15])  # B away from the hub com
        craft.d = (craft.r_c + [Dx, 0.0, 0.0])[None, :]
        craft.length = np.array([L])
        craft.P = np.array([[[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]])
        psi, alpha = 1e-4 * shape / np.abs(shape).max()
        x0 = craft.x0
        x0[0:12] = [0, 0, 0, 0, 0, 0, 0, 0, np.tan(psi / 4), 0, 0, 0]
        x0[12:16] = [alpha - psi, 0.0, 0.0, 0.0]  # phi = alpha - psi: rod angle in the hub
        x0[16] = m
        period = 2 * np.pi / w
        up = lambda t, x: x[12]  # noqa: E731
        up.direction = 1.0
        _, _, (crossings,), _ = simulate(craft, 30.5 * period, n_out=10, switching=False,
                                         extra_events=[up])
        crossings = np.array(crossings)
        measured = 2 * np.pi * (len(crossings) - 1) / (crossings[-1] - crossings[0])
        print(f"\nJ={J:g}: w closed form {w:.12f}, measured {measured:.12f}, "
              f"rel {abs(measured / w - 1):.1e}, {len(crossings)} crossings")
        assert len(crossings) >= 30
        assert abs(measured / w - 1) < 1e-6


def test_draining_pendulum_sheds_mass_at_its_point():
    """Variable mass, shed at the pendulum point with its velocity (mass_dot = 0 passed):
    hub + pendulums + shed mass conserve p, H and T."""
    craft = Craft(2, drain=[1 / 40.0, 1 / 90.0])
    samples, switches, _, _ = simulate(craft, 80.0)
    m_end = samples[-1][1][20:22]
    dp, dH, dT = drift(craft, samples)
    print(f"\nshedding, 80 s: masses {craft.x0[20:22]} -> {m_end.round(3)}, "
          f"dp {dp:.1e} dH {dH:.1e} dT {dT:.1e}")
    assert m_end[0] < 0.15 * craft.x0[20]
    assert max(dp, dH, dT) < 1e-10


@pytest.mark.parametrize("v_ex", [0.0, 40.0])
def test_draining_pendulum_feeds_a_nozzle(v_ex):
    """Variable mass flowing on to a nozzle (engine's full mass model, mass_dot passed): hub +
    pendulums + flow line + exhaust conserve p and H about N, with and without thrust."""
    craft = Craft(2, drain=[1 / 40.0, 1 / 90.0], flow=1, v_ex=v_ex)
    samples, switches, _, _ = simulate(craft, 80.0)
    p0, H0, *_ = craft.totals(samples[0][1], samples[0][2])
    i_x = 12 + 5 * craft.n
    dp = dH = 0.0
    for _, x, P in samples:
        p, H, *_ = craft.totals(x, P)
        scale_p = np.linalg.norm(p0) + np.linalg.norm(x[i_x + 1:i_x + 4])
        scale_H = np.linalg.norm(H0) + np.linalg.norm(x[i_x + 4:i_x + 7])
        dp = max(dp, np.linalg.norm(p - p0) / scale_p)
        dH = max(dH, np.linalg.norm(H - H0) / scale_H)
    print(f"\nnozzle-fed, v_ex {v_ex}: dp {dp:.1e} dH {dH:.1e}, {len(switches)} switches")
    assert max(dp, dH) < 1e-10
