"""Attitude arithmetic on stored series, vectorized over samples (numpy only: the reports and
`propdyn compare` use it without loading the compiled engine). Schaub & Junkins notation:
sigma_BN is the MRP of B relative to N, [BN] maps N components to B components.
"""

from __future__ import annotations

import numpy as np


def mrp_to_quaternion(sigma: np.ndarray) -> np.ndarray:
    """(n, 3) MRPs -> (n, 4) Euler parameters (beta_0, beta_1..3); S&J eq. 3.155 inverted:
    beta_0 = (1 - s^2)/(1 + s^2), beta_i = 2 sigma_i/(1 + s^2)."""
    sigma = np.asarray(sigma, dtype=float).reshape(-1, 3)
    s2 = np.einsum("ij,ij->i", sigma, sigma)
    return np.column_stack([(1.0 - s2), 2.0 * sigma]) / (1.0 + s2)[:, None]


def mrp_to_dcm(sigma: np.ndarray) -> np.ndarray:
    """(n, 3) MRPs -> (n, 3, 3) [BN] (S&J eq. 3.154):
    [BN] = I + (8 [s~]^2 - 4 (1 - s^2) [s~]) / (1 + s^2)^2."""
    sigma = np.asarray(sigma, dtype=float).reshape(-1, 3)
    s2 = np.einsum("ij,ij->i", sigma, sigma)
    tilde = np.zeros((len(sigma), 3, 3))
    tilde[:, 0, 1], tilde[:, 0, 2], tilde[:, 1, 2] = -sigma[:, 2], sigma[:, 1], -sigma[:, 0]
    tilde -= np.transpose(tilde, (0, 2, 1))
    squared = tilde @ tilde
    scale = (1.0 + s2) ** 2
    return (np.eye(3) + (8.0 * squared - 4.0 * (1.0 - s2)[:, None, None] * tilde)
            / scale[:, None, None])


def principal_angle_deg(sigma: np.ndarray) -> np.ndarray:
    """The rotation angle of each MRP, in [0, 180] deg whichever of sigma or its shadow set
    is stored: Phi = 4 atan|sigma| (S&J eq. 3.147), folded to the short way round."""
    phi = np.degrees(4.0 * np.arctan(np.linalg.norm(np.asarray(sigma).reshape(-1, 3), axis=1)))
    return np.minimum(phi, 360.0 - phi)


def angle_between_deg(sigma_a: np.ndarray, sigma_b: np.ndarray) -> np.ndarray:
    """Angle of the rotation taking attitude b to attitude a, in [0, 180] deg, per sample.
    From the Euler parameters of q_b^-1 (x) q_a: scalar = b . a, vector = b0 a_v - a0 b_v
    - b_v x a_v; angle = 2 atan2(|vector|, |scalar|) (accurate for tiny angles too, where
    2 acos(scalar) loses half the digits). sigma and its shadow set give the same angle."""
    qa, qb = mrp_to_quaternion(sigma_a), mrp_to_quaternion(sigma_b)
    scalar = np.einsum("ij,ij->i", qa, qb)
    vector = (qb[:, :1] * qa[:, 1:] - qa[:, :1] * qb[:, 1:] - np.cross(qb[:, 1:], qa[:, 1:]))
    return np.degrees(2.0 * np.arctan2(np.linalg.norm(vector, axis=1), np.abs(scalar)))


def resample_attitude(time: np.ndarray, sigma: np.ndarray, at: np.ndarray) -> np.ndarray:
    """MRPs at the times `at` (inside [time[0], time[-1]]), interpolated on the Euler
    parameters made sign-continuous first (MRP components jump at a shadow-set switch;
    q and -q are one attitude), then normalized and turned back into MRPs |sigma| <= 1."""
    q = mrp_to_quaternion(sigma)
    flips = np.concatenate([[False], np.einsum("ij,ij->i", q[1:], q[:-1]) < 0])
    q = q * np.where(np.logical_xor.accumulate(flips), -1.0, 1.0)[:, None]
    q_at = np.column_stack([np.interp(at, time, q[:, k]) for k in range(4)])
    q_at /= np.linalg.norm(q_at, axis=1, keepdims=True)
    q_at *= np.where(q_at[:, :1] < 0, -1.0, 1.0)  # beta_0 >= 0: the short set
    return q_at[:, 1:] / (1.0 + q_at[:, :1])
