"""What every stepper over one segment shares: settings, status codes, counters, and the
right-hand side / diagnostics-row wrappers around `dynamics.dynamics`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from propdyn.engine.dynamics import dynamics
from propdyn.engine.stepping.switches import short_attitude

# status codes returned by the compiled loops to their caller (5: the closed loop's TANK_EMPTY;
# 6, 7: the events that end a run, stepping/events.py, stopped exactly at the located instant)
REACHED_END, BUFFER_FULL, STEP_TOO_SMALL, NOT_FINITE, PAUSED = 0, 1, 2, 3, 4
SURFACE_IMPACT, VELOCITY_VANISHED = 6, 7
# counters: rhs evaluations, accepted steps, rejected steps, MRP switches, pendulum switches
N_COUNTERS = 5


@dataclass(frozen=True)
class IntegratorSettings:
    method: str = "dop853"
    rtol: float = 1e-10
    atol: float = 1e-12
    step: float = 0.1  # RK4 step, or the adaptive integrators' maximum step when max_step
    max_step: float = np.inf


@dataclass
class Counters:
    rhs_evaluations: int = 0
    steps: int = 0
    rejected_steps: int = 0
    last_step: float = 0.0  # step size reached when a coordinate switch interrupted a segment
    event: int = 0  # SURFACE_IMPACT or VELOCITY_VANISHED: scipy's stepper stopped at one


@njit(cache=True)
def dense_eval(F, t_old, h, y_old, t):
    """The interpolant of a step at t (x = (t - t_old) / h), in scipy's Dop853DenseOutput
    nested form y_old + x (F0 + (1 - x) (F1 + x (F2 + ...))): DOP853's 7 rows, or the 3 of
    the cubic Hermite (`hermite`)."""
    x = (t - t_old) / h
    y = np.zeros_like(y_old)
    n = F.shape[0]
    for i in range(n):
        y += F[n - 1 - i]
        if i % 2 == 0:
            y *= x
        else:
            y *= 1.0 - x
    return y + y_old


@njit(cache=True)
def hermite(y_old, f_old, y_new, f_new, h):
    """The cubic Hermite interpolant of a step (values and slopes at both ends; error
    O(h^4), RK4's order) in dense_eval's form: its rows are the first three of DOP853's
    dense output (Delta y, h f_old - Delta y, 2 Delta y - h (f_old + f_new))."""
    F = np.zeros((3, y_old.size))
    dy = y_new - y_old
    for i in range(y_old.size):
        F[0, i] = dy[i]
        F[1, i] = h * f_old[i] - dy[i]
        F[2, i] = 2.0 * dy[i] - h * (f_old[i] + f_new[i])
    return F


@njit(cache=True)
def rhs(t, x, m, seg):
    xdot = np.empty_like(x)
    dynamics(t, x, m, seg, xdot, np.empty(0), np.bool_(False))
    return xdot


@njit(cache=True)
def outputs(t, x, m, seg, n_out):
    xdot = np.empty_like(x)
    out = np.empty(n_out)
    dynamics(t, x, m, seg, xdot, out, np.bool_(True))
    short_attitude(out)  # a sample inside a step may see the long set: report the short one
    return out


# Compile time (issue 12): numba links every callee into each separately compiled caller and
# optimises the whole again, so each caller of `dynamics` costs a full re-optimisation of it.
# The steppers' helpers are therefore inlined into the segment loops, and flags are passed as
# np.bool_ (a literal True/False would compile `dynamics` once per value). Measured on the
# pre-issue-10 engine: cold `propdyn run gps-slosh` 190 s -> 96 s CPU.
@njit(cache=True, inline="always")
def derivative(t, y, m, seg, out):
    ydot = np.empty_like(y)
    dynamics(t, y, m, seg, ydot, out, np.bool_(False))
    return ydot


@njit(cache=True, inline="always")
def sample_row(t, y, m, seg, row):
    """Diagnostics at a sample; sigma reported on the short set."""
    ydot = np.empty_like(y)
    dynamics(t, y, m, seg, ydot, row, np.bool_(True))
    short_attitude(row)


