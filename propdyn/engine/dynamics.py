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

from numba import njit

from propdyn.engine.effectors import flow_lines, gravity, hub, pendulums, tanks, thrusters
from propdyn.engine.effectors.contract import (
    M, Q, Body, new_mass_props, new_momenta, new_system, rigid_terms,
)
from propdyn.engine.effectors.hub import X
from propdyn.engine.gnc.mrp import mrp_to_dcm
from propdyn.engine.model import MASS_MODEL_FULL
from propdyn.engine.vec import solve_dense


@njit(cache=True)
def dynamics(t, x, m, seg, xdot, out, want_out):
    """xdot = f(t, x); when `want_out`, also fill the diagnostics row `out` (layout.py)."""
    at, hb, tk, thr, pend = m.at, m.hub, m.tanks, m.thrusters, m.pendulums
    A, P_B = seg.A, seg.pend_P_B
    body = Body(x[X.omega_BN_B:X.omega_BN_B + 3], mrp_to_dcm(x[X.sigma_BN:X.sigma_BN + 3]),
                m.mass_model == MASS_MODEL_FULL)
    # (a kind with no instance is skipped: each array a call passes costs a reference count)
    fl = thrusters.state(t, thr, seg)  # nozzle outflows
    td = tanks.state(x, tk, at, A, fl)  # fuel bodies
    pd = pendulums.state(x, pend, at, P_B, td)  # slosh masses
    flows = thr.n > 0 and tk.n > 0

    # mass properties: the rigid effectors' terms follow from their sums (contract.py)
    mp = new_mass_props()
    hub.mass_properties(hb, mp)
    if tk.n:
        tanks.mass_properties(tk, td, body, mp)
    system = new_system()
    rigid_terms(mp, body, system)
    # the other effectors' own terms of the coupled system
    if pend.n:
        pendulums.coupled_terms(x, pend, at, P_B, pd, body, system)
        pendulums.mass_properties(x, pend, at, P_B, pd, mp)
    if flows:
        flow_lines.coupled_terms(tk, pend, thr, A, fl, td, pd, body, system)
    if thr.n:
        thrusters.coupled_terms(thr, fl, body, system)
    hub.held_commands(seg, system)

    # solve for the non-gravitational acceleration of B and omegadot; gravity at C
    sol = solve_dense(system.M, system.f)
    m_sc = mp.s[M]
    g_N, r_CN_N = gravity.at_centre_of_mass(m.gravity, x[X.r_BN_N:X.r_BN_N + 3], body.BN,
                                            mp.v[Q], m_sc)

    hub.derivatives(x, body, sol, g_N, xdot)
    if tk.n:
        tanks.derivatives(tk, at, td, xdot)
    if pend.n:
        pendulums.derivatives(x, pend, at, pd, td, sol, xdot)
    thrusters.derivatives(x, thr, at, fl, body, m_sc, xdot)  # zeroes the exhaust block

    if want_out:
        mom = new_momenta()
        hub.momentum(hb, body, mom)
        tanks.momentum(tk, td, body, mom)
        pendulums.momentum(x, pend, at, P_B, pd, body, mom)
        if flows:
            flow_lines.momentum(tk, pend, thr, A, fl, td, pd, mom)
        X_B = thrusters.outflow_moment(thr, fl, mp.v[Q] / m_sc)
        P_exh, H_exh = thrusters.exhaust_momenta(x, at)
        hub.outputs(x, body, mp, mom, X_B, r_CN_N, gravity.potential_per_mass(m.gravity, r_CN_N),
                    P_exh, H_exh, out)
        tanks.outputs(x, tk, at, td, out)
        thrusters.outputs(x, thr, at, fl, out)
        pendulums.outputs(x, pend, at, pd, out)
