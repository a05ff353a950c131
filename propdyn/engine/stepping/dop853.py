"""DOP853 (adaptive), compiled: its tableau (dop853_coefficients.py) and one stepper over one
segment. (RK4, the fixed-step loop: rk4.py; the shared wrappers and status codes: segment.py;
the changes of coordinates: switches.py.)

Why not scipy's stepper here: the right-hand side costs a few microseconds, and scipy's
Python-level step (tens of microseconds) and per-call dispatch would dominate. This is the
same algorithm as scipy.integrate.DOP853 (Hairer's DOP853: the coefficient tables are
scipy's own, copied as constants in dop853_coefficients.py and tested equal to scipy's;
the step-size control, error norm, initial step and dense output follow scipy's
`RungeKutta._step_impl`, `DOP853._estimate_error_norm`, `select_initial_step` and
`Dop853DenseOutput`), run in nopython mode. A test checks it against scipy's stepper step
by step.

Inside the loop:
- samples at the requested times are taken from the dense output and their diagnostics
  rows written straight into a buffer (sampling never shortens a step);
- changes of coordinates are applied after an accepted step (switches.py: the MRP shadow
  set, eq. 66, and the pendulum-frame switch, seed 002 eqs. 73-74, written into
  `seg.pend_P_B`), after which the derivative at the new point is recomputed (the
  first-same-as-last stage would be stale);
- when the buffer cannot take the samples of a further step the loop stops exactly on the
  last sample that fits and returns; the caller flushes and calls again with the state;
- every call returns after a bounded amount of work (`max_evals` RHS evaluations, status
  PAUSED), so that Python regains control often enough to honour a stop request
  (run_control) however long the segment; DOP853 resumes with its step size.
- a step size below MIN_RELATIVE_STEP * |t| (or 10 ulp of t) is a collapse: STEP_TOO_SMALL;
- an event that ends the run (events.py: surface impact, a pointed burn's velocity
  vanishing) is located on the dense output: the samples before it are taken and the loop
  returns at its instant with the interpolated state (SURFACE_IMPACT, VELOCITY_VANISHED).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.dynamics import dynamics
from propdyn.engine.stepping import dop853_coefficients as _dop  # scipy's tables, copied
from propdyn.engine.stepping.events import NO_EVENT, locate, status_of, suspect
from propdyn.engine.stepping.segment import (
    BUFFER_FULL, NOT_FINITE, PAUSED, REACHED_END, STEP_TOO_SMALL, dense_eval, derivative,
    sample_row,
)
from propdyn.engine.stepping.switches import apply_coordinate_switches

N_STAGES = _dop.N_STAGES
N_STAGES_EXTENDED = _dop.N_STAGES_EXTENDED
INTERPOLATOR_POWER = _dop.INTERPOLATOR_POWER
A_ = np.ascontiguousarray(_dop.A)
B_ = np.ascontiguousarray(_dop.B)
C_ = np.ascontiguousarray(_dop.C)
E3_ = np.ascontiguousarray(_dop.E3)
E5_ = np.ascontiguousarray(_dop.E5)
D_ = np.ascontiguousarray(_dop.D)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / (7 + 1)  # DOP853's error estimator is of order 7

MIN_RELATIVE_STEP = 1e-12  # a step below this fraction of t has collapsed


@njit(cache=True, inline="always")
def initial_step(t0, y0, f0, t_bound, max_step, rtol, atol, m, seg, counters):
    """scipy's select_initial_step (Hairer, Norsett & Wanner II.4), error estimator order 7."""
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0
    # (element loops, in the order of scipy's array forms: numba compiles each array
    # expression into a loop of its own, issue 12)
    n = m.at.i_exh  # dynamic states only, as in _error_norm
    s0 = s1 = 0.0
    for i in range(n):  # rms of y0 / scale and of f0 / scale, scale = atol + |y0| rtol
        scale = atol + abs(y0[i]) * rtol
        a, b = y0[i] / scale, f0[i] / scale
        s0 += a * a
        s1 += b * b
    d0, d1 = np.sqrt(s0 / n), np.sqrt(s1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    y1 = np.empty(y0.size)
    for i in range(y0.size):
        y1[i] = y0[i] + h0 * f0[i]
    f1 = derivative(t0 + h0, y1, m, seg, np.empty(0))
    counters[0] += 1
    s2 = 0.0
    for i in range(n):
        c = (f1[i] - f0[i]) / (atol + abs(y0[i]) * rtol)
        s2 += c * c
    d2 = np.sqrt(s2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, interval, max_step)


@njit(cache=True, inline="always")
def _stage_point(t, y, h, K, s, ys):
    """ys = y + h sum_j A[s, j] K[j]: the point of stage s (in place, no temporaries)."""
    n = y.size
    for i in range(n):
        ys[i] = 0.0
    for j in range(s):
        a = A_[s, j]
        if a != 0.0:
            for i in range(n):
                ys[i] += a * K[j, i]
    for i in range(n):
        ys[i] = y[i] + h * ys[i]


@njit(cache=True, inline="always")
def _dense_coefficients(K, t_old, y_old, y_new, f_new, h, m, seg, ys, counters):
    """The 3 extra stages and the interpolant of scipy's Dop853DenseOutput."""
    n = y_old.size
    no_out = np.empty(0)
    for s in range(N_STAGES + 1, N_STAGES_EXTENDED):
        _stage_point(t_old, y_old, h, K, s, ys)
        dynamics(t_old + C_[s] * h, ys, m, seg, K[s], no_out, np.bool_(False))
        counters[0] += 1
    F = np.empty((INTERPOLATOR_POWER, n))
    for i in range(n):
        delta_y = y_new[i] - y_old[i]
        F[0, i] = delta_y
        F[1, i] = h * K[0, i] - delta_y
        F[2, i] = 2.0 * delta_y - h * (f_new[i] + K[0, i])
    for r in range(INTERPOLATOR_POWER - 3):
        for i in range(n):
            F[3 + r, i] = 0.0
        for j in range(N_STAGES_EXTENDED):
            d = D_[r, j]
            if d != 0.0:
                for i in range(n):
                    F[3 + r, i] += d * K[j, i]
        for i in range(n):
            F[3 + r, i] *= h
    return F


@njit(cache=True, inline="always")
def _rk_step(t, y, f, h, K, ys, y_new, f_new, m, seg, counters):
    """One DOP853 attempt (scipy's rk_step): fills K[0:13], y_new and f_new in place. The
    stages are evaluated straight into the rows of K, without temporaries: one allocation
    per stage term cost about a tenth of a step's 12 evaluations."""
    n = y.size
    no_out = np.empty(0)
    for i in range(n):
        K[0, i] = f[i]
    # stages 1..11 at their points, then the derivative at y_new (stage 12): one call of
    # dynamics in the loop (each call site compiles the whole argument passing again)
    for s in range(1, N_STAGES + 1):
        if s < N_STAGES:
            _stage_point(t, y, h, K, s, ys)
            point, t_s, into = ys, t + C_[s] * h, K[s]
        else:
            for i in range(n):
                y_new[i] = 0.0
            for j in range(N_STAGES):
                b = B_[j]
                if b != 0.0:
                    for i in range(n):
                        y_new[i] += b * K[j, i]
            for i in range(n):
                y_new[i] = y[i] + h * y_new[i]
            point, t_s, into = y_new, t + h, f_new
        dynamics(t_s, point, m, seg, into, no_out, np.bool_(False))
    for i in range(n):
        K[N_STAGES, i] = f_new[i]
    counters[0] += N_STAGES


@njit(cache=True)
def _error_norm(K, h, y, y_new, rtol, atol, n):
    """DOP853's error norm over the first n components (the dynamic states), each scaled
    by atol + rtol max(|y|, |y_new|). The exhaust bookkeeping after them is a pure
    quadrature (nothing depends on it) whose integrand is resolved by the same steps; its
    round-off (r_B x v_exit, of orbital size) measured against atol would otherwise make
    the step control crawl."""
    e5 = 0.0
    e3 = 0.0
    for i in range(n):
        err5 = 0.0
        err3 = 0.0
        for j in range(N_STAGES + 1):
            err5 += E5_[j] * K[j, i]
            err3 += E3_[j] * K[j, i]
        scale = atol + max(abs(y[i]), abs(y_new[i])) * rtol
        err5 /= scale
        err3 /= scale
        e5 += err5 * err5
        e3 += err3 * err3
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * n)


@njit(cache=True)
def dop853_segment(t, y, f, h_abs, t_end, m, seg, rtol, atol, max_step, samples, k,
                   buffer, n_rows, sample_times, switch_limit, counters, max_evals=0):
    """Advance from t to t_end; samples[k:] are the sample times still to take (>= t: one
    at t itself is taken first, as the run's first sample is, simulate.py).

    Rows go to buffer[n_rows:], their times to sample_times. Returns
    (status, t, y, f, h_abs, k, n_rows). Pass f = empty and h_abs <= 0 to start afresh.
    With max_evals > 0, returns PAUSED (resume with f and h_abs) after that much work."""
    n_buf = buffer.shape[0]
    evals0 = counters[0]
    # the work arrays of the whole segment: the stages, a stage's point, and the two ends
    # of a step (swapped on acceptance; the caller's y and f are never written)
    K = np.empty((N_STAGES_EXTENDED, y.size))
    ys = np.empty(y.size)
    # f is evaluated at the top of the loop, at the start and after a change of coordinates
    # (one call site of dynamics: each compiles the whole argument passing again)
    stale = f.size == 0
    y, f = y.copy(), (np.empty(y.size) if stale else f.copy())
    y_new, f_new = np.empty(y.size), np.empty(y.size)
    at_bound = False  # stopped exactly on the last sample the buffer takes
    # the step just taken, (t, t_new] with its interpolant F, whose samples up to t_last are
    # due at the top of the loop; on entry an empty step at t (a sample at t itself is due)
    t_new = t_last = t
    h, t_event, kind, t_bound = 0.0, np.inf, NO_EVENT, t_end
    F = np.empty((0, 0))
    for i in range(y.size):
        y_new[i] = y[i]
    stepped = False
    while True:
        # the samples due (one place: each inlined call of sample_row is compiled again)
        while k < samples.size and samples[k] <= t_last and n_rows < n_buf:
            ts = samples[k]
            y_s = y_new if ts == t_new else dense_eval(F, t, h, y, ts)
            sample_row(ts, y_s, m, seg, buffer[n_rows])
            sample_times[n_rows] = ts
            n_rows += 1
            k += 1
        if t_event < np.inf:
            y_event = y_new if t_event == t_new else dense_eval(F, t, h, y, t_event)
            return status_of(kind), t_event, y_event, np.empty(0), h_abs, k, n_rows
        if stepped:
            t = t_new
            y, y_new = y_new, y
            f, f_new = f_new, f
            stale = apply_coordinate_switches(y, m, seg, switch_limit, counters)
            at_bound = t_bound < t_end and t >= t_bound
        if stale:
            dynamics(t, y, m, seg, f, np.empty(0), np.bool_(False))
            counters[0] += 1
            stale = False
        if t >= t_end:
            return REACHED_END, t, y, f, h_abs, k, n_rows
        if at_bound:
            return BUFFER_FULL, t, y, f, h_abs, k, n_rows
        if h_abs <= 0.0:
            h_abs = initial_step(t, y, f, t_end, max_step, rtol, atol, m, seg, counters)
        if max_evals > 0 and counters[0] - evals0 >= max_evals:
            return PAUSED, t, y, f, h_abs, k, n_rows
        # stop exactly on the last sample the buffer can take, if that comes first
        free = n_buf - n_rows
        if free == 0:
            return BUFFER_FULL, t, y, f, h_abs, k, n_rows
        t_bound = t_end
        last_fit = k + free - 1
        if last_fit < samples.size and samples[last_fit] < t_end:
            t_bound = samples[last_fit]
        min_step = max(10.0 * abs(np.nextafter(t, np.inf) - t), MIN_RELATIVE_STEP * abs(t))
        h_abs = min(max(h_abs, min_step), max_step)
        rejected = False
        while True:
            if not np.isfinite(h_abs):  # a NaN derivative would otherwise be retried forever
                return NOT_FINITE, t, y, f, h_abs, k, n_rows
            if h_abs < min_step:
                return STEP_TOO_SMALL, t, y, f, h_abs, k, n_rows
            t_new = t + h_abs
            if t_new > t_bound:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            _rk_step(t, y, f, h, K, ys, y_new, f_new, m, seg, counters)
            err = _error_norm(K, h, y, y_new, rtol, atol, m.at.i_exh)
            if not np.isfinite(err):
                return NOT_FINITE, t, y, f, h_abs, k, n_rows
            if err < 1.0:
                factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err ** ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(MIN_FACTOR, SAFETY * err ** ERROR_EXPONENT)
            rejected = True
            counters[2] += 1
        counters[1] += 1
        stepped = True
        F = np.empty((0, 0))
        t_event = np.inf  # an event inside the step ends the run there (events.py)
        kind = suspect(y, y_new, m.gravity.surface, seg.point_mode)
        # the interpolant, to locate an event or take a sample inside the step (called from
        # one place: each inlined call of it is compiled again)
        if kind != NO_EVENT or (k < samples.size and samples[k] < t_new):
            F = _dense_coefficients(K, t, y, y_new, f_new, h, m, seg, ys, counters)
        if kind != NO_EVENT:
            t_event = locate(kind, F, t, h, y, m.gravity.surface)
        t_last = min(t_new, t_event)  # its samples, in (t, t_last], at the top of the loop
