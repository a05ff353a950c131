"""Thruster force mapping: the thrusts F >= 0 that give a requested torque (seed 000, eqs. 67-77).

Inputs, all in body components: nozzle positions `r_NB_B` (P, 3) relative to B, unit THRUST
directions `g_B` (P, 3) (opposite the exhaust, ERRATA 1), the maximum thrust of each thruster,
and orthonormal control axes c_h (rows; default the body axes). Thruster k gives the torque
F_k d_k with d_k = r_k x g_k (eqs. 68, 72), the force F_k g_k (eq. 67).

For each control axis h the seed asks for the thrusts that produce c_h (u.c_h) about B and
nothing about the other control axes (eq. 73) with the least net force (eqs. 74-75), and sums
the axes (eq. 77). propdyn solves that problem *with* F >= 0 exactly:

    minimise |[G] F|^2  subject to  [C][D] F = [C] T,  F >= 0                  (eq. 75)

Deviations from the seed, each needed for a correct answer on an arbitrary layout:
- The seed's selection (keep the thrusters positive in the minimum-norm solution of eq. 71,
  solve eq. 76 on them, drop any that turn negative) is a heuristic: on random layouts it
  often leaves a subset that cannot produce the torque at all, or misses the least net force.
  Here eq. 75 with F >= 0 is solved by Lawson-Hanson's active-set NNLS, the torque equality
  enforced by the method of multipliers (-w^2 times the shift below converges to eq. 75's
  lambda, normalised).
- [G]^T[G] has rank <= 3, so for more than 3 thrusters eq. 76 has many solutions (e.g. two
  opposed thrusters on one line add neither force nor torque). Ties are broken towards the
  least |F|^2: a weight 1e-10 on it while the active set is found, then eq. 76 solved exactly
  on that set by a null-space method (the least |F| among its minimisers), which removes the
  weight's bias.
- Fewer than three control axes leave the torque about the other directions free.
- The per-axis problem scales with |u.c_h|, so its solution for +c_h and -c_h (1 N m) is
  computed once, at construction; mapping a request is then a sum of 3 scaled vectors.
  `method="joint"` instead solves eq. 75 once for the whole request (the least net force for
  the total torque, which the sum of eq. 77 does not reach in general), at each call.
- Saturation: when a thrust exceeds its maximum the whole vector is scaled down until none
  does. Torque and net force keep their direction and shrink together; no thruster is
  re-planned, so a request another thrust set could still meet is also scaled.
Plain numpy/scipy: it runs at the flight-software rate, outside the right-hand side
(scipy's nnls is imported where it is called: a run without [control] never loads it).
"""

from __future__ import annotations

import numpy as np

_FUEL_WEIGHT = 1e-10  # tie-break weight on |F|^2 while finding the active set (normalised)
_TORQUE_WEIGHT = 1e3  # penalty weight of the torque equality in the method of multipliers
_MULTIPLIER_ITERATIONS = 100
_TORQUE_TOL = 1e-12  # torque miss accepted from the multiplier loop (normalised, N m per N m)
_FEASIBLE_TOL = 1e-9  # a residual above this: the layout cannot give that pure torque
_RANK_TOL = 1e-12
_ROUND_OFF = 1e-12  # a thrust this small relative to the largest is zero


def _unit_rows(v, what):
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v, axis=1)
    if np.any(n == 0.0):
        raise ValueError(f"{what}: zero vector")
    return v / n[:, None]


def _layout(r_NB_B, g_B, control_axes):
    """(A, G, scale): A = [C][D] / scale with columns of at most unit norm, G = [g_k]."""
    r = np.asarray(r_NB_B, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3 or np.shape(g_B) != r.shape:
        raise ValueError("r_NB_B and g_B must both be (P, 3)")
    g = _unit_rows(g_B, "thrust direction")
    C = np.eye(3) if control_axes is None else np.atleast_2d(np.asarray(control_axes, dtype=float))
    if C.shape[1] != 3 or C.shape[0] > 3 or not np.allclose(C @ C.T, np.eye(C.shape[0]), atol=1e-12):
        raise ValueError("control_axes must be 1 to 3 orthonormal rows")
    D = np.cross(r, g).T  # eq. 72: column k is d_k
    scale = np.max(np.linalg.norm(D, axis=0))
    if not scale > 0.0:
        raise ValueError("no thruster gives any torque about B")
    return C @ D / scale, g.T, scale, C, D


def torque_directions(r_NB_B, g_B):
    """[D] (3, P): column k = r_k x g_k, the torque of thruster k per newton (eq. 72)."""
    return np.cross(np.asarray(r_NB_B, dtype=float), _unit_rows(g_B, "thrust direction")).T


def _pure_torque_possible(A, b):
    from scipy.optimize import nnls
    return nnls(A, b)[1] <= _FEASIBLE_TOL


def uncontrollable_axes(r_NB_B, g_B, control_axes=None):
    """Control axes (0, 1, 2 ...) about which the thrusters cannot give both a pure positive
    and a pure negative torque (no torque about the other control axes, F >= 0)."""
    A = _layout(r_NB_B, g_B, control_axes)[0]
    n = A.shape[0]
    return [h for h in range(n)
            if not all(_pure_torque_possible(A, s * np.eye(n)[h]) for s in (1.0, -1.0))]


def controllable_axes(r_NB_B, g_B, control_axes=None):
    """The complement of `uncontrollable_axes`."""
    n = _layout(r_NB_B, g_B, control_axes)[0].shape[0]
    bad = uncontrollable_axes(r_NB_B, g_B, control_axes)
    return [h for h in range(n) if h not in bad]


def _least_norm_minimiser(A, G, b, free):
    """Eq. 76 on the thrusters `free`: of the F with A F = b that minimise |G F|, the one of
    least |F|, by the null space of A (also when [G]^T[G] is singular). None if A F = b has
    no solution there."""
    F = np.zeros(A.shape[1])
    Af, Gf = A[:, free], G[:, free]
    Fp, Z = _least_norm_solve(Af, b)  # A and G have columns of norm <= 1: absolute ranks
    if np.linalg.norm(Af @ Fp - b) > _FEASIBLE_TOL:
        return None
    if Z.shape[1]:  # Z orthonormal and orthogonal to Fp: |Fp + Z y|^2 = |Fp|^2 + |y|^2
        Fp = Fp + Z @ _least_norm_solve(Gf @ Z, -(Gf @ Fp))[0]
    F[free] = Fp
    return F


def _least_norm_solve(M, rhs):
    """(x, Z): the least-norm least-squares solution of M x = rhs and an orthonormal basis
    of the null space of M, singular values below _RANK_TOL counting as zero."""
    U, s, Vt = np.linalg.svd(M)
    rank = int(np.sum(s > _RANK_TOL))
    x = Vt[:rank].T @ ((U[:, :rank].T @ rhs) / s[:rank])
    return x, Vt[rank:].T


def _least_net_force(A, G, b):
    """F >= 0 minimising |G F| subject to A F = b, ties to the least |F| (eq. 75)."""
    size = np.linalg.norm(b)
    if size == 0.0:
        return np.zeros(A.shape[1])
    return size * _least_net_force_unit(A, G, b / size)  # the problem scales with |b|


def _least_net_force_unit(A, G, b):
    """`_least_net_force` for |b| = 1, so that the tolerances are relative."""
    from scipy.optimize import nnls
    P = A.shape[1]
    n = A.shape[0]
    E = np.vstack([_TORQUE_WEIGHT * A, G, np.sqrt(_FUEL_WEIGHT) * np.eye(P)])
    rhs = np.zeros(E.shape[0])
    shift = np.zeros(n)
    for _ in range(_MULTIPLIER_ITERATIONS):
        rhs[:n] = _TORQUE_WEIGHT * (b + shift)
        F = nnls(E, rhs, maxiter=50 * P)[0]
        miss = b - A @ F
        if np.linalg.norm(miss) <= _TORQUE_TOL:
            break
        shift += miss
    if np.linalg.norm(miss) > _FEASIBLE_TOL:
        raise ValueError("the thrusters cannot produce the requested torque")
    return _remove_fuel_weight_bias(A, G, b, F)


def _remove_fuel_weight_bias(A, G, b, F):
    """Eq. 76 solved exactly on the thrusters firing in F. The weight can leave a few firing
    slightly where the exact answer has them off: those come out <= 0 and are dropped. F
    itself is kept if that does not lower the net force."""
    free = F > 0.0
    while free.any():
        exact = _least_norm_minimiser(A, G, b, free)
        if exact is None:
            break
        off = free & (exact <= _ROUND_OFF * np.max(exact))
        if not off.any():
            if np.linalg.norm(G @ exact) <= np.linalg.norm(G @ F) + _TORQUE_TOL:
                return exact
            break
        if exact.min() >= -_ROUND_OFF * np.max(exact):  # only round-off below zero
            exact[off] = 0.0
            if np.linalg.norm(A @ exact - b) <= _TORQUE_TOL and \
                    np.linalg.norm(G @ exact) <= np.linalg.norm(G @ F) + _TORQUE_TOL:
                return exact
        free &= ~off
    return F


class ThrusterForceMapping:
    """Maps a torque request L_r (body components) to thrusts F (P,) in newtons.

    `unit_thrust[h, 0]` / `unit_thrust[h, 1]`: the thrusts giving +1 / -1 N m about control
    axis h (eq. 73 with u.c_h = +-1). Raises ValueError, naming the axes, when the layout
    cannot give a pure torque of both signs about every control axis.
    """

    def __init__(self, r_NB_B, g_B, max_thrust, control_axes=None, method="per_axis"):
        self.A, self.G, self._scale, self.control_axes, self.D = _layout(r_NB_B, g_B, control_axes)
        P = self.A.shape[1]
        self.max_thrust = np.broadcast_to(np.asarray(max_thrust, dtype=float), (P,)).copy()
        if np.any(self.max_thrust <= 0.0):
            raise ValueError("max_thrust must be positive")
        if method not in ("per_axis", "joint"):
            raise ValueError("method is 'per_axis' (eqs. 69-77) or 'joint'")
        self.method = method
        bad = uncontrollable_axes(r_NB_B, g_B, control_axes)
        if bad:
            raise ValueError(f"the thrusters cannot give both positive and negative torque "
                             f"about control axis {', '.join(map(str, bad))}")
        n = self.A.shape[0]
        self.unit_thrust = np.empty((n, 2, P))
        for h in range(n):
            for j, sign in enumerate((1.0, -1.0)):
                self.unit_thrust[h, j] = _least_net_force(self.A, self.G, sign * np.eye(n)[h]) / self._scale

    def thrust_unlimited(self, L_r_B, out=None):
        """Thrusts for the request without the thrust limits (eq. 77, or the joint problem)."""
        u = self.control_axes @ np.asarray(L_r_B, dtype=float)  # u.c_h
        if self.method == "joint":
            F = _least_net_force(self.A, self.G, u) / self._scale
            if out is None:
                return F
            out[:] = F
            return out
        F = np.zeros(self.A.shape[1]) if out is None else out
        F[:] = 0.0
        for h, uh in enumerate(u):
            if uh != 0.0:
                F += abs(uh) * self.unit_thrust[h, 0 if uh > 0.0 else 1]
        return F

    def saturate(self, F):
        """Scale F down (in place) until no thrust exceeds its maximum; returns the factor."""
        over = F > self.max_thrust
        if not over.any():
            return 1.0
        factor = float(np.min(self.max_thrust[over] / F[over]))
        F *= factor
        return factor

    def thrust(self, L_r_B, out=None):
        """Thrusts F >= 0 for the request, saturated (`saturate`)."""
        F = self.thrust_unlimited(L_r_B, out)
        self.saturate(F)
        return F

    __call__ = thrust

    def torque(self, F):
        """Torque about B, body components: [D] F."""
        return self.D @ F

    def net_force(self, F):
        """Net thrust force, body components: [G] F (eqs. 74, 77)."""
        return self.G @ F
