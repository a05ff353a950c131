"""Scenario (validated pydantic model) -> CompiledModel: kernel arrays, schedule, settings, x0.

Everything the right-hand side needs is decided here, once. The scenario was already
validated; what is checked here is only what needs the compiled arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from propdyn import _jit_cache
from propdyn.engine.effectors.hub import O as HUB_OUT
from propdyn.engine.formulas import G0, TANK_GEOMETRY, TANK_MODELS
from propdyn.engine import pressure_formulas as pf
from propdyn.engine.effectors.pressurisation import pressure_params
from propdyn.engine.flight_software.spec import FlightSoftwareSpec, compile_flight_software
from propdyn.engine.model import (
    GRAVITY_J2, GRAVITY_NONE, GRAVITY_POINT, MASS_MODELS, GravityParams, HubParams, KernelModel,
    PendulumParams, Segment, StateLayout, TankParams, ThrusterParams, kinds_present,
    new_workspace, nozzle_disc_moment,
)
from propdyn.engine.orbits import Elements, elements_to_rv
from propdyn.engine.schedule import Burn, ValveSwitch
from propdyn.engine.stepping.segment import IntegratorSettings, outputs

@dataclass(frozen=True)
class CompiledModel:
    kernel: KernelModel
    layout: StateLayout
    x0: np.ndarray
    settings: IntegratorSettings
    duration: float
    output_interval: float
    tank_names: tuple[str, ...]
    thruster_names: tuple[str, ...]
    pendulum_names: tuple[str, ...]
    A0: np.ndarray  # nominal mixing matrix (n_tank, n_thr)
    burns: list[Burn]
    valves: list[ValveSwitch]
    ramp_times: np.ndarray
    pend_P0_B: np.ndarray  # (n_pend, 3, 3) initial pendulum frames
    name: str = ""
    description: str = ""
    extras: dict = field(default_factory=dict)
    flight_software: FlightSoftwareSpec | None = None  # [control] and pointed burns
    mixture: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (n_thr,)
    leak_start: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n_thr,) inf: none

    @property
    def dynamics_forms(self) -> list[tuple[bool, bool, bool, bool, bool]]:
        """The forms of `dynamics` its run compiles: (tanks, thrusters, pendulums present,
        slaved passes, pressure-fed nozzles) each (engine/dynamics._form,
        propdyn._jit_cache.form_kernels)."""
        spec = self.flight_software
        slaved = spec is not None and spec.law is None and bool(spec.pointings)
        return _forms(tuple(kind is not None for kind in self.kernel.kinds), slaved)


def dynamics_forms(scenario) -> list[tuple[bool, bool, bool, bool, bool]]:
    """CompiledModel.dynamics_forms of the scenario's model, without compiling it (which runs
    a kernel): its kinds (leaks are nozzles; an orifice leak's flow, like a thruster's
    performance other than constant, depends on the feed pressure) and whether burns are
    pointed without [control]."""
    leaks = _leak_nozzles(scenario)
    kinds = (bool(scenario.tank), bool(scenario.thruster) or bool(leaks),
             bool(scenario.pendulum), _pressure_fed(_perf_codes(scenario.thruster, leaks)))
    slaved = _jit_cache.compile_kind(scenario) == "run:pointed"  # (one rule: no [control])
    return _forms(kinds, slaved)


def _forms(kinds, slaved: bool) -> list[tuple[bool, bool, bool, bool, bool]]:
    """[(tanks, thrusters, pendulums, slaved, pressure_fed)]: one form, the slaved passes'
    in a run with pointed burns (engine/dynamics._pointed)."""
    tanks, nozzles, pendulums, pressure_fed = kinds
    return [(tanks, nozzles, pendulums, slaved, pressure_fed)]


def _perf_codes(thrusters, leaks) -> np.ndarray:
    """Each nozzle's pressure_formulas.PERFORMANCE_MODELS code: the thrusters', then the
    leaks' (an orifice's flow follows the feed pressure)."""
    return np.array([pf.PERFORMANCE_MODELS.index(th.performance.model) for th in thrusters]
                    + [leak.perf_code for leak in leaks], dtype=np.int64)


def _pressure_fed(perf_codes: np.ndarray) -> bool:
    """Some nozzle's flow depends on its feed pressure (model.Kinds.pressure_fed)."""
    return bool(np.any(perf_codes != pf.PERF_CONSTANT))


def _vec(v) -> np.ndarray:
    return np.asarray(v, dtype=float).reshape(3)


def _mat(v) -> np.ndarray:
    return np.asarray(v, dtype=float).reshape(3, 3)


def _gravity(env) -> GravityParams:
    """The schema fills mu and radius from the body's table (schema.CENTRAL_BODIES) unless
    the scenario overrides them; J2 is on only when given."""
    if env.central_body == "none":
        return GravityParams(GRAVITY_NONE, 0.0, 0.0, 1.0)
    j2 = float(env.j2)
    return GravityParams(GRAVITY_J2 if j2 != 0.0 else GRAVITY_POINT, float(env.mu), j2,
                         float(env.radius),
                         0.0 if env.allow_below_surface else float(env.radius))


def _initial_translation(initial, mu: float) -> tuple[np.ndarray, np.ndarray]:
    orbit = initial.orbit
    if orbit is None:
        return np.zeros(3), np.zeros(3)
    if orbit.r_BN_N is not None:
        return _vec(orbit.r_BN_N), _vec(orbit.v_BN_N)
    el = Elements(orbit.a, orbit.e, np.radians(orbit.i_deg), np.radians(orbit.raan_deg),
                  np.radians(orbit.argp_deg), np.radians(orbit.nu_deg))
    return elements_to_rv(el, mu)


def _tanks(tanks, pend: PendulumParams) -> TankParams:
    """`rigid_share`: the share of a tank's propellant its pendulums do not carry."""
    n = len(tanks)
    rigid_share = np.ones(n)
    for k in range(pend.n):
        if pend.tank[k] >= 0:
            rigid_share[pend.tank[k]] -= pend.share[k]
    geometry = np.zeros((n, len(TANK_GEOMETRY)))
    for i, t in enumerate(tanks):  # each model has only the geometry it reads
        given = t.model_dump(include=set(TANK_GEOMETRY))
        geometry[i] = [float(given.get(name, 0.0)) for name in TANK_GEOMETRY]
    return TankParams(
        n=n, model=np.array([TANK_MODELS.index(t.model) for t in tanks], dtype=np.int64),
        geometry=geometry, r_TB_B=np.array([_vec(t.r_TB_B) for t in tanks]).reshape(n, 3),
        dcm_TB=np.array([_mat(t.dcm_TB) for t in tanks]).reshape(n, 3, 3),
        rigid_share=rigid_share)


def _tank_gas(tanks) -> dict:
    """The PressureParams fields of the tanks' gas (issue 16)."""
    n = len(tanks)
    gas = np.array([t.gas_parameters() for t in tanks]).reshape(n, len(pf.GAS_PARAMETERS))
    gas_model = np.array([pf.PRESSURISATION_MODELS.index(t.pressurisation.model)
                          for t in tanks], dtype=np.int64)
    lockup = np.array([pf.lockup_mass(row) if code == pf.REGULATED_THEN_BLOWDOWN else -1.0
                       for code, row in zip(gas_model, gas)])
    return dict(gas_model=gas_model, gas=gas, lockup_mass=lockup.reshape(n))


def _leak_nozzles(scenario) -> list[SimpleNamespace]:
    """Each [[leak]] as the nozzle that carries it (after the thrusters): its point and
    venting direction, its constant flow (rate, jet speed) or its orifice (Cd A, density,
    ambient pressure; pressurisation.full_throttle), a point exit (no [K] disc); isotropic:
    no jet (exhaust speed 0), the mass leaves with the local velocity. A tank's leak is fed
    by that tank alone; a line's by the thruster's feed (its valves follow, `_valves`), at
    the same share-weighted feed pressure (the schema checked the line's one density)."""
    by_name = {t.name: t for t in scenario.tank}
    feeds = {t.name: t.feed for t in scenario.thruster}
    nozzles = []
    for leak in scenario.leak:
        feed = {leak.tank: 1.0} if leak.line is None else dict(feeds[leak.line])
        tank = (by_name[leak.tank] if leak.line is None
                else scenario.feeding_tanks(leak.line)[0])
        directed = leak.direction_B is not None
        orifice = leak.model == "orifice"
        nozzles.append(SimpleNamespace(
            name=leak.name, r_NB_B=leak.r_LB_B,
            exhaust_B=leak.direction_B if directed else (0.0, 0.0, 1.0), exit_radius=0.0,
            max_mass_flow=0.0 if orifice else float(leak.rate),
            # an orifice's speed follows from the pressure: 1 marks it directed
            speed=(1.0 if orifice else float(leak.speed)) if directed else 0.0,
            orifice=((leak.discharge_coefficient * leak.area, tank.propellant_density(),
                      leak.ambient_pressure) if orifice else (0.0, 0.0, 0.0)),
            perf_code=pf.PERF_ORIFICE if orifice else pf.PERF_CONSTANT,
            feed=feed, line=leak.line, start=float(leak.start)))
    return nozzles


def _valves(scenario, thr_names, tank_names, leaks) -> list[ValveSwitch]:
    """The [[valve]] switches, each followed by the lines that leak from its thruster."""
    valves = []
    for v in scenario.valve:
        column = _mixing_column(v.feed, tank_names)
        valves.append(ValveSwitch(float(v.time), thr_names.index(v.thruster), column))
        valves += [ValveSwitch(float(v.time), thr_names.index(lk.name), column)
                   for lk in leaks if lk.line == v.thruster]
    return valves


def _thrusters(thrusters, leaks=()) -> tuple[ThrusterParams, dict, np.ndarray]:
    """(params, the PressureParams fields of their performance, ramp times)."""
    n = len(thrusters) + len(leaks)
    nozzles = list(thrusters) + list(leaks)
    e = np.array([_vec(th.exhaust_B) / np.linalg.norm(_vec(th.exhaust_B)) for th in nozzles]
                 ).reshape(n, 3)
    c = np.array([th.isp * G0 for th in thrusters] + [lk.speed for lk in leaks])
    perf = _performance(thrusters)
    k = len(thrusters)
    perf["perf_model"] = _perf_codes(thrusters, leaks)
    for key in ("table", "table_n", "extrapolate", "poly", "t_ref"):
        pad = np.zeros((len(leaks), *perf[key].shape[1:]), dtype=perf[key].dtype)
        perf[key] = np.concatenate([perf[key], pad])
    perf["orifice"] = np.zeros((n, 3))
    for i, lk in enumerate(leaks):
        perf["orifice"][k + i] = lk.orifice
    params = ThrusterParams(
        n=n, r_NB_B=np.array([_vec(th.r_NB_B) for th in nozzles]).reshape(n, 3),
        exhaust_B=e, max_flow=np.array([th.max_mass_flow for th in nozzles]),  # eq. 27
        exhaust_speed=c,
        disc_J_B=np.array([nozzle_disc_moment(e[j], th.exit_radius)
                           for j, th in enumerate(nozzles)]).reshape(n, 3, 3),
        pressure_fed=_pressure_fed(perf["perf_model"]))
    ramp = np.array([float(th.ramp_time) if th.model == "ramping" else 0.0 for th in thrusters]
                    + [0.0] * len(leaks))
    return params, perf, ramp


def _performance(thrusters) -> dict:
    """The PressureParams fields of thrust and Isp against feed pressure (issue 16)."""
    n = len(thrusters)
    perfs = [th.performance for th in thrusters]
    rows = max([len(p.pressure) for p in perfs if p.model == "table"], default=1)
    table = np.zeros((n, 3, rows))
    table_n = np.zeros(n, dtype=np.int64)
    poly = np.zeros((n, 2, pf.N_GMAT_COEFFICIENTS))
    t_ref = np.full(n, 20.0)
    extrapolate = np.zeros(n, dtype=np.bool_)
    for j, p in enumerate(perfs):
        if p.model == "table":
            k = len(p.pressure)
            table[j, :, :k] = [p.pressure, p.thrust, p.isp]
            table_n[j], extrapolate[j] = k, p.extrapolate
        elif p.model == "polynomial":
            poly[j] = p.coefficients()
            t_ref[j] = p.reference_temperature_C
    return dict(perf_model=_perf_codes(thrusters, ()), table=table, table_n=table_n,
                extrapolate=extrapolate, poly=poly, t_ref=t_ref)


def _pendulums(pendulums, tanks) -> PendulumParams:
    """A pendulum with `tank` carries a fixed share of that tank's propellant (its mass over
    the tank's initial mass) and drains with it; the rest of the tank is its rigid part."""
    tank_index = {t.name: i for i, t in enumerate(tanks)}
    n = len(pendulums)
    owner = np.array([tank_index.get(p.tank, -1) if p.tank else -1 for p in pendulums],
                     dtype=np.int64)
    share = np.array([p.mass / tanks[o].mass if o >= 0 else 0.0
                      for p, o in zip(pendulums, owner)])
    return PendulumParams(
        n=n, mass=np.array([float(p.mass) for p in pendulums]),
        length=np.array([float(p.length) for p in pendulums]),
        d_B=np.array([_vec(p.r_TB_B) for p in pendulums]).reshape(n, 3),
        damping_B=np.array([_mat(p.damping) for p in pendulums]).reshape(n, 3, 3),
        tank=owner, share=share.reshape(n))


def _pendulum_frames(pendulums) -> np.ndarray:
    """Rows p1, p2, p3 of each initial pendulum frame, in B (seed 002 eq. 75)."""
    return np.array([[_vec(p.p1_B), _vec(p.p2_B), _vec(p.p3_B)] for p in pendulums]
                    ).reshape(len(pendulums), 3, 3)


def _mixing_column(feed: dict, tank_names: list[str]) -> np.ndarray:
    col = np.zeros(len(tank_names))
    for name, share in feed.items():
        col[tank_names.index(name)] = float(share)
    return col


def _integrator_settings(sim) -> IntegratorSettings:
    """`step` is the RK4 step; given with an adaptive integrator it caps its step
    (scenario-format.md)."""
    given = "step" in sim.model_fields_set and sim.step is not None
    adaptive = sim.integrator != "rk4"
    return IntegratorSettings(
        method=sim.integrator, rtol=float(sim.rtol), atol=float(sim.atol),
        step=float(sim.step) if sim.step is not None else 0.1,
        max_step=float(sim.step) if (adaptive and given) else np.inf)


def _initial_centre_of_mass(kernel: KernelModel, x0: np.ndarray, pend_P0_B) -> np.ndarray:
    """r_CB_B at t = 0, from the kernel's own mass properties."""
    n = kernel.thrusters.n
    seg = Segment(0.0, np.zeros(n), np.zeros(n), np.zeros((kernel.tanks.n, n)), pend_P0_B,
                  np.zeros(3), np.zeros(3), new_workspace(kernel))
    row = outputs(0.0, x0, kernel, seg, kernel.at.n_out)
    return row[HUB_OUT.r_CB_B:HUB_OUT.r_CB_B + 3].copy()


def _flight_software_extras(spec: FlightSoftwareSpec | None) -> dict:
    """What the summary needs to know of the flight software (series.conserved_quantities):
    `control`: a controller fires; `ideal_actuators`: torques from outside act (an ideal
    control torque, or the attitude resets of prescribed pointing); `impulsive_control`: a
    controlled thruster switches impulsively at the ticks (ERRATA 11 jumps)."""
    if spec is None:
        return {}
    law = spec.law
    ideal = law is None or law.mapping is None
    impulsive = law is not None and bool(np.any(law.ramp_time <= 0.0))
    return {"control": law is not None, "ideal_actuators": ideal,
            "impulsive_control": impulsive}


def compile_model(scenario, source: str | None = None) -> CompiledModel:
    """`source` names the file in errors found here (default: the scenario's name)."""
    tanks, thrusters, pendulums = scenario.tank, scenario.thruster, scenario.pendulum
    leaks = _leak_nozzles(scenario)  # carried as nozzles after the thrusters
    tank_names = [t.name for t in tanks]
    thr_names = [t.name for t in thrusters] + [lk.name for lk in leaks]
    layout = StateLayout(tank_names, [p.name for p in pendulums], thr_names)

    grav = _gravity(scenario.environment)
    thr, perf, ramp = _thrusters(thrusters, leaks)
    A0 = np.zeros((len(tanks), len(thr_names)))
    for j, th in enumerate(list(thrusters) + leaks):
        A0[:, j] = _mixing_column(th.feed, tank_names)

    sim = scenario.simulation
    hub = scenario.hub
    pend = _pendulums(pendulums, tanks)
    kernel = KernelModel(
        hub=HubParams(float(hub.mass), _vec(hub.r_BcB_B), _mat(hub.inertia_Bc_B)),
        gravity=grav, tanks=_tanks(tanks, pend), thrusters=thr, pendulums=pend,
        pressure=pressure_params(**_tank_gas(tanks), **perf),
        mass_model=MASS_MODELS[sim.mass_model], at=layout.offsets(),
        kinds=kinds_present(len(tanks), len(thr_names), len(pendulums), thr.pressure_fed))

    initial = scenario.initial
    r0, v0 = _initial_translation(initial, grav.mu)
    att = initial.attitude
    x0 = np.zeros(layout.n_state)
    x0[layout.R] = r0
    x0[layout.V] = v0
    x0[layout.SIGMA] = _vec(att.sigma_BN)
    x0[layout.OMEGA] = _vec(att.omega_BN_B)
    x0[layout.tanks] = [float(t.mass) for t in tanks]
    for k, p in enumerate(pendulums):
        x0[layout.pendulum(k)] = [p.phi, p.theta, p.phi_dot, p.theta_dot]

    burns = [Burn(thr_names.index(b.thruster), float(b.start), float(b.duration),
                  float(b.throttle)) for b in scenario.burn]
    valves = _valves(scenario, thr_names, tank_names, leaks)
    settings = _integrator_settings(sim)
    label = source or f"scenario {scenario.name!r}"
    pend_P0_B = _pendulum_frames(pendulums)
    has_control = scenario.control is not None
    r_CB_B0 = _initial_centre_of_mass(kernel, x0, pend_P0_B) if has_control else np.zeros(3)
    flight = compile_flight_software(scenario, kernel, thr_names, ramp, r_CB_B0, label)
    return CompiledModel(
        kernel=kernel, layout=layout, x0=x0, settings=settings, duration=float(sim.duration),
        output_interval=float(sim.output_interval), tank_names=tuple(tank_names),
        thruster_names=tuple(thr_names), pendulum_names=tuple(p.name for p in pendulums), A0=A0,
        burns=burns, valves=valves, ramp_times=ramp, pend_P0_B=pend_P0_B, name=scenario.name,
        description=scenario.description,
        extras=_flight_software_extras(flight), flight_software=flight,
        mixture=np.array([th.feed_mode == "mixture" for th in thrusters] + [False] * len(leaks),
                         dtype=bool),
        leak_start=np.array([np.inf] * len(thrusters) + [lk.start for lk in leaks]),
    )
