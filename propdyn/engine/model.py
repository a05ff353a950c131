"""The compiled model: everything the right-hand side needs, as named arrays per effector.

`KernelModel` is what the jitted kernels receive: one NamedTuple of parameters per effector
kind (`m.tanks.geometry`, `m.thrusters.max_flow`, ...), decided once at compile time, and
`m.at`, the offsets of the declared layout. `Segment` is what stays constant between two
discontinuities (throttles, effective [A], pendulum frames, held control commands).
`model_layout` composes the effectors' declared state blocks and output fields
(layout.py): the one place the state vector and the diagnostics row are laid out.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import types

from propdyn.engine.effectors import hub, pendulums, pointing, pressurisation, tanks, thrusters
from propdyn.engine.effectors.contract import (
    Flows, MassProps, Momenta, System, new_mass_props, new_momenta, new_system,
)
from propdyn.engine.effectors.gravity import (  # noqa: F401 - re-exported
    GRAVITY_J2, GRAVITY_NONE, GRAVITY_POINT, GravityParams,
)
from propdyn.engine.effectors.hub import HubParams
from propdyn.engine.effectors.pendulums import PendulumData, PendulumParams
from propdyn.engine.effectors.pressurisation import GasData, PressureParams
from propdyn.engine.effectors.pointing import (  # noqa: F401 - re-exported
    POINT_FIXED, POINT_FREE, POINT_VELOCITY,
)
from propdyn.engine.effectors.tanks import TankData, TankParams
from propdyn.engine.effectors.thrusters import ThrusterParams
from propdyn.engine.formulas import G0  # noqa: F401 - re-exported
from propdyn.engine.layout import Layout, Offsets

MASS_MODEL_FULL, MASS_MODEL_QUASI_STATIC = 0, 1
MASS_MODELS = {"full": MASS_MODEL_FULL, "quasi-static": MASS_MODEL_QUASI_STATIC}


class Kinds(NamedTuple):
    """Which effector kinds have instances, said by the type numba sees: True, or None for a
    kind the scenario has none of. `dynamics` is compiled once per combination, without the
    code of the absent kinds (dynamics._forms; issue 12, compile time)."""

    tanks: bool | None
    thrusters: bool | None  # leaks are nozzles too
    pendulums: bool | None
    pressure_fed: bool | None = None  # a nozzle's flow depends on its feed pressure (issue 16)


def kinds_present(n_tank: int, n_thr: int, n_pend: int, pressure_fed: bool = False) -> Kinds:
    return Kinds(True if n_tank else None, True if n_thr else None, True if n_pend else None,
                 True if pressure_fed else None)


def present_in(model_type) -> tuple[bool, bool, bool, bool]:
    """In an @overload, from the numba type of a KernelModel: (tanks, thrusters, pendulums,
    pressure_fed), whether each kind has instances."""
    kinds = model_type.types[model_type.fields.index("kinds")]
    return tuple(not isinstance(k, types.NoneType) for k in kinds.types)


class KernelModel(NamedTuple):
    hub: HubParams
    gravity: GravityParams  # of the central body, evaluated at the centre of mass C
    tanks: TankParams
    thrusters: ThrusterParams
    pendulums: PendulumParams
    pressure: PressureParams  # tank gas and feed performance (issue 16), read by its roles only
    mass_model: int
    at: Offsets  # where each block starts (model_layout)
    kinds: Kinds  # the kinds with instances, from the counts (compile.py: kinds_present)

    # Python-side shorthands (the kernels read m.tanks.n, m.at.i_tank)
    @property
    def n_tank(self) -> int:
        return self.tanks.n

    @property
    def n_thr(self) -> int:
        return self.thrusters.n

    @property
    def n_pend(self) -> int:
        return self.pendulums.n

    @property
    def i_tank(self) -> int:
        return self.at.i_tank

    @property
    def i_pend(self) -> int:
        return self.at.i_pend

    @property
    def i_exh(self) -> int:
        return self.at.i_exh

    @property
    def n_state(self) -> int:
        return self.at.n_state


class Workspace(NamedTuple):
    """What one evaluation of the dynamics fills (MuJoCo's mjData): allocated once per run
    (`new_workspace`), the accumulators zeroed and each effector's data overwritten in place
    at every evaluation, so that the hot kernel allocates none of them. Evaluations are
    sequential (one run per process or thread): a workspace is never shared by two runs."""

    mp: MassProps
    system: System
    mom: Momenta
    fl: Flows  # thrusters
    td: TankData
    pd: PendulumData
    gas: GasData  # the tanks' gas (pressurisation.fill_gas)


def new_workspace(kernel: KernelModel) -> Workspace:
    return Workspace(new_mass_props(), new_system(), new_momenta(),
                     thrusters.new_data(kernel.thrusters.n),
                     tanks.new_data(kernel.tanks.n),
                     pendulums.new_data(kernel.pendulums.n),
                     pressurisation.new_data(kernel.tanks.n, kernel.thrusters.n))


class Segment(NamedTuple):
    t0: float  # throttle_j(t) = thr_a[j] + thr_b[j] (t - t0)
    thr_a: np.ndarray  # (n_thr,)
    thr_b: np.ndarray  # (n_thr,) [1/s]
    A: np.ndarray  # (n_tank, n_thr) effective mixing matrix (empty tanks' rows zeroed)
    pend_P_B: np.ndarray  # (n_pend, 3, 3) rows p1, p2, p3 of each pendulum frame in B
    torque_B: np.ndarray  # (3,) ideal control torque held over the segment
    force_B: np.ndarray  # (3,) ideal control force held over the segment
    work: Workspace  # the run's workspace (new_workspace), passed along
    # prescribed pointing of a burn (no [control]): the attitude is slaved (effectors/pointing)
    point_mode: int = 0  # POINT_FREE, POINT_VELOCITY ([BN] = point_R [PN](r_B, v_B)), POINT_FIXED
    # (3, 3) [RP] along the velocity, [BN] itself when fixed; None in a run without pointed
    # burns: its kernels are then compiled without the slaved passes (dynamics._forms)
    point_R: np.ndarray | None = None


class StateLayout(Layout):
    """The layout of one model (layout.Layout) with the slices the Python side uses."""

    def __init__(self, tank_names=(), pendulum_names=(), thruster_names=()):
        tank_names, pendulum_names = tuple(tank_names), tuple(pendulum_names)
        thruster_names = tuple(thruster_names)
        super().__init__(
            # the state vector: hub, tanks, pendulums, exhaust bookkeeping
            state_order=[(hub.KIND, ("hub",)), (tanks.KIND, tank_names),
                         (pendulums.KIND, pendulum_names), (thrusters.KIND, thruster_names)],
            # the diagnostics row (and the result's series, in this order)
            output_order=[(hub.KIND, ("hub",)), (tanks.KIND, tank_names),
                          (thrusters.KIND, thruster_names), (pendulums.KIND, pendulum_names),
                          (pointing.KIND, ("pointing",))])
        self.n_tank, self.n_pend, self.n_thr = (len(tank_names), len(pendulum_names),
                                                len(thruster_names))

    def offsets(self) -> Offsets:
        return Offsets(i_tank=self.i_tank, i_pend=self.i_pend, i_exh=self.i_exh,
                       i_thr=self.state_start("thruster"), n_state=self.n_state,
                       o_tank=self.output_start("tank"), o_thr=self.output_start("thruster"),
                       o_pend=self.output_start("pendulum"), o_point=self.output_start(""),
                       n_out=self.n_out)

    def _hub(self, field: str) -> slice:
        return self.state_slice("hub", 0, field)

    @property
    def R(self) -> slice:
        return self._hub("r_BN_N")

    @property
    def V(self) -> slice:
        return self._hub("v_BN_N")

    @property
    def SIGMA(self) -> slice:
        return self._hub("sigma_BN")

    @property
    def OMEGA(self) -> slice:
        return self._hub("omega_BN_B")

    @property
    def i_tank(self) -> int:
        return self.state_start("tank")

    @property
    def i_pend(self) -> int:
        return self.state_start("pendulum")

    @property
    def i_exh(self) -> int:
        return self.shared_state_start("thruster")

    @property
    def tanks(self) -> slice:
        return self.field_slice("tank", "mass")

    def pendulum(self, k: int) -> slice:
        return self.state_slice("pendulum", k)

    @property
    def exhaust_P(self) -> slice:
        return self.field_slice("thruster", "P_exh_N")

    @property
    def exhaust_H(self) -> slice:
        return self.field_slice("thruster", "H_exh_N")

    @property
    def thruster_mass(self) -> slice:
        return self.field_slice("thruster", "propellant_used")

    @property
    def thruster_dv(self) -> slice:
        return self.field_slice("thruster", "delta_v")


def nozzle_disc_moment(exhaust_B: np.ndarray, exit_radius: float) -> np.ndarray:
    """int [rho~][rho~]^T dA / A over the exit disc: (R^2/4)(1 + e e^T) (eq. 54, A/4pi = R^2/4)."""
    e = np.asarray(exhaust_B, dtype=float)
    return 0.25 * exit_radius**2 * (np.eye(3) + np.outer(e, e))
