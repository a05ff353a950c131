"""Compiled attitude guidance and feedback: references, tracking errors, MRP feedback law.

The numba twins of references.py and feedback.py (seed 000 sec. 6, eqs. 63-66), for the
compiled flight-software tick (compiled_tick.py). Every reference returns
(sigma_RN, omega_RN_N): the short-set MRP of R relative to N and R's inertial angular velocity
in N components, with the exact rate of references.py (see each docstring there for the
derivation). Plain njit functions on float64 arrays, cache=True; the MRP helpers are
gnc/mrp.py's (already compiled).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.gnc.mrp import dcm_to_mrp, mrp_relative, mrp_short, mrp_to_dcm, tilde
from propdyn.engine.vec import cross

REF_INERTIAL = 0
REF_SPIN = 1
REF_VELOCITY = 2
REF_NADIR = 3
REFERENCE_CODES = {"inertial": REF_INERTIAL, "spin": REF_SPIN, "velocity": REF_VELOCITY,
                   "nadir": REF_NADIR}


@njit(cache=True)
def _dcm_from_axes(e1, e3):
    """[RN] with rows e1, e2 = e3 x e1, e3 (R's axes in N components)."""
    RN = np.empty((3, 3))
    e2 = cross(e3, e1)
    for a in range(3):
        RN[0, a] = e1[a]
        RN[1, a] = e2[a]
        RN[2, a] = e3[a]
    return RN


@njit(cache=True)
def rotation_dcm(e, angle):
    """[C] of a rotation by `angle` about the unit axis e (S&J eq. 3.72):
    cos(a) 1 + (1 - cos(a)) e e^T - sin(a) [e~]."""
    c, s = np.cos(angle), np.sin(angle)
    return c * np.eye(3) + (1.0 - c) * np.outer(e, e) - s * tilde(e)


@njit(cache=True)
def constant_spin(sigma_RN0, axis_N, rate, t):
    """R spinning at `rate` about the unit N-fixed axis: [RN](t) = [R0 N][C(a, rate t)],
    omega_RN_N = rate a."""
    RN = mrp_to_dcm(sigma_RN0) @ rotation_dcm(axis_N, rate * t)
    return dcm_to_mrp(RN), rate * axis_N


@njit(cache=True)
def velocity_aligned(r_N, v_N, a_N):
    """R axis 1 along v, axis 3 along h = r x v. Exact rate for any trajectory:
    omega = -((r x a).e2 / |h|) e1 - (a.e3 / |v|) e2 + (a.e2 / |v|) e3."""
    h = cross(r_N, v_N)
    hn = np.linalg.norm(h)
    vn = np.linalg.norm(v_N)
    e1, e3 = v_N / vn, h / hn
    e2 = cross(e3, e1)
    omega = (-np.dot(cross(r_N, a_N), e2) / hn * e1
             - np.dot(a_N, e3) / vn * e2 + np.dot(a_N, e2) / vn * e3)
    return dcm_to_mrp(_dcm_from_axes(e1, e3)), omega


@njit(cache=True)
def hill_frame(r_N, v_N, a_N):
    """Hill frame [r_hat, theta_hat, h_hat]; omega = (r (a.e3) / |h|) e1 + (|h| / r^2) e3."""
    h = cross(r_N, v_N)
    hn = np.linalg.norm(h)
    rn = np.linalg.norm(r_N)
    e1, e3 = r_N / rn, h / hn
    omega = hn / rn ** 2 * e3 + rn * np.dot(a_N, e3) / hn * e1
    return dcm_to_mrp(_dcm_from_axes(e1, e3)), omega


@njit(cache=True)
def law_reference(code, sigma_RN, spin_axis_N, spin_rate, t, r_N, v_N, a_N):
    """The [control] reference (flight_software.law_reference): inertial, spin, velocity or
    nadir (the Hill frame)."""
    if code == REF_SPIN and spin_rate != 0.0:
        return constant_spin(sigma_RN, spin_axis_N, spin_rate, t)
    if code == REF_VELOCITY:
        return velocity_aligned(r_N, v_N, a_N)
    if code == REF_NADIR:
        return hill_frame(r_N, v_N, a_N)
    return mrp_short(sigma_RN), np.zeros(3)


@njit(cache=True)
def pointing_reference(along_velocity, sigma_PN, RP, r_N, v_N, a_N):
    """A burn's frame R = [RP][PN] (flight_software.pointing_reference); omega_RN = omega_PN
    since [RP] is constant."""
    if along_velocity:
        sigma_PN, omega = velocity_aligned(r_N, v_N, a_N)
    else:
        omega = np.zeros(3)
    return dcm_to_mrp(RP @ mrp_to_dcm(sigma_PN)), omega


@njit(cache=True)
def tracking_errors(sigma_BN, omega_BN_B, sigma_RN, omega_RN_N):
    """sigma_BR: short set of [BN][RN]^T (eq. 64 re-derived, ERRATA 6; eq. 66 shadow set);
    omega_BR_B = omega_BN_B - [BN] omega_RN_N (eq. 65)."""
    sigma_BR = mrp_relative(sigma_BN, sigma_RN)
    omega_BR_B = omega_BN_B - mrp_to_dcm(sigma_BN) @ omega_RN_N
    return sigma_BR, omega_BR_B


@njit(cache=True)
def mrp_feedback(sigma_BR, omega_BR_B, K, P, max_torque):
    """u_B = -K sigma_BR - [P] omega_BR_B (eq. 63), P per axis; with max_torque < inf the
    whole vector is scaled until every |u_i| <= max_torque (feedback.limit_torque)."""
    u = -K * sigma_BR - P * omega_BR_B
    factor = 1.0
    for i in range(3):
        a = abs(u[i])
        if a > max_torque:
            factor = min(factor, max_torque / a)
    if factor < 1.0:
        u = u * factor
    return u
