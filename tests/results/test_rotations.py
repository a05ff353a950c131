"""Attitude arithmetic of the reports and `propdyn compare`, against scipy's rotations (an
independent implementation) and against the MRP shadow set."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from propdyn.results.rotations import (
    angle_between_deg, mrp_to_dcm, principal_angle_deg, resample_attitude,
)

RNG = np.random.default_rng(7)


def random_mrps(n: int) -> np.ndarray:
    return Rotation.random(n, random_state=3).as_mrp()  # |sigma| <= 1


def shadow(sigma: np.ndarray) -> np.ndarray:
    return -sigma / np.einsum("ij,ij->i", sigma, sigma)[:, None]


def test_dcm_is_the_passive_matrix_of_scipys_rotation():
    sigma = random_mrps(50)
    # scipy's MRP is an active rotation R (vectors of B expressed in N): [BN] = R^T
    expected = np.transpose(Rotation.from_mrp(sigma).as_matrix(), (0, 2, 1))
    np.testing.assert_allclose(mrp_to_dcm(sigma), expected, atol=1e-13)
    np.testing.assert_allclose(mrp_to_dcm(shadow(sigma)), expected, atol=1e-12)


def test_angle_between_attitudes_matches_scipy_and_ignores_the_shadow_set():
    a, b = random_mrps(200), random_mrps(200)[::-1]
    expected = np.degrees((Rotation.from_mrp(a) * Rotation.from_mrp(b).inv()).magnitude())
    np.testing.assert_allclose(angle_between_deg(a, b), expected, atol=1e-9)
    np.testing.assert_allclose(angle_between_deg(shadow(a), b), expected, atol=1e-9)
    np.testing.assert_allclose(principal_angle_deg(shadow(a)),
                               np.degrees(Rotation.from_mrp(a).magnitude()), atol=1e-9)


def test_tiny_attitude_differences_keep_their_digits():
    a = random_mrps(20)
    turn = Rotation.from_rotvec(np.full((20, 3), 1e-10 / np.sqrt(3)))  # 1e-10 rad
    b = (turn * Rotation.from_mrp(a)).as_mrp()
    np.testing.assert_allclose(angle_between_deg(a, b), np.degrees(1e-10), rtol=1e-4)


def test_resampled_attitude_follows_a_rotation_through_a_shadow_switch():
    time = np.linspace(0.0, 10.0, 401)
    rate = 0.9  # rad/s about a fixed axis: passes 180 deg, where the stored MRP switches set
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    sigma = Rotation.from_rotvec(np.outer(rate * time, axis)).as_mrp()  # scipy keeps |s| <= 1
    assert np.abs(np.diff(sigma, axis=0)).max() > 0.5  # the series does jump
    at = np.linspace(0.05, 9.95, 97)
    truth = Rotation.from_rotvec(np.outer(rate * at, axis)).as_mrp()
    assert angle_between_deg(resample_attitude(time, sigma, at), truth).max() < 1e-3
