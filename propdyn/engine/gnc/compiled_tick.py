"""One flight-software tick, compiled: the unit the stepping loop calls (issue 11).

HOW THE STEPPING LOOP CALLS IT (engine/compiled_closed_loop.py does exactly this)
---------------------------------------------------------------------------------------
Once per run, in Python:  law, pointings, busy, state = from_spec(spec)
(`spec` is flight_software.compile_flight_software's FlightSoftwareSpec with a [control]
law; `mode` chooses the saturation rule, compiled_mapping.SATURATE_SCALE = the reference's,
TORQUE_PRIORITY = the box QP). All four are NamedTuples of float/int/bool arrays: they go
straight into njit code. `state` is the only mutable one (arrays changed in place).

At each tick instant t_k = k * period, inside the compiled loop, with x the state at t_k
after the step that ends there:
    if needs_acceleration(t_k, law, pointings):   # velocity / nadir / velocity-pointed burn
        a_N = B's inertial acceleration from the RHS at (t_k, x), with the commands held
              before the tick (the Python reference does the same)
    else:
        a_N = zeros(3)                      # not read
    tick(t_k, r_N, v_N, a_N, sigma_BN, omega_BN_B, law, pointings, busy, state)
r_N, v_N, sigma_BN, omega_BN_B: views of x (read only). New held commands are in `state`,
the tick and its saturation (max_torque, thrust) are counted there (`counts`, `spells`).
Between ticks (and at each ramp corner t_k + ramp_time < t_k + period), for each segment
(t0, t1) the thrusters' throttle is affine, a + b (t - t0):
    segment_throttles(t0, t1, law, busy, state, thr_a, thr_b)    # adds to thr_a, thr_b
(thr_a, thr_b: the open-loop burns' throttles of all n_thr thrusters, filled before), and an
ideal-torque law (no thrusters) applies ideal_torque(law, state) on the hub.
The series row the flight software stores (control/sigma_BR, omega_BR_B, torque_B,
torque_mapped_B, in flight_software.CONTROL_SERIES order) is `state.row` (12,), held until
the next tick: it goes with every sample on [t_k, t_k+1) (a sample AT t_k is taken after
the tick). `state.F` holds the commanded thrusts [N].
The tick and ramp instants are discontinuities of the RHS: the integrator restarts its
stages there but keeps its step-size estimate.

What a tick does (flight_software.FlightSoftware.tick, same order):
  1. reference R: the first pointed burn on at t_k, else the [control] reference;
  2. tracking errors (eqs. 64-65, ERRATA 6) and u = -K sigma_BR - [P] omega_BR_B (eq. 63)
     limited by max_torque;
  3. thrusters not taken by a burn at t_k are the available ones; when that set changed since
     the last plan, the per-axis solutions of eq. 73/75 are re-planned with those thrusters
     (a burn's thruster is planned out, the others give the torque) -- this differs from the
     Python reference, which drops the busy thruster's share without re-planning;
  4. F (compiled_mapping.map_torque), throttle targets F / F_max, ramps from the levels held
     at t_k (ERRATA 7 between any two levels).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from propdyn.engine.gnc.compiled_attitude import (
    REF_NADIR, REF_VELOCITY, REFERENCE_CODES, law_reference, mrp_feedback, pointing_reference,
    tracking_errors,
)
from propdyn.engine.effectors.pointing import VELOCITY_FLOOR
from propdyn.engine.gnc.compiled_mapping import SATURATE_SCALE, map_torque, plan_unit_thrusts
from propdyn.engine.vec import put

TICK_IDLE = 0
TICK_CONTROL = 1
# the reference follows the velocity and |v_BN_N| <= pointing.VELOCITY_FLOOR at the tick: the
# frame is undefined there, the tick commands nothing and the loop ends the run (failed)
TICK_UNDEFINED = 2
ROW_SIZE = 12  # sigma_BR, omega_BR_B, torque_B, torque_mapped_B (flight_software.CONTROL_SERIES)
# limits a tick's command met (bit mask of a saturated spell, flight_software's wording)
LIMIT_MAX_TORQUE = 1
LIMIT_THRUST = 2
LIMIT_NAMES = ((LIMIT_MAX_TORQUE, "max_torque"), (LIMIT_THRUST, "thrust"))
SPELL_CAPACITY = 64  # saturated spells kept between two drains (the loop pauses before full)
# state.counts
N_TICKS, N_SATURATED, N_SPELLS = 0, 1, 2


class Law(NamedTuple):
    """The [control] law; active False: no [control] (prescribed pointing only)."""
    active: bool
    K: float
    P: np.ndarray  # (3,) [N m s]
    max_torque: float  # [N m], inf: unlimited
    reference: int  # compiled_attitude.REF_*
    sigma_RN: np.ndarray  # (3,) inertial hold / spin at t = 0
    spin_axis_N: np.ndarray  # (3,) unit
    spin_rate: float  # [rad/s]
    thrusters: np.ndarray  # (n_ctrl,) int64: indices among all thrusters
    D: np.ndarray  # (3, n_ctrl) torque per newton about C(0) (eq. 72)
    G: np.ndarray  # (3, n_ctrl) unit thrust directions (eq. 67)
    max_thrust: np.ndarray  # (n_ctrl,) [N]
    ramp_time: np.ndarray  # (n_ctrl,) [s], 0: impulsive
    mode: int  # compiled_mapping.SATURATE_SCALE or TORQUE_PRIORITY
    # control.mapping_thrust = "feed_pressure": the loop sets state.max_thrust before each
    # tick to the full-throttle thrusts at the present feed pressure (else the rated ones)
    feed_pressure: bool = False


class Pointings(NamedTuple):
    """Pointed burns, followed on [start, stop) (flight_software.Pointing)."""
    start: np.ndarray  # (n,)
    stop: np.ndarray  # (n,)
    along_velocity: np.ndarray  # (n,) bool
    sigma_PN: np.ndarray  # (n, 3) fixed direction frame (unused along the velocity)
    RP: np.ndarray  # (n, 3, 3)


class Busy(NamedTuple):
    """Controlled slots fired by a [[burn]] on [start, stop) (the burn wins)."""
    slot: np.ndarray  # (m,) int64
    start: np.ndarray  # (m,)
    stop: np.ndarray  # (m,)


class FswState(NamedTuple):
    """Mutable tick state (arrays updated in place)."""
    t0: np.ndarray  # (1,) instant of the last retarget
    start: np.ndarray  # (n_ctrl,) throttle levels at t0
    target: np.ndarray  # (n_ctrl,) throttle levels commanded at t0
    plan_mask: np.ndarray  # (n_ctrl,) bool: availability the plan below was made for
    unit_thrust: np.ndarray  # (3, 2, n_ctrl) per-axis solutions for +-1 N m
    feasible: np.ndarray  # (3, 2) bool
    F: np.ndarray  # (n_ctrl,) thrusts commanded at the last tick [N]
    row: np.ndarray  # (12,) held series row
    counts: np.ndarray  # (3,) int64: ticks run, saturated ticks, spells in `spell_*`
    last_tick: np.ndarray  # (1,) instant of the last tick run
    spell_time: np.ndarray  # (SPELL_CAPACITY, 2) start, end (NaN: still open) of each spell
    spell_info: np.ndarray  # (SPELL_CAPACITY, 2) int64: ticks in it, LIMIT_* mask
    max_thrust: np.ndarray  # (n_ctrl,) [N] full-throttle thrusts the mapping assumes


# ------------------------------------------------------------------------- held throttles

@njit(cache=True)
def _progress(ramp, t0, t):
    """Fraction of the ramp done at t (1 for impulsive thrusters): (t - t0) / ramp, clipped
    (ERRATA 7, dimensionless)."""
    out = np.ones(len(ramp))
    for k in range(len(ramp)):
        if ramp[k] > 0.0:
            out[k] = min(max((t - t0) / ramp[k], 0.0), 1.0)
    return out


@njit(cache=True)
def held_level(ramp, t0, start, target, t):
    """Throttle levels at t: start + (target - start) * progress."""
    return start + (target - start) * _progress(ramp, t0, t)


@njit(cache=True)
def held_slope(ramp, t0, start, target, t):
    """d level / dt at t: (target - start) / ramp while ramping, else 0."""
    out = np.zeros(len(ramp))
    for k in range(len(ramp)):
        if ramp[k] > 0.0 and t0 < t < t0 + ramp[k]:
            out[k] = (target[k] - start[k]) / ramp[k]
    return out


@njit(cache=True)
def retarget(state, ramp, t, target):
    """New held targets at t, ramping from the level held at t."""
    put(state.start, 0, held_level(ramp, state.t0[0], state.start, state.target, t))
    state.t0[0] = t
    put(state.target, 0, target)


@njit(cache=True)
def busy_mask(busy, n_ctrl, t):
    """Controlled slots a burn fires at t."""
    out = np.zeros(n_ctrl, dtype=np.bool_)
    for i in range(len(busy.slot)):
        if busy.start[i] <= t < busy.stop[i]:
            out[busy.slot[i]] = True
    return out


@njit(cache=True)
def segment_throttles(t0, t1, law, busy, state, thr_a, thr_b):
    """Add the controlled thrusters' affine throttle a + b (t - t0) on (t0, t1) to thr_a,
    thr_b (all thrusters); slots a burn fires get nothing (flight_software.throttles)."""
    if not law.active or len(law.thrusters) == 0:
        return
    t_mid = 0.5 * (t0 + t1)
    taken = busy_mask(busy, len(law.thrusters), t_mid)
    level = held_level(law.ramp_time, state.t0[0], state.start, state.target, t_mid)
    slope = held_slope(law.ramp_time, state.t0[0], state.start, state.target, t_mid)
    for k in range(len(law.thrusters)):
        if not taken[k]:
            j = law.thrusters[k]
            thr_a[j] += level[k] - slope[k] * (t_mid - t0)
            thr_b[j] += slope[k]


@njit(cache=True)
def ideal_torque(law, state):
    """The torque applied on the hub by an ideal-torque law (no thrusters), else zero."""
    if law.active and len(law.thrusters) == 0:
        return state.row[6:9].copy()
    return np.zeros(3)


# ------------------------------------------------------------------------- the tick

@njit(cache=True)
def active_pointing(pointings, t):
    for i in range(len(pointings.start)):
        if pointings.start[i] <= t < pointings.stop[i]:
            return i
    return -1


@njit(cache=True)
def needs_acceleration(t, law, pointings):
    """True when the tick at t reads B's inertial acceleration (orbit-following frames)."""
    i = active_pointing(pointings, t)
    if i >= 0:
        return bool(pointings.along_velocity[i])
    return law.active and (law.reference == REF_VELOCITY or law.reference == REF_NADIR)


@njit(cache=True)
def follows_velocity(t, law, pointings):
    """True when the tick's reference at t is a velocity frame: the pointed burn on at t is
    along the velocity, or no burn is pointed and the [control] reference is "velocity"."""
    i = active_pointing(pointings, t)
    if i >= 0:
        return bool(pointings.along_velocity[i])
    return law.active and law.reference == REF_VELOCITY


@njit(cache=True)
def velocity_undefined(t, v_N, law, pointings):
    """The velocity frame the tick at t would follow is undefined: |v_BN_N| <= the floor."""
    return follows_velocity(t, law, pointings) and np.sqrt(v_N @ v_N) <= VELOCITY_FLOOR


@njit(cache=True, inline="always")
def _control(t, sigma_BN, omega_BN_B, sigma_RN, omega_RN_N, law, busy, state):
    """Steps 2-4 of the tick; returns the LIMIT_* mask of the limits the command met."""
    sigma_BR, omega_BR_B = tracking_errors(sigma_BN, omega_BN_B, sigma_RN, omega_RN_N)
    u = mrp_feedback(sigma_BR, omega_BR_B, law.K, law.P, law.max_torque)
    limits = 0
    for i in range(3):  # eq. 63 unlimited differs from u: max_torque scaled it
        if u[i] != -law.K * sigma_BR[i] - law.P[i] * omega_BR_B[i]:
            limits = LIMIT_MAX_TORQUE
    row = state.row
    put(row, 0, sigma_BR)
    put(row, 3, omega_BR_B)
    put(row, 6, u)
    n = len(law.thrusters)
    if n == 0:
        put(row, 9, u)
        return limits
    available = ~busy_mask(busy, n, t)
    if np.any(available != state.plan_mask):
        put(state.plan_mask, 0, available)
        plan_unit_thrusts(law.D, law.G, available, state.unit_thrust, state.feasible)
    thrust = state.max_thrust  # rated, or at the present feed pressure (Law.feed_pressure)
    over = map_torque(u, law.D, law.G, thrust, available, state.unit_thrust,
                      state.feasible, law.mode, state.F)[1]
    if over:
        limits |= LIMIT_THRUST
    put(row, 9, law.D @ state.F)
    target = np.zeros(n)
    for k in range(n):  # throttle F / thrust (a thruster whose feed is empty gives nothing)
        if thrust[k] > 0.0:
            target[k] = min(max(state.F[k] / thrust[k], 0.0), 1.0)
    retarget(state, law.ramp_time, t, target)
    return limits


@njit(cache=True)
def _count(t, limits, state):
    """flight_software._SaturationLog.tick: count the tick; a saturated tick opens a spell
    or extends the open one, the first free tick closes it (its end)."""
    c = state.counts
    c[N_TICKS] += 1
    n = c[N_SPELLS]
    open_ = n > 0 and np.isnan(state.spell_time[n - 1, 1])
    if limits:
        c[N_SATURATED] += 1
        if not open_ and n == len(state.spell_info):  # never: the loops drain before
            state.spell_time[n - 1, 1] = np.nan  # (kept in bounds: the last spell grows)
            open_ = True
        if open_:
            state.spell_info[n - 1, 0] += 1
            state.spell_info[n - 1, 1] |= limits
        else:
            state.spell_time[n, 0] = t
            state.spell_time[n, 1] = np.nan
            state.spell_info[n, 0] = 1
            state.spell_info[n, 1] = limits
            c[N_SPELLS] = n + 1
    elif open_:
        state.spell_time[n - 1, 1] = t
    state.last_tick[0] = t


# Compile time (issue 12): numba compiles every called function into a library of its own, and
# optimises and generates code for it again with everything it links, at each level. The tick,
# its control step and the mapping functions called from one place are therefore inlined into
# their single caller (the compiled closed loop): a cold detumble 93 -> 76 s in one process.
@njit(cache=True, inline="always")
def tick(t, r_N, v_N, a_N, sigma_BN, omega_BN_B, law, pointings, busy, state):
    """One flight-software tick at t (see the module note): TICK_CONTROL, TICK_IDLE
    without a [control] law (pointed burns are then slaved, not ticked: rhs.py), or
    TICK_UNDEFINED (nothing commanded) when the reference follows a velocity that has
    vanished (|v_BN_N| <= VELOCITY_FLOOR)."""
    if not law.active:
        return TICK_IDLE
    i = active_pointing(pointings, t)
    if velocity_undefined(t, v_N, law, pointings):
        return TICK_UNDEFINED
    if i >= 0:
        sigma_RN, omega_RN_N = pointing_reference(
            pointings.along_velocity[i], pointings.sigma_PN[i], pointings.RP[i], r_N, v_N, a_N)
    else:
        sigma_RN, omega_RN_N = law_reference(law.reference, law.sigma_RN, law.spin_axis_N,
                                             law.spin_rate, t, r_N, v_N, a_N)
    limits = _control(t, sigma_BN, omega_BN_B, sigma_RN, omega_RN_N, law, busy, state)
    _count(t, limits, state)
    return TICK_CONTROL


def spell_events(state) -> list[tuple[float, str]]:
    """(time, text) of the saturated spells in `state` (flight_software._SaturationLog's
    wording): one event per spell, from its first tick to the first tick free of it."""
    out = []
    for i in range(int(state.counts[N_SPELLS])):
        start, stop = (float(v) for v in state.spell_time[i])
        n, mask = (int(v) for v in state.spell_info[i])
        kinds = ", ".join(name for bit, name in LIMIT_NAMES if mask & bit)
        until = (f"until t={stop:.9g} s" if not np.isnan(stop)
                 else f"still at the last tick, t={float(state.last_tick[0]):.9g} s")
        out.append((start, f"controller saturated ({kinds}), {n} "
                           f"tick{'s' if n > 1 else ''}, {until}"))
    return out


def drain_spells(state) -> list[tuple[float, str]]:
    """The closed spells' events; they leave `state` (an open spell stays, moved first)."""
    n = int(state.counts[N_SPELLS])
    closed = n if n == 0 or not np.isnan(state.spell_time[n - 1, 1]) else n - 1
    events = spell_events(state)[:closed]
    if closed:
        state.spell_time[:n - closed] = state.spell_time[closed:n].copy()
        state.spell_info[:n - closed] = state.spell_info[closed:n].copy()
        state.counts[N_SPELLS] = n - closed
    return events


# ------------------------------------------------------------------------- from the spec

def from_spec(spec, mode: int = SATURATE_SCALE):
    """(law, pointings, busy, state) for flight_software.FlightSoftwareSpec `spec`."""
    law = spec.law
    if law is None:
        n = 0
        law_t = Law(False, 1.0, np.ones(3), np.inf, 0, np.zeros(3), np.array([0.0, 0.0, 1.0]),
                    0.0, np.zeros(0, np.int64), np.zeros((3, 0)), np.zeros((3, 0)),
                    np.zeros(0), np.zeros(0), int(mode))
    else:
        n = len(law.thrusters)
        spin = np.zeros(3) if law.omega_RN_N is None else np.asarray(law.omega_RN_N, float)
        rate = float(np.linalg.norm(spin)) if law.reference == "spin" else 0.0
        axis = spin / rate if rate > 0.0 else np.array([0.0, 0.0, 1.0])
        m = law.mapping
        D = np.ascontiguousarray(m.D, dtype=float) if m is not None else np.zeros((3, 0))
        G = np.ascontiguousarray(m.G, dtype=float) if m is not None else np.zeros((3, 0))
        law_t = Law(True, float(law.K), np.broadcast_to(np.asarray(law.P, float), (3,)).copy(),
                    np.inf if law.max_torque is None else float(law.max_torque),
                    REFERENCE_CODES[law.reference], np.asarray(law.sigma_RN, float).copy(),
                    axis, rate, np.asarray(law.thrusters, np.int64).copy(), D, G,
                    np.asarray(law.max_thrust, float).copy(),
                    np.asarray(law.ramp_time, float).copy(), int(mode),
                    law.mapping_thrust == "feed_pressure")
    pts = spec.pointings
    pointings = Pointings(
        np.array([p.start for p in pts], float), np.array([p.stop for p in pts], float),
        np.array([p.along_velocity for p in pts], np.bool_),
        np.array([p.sigma_PN if p.sigma_PN is not None else np.zeros(3) for p in pts],
                 float).reshape(len(pts), 3),
        np.array([p.RP for p in pts], float).reshape(len(pts), 3, 3))
    busy = Busy(np.array([b[0] for b in spec.busy], np.int64),
                np.array([b[1] for b in spec.busy], float),
                np.array([b[2] for b in spec.busy], float))
    return law_t, pointings, busy, new_state(law_t)


def new_state(law: Law) -> FswState:
    """Held levels at zero, the plan made for all controlled thrusters available."""
    n = len(law.thrusters)
    state = FswState(np.zeros(1), np.zeros(n), np.zeros(n), np.ones(n, np.bool_),
                     np.zeros((3, 2, n)), np.zeros((3, 2), np.bool_), np.zeros(n),
                     np.zeros(ROW_SIZE), np.zeros(3, np.int64), np.zeros(1),
                     np.zeros((SPELL_CAPACITY, 2)), np.zeros((SPELL_CAPACITY, 2), np.int64),
                     np.asarray(law.max_thrust, float).copy())
    if n:
        plan_unit_thrusts(law.D, law.G, state.plan_mask, state.unit_thrust, state.feasible)
    return state
