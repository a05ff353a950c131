"""scipy.integrate's RK45 (or DOP853) stepper over one segment, driven from Python step by step:
an independent implementation to compare the compiled loops with (dop853.py, rk4.py).

Samples are taken from the dense output (sampling never forces small steps) and streamed.
It stops early, at the end of a step, when `needs_restart(x)` says the state wants a change
of coordinates (switches.needs_switch): the caller applies it and starts a new segment; and
at an event that ends the run (events.py, located on the step's cubic Hermite as for RK4;
the state there from scipy's dense output), telling it in `counters.event`.
scipy is imported only when a run uses it (issue 12: start-up).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from propdyn import run_control
from propdyn.engine.stepping.events import NO_EVENT, locate, status_of, suspect
from propdyn.engine.stepping.segment import Counters, IntegratorSettings, hermite, rhs


def _stepper(method: str):
    """scipy's stepper class, imported only when a run uses it (issue 12: start-up)."""
    from scipy.integrate import DOP853, RK45
    return {"dop853": DOP853, "rk45": RK45}[method]


# RHS evaluations per attempted step and per dense-output call of scipy's steppers
_STAGES = {"dop853": (12, 3), "rk45": (6, 0)}


def advance_adaptive(
    model, seg, t0: float, x0: np.ndarray, t1: float, sample_times: np.ndarray,
    settings: IntegratorSettings, on_sample: Callable[[float, np.ndarray], None],
    needs_restart: Callable[[np.ndarray], bool], counters: Counters,
    first_step: float | None = None,
) -> tuple[float, np.ndarray]:
    """Integrate from t0 to t1 (or to the first step after which needs_restart); samples
    at `sample_times` in (t0, t_reached] are passed to on_sample. Returns (t, x)."""
    fun = lambda t, y: rhs(t, y, model, seg)  # noqa: E731 - scipy wants f(t, y)
    stepper = _stepper(settings.method)(fun, t0, x0, t1, rtol=settings.rtol, atol=settings.atol,
                                        max_step=settings.max_step,
                                        first_step=None if first_step is None
                                        else min(first_step, t1 - t0))
    per_attempt, per_dense = _STAGES[settings.method]
    n_dense = 0
    k = int(np.searchsorted(sample_times, t0, side="right"))
    steps = 0
    t_event, y_event = np.inf, None
    while stepper.status == "running":
        run_control.check()  # a stop request ends the run between two steps
        t_old, y_old, f_old = stepper.t, stepper.y.copy(), stepper.f.copy()
        message = stepper.step()
        if stepper.status == "failed":
            raise RuntimeError(f"integrator failed at t = {stepper.t:.9g} s: {message}")
        steps += 1
        t_new = stepper.t
        kind = suspect(y_old, stepper.y, model.gravity.surface, seg.point_mode)
        if kind != NO_EVENT:
            h = t_new - t_old
            t_event = locate(kind, hermite(y_old, f_old, stepper.y, stepper.f, h), t_old, h,
                             y_old, model.gravity.surface)
        dense = None
        if (k < len(sample_times) and sample_times[k] <= min(t_new, t_event)) or \
                (t_event < t_new):
            dense = stepper.dense_output()
            n_dense += 1
        while k < len(sample_times) and sample_times[k] <= min(t_new, t_event):
            ts = sample_times[k]
            on_sample(ts, stepper.y.copy() if ts == t_new else dense(ts))
            k += 1
        if t_event < np.inf:
            counters.event = status_of(kind)
            y_event = stepper.y.copy() if t_event == t_new else dense(t_event)
            break
        if needs_restart(stepper.y):
            break  # status stays "running": the caller switches coordinates and resumes
    attempts = (stepper.nfev - 2 - per_dense * n_dense) / per_attempt
    counters.rhs_evaluations += stepper.nfev
    counters.steps += steps
    counters.rejected_steps += max(int(round(attempts)) - steps, 0)
    counters.last_step = stepper.h_abs if stepper.status == "running" else 0.0
    if y_event is not None:
        return t_event, y_event
    return stepper.t, stepper.y.copy()
