"""Open-loop firing schedule and valve switches -> segments with affine throttles.

A burn on an impulsive thruster holds `throttle` on [start, start + duration). On a ramping
thruster (eq. 114 with the dimensionless ramp factor of ERRATA 7) the level is
    u [clip((t - t_on)/dt, 0, 1) - clip((t - t_off)/dt, 0, 1)],
a ramp up over dt from t_on and a ramp down over dt from t_off: identical to eq. 114 when
dt <= duration, and still continuous (and delivering exactly u * duration of full-throttle
burn) when the valve closes before the ramp is complete. Between corners the level is
affine in time, so every corner is a segment boundary and the RHS sees `a + b (t - t0)`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class Burn:
    thruster: int
    start: float
    duration: float
    throttle: float


@dataclass(frozen=True)
class ValveSwitch:
    time: float
    thruster: int
    column: np.ndarray  # new column of [A] for that thruster (n_tank,)


def burn_corners(burn: Burn, ramp_time: float) -> list[float]:
    t_on, t_off = burn.start, burn.start + burn.duration
    if ramp_time <= 0.0:
        return [t_on, t_off]
    return [t_on, t_on + ramp_time, t_off, t_off + ramp_time]


def burn_level_and_slope(burn: Burn, ramp_time: float, t: float) -> tuple[float, float]:
    """Level and slope of one burn at a time t strictly inside a segment."""
    t_on, t_off = burn.start, burn.start + burn.duration
    if ramp_time <= 0.0:
        return (burn.throttle, 0.0) if t_on < t < t_off else (0.0, 0.0)
    up = np.clip((t - t_on) / ramp_time, 0.0, 1.0)
    down = np.clip((t - t_off) / ramp_time, 0.0, 1.0)
    slope = (1.0 / ramp_time if t_on < t < t_on + ramp_time else 0.0) - (
        1.0 / ramp_time if t_off < t < t_off + ramp_time else 0.0)
    return burn.throttle * (up - down), burn.throttle * slope


def breakpoints(burns: list[Burn], ramp_times: np.ndarray, valves: list[ValveSwitch],
                duration: float, extra: list[float] = ()) -> np.ndarray:
    times = {0.0, duration}
    for b in burns:
        times.update(burn_corners(b, float(ramp_times[b.thruster])))
    times.update(v.time for v in valves)
    times.update(extra)
    return np.array(sorted(t for t in times if 0.0 <= t <= duration))


def throttles(burns: list[Burn], ramp_times: np.ndarray, n_thr: int, t0: float,
              t1: float) -> tuple[np.ndarray, np.ndarray]:
    """Affine throttle of every thruster on (t0, t1): level = a + b (t - t0)."""
    a = np.zeros(n_thr)
    b = np.zeros(n_thr)
    t_mid = 0.5 * (t0 + t1)
    for burn in burns:
        level, slope = burn_level_and_slope(burn, float(ramp_times[burn.thruster]), t_mid)
        a[burn.thruster] += level - slope * (t_mid - t0)
        b[burn.thruster] += slope
    return a, b


def mixing_at(A0: np.ndarray, valves: list[ValveSwitch], t: float) -> np.ndarray:
    """Nominal [A] in force just after time t (valve switches at or before t applied)."""
    A = A0.copy()
    for v in sorted(valves, key=lambda v: v.time):
        if v.time <= t:
            A[:, v.thruster] = v.column
    return A


@njit(cache=True)  # called by simulate and by the compiled closed loop
def first_empty_time(mass, mdot, mddot, horizon):
    """Smallest tau in (0, horizon] with mass + mdot tau + mddot tau^2 / 2 = 0, else inf.

    Within a segment a tank's rate is affine in time (eqs. 58, 60 with affine throttles), so
    its mass is exactly this quadratic and the tank-empty event is located in closed form."""
    if mass <= 0.0:
        return 0.0
    if mdot >= 0.0 and mddot >= 0.0:
        return np.inf
    if abs(mddot) * horizon < 1e-14 * abs(mdot):
        tau = -mass / mdot if mdot < 0.0 else np.inf
    else:
        disc = mdot * mdot - 2.0 * mddot * mass
        if disc < 0.0:
            return np.inf
        sq = np.sqrt(disc)
        # numerically stable roots of (mddot/2) tau^2 + mdot tau + mass = 0
        qq = -0.5 * (mdot + np.copysign(sq, mdot))
        tau = np.inf
        r1 = qq / (0.5 * mddot)
        r2 = mass / qq if qq != 0.0 else np.inf
        if r1 > 0.0:
            tau = r1
        if r2 > 0.0:
            tau = min(tau, r2)
    return tau if tau <= horizon else np.inf
