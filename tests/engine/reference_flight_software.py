"""The Python flight software: the reference the compiled one (engine/gnc/compiled_*.py,
engine/compiled_closed_loop.py) is proven against (tests/engine/gnc/test_gnc_compiled.py).

It was propdyn's live flight software until issue 11 moved the whole closed loop into
compiled code; it is kept here, unchanged in what it computes, as an independent
implementation: references and tracking errors through gnc/references.py and feedback.py,
the mapping through gnc/force_mapping.ThrusterForceMapping (scipy's NNLS), held throttles and
ramps, the saturation log. One difference is deliberate: a controlled thruster a burn takes
over gets its share dropped here, while the compiled mapping re-plans the others (issue 11).
"""

from __future__ import annotations

import math

import numpy as np

from propdyn.engine.effectors.hub import X
from propdyn.engine.flight_software.runtime import DETUMBLE_RATE, _RateWatch
from propdyn.engine.flight_software.spec import ControlLaw, FlightSoftwareSpec, Pointing
from propdyn.engine.gnc.feedback import limit_torque, mrp_feedback, tracking_errors
from propdyn.engine.gnc.mrp import dcm_to_mrp, mrp_to_dcm
from propdyn.engine.gnc.references import (
    constant_spin, hill_frame, inertial_hold, velocity_aligned,
)
from propdyn.engine.model import POINT_FIXED, POINT_FREE, POINT_VELOCITY


def pointing_reference(p: Pointing, r_N, v_N, a_N) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_RN, omega_RN_N) of the body attitude that puts the thrust along P's axis 1."""
    if p.along_velocity:
        sigma_PN, omega = velocity_aligned(r_N, v_N, a_N)
    else:
        sigma_PN, omega = p.sigma_PN, np.zeros(3)
    return dcm_to_mrp(p.RP @ mrp_to_dcm(sigma_PN)), omega


def law_reference(law: ControlLaw, t, r_N, v_N, a_N) -> tuple[np.ndarray, np.ndarray]:
    if law.reference == "inertial":
        return inertial_hold(law.sigma_RN)
    if law.reference == "spin":
        rate = float(np.linalg.norm(law.omega_RN_N))
        if rate == 0.0:
            return inertial_hold(law.sigma_RN)
        return constant_spin(law.sigma_RN, law.omega_RN_N / rate, rate, t)
    if law.reference == "velocity":
        return velocity_aligned(r_N, v_N, a_N)
    return hill_frame(r_N, v_N, a_N)  # nadir


def _needs_acceleration(law: ControlLaw | None, pointing: Pointing | None) -> bool:
    if pointing is not None:
        return pointing.along_velocity
    return law is not None and law.reference in ("velocity", "nadir")


class _HeldThrottles:
    """Zero-order hold of the controlled thrusters' levels, with ramps between levels."""

    def __init__(self, ramp_time: np.ndarray):
        self.ramp = ramp_time
        self.t0 = 0.0
        self.start = np.zeros(len(ramp_time))
        self.target = np.zeros(len(ramp_time))

    def _progress(self, t: float) -> np.ndarray:
        ramping = self.ramp > 0.0
        done = np.ones(len(self.ramp))
        done[ramping] = np.clip((t - self.t0) / self.ramp[ramping], 0.0, 1.0)
        return done

    def level(self, t: float) -> np.ndarray:
        return self.start + (self.target - self.start) * self._progress(t)

    def slope(self, t: float) -> np.ndarray:
        moving = (self.ramp > 0.0) & (t > self.t0) & (t < self.t0 + self.ramp)
        out = np.zeros(len(self.ramp))
        out[moving] = (self.target - self.start)[moving] / self.ramp[moving]
        return out

    def retarget(self, t: float, target: np.ndarray) -> None:
        self.start = self.level(t)
        self.t0 = t
        self.target = target



class FlightSoftware:
    """The software of one run. Without a spec it does nothing (no ticks, no commands)."""

    def __init__(self, model):
        self.spec: FlightSoftwareSpec | None = getattr(model, "flight_software", None)
        self.n_thr = model.kernel.thrusters.n
        self.duration = model.duration
        self.law = self.spec.law if self.spec else None
        self.ticks = self._tick_times()
        self.i_tick = 0
        self.sigma_BR = np.zeros(3)
        self.omega_BR_B = np.zeros(3)
        self.torque_B = np.zeros(3)
        self.torque_mapped_B = np.zeros(3)
        ramps = self.law.ramp_time if self.law is not None else np.zeros(0)
        self.held = _HeldThrottles(ramps)
        self.rate_watch = _RateWatch(DETUMBLE_RATE)
        self.saturation = _SaturationLog()
        self.point_starts = ({p.start for p in self.spec.pointings}
                             if self.spec is not None and self.law is None else set())

    # -- schedule
    def _tick_times(self) -> np.ndarray:
        if self.law is None:  # prescribed pointing has no ticks: it is slaved (dynamics.py)
            return np.zeros(0)
        n = int(math.ceil(self.duration / self.law.period))
        ticks = np.arange(n) * self.law.period
        return np.unique(ticks[(ticks >= 0.0) & (ticks < self.duration)])

    def breakpoints(self) -> list[float]:
        """Tick instants, and the end of each ramp between held levels."""
        times = list(self.ticks)
        if self.law is not None:
            for ramp in np.unique(self.law.ramp_time[self.law.ramp_time > 0.0]):
                if ramp < self.law.period:
                    times += list(self.ticks + ramp)
        return [t for t in times if t < self.duration]

    @property
    def has_control(self) -> bool:
        return self.law is not None

    def tick_due(self, t: float) -> bool:
        return self.i_tick < len(self.ticks) and self.ticks[self.i_tick] <= t

    def tick_pending_at(self, t: float) -> bool:
        """A tick, or the start of a slaved pointing, at t: its sample shows the state after
        it (HeldOutputWriter holds it back until the segment starting at t is known)."""
        return ((self.i_tick < len(self.ticks) and self.ticks[self.i_tick] == t)
                or t in self.point_starts)

    # -- one tick
    def tick(self, t: float, x: np.ndarray, acceleration) -> np.ndarray:
        """Run the [control] tick(s) due at t; `acceleration(x)` is B's inertial acceleration.
        Returns x (unchanged)."""
        while self.tick_due(t):
            self.i_tick += 1
        pointing = self._active_pointing(t)
        a_N = acceleration(x) if _needs_acceleration(self.law, pointing) else None
        r_N, v_N = x[X.r_BN_N:X.r_BN_N + 3], x[X.v_BN_N:X.v_BN_N + 3]
        if pointing is not None:
            sigma_RN, omega_RN_N = pointing_reference(pointing, r_N, v_N, a_N)
        elif self.law is not None:
            sigma_RN, omega_RN_N = law_reference(self.law, t, r_N, v_N, a_N)
        else:
            return x
        self._control(t, x, sigma_RN, omega_RN_N)
        return x

    def _active_pointing(self, t: float) -> Pointing | None:
        for p in self.spec.pointings if self.spec else ():
            if p.start <= t < p.stop:
                return p
        return None

    def pointing(self, t0: float, t1: float) -> tuple[int, np.ndarray]:
        """(Segment.point_mode, point_R) of a segment (t0, t1): a pointed burn without
        [control] slaves the attitude (burn windows are segment boundaries)."""
        p = self._active_pointing(0.5 * (t0 + t1)) if self.law is None else None
        if p is None:
            return POINT_FREE, np.eye(3)
        if p.along_velocity:
            return POINT_VELOCITY, np.ascontiguousarray(p.RP)
        return POINT_FIXED, np.ascontiguousarray(p.RP @ mrp_to_dcm(p.sigma_PN))

    def _control(self, t, x, sigma_RN, omega_RN_N) -> None:
        law = self.law
        self.sigma_BR, self.omega_BR_B = tracking_errors(
            x[X.sigma_BN:X.sigma_BN + 3], x[X.omega_BN_B:X.omega_BN_B + 3], sigma_RN, omega_RN_N)
        u_free = mrp_feedback(self.sigma_BR, self.omega_BR_B, law.K, law.P)
        u = u_free if law.max_torque is None else limit_torque(u_free, law.max_torque)
        self.torque_B = u
        limits = ["max_torque"] if np.any(u != u_free) else []
        if law.mapping is None:
            self.torque_mapped_B = u.copy()
            self.saturation.tick(t, limits)
            return
        F = law.mapping.thrust_unlimited(u)
        if law.mapping.saturate(F) < 1.0:
            limits.append("thrust")
        self.saturation.tick(t, limits)
        F[self._busy(t)] = 0.0
        self.torque_mapped_B = law.mapping.torque(F)
        self.held.retarget(t, np.clip(F / law.max_thrust, 0.0, 1.0))

    def _busy(self, t: float) -> np.ndarray:
        """Controlled slots a [[burn]] is firing at t (the burn wins)."""
        busy = np.zeros(len(self.law.thrusters), dtype=bool)
        for slot, start, stop in self.spec.busy:
            if start <= t < stop:
                busy[slot] = True
        return busy

    # -- what the segment gets
    def throttles(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """Affine throttle (a + b (t - t0)) of the controlled thrusters on (t0, t1)."""
        a, b = np.zeros(self.n_thr), np.zeros(self.n_thr)
        if self.law is None or self.law.mapping is None:
            return a, b
        t_mid = 0.5 * (t0 + t1)
        free = ~self._busy(t_mid)
        level, slope = self.held.level(t_mid), self.held.slope(t_mid)
        idx = self.law.thrusters
        a[idx] = np.where(free, level - slope * (t_mid - t0), 0.0)
        b[idx] = np.where(free, slope, 0.0)
        return a, b

    def ideal_torque_B(self) -> np.ndarray:
        if self.law is None or self.law.mapping is not None:
            return np.zeros(3)
        return self.torque_B.copy()

    # -- outputs
    def held_row(self) -> np.ndarray:
        if self.law is None:
            return np.zeros(0)
        return np.concatenate([self.sigma_BR, self.omega_BR_B, self.torque_B,
                               self.torque_mapped_B])

    def observe(self, times: np.ndarray, omega_BN_B: np.ndarray) -> None:
        if self.law is not None:
            self.rate_watch.observe(times, np.linalg.norm(omega_BN_B, axis=-1))

    def events(self) -> list[tuple[float, str]]:
        """(time, text) of the controller's saturated spells."""
        return self.saturation.events()

    def summary(self) -> dict[str, float]:
        out: dict[str, float] = {}
        if self.law is not None:
            out["control_ticks"] = float(self.i_tick)
            out["control_saturated_ticks"] = float(self.saturation.ticks)
            out["final_angle_to_reference_deg"] = math.degrees(
                4.0 * math.atan(float(np.linalg.norm(self.sigma_BR))))
            out["final_rate_to_reference_deg_s"] = math.degrees(float(np.linalg.norm(self.omega_BR_B)))
            if self.rate_watch.started_above:
                out["detumble_time"] = self.rate_watch.crossing
        return out


class _SaturationLog:
    """Spells of ticks whose command hit a limit (max_torque; a thrust at its maximum, the
    mapping scaled down): one event per spell, from its first tick to the first tick free
    of it, with the limits met and the number of ticks."""

    def __init__(self):
        self.ticks = 0
        self.spells: list[tuple[float, float | None, int, set[str]]] = []
        self.last_tick = 0.0

    def tick(self, t: float, limits: list[str]) -> None:
        open_ = bool(self.spells) and self.spells[-1][1] is None
        if limits:
            self.ticks += 1
            if open_:
                start, _, n, kinds = self.spells[-1]
                self.spells[-1] = (start, None, n + 1, kinds | set(limits))
            else:
                self.spells.append((t, None, 1, set(limits)))
        elif open_:
            start, _, n, kinds = self.spells[-1]
            self.spells[-1] = (start, t, n, kinds)
        self.last_tick = t

    def events(self) -> list[tuple[float, str]]:
        out = []
        for start, stop, n, kinds in self.spells:
            until = (f"until t={stop:.9g} s" if stop is not None
                     else f"still at the last tick, t={self.last_tick:.9g} s")
            out.append((start, f"controller saturated ({', '.join(sorted(kinds))}), {n} "
                               f"tick{'s' if n > 1 else ''}, {until}"))
        return out


