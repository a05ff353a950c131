"""Tank shape functions: fuel centre of mass and inertia as functions of the fuel mass.

The five tank models of seed 000 (sec. 7, eqs. 78-110), as pure numba functions on plain
float64 arrays.  Everything is given in the TANK frame T: origin at the tank centre, axes
k1, k2, k3; k3 is the cylinder axis, or for the emptying tank the outlet-to-pole axis (the
fuel left sits at the outlet, towards -k3, below a free-surface plane perpendicular to k3).

`fuel_properties(model, params, m, out_r, out_r_m, out_r_mm, out_I, out_I_m, out_I_mm)` fills

- `out_r` (3): fuel centre of mass Fc from T, `r_FcT_T`;
- `out_r_m`, `out_r_mm` (3): its first and second derivatives with respect to the fuel mass m;
- `out_I` (3x3): fuel inertia ABOUT THE FUEL CENTRE OF MASS Fc, in T components;
- `out_I_m`, `out_I_mm` (3x3): d/dm and d^2/dm^2 of it.

Only mass derivatives are given; the engine forms the time derivatives by the chain rule
(`r' = r_m mdot`, `r'' = r_mm mdot^2 + r_m mddot`, `I' = I_m mdot`, docs/engine.md).

`params` is a float64 row whose columns are named in formulas.TANK_GEOMETRY (radius,
half_height, density); entries a model does not use are ignored (see `required_geometry`).

Mass outside the physical range is clamped: m < 0 is treated as 0 (a drained tank: zero mass,
zero inertia, never NaN) and, for the models with a maximum (emptying, centrifugal_burn),
m > full_mass is treated as full.

Emptying tank (ERRATA 8): every formula below was re-derived, parameterised by the height h of
the fuel above the outlet (h = z_s + R, z_s the free-surface height on k3, h in [0, 2R]); the
region is the spherical cap {|x| <= R, z <= z_s}.  The seed's eqs. 86-88, 90-92 and 99 agree with
it; eq. 89 (r''), eqs. 93/94 (I33, I11 = I22) and eq. 100 (I'11) do not, and eqs. 93-95 are
about the sphere centre T, not about Fc.  The tests in tests/engine/test_tank_models.py prove
each quantity by quadrature over the fuel region and by finite differences in mass.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from propdyn.engine import formulas
from propdyn.engine.formulas import (  # noqa: F401 - the codes and names are stated there once
    CENTRIFUGAL_BURN, CONSTANT_DENSITY, CONSTANT_VOLUME, EMPTYING, TANK_DENSITY,
    TANK_HALF_HEIGHT, TANK_RADIUS, UNIFORM_BURN,
)
from propdyn.engine.formulas import TANK_MODELS as MODEL_NAMES

_sphere_full_mass = njit(cache=True)(formulas.sphere_full_mass)
_cylinder_full_mass = njit(cache=True)(formulas.cylinder_full_mass)

# Emptying tank: the centre-of-mass derivatives are singular at exactly full and exactly empty
# (the free surface vanishes; r_m ~ m^-1/2 at empty, r_mm ~ (m_full - m)^-1/2 at full and
# ~ m^-3/2 at empty; I_mm ~ (dm)^-1/2 at both ends).  All DERIVATIVE terms (r_m, r_mm, I_m,
# I_mm) are therefore evaluated with the fill fraction m/m_full clamped to
# [EMPTYING_FILL_EPS, 1 - EMPTYING_FILL_EPS]; the values r and I use the true fill.
EMPTYING_FILL_EPS = 1e-9

_GEOMETRY = formulas.TANK_REQUIRED_GEOMETRY


def required_geometry(model_name: str) -> tuple[str, ...]:
    """Which of radius / half_height / density the model reads from `params`."""
    try:
        return _GEOMETRY[model_name]
    except KeyError:
        raise ValueError(f"unknown tank model {model_name!r}; expected one of {MODEL_NAMES}") from None


@njit(cache=True)
def full_mass(model, params):
    """Largest fuel mass the model can hold [kg]; np.inf when it has no maximum."""
    radius = params[TANK_RADIUS]
    half_height = params[TANK_HALF_HEIGHT]
    density = params[TANK_DENSITY]
    if model == EMPTYING:
        return _sphere_full_mass(radius, density)
    if model == CENTRIFUGAL_BURN:  # full when the burn radius r_b is 0 (eq. 104 with r_b = 0)
        return _cylinder_full_mass(radius, half_height, density)
    return np.inf


@njit(cache=True)
def _cap_heights(f):
    """Normalised fuel height x = h/R above the outlet and empty height y = 2 - x, for a
    spherical cap holding the fraction f in [0, 1] of the sphere's volume.

    V(h) = pi h^2 (3R - h) / 3 = f 4/3 pi R^3 gives the cubic x^2 (3 - x) = 4 f (re-derived; it is
    eq. 92 with cos(theta*) = x - 1).  With x = 1 + 2 cos(phi) it becomes cos(3 phi) = 1 - 2 f;
    the root in [0, 2] is phi = pi/3 + alpha/3 with alpha = 2 atan2(sqrt f, sqrt(1 - f)), and
    x = 1 - 2 cos(pi/3 + d) = 2 sin^2(d/2) + sqrt(3) sin(d), d = alpha/3 (no cancellation as
    f -> 0).  The cap is symmetric (fill f at x <-> fill 1 - f at 2 - x), so above half full the
    smaller of the two heights is solved for, keeping both x and 2 - x accurate.  Closed form:
    valid at every fill, also below half full.
    """
    lower = f <= 0.5
    g = f if lower else 1.0 - f
    if g < 0.0:
        g = 0.0
    alpha = 2.0 * math.atan2(math.sqrt(g), math.sqrt(1.0 - g))
    d = alpha / 3.0
    s = math.sin(0.5 * d)
    small = 2.0 * s * s + math.sqrt(3.0) * math.sin(d)
    # one Newton step on x^2 (3 - x) - 4 g (derivative 3 x (2 - x) > 0 inside), safeguarded
    deriv = 3.0 * small * (2.0 - small)
    if deriv > 1e-6:
        step = (small * small * (3.0 - small) - 4.0 * g) / deriv
        cand = small - step
        if 0.0 <= cand <= 1.0:
            small = cand
    if small > 1.0:
        small = 1.0
    if lower:
        return small, 2.0 - small
    return 2.0 - small, small


@njit(cache=True)
def _zero(out_r, out_r_m, out_r_mm, out_I, out_I_m, out_I_mm):
    for i in range(3):
        out_r[i] = 0.0
        out_r_m[i] = 0.0
        out_r_mm[i] = 0.0
        for j in range(3):
            out_I[i, j] = 0.0
            out_I_m[i, j] = 0.0
            out_I_mm[i, j] = 0.0


@njit(cache=True)
def _set_diag(out, a11, a33):
    out[0, 0] = a11
    out[1, 1] = a11
    out[2, 2] = a33


@njit(cache=True)
def _emptying(R, rho, m, out_r, out_r_m, out_r_mm, out_I, out_I_m, out_I_mm):
    m_full = _sphere_full_mass(R, rho)
    f = m / m_full
    if f > 1.0:
        f = 1.0
    pi = math.pi

    # ---- values at the true fill -------------------------------------------------------
    x, y = _cap_heights(f)  # x = h/R (fuel height above the outlet), y = 2 - x
    h = x * R
    g = y * R  # 2R - h: empty height under the pole
    # centre of mass on k3 (eq. 87 re-derived in h, cancellation-free):
    #   z_c = Q/V = -3 (2R - h)^2 / (4 (3R - h));  z_c -> -R (the outlet) as m -> 0
    out_r[2] = -3.0 * g * g / (4.0 * (R + g))
    if m > 0.0:
        # about the sphere centre T (the quantity eq. 93 computes, constant corrected):
        #   I33 = rho S,  S = int (x^2 + y^2) dV = pi/30 h^3 (20 R^2 - 15 R h + 3 h^2)
        S = pi / 30.0 * h**3 * (20.0 * R * R - 15.0 * R * h + 3.0 * h * h)
        # about Fc: the k3 central second moment C = int (z - z_c)^2 dV
        #   = pi h^4 (40 R^2 - 24 R h + 3 h^2) / (240 (3R - h))   (parallel axis already applied:
        #   I11(Fc) = I11(T) - m z_c^2; eq. 94 gives I11(T) with a sign error, see the tests)
        C = pi * h**4 * (40.0 * R * R - 24.0 * R * h + 3.0 * h * h) / (240.0 * (R + g))
        _set_diag(out_I, rho * (0.5 * S + C), rho * S)

    # ---- derivatives at the clamped fill (EMPTYING_FILL_EPS, see the module constant) --------
    fd = min(max(f, EMPTYING_FILL_EPS), 1.0 - EMPTYING_FILL_EPS)
    x, y = _cap_heights(fd)
    h = x * R
    g = y * R
    a2 = h * g  # free-surface radius^2, R^2 - z_s^2
    area = pi * a2  # free-surface area A; dm/dh = rho A
    dist = h * (2.0 * R + g) / (4.0 * (R + g))  # z_s - z_c = h (4R - h) / (4 (3R - h))
    # r_m: dz_c/dm = (z_s - z_c)/m = 3 (4R - h) / (4 pi rho h (3R - h)^2)
    #   (eq. 88 agrees: it is this times mdot, written with theta*)
    r_m = 3.0 * (2.0 * R + g) / (4.0 * pi * rho * h * (R + g) ** 2)
    # r_mm = 1/(rho A m) - 2 (z_s - z_c)/m^2
    #      = -3 (h^2 - 6 R h + 6 R^2) / (2 pi^2 rho^2 h^3 (3R - h)^3 (2R - h))
    #   (re-derived; eq. 89 has prefactor 1/2 for 1/4 and the wrong sign on its theta*dot^2 term)
    r_mm = -3.0 * (h * h - 6.0 * R * h + 6.0 * R * R) / (
        2.0 * pi * pi * rho * rho * h**3 * (R + g) ** 3 * g
    )
    out_r_m[2] = r_m
    out_r_mm[2] = r_mm
    # d(z_s - z_c)/dm = 1/(rho A) - (z_s - z_c)/m = (12 R^2 - 6 R h + h^2) / (4 pi rho h (2R-h)(3R-h)^2)
    dist_m = (12.0 * R * R - 6.0 * R * h + h * h) / (4.0 * pi * rho * h * g * (R + g) ** 2)
    # I33_m: the layer taken off at the free surface is a disk of radius a: a^2/2 per unit mass
    #   (agrees with eq. 99 = this times mdot, mdot from eq. 90)
    # I11_m about Fc: a^2/4 + (z_s - z_c)^2  (the z_c-shift term cancels; re-derived, eq. 100 is
    #   wrong even as the derivative of I11 about T, which would be a^2/4 + z_s^2)
    _set_diag(out_I_m, 0.25 * a2 + dist * dist, 0.5 * a2)
    # I_mm: d(a^2)/dm = 2 (R - h) / (rho A)
    da2_m = 2.0 * (R - h) / (rho * area)
    _set_diag(out_I_mm, 0.25 * da2_m + 2.0 * dist * dist_m, 0.5 * da2_m)


@njit(cache=True)
def fuel_properties(model, params, m, out_r, out_r_m, out_r_mm, out_I, out_I_m, out_I_mm):
    """Fill the fuel centre of mass (from T) and inertia (about the fuel centre of mass), with
    their first and second mass derivatives, all in tank-frame components (module docstring)."""
    _zero(out_r, out_r_m, out_r_mm, out_I, out_I_m, out_I_mm)
    R = params[TANK_RADIUS]
    hh = params[TANK_HALF_HEIGHT]
    rho = params[TANK_DENSITY]
    if m < 0.0:
        m = 0.0

    if model == CONSTANT_VOLUME:
        # eqs. 78-81: sphere of fixed radius R filled uniformly; centre fixed at T
        k = 0.4 * R * R
        _set_diag(out_I, k * m, k * m)  # eq. 79
        _set_diag(out_I_m, k, k)  # eq. 80 (mass derivative)
        # eq. 81: r_m = r_mm = 0; I_mm = 0

    elif model == CONSTANT_DENSITY:
        # eq. 82: R^3 = 3 m / (4 pi rho), the sphere shrinks at constant density
        Rm = (3.0 * m / (4.0 * math.pi * rho)) ** (1.0 / 3.0)
        R2 = Rm * Rm
        _set_diag(out_I, 0.4 * m * R2, 0.4 * m * R2)  # eq. 83: I = 2/5 m R^2 ~ m^(5/3)
        _set_diag(out_I_m, 2.0 / 3.0 * R2, 2.0 / 3.0 * R2)  # eq. 84: I_m = 2/3 R^2 (agrees)
        if m > 0.0:
            # I_mm = 4/9 R^2 / m ~ m^(-1/3): singular at m = 0, where it is set to 0 (drained; the
            # engine needs only I_m, and I_m -> 0 continuously)
            k = 4.0 / 9.0 * R2 / m
            _set_diag(out_I_mm, k, k)
        # eq. 85: r_m = r_mm = 0

    elif model == EMPTYING:
        _emptying(R, rho, m, out_r, out_r_m, out_r_mm, out_I, out_I_m, out_I_mm)

    elif model == UNIFORM_BURN:
        # eqs. 101-103: fixed cylinder (radius R, half-height hh), density m / V
        a11 = R * R / 4.0 + hh * hh / 3.0
        a33 = R * R / 2.0
        _set_diag(out_I, m * a11, m * a33)  # eq. 101
        _set_diag(out_I_m, a11, a33)  # eq. 102 (mass derivative)

    elif model == CENTRIFUGAL_BURN:
        # eq. 104: burn radius r_b^2 = R^2 - m / (2 pi rho hh); fuel is the annulus r_b <= s <= R
        rb2 = R * R - m / (2.0 * math.pi * rho * hh)
        if rb2 < 0.0:  # m beyond full: clamp to full
            rb2 = 0.0
            m = _cylinder_full_mass(R, hh, rho)
        _set_diag(out_I, m * ((R * R + rb2) / 4.0 + hh * hh / 3.0), m * (R * R + rb2) / 2.0)  # 106-107
        # eqs. 108-109 (they agree): I11_m = r_b^2/2 + hh^2/3, I33_m = r_b^2, using d(r_b^2)/dm =
        # -1/(2 pi rho hh) (eq. 105); then I11_mm = -1/(4 pi rho hh), I33_mm = -1/(2 pi rho hh)
        _set_diag(out_I_m, rb2 / 2.0 + hh * hh / 3.0, rb2)
        k = -1.0 / (2.0 * math.pi * rho * hh)
        _set_diag(out_I_mm, 0.5 * k, k)
        # eq. 110: r_m = r_mm = 0
