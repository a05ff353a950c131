"""MRP algebra checked against DCM algebra built independently (principal rotation vector)."""

import numpy as np
import pytest

from propdyn.engine.gnc.mrp import (
    dcm_to_mrp,
    mrp_kinematics,
    mrp_relative,
    mrp_short,
    mrp_to_dcm,
    shadow,
    tilde,
)

N_RANDOM = 3000


def prv_dcm(axis, angle):
    """[C] of a rotation by `angle` about unit `axis` (Euler's theorem, S&J eq. 3.72)."""
    e = axis / np.linalg.norm(axis)
    et = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    return np.cos(angle) * np.eye(3) + (1 - np.cos(angle)) * np.outer(e, e) - np.sin(angle) * et


def random_axes(rng, n):
    a = rng.normal(size=(n, 3))
    return a / np.linalg.norm(a, axis=1)[:, None]


def attitude_sample(seed):
    """(axis, angle) pairs: uniform angles, near 0, near and at 180 deg, beyond 180 deg."""
    rng = np.random.default_rng(seed)
    n = N_RANDOM
    angles = np.concatenate([
        rng.uniform(0, 2 * np.pi, n),
        rng.uniform(0, 1e-6, n // 10),
        np.pi - 10.0 ** rng.uniform(-12, -2, n // 3),
        np.pi + 10.0 ** rng.uniform(-12, -2, n // 3),
        np.full(n // 10, np.pi),
    ])
    return random_axes(rng, angles.size), angles


def mrp_of(axis, angle):
    """sigma = e tan(phi / 4): |sigma| > 1 beyond 180 deg (the long way round)."""
    return axis * np.tan(angle / 4)


def test_tilde_is_cross_product():
    rng = np.random.default_rng(0)
    for _ in range(100):
        a, b = rng.normal(size=(2, 3))
        np.testing.assert_allclose(tilde(a) @ b, np.cross(a, b), atol=1e-15)


def test_mrp_to_dcm_matches_principal_rotation():
    axes, angles = attitude_sample(1)
    keep = np.abs(angles - 2 * np.pi) > 1e-3  # tan(phi/4) blows up at a full turn
    for e, phi in zip(axes[keep], angles[keep]):
        C = mrp_to_dcm(mrp_of(e, phi))
        np.testing.assert_allclose(C, prv_dcm(e, phi), atol=2e-14)
        np.testing.assert_allclose(C @ C.T, np.eye(3), atol=2e-15)
        assert np.linalg.det(C) == pytest.approx(1.0, abs=1e-14)


def test_dcm_to_mrp_round_trip_returns_short_set():
    axes, angles = attitude_sample(2)
    for e, phi in zip(axes, angles):
        C = prv_dcm(e, phi)
        s = dcm_to_mrp(C)
        assert np.dot(s, s) <= 1.0 + 1e-14
        np.testing.assert_allclose(mrp_to_dcm(s), C, atol=2e-15)
        phi_short = np.mod(phi, 2 * np.pi)
        if abs(phi_short - np.pi) > 1e-6:  # away from 180 deg the short set is unique
            expect = mrp_of(e, phi_short) if phi_short < np.pi else mrp_of(-e, 2 * np.pi - phi_short)
            np.testing.assert_allclose(s, expect, atol=2e-15)


def test_mrp_round_trip_from_sigma_side():
    rng = np.random.default_rng(3)
    sig = np.concatenate([
        rng.normal(size=(N_RANDOM, 3)),
        random_axes(rng, N_RANDOM) * (1 - 10.0 ** rng.uniform(-12, -3, (N_RANDOM, 1))),
        random_axes(rng, N_RANDOM) * (1 + 10.0 ** rng.uniform(-12, -3, (N_RANDOM, 1))),
    ])
    for s in sig:
        back = dcm_to_mrp(mrp_to_dcm(s))
        np.testing.assert_allclose(back, mrp_short(s), atol=5e-15)
        np.testing.assert_allclose(mrp_to_dcm(back), mrp_to_dcm(s), atol=5e-15)


def test_shadow_set_is_the_same_attitude():
    rng = np.random.default_rng(4)
    for s in np.concatenate([rng.normal(size=(N_RANDOM, 3)), 1e-3 * rng.normal(size=(100, 3))]):
        ss = shadow(s)
        np.testing.assert_allclose(mrp_to_dcm(ss), mrp_to_dcm(s), atol=1e-13)
        assert np.dot(ss, ss) * np.dot(s, s) == pytest.approx(1.0)
        np.testing.assert_allclose(shadow(ss), s, rtol=1e-14, atol=1e-300)
        assert np.dot(mrp_short(s), mrp_short(s)) <= 1.0


def check_relative(b, r):
    s = mrp_relative(b, r)
    C_BR = mrp_to_dcm(b) @ mrp_to_dcm(r).T
    assert np.dot(s, s) <= 1.0 + 1e-14
    np.testing.assert_allclose(mrp_to_dcm(s), C_BR, atol=2e-14)
    ref = dcm_to_mrp(C_BR)
    if np.dot(ref, ref) < 1 - 1e-6:  # short set unique away from 180 deg
        np.testing.assert_allclose(s, ref, atol=2e-14)


def test_relative_mrp_equals_dcm_product_random():
    rng = np.random.default_rng(5)
    for _ in range(N_RANDOM):
        b, r = rng.normal(size=(2, 3)) * rng.choice([0.1, 1.0, 10.0], size=(2, 1))
        check_relative(b, r)


def test_relative_mrp_near_180_and_near_singular_denominator():
    """Both near 180 deg about nearly opposite axes: the addition denominator tends to 0.

    The ranges straddle the switch to the DCM route (denominator 0.1) on both sides.
    """
    rng = np.random.default_rng(6)
    for _ in range(N_RANDOM):
        e = random_axes(rng, 1)[0]
        d_axis = 10.0 ** rng.uniform(-12, -0.3) * rng.normal(size=3)
        phi_b = np.pi - 10.0 ** rng.uniform(-12, 0.3)
        phi_r = np.pi - 10.0 ** rng.uniform(-12, 0.3)
        b = mrp_of(e, phi_b)
        r = mrp_of(-(e + d_axis), phi_r)
        check_relative(b, r)
        check_relative(r, b)
        check_relative(b, -b)  # B and R the same attitude via opposite short sets
        check_relative(b, shadow(b))


def test_relative_of_same_attitude_is_zero():
    rng = np.random.default_rng(7)
    for b in rng.normal(size=(200, 3)):
        np.testing.assert_allclose(mrp_relative(b, b), 0.0, atol=1e-15)
        np.testing.assert_allclose(mrp_relative(b, shadow(b)), 0.0, atol=1e-14)
        np.testing.assert_allclose(mrp_relative(b, np.zeros(3)), mrp_short(b), atol=1e-15)


def test_printed_eq64_is_not_the_relative_mrp():
    """ERRATA 6: the seed's sign of the (1 - |b|^2) r term breaks [BR] = [BN][RN]^T."""
    b, r = np.array([0.1, -0.3, 0.2]), np.array([0.4, 0.1, -0.2])
    printed = ((1 - b @ b) * r + (1 - r @ r) * b - 2 * np.cross(r, b)) / (1 + (b @ b) * (r @ r) + 2 * b @ r)
    C_BR = mrp_to_dcm(b) @ mrp_to_dcm(r).T
    assert np.abs(mrp_to_dcm(printed) - C_BR).max() > 0.1
    np.testing.assert_allclose(mrp_to_dcm(mrp_relative(b, r)), C_BR, atol=1e-15)


def test_kinematics_matches_dcm_finite_differences():
    """C' = -[omega~] C with C = [BN], omega = omega_BN_B, along sigma + t sigma_dot."""
    rng = np.random.default_rng(8)
    sig = np.concatenate([
        mrp_short(rng.normal(size=3))[None, :] for _ in range(N_RANDOM)
    ] + [random_axes(rng, N_RANDOM // 3) * (1 - 10.0 ** rng.uniform(-10, -3, (N_RANDOM // 3, 1)))])
    h = 1e-5
    for s in sig:
        w = rng.normal(size=3) * rng.choice([0.01, 1.0, 10.0])
        sd = mrp_kinematics(s, w)
        C_dot = (mrp_to_dcm(s + h * sd) - mrp_to_dcm(s - h * sd)) / (2 * h)
        expect = -tilde(w) @ mrp_to_dcm(s)
        np.testing.assert_allclose(C_dot, expect, atol=1e-9 * max(1.0, np.linalg.norm(w) ** 3))


def test_short_in_place_keeps_the_attitude_and_switches_only_long_sets():
    """The state/output switch (eq. 66) against the DCM of the set before and after."""
    from propdyn.engine.gnc.mrp import mrp_to_dcm, short_in_place

    rng = np.random.default_rng(3)
    for _ in range(200):
        v = rng.normal(size=9) * rng.choice([0.3, 3.0])
        before = v.copy()
        switched = short_in_place(v, 4)
        assert switched == (np.dot(before[4:7], before[4:7]) > 1.0)
        assert np.dot(v[4:7], v[4:7]) <= 1.0 + 1e-12
        np.testing.assert_allclose(mrp_to_dcm(v[4:7]), mrp_to_dcm(before[4:7]), atol=1e-12)
        np.testing.assert_array_equal(np.delete(v, [4, 5, 6]), np.delete(before, [4, 5, 6]))
