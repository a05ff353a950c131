"""RK4 (fixed step), compiled: one stepper over one segment.

Equal steps, no longer than `step`, between two stops (the sample times and the segment's
end), so every sample is a step end. The changes of coordinates (switches.py) are applied
after every step; every call returns after a bounded amount of work (`max_evals` RHS
evaluations, status PAUSED) and resumes inside the same stretch of equal steps (`carry`),
so a paused run takes exactly the steps of an uninterrupted one. An event that ends the run
(events.py) is located on the cubic Hermite interpolant of its step (O(h^4), RK4's order;
two extra evaluations, on that step only) and the loop returns at its instant.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from propdyn.engine.dynamics import dynamics
from propdyn.engine.stepping.events import NO_EVENT, locate, status_of, suspect
from propdyn.engine.stepping.segment import (
    BUFFER_FULL, NOT_FINITE, PAUSED, REACHED_END, dense_eval, derivative, hermite, sample_row,
)
from propdyn.engine.stepping.switches import apply_coordinate_switches


RK4_C = np.array([0.0, 0.5, 0.5, 1.0])  # the stages' times, and their points' weights


@njit(cache=True, inline="always")
def _rk4_step(t, y, h, m, seg):
    """The classical RK4 step; its four stages in a loop, so that the step calls dynamics
    from one place (each call site compiles the whole argument passing again)."""
    K = np.empty((4, y.size))
    point = y
    for s in range(4):
        dynamics(t + RK4_C[s] * h, point, m, seg, K[s], np.empty(0), np.bool_(False))
        if s < 3:
            point = y + RK4_C[s + 1] * h * K[s]
    return y + (h / 6.0) * (K[0] + 2.0 * K[1] + 2.0 * K[2] + K[3])


@njit(cache=True)
def rk4_segment(t, y, t_end, step, m, seg, samples, k, buffer, n_rows, sample_times,
                switch_limit, counters, max_evals=0, carry=None):
    """Fixed RK4 steps that land on every sample time and on t_end (between two stops, equal
    steps no longer than `step`). Returns (status, t, y, k, n_rows). With max_evals > 0 it
    returns PAUSED after about that much work, at the end of a step; `carry` (3,) then holds
    the stretch being stepped (its start, its number of steps, the steps done) so that the
    resumed run takes exactly the steps of an uninterrupted one. A sample at t itself (the
    run's first, simulate.py) is taken first."""
    n_buf = buffer.shape[0]
    evals0 = counters[0]
    if k < samples.size and samples[k] == t and n_rows < n_buf:
        sample_row(t, y, m, seg, buffer[n_rows])
        sample_times[n_rows] = t
        n_rows += 1
        k += 1
    while t < t_end:
        stop = t_end
        is_sample = False
        if k < samples.size and samples[k] <= t_end:
            stop = samples[k]
            is_sample = True
        if is_sample and n_rows >= n_buf:
            return BUFFER_FULL, t, y, k, n_rows
        t0, n_sub, done = t, max(int(np.ceil((stop - t) / step - 1e-9)), 1), 0
        if carry is not None and carry[1] > 0:  # resuming a stretch
            t0, n_sub, done = carry[0], int(carry[1]), int(carry[2])
        h = (stop - t0) / n_sub
        for s in range(done, n_sub):
            if max_evals > 0 and s > done and counters[0] - evals0 >= max_evals:
                if carry is not None:
                    carry[0], carry[1], carry[2] = t0, n_sub, s
                    if not np.all(np.isfinite(y)):
                        return NOT_FINITE, t, y, k, n_rows
                    return PAUSED, t, y, k, n_rows
            y_old, t_old = y, t
            y = _rk4_step(t, y, h, m, seg)
            counters[0] += 4
            counters[1] += 1
            t = stop if s == n_sub - 1 else t0 + (s + 1) * h
            kind = suspect(y_old, y, m.gravity.surface, seg.point_mode)
            if kind != NO_EVENT:
                e = np.empty(0)
                F = hermite(y_old, derivative(t_old, y_old, m, seg, e), y,
                            derivative(t, y, m, seg, e), t - t_old)
                counters[0] += 2
                t_event = locate(kind, F, t_old, t - t_old, y_old, m.gravity.surface)
                if t_event < np.inf:
                    if carry is not None:
                        carry[1] = 0.0
                    y_event = y if t_event == t else dense_eval(F, t_old, t - t_old, y_old,
                                                                t_event)
                    if t_event == stop and is_sample and t_event == t:
                        sample_row(t, y, m, seg, buffer[n_rows])
                        sample_times[n_rows] = t
                        n_rows += 1
                        k += 1
                    return status_of(kind), t_event, y_event, k, n_rows
            apply_coordinate_switches(y, m, seg, switch_limit, counters)
        if carry is not None:
            carry[1] = 0.0
        if not np.all(np.isfinite(y)):
            return NOT_FINITE, t, y, k, n_rows
        if is_sample:
            sample_row(t, y, m, seg, buffer[n_rows])
            sample_times[n_rows] = t
            n_rows += 1
            k += 1
        if max_evals > 0 and counters[0] - evals0 >= max_evals and t < t_end:
            return PAUSED, t, y, k, n_rows
    return REACHED_END, t, y, k, n_rows
