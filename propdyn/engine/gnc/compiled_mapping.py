"""Compiled thruster force mapping (seed 000, eqs. 67-77): the numba twin of force_mapping.py.

What lives here (plain njit functions on float arrays, cache=True):
- `nnls`: Lawson-Hanson active-set non-negative least squares (the algorithm behind
  scipy.optimize.nnls), so the mapping needs no Python at run time.
- `least_net_force`: eq. 75 with F >= 0 exactly, by the same method as
  force_mapping._least_net_force (NNLS + method of multipliers on the torque equality, then
  eq. 76 on the firing set by a null-space solve), restricted to the thrusters whose
  `available` flag is set: a thruster a burn has taken over is re-planned out, the remaining
  ones give the torque (issue 11).
- `plan_unit_thrusts`: the per-axis solutions for +-1 N m (eq. 73), once per availability mask.
- `map_torque`: a request -> F (eq. 77 sum), then the thrust limit, either as today (the whole
  vector scaled, SATURATE_SCALE, the reference behaviour) or by TORQUE_PRIORITY: when the
  per-axis sum exceeds a limit, the thrusts minimising the torque error inside the limits,
      minimise |[D] F - u|^2 + eps s^2 (|[G] F|^2 + |F|^2)  s.t.  0 <= F <= F_max,
  solved exactly (primal active-set method for a strictly convex box-constrained QP,
  `box_qp`); eps = 1e-10 only breaks ties towards the least net force and thrust. Unsaturated
  requests are mapped exactly as today in both modes.
Conventions as in force_mapping.py: r_B (P, 3) nozzle positions about the mapping point,
g_B (P, 3) unit THRUST directions (ERRATA 1), [D] = [r_k x g_k] (3, P) (eq. 72), [G] = [g_k]
(3, P) (eq. 67); control axes are the body axes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.vec import put

# same constants as force_mapping.py (the reference), so both solve the same problem
FUEL_WEIGHT = 1e-10
TORQUE_WEIGHT = 1e3
MULTIPLIER_ITERATIONS = 100
TORQUE_TOL = 1e-12
FEASIBLE_TOL = 1e-9
RANK_TOL = 1e-12
ROUND_OFF = 1e-12

SATURATE_SCALE = 0  # today's behaviour: scale the whole thrust vector into the limits
TORQUE_PRIORITY = 1  # least torque error inside the limits (box QP)
QP_TIE_WEIGHT = 1e-10  # eps above, relative to the largest torque arm squared


@njit(cache=True)
def nnls(A, b, maxiter):
    """x >= 0 minimising |A x - b| (Lawson & Hanson 1974, ch. 23, as scipy's nnls): a
    variable enters while its gradient w_j = (A^T (b - A x))_j is positive (no threshold:
    the fuel-weight ties of eq. 75 are decided by gradients of order 1e-10), unless its
    tentative value comes out <= 0 (round-off gradient: rejected until x changes).
    Returns (x, |A x - b|)."""
    m, n = A.shape
    x = np.zeros(n)
    passive = np.zeros(n, dtype=np.bool_)
    rejected = np.zeros(n, dtype=np.bool_)
    w = A.T @ b
    it = 0
    while it < maxiter:
        j, wmax = -1, 0.0
        for k in range(n):
            if not passive[k] and not rejected[k] and w[k] > wmax:
                j, wmax = k, w[k]
        if j < 0:
            break
        passive[j] = True
        first = True
        while True:
            it += 1
            idx = np.nonzero(passive)[0]
            s = np.zeros(n)
            s_idx = np.linalg.lstsq(np.ascontiguousarray(A[:, idx]), b)[0]
            for k in range(len(idx)):
                s[idx[k]] = s_idx[k]
            if first and s[j] <= 0.0:
                break
            first = False
            if np.all(s[idx] > 0.0) or it >= maxiter:
                break
            alpha = np.inf
            for k in idx:
                if s[k] <= 0.0:
                    alpha = min(alpha, x[k] / (x[k] - s[k]))
            x = x + alpha * (s - x)
            for k in idx:
                if x[k] <= 0.0 or (s[k] <= 0.0 and x[k] <= 1e-300):
                    passive[k] = False
                    x[k] = 0.0
        if first:  # j would enter at <= 0: the gradient was round-off
            passive[j] = False
            rejected[j] = True
            continue
        x = s
        rejected[:] = False
        w = A.T @ (b - A @ x)
    return x, np.linalg.norm(A @ x - b)


@njit(cache=True)
def _least_norm_solve(M, rhs):
    """(x, Z): least-norm least-squares solution of M x = rhs, orthonormal null-space basis."""
    U, s, Vt = np.linalg.svd(M)
    rank = 0
    for v in s:
        if v > RANK_TOL:
            rank += 1
    # x = Vt[:rank].T ((U[:, :rank].T rhs) / s[:rank]), with whole (Fortran-ordered) U.T and
    # Vt.T: numba warns of a strided operand of `@` on the console at compile time
    c = np.zeros(Vt.shape[0])
    c[:rank] = (U.T @ rhs)[:rank] / s[:rank]
    x = Vt.T @ c  # (the null space's rows meet zeros)
    return x, np.ascontiguousarray(Vt[rank:].T)


@njit(cache=True)
def _least_norm_minimiser(A, G, b, free):
    """Eq. 76 on the thrusters `free`: of the F with A F = b minimising |G F| the least |F|.
    Returns (F, ok); ok False when A F = b has no solution on that set."""
    F = np.zeros(A.shape[1])
    idx = np.nonzero(free)[0]
    Af = np.ascontiguousarray(A[:, idx])
    Gf = np.ascontiguousarray(G[:, idx])
    Fp, Z = _least_norm_solve(Af, b)
    if np.linalg.norm(Af @ Fp - b) > FEASIBLE_TOL:
        return F, False
    if Z.shape[1] > 0:
        Fp = Fp + Z @ _least_norm_solve(np.ascontiguousarray(Gf @ Z), -(Gf @ Fp))[0]
    for k in range(len(idx)):
        F[idx[k]] = Fp[k]
    return F, True


@njit(cache=True)
def _remove_fuel_weight_bias(A, G, b, F):
    """force_mapping._remove_fuel_weight_bias: eq. 76 exactly on the firing set."""
    free = F > 0.0
    while free.any():
        exact, ok = _least_norm_minimiser(A, G, b, free)
        if not ok:
            break
        top = np.max(exact)
        off = free & (exact <= ROUND_OFF * top)
        if not off.any():
            if np.linalg.norm(G @ exact) <= np.linalg.norm(G @ F) + TORQUE_TOL:
                return exact
            break
        if exact.min() >= -ROUND_OFF * top:
            exact[off] = 0.0
            if (np.linalg.norm(A @ exact - b) <= TORQUE_TOL
                    and np.linalg.norm(G @ exact) <= np.linalg.norm(G @ F) + TORQUE_TOL):
                return exact
        free &= ~off
    return F


@njit(cache=True, inline="always")
def least_net_force_unit(A, G, b, available):
    """F >= 0 (zero where not available) minimising |G F| with A F = b, |b| = 1, ties to the
    least |F| (eq. 75). Returns (F, feasible)."""
    n, P = A.shape
    idx = np.nonzero(available)[0]
    q = len(idx)
    F = np.zeros(P)
    if q == 0:
        return F, False
    E = np.zeros((n + 3 + q, q))
    for k in range(q):
        for i in range(n):
            E[i, k] = TORQUE_WEIGHT * A[i, idx[k]]
        for i in range(3):
            E[n + i, k] = G[i, idx[k]]
        E[n + 3 + k, k] = np.sqrt(FUEL_WEIGHT)
    rhs = np.zeros(n + 3 + q)
    shift = np.zeros(n)
    Fq = np.zeros(q)
    Aq = np.ascontiguousarray(A[:, idx])
    miss = b.copy()
    for _ in range(MULTIPLIER_ITERATIONS):
        for i in range(n):
            rhs[i] = TORQUE_WEIGHT * (b[i] + shift[i])
        Fq = nnls(E, rhs, 50 * q)[0]
        miss = b - Aq @ Fq
        if np.linalg.norm(miss) <= TORQUE_TOL:
            break
        shift += miss
    if np.linalg.norm(miss) > FEASIBLE_TOL:
        return F, False
    Gq = np.ascontiguousarray(G[:, idx])
    Fq = _remove_fuel_weight_bias(Aq, Gq, b, Fq)
    Fq = _least_thrust_among_minimisers(Aq, Gq, b, Fq)
    for k in range(q):
        F[idx[k]] = Fq[k]
    return F, True


@njit(cache=True, inline="always")
def _least_thrust_among_minimisers(A, G, b, F):
    """Eq. 75's tie-break made exact: of the F >= 0 with A F = b and the optimal net force
    [G] F (unique: |y|^2 is strictly convex in y = [G] F), the least |F|:
        minimise |F|^2  s.t.  [A; G] F = [b; [G] F*],  F >= 0,
    by NNLS and the method of multipliers (weight 1 on |F|, so no gradient of order 1e-10
    decides it, unlike the fuel weight of stage 1 whose ties NNLS leaves to round-off).
    Returns F* unchanged if that does not converge."""
    n, q = A.shape
    M = np.zeros((n + 3, q))
    for k in range(q):
        for i in range(n):
            M[i, k] = A[i, k]
        for i in range(3):
            M[n + i, k] = G[i, k]
    c = np.zeros(n + 3)
    put(c, 0, b)
    put(c, n, G @ F)
    E = np.zeros((n + 3 + q, q))
    for k in range(q):
        for i in range(n + 3):
            E[i, k] = TORQUE_WEIGHT * M[i, k]
        E[n + 3 + k, k] = 1.0
    rhs = np.zeros(n + 3 + q)
    shift = np.zeros(n + 3)
    for _ in range(MULTIPLIER_ITERATIONS):
        for i in range(n + 3):
            rhs[i] = TORQUE_WEIGHT * (c[i] + shift[i])
        X = nnls(E, rhs, 50 * q)[0]
        miss = c - M @ X
        if np.linalg.norm(miss) <= TORQUE_TOL:
            if X @ X <= F @ F + TORQUE_TOL:
                return X
            return F
        shift += miss
    return F


@njit(cache=True)
def plan_unit_thrusts(D, G, available, unit_thrust, feasible):
    """Fill unit_thrust[h, j] (3, 2, P): thrusts giving +1 (j = 0) / -1 (j = 1) N m about body
    axis h and nothing about the others (eq. 73 as eq. 75) with the available thrusters;
    feasible[h, j] False where they cannot. Normalised as force_mapping._layout does."""
    scale = 0.0
    for k in range(D.shape[1]):
        scale = max(scale, np.sqrt(D[0, k] ** 2 + D[1, k] ** 2 + D[2, k] ** 2))
    A = np.ascontiguousarray(D / scale)
    for h in range(3):
        for j in range(2):
            b = np.zeros(3)
            b[h] = 1.0 if j == 0 else -1.0
            F, ok = least_net_force_unit(A, G, b, available)
            for k in range(len(F)):
                unit_thrust[h, j, k] = F[k] / scale
            feasible[h, j] = ok


@njit(cache=True)
def _accumulate(u_B, unit_thrust, feasible, out):
    """out += eq. 77's sum_h |u_h| F_unit(h, sign u_h). False if an axis/sign the request needs
    is infeasible with the current plan (its share is then missing from out)."""
    ok = True
    for h in range(3):
        uh = u_B[h]
        if uh != 0.0:
            j = 0 if uh > 0.0 else 1
            if not feasible[h, j]:
                ok = False
                continue
            out += abs(uh) * unit_thrust[h, j]
    return ok


@njit(cache=True)
def scale_into_limits(F, max_thrust):
    """force_mapping.saturate: scale F (in place) until no thrust exceeds its maximum."""
    factor = 1.0
    for k in range(len(F)):
        if F[k] > max_thrust[k]:
            factor = min(factor, max_thrust[k] / F[k])
    if factor < 1.0:
        F *= factor
    return factor


@njit(cache=True, inline="always")
def box_qp(Q, c, upper, x0, max_iter):
    """x minimising 1/2 x^T Q x + c^T x subject to 0 <= x <= upper, Q positive definite.

    Primal active-set method (Nocedal & Wright, alg. 16.3) with bounds as the constraints;
    start from x0 clipped into the box. Returns (x, converged)."""
    n = len(c)
    x = np.minimum(np.maximum(x0, 0.0), upper)
    state = np.zeros(n, dtype=np.int64)  # 0 free, -1 held at 0, +1 held at upper
    for k in range(n):
        if x[k] <= 0.0:
            state[k] = -1
        elif x[k] >= upper[k]:
            state[k] = 1
    tol = 1e-12 * (np.max(np.abs(c)) + np.max(np.abs(np.diag(Q))) * np.max(upper))
    for _ in range(max_iter):
        idx = np.nonzero(state == 0)[0]
        p = np.zeros(n)
        if len(idx):
            grad = Q @ x + c
            Qf = np.ascontiguousarray(Q[idx][:, idx])
            p_idx = np.linalg.solve(Qf, -grad[idx])  # minimiser on the working set
            for k in range(len(idx)):
                p[idx[k]] = p_idx[k]
        alpha, block = 1.0, -1
        for k in idx:
            if p[k] < 0.0:
                a = -x[k] / p[k]
                if a < alpha:
                    alpha, block = a, k
            elif p[k] > 0.0:
                a = (upper[k] - x[k]) / p[k]
                if a < alpha:
                    alpha, block = a, k
        x = x + alpha * p
        if block >= 0:  # a bound blocks the step: hold it
            x[block] = 0.0 if p[block] < 0.0 else upper[block]
            state[block] = -1 if p[block] < 0.0 else 1
            continue
        # x minimises on the working set: KKT, the held bounds' multipliers must be >= 0
        grad = Q @ x + c
        worst, wk = -tol, -1
        for k in range(n):
            lam = grad[k] if state[k] == -1 else (-grad[k] if state[k] == 1 else 0.0)
            if lam < worst:
                worst, wk = lam, k
        if wk < 0:
            return x, True
        state[wk] = 0  # release the most violated bound
    return x, False


@njit(cache=True, inline="always")
def torque_priority_thrust(u_B, D, G, max_thrust, available, x0):
    """minimise |[D] F - u|^2 + eps s^2 (|[G] F|^2 + |F|^2), 0 <= F <= F_max, F = 0 where not
    available (s: the largest torque arm |d_k|, so eps is relative)."""
    P = D.shape[1]
    s2 = 0.0
    for k in range(P):
        s2 = max(s2, D[0, k] ** 2 + D[1, k] ** 2 + D[2, k] ** 2)
    w = QP_TIE_WEIGHT * s2
    Q = D.T @ D + w * (G.T @ G + np.eye(P))
    c = -(D.T @ u_B)
    upper = np.where(available, max_thrust, 0.0)
    F, _ = box_qp(Q, c, upper, x0, 20 * P + 20)
    return F


@njit(cache=True, inline="always")
def map_torque(u_B, D, G, max_thrust, available, unit_thrust, feasible, mode, out):
    """Thrusts F (out, newtons) for the torque request u_B: eq. 77 with the plan for the
    current availability, then the thrust limits (SATURATE_SCALE or TORQUE_PRIORITY). A
    request the plan cannot give as a pure torque (an axis lost with a thruster) goes to the
    torque-priority solve in both modes. Returns (factor, over): the scale factor (1:
    unsaturated; NaN when solved by the box QP) and whether eq. 77's thrusts exceeded a
    limit (the "thrust" saturation the flight software counts)."""
    out[:] = 0.0
    ok = _accumulate(u_B, unit_thrust, feasible, out)
    over = False
    for k in range(len(out)):
        if out[k] > max_thrust[k]:
            over = True
    if ok and not over:
        return 1.0, False
    if ok and mode == SATURATE_SCALE:
        return scale_into_limits(out, max_thrust), True
    put(out, 0, torque_priority_thrust(u_B, D, G, max_thrust, available, out))
    return np.nan, over
