"""The closed loop in compiled code (engine/compiled_closed_loop.py, issue 11), through
simulate: Python entered per output block, not per tick; the step size carried across the
tick and ramp corners; pausing changes nothing; a burn's thruster re-planned out of the
mapping; the saturation option. The physics of the loop (Lyapunov decrease, eq. 63 at the
ticks, propellant and closed-system momentum, saturation events) is proven in
test_control.py and test_events.py; the tick against the Python reference in
gnc/test_gnc_compiled.py."""

from __future__ import annotations

import numpy as np
import pytest

from propdyn.engine import simulate as sim
from propdyn.engine.compiled_closed_loop import ClosedLoop
from propdyn.engine.stepping.dop853 import N_STAGES
from propdyn.engine.simulate import compile_model, simulate
from propdyn.scenarios.load import load_scenario
from propdyn.scenarios.schema import Scenario


def detumble(*overrides, **changes):
    doc = load_scenario("detumble", list(overrides)).scenario.model_dump()
    doc.update(changes)
    return compile_model(Scenario.model_validate(doc))


def test_python_is_entered_per_block_and_the_step_size_is_carried(monkeypatch):
    """300 s, 1200 ticks, 2400 segments (tick and ramp corners): a handful of calls into the
    compiled loop (the work budget and the output buffer), one DOP853 step per segment (the
    estimate survives each corner: no initial-step probe, no small first steps), so the RHS
    is evaluated N_STAGES + 1 times per segment (the stages restart at each corner)."""
    calls = []
    advance = ClosedLoop.advance

    def counted(self, *args, **kw):
        calls.append(1)
        return advance(self, *args, **kw)
    monkeypatch.setattr(ClosedLoop, "advance", counted)
    r = simulate(detumble())
    assert r.status == "complete"
    s = r.stats
    assert s.segments == 2400 and r.summary["control_ticks"] == 1200
    assert len(calls) <= s.rhs_evaluations // sim.WORK_PER_CALL + 2
    assert s.steps <= s.segments + 5
    assert s.rhs_evaluations <= (N_STAGES + 1) * s.segments + 20


@pytest.mark.parametrize("integrator", ["dop853", "rk4"])
def test_pausing_the_closed_loop_changes_nothing(integrator, monkeypatch):
    """Interrupted every few steps (and the buffer flushed every 7 samples), the run takes
    exactly the steps of an uninterrupted one."""
    extra = ("simulation.integrator=rk4", "simulation.step=0.01") if integrator == "rk4" else ()
    model = detumble("simulation.duration=6.0", "simulation.output_interval=0.1", *extra)
    whole = simulate(model)
    monkeypatch.setattr(sim, "WORK_PER_CALL", 29)
    monkeypatch.setattr(sim, "CHUNK", 7)
    paused = simulate(model)
    assert whole.status == paused.status == "complete"
    assert paused.stats.steps == whole.stats.steps
    assert paused.stats.rhs_evaluations == whole.stats.rhs_evaluations
    np.testing.assert_array_equal(paused.time, whole.time)
    for name in ("hub/omega_BN_B", "hub/sigma_BN", "tank/acs_a/mass", "control/torque_B",
                 "control/torque_mapped_B", "exhaust/angular_momentum_N"):
        np.testing.assert_array_equal(paused[name], whole[name], err_msg=name)
    assert paused.summary == whole.summary


def test_a_burn_taking_a_controlled_thruster_is_replanned():
    """acs1 fired by a burn: while it is on, the other seven give the commanded torque
    (mapped == commanded on every unsaturated tick), acs1 follows the burn, and the thrusts
    sampled give that torque about C(0) (independent of the mapping: [D] F)."""
    burn = [{"thruster": "acs1", "start": 40.0, "duration": 20.0, "throttle": 0.3}]
    model = detumble("simulation.duration=70.0", burn=burn)
    r = simulate(model)
    assert r.status == "complete"
    on = (r.time > 40.0) & (r.time < 60.0)
    np.testing.assert_allclose(r["thruster/acs1/thrust"][on], 3.0, rtol=1e-12)
    u, mapped = r["control/torque_B"][on], r["control/torque_mapped_B"][on]
    F = np.array([r[f"thruster/acs{j}/thrust"][on] for j in range(2, 9)]).T
    unsaturated = np.max(F, axis=1) < 10.0 * (1 - 1e-9)
    assert unsaturated.sum() > 40
    np.testing.assert_allclose(mapped[unsaturated], u[unsaturated], atol=1e-9)
    # the samples are on the ticks: the level sampled at tick k+1 is the one commanded at
    # tick k (reached after the 0.02 s ramp, then held), so [D] F(k+1) = mapped(k)
    D = model.flight_software.law.mapping.D[:, 1:]  # torque per newton of acs2..8 about C(0)
    F_all = np.array([r[f"thruster/acs{j}/thrust"] for j in range(2, 9)]).T
    k = np.flatnonzero(on[:-1] & on[1:])
    k = k[np.max(F_all[k + 1], axis=1) < 10.0 * (1 - 1e-9)]
    assert len(k) > 40
    np.testing.assert_allclose(F_all[k + 1] @ D.T, r["control/torque_mapped_B"][k], atol=1e-9)


def test_torque_priority_option_gives_the_torque_closest_to_the_command():
    """control.saturation: at the first tick (same state in both runs, saturated) the
    torque-priority thrusts give a torque at least as close to u as the scaled vector, both
    within the thrust limits; unsaturated ticks are mapped alike; the default is "scale"."""
    scale = simulate(detumble("simulation.duration=2.0"))
    prio = simulate(detumble("simulation.duration=2.0", "control.saturation=torque_priority"))
    assert detumble().flight_software.law.saturation == "scale"
    u0 = scale["control/torque_B"][0]
    np.testing.assert_array_equal(prio["control/torque_B"][0], u0)
    miss_scale = np.linalg.norm(scale["control/torque_mapped_B"][0] - u0)
    miss_prio = np.linalg.norm(prio["control/torque_mapped_B"][0] - u0)
    assert miss_scale > 1e-3 and miss_prio < miss_scale
    for r in (scale, prio):
        F = np.array([r[f"thruster/acs{j}/thrust"] for j in range(1, 9)])
        assert F.max() <= 10.0 * (1 + 1e-12) and F.min() >= 0.0


def test_an_open_loop_run_leaves_the_closed_loop_kernels_unloaded():
    """Importing the engine and running an open-loop scenario (no [control]) imports neither
    the compiled closed loop nor the compiled tick (issue 12: start-up of a plain run)."""
    import subprocess
    import sys

    code = ("import sys; from propdyn.engine.simulate import compile_model, simulate; "
            "from propdyn.scenarios.load import load_scenario; "
            "simulate(compile_model(load_scenario('gps-slosh', "
            "overrides=['simulation.duration=2.0']).scenario)); "
            "print(sorted(m for m in ('propdyn.engine.compiled_closed_loop', "
            "'propdyn.engine.gnc.compiled_tick') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
