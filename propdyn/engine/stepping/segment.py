"""What every stepper over one segment shares: settings, status codes, counters, and the
right-hand side / diagnostics-row wrappers around `dynamics.dynamics`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from propdyn.engine.dynamics import dynamics
from propdyn.engine.stepping.switches import short_attitude

# status codes returned by the compiled loops to their caller
REACHED_END, BUFFER_FULL, STEP_TOO_SMALL, NOT_FINITE, PAUSED = 0, 1, 2, 3, 4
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


