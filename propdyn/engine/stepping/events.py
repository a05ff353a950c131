"""Events that end a run, found after an accepted step and located on the step's interpolant.

- surface impact: around a central body (unless `[environment] allow_below_surface`),
  |r_BN_N| falls to the body's equatorial radius (`m.gravity.surface`);
- a burn pointed along the velocity (slaved attitude, POINT_VELOCITY) whose velocity
  vanishes: |v_BN_N| falls to `pointing.VELOCITY_FLOOR`, where the velocity frame stops
  being a usable reference.
Both event functions g(y) are positive before the event. After a step (t, y) -> (t + h,
y_new), `suspect` tells from the two ends alone (cheap, every step) whether g can have
reached 0 inside: g(y_new) <= 0, or g has a minimum inside (its rate changes sign: r.v for
|r|; along the chord for |v|). Only then does the caller build the interpolant (DOP853's
dense output; for RK4 and scipy's RK45 the cubic Hermite of the step's ends, of RK4's own
order, written in the same form: segment.dense_eval, segment.hermite) and `locate` the first
root: a golden-section search for the minimum when it lies inside, then bisection to the
first representable instant at which g <= 0.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.effectors.hub import X
from propdyn.engine.effectors.pointing import POINT_VELOCITY, VELOCITY_FLOOR
from propdyn.engine.stepping.segment import SURFACE_IMPACT, VELOCITY_VANISHED, dense_eval

NO_EVENT, SURFACE, VELOCITY = 0, 1, 2
_GOLDEN = 0.3819660112501051  # 2 - the golden ratio


@njit(cache=True)
def event_value(kind, y, surface):
    """g(y): |r_BN_N| - surface (m.gravity.surface, the body's radius), or
    |v_BN_N| - VELOCITY_FLOOR."""
    o = X.r_BN_N if kind == SURFACE else X.v_BN_N
    w = y[o:o + 3]
    g = np.sqrt(w @ w)
    return g - surface if kind == SURFACE else g - VELOCITY_FLOOR


@njit(cache=True)
def suspect(y_old, y_new, surface, point_mode):
    """The event g may have reached inside the step (y_old -> y_new), else NO_EVENT.
    `surface`: m.gravity.surface (0: no impact event); `point_mode`: seg.point_mode. (Two
    scalars rather than the model and the segment: called after every step, and each array
    a call passes costs a reference count.)"""
    if surface > 0.0:
        r0, r1 = y_old[X.r_BN_N:X.r_BN_N + 3], y_new[X.r_BN_N:X.r_BN_N + 3]
        v0, v1 = y_old[X.v_BN_N:X.v_BN_N + 3], y_new[X.v_BN_N:X.v_BN_N + 3]
        if event_value(np.int64(SURFACE), y_new, surface) <= 0.0 or (r0 @ v0 < 0.0 < r1 @ v1):
            return SURFACE  # below at the end, or |r| has its minimum inside
    if point_mode == POINT_VELOCITY:
        v0, v1 = y_old[X.v_BN_N:X.v_BN_N + 3], y_new[X.v_BN_N:X.v_BN_N + 3]
        dv = v1 - v0
        if event_value(np.int64(VELOCITY), y_new, surface) <= 0.0 or (v0 @ dv < 0.0 < v1 @ dv):
            return VELOCITY  # below at the end, or |v| falls then rises along the chord
    return NO_EVENT


@njit(cache=True)
def locate(kind, F, t_old, h, y_old, surface):
    """The first instant in (t_old, t_old + h] where g <= 0 on the interpolant, or inf."""
    a, b = t_old, t_old + h
    g_b = event_value(kind, dense_eval(F, t_old, h, y_old, b), surface)
    if g_b > 0.0:  # the minimum inside: golden-section search for it
        lo, hi = a, b
        for _ in range(200):
            if hi - lo <= 4.0 * abs(np.nextafter(hi, np.inf) - hi):
                break
            c = lo + _GOLDEN * (hi - lo)
            d = hi - _GOLDEN * (hi - lo)
            if (event_value(kind, dense_eval(F, t_old, h, y_old, c), surface)
                    < event_value(kind, dense_eval(F, t_old, h, y_old, d), surface)):
                hi = d
            else:
                lo = c
        b = 0.5 * (lo + hi)
        if event_value(kind, dense_eval(F, t_old, h, y_old, b), surface) > 0.0:
            return np.inf  # passes by, above the threshold
    for _ in range(200):  # bisection: g(a) > 0 >= g(b)
        c = 0.5 * (a + b)
        if c <= a or c >= b:
            break
        if event_value(kind, dense_eval(F, t_old, h, y_old, c), surface) > 0.0:
            a = c
        else:
            b = c
    return b


@njit(cache=True)
def status_of(kind):
    """The compiled loops' status for an event kind."""
    return SURFACE_IMPACT if kind == SURFACE else VELOCITY_VANISHED
