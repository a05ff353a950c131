"""The hot kernel: state derivative of the whole spacecraft, and the diagnostics it implies.

`dynamics` only orchestrates (docs/engine.md): each effector kind, in its own module under
effectors/, adds its mass properties, its terms of the coupled system
    [A B; C D] [a_B; omegadot] = [f_trans; f_rot]
(translation eqs. 26/29, rotation eq. 55, back-substitution form), its state derivatives,
its momentum and its outputs, through named tuples (effectors/contract.py). The hub solves;
gravity acts at the centre of mass C and is added afterwards. Each role gets only its own
parameters (`m.tanks`, ...) and offsets (`m.at`): passing the whole model to every call
would cost a reference count per array per call.
"""

from __future__ import annotations

import types as pytypes

import numpy as np
from numba import njit, types
from numba.extending import overload

from propdyn._jit_cache import dynamics_form
from propdyn.engine.effectors import (
    flow_lines, gravity, hub, pendulums, pointing, pressurisation, tanks, thrusters,
)
from propdyn.engine.effectors.contract import (
    M, MDOT, Q, Body, rigid_terms, zero_momenta, zero_sums,
)
from propdyn.engine.effectors.gravity import gravity_acceleration
from propdyn.engine.effectors.hub import X
from propdyn.engine.effectors.pointing import (
    A_F, A_FDOT, A_M, A_MDOT, A_OMEGA, A_R_C, A_SIGMA, AUX_SIZE, POINT_FIXED, POINT_FREE,
    SLAVE_DT, slaved_attitude,
)
from propdyn.engine.gnc.mrp import dcm_to_mrp, mrp_to_dcm
from propdyn.engine.model import MASS_MODEL_FULL, present_in
from propdyn.engine.vec import cross, mtv, mv, put, solve_in_place


# The kinds a form of `dynamics` is compiled with: its own globals (numba prunes a branch on
# a global constant before typing), set by `_form`; these module values are never compiled.
# PRESSURE_FED: a nozzle's flow depends on its feed pressure (the code of thrust and Isp
# against pressure, a third of a thruster model's compile, only where it is used).
TANKS = THRUSTERS = PENDULUMS = PRESSURE_FED = True


# Each compiled (not inlined) call increments and decrements the reference count of every
# array its arguments hold, about 50 for the model and the segment: the coupled body is
# therefore written in `dynamics` itself, the roles that take many arrays inlined into it.
# (It was an inline="always" function, whose IR numba deep-copied into dynamics and into the
# slaved copy: tests/engine on a fresh cache 554 -> 322 s; a cold rocket-centrifugal
# unchanged within noise, bench/README.md.) Tried and slower: one inlined copy run in a loop
# of passes (no gain), `dynamics` inlined into the steppers (a cached DOP853 closed loop 1.9x
# slower, not understood; bench/README.md).
def dynamics(t, x, m, seg, xdot, out, want_out, omegadot_in=None, aux=None):
    """xdot = f(t, x); when `want_out`, also fill the diagnostics row `out` (layout.py).
    In a burn with prescribed pointing (seg.point_mode) the attitude is slaved to the
    burn's reference (`slaved_dynamics`); otherwise every state is integrated.
    slaved_dynamics' own passes give `omegadot_in` and `aux`: omegadot is then
    `omegadot_in` (the attitude is slaved) and `aux` receives what it needs
    (effectors/pointing.py). Whether they are given is decided when compiling (numba
    prunes a branch on an argument that is None); where given, a segment with point_mode
    POINT_FREE leaves them unused (`_pointed`: the coasts of a run with pointed burns).

    Compiled code calls one of its forms (`_forms`): one per combination of the kinds with
    instances (m.kinds) and of the slaved passes, each without the code of what it does not
    have (TANKS, THRUSTERS, PENDULUMS, PRESSURE_FED are the form's constants)."""
    if omegadot_in is None:  # (a run without pointed burns: `_forms`)
        if seg.point_mode != POINT_FREE:
            # a Segment built by hand with a point_mode but without point_R: say so rather
            # than leave xdot unwritten
            raise ValueError("a segment with prescribed pointing (point_mode) needs point_R")
    at, hb, tk, thr, pend = m.at, m.hub, m.tanks, m.thrusters, m.pendulums
    A, P_B, w = seg.A, seg.pend_P_B, seg.work
    fl, td, pd, gd, mp, system = w.fl, w.td, w.pd, w.gas, w.mp, w.system  # filled in place
    body = Body(x[X.omega_BN_B:X.omega_BN_B + 3], mrp_to_dcm(x[X.sigma_BN:X.sigma_BN + 3]),
                m.mass_model == MASS_MODEL_FULL)
    if TANKS and (PRESSURE_FED or want_out):
        pressurisation.fill_gas(x, m.pressure, at, gd)  # tank gas from the masses (issue 16)
    if THRUSTERS:
        thrusters.state(t, thr, seg.t0, seg.thr_a, seg.thr_b, A, fl)  # outflows
        if PRESSURE_FED:  # full flows and exhaust speeds at the feed pressures
            thrusters.pressure_fed_flows(t, thr, m.pressure, seg.t0, seg.thr_a, seg.thr_b, A,
                                         fl, gd)
    if TANKS:
        tanks.state(x, tk, at, A, fl, td)  # fuel bodies
    if PENDULUMS:
        pendulums.state(x, pend, at, P_B, td, pd)  # slosh masses

    # mass properties: the rigid effectors' terms follow from their sums (contract.py)
    zero_sums(mp, system)
    hub.mass_properties(hb, mp)
    if TANKS:
        tanks.mass_properties(tk, td, body, mp)
    rigid_terms(mp, body, system)
    # the other effectors' own terms of the coupled system
    if PENDULUMS:
        pendulums.coupled_terms(x, pend, at, P_B, pd, body, system)
        pendulums.mass_properties(x, pend, at, P_B, pd, mp)
    if TANKS and THRUSTERS:
        flow_lines.coupled_terms(tk, pend, thr, A, fl, td, pd, body, system)
    if THRUSTERS:
        thrusters.coupled_terms(thr, fl, body, system)
    hub.held_commands(seg.force_B, seg.torque_B, system)

    # solve for the non-gravitational acceleration of B and omegadot; gravity at C
    if omegadot_in is None or seg.point_mode == POINT_FREE:
        sol = solve_in_place(system.M, system.f)  # (the system is rebuilt at every call)
    else:  # a slaved pass (pruned in the form of runs without pointed burns)
        sol = pointing.solve_slaved(system, omegadot_in, aux)
    m_sc = mp.s[M]
    g_N, r_CN_N = gravity.at_centre_of_mass(m.gravity, x[X.r_BN_N:X.r_BN_N + 3], body.BN,
                                            mp.v[Q], m_sc)
    if THRUSTERS and aux is not None and seg.point_mode != POINT_FREE:
        pointing.record(thr, fl, m_sc, mp.s[MDOT], r_CN_N, aux)

    hub.derivatives(x, body, sol, g_N, xdot)
    if TANKS:
        tanks.derivatives(tk, at, td, xdot)
    if PENDULUMS:
        pendulums.derivatives(x, pend, at, pd, td, sol, xdot)
    if THRUSTERS:
        thrusters.derivatives(x, thr, at, fl, body, m_sc, xdot)  # zeroes the exhaust block
    else:
        xdot[at.i_exh:at.n_state] = 0.0  # the exhaust bookkeeping: nothing leaves

    if want_out:
        mom = w.mom
        zero_momenta(mom)
        hub.momentum(hb, body, mom)
        if TANKS:
            tanks.momentum(tk, td, body, mom)
        if PENDULUMS:
            pendulums.momentum(x, pend, at, P_B, pd, body, mom)
        if TANKS and THRUSTERS:
            flow_lines.momentum(tk, pend, thr, A, fl, td, pd, mom)
        X_B = thrusters.outflow_moment(thr, fl, mp.v[Q] / m_sc) if THRUSTERS else np.zeros(3)
        P_exh, H_exh = thrusters.exhaust_momenta(x, at)
        hub.outputs(x, body, mp, mom, X_B, r_CN_N, gravity.potential_per_mass(m.gravity, r_CN_N),
                    P_exh, H_exh, out)
        if TANKS:
            tanks.outputs(x, tk, at, td, gd, out)
        if THRUSTERS:
            thrusters.outputs(x, thr, at, fl, A, gd, out)
        if PENDULUMS:
            pendulums.outputs(x, pend, at, pd, out)
        if aux is None or seg.point_mode == POINT_FREE:
            pointing.outputs(at, xdot, False, out)  # (aux unused: any float array)
        else:
            pointing.outputs(at, aux, True, out)


_FORMS: dict[tuple[tuple[bool, bool, bool, bool], bool], pytypes.FunctionType] = {}


def _form(kinds: tuple[bool, bool, bool, bool], slaved: bool) -> pytypes.FunctionType:
    """`dynamics`' Python function with the kinds (tanks, thrusters, pendulums present, the
    nozzles pressure-fed) as constants of globals of its own, under a name of its own (numba
    caches a function by its name: one entry per form, propdyn._jit_cache.dynamics_form)."""
    key = (kinds, slaved)
    if key not in _FORMS:
        constants = dict(zip(("TANKS", "THRUSTERS", "PENDULUMS", "PRESSURE_FED"), kinds))
        tanks, nozzles, pendulums, pressure_fed = kinds
        name = dynamics_form(tanks, nozzles, pendulums, slaved=slaved, pressure_fed=pressure_fed)
        form = pytypes.FunctionType(dynamics.__code__, {**dynamics.__globals__, **constants},
                                    name, dynamics.__defaults__)
        form.__qualname__, form.__doc__ = name, dynamics.__doc__
        _FORMS[key] = form
    return _FORMS[key]


@overload(dynamics, jit_options={"cache": True})
def _forms(t, x, m, seg, xdot, out, want_out, omegadot_in=None, aux=None):
    """The form for m's kinds (model.Kinds: a kind is absent when its type is None). A run
    with pointed burns (its segments' point_R an array; None elsewhere) compiles one form,
    the slaved passes' (`omegadot_in` and `aux` given), which its steppers reach through
    `_pointed`: a dispatcher of its own, so that slaved_dynamics calling `dynamics` is no
    recursive call (which numba's cache does not link: that kernel crashed once loaded)."""
    given = omegadot_in is not None and not isinstance(omegadot_in,
                                                       (types.NoneType, types.Omitted))
    if not given and not isinstance(seg.types[seg.fields.index("point_R")], types.NoneType):
        return _pointed
    return _form(present_in(m), given)


def _pointed(t, x, m, seg, xdot, out, want_out, omegadot_in=None, aux=None):
    """`dynamics` in a run with pointed burns: slaved_dynamics while a pointed burn is on;
    otherwise the slaved passes' form with nothing slaved (point_mode POINT_FREE: omegadot
    solved for, `omegadot_in` and `aux` unused, xdot standing in for both), so that such a
    run compiles one form of `dynamics`, not two."""
    if seg.point_mode != POINT_FREE:
        slaved_dynamics(t, x, m, seg, xdot, out, want_out, np.zeros(AUX_SIZE))
    else:
        dynamics(t, x, m, seg, xdot, out, want_out, xdot, xdot)


@njit(cache=True)
def slaved_dynamics(t, x, m, seg, xdot, out, want_out, aux):
    """Prescribed pointing (issue 13): while the burn is on, sigma_BN, omega_BN and
    omegadot are those of the reference frame at every instant; the rotational state is
    not integrated (its derivative is 0; the caller sets it to the reference at the
    segment's end, `slaved_state`). Along the velocity, omega needs B's acceleration a_N,
    which depends (weakly: jet Coriolis, omega x (omega x c)) on omega: one pass with
    a_N = gravity at B, whose error in omega is of the non-thrust part of a_N only (thrust
    along e1 turns no axis), then the final pass with the a_N it gives (the fixed point's
    contraction is ~1e-6). omegadot_N: central difference of omega_PN(r, v, a) along
    r' = v, v' = a, a' = j over +-SLAVE_DT, with the jerk j = G(r_C) v + d/dt(F_N / m)
    (gravity gradient along v, the thrust's rate and turning; the rates of the small
    non-thrust accelerations left out)."""
    g = m.gravity
    y = x.copy()
    sig, om = X.sigma_BN, X.omega_BN_B
    if seg.point_mode == POINT_FIXED:
        put(y, sig, dcm_to_mrp(seg.point_R))
        y[om:om + 3] = 0.0
        dynamics(t, y, m, seg, xdot, out, want_out, np.zeros(3), aux)
    else:
        r, v = x[X.r_BN_N:X.r_BN_N + 3], x[X.v_BN_N:X.v_BN_N + 3]
        g_B = gravity_acceleration(g.model, g.mu, g.j2, g.r_eq, r)
        BN, w_N = slaved_attitude(x, seg, g_B)
        put(y, sig, dcm_to_mrp(BN))
        put(y, om, mv(BN, w_N))
        dynamics(t, y, m, seg, xdot, out, np.bool_(False), np.zeros(3), aux)
        a_N = xdot[X.v_BN_N:X.v_BN_N + 3].copy()
        BN, w_N = slaved_attitude(x, seg, a_N)
        w_B = mv(BN, w_N)
        # jerk: gravity gradient at C along v, and d/dt of the thrust acceleration F_N / m
        r_C = aux[A_R_C:A_R_C + 3].copy()
        h = SLAVE_DT
        g_p = gravity_acceleration(g.model, g.mu, g.j2, g.r_eq, r_C + h * v)
        g_m = gravity_acceleration(g.model, g.mu, g.j2, g.r_eq, r_C - h * v)
        m_sc, mdot_sc = aux[A_M], aux[A_MDOT]
        F_B, Fdot_B = aux[A_F:A_F + 3].copy(), aux[A_FDOT:A_FDOT + 3].copy()
        a_ng_B = mv(BN, a_N - gravity_acceleration(g.model, g.mu, g.j2, g.r_eq, r_C))
        jd_B = Fdot_B / m_sc - F_B * (mdot_sc / (m_sc * m_sc)) + cross(w_B, a_ng_B)
        j_N = (g_p - g_m) / (2.0 * h) + mtv(BN, jd_B)
        _, w_p = slaved_attitude(np.concatenate((r + h * v, v + h * a_N)), seg, a_N + h * j_N)
        _, w_m = slaved_attitude(np.concatenate((r - h * v, v - h * a_N)), seg, a_N - h * j_N)
        put(y, sig, dcm_to_mrp(BN))
        put(y, om, w_B)
        aux[:] = 0.0
        dynamics(t, y, m, seg, xdot, out, want_out, mv(BN, (w_p - w_m) / (2.0 * h)), aux)
    for a in range(3):
        xdot[sig + a] = 0.0
        xdot[om + a] = 0.0
        aux[A_SIGMA + a] = y[sig + a]
        aux[A_OMEGA + a] = y[om + a]


@njit(cache=True)
def slaved_state(t, x, m, seg):
    """x with its rotational state set to the slaved one (at a segment's end)."""
    aux = np.zeros(AUX_SIZE)
    slaved_dynamics(t, x, m, seg, np.empty_like(x), np.empty(0), np.bool_(False), aux)
    y = x.copy()
    put(y, X.sigma_BN, aux[A_SIGMA:A_SIGMA + 3])
    put(y, X.omega_BN_B, aux[A_OMEGA:A_OMEGA + 3])
    return y
