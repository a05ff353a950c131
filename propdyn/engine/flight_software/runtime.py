"""The flight software at run time: FlightSoftware (the closed loop of a [control] law, or the
slaved pointing of prescribed burns), the rate watch of the summary's detumble_time, and the
output writer that holds back a sample at the start of a slaved pointing. The spec it runs
is spec.py."""

from __future__ import annotations

import math

import numpy as np

from propdyn.engine.flight_software.spec import FlightSoftwareSpec
from propdyn.engine.gnc.mrp import mrp_to_dcm
from propdyn.engine.model import POINT_FIXED, POINT_FREE, POINT_VELOCITY

DETUMBLE_RATE = math.radians(0.1)  # [rad/s] |omega_BN| of a de-tumbled spacecraft


class FlightSoftware:
    """The flight software of one run, at run time.

    With a [control] law it is the compiled closed loop (compiled_closed_loop.ClosedLoop,
    `loop`): simulate hands it each stretch between open-loop discontinuities and it runs
    every tick, ramp and segment inside compiled code. Without one, a pointed burn slaves the
    attitude to its frame for its window (`pointing`; no ticks). Without a spec: nothing."""

    def __init__(self, model):
        spec: FlightSoftwareSpec | None = getattr(model, "flight_software", None)
        self.law = spec.law if spec is not None else None
        self.loop = None
        if self.law is not None:
            from propdyn.engine.compiled_closed_loop import ClosedLoop
            self.loop = ClosedLoop(model)
        self.pointings = spec.pointings if spec is not None and self.law is None else ()
        self.point_starts = {p.start for p in self.pointings}

    @property
    def has_control(self) -> bool:
        return self.law is not None

    def tick_pending_at(self, t: float) -> bool:
        """The start of a slaved pointing at t: its sample shows the state after the jump to
        the burn's frame (HeldOutputWriter holds it back until that segment is known)."""
        return t in self.point_starts

    def pointing(self, t0: float, t1: float) -> tuple[int, np.ndarray | None]:
        """(Segment.point_mode, point_R) of a segment (t0, t1): a pointed burn without
        [control] slaves the attitude (burn windows are segment boundaries). A run without
        pointed burns gives point_R None in every segment (its kernels have no slaved
        passes); one with them an array in every segment (one compiled form per run)."""
        t = 0.5 * (t0 + t1)
        for p in self.pointings:
            if p.start <= t < p.stop:
                if p.along_velocity:
                    return POINT_VELOCITY, np.ascontiguousarray(p.RP)
                return POINT_FIXED, np.ascontiguousarray(p.RP @ mrp_to_dcm(p.sigma_PN))
        return POINT_FREE, (np.eye(3) if self.pointings else None)

    def events(self) -> list[tuple[float, str]]:
        """(time, text) of the controller's saturated spells."""
        return self.loop.events() if self.loop is not None else []

    def summary(self) -> dict[str, float]:
        return self.loop.summary() if self.loop is not None else {}


class _RateWatch:
    """First time |omega| falls below a threshold (linear between samples), NaN if never."""

    def __init__(self, threshold: float):
        self.threshold = threshold
        self.started_above = False
        self.crossing = math.nan
        self.last: tuple[float, float] | None = None

    def observe(self, times: np.ndarray, rates: np.ndarray) -> None:
        for t, w in zip(times, rates):
            if self.last is None:
                self.started_above = w >= self.threshold
            elif math.isnan(self.crossing) and self.started_above and w < self.threshold:
                t0, w0 = self.last
                self.crossing = float(t0 + (t - t0) * (w0 - self.threshold) / (w0 - w))
            self.last = (float(t), float(w))
            if not self.started_above or not math.isnan(self.crossing):
                return  # nothing more to learn from the later samples


class HeldOutputWriter:
    """Wraps a SeriesWriter: holds back a sample that falls on the start of a slaved pointing
    until the segment starting there is known (`release`: the sample shows the state after
    the jump to the burn's frame). The closed loop's rows carry their held flight-software
    values already (compiled_closed_loop)."""

    def __init__(self, writer, fsw: FlightSoftware, sample_row):
        # sample_row(t, x, seg): the output row of the sample due at t (simulate._sample_row)
        self.writer, self.fsw, self.sample_row = writer, fsw, sample_row
        self.pending: float | None = None

    def block(self, times: np.ndarray, rows: np.ndarray, hold: bool = True) -> None:
        if hold and len(times) and self.fsw.tick_pending_at(float(times[-1])):
            self.pending = float(times[-1])
            times, rows = times[:-1], rows[:-1]
        if len(times):
            self.writer.block(times, rows)

    def sample(self, t: float, row: np.ndarray) -> None:
        self.block(np.array([t]), row[None, :])

    def release(self, t: float, x: np.ndarray, seg) -> None:
        """The sample held back at t, from the state and the segment starting at t."""
        if self.pending is not None and self.pending == t:
            self.pending = None
            row = self.sample_row(t, x, seg)
            self.block(np.array([t]), row[None, :], hold=False)

    def __getattr__(self, name):
        return getattr(self.writer, name)
