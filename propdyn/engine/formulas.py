"""Constants and closed-form formulas stated once, in pure Python (no numba).

The scenario schema imports this module to validate input; the compiled kernels compile the
same functions with numba (effectors/tank_models.py). Nothing here may import numba.
"""

from __future__ import annotations

import math

G0 = 9.80665  # [m/s^2] standard gravity, in every Isp relation (scenario-format.md)

# tank models (seed 000 sec. 7): names in the order of their kernel codes
TANK_MODELS = ("constant_volume", "constant_density", "emptying", "uniform_burn",
               "centrifugal_burn")
CONSTANT_VOLUME, CONSTANT_DENSITY, EMPTYING, UNIFORM_BURN, CENTRIFUGAL_BURN = range(5)

# the tank geometry the kernel receives, one row per tank: these columns, in this order
TANK_GEOMETRY = ("radius", "half_height", "density")
TANK_RADIUS, TANK_HALF_HEIGHT, TANK_DENSITY = range(3)

TANK_REQUIRED_GEOMETRY = {  # which geometry each model reads
    "constant_volume": ("radius",),
    "constant_density": ("density",),
    "emptying": ("radius", "density"),
    "uniform_burn": ("radius", "half_height"),
    "centrifugal_burn": ("radius", "half_height", "density"),
}


def sphere_full_mass(radius, density):
    """[kg] a full spherical tank (emptying model): density 4/3 pi R^3."""
    return density * 4.0 / 3.0 * math.pi * radius**3


def cylinder_full_mass(radius, half_height, density):
    """[kg] a full cylindrical grain (centrifugal burn, burn radius 0, eq. 104): rho pi R^2 2 h."""
    return density * math.pi * radius**2 * 2.0 * half_height


def max_mass_flow(thrust, isp):
    """[kg/s] outflow at full throttle (eq. 27): thrust = Isp g0 |mdot|."""
    return thrust / (isp * G0)
