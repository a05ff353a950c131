"""The one entry point: simulate(model, sink) — segments between discontinuities, streamed.

    from propdyn.engine.simulate import compile_model, simulate
    model = compile_model(scenario)
    result = simulate(model)            # MemorySink -> Result; or simulate(model, HDF5Sink(...))

Discontinuities are known before each segment starts: burn on/off and ramp corners, valve
switches, and the instant a tank runs dry (its mass is a quadratic in time within a segment,
located in closed form, so a tank stops exactly when empty and no mass goes negative).
A run with a [control] law adds the ticks and their ramp corners: between two of the
discontinuities above, the compiled closed loop (compiled_closed_loop.py) runs them all.
"""

from __future__ import annotations

import time as wallclock
from typing import Callable

import numpy as np

from propdyn.engine.compile import CompiledModel, compile_model
from propdyn import run_control
from propdyn.engine.flight_software.runtime import FlightSoftware, HeldOutputWriter
from propdyn.engine.manoeuvres import BurnLedger
from propdyn.engine.model import POINT_FREE, Segment, new_workspace
from propdyn.engine.output import MemorySink, Result, RunStats, Sink
from propdyn.engine.dynamics import slaved_state
from propdyn.engine.effectors.pressurisation import (
    EVENT_EMPTY, EVENT_LOCKUP, affine_tank_event, corner_mass, next_tank_event,
)
from propdyn.engine.schedule import breakpoints, mixing_at, throttles
from propdyn.engine.series import SeriesWriter, conserved_quantities, series_layout
from propdyn.engine.stepping.dop853 import dop853_segment
from propdyn.engine.stepping.rk4 import rk4_segment
from propdyn.engine.stepping.scipy_rk45 import advance_adaptive
from propdyn.engine.stepping.segment import (
    N_COUNTERS, NOT_FINITE, REACHED_END, STEP_TOO_SMALL, SURFACE_IMPACT, VELOCITY_VANISHED,
    Counters, outputs, rhs,
)
from propdyn.engine.stepping.switches import (
    PENDULUM_SWITCH_LIMIT, needs_switch, shadow_if_long, switch_pendulum_frames,
)

__all__ = ["compile_model", "simulate", "run", "Segment"]

CHUNK = 2048  # samples per chunk handed to the sink
WORK_PER_CALL = 2000  # RHS evaluations per call into the compiled loops (~10-50 ms): between
#                       calls, stop requests are honoured (run_control.check)
MAX_STEPS = 20_000_000  # a run needing more integration steps than this is stuck


class StepSizeCollapsed(RuntimeError):
    """The integrator's step became negligible next to t, or the step budget ran out."""


class NotFinite(FloatingPointError):
    """A state or derivative became NaN or infinite."""


class PointingUndefined(RuntimeError):
    """A burn pointed along the velocity reached a vanishing velocity (events.py)."""


class _Run:
    """Mutable state of one run: the discrete state (empty tanks, pendulum frames), the clock."""

    def __init__(self, model: CompiledModel):
        self.model = model
        k = model.kernel
        self.empty = np.zeros(k.tanks.n, dtype=bool)
        self.pend_P_B = model.pend_P0_B.copy()
        self.counters = Counters()
        self.frame_switches = 0
        self.log: list[tuple[float, str]] = []  # (time, text) of the events told (events())
        self.scheduled = scheduled_events(model)  # burn start/stop, valve switches: (t, text)
        self.segments = 0
        self.samples = np.append(np.arange(0.0, model.duration, model.output_interval),
                                 model.duration)
        self.samples = np.unique(self.samples)
        self.n_out = k.at.n_out
        self.buffer = np.empty((CHUNK, self.n_out))  # sample rows from the compiled loops
        self.buffer_times = np.empty(CHUNK)
        self.fsw = FlightSoftware(model)  # [control]: fsw.loop; pointed burns: fsw.pointing
        self.ledger = BurnLedger(model)
        self.t = 0.0  # reached so far (for the message of a run that stops)
        self.work = new_workspace(k)  # what every evaluation fills (model.Workspace)
        self.progress: Callable[[float, float], None] | None = None  # told after every call
        self.impact: float | None = None  # the instant of a surface impact, which ends the run

    def segment(self, t0: float, t1: float, shared_frames: bool = False) -> Segment:
        """The open-loop segment (t0, t1): burns, [A], pendulum frames (the run's own array
        with `shared_frames`: the closed loop switches them in place), slaved pointing."""
        m = self.model
        a, b = throttles(m.burns, m.ramp_times, m.kernel.thrusters.n, t0, t1)
        a[m.leak_start <= t0] = 1.0  # open leaks (nozzles after the thrusters, issue 16)
        A = mixing_at(m.A0, m.valves, t0)
        # a mixture (bipropellant) thruster stops when any of its tanks is empty
        A[:, m.mixture & (A[self.empty, :] > 0.0).any(axis=0)] = 0.0
        A[self.empty, :] = 0.0
        mode, R = self.fsw.pointing(t0, t1)  # prescribed pointing: slaved attitude
        frames = self.pend_P_B if shared_frames else self.pend_P_B.copy()
        return Segment(t0, a, b, A, frames, np.zeros(3), np.zeros(3), self.work, mode, R)

    def reached(self, t: float) -> None:
        """The scheduled events at or before t have happened."""
        while self.scheduled and self.scheduled[0][0] <= t:
            self.log.append(self.scheduled.pop(0))

    def events(self) -> list[str]:
        """Every event, in time order: `t=<s> s: <what>` (docs/results.md)."""
        log = sorted(self.log + self.fsw.events(), key=lambda e: e[0])
        return [f"t={t:.9g} s: {text}" for t, text in log]

    def next_tank_event(self, seg: Segment, x: np.ndarray,
                        horizon: float) -> tuple[float, int, int]:
        """(tau, tank, kind): the first tank to run dry or lock up within `horizon`."""
        k = self.model.kernel
        if not k.tanks.n:
            return np.inf, -1, -1  # (no tank-event kernel is then compiled)
        find = next_tank_event if k.kinds.pressure_fed else affine_tank_event
        return find(seg.t0, seg.thr_a, seg.thr_b, seg.A, x[self.model.layout.tanks].copy(),
                    k.pressure, k.thrusters, self.empty, horizon)

    def tank_event(self, x: np.ndarray, t: float, tank: int, kind: int) -> None:
        """At a tank event: its mass set exactly to the corner (0, or the lock-up mass)."""
        x[self.model.layout.tanks.start + tank] = corner_mass(self.model.kernel.pressure, tank,
                                                              kind)
        name = self.model.tank_names[tank]
        if kind == EVENT_EMPTY:  # its thrusters lose that feed
            self.empty[tank] = True
            self.log.append((t, f"tank '{name}' empty"))
            m = self.model
            A = mixing_at(m.A0, m.valves, t)
            for j in np.flatnonzero(m.mixture & (A[tank] > 0.0)):
                self.log.append((t, f"thruster '{m.thruster_names[j]}' stopped: tank "
                                    f"'{name}' of its mixture is empty"))
        else:
            self.log.append((t, f"tank '{name}' regulator lock-up"))


def simulate(model: CompiledModel, sink: Sink | None = None,
             progress: Callable[[float, float], None] | None = None) -> Result | None:
    """Run the compiled model; stream to `sink` (default: in memory, returns the Result)."""
    memory = sink is None
    sink = MemorySink() if memory else sink
    run = _Run(model)
    run.progress = progress
    writer = HeldOutputWriter(SeriesWriter(model, sink, CHUNK), run.fsw,
                              lambda t, x, seg: _sample_row(run, seg, t, x))
    sink.begin(series_layout(model))
    wall0 = wallclock.perf_counter()
    try:
        _integrate(run, writer, progress)
        writer.flush()
    except run_control.RunStopped as stop:  # asked to stop: failed, with every sample so far
        writer.flush()
        sink.fail(f"{stop.reason} at t = {run.t:.6g} s", _stats(run, wall0),
                  _summary(run, writer))
        raise
    except Exception as exc:  # a failed run keeps what it has, marked failed
        run_control.reraise_compile_interrupt(exc)  # a signal's stop, seen as numba's error
        writer.flush()
        stats = _stats(run, wall0)
        sink.fail(f"{type(exc).__name__}: {exc}", stats, _summary(run, writer))
        if memory:
            return sink.result
        raise
    sink.finish(_stats(run, wall0), _summary(run, writer))
    return sink.result if memory else None


def run(scenario, sink: Sink | None = None, progress=None) -> Result | None:
    """Scenario (pydantic) in, Result out: the Python API the CLI uses."""
    return simulate(compile_model(scenario), sink, progress)


def _summary(run: _Run, writer: SeriesWriter) -> dict[str, float]:
    summary = writer.summary(run.empty, conserved_quantities(run.model))
    if run.model.kernel.pendulums.n:
        summary["pendulum_frame_switches"] = float(run.frame_switches)
    summary.update(run.fsw.summary())
    summary.update(run.ledger.summary(writer.first, writer.last, writer.index))
    if run.impact is not None:
        summary["surface_impact_time"] = run.impact
    return summary


def _stats(run: _Run, wall0: float) -> RunStats:
    c = run.counters
    return RunStats(c.rhs_evaluations, c.steps, c.rejected_steps,
                    wallclock.perf_counter() - wall0, run.segments, run.events())


def _integrate(run: _Run, writer: "SeriesWriter", progress) -> None:
    if run.fsw.loop is not None:
        _integrate_closed_loop(run, writer, progress)
        return
    model = run.model
    k = model.kernel
    x = model.x0.copy()
    bps = breakpoints(model.burns, model.ramp_times, model.valves, model.duration,
                      model.leak_start[np.isfinite(model.leak_start)])
    first_end = bps[1] if len(bps) > 1 else model.duration
    run.ledger.mark(0.0, x)
    seg = run.segment(0.0, first_end)
    _first_sample(run, seg, x, writer)
    t = 0.0
    for t_next in bps[1:]:
        while t < t_next:
            run_control.check()
            run.ledger.mark(t, x)
            seg = run.segment(t, t_next)
            writer.release(t, x, seg)  # a sample at a pointing start: after the jump
            tau, tank, kind = run.next_tank_event(seg, x, t_next - t)
            t_stop = t + tau if tank >= 0 else t_next
            t, x = _advance(run, seg, t, x, t_stop, writer)
            run.t = t
            shadow_if_long(x)  # changes of coordinates, not of physics (eqs. 66; 73-74)
            run.frame_switches += switch_pendulum_frames(x, k, seg)
            run.pend_P_B[:] = seg.pend_P_B
            run.reached(t)
            if run.impact is not None:
                break
            if tank >= 0 and t >= t_stop:  # exactly empty, or at lock-up
                run.tank_event(x, t, tank, kind)
            if progress is not None:
                progress(t, model.duration)
        if run.impact is not None:
            _surface_impact(run, t, lambda: outputs(t, x, k, seg, run.n_out), writer)
            break
    run.ledger.mark(t, x)
    run.ledger.close(t, x)  # burns still on at the end of the run are cut there
    run.reached(t)


def _first_sample(run: _Run, seg: Segment, x: np.ndarray, writer) -> None:
    """The sample at t = 0, taken by the compiled stepper the run uses (`_sample_row`)."""
    writer.sample(0.0, _sample_row(run, seg, 0.0, x))


def _sample_row(run: _Run, seg: Segment, t: float, x: np.ndarray) -> np.ndarray:
    """The output row of the sample due at t (a time of run.samples) from the state x there,
    taken by the compiled stepper the run uses, called on the empty stretch [t, t] (it takes
    a sample due at its start): no kernel of its own to compile, about 2 s of a cold first
    run (issue 12). scipy's RK45 takes it through `outputs`."""
    k, s = run.model.kernel, run.model.settings
    if s.method not in ("dop853", "rk4"):
        return outputs(t, x, k, seg, run.n_out)
    i = int(np.searchsorted(run.samples, t))
    if i == len(run.samples) or run.samples[i] != t:
        raise ValueError(f"no sample is due at t = {t!r}")
    counters = np.zeros(N_COUNTERS, dtype=np.int64)  # (its RHS evaluation is not the run's)
    # the argument types of _advance_compiled's calls: the same specialisation
    if s.method == "dop853":
        n = dop853_segment(t, x, np.empty(0), 0.0, t, k, seg, s.rtol, s.atol, s.max_step,
                           run.samples, i, run.buffer, 0, run.buffer_times,
                           PENDULUM_SWITCH_LIMIT, counters, WORK_PER_CALL)[-1]
    else:
        n = rk4_segment(t, x, t, s.step, k, seg, run.samples, i, run.buffer, 0,
                        run.buffer_times, PENDULUM_SWITCH_LIMIT, counters, WORK_PER_CALL,
                        np.zeros(3))[-1]
    if n != 1 or run.buffer_times[0] != t:  # (not an assert: -O would drop it, silently)
        raise RuntimeError(f"the stepper took {n} samples on [{t!r}, {t!r}], not the one due")
    return run.buffer[0].copy()


def _surface_impact(run: _Run, t: float, row: Callable[[], np.ndarray], writer) -> None:
    """The run ends at the surface (docs/results.md): told, in the summary, and the state at
    the impact (`row()`) is the last sample."""
    run.log.append((t, f"surface impact: |r_BN_N| reached the central body's radius "
                       f"{run.model.kernel.gravity.surface:.9g} m; the run ends here"))
    if writer.last_time < t:
        writer.sample(t, row())


def _integrate_closed_loop(run: _Run, writer, progress) -> None:
    """A run with a [control] law: between the open-loop discontinuities (burn corners, valve
    switches, tanks running dry) the compiled closed loop (compiled_closed_loop) runs every
    tick and segment; Python is entered once per output block or work budget."""
    from propdyn.engine.compiled_closed_loop import LOCK_UP, TANK_EMPTY  # open-loop runs skip it

    model, loop = run.model, run.fsw.loop
    x = model.x0.copy()
    bps = breakpoints(model.burns, model.ramp_times, model.valves, model.duration,
                      model.leak_start[np.isfinite(model.leak_start)])
    counters = np.zeros(N_COUNTERS, dtype=np.int64)
    scipy_step = _scipy_step(run) if model.settings.method not in ("dop853", "rk4") else None
    t = 0.0
    try:
        for t_next in bps[1:]:
            base = None  # one Segment per stretch: a resumed call computes what it would have
            while t < t_next:
                run_control.check()
                if base is None:
                    run.ledger.mark(t, x)
                    base = run.segment(t, t_next, shared_frames=True)  # open loop, [A], frames
                if scipy_step is None:
                    status, t, x, tank = loop.advance(run, base, t, x, t_next, counters,
                                                      WORK_PER_CALL, writer.block)
                else:
                    status, t, x, tank = loop.advance_scipy(run, base, t, x, t_next,
                                                            scipy_step, writer.block)
                run.t = t
                if status == NOT_FINITE:
                    raise NotFinite(_not_finite_message(run, base, t, x))
                if status == STEP_TOO_SMALL:
                    raise StepSizeCollapsed(f"step size collapsed at t = {t:.9g} s")
                if status == VELOCITY_VANISHED:  # at a tick following the velocity
                    raise PointingUndefined(_vanished_message(run, t))
                if run.counters.steps + int(counters[1]) > MAX_STEPS:
                    raise StepSizeCollapsed(f"step budget exceeded ({MAX_STEPS} steps) at "
                                            f"t = {t:.9g} s: the run is stuck (stiff or unstable)")
                if status == SURFACE_IMPACT:
                    run.impact = t
                    run.reached(t)
                    _surface_impact(run, t, lambda: loop.row_at(run, base, t, x), writer)
                    break
                if status in (TANK_EMPTY, LOCK_UP):
                    run.tank_event(x, t, tank, EVENT_EMPTY if status == TANK_EMPTY
                                   else EVENT_LOCKUP)
                    base = None  # an empty tank's rows of [A] are zero from here
                run.reached(t)
                if progress is not None:
                    progress(t, model.duration)
            if run.impact is not None:
                break
        run.ledger.mark(t, x)
        run.ledger.close(t, x)  # burns still on at the end of the run are cut there
        run.reached(t)
    finally:
        run.counters.rhs_evaluations += int(counters[0])
        run.counters.steps += int(counters[1])
        run.counters.rejected_steps += int(counters[2])
        run.frame_switches += int(counters[4])
        run.segments += int(loop.segments[0])


def _scipy_step(run: _Run):
    """One segment of scipy's RK45 for the closed loop, with the coordinate switches."""
    model = run.model
    k = model.kernel

    def step(seg, t0, x, t1, on_sample):
        t, x = _advance_scipy(run, seg, t0, x, t1, on_sample)
        shadow_if_long(x)
        run.frame_switches += switch_pendulum_frames(x, k, seg)
        return t, x
    return step


def scheduled_events(model: CompiledModel) -> list[tuple[float, str]]:
    """Burn starts and stops (per thruster; a ramping thruster stops when its ramp-down
    ends), burns cut at the end of the run or never started, and valve switches."""
    events = []
    end = model.duration
    for i, b in enumerate(model.burns):
        who = f"burn {i} (thruster '{model.thruster_names[b.thruster]}')"
        stop = b.start + b.duration + float(model.ramp_times[b.thruster])
        if b.start >= end:
            events.append((end, f"{who} not fired: it starts at {b.start:.9g} s, after the "
                                f"end of the run"))
            continue
        events.append((b.start, f"{who} start, throttle {b.throttle:g}"))
        if stop <= end:
            events.append((stop, f"{who} stop"))
        else:
            events.append((end, f"{who} cut at the end of the run: {end - b.start:.9g} s of "
                                f"{b.duration:.9g} s fired"))
    for j in np.flatnonzero(np.isfinite(model.leak_start)):
        if model.leak_start[j] < end:
            events.append((float(model.leak_start[j]),
                           f"leak '{model.thruster_names[j]}' open"))
    for v in model.valves:
        if np.isfinite(model.leak_start[v.thruster]):
            continue  # a leaking line following its thruster's valve (compile._valves)
        feed = ", ".join(f"{model.tank_names[i]} {share:g}" for i, share in enumerate(v.column)
                         if share != 0.0)
        events.append((v.time, f"valve switch: thruster '{model.thruster_names[v.thruster]}' "
                               f"fed by {feed or 'no tank'}"))
    return sorted(events, key=lambda e: e[0])


def _advance(run: _Run, seg: Segment, t0: float, x: np.ndarray, t1: float,
             writer: "SeriesWriter") -> tuple[float, np.ndarray]:
    model = run.model
    if t1 <= t0:
        return t0, x
    run.segments += 1
    if model.settings.method == "dop853":
        t, x = _advance_compiled(run, seg, t0, x, t1, writer, adaptive=True)
    elif model.settings.method == "rk4":
        t, x = _advance_compiled(run, seg, t0, x, t1, writer, adaptive=False)
    else:
        t, x = _advance_scipy(run, seg, t0, x, t1, lambda ts, xs: writer.sample(
            ts, outputs(ts, xs, model.kernel, seg, run.n_out)))
    run.pend_P_B[:] = seg.pend_P_B  # frame switches made inside the compiled loop
    if seg.point_mode != POINT_FREE:  # slaved attitude: the state leaves with the reference's
        x = slaved_state(t, x, model.kernel, seg)
    return t, x


def _advance_compiled(run: _Run, seg: Segment, t0: float, x: np.ndarray, t1: float,
                      writer: "SeriesWriter", adaptive: bool) -> tuple[float, np.ndarray]:
    """The compiled loops (stepping/dop853.py, rk4.py): whole segment in nopython mode,
    samples into a buffer that is handed to the sink whenever it fills."""
    k, s = run.model.kernel, run.model.settings
    counters = np.zeros(N_COUNTERS, dtype=np.int64)
    i = int(np.searchsorted(run.samples, t0, side="right"))
    f, h = np.empty(0), 0.0  # a segment starts afresh: derivative and first step re-estimated
    carry = np.zeros(3)  # an RK4 stretch interrupted by a pause
    t = t0
    steps_before = run.counters.steps
    try:
        while True:
            if adaptive:
                status, t, x, f, h, i, n = dop853_segment(
                    t, x, f, h, t1, k, seg, s.rtol, s.atol, s.max_step, run.samples, i,
                    run.buffer, 0, run.buffer_times, PENDULUM_SWITCH_LIMIT, counters,
                    WORK_PER_CALL)
            else:
                status, t, x, i, n = rk4_segment(
                    t, x, t1, s.step, k, seg, run.samples, i, run.buffer, 0, run.buffer_times,
                    PENDULUM_SWITCH_LIMIT, counters, WORK_PER_CALL, carry)
            run.t = t
            writer.block(run.buffer_times[:n], run.buffer[:n])
            if run.progress is not None:  # after every bounded call: a long coast moves too
                run.progress(t, run.model.duration)
            if status == NOT_FINITE:
                raise NotFinite(_not_finite_message(run, seg, t, x))
            if status == STEP_TOO_SMALL:
                raise StepSizeCollapsed(f"step size collapsed at t = {t:.9g} s (h = {h:.3g} s)")
            if status == VELOCITY_VANISHED:
                raise PointingUndefined(_vanished_message(run, t))
            if status == SURFACE_IMPACT:
                run.impact = t
                break
            if status == REACHED_END:
                break
            if steps_before + int(counters[1]) > MAX_STEPS:
                raise StepSizeCollapsed(f"step budget exceeded ({MAX_STEPS} steps) at "
                                        f"t = {t:.9g} s: the run is stuck (stiff or unstable)")
            run_control.check()  # between calls: a stop request ends the run here
    finally:
        run.counters.rhs_evaluations += int(counters[0])
        run.counters.steps += int(counters[1])
        run.counters.rejected_steps += int(counters[2])
        run.frame_switches += int(counters[4])
    return t, x


def _vanished_message(run: _Run, t: float) -> str:
    """Name the burn pointed along a velocity that vanished at t."""
    from propdyn.engine.effectors.pointing import VELOCITY_FLOOR

    m = run.model
    burns = [p.burn for p in run.fsw.pointings if p.along_velocity and p.start <= t <= p.stop]
    relative = "the central body" if m.kernel.gravity.model else "N"
    where = (f"which vanishes at t = {t:.9g} s (|v_BN_N| relative to {relative} fell to "
             f"{VELOCITY_FLOOR:g} m/s)")
    law = m.flight_software.law if m.flight_software is not None else None
    if not burns and law is not None and law.reference == "velocity":
        return (f'the [control] reference "velocity" follows the velocity, {where}: the '
                "reference frame is undefined there")
    who = ", ".join(f"burn {i} (thruster '{m.thruster_names[m.burns[i].thruster]}')"
                    for i in burns) or "a burn"
    return f"{who} points along the velocity, {where}: the burn's attitude is undefined there"


def _not_finite_message(run: _Run, seg: Segment, t: float, x: np.ndarray) -> str:
    """Name the first quantity that is not finite: in the state, else in its derivative."""
    names = run.model.layout.state_names()
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        return f"{names[bad[0]]} is not finite at t = {t:.9g} s"
    bad = np.flatnonzero(~np.isfinite(rhs(t, x, run.model.kernel, seg)))
    if bad.size:
        return f"the rate of {names[bad[0]]} is not finite at t = {t:.9g} s"
    return f"the integrator's error estimate is not finite at t = {t:.9g} s"


def _advance_scipy(run: _Run, seg: Segment, t0: float, x: np.ndarray, t1: float,
                   sample) -> tuple[float, np.ndarray]:
    """RK45 through scipy's stepper (a second, independent implementation to compare with);
    `sample(t, x)` takes each sample's state."""
    model = run.model
    k = model.kernel
    resume = run.counters.last_step or None  # resuming after a switch: keep the step size
    run.counters.last_step = 0.0
    t, x = advance_adaptive(k, seg, t0, x, t1, run.samples, model.settings, sample,
                            lambda y: needs_switch(y, k), run.counters, first_step=resume)
    event, run.counters.event = run.counters.event, 0
    if event == VELOCITY_VANISHED:
        raise PointingUndefined(_vanished_message(run, t))
    if event == SURFACE_IMPACT:
        run.impact = t
    return t, x
