"""MRP feedback: tracking errors against DCM algebra; closed loop on a rigid body (Euler's
equations + MRP kinematics integrated by scipy, shadow switch at |sigma_BN| = 1)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from propdyn.engine.gnc.feedback import limit_torque, lyapunov, mrp_feedback, tracking_errors
from propdyn.engine.gnc.mrp import dcm_to_mrp, mrp_kinematics, mrp_to_dcm, shadow
from propdyn.engine.gnc.references import constant_spin

INERTIA = np.array([[10.0, 1.0, 0.5], [1.0, 15.0, -0.7], [0.5, -0.7, 20.0]])  # kg m^2
K = 4.0
P = np.array([7.0, 8.0, 9.0])  # near critical damping: P ~ sqrt(I K)


def test_tracking_errors_against_dcm_rates():
    """omega_BR_B from [BR]' = -[omega_BR~][BR], with B and R both rotating."""
    omega_BN_B = np.array([0.3, -0.5, 0.2])  # constant body rate: [BN](t) = C(w, |w| t) [B0 N]
    B0 = mrp_to_dcm(np.array([0.1, 0.7, -0.3]))

    def BN(t):
        w = np.linalg.norm(omega_BN_B)
        e = omega_BN_B / w
        et = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
        C = np.cos(w * t) * np.eye(3) + (1 - np.cos(w * t)) * np.outer(e, e) - np.sin(w * t) * et
        return C @ B0

    def ref(t):
        return constant_spin([0.4, -0.2, 0.5], [0.0, 1.0, 1.0], 0.8, t)

    def BR(t):
        return BN(t) @ mrp_to_dcm(ref(t)[0]).T

    h = 1e-4
    for t in np.linspace(0, 20, 41):
        sigma_BR, omega_BR_B = tracking_errors(dcm_to_mrp(BN(t)), omega_BN_B, *ref(t))
        np.testing.assert_allclose(mrp_to_dcm(sigma_BR), BR(t), atol=1e-14)
        assert sigma_BR @ sigma_BR <= 1 + 1e-14
        W = -(BR(t + h) - BR(t - h)) / (2 * h) @ BR(t).T
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], omega_BR_B, atol=1e-8)


def closed_loop(sigma_BN0, omega0, sigma_RN, t_end):
    """Integrate the rigid body under eq. 63 with R fixed in N; the last state element is
    int omega^T [P] omega dt, so that V(t) = V(0) - that integral can be checked too."""
    inv_I = np.linalg.inv(INERTIA)
    zero = np.zeros(3)

    def rhs(t, x):
        s, w = x[0:3], x[3:6]
        sigma_BR, omega_BR_B = tracking_errors(s, w, sigma_RN, zero)
        u = mrp_feedback(sigma_BR, omega_BR_B, K, P)
        wdot = inv_I @ (u - np.cross(w, INERTIA @ w))
        return np.concatenate([mrp_kinematics(s, w), wdot, [w @ (P * w)]])

    def outside_short_set(t, x):
        return x[0:3] @ x[0:3] - 1.0

    outside_short_set.terminal = True
    outside_short_set.direction = 1

    x = np.concatenate([sigma_BN0, omega0, [0.0]])
    t, segments, switches = 0.0, [], 0
    while t < t_end:
        sol = solve_ivp(rhs, (t, t_end), x, method="DOP853", rtol=1e-11, atol=1e-13,
                        dense_output=True, events=outside_short_set)
        assert sol.status >= 0
        segments.append((sol.t[0], sol.t[-1], sol.sol))
        t, x = sol.t[-1], sol.y[:, -1].copy()
        if sol.status == 1:  # eq. 66: same attitude, back inside the unit sphere
            x[0:3] = shadow(x[0:3])
            switches += 1
    return segments, switches


def sample(segments, n_per_segment=4000):
    ts, xs = [], []
    for t0, t1, f in segments:
        tt = np.linspace(t0, t1, n_per_segment)
        ts.append(tt)
        xs.append(f(tt).T)
    return np.concatenate(ts), np.concatenate(xs)


@pytest.mark.parametrize("sigma_RN", [np.zeros(3), np.array([0.5, -0.6, 0.3])])
def test_closed_loop_lyapunov_never_increases_and_converges(sigma_RN):
    sigma0 = np.array([0.6, -0.5, 0.55])  # |sigma| ~ 0.95: close to 180 deg off
    omega0 = np.array([6.0, -5.0, 4.0])  # rad/s: a large tumble, several turns
    segments, switches = closed_loop(sigma0, omega0, sigma_RN, 120.0)
    assert switches >= 2  # the shadow switch of the state was exercised
    t, x = sample(segments)
    errors = [tracking_errors(xi[0:3], xi[3:6], sigma_RN, np.zeros(3)) for xi in x]
    V = np.array([lyapunov(s, w, INERTIA, K) for s, w in errors])
    sigma_BR = np.array([s for s, _ in errors])
    assert np.sum(np.linalg.norm(np.diff(sigma_BR, axis=0), axis=1) > 0.5) >= 2  # and sigma_BR's
    V0 = V[0]
    assert np.max(np.diff(V)) <= 1e-10 * V0  # sampled densely: V never increases
    np.testing.assert_allclose(V, V0 - x[:, 6], atol=1e-8 * V0)  # V' = -omega^T P omega
    assert np.all(x[:, 0:3] ** 2 @ np.ones(3) <= 1 + 1e-9)
    sigma_end, omega_end = errors[-1]
    assert np.linalg.norm(sigma_end) < 1e-6 and np.linalg.norm(omega_end) < 1e-6


def test_gains_scalar_or_per_axis():
    s, w = np.array([0.1, -0.2, 0.3]), np.array([0.01, 0.02, -0.03])
    np.testing.assert_allclose(mrp_feedback(s, w, 2.0, 3.0), -2.0 * s - 3.0 * w)
    np.testing.assert_allclose(mrp_feedback(s, w, 2.0, [1.0, 2.0, 3.0]), -2.0 * s - np.array([1, 2, 3]) * w)
    with pytest.raises(ValueError):
        mrp_feedback(s, w, 2.0, np.eye(3))
    with pytest.raises(ValueError):
        mrp_feedback(s, w, -1.0, 1.0)


def test_torque_limit_keeps_direction():
    rng = np.random.default_rng(0)
    for _ in range(200):
        s, w = rng.normal(size=(2, 3))
        free = mrp_feedback(s, w, 3.0, 4.0)
        lim = rng.uniform(0.1, 5.0, 3)
        u = mrp_feedback(s, w, 3.0, 4.0, torque_limit=lim)
        assert np.all(np.abs(u) <= lim * (1 + 1e-15))
        np.testing.assert_allclose(np.cross(u, free), 0.0, atol=1e-12)
        assert u @ free > 0
        if np.all(np.abs(free) <= lim):
            np.testing.assert_array_equal(u, free)
        else:
            assert np.isclose(np.max(np.abs(u) / lim), 1.0)  # only as much as needed
    np.testing.assert_allclose(limit_torque(np.array([3.0, -4.0, 1.0]), 2.0), [1.5, -2.0, 0.5])
