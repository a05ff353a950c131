"""Small 3-vector helpers for the jitted kernels (no allocation beyond the result).

They are plain compiled functions, not `inline="always"`: numba inlines such a function by
copying and typing its IR again at every call site (some 50 ms each; these have over a
hundred call sites), while a call to a compiled function is typed once per signature, and
LLVM inlines the body anyway when it links the callers. A cold `propdyn run
rocket-centrifugal` compiled 65.6 -> 43.1 s CPU (side by side) for 1.2-1.5 % more
instructions per RHS evaluation (issue 12, bench/README.md)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def cross(a, b):
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit(cache=True)
def add_skew(M, r, s, i0, j0):
    """M[i0:i0+3, j0:j0+3] += s [r~]."""
    M[i0 + 0, j0 + 1] -= s * r[2]
    M[i0 + 0, j0 + 2] += s * r[1]
    M[i0 + 1, j0 + 0] += s * r[2]
    M[i0 + 1, j0 + 2] -= s * r[0]
    M[i0 + 2, j0 + 0] -= s * r[1]
    M[i0 + 2, j0 + 1] += s * r[0]


@njit(cache=True)
def mv(A, v):
    """A v for a 3x3 matrix (numba's @ calls BLAS, far too slow at this size)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]
    return out


@njit(cache=True)
def mtv(A, v):
    """A^T v for a 3x3 matrix."""
    out = np.empty(3)
    for i in range(3):
        out[i] = A[0, i] * v[0] + A[1, i] * v[1] + A[2, i] * v[2]
    return out


@njit(cache=True)
def congruence_into(C, X, scale, out):
    """out = scale C^T X C, in place (no temporaries)."""
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for a in range(3):
                ca = C[a, i]
                if ca != 0.0:
                    acc += ca * (X[a, 0] * C[0, j] + X[a, 1] * C[1, j] + X[a, 2] * C[2, j])
            out[i, j] = scale * acc


@njit(cache=True)
def solve_dense(M, f):
    """Solve M x = f (small, dense) by Gaussian elimination with partial pivoting, on
    copies; raises on a singular system."""
    return solve_in_place(M.copy(), f.copy())


@njit(cache=True)
def solve_in_place(A, b):
    """solve_dense without the copies: A is destroyed and b becomes the solution (returned);
    for a workspace system that is rebuilt at every evaluation."""
    n = b.shape[0]
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        if big == 0.0:
            raise ZeroDivisionError("singular mass matrix")
        if p != k:
            for j in range(n):
                A[k, j], A[p, j] = A[p, j], A[k, j]
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, n):
            factor = A[i, k] / A[k, k]
            if factor != 0.0:
                for j in range(k, n):
                    A[i, j] -= factor * A[k, j]
                b[i] -= factor * b[k]
    for i in range(n - 1, -1, -1):  # back-substitution, the solution into b
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]
    return b


# ---- allocation-free forms for the hot loops: 3-vectors as tuples (kept on the stack)

@njit(cache=True)
def tcross(a0, a1, a2, b0, b1, b2):
    """a x b on scalars: no array is made."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def add3(out, o, s, v0, v1, v2):
    """out[o:o+3] += s v."""
    out[o] += s * v0
    out[o + 1] += s * v1
    out[o + 2] += s * v2


@njit(cache=True)
def put(dst, o, src):
    """dst[o:o+len(src)] = src for a 1-d src, element by element. numba compiles, for every
    slice assignment from an array, a shape check whose error path formats both shapes
    (issue 12: some 4 s of a cold compile); this loop needs none (the sizes match by
    construction wherever it is used)."""
    for i in range(len(src)):
        dst[o + i] = src[i]


@njit(cache=True)
def set3(out, o, v0, v1, v2):
    """out[o:o+3] = v, v given by its components."""
    out[o], out[o + 1], out[o + 2] = v0, v1, v2


@njit(cache=True)
def tmv(A, v0, v1, v2):
    """A v for a 3x3 array A and a vector given by its components."""
    return (A[0, 0] * v0 + A[0, 1] * v1 + A[0, 2] * v2,
            A[1, 0] * v0 + A[1, 1] * v1 + A[1, 2] * v2,
            A[2, 0] * v0 + A[2, 1] * v1 + A[2, 2] * v2)


@njit(cache=True)
def tmtv(A, v0, v1, v2):
    """A^T v."""
    return (A[0, 0] * v0 + A[1, 0] * v1 + A[2, 0] * v2,
            A[0, 1] * v0 + A[1, 1] * v1 + A[2, 1] * v2,
            A[0, 2] * v0 + A[1, 2] * v1 + A[2, 2] * v2)
