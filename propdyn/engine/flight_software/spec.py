"""The flight software's spec: what the scenario asks of it, compiled once (frozen dataclasses,
`compile_flight_software`: the law, the pointed burns, the burns that take controlled
thrusters) and the series it adds to every row. Its run-time face is runtime.py
(FlightSoftware); the closed loop runs compiled, inside the integration loop
(compiled_closed_loop.py, gnc/compiled_tick.py, gnc/compiled_mapping.py,
gnc/compiled_attitude.py): Python is entered once per output block, not per tick. The Python
implementation it was ported from is kept as the reference the tests prove it against
(tests/engine/reference_flight_software.py).

Two jobs, both run at discrete ticks between which the dynamics are integrated exactly:

**Closed loop (`[control]`).** Ticks at t_k = k * period. At each tick the software reads the
state and computes
  1. the reference R (sigma_RN, omega_RN_N): during a burn that names its pointing
     (`attitude = "velocity"` or `direction_N`), that burn's frame; otherwise
     `control.reference` (inertial, spin, velocity, nadir; gnc/references.py);
  2. the tracking errors sigma_BR, omega_BR_B (eqs. 64-65, ERRATA 6) and the torque
     u = -K sigma_BR - [P] omega_BR_B (eq. 63), limited by `max_torque`;
  3. the actuation: with `control.thrusters` empty, u is applied as an ideal torque on the hub;
     otherwise the force mapping (eqs. 67-77, F >= 0 exactly, saturated at each thruster's
     `thrust` as `control.saturation` says) gives the thrusts and each controlled thruster
     fires at throttle F / thrust.
     Those thrusters draw propellant through [A] like any other: the ACS mass flow is part of
     the mass depletion.
The command is held until the next tick (zero-order hold). An impulsive thruster switches
at the tick; a ramping one moves linearly from its level at the tick to the new one over
`ramp_time` (the ERRATA 7 ramp, here between any two levels), so its mass flow stays
continuous and the closed-system momentum has no switching jumps (ERRATA 11).
The mapping works about the spacecraft's centre of mass at t = 0 (nozzle positions
r_NB_B - r_CB_B(0)); for layouts of pure couples (no net force) the point does not matter.
A thruster that is both controlled and fired by a `[[burn]]` follows the burn while it is on
(its ramp-down included): the mapping is re-planned with the remaining thrusters (issue 11),
which give the commanded torque without it when they can.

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
`control/torque_mapped_B` (torque about C(0) of the thrusts commanded, after saturation;
equals torque_B for an ideal torque).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from propdyn.engine.gnc.force_mapping import ThrusterForceMapping, uncontrollable_axes
from propdyn.engine.gnc.references import fixed_direction, rotation_dcm
from propdyn.engine.layout import Field
from propdyn.scenarios.errors import Problem, ScenarioError

CONTROL_SERIES = (  # appended to every row of a run with [control], in the order of compiled_tick's
    #              held row (FswState.row)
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
    burn: int = -1  # its index in [[burn]] (messages)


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
    saturation: str = "scale"  # control.saturation: "scale" or "torque_priority"
    mapping_thrust: str = "rated"  # control.mapping_thrust: "rated" or "feed_pressure"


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
    pointings = tuple(_pointing(i, b, names.index(b.thruster), kernel, ramp_times)
                      for i, b in enumerate(scenario.burn)
                      if b.pointed)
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


def _pointing(i, burn, j, kernel, ramp_times) -> Pointing:
    RP = thrust_alignment(-kernel.thrusters.exhaust_B[j])
    sigma_PN = None
    if burn.direction_N is not None:
        sigma_PN = fixed_direction(np.asarray(burn.direction_N, dtype=float))[0]
    return Pointing(float(burn.start), float(burn.end + ramp_times[j]),
                    burn.attitude == "velocity", sigma_PN, RP, i)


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
        ramp_time=np.asarray(ramp_times, dtype=float)[idx], mapping=mapping,
        saturation=control.saturation, mapping_thrust=control.mapping_thrust)


def _check_torque_axes(r, g, names, source) -> None:
    bad = uncontrollable_axes(r, g)
    if bad:
        axes = ", ".join(f"{a} ({'xyz'[a]})" for a in bad)
        raise ScenarioError(source, [Problem(
            "control.thrusters",
            f"the thrusters {', '.join(names)} cannot produce torque about body axis {axes}: "
            f"no pure torque of both signs about each; add or turn thrusters")])
