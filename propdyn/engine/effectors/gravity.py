"""Central-body gravity at the spacecraft centre of mass: point mass with optional J2.

The body's pole is the inertial n3 axis. Potential per unit mass
    Phi = -mu/r [1 - J2 (R/r)^2 (3 z^2/r^2 - 1)/2],   g = -grad Phi.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from propdyn.engine.vec import tmtv

GRAVITY_NONE, GRAVITY_POINT, GRAVITY_J2 = 0, 1, 2


class GravityParams(NamedTuple):
    model: int  # GRAVITY_NONE, GRAVITY_POINT, GRAVITY_J2
    mu: float  # [m^3/s^2]
    j2: float
    r_eq: float  # [m] equatorial radius
    surface: float = 0.0  # [m] |r_BN_N| at which the run ends (surface impact); 0: none


@njit(cache=True)
def gravity_acceleration(model, mu, j2, r_eq, r_N):
    g = np.zeros(3)
    if model == GRAVITY_NONE:
        return g
    r2 = r_N @ r_N
    r = np.sqrt(r2)
    s = -mu / (r2 * r)
    for a in range(3):
        g[a] = s * r_N[a]
    if model == GRAVITY_J2:
        z2 = r_N[2] * r_N[2] / r2
        k = -1.5 * j2 * mu * r_eq * r_eq / (r2 * r2 * r)
        g[0] += k * r_N[0] * (1.0 - 5.0 * z2)
        g[1] += k * r_N[1] * (1.0 - 5.0 * z2)
        g[2] += k * r_N[2] * (3.0 - 5.0 * z2)
    return g


@njit(cache=True)
def gravity_potential(model, mu, j2, r_eq, r_N):
    if model == GRAVITY_NONE:
        return 0.0
    r2 = r_N @ r_N
    r = np.sqrt(r2)
    phi = -mu / r
    if model == GRAVITY_J2:
        phi += mu / r * j2 * (r_eq * r_eq / r2) * 0.5 * (3.0 * r_N[2] * r_N[2] / r2 - 1.0)
    return phi


@njit(cache=True, inline="always")
def at_centre_of_mass(grav, r_BN_N, BN, q, m_sc):
    """r_CN_N = r_BN_N + [NB] q / m and g(r_CN_N): gravity evaluated at C (docs/engine.md)."""
    c0, c1, c2 = tmtv(BN, q[0] / m_sc, q[1] / m_sc, q[2] / m_sc)
    r_CN_N = np.empty(3)
    r_CN_N[0], r_CN_N[1], r_CN_N[2] = r_BN_N[0] + c0, r_BN_N[1] + c1, r_BN_N[2] + c2
    return gravity_acceleration(grav.model, grav.mu, grav.j2, grav.r_eq, r_CN_N), r_CN_N


@njit(cache=True)
def potential_per_mass(grav, r_CN_N):
    return gravity_potential(grav.model, grav.mu, grav.j2, grav.r_eq, r_CN_N)
