"""Reference frames R for the attitude feedback law (seed 000 sec. 6).

Every function returns `(sigma_RN, omega_RN_N)`: the short-set MRP of R relative to N and R's
inertial angular velocity in **N components**. The feedback law needs omega_RN in B
components (eq. 65); the caller rotates it with its own [BN]
(`feedback.tracking_errors` does both eqs. 64 and 65).

The orbit-following frames take the inertial position, velocity and acceleration of the point
they follow; their angular velocity is exact for any trajectory when the true inertial
acceleration is given (gravity plus whatever else acts), see each function.
Plain numpy, run at the flight-software rate (`velocity_frame` is compiled).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.gnc.mrp import dcm_to_mrp, mrp_short, mrp_to_dcm, tilde


def _unit(v, what):
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if not n > 0.0:
        raise ValueError(f"{what} must be a non-zero vector")
    return v / n


def _dcm_from_axes(e1, e3):
    """[RN] whose rows are R's axes in N components: e1, e2 = e3 x e1, e3."""
    return np.array([e1, np.cross(e3, e1), e3])


def rotation_dcm(axis, angle):
    """[C] of a rotation by `angle` about unit `axis` (principal rotation, S&J eq. 3.72)."""
    e = _unit(axis, "rotation axis")
    return (np.cos(angle) * np.eye(3) + (1.0 - np.cos(angle)) * np.outer(e, e)
            - np.sin(angle) * tilde(e))


def inertial_hold(sigma_RN):
    """R fixed in N at `sigma_RN`."""
    return mrp_short(np.asarray(sigma_RN, dtype=float)), np.zeros(3)


def constant_spin(sigma_RN0, spin_axis_N, rate, t):
    """R spinning at `rate` [rad/s] about the N-fixed `spin_axis_N`, R = R0 at t = 0.

    [RN](t) = [R0 N] [C(a, rate t)]: the rotation about a is applied first, in N, so the
    axis keeps its direction in N and omega_RN_N = rate a.
    """
    a = _unit(spin_axis_N, "spin axis")
    RN = mrp_to_dcm(np.asarray(sigma_RN0, dtype=float)) @ rotation_dcm(a, rate * t)
    return dcm_to_mrp(RN), rate * a


def fixed_direction(direction_N, secondary_N=None):
    """R axis 1 along `direction_N`, axis 3 as close as possible to `secondary_N`.

    The default secondary is N3, or N1 when the direction is within about 25 deg of N3, so
    the frame is always well defined. omega_RN = 0.
    """
    e1 = _unit(direction_N, "direction_N")
    if secondary_N is None:
        secondary_N = (0.0, 0.0, 1.0) if abs(e1[2]) < 0.9 else (1.0, 0.0, 0.0)
    s = np.asarray(secondary_N, dtype=float)
    e3 = _unit(s - np.dot(s, e1) * e1, "secondary_N off direction_N")
    return dcm_to_mrp(_dcm_from_axes(e1, e3)), np.zeros(3)


def _orbit_normal(r_N, v_N):
    h = np.cross(r_N, v_N)
    hn = np.linalg.norm(h)
    if not hn > 0.0:
        raise ValueError("position and velocity are parallel: no orbit plane")
    return h, hn


def velocity_aligned(r_N, v_N, a_N):
    """R axis 1 along the inertial velocity, axis 3 along the orbit normal h = r x v.

    With e1 = v/|v| and e3 = h/|h|, differentiating the axes gives (any trajectory)
        omega = -((r x a).e2 / |h|) e1 - (a.e3 / |v|) e2 + (a.e2 / |v|) e3.
    For two-body gravity (a = -mu r / r^3) this is mu |h| / (r^3 v^2) about e3, which equals
    the orbit rate |h|/r^2 only on a circular orbit: the velocity turns more slowly than
    the radius at periapsis and faster at apoapsis, so `a_N` is required.
    """
    r_N, v_N, a_N = (np.asarray(x, dtype=float) for x in (r_N, v_N, a_N))
    _orbit_normal(r_N, v_N)  # a clear error for a degenerate orbit
    RN, omega = velocity_frame(r_N, v_N, a_N)
    return dcm_to_mrp(RN), omega


@njit(cache=True)
def velocity_frame(r_N, v_N, a_N):
    """([RN], omega_RN_N) of `velocity_aligned` (compiled: the slaved attitude of a burn
    pointed along the velocity evaluates it inside the right-hand side)."""
    h = np.cross(r_N, v_N)
    hn = np.sqrt(h @ h)
    vn = np.sqrt(v_N @ v_N)
    e1, e3 = v_N / vn, h / hn
    e2 = np.cross(e3, e1)
    omega = (-(np.cross(r_N, a_N) @ e2) / hn * e1 - (a_N @ e3) / vn * e2
             + (a_N @ e2) / vn * e3)
    RN = np.empty((3, 3))
    for a in range(3):
        RN[0, a], RN[1, a], RN[2, a] = e1[a], e2[a], e3[a]
    return RN, omega


def hill_frame(r_N, v_N, a_N=None):
    """The Hill (LVLH) frame [r_hat, theta_hat, h_hat]: axis 1 radial outward (zenith, so a
    body's -1 axis pointing nadir tracks it), axis 3 along the orbit normal h = r x v.

    omega = (r (a.e3) / |h|) e1 + (|h| / r^2) e3 (any trajectory). Without `a_N` the first
    term is dropped: exact whenever the acceleration lies in the orbit plane (two-body
    gravity, in-plane thrust, drag), an approximation under out-of-plane forces.
    """
    r_N, v_N = np.asarray(r_N, dtype=float), np.asarray(v_N, dtype=float)
    h, hn = _orbit_normal(r_N, v_N)
    rn = np.linalg.norm(r_N)
    e1, e3 = r_N / rn, h / hn
    omega = hn / rn**2 * e3
    if a_N is not None:
        omega = omega + rn * np.dot(np.asarray(a_N, dtype=float), e3) / hn * e1
    return dcm_to_mrp(_dcm_from_axes(e1, e3)), omega
