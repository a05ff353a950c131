"""Internal flow from the tanks to the nozzles (ERRATA 10).

Propellant leaving tank i for nozzle j is carried along the straight segment from each of
its sources (the tank's rigid fuel centre of mass Fc_i, and each pendulum draining with it)
to the nozzle exit N_j. With a steady mass flow mu along it, the segment holds linear
momentum mu (r_Nj - r_src) and angular momentum about B mu r_src x r_Nj, whatever the speed
along it (massless line). Without that term the attitude motion would depend on where B is.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.effectors.contract import NU, NUDOT, ROT
from propdyn.engine.vec import add3, tcross


@njit(cache=True)
def _line(share, mu_ij, mudot_ij, r_src, rp_src, rN, a, b, momentum):
    """One line carrying `share` of mu_ij. Coupled-system sums (momentum False): a += h,
    b += h' with h = share mu_ij r x r_N. Momentum (True): a += share mu_ij (r_N - r),
    b += h."""
    m_ = share * mu_ij
    c0, c1, c2 = tcross(r_src[0], r_src[1], r_src[2], rN[0], rN[1], rN[2])
    if momentum:
        for k in range(3):
            a[k] += m_ * (rN[k] - r_src[k])
        b[0] += m_ * c0
        b[1] += m_ * c1
        b[2] += m_ * c2
        return
    md = share * mudot_ij
    d0, d1, d2 = tcross(rp_src[0], rp_src[1], rp_src[2], rN[0], rN[1], rN[2])
    a[0] += m_ * c0
    a[1] += m_ * c1
    a[2] += m_ * c2
    b[0] += md * c0 + m_ * d0
    b[1] += md * c1 + m_ * d1
    b[2] += md * c2 + m_ * d2


@njit(cache=True, inline="always")
def _all_lines(tk, pend, thr, A, fl, td, pd, a, b, momentum):
    for j in range(thr.n):
        rN = thr.r_NB_B[j]
        for i in range(tk.n):
            mu_ij = A[i, j] * fl.v[NU, j]
            mudot_ij = A[i, j] * fl.v[NUDOT, j]
            if mu_ij == 0.0 and mudot_ij == 0.0:
                continue
            _line(tk.rigid_share[i], mu_ij, mudot_ij, td.r[0, i], td.r[1, i], rN, a, b, momentum)
            for k in range(pend.n):
                if pend.tank[k] == i:
                    _line(pend.share[k], mu_ij, mudot_ij, pd.r[k], pd.rp[k], rN, a, b,
                          momentum)


@njit(cache=True, inline="always")
def coupled_terms(tk, pend, thr, A, fl, td, pd, body, system):
    """f_rot -= h' + omega x h of the lines (the contract's terms for their angular momentum;
    full mass model only)."""
    if not body.full:
        return
    h = np.zeros(3)
    hp = np.zeros(3)
    _all_lines(tk, pend, thr, A, fl, td, pd, h, hp, np.bool_(False))  # (np.bool_: one compile)
    w0, w1, w2 = body.omega[0], body.omega[1], body.omega[2]
    add3(system.f, ROT, -1.0, hp[0], hp[1], hp[2])
    t0, t1, t2 = tcross(w0, w1, w2, h[0], h[1], h[2])
    add3(system.f, ROT, -1.0, t0, t1, t2)


@njit(cache=True)
def momentum(tk, pend, thr, A, fl, td, pd, mom):
    _all_lines(tk, pend, thr, A, fl, td, pd, mom.P, mom.H, np.bool_(True))
