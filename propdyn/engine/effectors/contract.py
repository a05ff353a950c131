"""What effectors exchange inside one evaluation of the dynamics (docs/engine.md).

Every effector module provides, for its kind, small compiled functions with one signature
per role, reading its own parameters (`m.<kind>`), the segment and the state, and adding to
these named accumulators:

    state(t, x, m, seg, ..., data)      fills its own per-evaluation data (a NamedTuple in the
                                        workspace, allocated once per run: model.Workspace)
    mass_properties(m, data, body, mp)  rigid mass, first moment and inertia about B, rates
    coupled_terms(m, seg, data, body, system)   non-rigid terms of [A B; C D], f
    derivatives(x, m, data, sol, xdot)  its block of the state derivative
    momentum(m, data, body, mom)        momentum and kinetic energy relative to B's translation
    outputs(x, m, data, out)            its fields of the diagnostics row (layout.py)

A rigid effector only declares mass properties: `rigid_terms` turns their sums into the
coupled system's terms, once for all of them (eqs. 26/29, 55; ERRATA 3, 4, 10).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from propdyn.engine.vec import add3, add_skew, tcross, tmv


class Body(NamedTuple):
    """The hub's motion as every effector sees it."""

    omega: np.ndarray  # omega_BN_B (3,)
    BN: np.ndarray  # [BN] (3, 3)
    full: bool  # the full mass model: mass-variation terms on


# rows of MassProps.v (few arrays: every array passed to a compiled call costs a reference
# count, about 20 ns, so the sums travel as three arrays with named rows)
Q, QP, QPP, IBP_W, H, HP, MR = range(7)
M, MDOT = range(2)  # entries of MassProps.s


class MassProps(NamedTuple):
    """Sums over the spacecraft's mass, about B, body components (docs/engine.md)."""

    v: np.ndarray  # (7, 3) rows: Q first moment m r_c, QP q' (body rate), QPP q'', IBP_W
    #                I_B' omega, H relative angular momentum beyond I_B omega, HP h'
    #                (QPP, IBP_W, H, HP: rigid effectors only), MR sum of mdot_b r_b over
    #                the bodies b that lose mass (every effector with mass; the outflow's Y)
    I_B: np.ndarray  # (3, 3) inertia about B
    s: np.ndarray  # (2,) M mass, MDOT its rate


# rows of Flows.v, per nozzle j: NU the flow per unit share of [A] (throttle x full-throttle
# flow), NUDOT its rate, MU the outflow (eq. 58: sum_i A_ij nu_j), MUDOT its rate, C the
# exhaust speed Isp g0 at the present feed, CDOT its rate
NU, NUDOT, MU, MUDOT, C, CDOT = range(6)
FLOW_ROWS = 6


class Flows(NamedTuple):
    """The nozzles' flows (filled by thrusters.state), read by tanks, flow lines, pointing."""

    v: np.ndarray  # (6, n_thr) rows NU, NUDOT, MU, MUDOT, C, CDOT
    F: np.ndarray  # (n_thr, 3) thrust, body frame (filled by thrusters.coupled_terms)


class Momenta(NamedTuple):
    """Relative to B's translation: P_B = int v_rel dm, H_B = int r x v_rel dm, T_B."""

    P: np.ndarray  # (3,)
    H: np.ndarray  # (3,)
    T: np.ndarray  # (1,)


class System(NamedTuple):
    """M [a_B; omegadot] = f, body components."""

    M: np.ndarray  # (6, 6)
    f: np.ndarray  # (6,)


# The first row (and column) of the translational and of the rotational block of System.M
# and System.f, typed: a literal 0 or 3 passed to add3 or add_skew would compile each once
# per value (issue 12).
TRANS, ROT = np.int64(0), np.int64(3)


def new_mass_props() -> MassProps:
    return MassProps(np.zeros((7, 3)), np.zeros((3, 3)), np.zeros(2))


def new_momenta() -> Momenta:
    return Momenta(np.zeros(3), np.zeros(3), np.zeros(1))


def new_system() -> System:
    return System(np.zeros((6, 6)), np.zeros(6))


@njit(cache=True, inline="always")
def zero_sums(mp, system):
    """The accumulators of one evaluation, zeroed in place (they live in the workspace)."""
    mp.v[:] = 0.0
    mp.I_B[:] = 0.0
    mp.s[:] = 0.0
    system.M[:] = 0.0
    system.f[:] = 0.0


@njit(cache=True, inline="always")
def zero_momenta(mom):
    mom.P[:] = 0.0
    mom.H[:] = 0.0
    mom.T[:] = 0.0


@njit(cache=True, inline="always")
def rigid_terms(mp, body, system):
    """The rigid effectors' terms from their summed mass properties (docs/engine.md):
    A += m 1, B += -[q~], C += [q~], D += I_B,
    f_trans -= w x (w x q) [+ 2 w x q' + q''],
    f_rot   -= w x (I_B w) [+ I_B' w + h' + w x h]      (eqs. 26/29, 55; ERRATA 3, 4, 10)."""
    S, f, v = system.M, system.f, mp.v
    q = v[Q]
    w0, w1, w2 = body.omega[0], body.omega[1], body.omega[2]
    for a in range(3):
        S[a, a] += mp.s[M]
        for c in range(3):
            S[3 + a, 3 + c] += mp.I_B[a, c]
    add_skew(S, q, -1.0, TRANS, ROT)
    add_skew(S, q, 1.0, ROT, TRANS)
    u0, u1, u2 = tcross(w0, w1, w2, q[0], q[1], q[2])
    t0, t1, t2 = tcross(w0, w1, w2, u0, u1, u2)
    add3(f, TRANS, -1.0, t0, t1, t2)
    h0, h1, h2 = tmv(mp.I_B, w0, w1, w2)
    t0, t1, t2 = tcross(w0, w1, w2, h0, h1, h2)
    add3(f, ROT, -1.0, t0, t1, t2)
    if body.full:  # the mass-variation terms
        t0, t1, t2 = tcross(w0, w1, w2, v[QP, 0], v[QP, 1], v[QP, 2])
        add3(f, TRANS, -2.0, t0, t1, t2)
        add3(f, TRANS, -1.0, v[QPP, 0], v[QPP, 1], v[QPP, 2])
        add3(f, ROT, -1.0, v[IBP_W, 0] + v[HP, 0], v[IBP_W, 1] + v[HP, 1], v[IBP_W, 2] + v[HP, 2])
        t0, t1, t2 = tcross(w0, w1, w2, v[H, 0], v[H, 1], v[H, 2])
        add3(f, ROT, -1.0, t0, t1, t2)
