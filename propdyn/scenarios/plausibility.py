"""Plausibility warnings: values that are valid but almost surely a unit slip or a typo.

Not errors (a scenario may mean them); `--strict` turns them into errors. Each warning names
the TOML path, the value and the likely slip.
"""

from __future__ import annotations

import math

import numpy as np

from propdyn.scenarios.errors import Problem
from propdyn.scenarios.schema import Scenario

MAX_BODY_RATE = 1.0  # [rad/s] a tumble
MAX_SPIN_RATE = 2 * math.pi * 10  # [rad/s] a spin about one body axis (spin-stabilised: ~1 Hz)
SPIN_SHARE = 0.99  # a rate this much about one body axis is a spin
ISP_RANGE = (50.0, 1.0e4)  # [s] cold gas ~50 s ... electric ~1e4 s
MAX_EXIT_RADIUS = 5.0  # [m]
MASS_RANGE = (0.1, 1.0e7)  # [kg] hub
MAX_PENDULUM_LENGTH = 10.0  # [m]
MAX_TICK_PHASE = 0.5  # omega_n * period of the attitude loop beyond which the hold is unstable


def plausibility_warnings(s: Scenario) -> list[Problem]:
    found: list[Problem] = []
    omega = np.asarray(s.initial.attitude.omega_BN_B, dtype=float)
    rate = float(np.linalg.norm(omega))
    spin = rate > 0 and float(np.max(np.abs(omega))) >= SPIN_SHARE * rate
    if rate > (MAX_SPIN_RATE if spin else MAX_BODY_RATE):
        found.append(Problem("initial.attitude.omega_BN_B", (
            f"|omega_BN_B| = {rate:.4g} rad/s ({math.degrees(rate):.4g} deg/s): above "
            f"{MAX_BODY_RATE:g} rad/s (a tumble; {MAX_SPIN_RATE:.3g} rad/s for a spin about one "
            "axis), usually deg/s typed as rad/s")))
    if not MASS_RANGE[0] <= s.hub.mass <= MASS_RANGE[1]:
        found.append(Problem("hub.mass", f"{s.hub.mass:.4g} kg is outside {MASS_RANGE[0]:g} to "
                                         f"{MASS_RANGE[1]:g} kg: grams or tonnes typed as kg?"))
    for i, thruster in enumerate(s.thruster):
        if not ISP_RANGE[0] <= thruster.isp <= ISP_RANGE[1]:
            found.append(Problem(f"thruster[{i}].isp", (
                f"{thruster.isp:.4g} s is outside {ISP_RANGE[0]:g} to {ISP_RANGE[1]:g} s "
                "(cold gas to electric): an exhaust speed in m/s typed as Isp in s?")))
        if thruster.exit_radius > MAX_EXIT_RADIUS:
            found.append(Problem(f"thruster[{i}].exit_radius", (
                f"{thruster.exit_radius:.4g} m: a nozzle exit radius above {MAX_EXIT_RADIUS:g} m"
                " (a diameter, or mm typed as m?)")))
    for i, pendulum in enumerate(s.pendulum):
        if pendulum.length > MAX_PENDULUM_LENGTH:
            found.append(Problem(f"pendulum[{i}].length", (
                f"{pendulum.length:.4g} m: a slosh pendulum longer than "
                f"{MAX_PENDULUM_LENGTH:g} m (cm typed as m?)")))
    found += _control_warnings(s)
    return found


def _control_warnings(s: Scenario) -> list[Problem]:
    """The attitude loop about the hold (I theta'' = -(K/4) theta - P theta', sigma ~ theta/4,
    as in the built-in detumble): held between ticks, it needs omega_n * period and
    (P / I) * period well below 1, or the zero-order hold makes it unstable (stiff)."""
    control = s.control
    if control is None:
        return []
    inertia = np.linalg.eigvalsh(np.array(s.hub.inertia_Bc_B, dtype=float))
    smallest = float(inertia[0])
    omega_n = math.sqrt(control.K / (4.0 * smallest))
    rate_gain = max(control.P) / smallest
    found = []
    if omega_n * control.period > MAX_TICK_PHASE:
        found.append(Problem("control.K", (
            f"K = {control.K:.4g} N m gives the loop a natural frequency of {omega_n:.4g} rad/s "
            f"with the hub's smallest inertia {smallest:.4g} kg m^2; times the period "
            f"({control.period:g} s) that is {omega_n * control.period:.3g} > "
            f"{MAX_TICK_PHASE:g}: the held loop is unstable or stiff")))
    if rate_gain * control.period > 2.0:
        found.append(Problem("control.P", (
            f"P / I * period = {rate_gain * control.period:.3g} > 2: the rate loop overshoots "
            "each tick (unstable); lower P or the period")))
    return found
