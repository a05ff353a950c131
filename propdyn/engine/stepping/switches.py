"""Changes of coordinates between two steps: when and where they are applied.

Both change the coordinates, not the physics, and are applied after an accepted step (the
compiled loops), at a segment's end (simulate) or when scipy's stepper stops for them:
- the MRP shadow set (eq. 66): sigma_BN past |sigma| = 1 is replaced by -sigma / |sigma|^2,
  the same attitude (`gnc/mrp.short_in_place`); a sample row reports the short set too;
- the pendulum frame (seed 002 eqs. 73-74): past |theta| = limit the frame is re-based on
  the rod (`effectors/pendulums.frame_switch`), written into `seg.pend_P_B`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import overload

from propdyn.engine.effectors.hub import O, X
from propdyn.engine.effectors.pendulums import SWITCH_THETA, Y, frame_switch
from propdyn.engine.gnc.mrp import short_in_place
from propdyn.engine.model import present_in
from propdyn.engine.vec import put

PENDULUM_SWITCH_LIMIT = SWITCH_THETA  # seed 002: switch the pendulum frame past |theta| = pi/4


@njit(cache=True)
def shadow_if_long(x):
    """Switch sigma_BN to its shadow set when |sigma| > 1 (eq. 66): same attitude."""
    return short_in_place(x, X.sigma_BN)


@njit(cache=True)
def short_attitude(row):
    """A sample reports sigma_BN on the short set (eq. 66)."""
    short_in_place(row, O.sigma_BN)


@njit(cache=True)
def switch_frames(y, n_pend, i_pend, length, pend_P_B, limit):
    """Seed 002 eqs. 73-74: past |theta| = limit, re-base the pendulum frame on the rod
    (written into pend_P_B, the segment's); l and l' are unchanged, the angles restart at
    0. `n_pend`, `i_pend`, `length`: m.pendulums.n, m.at.i_pend, m.pendulums.length.
    Returns the number of switches."""
    n = 0
    for k in range(n_pend):
        o = i_pend + Y.size * k
        if abs(y[o + Y.theta]) > limit:
            new_P, new_y4 = frame_switch(y[o:o + Y.size].copy(), length[k], pend_P_B[k])
            for r in range(3):
                for c in range(3):
                    pend_P_B[k, r, c] = new_P[r, c]
            put(y, o, new_y4)
            n += 1
    return n


@njit(cache=True, inline="always")
def apply_coordinate_switches(y, m, seg, switch_limit, counters):
    """Both switches on y (in place), counted in counters[3] (MRP) and counters[4]
    (pendulum frames); True when anything switched (the derivative at y is then stale).
    (Inlined into the steppers: it runs after every step, and passing the model and the
    segment on would cost a reference count per array.)"""
    switched = False
    if shadow_if_long(y):  # eq. 66: same attitude, short set
        counters[3] += 1
        switched = True
    n = _pendulum_switches(y, m, seg, switch_limit)  # seed 002 eqs. 73-74
    if n:
        counters[4] += n
        switched = True
    return switched


def _pendulum_switches(y, m, seg, switch_limit):
    """switch_frames for the model's pendulums; no code in the kernels of a model without."""


@overload(_pendulum_switches, inline="always")
def _pendulum_switches_for(y, m, seg, switch_limit):
    if not present_in(m)[2]:
        return lambda y, m, seg, switch_limit: 0

    def switch(y, m, seg, switch_limit):
        return switch_frames(y, m.pendulums.n, m.at.i_pend, m.pendulums.length, seg.pend_P_B,
                             switch_limit)
    return switch


def switch_pendulum_frames(y: np.ndarray, m, seg) -> int:
    """switch_frames for the model m and segment seg, from Python (simulate, at a
    segment's end): the number of switches."""
    if not m.pendulums.n:
        return 0  # (switch_frames is then never compiled)
    return switch_frames(y, m.pendulums.n, m.at.i_pend, m.pendulums.length, seg.pend_P_B,
                         PENDULUM_SWITCH_LIMIT)


def needs_switch(y: np.ndarray, m) -> bool:
    """Whether y wants a change of coordinates (scipy's stepper stops for it)."""
    sigma = y[X.sigma_BN:X.sigma_BN + 3]
    if sigma @ sigma > 1.0:
        return True
    if not m.pendulums.n:
        return False
    thetas = y[m.at.i_pend + Y.theta:m.at.i_pend + Y.size * m.pendulums.n:Y.size]
    return bool(np.any(np.abs(thetas) > PENDULUM_SWITCH_LIMIT))
