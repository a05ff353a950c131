"""Reference frames: orthonormal, and omega_RN equals the finite-difference rate of [RN](t)
along trajectories propagated independently (scipy DOP853 at tight tolerance)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from propdyn.engine.gnc.mrp import mrp_to_dcm
from propdyn.engine.gnc.references import (
    constant_spin,
    fixed_direction,
    hill_frame,
    inertial_hold,
    velocity_aligned,
)

MU = 1.0  # normalised units: a = 1, period 2 pi


def gravity(r):
    return -MU * r / np.linalg.norm(r) ** 3


def thrust_accel(r, v):
    """A perturbation with out-of-plane and along-track parts (a few % of gravity)."""
    h = np.cross(r, v)
    return 0.03 * h / np.linalg.norm(h) + 0.02 * v / np.linalg.norm(v)


def propagate(accel, t_end):
    """Inclined orbit with e = 0.3, a = 1 (started at periapsis)."""
    e, inc = 0.3, 0.6
    rp = 1 - e
    vp = np.sqrt(MU * (1 + e) / rp)
    c, s = np.cos(inc), np.sin(inc)
    y0 = np.array([rp, 0, 0, 0, vp * c, vp * s])

    def f(t, y):
        return np.concatenate([y[3:], accel(y[:3], y[3:])])

    sol = solve_ivp(f, (0, t_end), y0, method="DOP853", rtol=1e-13, atol=1e-15, dense_output=True)
    assert sol.success
    return sol.sol


def omega_from_dcm_rate(RN_of_t, t, h=1e-3):
    """omega_RN_R from [RN]' = -[omega~] [RN] (4th-order central differences)."""
    d = (-RN_of_t(t + 2 * h) + 8 * RN_of_t(t + h) - 8 * RN_of_t(t - h) + RN_of_t(t - 2 * h)) / (12 * h)
    W = -d @ RN_of_t(t).T
    np.testing.assert_allclose(W, -W.T, atol=1e-8)  # skew, as it must be
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def check_orthonormal(sigma):
    C = mrp_to_dcm(sigma)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(C) == pytest.approx(1.0, abs=1e-14)
    assert np.dot(sigma, sigma) <= 1 + 1e-14


def check_frame_rate(frame_of_t, times):
    """frame_of_t(t) -> (sigma_RN, omega_RN_N)."""
    def RN(t):
        return mrp_to_dcm(frame_of_t(t)[0])

    for t in times:
        sigma, omega_N = frame_of_t(t)
        check_orthonormal(sigma)
        np.testing.assert_allclose(omega_from_dcm_rate(RN, t), RN(t) @ omega_N, atol=2e-9)


def test_inertial_hold():
    sigma, omega = inertial_hold([0.3, -2.0, 0.5])  # a long set comes back short
    check_orthonormal(sigma)
    np.testing.assert_allclose(mrp_to_dcm(sigma), mrp_to_dcm(np.array([0.3, -2.0, 0.5])), atol=1e-15)
    assert not omega.any()


def test_constant_spin_closed_form():
    sigma0, axis, rate = np.array([0.2, -0.4, 0.1]), np.array([1.0, 2.0, -0.5]), 0.7
    a = axis / np.linalg.norm(axis)
    frame = lambda t: constant_spin(sigma0, axis, rate, t)  # noqa: E731
    np.testing.assert_allclose(mrp_to_dcm(frame(0.0)[0]), mrp_to_dcm(sigma0), atol=1e-15)
    check_frame_rate(frame, np.linspace(0.0, 30.0, 61))
    for t in (1.0, 5.0, 17.0):  # the spin axis keeps its R components
        np.testing.assert_allclose(mrp_to_dcm(frame(t)[0]) @ a, mrp_to_dcm(sigma0) @ a, atol=1e-14)
    np.testing.assert_allclose(frame(3.0)[1], rate * a, atol=1e-15)


def test_fixed_direction():
    for d in ([1.0, 0.0, 0.0], [0.3, -0.2, 0.9], [0.0, 0.0, -1.0], [1e-9, 0.0, 1.0]):
        sigma, omega = fixed_direction(d)
        check_orthonormal(sigma)
        np.testing.assert_allclose(mrp_to_dcm(sigma)[0], np.array(d) / np.linalg.norm(d), atol=1e-15)
        assert not omega.any()
    sigma, _ = fixed_direction([1.0, 1.0, 0.0], secondary_N=[1.0, 0.0, 1.0])
    e3 = mrp_to_dcm(sigma)[2]
    # axis 3 is the part of the secondary orthogonal to the direction
    np.testing.assert_allclose(e3, np.array([0.5, -0.5, 1.0]) / np.sqrt(1.5), atol=1e-15)
    with pytest.raises(ValueError):
        fixed_direction([1.0, 0.0, 0.0], secondary_N=[2.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def kepler():
    return propagate(lambda r, v: gravity(r), 8.0)


@pytest.fixture(scope="module")
def perturbed():
    return propagate(lambda r, v: gravity(r) + thrust_accel(r, v), 8.0)


TIMES = np.linspace(0.01, 7.9, 40)


def test_hill_frame_on_kepler_orbit(kepler):
    def frame(t):
        y = kepler(t)
        return hill_frame(y[:3], y[3:])

    check_frame_rate(frame, TIMES)
    sigma, _ = frame(0.0)
    np.testing.assert_allclose(mrp_to_dcm(sigma)[0], [1, 0, 0], atol=1e-13)


def test_velocity_frame_on_kepler_orbit(kepler):
    def frame(t):
        y = kepler(t)
        return velocity_aligned(y[:3], y[3:], gravity(y[:3]))

    check_frame_rate(frame, TIMES)
    y = kepler(0.0)  # at periapsis the velocity turns at h/r^2 / (1 + e)
    h_over_r2 = np.linalg.norm(np.cross(y[:3], y[3:])) / np.linalg.norm(y[:3]) ** 2
    assert np.linalg.norm(frame(0.0)[1]) == pytest.approx(h_over_r2 / 1.3, rel=1e-12)


def test_frames_under_out_of_plane_thrust(perturbed):
    def accel(y):
        return gravity(y[:3]) + thrust_accel(y[:3], y[3:])

    check_frame_rate(lambda t: velocity_aligned(perturbed(t)[:3], perturbed(t)[3:], accel(perturbed(t))), TIMES)
    check_frame_rate(lambda t: hill_frame(perturbed(t)[:3], perturbed(t)[3:], accel(perturbed(t))), TIMES)
    # without the acceleration the Hill rate misses r (a.h_hat) / |h| about r_hat, as documented
    y = perturbed(2.0)
    r, v = y[:3], y[3:]
    h = np.cross(r, v)
    missing = np.linalg.norm(r) * accel(y) @ h / np.linalg.norm(h) ** 2 * r / np.linalg.norm(r)
    np.testing.assert_allclose(hill_frame(r, v, accel(y))[1] - hill_frame(r, v)[1], missing, atol=1e-15)
    assert np.linalg.norm(missing) > 1e-3


def test_degenerate_orbit_rejected():
    with pytest.raises(ValueError):
        hill_frame([1.0, 0, 0], [2.0, 0, 0])
    with pytest.raises(ValueError):
        velocity_aligned([1.0, 0, 0], [0.0, 0, 0], [0.0, 0, 0])
