"""Discrete flight software: attitude references, MRP feedback, thruster mapping, held commands.

Two jobs, both run at discrete ticks between which the dynamics are integrated exactly:

**Closed loop (`[control]`).** Ticks at t_k = k * period. At each tick the software reads the
state and computes
  1. the reference R (sigma_RN, omega_RN_N): during a burn that names its pointing
     (`attitude = "velocity"` or `direction_N`), that burn's frame; otherwise
     `control.reference` (inertial, spin, velocity, nadir; gnc/references.py);
  2. the tracking errors sigma_BR, omega_BR_B (eqs. 64-65, ERRATA 6) and the torque
     u = -K sigma_BR - [P] omega_BR_B (eq. 63), limited by `max_torque`;
  3. the actuation: with `control.thrusters` empty, u is applied as an ideal torque on the hub;
     otherwise `ThrusterForceMapping` (eqs. 67-77, F >= 0, saturated at each thruster's
     `thrust`) gives the thrusts and each controlled thruster fires at throttle F / thrust.
     Those thrusters draw propellant through [A] like any other: the ACS mass flow is part of
     the mass depletion.
The command is held until the next tick (zero-order hold). An impulsive thruster switches
at the tick; a ramping one moves linearly from its level at the tick to the new one over
`ramp_time` (the ERRATA 7 ramp, here between any two levels), so its mass flow stays
continuous and the closed-system momentum has no switching jumps (ERRATA 11).
The mapping works about the spacecraft's centre of mass at t = 0 (nozzle positions
r_NB_B - r_CB_B(0)); for layouts of pure couples (no net force) the point does not matter.
A thruster that is both controlled and fired by a `[[burn]]` follows the burn while it is on
(its ramp-down included): the controller's share for it is dropped, without re-planning the
others, so the torque delivered then falls short of the command.

**Prescribed pointing (no `[control]`).** A burn that names its pointing gets it exactly, as
orbit tools assume: while the burn is on (its ramp-down included) the attitude is *slaved* to
the burn's reference frame at every instant (dynamics.slaved_dynamics, issue 13): sigma_BN,
omega_BN and omegadot are those of R (omega_RN from B's true acceleration, omegadot along the
path), the rotational state is not integrated, and it is set to R's at each segment end, so
the body leaves the burn with R's attitude and rate. The torque an ideal attitude system
must apply to the hub for it (a couple, body frame, from the rotational rows of the coupled
system with omegadot given) is stored as `control/prescribed_torque_B` (zero outside the
pointed burns). Physics caveat: that torque comes from outside; rotational energy and
angular momentum (and the closed-system angular momentum) are not conserved while it acts;
masses, the translational state and the exhaust bookkeeping are untouched. At the burn's
start the attitude jumps to R (an ideal instantaneous slew).

The burn frames: P has axis 1 along the requested direction (the inertial velocity of B,
velocity_aligned, axis 3 on the orbit normal; or direction_N, fixed_direction). The body
should have its thrust direction g_B = -exhaust_B of the burn's thruster along P's axis 1:
R = [RP][PN] with [RP] the smallest rotation taking axis 1 to g_B (constant), so
omega_RN = omega_PN. Orbit frames follow B's position, velocity and acceleration (from the
dynamics with the commands in force before the tick); at attitude-reference accuracy B and
the centre of mass C are indistinguishable. With several pointed burns on at once the first
one in [[burn]] order is followed. A burn's pointing is taken at the first tick at or after
its start (put burn starts on the tick grid to avoid that lag).

Stored series (runs with `[control]`), the values held since the last tick; a sample at a
tick instant is taken after the tick (right-continuous, as a zero-order hold is):
`control/sigma_BR`, `control/omega_BR_B`, `control/torque_B` (the commanded torque) and
`control/torque_mapped_B` (torque about C(0) of the thrusts commanded, after saturation and
dropped shares; equals torque_B for an ideal torque).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from propdyn.engine.effectors.hub import O, X
from propdyn.engine.gnc.feedback import limit_torque, mrp_feedback, tracking_errors
from propdyn.engine.gnc.force_mapping import ThrusterForceMapping, uncontrollable_axes
from propdyn.engine.gnc.mrp import dcm_to_mrp, mrp_to_dcm
from propdyn.engine.gnc.references import (
    constant_spin, fixed_direction, hill_frame, inertial_hold, rotation_dcm, velocity_aligned,
)
from propdyn.engine.integrate import outputs
from propdyn.engine.layout import Field
from propdyn.engine.model import POINT_FIXED, POINT_FREE, POINT_VELOCITY
from propdyn.scenarios.errors import Problem, ScenarioError

DETUMBLE_RATE = math.radians(0.1)  # [rad/s] |omega_BN| of a de-tumbled spacecraft

CONTROL_SERIES = (  # appended to every row of a run with [control], in the order of `held_row`
    Field("control/sigma_BR", (3,), "-",
          "MRP attitude error of B relative to the reference R (held)"),
    Field("control/omega_BR_B", (3,), "rad/s",
          "rate error omega_BN - omega_RN, body frame (held)"),
    Field("control/torque_B", (3,), "N m", "commanded control torque (eq. 63, limited), body frame"),
    Field("control/torque_mapped_B", (3,), "N m",
          "torque about C(0) of the thrusts commanded (after saturation), body frame"),
)


# ------------------------------------------------------------------------- compiled spec

@dataclass(frozen=True)
class Pointing:
    """A burn's pointing request, followed on [start, stop)."""

    start: float
    stop: float
    along_velocity: bool
    sigma_PN: np.ndarray | None  # fixed direction: the frame P (None along the velocity)
    RP: np.ndarray  # [RP]: constant, takes P's axis 1 to the thrust direction in B


@dataclass(frozen=True)
class ControlLaw:
    period: float
    K: float
    P: np.ndarray  # (3,)
    max_torque: float | None
    reference: str
    sigma_RN: np.ndarray
    omega_RN_N: np.ndarray | None
    thrusters: np.ndarray  # (n_ctrl,) indices of the controlled thrusters
    max_thrust: np.ndarray  # (n_ctrl,) [N]
    ramp_time: np.ndarray  # (n_ctrl,) [s], 0 for impulsive thrusters
    mapping: ThrusterForceMapping | None  # None: ideal torque


@dataclass(frozen=True)
class FlightSoftwareSpec:
    law: ControlLaw | None  # None: pointed burns get prescribed attitude
    pointings: tuple[Pointing, ...]
    busy: tuple[tuple[int, float, float], ...]  # (controlled slot, start, stop) of their burns


def thrust_alignment(g_B: np.ndarray) -> np.ndarray:
    """[RP] whose first column is the unit g_B: the smallest rotation taking axis 1 to g_B."""
    g = np.asarray(g_B, dtype=float) / np.linalg.norm(g_B)
    axis = np.cross([1.0, 0.0, 0.0], g)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.eye(3) if g[0] > 0.0 else np.diag([-1.0, -1.0, 1.0])
    return rotation_dcm(axis, math.atan2(s, g[0])).T  # the active rotation


def compile_flight_software(scenario, kernel, thruster_names, ramp_times, r_CB_B0,
                            source: str) -> FlightSoftwareSpec | None:
    """The spec, or None when the scenario has neither [control] nor a pointed burn.
    Raises ScenarioError when the controlled thrusters cannot torque about some axis."""
    names = list(thruster_names)
    pointings = tuple(_pointing(b, names.index(b.thruster), kernel, ramp_times)
                      for b in scenario.burn if b.attitude is not None or b.direction_N is not None)
    control = scenario.control
    if control is None and not pointings:
        return None
    law = _control_law(control, kernel, names, ramp_times, r_CB_B0, source) if control else None
    busy = ()
    if law is not None:
        slot = {int(j): s for s, j in enumerate(law.thrusters)}
        busy = tuple((slot[names.index(b.thruster)], float(b.start),
                      float(b.end + ramp_times[names.index(b.thruster)]))
                     for b in scenario.burn if names.index(b.thruster) in slot)
    return FlightSoftwareSpec(law, pointings, busy)


def _pointing(burn, j, kernel, ramp_times) -> Pointing:
    RP = thrust_alignment(-kernel.thrusters.exhaust_B[j])
    sigma_PN = None
    if burn.direction_N is not None:
        sigma_PN = fixed_direction(np.asarray(burn.direction_N, dtype=float))[0]
    return Pointing(float(burn.start), float(burn.end + ramp_times[j]),
                    burn.attitude == "velocity", sigma_PN, RP)


def _control_law(control, kernel, names, ramp_times, r_CB_B0, source) -> ControlLaw:
    idx = np.array([names.index(n) for n in control.thrusters], dtype=np.int64)
    max_thrust = kernel.thrusters.max_flow[idx] * kernel.thrusters.exhaust_speed[idx]
    mapping = None
    if len(idx):
        r = kernel.thrusters.r_NB_B[idx] - r_CB_B0
        g = -kernel.thrusters.exhaust_B[idx]
        _check_torque_axes(r, g, list(control.thrusters), source)
        mapping = ThrusterForceMapping(r, g, max_thrust)
    omega = None if control.omega_RN_N is None else np.asarray(control.omega_RN_N, dtype=float)
    return ControlLaw(
        period=float(control.period), K=float(control.K), P=np.asarray(control.P, dtype=float),
        max_torque=None if control.max_torque is None else float(control.max_torque),
        reference=control.reference, sigma_RN=np.asarray(control.sigma_RN, dtype=float),
        omega_RN_N=omega, thrusters=idx, max_thrust=max_thrust,
        ramp_time=np.asarray(ramp_times, dtype=float)[idx], mapping=mapping)


def _check_torque_axes(r, g, names, source) -> None:
    bad = uncontrollable_axes(r, g)
    if bad:
        axes = ", ".join(f"{a} ({'xyz'[a]})" for a in bad)
        raise ScenarioError(source, [Problem(
            "control.thrusters",
            f"the thrusters {', '.join(names)} cannot produce torque about body axis {axes}: "
            f"no pure torque of both signs about each; add or turn thrusters")])


# ------------------------------------------------------------------------- references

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


# ------------------------------------------------------------------------- run time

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
    """Wraps a SeriesWriter: appends the held control values to every sample row, and holds
    back a sample that falls on a tick instant until the tick has run (`release`)."""

    def __init__(self, writer, fsw: FlightSoftware, kernel, n_out: int):
        self.writer, self.fsw, self.kernel, self.n_out = writer, fsw, kernel, n_out
        self.pending: float | None = None

    def block(self, times: np.ndarray, rows: np.ndarray, hold: bool = True) -> None:
        if hold and len(times) and self.fsw.tick_pending_at(float(times[-1])):
            self.pending = float(times[-1])
            times, rows = times[:-1], rows[:-1]
        if not len(times):
            return
        self.fsw.observe(times, rows[:, O.omega_BN_B:O.omega_BN_B + 3])
        held = self.fsw.held_row()
        if len(held):
            rows = np.hstack([rows, np.broadcast_to(held, (len(rows), len(held)))])
        self.writer.block(times, rows)

    def sample(self, t: float, row: np.ndarray) -> None:
        self.block(np.array([t]), row[None, :])

    def release(self, t: float, x: np.ndarray, seg) -> None:
        """The sample held back at t, from the state and commands after the tick."""
        if self.pending is not None and self.pending == t:
            self.pending = None
            row = outputs(t, x, self.kernel, seg, self.n_out)
            self.block(np.array([t]), row[None, :], hold=False)

    def __getattr__(self, name):
        return getattr(self.writer, name)
