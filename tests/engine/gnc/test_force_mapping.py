"""Thruster force mapping (eqs. 67-77): exact torque, F >= 0, and the least net force checked
against independent generic solvers (SLSQP for the minimum, HiGHS linprog for feasibility)."""

import numpy as np
import pytest
from scipy.optimize import linprog, minimize, nnls

from propdyn.engine.gnc.force_mapping import (
    ThrusterForceMapping,
    controllable_axes,
    torque_directions,
    uncontrollable_axes,
)


def cube_corner_layout(a=1.0, b=0.8, c=0.6):
    """8 thrusters at the corners (sx a, sy b, sz c), thrusting in the xy plane, tangentially
    (sz (-sy, sx, 0) / sqrt 2): each gives torque about all three axes, and four of them
    together give a pure couple about any body axis."""
    r, g = [], []
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                r.append([sx * a, sy * b, sz * c])
                g.append(np.array([-sy, sx, 0.0]) * sz / np.sqrt(2))
    return np.array(r), np.array(g)


# An asymmetric 6-thruster layout (random, rounded): no pure couple exists, so every torque
# costs some net force. Directions are deliberately not normalised (the mapping does it).
ASYM_R = np.array([[0.02, 0.9, -0.71], [0.9, -0.38, -0.15], [0.66, -0.18, 0.1],
                   [-0.94, 0.51, 0.08], [-0.34, 0.58, -0.39], [-0.09, -0.73, -0.19]])
ASYM_G = np.array([[-0.78, -0.26, 0.01], [-0.28, 1.29, 1.01], [-2.71, -1.89, -0.17],
                   [-0.42, 0.21, 0.22], [2.12, -1.11, -0.38], [2.04, 0.65, 0.66]])


def unit(g):
    return g / np.linalg.norm(g, axis=1)[:, None]


def slsqp_least_net_force(A, G, b):
    """|G F| minimised over F >= 0 with A F = b by SLSQP from two starts (the best feasible
    end point kept: at this ftol SLSQP may stop with a line-search message at the optimum)."""
    P = A.shape[1]
    best = np.inf
    for x0 in (nnls(A, b)[0], np.ones(P)):
        res = minimize(lambda F: 0.5 * np.sum((G @ F) ** 2), x0, jac=lambda F: G.T @ (G @ F),
                       method="SLSQP", bounds=[(0, None)] * P,
                       constraints=[dict(type="eq", fun=lambda F: A @ F - b, jac=lambda F: A)],
                       options=dict(ftol=1e-16, maxiter=2000))
        if np.linalg.norm(A @ res.x - b) < 1e-9 and res.x.min() > -1e-9:
            best = min(best, np.linalg.norm(G @ res.x))
    assert np.isfinite(best), "SLSQP found no feasible point"
    return best


def pure_torque_feasible(A, b):
    """HiGHS: is there F >= 0 with A F = b?"""
    res = linprog(np.zeros(A.shape[1]), A_eq=A, b_eq=b, bounds=(0, None), method="highs")
    return res.status == 0


def check_unit_solutions(m, r, g):
    G = unit(g).T
    A = m.control_axes @ torque_directions(r, g)
    n = A.shape[0]
    for h in range(n):
        for j, sign in enumerate((1.0, -1.0)):
            F = m.unit_thrust[h, j]
            b = sign * np.eye(n)[h]
            assert F.min() >= 0.0
            np.testing.assert_allclose(A @ F, b, atol=1e-12 * max(1.0, np.abs(F).max()))
            mine, theirs = np.linalg.norm(G @ F), slsqp_least_net_force(A, G, b)
            assert mine <= theirs + 1e-10 * max(1.0, np.abs(F).sum())
            assert mine == pytest.approx(theirs, rel=1e-7, abs=1e-9)


def test_cube_corner_unit_solutions_are_pure_couples():
    r, g = cube_corner_layout()
    m = ThrusterForceMapping(r, g, 10.0)
    check_unit_solutions(m, r, g)
    for F in m.unit_thrust.reshape(-1, 8):
        np.testing.assert_allclose(m.net_force(F), 0.0, atol=1e-14)
        assert np.count_nonzero(F) == 4  # no opposed pair fired for nothing


def test_ties_go_to_the_least_thrust():
    """An opposed pair on one line adds neither force nor torque: it must never fire."""
    r, g = cube_corner_layout()
    r = np.vstack([r, [[0.3, 0.2, 0.1], [0.3, 0.2, 0.1]]])
    g = np.vstack([g, [[0.0, 0.6, 0.8], [0.0, -0.6, -0.8]]])
    m = ThrusterForceMapping(r, g, 10.0)
    check_unit_solutions(m, r, g)
    np.testing.assert_array_equal(m.unit_thrust[:, :, 8:], 0.0)
    np.testing.assert_allclose(m.unit_thrust[:, :, :8], ThrusterForceMapping(*cube_corner_layout(), 10.0).unit_thrust)


def test_asymmetric_unit_solutions_match_slsqp():
    m = ThrusterForceMapping(ASYM_R, ASYM_G, 20.0)
    check_unit_solutions(m, ASYM_R, ASYM_G)
    assert min(np.linalg.norm(m.net_force(F)) for F in m.unit_thrust.reshape(-1, 6)) > 0.5


def test_random_layouts_match_independent_solvers():
    """Any layout: detection agrees with linprog, every unit solution with SLSQP."""
    rng = np.random.default_rng(11)
    n_checked = 0
    for _ in range(40):
        P = int(rng.integers(4, 13))
        r, g = rng.uniform(-1, 1, (P, 3)), rng.normal(size=(P, 3))
        A = torque_directions(r, g)
        expect_bad = [h for h in range(3)
                      if not (pure_torque_feasible(A, np.eye(3)[h]) and pure_torque_feasible(A, -np.eye(3)[h]))]
        assert uncontrollable_axes(r, g) == expect_bad
        assert controllable_axes(r, g) == [h for h in range(3) if h not in expect_bad]
        if not expect_bad:
            check_unit_solutions(ThrusterForceMapping(r, g, 1.0), r, g)
            n_checked += 1
    assert n_checked >= 10


@pytest.mark.parametrize("layout", ["cube", "asymmetric"])
def test_torque_equals_request_below_saturation(layout):
    r, g = cube_corner_layout() if layout == "cube" else (ASYM_R, ASYM_G)
    m = ThrusterForceMapping(r, g, 1e3)
    rng = np.random.default_rng(2)
    out = np.empty(len(r))
    for _ in range(200):
        L = rng.normal(size=3)
        F = m(L, out=out)
        assert F is out and F.min() >= 0.0 and np.all(F <= m.max_thrust)
        np.testing.assert_allclose(m.torque(F), L, atol=1e-12 * np.linalg.norm(L))
        # eq. 77: the sum of the per-axis solutions
        np.testing.assert_allclose(F, sum(abs(L[h]) * m.unit_thrust[h, int(L[h] < 0)] for h in range(3)))
        if layout == "cube":
            np.testing.assert_allclose(m.net_force(F), 0.0, atol=1e-13)


def test_joint_method_is_the_least_net_force_for_the_whole_request():
    rng = np.random.default_rng(3)
    G = unit(ASYM_G).T
    D = torque_directions(ASYM_R, ASYM_G)
    per_axis = ThrusterForceMapping(ASYM_R, ASYM_G, 1e3)
    joint = ThrusterForceMapping(ASYM_R, ASYM_G, 1e3, method="joint")
    gains = []
    for _ in range(30):
        L = rng.normal(size=3)
        F = joint(L)
        assert F.min() >= 0.0
        np.testing.assert_allclose(D @ F, L, atol=1e-12 * np.linalg.norm(L))
        theirs = slsqp_least_net_force(D, G, L)
        assert np.linalg.norm(G @ F) == pytest.approx(theirs, rel=1e-7)
        gains.append(np.linalg.norm(per_axis.net_force(per_axis(L))) - np.linalg.norm(G @ F))
    assert min(gains) > -1e-9 and max(gains) > 0.1  # the eq. 77 sum is not the joint minimum
    np.testing.assert_array_equal(joint(np.zeros(3)), 0.0)


@pytest.mark.parametrize("method", ["per_axis", "joint"])
def test_saturation_scales_whole_vector(method):
    r, g = cube_corner_layout()
    F_max = np.array([1.0, 2.0, 1.5, 1.0, 0.5, 1.0, 2.0, 1.0])
    m = ThrusterForceMapping(r, g, F_max, method=method)
    rng = np.random.default_rng(4)
    for _ in range(100):
        L = rng.normal(size=3) * 10.0
        free = m.thrust_unlimited(L)
        F = m(L)
        assert np.all(F <= F_max * (1 + 1e-15)) and F.min() >= 0.0
        if np.max(free / F_max) > 1.0:
            assert np.max(F / F_max) == pytest.approx(1.0)  # no more scaling than needed
        else:
            np.testing.assert_array_equal(F, free)
        s = F[np.argmax(free)] / np.max(free)
        np.testing.assert_allclose(F, s * free, rtol=1e-14)
        np.testing.assert_allclose(m.torque(F), s * L, rtol=1e-12)
    small = np.array([1e-3, -2e-3, 1e-3])
    np.testing.assert_allclose(m.torque(m(small)), small, rtol=1e-12)


def test_rotated_and_partial_control_axes():
    r, g = cube_corner_layout()
    q, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(3, 3)))
    m = ThrusterForceMapping(r, g, 100.0, control_axes=q.T)
    check_unit_solutions(m, r, g)
    L = np.array([0.4, -0.2, 0.9])
    np.testing.assert_allclose(m.torque(m(L)), L, atol=1e-13)
    two = ThrusterForceMapping(r, g, 100.0, control_axes=q.T[:2])
    F = two(L)
    np.testing.assert_allclose(q.T[:2] @ two.torque(F), q.T[:2] @ L, atol=1e-13)
    with pytest.raises(ValueError, match="orthonormal"):
        ThrusterForceMapping(r, g, 1.0, control_axes=[[1, 0, 0], [1, 1, 0]])


def test_layout_without_a_torque_axis_is_named():
    # four thrusters along +-z in the xy plane: torques (y, -x, 0) only, nothing about z
    r = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    g = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, -1.0], [0, 0, -1.0]])
    assert uncontrollable_axes(r, g) == [2]
    assert controllable_axes(r, g) == [0, 1]
    with pytest.raises(ValueError, match="control axis 2"):
        ThrusterForceMapping(r, g, 1.0)
    # drop the cube's four bottom thrusters: they alone gave -x/-y couples with the top ones
    cr, cg = cube_corner_layout()
    top = cr[:, 2] > 0
    assert uncontrollable_axes(cr[top], cg[top]) == [0, 1, 2]
    # one sign only: thrusters all giving positive x torque
    r1 = np.array([[0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0]])
    g1 = np.array([[0, 0, 1.0], [0, 0, -1.0], [0, -1.0, 0]])
    assert 0 in uncontrollable_axes(r1, g1)


def test_bad_inputs():
    r, g = cube_corner_layout()
    with pytest.raises(ValueError):
        ThrusterForceMapping(r, g, 0.0)
    with pytest.raises(ValueError):
        ThrusterForceMapping(r, g, 1.0, method="pseudo_inverse")
    with pytest.raises(ValueError):
        ThrusterForceMapping(r, np.zeros_like(g), 1.0)
    with pytest.raises(ValueError):
        ThrusterForceMapping(r[:, :2], g, 1.0)
