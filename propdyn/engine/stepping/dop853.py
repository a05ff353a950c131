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
- a step size below MIN_RELATIVE_STEP * |t| (or 10 ulp of t) is a collapse: STEP_TOO_SMALL.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.stepping import dop853_coefficients as _dop  # scipy's tables, copied
from propdyn.engine.stepping.segment import (
    BUFFER_FULL, NOT_FINITE, PAUSED, REACHED_END, STEP_TOO_SMALL, derivative, sample_row,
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


@njit(cache=True)
def _rms(v):
    return np.sqrt(np.sum(v * v) / v.size)


@njit(cache=True, inline="always")
def initial_step(t0, y0, f0, t_bound, max_step, rtol, atol, m, seg, counters):
    """scipy's select_initial_step (Hairer, Norsett & Wanner II.4), error estimator order 7."""
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0
    n = m.at.i_exh  # dynamic states only, as in _error_norm
    scale = atol + np.abs(y0[:n]) * rtol
    d0 = _rms(y0[:n] / scale)
    d1 = _rms(f0[:n] / scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1 = derivative(t0 + h0, y0 + h0 * f0, m, seg, np.empty(0))
    counters[0] += 1
    d2 = _rms((f1[:n] - f0[:n]) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, interval, max_step)


@njit(cache=True, inline="always")
def _dense_coefficients(K, t_old, y_old, y_new, f_new, h, m, seg, counters):
    """The 3 extra stages and the interpolant of scipy's Dop853DenseOutput."""
    n = y_old.size
    for s in range(N_STAGES + 1, N_STAGES_EXTENDED):
        dy = np.zeros(n)
        for j in range(s):
            if A_[s, j] != 0.0:
                dy += A_[s, j] * K[j]
        K[s] = derivative(t_old + C_[s] * h, y_old + h * dy, m, seg, np.empty(0))
        counters[0] += 1
    F = np.empty((INTERPOLATOR_POWER, n))
    delta_y = y_new - y_old
    F[0] = delta_y
    F[1] = h * K[0] - delta_y
    F[2] = 2.0 * delta_y - h * (f_new + K[0])
    for i in range(INTERPOLATOR_POWER - 3):
        acc = np.zeros(n)
        for j in range(N_STAGES_EXTENDED):
            if D_[i, j] != 0.0:
                acc += D_[i, j] * K[j]
        F[3 + i] = h * acc
    return F


@njit(cache=True)
def _dense_eval(F, t_old, h, y_old, t):
    x = (t - t_old) / h
    y = np.zeros_like(y_old)
    for i in range(INTERPOLATOR_POWER):
        y += F[INTERPOLATOR_POWER - 1 - i]
        if i % 2 == 0:
            y *= x
        else:
            y *= 1.0 - x
    return y + y_old


@njit(cache=True, inline="always")
def _rk_step(t, y, f, h, K, m, seg, counters):
    """One DOP853 attempt: fills K[0:13], returns y_new, f_new (scipy's rk_step)."""
    n = y.size
    K[0] = f
    for s in range(1, N_STAGES):
        dy = np.zeros(n)
        for j in range(s):
            if A_[s, j] != 0.0:
                dy += A_[s, j] * K[j]
        K[s] = derivative(t + C_[s] * h, y + h * dy, m, seg, np.empty(0))
    acc = np.zeros(n)
    for j in range(N_STAGES):
        if B_[j] != 0.0:
            acc += B_[j] * K[j]
    y_new = y + h * acc
    f_new = derivative(t + h, y_new, m, seg, np.empty(0))
    K[N_STAGES] = f_new
    counters[0] += N_STAGES
    return y_new, f_new


@njit(cache=True)
def _error_norm(K, h, scale, n):
    """DOP853's error norm over the first n components: the dynamic states. The exhaust
    bookkeeping after them is a pure quadrature (nothing depends on it) whose integrand is
    resolved by the same steps; its round-off (r_B x v_exit, of orbital size) measured
    against atol would otherwise make the step control crawl."""
    err5 = np.zeros(n)
    err3 = np.zeros(n)
    for j in range(N_STAGES + 1):
        err5 += E5_[j] * K[j, :n]
        err3 += E3_[j] * K[j, :n]
    err5 /= scale[:n]
    err3 /= scale[:n]
    e5 = np.sum(err5 * err5)
    e3 = np.sum(err3 * err3)
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * n)


@njit(cache=True)
def dop853_segment(t, y, f, h_abs, t_end, m, seg, rtol, atol, max_step, samples, k,
                   buffer, n_rows, sample_times, switch_limit, counters, max_evals=0):
    """Advance from t to t_end; samples[k:] are the sample times still to take.

    Rows go to buffer[n_rows:], their times to sample_times. Returns
    (status, t, y, f, h_abs, k, n_rows). Pass f = empty and h_abs <= 0 to start afresh.
    With max_evals > 0, returns PAUSED (resume with f and h_abs) after that much work."""
    n_buf = buffer.shape[0]
    evals0 = counters[0]
    if f.size == 0:
        f = derivative(t, y, m, seg, np.empty(0))
        counters[0] += 1
    if h_abs <= 0.0:
        h_abs = initial_step(t, y, f, t_end, max_step, rtol, atol, m, seg, counters)
    K = np.empty((N_STAGES_EXTENDED, y.size))
    while t < t_end:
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
            y_new, f_new = _rk_step(t, y, f, h, K, m, seg, counters)
            scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
            err = _error_norm(K, h, scale, m.at.i_exh)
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
        # samples inside (t, t_new]
        if k < samples.size and samples[k] <= t_new:
            F = np.empty((0, 0))
            if samples[k] < t_new:
                F = _dense_coefficients(K, t, y, y_new, f_new, h, m, seg, counters)
            while k < samples.size and samples[k] <= t_new:
                ts = samples[k]
                ys = y_new if ts == t_new else _dense_eval(F, t, h, y, ts)
                sample_row(ts, ys, m, seg, buffer[n_rows])
                sample_times[n_rows] = ts
                n_rows += 1
                k += 1
        t, y, f = t_new, y_new, f_new
        if apply_coordinate_switches(y, m, seg, switch_limit, counters):
            f = derivative(t, y, m, seg, np.empty(0))
            counters[0] += 1
        if t_bound < t_end and t >= t_bound:
            return BUFFER_FULL, t, y, f, h_abs, k, n_rows
    return REACHED_END, t, y, f, h_abs, k, n_rows
