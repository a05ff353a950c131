"""Modified Rodrigues parameters (Schaub & Junkins, ch. 3; seed 000 sec. 6).

Conventions: `sigma_BN` is the attitude of B relative to N and `[BN] = mrp_to_dcm(sigma_BN)`
maps N components to B components (`v_B = [BN] v_N`). Every function is a jitted plain
function on float64 arrays and returns a new array. The short set has `|sigma| <= 1`; the
shadow set (eq. 66) describes the same attitude through the other way round.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Below this value of the MRP-addition denominator the composite rotation is more than about
# 290 deg (q0 < -0.8), on its way to a full turn where numerator and denominator both vanish:
# use the DCM product there.
_ADDITION_DENOMINATOR_MIN = 0.1


@njit(cache=True)
def tilde(v):
    """[v~], the cross-product matrix: [v~] w = v x w."""
    out = np.zeros((3, 3))
    out[0, 1] = -v[2]
    out[0, 2] = v[1]
    out[1, 0] = v[2]
    out[1, 2] = -v[0]
    out[2, 0] = -v[1]
    out[2, 1] = v[0]
    return out


@njit(cache=True)
def mrp_to_dcm(sigma):
    """[BN] from sigma_BN: 1 + (8 [s~]^2 - 4 (1 - s^2) [s~]) / (1 + s^2)^2 (S&J eq. 3.153).

    Written out element by element: it runs in every right-hand side."""
    s1, s2_, s3 = sigma[0], sigma[1], sigma[2]
    s2 = s1 * s1 + s2_ * s2_ + s3 * s3
    c = 1.0 / (1.0 + s2) ** 2
    a = 8.0 * c
    b = 4.0 * (1.0 - s2) * c
    out = np.empty((3, 3))
    # [s~]^2 = s s^T - s^2 1
    out[0, 0] = 1.0 + a * (s1 * s1 - s2)
    out[1, 1] = 1.0 + a * (s2_ * s2_ - s2)
    out[2, 2] = 1.0 + a * (s3 * s3 - s2)
    out[0, 1] = a * s1 * s2_ + b * s3
    out[1, 0] = a * s1 * s2_ - b * s3
    out[0, 2] = a * s1 * s3 - b * s2_
    out[2, 0] = a * s1 * s3 + b * s2_
    out[1, 2] = a * s2_ * s3 + b * s1
    out[2, 1] = a * s2_ * s3 - b * s1
    return out


@njit(cache=True)
def _dcm_to_quaternion(C):
    """Euler parameters (b0, b1, b2, b3), b0 >= 0, by Sheppard's method (S&J sec. 3.4).

    The largest of the four squares is taken from the diagonal, so its division below is
    never by a small number: robust for every rotation, 180 deg included.
    """
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    sq = np.array([1.0 + tr, 1.0 + 2.0 * C[0, 0] - tr,
                   1.0 + 2.0 * C[1, 1] - tr, 1.0 + 2.0 * C[2, 2] - tr]) * 0.25
    k = int(np.argmax(sq))
    b = np.empty(4)
    bk = np.sqrt(sq[k])
    b[k] = bk
    # products b_i b_j from the off-diagonal terms of [C(b)]
    b0b1 = 0.25 * (C[1, 2] - C[2, 1])
    b0b2 = 0.25 * (C[2, 0] - C[0, 2])
    b0b3 = 0.25 * (C[0, 1] - C[1, 0])
    b1b2 = 0.25 * (C[0, 1] + C[1, 0])
    b2b3 = 0.25 * (C[1, 2] + C[2, 1])
    b3b1 = 0.25 * (C[2, 0] + C[0, 2])
    if k == 0:
        b[1], b[2], b[3] = b0b1 / bk, b0b2 / bk, b0b3 / bk
    elif k == 1:
        b[0], b[2], b[3] = b0b1 / bk, b1b2 / bk, b3b1 / bk
    elif k == 2:
        b[0], b[1], b[3] = b0b2 / bk, b1b2 / bk, b2b3 / bk
    else:
        b[0], b[1], b[2] = b0b3 / bk, b3b1 / bk, b2b3 / bk
    b /= np.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2 + b[3] ** 2)
    if b[0] < 0.0:  # the other sign of the same rotation: short way round
        b = -b
    return b


@njit(cache=True)
def dcm_to_mrp(C):
    """sigma with [C] = mrp_to_dcm(sigma), short set |sigma| <= 1 (sigma = eps / (1 + b0))."""
    b = _dcm_to_quaternion(C)
    return b[1:] / (1.0 + b[0])


@njit(cache=True)
def shadow(sigma):
    """The shadow set -sigma / (sigma^T sigma) (eq. 66): same attitude, undefined at 0."""
    s2 = sigma[0] ** 2 + sigma[1] ** 2 + sigma[2] ** 2
    return -sigma / s2


@njit(cache=True)
def mrp_short(sigma):
    """The set of the same attitude with |sigma| <= 1."""
    s2 = sigma[0] ** 2 + sigma[1] ** 2 + sigma[2] ** 2
    if s2 > 1.0:
        return -sigma / s2
    return sigma.copy()


@njit(cache=True, inline="always")
def short_in_place(v, o):
    """v[o:o+3] (a sigma inside a state or output vector) switched to its short set in
    place when |sigma| > 1 (eq. 66: same attitude); True when it switched."""
    s2 = v[o] * v[o] + v[o + 1] * v[o + 1] + v[o + 2] * v[o + 2]
    if s2 > 1.0:
        for a in range(3):
            v[o + a] = -v[o + a] / s2
        return True
    return False


@njit(cache=True)
def mrp_kinematics(sigma, omega):
    """sigma_dot = 1/4 [(1 - s^2) 1 + 2 [s~] + 2 s s^T] omega (S&J MRP kinematics).

    `omega` is omega_BN in B components when `sigma` is sigma_BN.
    """
    s2 = sigma[0] ** 2 + sigma[1] ** 2 + sigma[2] ** 2
    sw = sigma[0] * omega[0] + sigma[1] * omega[1] + sigma[2] * omega[2]
    out = np.empty(3)
    out[0] = (1.0 - s2) * omega[0] + 2.0 * (sigma[1] * omega[2] - sigma[2] * omega[1])
    out[1] = (1.0 - s2) * omega[1] + 2.0 * (sigma[2] * omega[0] - sigma[0] * omega[2])
    out[2] = (1.0 - s2) * omega[2] + 2.0 * (sigma[0] * omega[1] - sigma[1] * omega[0])
    out += 2.0 * sw * sigma
    return 0.25 * out


@njit(cache=True)
def mrp_relative(sigma_BN, sigma_RN):
    """sigma_BR, the short set of [BR] = [BN][RN]^T (replaces eq. 64, ERRATA 6).

    S&J's MRP addition for [FN] = [FB(s'')][BN(s')],
        s = ((1 - |s'|^2) s'' + (1 - |s''|^2) s' - 2 s'' x s') / (1 + |s'|^2 |s''|^2 - 2 s'.s''),
    with s' = sigma_NR = -sigma_RN and s'' = sigma_BN gives
        sigma_BR = ((1 - |r|^2) b - (1 - |b|^2) r + 2 b x r) / (1 + |r|^2 |b|^2 + 2 r.b)
    with b = sigma_BN, r = sigma_RN. The printed eq. 64 has +(1 - |b|^2) r, right only when
    r = 0 or |b| = 1 (it is the MRP of no product of [BN] and [RN]). With both inputs short,
    the denominator equals 2 (1 + q0) / ((1 + b0)(1 + r0)) (Euler parameters q of the
    composite, b of sigma_BN, r of sigma_RN, b0, r0 >= 0): it vanishes only when the composite
    of the two short sets is near a full turn, where the DCM product is used instead.
    """
    b = mrp_short(sigma_BN)
    r = mrp_short(sigma_RN)
    b2 = b[0] ** 2 + b[1] ** 2 + b[2] ** 2
    r2 = r[0] ** 2 + r[1] ** 2 + r[2] ** 2
    den = 1.0 + r2 * b2 + 2.0 * (r[0] * b[0] + r[1] * b[1] + r[2] * b[2])
    if den < _ADDITION_DENOMINATOR_MIN:
        return dcm_to_mrp(mrp_to_dcm(b) @ mrp_to_dcm(r).T)
    bxr = np.empty(3)
    bxr[0] = b[1] * r[2] - b[2] * r[1]
    bxr[1] = b[2] * r[0] - b[0] * r[2]
    bxr[2] = b[0] * r[1] - b[1] * r[0]
    num = (1.0 - r2) * b - (1.0 - b2) * r + 2.0 * bxr
    return mrp_short(num / den)
