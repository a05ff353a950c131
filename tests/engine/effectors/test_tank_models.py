"""Proofs of propdyn.engine.effectors.tank_models (seed 000 sec. 7, ERRATA 8).

Every closed form is checked against something independent of it:

1. numerical quadrature over the real fuel region (Gauss-Legendre in z and in the cylindrical
   radius, trapezoid in azimuth, over the exact region boundaries; the emptying tank's free
   surface is located by root-finding on the QUADRATURE volume, not on the closed-form cubic),
   cross-checked once against scipy's adaptive tplquad in Cartesian coordinates;
2. Richardson-extrapolated central finite differences in mass;
3. an offset, rotated tank, integrated directly in body coordinates;
4. edge cases (drained, exactly full, nearly empty, out of range);
5. the seed's own statements: the ones that hold (eqs. 79-84, 86-88, 90-92, 99, 101-110) are
   confirmed, the ones ERRATA 8 flags (eqs. 89, 93, 94, 100) are shown to be wrong, with the
   corrected form shown to be right.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, optimize

from propdyn.engine.effectors import tank_models as tm

R = 0.6  # radius [m]
HH = 0.9  # half-height [m]
RHO = 1100.0  # density [kg/m^3]
PARAMS = np.array([R, HH, RHO, 0.0])
M_SPHERE = RHO * 4.0 / 3.0 * math.pi * R**3
M_CYL = RHO * math.pi * R**2 * 2.0 * HH

TOL = 1e-8

# fill levels: unbounded models get absolute masses, bounded ones fractions of full
UNBOUNDED_MASSES = (3.0, 250.0, 1900.0)
FILLS = (0.04, 0.3, 0.5, 0.75, 0.97)  # below and above half full
CASES = (
    [(tm.CONSTANT_VOLUME, m) for m in UNBOUNDED_MASSES]
    + [(tm.CONSTANT_DENSITY, m) for m in UNBOUNDED_MASSES]
    + [(tm.UNIFORM_BURN, m) for m in UNBOUNDED_MASSES]
    + [(tm.EMPTYING, f * M_SPHERE) for f in FILLS]
    + [(tm.CENTRIFUGAL_BURN, f * M_CYL) for f in FILLS]
)
CASE_IDS = [f"{tm.MODEL_NAMES[k]}-{m:.6g}kg" for k, m in CASES]


def props(model, m, params=PARAMS):
    out = [np.zeros(3) for _ in range(3)] + [np.zeros((3, 3)) for _ in range(3)]
    tm.fuel_properties(model, params, m, *out)
    return out  # r, r_m, r_mm, I, I_m, I_mm


# --------------------------------------------------------------------------------------------
# quadrature over the fuel region (independent of the closed forms)
# --------------------------------------------------------------------------------------------
N_GAUSS = 24
N_PHI = 8  # trapezoid in azimuth: exact for trigonometric polynomials of degree < 8


def _gauss(a, b, n=N_GAUSS):
    x, w = np.polynomial.legendre.leggauss(n)
    a = np.asarray(a, float)[..., None]
    b = np.asarray(b, float)[..., None]
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


def region_points(z_lo, z_hi, s_lo, s_hi):
    """Points (N, 3) and volume weights (N,) of a product rule over the axisymmetric region
    z_lo <= z <= z_hi, s_lo(z) <= s <= s_hi(z) (s the distance from the k3 axis)."""
    z, wz = _gauss(z_lo, z_hi)  # (n,)
    s, ws = _gauss(s_lo(z), s_hi(z))  # (n, n)
    phi = np.arange(N_PHI) * (2.0 * math.pi / N_PHI)
    wphi = 2.0 * math.pi / N_PHI
    Z = np.broadcast_to(z[:, None, None], (z.size, s.shape[1], N_PHI))
    S = np.broadcast_to(s[:, :, None], Z.shape)
    P = np.broadcast_to(phi[None, None, :], Z.shape)
    W = wz[:, None, None] * ws[:, :, None] * S * wphi  # Jacobian s
    pts = np.stack([S * np.cos(P), S * np.sin(P), Z], axis=-1).reshape(-1, 3)
    return pts, W.reshape(-1)


def sphere_region(radius, z_top=None):
    """The ball of the given radius about T, cut below the plane z = z_top if given."""
    z_top = radius if z_top is None else z_top
    return region_points(
        -radius, z_top, lambda z: np.zeros_like(z), lambda z: np.sqrt(np.maximum(radius**2 - z**2, 0.0))
    )


def cylinder_region(radius, half_height, r_in=0.0):
    return region_points(
        -half_height, half_height, lambda z: np.full_like(z, r_in), lambda z: np.full_like(z, radius)
    )


def moments(pts, w):
    """Mass, centre of mass and inertia about the centre of mass of a weighted point set."""
    mass = w.sum()
    com = (w[:, None] * pts).sum(axis=0) / mass
    d = pts - com
    inertia = np.eye(3) * (w * (d * d).sum(axis=1)).sum() - np.einsum("n,ni,nj->ij", w, d, d)
    return mass, com, inertia


def quad_cap_volume(z_s):
    _, w = sphere_region(R, z_s)
    return w.sum()


def free_surface_height(m):
    """z_s of the emptying tank, by bisection-type root finding on the quadrature volume."""
    if m <= 0.0:
        return -R
    if m >= M_SPHERE:
        return R
    return optimize.brentq(lambda z: quad_cap_volume(z) * RHO - m, -R, R, xtol=1e-16, rtol=1e-15)


def fuel_region(model, m):
    """Points and MASS weights of the real fuel region of each model at fuel mass m."""
    if model == tm.CONSTANT_VOLUME:  # fixed sphere, uniformly filled at density m / V
        pts, w = sphere_region(R)
        return pts, w * (m / (4.0 / 3.0 * math.pi * R**3))
    if model == tm.CONSTANT_DENSITY:  # sphere whose radius follows from m and the density
        pts, w = sphere_region((3.0 * m / (4.0 * math.pi * RHO)) ** (1.0 / 3.0))
        return pts, w * RHO
    if model == tm.EMPTYING:  # spherical cap below the free surface, at the outlet (-k3)
        pts, w = sphere_region(R, free_surface_height(m))
        return pts, w * RHO
    if model == tm.UNIFORM_BURN:  # fixed cylinder, uniformly filled at density m / V
        pts, w = cylinder_region(R, HH)
        return pts, w * (m / (math.pi * R**2 * 2.0 * HH))
    if model == tm.CENTRIFUGAL_BURN:  # annulus r_b <= s <= R, |z| <= h
        r_b = math.sqrt(max(R**2 - m / (2.0 * math.pi * RHO * HH), 0.0))
        pts, w = cylinder_region(R, HH, r_b)
        return pts, w * RHO
    raise ValueError(model)


def rel_err(a, b, scale):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), scale)


# --------------------------------------------------------------------------------------------
# 1. quadrature: mass, centre of mass, inertia about the centre of mass
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("model,m", CASES, ids=CASE_IDS)
def test_against_quadrature(model, m):
    mass_q, com_q, inertia_q = moments(*fuel_region(model, m))
    r, _, _, inertia, _, _ = props(model, m)
    assert abs(mass_q - m) <= TOL * m
    assert rel_err(r, com_q, R) <= TOL
    assert rel_err(inertia, inertia_q, m * R**2) <= TOL
    assert np.array_equal(inertia, inertia.T)


def test_quadrature_rule_against_scipy_tplquad():
    """The product rule itself, against scipy's adaptive cubature in Cartesian coordinates
    (emptying tank below half full: the case where the seed's limits fail)."""
    z_s = free_surface_height(0.3 * M_SPHERE)
    pts, w = sphere_region(R, z_s)

    def cart(fun):
        val, _ = integrate.tplquad(
            lambda x, y, z: fun(x, y, z),
            -R,
            z_s,
            lambda z: -math.sqrt(R * R - z * z),
            lambda z: math.sqrt(R * R - z * z),
            lambda z, y: -math.sqrt(max(R * R - z * z - y * y, 0.0)),
            lambda z, y: math.sqrt(max(R * R - z * z - y * y, 0.0)),
            epsabs=1e-13,
            epsrel=1e-11,
        )
        return val

    for fun, ref in (
        (lambda x, y, z: 1.0, w.sum()),
        (lambda x, y, z: z, (w * pts[:, 2]).sum()),
        (lambda x, y, z: x * x + y * y, (w * (pts[:, 0] ** 2 + pts[:, 1] ** 2)).sum()),
    ):
        assert abs(cart(fun) - ref) <= 1e-9 * abs(ref)


# --------------------------------------------------------------------------------------------
# 2. finite differences in mass
# --------------------------------------------------------------------------------------------
def _richardson(table):
    """Richardson extrapolation of estimates at steps d, d/2, d/4, ... with error series in d^2."""
    t = [np.asarray(x, float) for x in table]
    k = 1
    while len(t) > 1:
        f = 4.0**k
        t = [(f * t[i + 1] - t[i]) / (f - 1.0) for i in range(len(t) - 1)]
        k += 1
    return t[0]


def fd_derivatives(fun, m, step):
    d1, d2 = [], []
    f0 = fun(m)
    for k in range(3):
        d = step / 2**k
        fp, fm = fun(m + d), fun(m - d)
        d1.append((fp - fm) / (2.0 * d))
        d2.append((fp - 2.0 * f0 + fm) / d**2)
    return _richardson(d1), _richardson(d2)


@pytest.mark.parametrize("model,m", CASES, ids=CASE_IDS)
def test_mass_derivatives_by_finite_differences(model, m):
    m_full = tm.full_mass(model, PARAMS)
    room = m if not np.isfinite(m_full) else min(m, m_full - m)
    step = 0.02 * room  # first differences; second differences of the values use 4x the step,
    # since rounding in I (~1e-13 relative near full) is divided by step^2
    m_scale = m if not np.isfinite(m_full) else m_full
    _, r_m, r_mm, _, I_m, I_mm = props(model, m)
    fd_r_m, _ = fd_derivatives(lambda x: props(model, x)[0], m, step)
    fd_I_m, _ = fd_derivatives(lambda x: props(model, x)[3], m, step)
    _, fd_r_mm = fd_derivatives(lambda x: props(model, x)[0], m, 4.0 * step)
    _, fd_I_mm = fd_derivatives(lambda x: props(model, x)[3], m, 4.0 * step)
    assert rel_err(r_m, fd_r_m, R / m_scale) <= TOL
    assert rel_err(r_mm, fd_r_mm, R / m_scale**2) <= TOL
    assert rel_err(I_m, fd_I_m, R**2) <= TOL
    assert rel_err(I_mm, fd_I_mm, R**2 / m_scale) <= TOL
    # and the second derivatives as derivatives of the provided first derivatives
    fd2_r, _ = fd_derivatives(lambda x: props(model, x)[1], m, step)
    fd2_I, _ = fd_derivatives(lambda x: props(model, x)[4], m, step)
    assert rel_err(r_mm, fd2_r, R / m_scale**2) <= TOL
    assert rel_err(I_mm, fd2_I, R**2 / m_scale) <= TOL


@pytest.mark.parametrize("fill", (0.2, 0.8))
def test_emptying_derivatives_by_finite_differences_of_quadrature(fill):
    """r_m and I_m of the emptying tank against differences of the quadrature itself."""
    m = fill * M_SPHERE
    d = 1e-3 * M_SPHERE
    q = {x: moments(*fuel_region(tm.EMPTYING, x)) for x in (m - 2 * d, m - d, m + d, m + 2 * d)}

    def deriv(i):  # 4th-order central difference
        return (8 * (q[m + d][i] - q[m - d][i]) - (q[m + 2 * d][i] - q[m - 2 * d][i])) / (12 * d)

    _, r_m, _, _, I_m, _ = props(tm.EMPTYING, m)
    assert rel_err(r_m, deriv(1), R / M_SPHERE) <= 1e-8
    assert rel_err(I_m, deriv(2), R**2) <= 1e-8


# --------------------------------------------------------------------------------------------
# 3. offset, rotated tank: quadrature directly in body coordinates
# --------------------------------------------------------------------------------------------
def dcm_321(yaw, pitch, roll):
    def rot(axis, a):
        c, s = math.cos(a), math.sin(a)
        if axis == 1:
            return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])
        if axis == 2:
            return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])
        return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])

    return rot(1, roll) @ rot(2, pitch) @ rot(3, yaw)


R_TB_B = np.array([0.35, -1.2, 0.7])
DCM_TB = dcm_321(0.7, -0.4, 1.1)  # v_T = [TB] v_B


@pytest.mark.parametrize(
    "model,m",
    [(tm.EMPTYING, 0.25 * M_SPHERE), (tm.EMPTYING, 0.8 * M_SPHERE), (tm.CENTRIFUGAL_BURN, 0.6 * M_CYL),
     (tm.UNIFORM_BURN, 400.0), (tm.CONSTANT_DENSITY, 300.0)],
    ids=["emptying-25%", "emptying-80%", "centrifugal-60%", "uniform", "constant_density"],
)
def test_offset_rotated_tank(model, m):
    assert np.allclose(DCM_TB @ DCM_TB.T, np.eye(3), atol=1e-15)
    pts_T, w = fuel_region(model, m)
    pts_B = R_TB_B + pts_T @ DCM_TB  # p_B = r_TB_B + [TB]^T p_T, row-wise
    mass_q, com_q, inertia_q = moments(pts_B, w)
    r, r_m, _, inertia, I_m, _ = props(model, m)
    r_B = R_TB_B + DCM_TB.T @ r
    I_B = DCM_TB.T @ inertia @ DCM_TB
    assert abs(mass_q - m) <= TOL * m
    assert rel_err(r_B, com_q, R) <= TOL
    assert rel_err(I_B, inertia_q, m * R**2) <= TOL
    assert abs(I_B[0, 1]) > 1e-3 * m * R**2 or model in (tm.CONSTANT_DENSITY,)  # non-trivial
    # the mass derivatives rotate the same way (FD of the B-frame quadrature)
    d = 1e-3 * m
    q = [moments(R_TB_B + fuel_region(model, x)[0] @ DCM_TB, fuel_region(model, x)[1])
         for x in (m - 2 * d, m - d, m + d, m + 2 * d)]

    def deriv(i):
        return (8 * (q[2][i] - q[1][i]) - (q[3][i] - q[0][i])) / (12 * d)

    assert rel_err(DCM_TB.T @ r_m, deriv(1), R / m) <= 1e-8
    assert rel_err(DCM_TB.T @ I_m @ DCM_TB, deriv(2), R**2) <= 1e-8


# --------------------------------------------------------------------------------------------
# 4. edge cases
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", range(5), ids=tm.MODEL_NAMES)
def test_drained_tank(model):
    out = props(model, 0.0)
    for a in out:
        assert np.all(np.isfinite(a))
    r, _, _, inertia, _, _ = out
    assert np.all(inertia == 0.0)
    if model == tm.EMPTYING:
        assert np.allclose(r, [0.0, 0.0, -R], rtol=0, atol=1e-15)  # the last drop is at the outlet
    else:
        assert np.all(r == 0.0)
    # negative mass (integrator overshoot) is treated as drained
    for a, b in zip(props(model, -1e-6), out):
        assert np.array_equal(a, b)


def test_emptying_exactly_full():
    r, r_m, r_mm, inertia, I_m, I_mm = props(tm.EMPTYING, M_SPHERE)
    for a in (r, r_m, r_mm, inertia, I_m, I_mm):
        assert np.all(np.isfinite(a))
    assert np.allclose(r, 0.0, atol=1e-15)
    assert np.allclose(inertia, 0.4 * M_SPHERE * R**2 * np.eye(3), rtol=1e-13, atol=0)
    # r' does not vanish at exactly full (ERRATA 8): r_m -> R / m_full, the free surface shrinks to
    # the pole and the last layer taken off is at distance R from the centre of mass
    assert r_m[2] == pytest.approx(R / M_SPHERE, rel=1e-4)
    assert I_m[0, 0] == pytest.approx(0.25 * 0.0 + R**2, rel=1e-4)  # a -> 0, z_s - z_c -> R
    # above full: clamped to full
    m_full = tm.full_mass(tm.EMPTYING, PARAMS)
    for a, b in zip(props(tm.EMPTYING, 1.5 * M_SPHERE), props(tm.EMPTYING, m_full)):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("fill", (1e-15, 1e-12, 1e-9, 1e-6, 1.0 - 1e-12))
def test_emptying_near_ends_finite(fill):
    m = fill * M_SPHERE
    out = props(tm.EMPTYING, m)
    for a in out:
        assert np.all(np.isfinite(a))
    r, r_m, _, inertia, _, _ = out
    if fill < 0.5:
        # a small cap of height h: m ~ rho pi R h^2, centre of mass 2h/3 above the outlet
        h = math.sqrt(m / (RHO * math.pi * R))
        assert r[2] == pytest.approx(-R + 2.0 * h / 3.0, abs=1e-3 * h)
        assert inertia[2, 2] <= m * R**2
        assert r_m[2] > 0.0


def test_centrifugal_full_and_over_full():
    full = props(tm.CENTRIFUGAL_BURN, M_CYL)
    assert np.allclose(full[3], M_CYL * np.diag([R**2 / 4 + HH**2 / 3] * 2 + [R**2 / 2]), rtol=1e-14)
    for a, b in zip(props(tm.CENTRIFUGAL_BURN, 2.0 * M_CYL), full):
        assert np.allclose(a, b, rtol=1e-14, atol=0)


def test_cap_inversion_all_fills():
    """The closed-form cubic root solves V(h) = m / rho at every fill (relative to the fuel
    volume AND to the empty volume, so both ends are accurate)."""
    fills = np.concatenate([np.logspace(-15, -1, 29), np.linspace(0.0, 1.0, 101), 1.0 - np.logspace(-15, -1, 29)])
    for f in fills:
        x, y = tm._cap_heights(f)
        assert 0.0 <= x <= 2.0 and abs(x + y - 2.0) <= 4e-16
        # the smaller height is solved for: relative accuracy on its own side, absolute (1 ulp of
        # 1) on the other (1 - f itself is only known to that)
        fx, fy = x * x * (3.0 - x) / 4.0, y * y * (3.0 - y) / 4.0
        if f <= 0.5:
            assert abs(fx - f) <= 4e-16 * f and abs(fy - (1.0 - f)) <= 4.5e-16
        else:
            assert abs(fy - (1.0 - f)) <= 4e-16 * (1.0 - f) + 1e-300 and abs(fx - f) <= 4.5e-16


def test_full_mass_and_geometry():
    assert tm.full_mass(tm.EMPTYING, PARAMS) == pytest.approx(M_SPHERE, rel=1e-15)
    assert tm.full_mass(tm.CENTRIFUGAL_BURN, PARAMS) == pytest.approx(M_CYL, rel=1e-15)
    for model in (tm.CONSTANT_VOLUME, tm.CONSTANT_DENSITY, tm.UNIFORM_BURN):
        assert tm.full_mass(model, PARAMS) == np.inf
    assert tm.required_geometry("constant_volume") == ("radius",)
    assert tm.required_geometry("constant_density") == ("density",)
    assert tm.required_geometry("emptying") == ("radius", "density")
    assert tm.required_geometry("uniform_burn") == ("radius", "half_height")
    assert tm.required_geometry("centrifugal_burn") == ("radius", "half_height", "density")
    with pytest.raises(ValueError):
        tm.required_geometry("balloon")
    # the models read only what they declare
    names = ("radius", "half_height", "density")
    for k, name in enumerate(tm.MODEL_NAMES):
        m = 0.4 * (M_SPHERE if k == tm.EMPTYING else M_CYL if k == tm.CENTRIFUGAL_BURN else 100.0)
        ref = props(k, m)
        junk = PARAMS.copy()
        for i, g in enumerate(names):
            if g not in tm.required_geometry(name):
                junk[i] = 123.456
        junk[3] = -9.0
        for a, b in zip(props(k, m, junk), ref):
            assert np.array_equal(a, b)


def test_outputs_are_overwritten():
    """Output arrays are reused by the engine: every entry must be written, not accumulated."""
    out = [np.full(3, np.nan) for _ in range(3)] + [np.full((3, 3), np.nan) for _ in range(3)]
    for k in range(5):
        tm.fuel_properties(k, PARAMS, 10.0, *out)
        for a, b in zip(out, props(k, 10.0)):
            assert np.array_equal(a, b)


# --------------------------------------------------------------------------------------------
# 5. the seed's statements
# --------------------------------------------------------------------------------------------
MDOT, MDDOT = -2.5, 0.8  # a mass rate and its rate, for the seed's time-derivative forms


def test_seed_eqs_79_85_spheres():
    m = 250.0
    _, r_m, r_mm, inertia, I_m, _ = props(tm.CONSTANT_VOLUME, m)
    assert np.allclose(inertia, 0.4 * m * R**2 * np.eye(3), rtol=1e-15)  # eq. 79
    assert np.allclose(I_m * MDOT, 0.4 * MDOT * R**2 * np.eye(3), rtol=1e-15)  # eq. 80
    assert not r_m.any() and not r_mm.any()  # eq. 81
    _, r_m, r_mm, inertia, I_m, _ = props(tm.CONSTANT_DENSITY, m)
    Rt = (3 * m / (4 * math.pi * RHO)) ** (1 / 3)
    # eq. 82: Rdot = mdot / (4 pi R^2 rho), against a finite difference of R(m)
    Rfun = lambda x: (3 * x / (4 * math.pi * RHO)) ** (1 / 3)  # noqa: E731
    assert (Rfun(m + 1e-4) - Rfun(m - 1e-4)) / 2e-4 * MDOT == pytest.approx(
        MDOT / (4 * math.pi * Rt**2 * RHO), rel=1e-8
    )
    assert np.allclose(inertia, 0.4 * m * Rt**2 * np.eye(3), rtol=1e-14)  # eq. 83
    # eq. 84, both forms
    assert np.allclose(I_m * MDOT, 0.4 * (Rt**2 + m / (2 * math.pi * Rt * RHO)) * MDOT * np.eye(3), rtol=1e-14)
    assert np.allclose(I_m * MDOT, 2 / 3 * MDOT * Rt**2 * np.eye(3), rtol=1e-14)
    assert not r_m.any() and not r_mm.any()  # eq. 85


def test_seed_eqs_101_110_cylinders():
    m = 400.0
    _, r_m, r_mm, inertia, I_m, _ = props(tm.UNIFORM_BURN, m)
    assert np.allclose(np.diag(inertia), m * np.array([R**2 / 4 + HH**2 / 3] * 2 + [R**2 / 2]), rtol=1e-15)  # 101
    assert np.allclose(np.diag(I_m), [R**2 / 4 + HH**2 / 3] * 2 + [R**2 / 2], rtol=1e-15)  # 102
    assert not r_m.any() and not r_mm.any()  # eq. 103
    m = 0.6 * M_CYL
    r = math.sqrt(R**2 - m / (2 * math.pi * RHO * HH))  # eq. 104
    _, r_m, r_mm, inertia, I_m, _ = props(tm.CENTRIFUGAL_BURN, m)
    # eq. 105: mdot = -4 pi rho h r rdot, against a finite difference of eq. 104
    rfun = lambda x: math.sqrt(R**2 - x / (2 * math.pi * RHO * HH))  # noqa: E731
    rdot = (rfun(m + 1e-3) - rfun(m - 1e-3)) / 2e-3 * MDOT
    assert -4 * math.pi * RHO * HH * r * rdot == pytest.approx(MDOT, rel=1e-8)
    assert inertia[0, 0] == pytest.approx(m * ((R**2 + r**2) / 4 + HH**2 / 3), rel=1e-14)  # eq. 106
    assert inertia[2, 2] == pytest.approx(m * (R**2 + r**2) / 2, rel=1e-14)  # eq. 107
    assert I_m[0, 0] * MDOT == pytest.approx(MDOT * (r**2 / 2 + HH**2 / 3), rel=1e-14)  # eq. 108
    assert I_m[2, 2] * MDOT == pytest.approx(MDOT * r**2, rel=1e-14)  # eq. 109
    assert not r_m.any() and not r_mm.any()  # eq. 110


def _theta_star(m):
    """theta* of the seed (pole to free-surface circle) from the quadrature free surface."""
    return math.acos(free_surface_height(m) / R)


def _theta_rates(th, mdot, mddot):
    s, c = math.sin(th), math.cos(th)
    k = math.pi * RHO * R**3
    thd = -mdot / (k * s**3)  # eq. 90
    thdd = (-mddot / (k * s**2) - 3 * thd**2 * c) / s  # eq. 91
    return thd, thdd


def _quad_about_T(m):
    pts, w = fuel_region(tm.EMPTYING, m)
    i33 = (w * (pts[:, 0] ** 2 + pts[:, 1] ** 2)).sum()
    i11 = (w * (pts[:, 1] ** 2 + pts[:, 2] ** 2)).sum()
    return i11, i33


@pytest.mark.parametrize("fill", (0.3, 0.75))
def test_seed_emptying_tank(fill):
    """Eqs. 86-100 against quadrature and finite differences, below and above half full."""
    m = fill * M_SPHERE
    th = _theta_star(m)
    s, c = math.sin(th), math.cos(th)
    r, r_m, r_mm, _, I_m, _ = props(tm.EMPTYING, m)
    mass_q, com_q, _ = moments(*fuel_region(tm.EMPTYING, m))
    V = 2 * math.pi * R**3 / 3 * (1 + 1.5 * c - 0.5 * c**3)
    assert RHO * V == pytest.approx(mass_q, rel=1e-12)  # eqs. 86, 92 hold at every fill
    zc = math.pi * R**4 / (4 * V) * (2 * c**2 - c**4 - 1)
    assert zc == pytest.approx(com_q[2], rel=1e-12)  # eq. 87
    thd, thdd = _theta_rates(th, MDOT, MDDOT)
    K = math.pi * R**4 * RHO
    eq88 = -K / (4 * m**2) * (4 * m * thd * s**3 * c + MDOT * (2 * c**2 - c**4 - 1))
    assert eq88 == pytest.approx(r_m[2] * MDOT, rel=1e-12)  # eq. 88 holds

    B = 2 * c**2 - c**4 - 1

    def eq89(pref, sign):
        return -K * pref / m**3 * (
            4 * m * s**3 * c * (thdd * m - 2 * thd * MDOT)
            + sign * 4 * m**2 * thd**2 * s**2 * (3 * c**2 - s**2)
            + B * (m * MDDOT - 2 * MDOT**2)
        )

    r_dd = r_mm[2] * MDOT**2 + r_m[2] * MDDOT  # chain rule, r_mm proven by FD above
    assert abs(eq89(0.5, -1) - r_dd) > 1e-3 * abs(r_dd)  # eq. 89 as printed is wrong
    assert eq89(0.25, +1) == pytest.approx(r_dd, rel=1e-9)  # prefactor 1/4, + on the theta*dot^2 term

    # inertia about the sphere centre T (what eqs. 93-95 integrate)
    i11_T, i33_T = _quad_about_T(m)
    k5 = 0.4 * math.pi * RHO * R**5
    cos3 = math.cos(3 * th)
    eq93 = k5 * (2 / 5 + 0.25 * c * s**4 - (cos3 - 9 * c) / 12)
    eq93_fixed = k5 * (2 / 3 + 0.25 * c * s**4 - (cos3 - 9 * c) / 12)
    assert abs(eq93 - i33_T) > 1e-2 * i33_T  # wrong constant: 2/5 for 2/3 (off by 8/75 pi rho R^5)
    assert eq93_fixed == pytest.approx(i33_T, rel=1e-12)
    eq94 = k5 * (2 / 3 - 0.25 * c**5 + (cos3 - 9 * c) / 24 + 1.25 * c + 0.125 * c * s**4)
    eq94_fixed = k5 * (2 / 3 - 0.25 * c**5 + (cos3 - 9 * c) / 24 + 1.25 * c - 0.125 * c * s**4)
    assert abs(eq94 - i11_T) > 1e-3 * i11_T  # wrong sign of the cos sin^4 term
    assert eq94_fixed == pytest.approx(i11_T, rel=1e-12)
    # the central inertia differs from the one about T by m z_c^2 (parallel axis)
    inertia = props(tm.EMPTYING, m)[3]
    assert inertia[0, 0] == pytest.approx(i11_T - m * com_q[2] ** 2, rel=1e-12)
    assert inertia[2, 2] == pytest.approx(i33_T, rel=1e-12)

    # time derivatives, against finite differences of the quadrature about T
    d = 1e-3 * M_SPHERE
    qp2, qp1, qm1, qm2 = (_quad_about_T(m + k * d) for k in (2, 1, -1, -2))
    i11_m = (8 * (qp1[0] - qm1[0]) - (qp2[0] - qm2[0])) / (12 * d)
    i33_m = (8 * (qp1[1] - qm1[1]) - (qp2[1] - qm2[1])) / (12 * d)
    eq99 = k5 * thd * (c**2 * s**3 - 0.25 * s**5 + 0.25 * math.sin(3 * th) - 0.75 * s)
    assert eq99 == pytest.approx(i33_m * MDOT, rel=1e-8)  # eq. 99 holds
    assert I_m[2, 2] == pytest.approx(i33_m, rel=1e-8)
    sin3 = math.sin(3 * th)
    eq100 = k5 * thd * (1.25 * s * c - 1.25 * s - sin3 / 8 + 0.375 * s + 0.5 * c**2 * s**3 - s**5 / 8)
    assert abs(eq100 - i11_m * MDOT) > 1e-2 * abs(i11_m * MDOT)  # eq. 100 is wrong
    # ... and is not the derivative of the printed eq. 94 either
    th_p, th_m = _theta_star(m + d), _theta_star(m - d)
    eq94_of = lambda t: k5 * (  # noqa: E731
        2 / 3 - 0.25 * math.cos(t) ** 5 + (math.cos(3 * t) - 9 * math.cos(t)) / 24 + 1.25 * math.cos(t)
        + 0.125 * math.cos(t) * math.sin(t) ** 4
    )
    d94 = (eq94_of(th_p) - eq94_of(th_m)) / (2 * d) * MDOT
    assert abs(eq100 - d94) > 1e-2 * abs(d94)
    # the correct form: dI11(T)/dm = a^2/4 + z_s^2, a the free-surface radius
    a2, z_s = (R * s) ** 2, R * c
    assert (a2 / 4 + z_s**2) == pytest.approx(i11_m, rel=1e-8)
