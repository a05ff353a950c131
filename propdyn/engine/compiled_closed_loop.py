"""The closed loop, compiled (issue 11): flight-software ticks inside the stepping loop.

`closed_loop` advances a run with a [control] law from t to t_end, where t_end is the next
open-loop discontinuity (a burn corner, a valve switch, the end of the run): everything in
between happens in nopython mode --
- at each tick t_k = k * period: B's acceleration if the reference needs it (with the
  commands held before the tick), the controlled thrusters' full-throttle thrusts at the
  present feed pressure if the mapping uses them (control.mapping_thrust), the tick
  (gnc/compiled_tick.tick: reference, tracking errors, MRP feedback, force mapping, held
  throttle targets, saturation count);
- the segments between ticks and ramp corners (t_k + ramp_time): the open-loop throttles of
  `base` continued, plus the held controlled throttles (compiled_tick.segment_throttles);
  each is integrated by the compiled DOP853 / RK4 loop, which restarts its stages at the
  corner (the RHS is discontinuous there) but keeps its step-size estimate;
- a tank that runs dry inside a segment (its mass is a quadratic in time there) stops the
  loop exactly at that instant (status TANK_EMPTY), for the caller to mark it empty;
- samples: the diagnostics rows go to `buffer`, the held flight-software row
  (compiled_tick.ROW_SIZE) of each to `held`; a sample at a tick instant shows the state
  and commands after the tick (right-continuous, as a zero-order hold is).
It returns to Python when the buffer is full, after about `max_evals` RHS evaluations (so
that run control can act), before the saturated-spell log could overflow, at t_end, or on a
failure or an event that ends the run (the status codes of stepping/segment.py).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numba.extending import overload

from propdyn.engine.effectors.hub import O, X
from propdyn.engine.effectors.thrusters import full_thrusts
from propdyn.engine.gnc.compiled_tick import (
    N_SPELLS, N_TICKS, SPELL_CAPACITY, TICK_UNDEFINED, ideal_torque, needs_acceleration,
    segment_throttles, tick,
)
from propdyn.engine.model import Segment, present_in
from propdyn.engine.effectors.pressurisation import (
    EVENT_EMPTY, affine_tank_event, next_tank_event,
)
from propdyn.engine.stepping.dop853 import dop853_segment
from propdyn.engine.stepping.rk4 import rk4_segment
from propdyn.engine.stepping.segment import (
    BUFFER_FULL, PAUSED, REACHED_END, SURFACE_IMPACT, VELOCITY_VANISHED, derivative, outputs,
    rhs, sample_row,
)
from propdyn.engine.stepping.switches import PENDULUM_SWITCH_LIMIT
from propdyn.engine.vec import put

TANK_EMPTY = 5  # stopped exactly where tank `tank` runs dry (after stepping.segment's codes)
LOCK_UP = 8  # stopped exactly where tank `tank`'s regulator locks up (issue 16; after
# stepping.segment's SURFACE_IMPACT, VELOCITY_VANISHED = 6, 7)


class Grid(NamedTuple):
    """The tick grid: t_k = k * period for k < n_ticks, and the ramp corners t_k + c."""
    period: float
    n_ticks: int
    corners: np.ndarray  # (n,) the distinct ramp times shorter than the period


class Stepper(NamedTuple):
    """The integrator's settings; which integrator: closed_loop's argument `rk4`."""
    rtol: float
    atol: float
    max_step: float
    step: float  # RK4


def tick_grid(period: float, duration: float, ramp_times: np.ndarray) -> Grid:
    """The ticks before the end of the run, as the Python reference plans them."""
    n = int(np.ceil(duration / period))
    ticks = np.arange(n) * period
    ramps = np.unique(ramp_times[(ramp_times > 0.0) & (ramp_times < period)])
    return Grid(float(period), int(np.count_nonzero(ticks < duration)),
                np.ascontiguousarray(ramps, dtype=float))


@njit(cache=True)
def next_corner(t, grid, i_tick, t_end):
    """The first discontinuity after t: the next tick, a ramp corner of the last one, t_end."""
    t_next = t_end
    if i_tick < grid.n_ticks:
        t_next = min(t_next, i_tick * grid.period)
    if i_tick > 0:
        last = (i_tick - 1) * grid.period
        for c in grid.corners:
            if t < last + c < t_next:
                t_next = last + c
    return t_next


@njit(cache=True)
def segment_between(t0, t1, base, law, busy, fsw):
    """The Segment on (t0, t1): base's open-loop throttles continued from base.t0 (no burn
    corner inside), plus the held controlled throttles and ideal torque."""
    a = base.thr_a + base.thr_b * (t0 - base.t0)
    b = base.thr_b.copy()
    segment_throttles(t0, t1, law, busy, fsw, a, b)
    return Segment(t0, a, b, base.A, base.pend_P_B, ideal_torque(law, fsw), base.force_B,
                   base.work, base.point_mode, base.point_R)


@njit(cache=True)
def time_to_first_empty(seg, x, m, empty, horizon):
    """(tau, tank, kind) of the first tank to run dry or lock up within `horizon` of
    seg.t0, else (inf, -1, -1) (effectors/pressurisation.next_tank_event)."""
    return _tank_events(seg, x, m, empty, horizon)


def _tank_events(seg, x, m, empty, horizon):
    """next_tank_event of the model's tanks; no code in the kernels of a model without."""


@overload(_tank_events, inline="always")
def _tank_events_for(seg, x, m, empty, horizon):
    tanks, _, _, pressure_fed = present_in(m)
    if not tanks:
        return lambda seg, x, m, empty, horizon: (np.inf, np.int64(-1), np.int64(-1))
    if not pressure_fed:  # affine flows: the closed form, no tank-mass ODE compiled
        def affine(seg, x, m, empty, horizon):
            return affine_tank_event(seg.t0, seg.thr_a, seg.thr_b, seg.A,
                                     x[m.at.i_tank:m.at.i_tank + m.tanks.n].copy(), m.pressure,
                                     m.thrusters, empty, horizon)
        return affine

    def events(seg, x, m, empty, horizon):
        return next_tank_event(seg.t0, seg.thr_a, seg.thr_b, seg.A,
                               x[m.at.i_tank:m.at.i_tank + m.tanks.n].copy(), m.pressure,
                               m.thrusters, empty, horizon)
    return events


@njit(cache=True)
def read_thrusts(x, m, base, law, fsw):
    """Before a tick with control.mapping_thrust = "feed_pressure": the full-throttle
    thrusts of the controlled thrusters at the present feed pressure, for the mapping."""
    if law.feed_pressure:
        full_thrusts(x, m.thrusters, m.pressure, m.at, base.A, base.work.gas, law.thrusters,
                     fsw.max_thrust)


@njit(cache=True)
def _tick_pending(t, grid, fsw):
    i = fsw.counts[N_TICKS]
    return i < grid.n_ticks and i * grid.period <= t


@njit(cache=True)
def closed_loop(t, x, f, h, t_end, m, base, law, pointings, busy, fsw, grid, stepper, rk4,
                samples, k, buffer, held, sample_times, switch_limit, counters, segments,
                max_evals, empty, inside, carry):
    """Advance from t towards t_end (see the module note). `rk4`: None for DOP853 (numba
    prunes a branch on an argument that is None: a DOP853 run compiles no RK4 loop, 6-7 s of
    a cold first run), True for RK4. `f`, `h`: the derivative at t of
    an interrupted segment (else empty) and the step-size estimate carried over (<= 0:
    estimate one); samples[k:] are still to take; `empty` marks the dry tanks; `segments`
    (1,) counts the segments integrated; `inside` (5,) is the segment a pause or a full
    buffer interrupted (flag, start, stop, tank that runs dry there or -1, kind of that
    event): it is resumed exactly, as `carry` (3,) resumes RK4's stretch (stepping/rk4.rk4_segment), so that
    pausing changes nothing. `base` must be the same Segment on every call of one stretch.
    Returns (status, t, x, f, h, k, n_rows, tank)."""
    n_buf = buffer.shape[0]
    n_rows = 0
    evals0 = counters[0]
    status = REACHED_END
    tank = -1
    t0, t_stop, who, kind = t, t_end, -1, -1
    while t < t_end:
        if max_evals > 0 and counters[0] - evals0 >= max_evals:
            status = PAUSED
            break
        if fsw.counts[N_SPELLS] >= SPELL_CAPACITY - 1:
            status = PAUSED  # the caller drains the closed spells
            break
        resuming = inside[0] > 0.0
        ticked = False
        if not resuming and _tick_pending(t, grid, fsw):
            i_tick = fsw.counts[N_TICKS]
            # the reference's orbit frame reads B's acceleration under the commands held
            # before the tick (open-loop burns at t+)
            t_next = next_corner(t, grid, i_tick + 1, t_end)  # the segment after the tick
            a_N = np.zeros(3)
            if needs_acceleration(t, law, pointings):
                before = segment_between(t, t_next, base, law, busy, fsw)
                # (inlined: segment.rhs, a compiled call, would be a kernel of its own)
                a_N = derivative(t, x, m, before, np.empty(0))[X.v_BN_N:X.v_BN_N + 3]
                counters[0] += 1
            if law.feed_pressure:  # (tested here too: the call alone passes model and segment)
                read_thrusts(x, m, base, law, fsw)
            if tick(t, x[X.r_BN_N:X.r_BN_N + 3], x[X.v_BN_N:X.v_BN_N + 3], a_N,
                    x[X.sigma_BN:X.sigma_BN + 3], x[X.omega_BN_B:X.omega_BN_B + 3], law,
                    pointings, busy, fsw) == TICK_UNDEFINED:
                status = VELOCITY_VANISHED  # the velocity frame vanished: the run fails at t
                break
            # a sample at the tick instant: after the tick
            after = segment_between(t, t_next, base, law, busy, fsw)
            ticked = True
            if n_rows > 0 and sample_times[n_rows - 1] == t:
                sample_row(t, x, m, after, buffer[n_rows - 1])
                put(held[n_rows - 1], 0, fsw.row)
            elif k < samples.size and samples[k] == t and n_rows < n_buf:
                sample_row(t, x, m, after, buffer[n_rows])
                sample_times[n_rows] = t
                put(held[n_rows], 0, fsw.row)
                n_rows += 1
                k += 1
        if resuming:  # the segment interrupted on the last call, exactly as it was
            t0, t_stop, who, kind = inside[1], inside[2], int(inside[3]), int(inside[4])
            inside[0] = 0.0
        else:
            t0 = t
            f = np.empty(0)  # a corner: the RHS jumps, the stages restart
        t_next = next_corner(t0, grid, fsw.counts[N_TICKS], t_end)
        if ticked and not resuming:  # the segment after the tick, as sampled there
            seg = after
        else:
            seg = segment_between(t0, t_next, base, law, busy, fsw)
        if not resuming:
            tau, who, kind = time_to_first_empty(seg, x, m, empty, t_next - t0)
            t_stop = t0 + tau if who >= 0 else t_next
            segments[0] += 1
        n0, h0, steps0, rejected0 = n_rows, h, counters[1], counters[2]
        # a sample at the tick that ends this segment is taken after that tick, not here
        visible = samples
        j = np.searchsorted(samples, t_stop)
        if (j < samples.size and samples[j] == t_stop and fsw.counts[N_TICKS] < grid.n_ticks
                and t_stop == fsw.counts[N_TICKS] * grid.period):
            visible = samples[:j]
        left = max_evals - (counters[0] - evals0) if max_evals > 0 else 0
        if rk4 is None:
            st, t, x, f, h, k, n_rows = dop853_segment(
                t, x, f, h, t_stop, m, seg, stepper.rtol, stepper.atol, stepper.max_step,
                visible, k, buffer, n_rows, sample_times, switch_limit, counters, left)
        else:
            st, t, x, k, n_rows = rk4_segment(
                t, x, t_stop, stepper.step, m, seg, visible, k, buffer, n_rows, sample_times,
                switch_limit, counters, left, carry)
        for r in range(n0, n_rows):
            put(held[r], 0, fsw.row)
        if (st == REACHED_END and counters[1] - steps0 == 1 and counters[2] == rejected0
                and t_stop - t0 < h0):
            h = max(h, h0)  # one step, cut short by the corner and accepted: h0 still holds
        if st != REACHED_END:
            if t < t_stop and (st == PAUSED or st == BUFFER_FULL):  # resume the segment
                inside[0], inside[1], inside[2], inside[3] = 1.0, t0, t_stop, float(who)
                inside[4] = float(kind)
            status = st
            break
        if who >= 0 and t >= t_stop:
            status = TANK_EMPTY if kind == EVENT_EMPTY else LOCK_UP
            tank = who
            break
    # a sample at a tick still to run is taken again after it, on the next call
    if n_rows > 0 and sample_times[n_rows - 1] == t and _tick_pending(t, grid, fsw):
        n_rows -= 1
        k -= 1
    return status, t, x, f, h, k, n_rows, tank


# ------------------------------------------------------------------------- Python side

class ClosedLoop:
    """The flight software of one run with a [control] law, at run time: the compiled
    tick's data, the tick grid and what the summary needs (ticks, saturated spells, the
    rate watch of detumble_time). `advance` is entered once per output block."""

    def __init__(self, model, mode: int | None = None):
        from propdyn.engine.flight_software.runtime import DETUMBLE_RATE, _RateWatch
        from propdyn.engine.gnc.compiled_mapping import SATURATE_SCALE, TORQUE_PRIORITY
        from propdyn.engine.gnc.compiled_tick import from_spec
        spec = model.flight_software
        if mode is None:  # control.saturation
            mode = TORQUE_PRIORITY if spec.law.saturation == "torque_priority" else SATURATE_SCALE
        self.law, self.pointings, self.busy, self.fsw = from_spec(spec, mode)
        self.grid = tick_grid(spec.law.period, model.duration, spec.law.ramp_time)
        s = model.settings
        self.stepper = Stepper(float(s.rtol), float(s.atol), float(s.max_step), float(s.step))
        self.rk4 = None if s.method == "dop853" else True  # (closed_loop's argument)
        self.rate_watch = _RateWatch(DETUMBLE_RATE)
        self.spells: list[tuple[float, str]] = []
        self.h = 0.0  # the integrator's step-size estimate, carried across calls
        self.k = 0  # next sample to take
        self.segments = np.zeros(1, dtype=np.int64)
        self.carry = np.zeros(3)  # an RK4 stretch interrupted by a pause
        self.inside = np.zeros(5)  # a segment interrupted by a pause or a full buffer
        self.f = np.empty(0)  # the derivative there

    def advance(self, run, base, t, x, t_end, counters, max_evals, on_block):
        """One compiled call from t towards t_end; `on_block(times, rows)` gets its samples
        (diagnostics row + held flight-software row). Returns (status, t, x, tank)."""
        buf, times = run.buffer, run.buffer_times
        held = self._held(len(buf))
        status, t, x, self.f, self.h, self.k, n, tank = closed_loop(
            t, x, self.f, self.h, t_end, run.model.kernel, base, self.law, self.pointings,
            self.busy, self.fsw, self.grid, self.stepper, self.rk4, run.samples, self.k,
            buf, held, times, PENDULUM_SWITCH_LIMIT, counters, self.segments, max_evals,
            run.empty, self.inside, self.carry)
        if n:
            rows = np.hstack([buf[:n], held[:n]])
            self.rate_watch.observe(times[:n], np.linalg.norm(rows[:, O.omega_BN_B:O.omega_BN_B + 3], axis=1))
            on_block(times[:n], rows)
        from propdyn.engine.gnc.compiled_tick import drain_spells
        self.spells += drain_spells(self.fsw)
        return status, t, x, tank

    def row_at(self, run, base, t, x):
        """The sample row (diagnostics + held flight-software row) of state x at t."""
        seg = segment_between(t, t, base, self.law, self.busy, self.fsw)
        return np.concatenate((outputs(t, x, run.model.kernel, seg, run.n_out), self.fsw.row))

    def _held(self, n):
        from propdyn.engine.gnc.compiled_tick import ROW_SIZE
        if getattr(self, "_held_buf", None) is None or len(self._held_buf) != n:
            self._held_buf = np.empty((n, ROW_SIZE))
        return self._held_buf

    def events(self) -> list[tuple[float, str]]:
        from propdyn.engine.gnc.compiled_tick import spell_events
        return self.spells + spell_events(self.fsw)

    def summary(self) -> dict[str, float]:
        from propdyn.engine.gnc.compiled_tick import N_SATURATED, N_TICKS
        import math
        row = self.fsw.row
        out = {"control_ticks": float(self.fsw.counts[N_TICKS]),
               "control_saturated_ticks": float(self.fsw.counts[N_SATURATED]),
               "final_angle_to_reference_deg": math.degrees(
                   4.0 * math.atan(float(np.linalg.norm(row[0:3])))),
               "final_rate_to_reference_deg_s": math.degrees(float(np.linalg.norm(row[3:6])))}
        if self.rate_watch.started_above:
            out["detumble_time"] = self.rate_watch.crossing
        return out

    def advance_scipy(self, run, base, t, x, t_end, step, on_block):
        """scipy's RK45 (the independent integrator) under the same compiled flight software,
        entered from Python at each tick and corner: `step(seg, t0, x, t1, on_sample)`
        integrates one segment (stopping early for a change of coordinates) and returns
        (t, x). Returns (status, t, x, tank) as `advance`."""
        k, law, fsw, grid = run.model.kernel, self.law, self.fsw, self.grid
        held: list[tuple[float, np.ndarray]] = []

        def emit(ts, row):
            held.append((ts, np.concatenate([row, fsw.row])))

        while t < t_end:
            i_tick = int(fsw.counts[N_TICKS])
            if _tick_pending(t, grid, fsw):
                t_next = next_corner(t, grid, i_tick + 1, t_end)
                a_N = np.zeros(3)
                if needs_acceleration(t, law, self.pointings):
                    before = segment_between(t, t_next, base, law, self.busy, fsw)
                    a_N = rhs(t, x, k, before)[X.v_BN_N:X.v_BN_N + 3]
                read_thrusts(x, k, base, law, fsw)
                if tick(t, x[X.r_BN_N:X.r_BN_N + 3], x[X.v_BN_N:X.v_BN_N + 3], a_N,
                        x[X.sigma_BN:X.sigma_BN + 3], x[X.omega_BN_B:X.omega_BN_B + 3], law,
                        self.pointings, self.busy, fsw) == TICK_UNDEFINED:
                    status, tank = VELOCITY_VANISHED, -1
                    break
                after = segment_between(t, t_next, base, law, self.busy, fsw)
                if held and held[-1][0] == t:  # the sample at the tick: after it
                    held.pop()
                    emit(t, outputs(t, x, k, after, run.n_out))
                elif self.k < len(run.samples) and run.samples[self.k] == t:
                    emit(t, outputs(t, x, k, after, run.n_out))
                    self.k += 1
            t_next = next_corner(t, grid, int(fsw.counts[N_TICKS]), t_end)
            seg = segment_between(t, t_next, base, law, self.busy, fsw)
            tau, who, kind = time_to_first_empty(seg, x, k, run.empty, t_next - t)
            t_stop = t + tau if who >= 0 else t_next
            self.segments[0] += 1
            t, x = step(seg, t, x, t_stop, lambda ts, xs, seg=seg: emit(
                ts, outputs(ts, xs, k, seg, run.n_out)))
            self.k = int(np.searchsorted(run.samples, t, side="right"))
            if run.impact is not None:  # scipy's stepper stopped at the surface
                status, tank = SURFACE_IMPACT, -1
                break
            if who >= 0 and t >= t_stop:
                status, tank = (TANK_EMPTY if kind == EVENT_EMPTY else LOCK_UP), who
                break
        else:
            status, tank = REACHED_END, -1
        if held and held[-1][0] == t and _tick_pending(t, grid, fsw):
            held.pop()  # taken again after the tick
            self.k -= 1
        if held:
            times = np.array([h[0] for h in held])
            rows = np.array([h[1] for h in held])
            self.rate_watch.observe(times, np.linalg.norm(rows[:, O.omega_BN_B:O.omega_BN_B + 3], axis=1))
            on_block(times, rows)
        from propdyn.engine.gnc.compiled_tick import drain_spells
        self.spells += drain_spells(fsw)
        return status, t, x, tank
