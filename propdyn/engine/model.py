"""The compiled model: everything the right-hand side needs, as plain arrays.

`KernelModel` is what the jitted kernels receive (a NamedTuple of floats, ints and arrays,
decided once at compile time, never changed). `Segment` is what stays constant between two
discontinuities (throttles, effective [A], pendulum frames, held control commands).
`StateLayout` says which slice of the flat state vector belongs to whom (docs/engine.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

G0 = 9.80665  # standard gravity [m/s^2], every Isp relation (scenario-format.md)

GRAVITY_NONE, GRAVITY_POINT, GRAVITY_J2 = 0, 1, 2
MASS_MODEL_FULL, MASS_MODEL_QUASI_STATIC = 0, 1
MASS_MODELS = {"full": MASS_MODEL_FULL, "quasi-static": MASS_MODEL_QUASI_STATIC}


class KernelModel(NamedTuple):
    # hub
    hub_mass: float
    r_BcB_B: np.ndarray  # (3,)
    I_hub_Bc_B: np.ndarray  # (3, 3) about the hub centre of mass
    # gravity of the central body, evaluated at the spacecraft centre of mass C
    gravity_model: int
    mu: float
    j2: float
    r_eq: float
    # tanks
    n_tank: int
    tank_model: np.ndarray  # (n,) int64, tank_models.CONSTANT_VOLUME...
    tank_params: np.ndarray  # (n, 4) radius, half_height, density, 0
    tank_r_TB_B: np.ndarray  # (n, 3) tank centre
    tank_dcm_TB: np.ndarray  # (n, 3, 3) [TB]: v_T = [TB] v_B
    # thrusters
    n_thr: int
    thr_r_NB_B: np.ndarray  # (n, 3) nozzle exit centre
    thr_exhaust_B: np.ndarray  # (n, 3) unit exhaust direction (thrust acts opposite)
    thr_max_flow: np.ndarray  # (n,) full-throttle outflow T / (Isp g0) [kg/s]
    thr_exhaust_speed: np.ndarray  # (n,) Isp g0 [m/s]
    thr_disc_J_B: np.ndarray  # (n, 3, 3) nozzle-disc second moment per unit mass (eq. 54)
    # pendulums (slosh)
    n_pend: int
    pend_mass: np.ndarray  # (n,)
    pend_length: np.ndarray  # (n,)
    pend_d_B: np.ndarray  # (n, 3) pivot (tank centre) r_TB_B
    pend_damping_B: np.ndarray  # (n, 3, 3)
    pend_tank: np.ndarray  # (n,) int64 index of the tank it drains with, -1 if none
    pend_share: np.ndarray  # (n,) share of its tank's propellant this pendulum carries
    # switches and layout
    mass_model: int
    i_tank: int
    i_pend: int
    i_exh: int
    n_state: int


class Segment(NamedTuple):
    t0: float  # throttle_j(t) = thr_a[j] + thr_b[j] (t - t0)
    thr_a: np.ndarray  # (n_thr,)
    thr_b: np.ndarray  # (n_thr,) [1/s]
    A: np.ndarray  # (n_tank, n_thr) effective mixing matrix (empty tanks' rows zeroed)
    pend_P_B: np.ndarray  # (n_pend, 3, 3) rows p1, p2, p3 of each pendulum frame in B
    torque_B: np.ndarray  # (3,) ideal control torque held over the segment
    force_B: np.ndarray  # (3,) ideal control force held over the segment
    # prescribed pointing of a burn (no [control]): the attitude is slaved (rhs.dynamics)
    point_mode: int = 0  # POINT_FREE, POINT_VELOCITY ([BN] = point_R [PN](r_B, v_B)), POINT_FIXED
    point_R: np.ndarray = np.eye(3)  # (3, 3) [RP] along the velocity, [BN] itself when fixed


POINT_FREE, POINT_VELOCITY, POINT_FIXED = 0, 1, 2


@dataclass(frozen=True)
class StateLayout:
    n_tank: int
    n_pend: int
    n_thr: int

    R = slice(0, 3)
    V = slice(3, 6)
    SIGMA = slice(6, 9)
    OMEGA = slice(9, 12)

    @property
    def i_tank(self) -> int:
        return 12

    @property
    def i_pend(self) -> int:
        return self.i_tank + self.n_tank

    @property
    def i_exh(self) -> int:
        return self.i_pend + 4 * self.n_pend

    @property
    def n_state(self) -> int:
        return self.i_exh + 6 + 2 * self.n_thr

    @property
    def tanks(self) -> slice:
        return slice(self.i_tank, self.i_pend)

    def pendulum(self, k: int) -> slice:
        return slice(self.i_pend + 4 * k, self.i_pend + 4 * k + 4)

    @property
    def exhaust_P(self) -> slice:
        return slice(self.i_exh, self.i_exh + 3)

    @property
    def exhaust_H(self) -> slice:
        return slice(self.i_exh + 3, self.i_exh + 6)

    @property
    def thruster_mass(self) -> slice:
        return slice(self.i_exh + 6, self.i_exh + 6 + self.n_thr)

    @property
    def thruster_dv(self) -> slice:
        return slice(self.i_exh + 6 + self.n_thr, self.i_exh + 6 + 2 * self.n_thr)


def nozzle_disc_moment(exhaust_B: np.ndarray, exit_radius: float) -> np.ndarray:
    """int [rho~][rho~]^T dA / A over the exit disc: (R^2/4)(1 + e e^T) (eq. 54, A/4pi = R^2/4)."""
    e = np.asarray(exhaust_B, dtype=float)
    return 0.25 * exit_radius**2 * (np.eye(3) + np.outer(e, e))
