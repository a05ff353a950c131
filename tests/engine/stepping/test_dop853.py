"""The compiled DOP853 is scipy's DOP853 algorithm: same step sizes and states, up to the
round-off of a different summation order (the error estimate is a difference of nearly equal
sums, so the step sequences may part after a few steps)."""

from __future__ import annotations

import numpy as np
import pytest

from builders import build, multi_tank_spacecraft
from propdyn.engine.simulate import _Run, compile_model
from propdyn.engine.stepping.dop853 import dop853_segment
from propdyn.engine.stepping.scipy_rk45 import advance_adaptive
from propdyn.engine.stepping.segment import N_COUNTERS, REACHED_END, Counters, IntegratorSettings
from propdyn.engine.stepping.switches import PENDULUM_SWITCH_LIMIT


def test_compiled_dop853_takes_scipys_steps_and_samples():
    doc = multi_tank_spacecraft(30.0)
    doc["initial"]["attitude"]["sigma_BN"] = [0.0, 0.0, 0.0]
    doc["initial"]["attitude"]["omega_BN_B"] = [0.01, -0.02, 0.03]  # no shadow switch
    model = compile_model(build(doc))
    run = _Run(model)
    t0, t1 = 1.4, 4.0  # inside one segment: main ramped up, side not yet firing
    seg = run.segment(t0, t1)
    x0 = model.x0.copy()
    samples = np.linspace(1.5, 4.0, 26)
    rtol, atol = 1e-9, 1e-11

    got_scipy = []
    counters = Counters()
    # propdyn's step control leaves the exhaust quadratures out of the error norm: tell scipy
    # the same by an infinite absolute tolerance on them (the norm's divisor then differs by
    # sqrt(n_total / n_dynamic), a few per cent of the step size)
    atol_vec = np.full(model.layout.n_state, atol)
    atol_vec[model.kernel.i_exh:] = 1e300
    settings = IntegratorSettings("dop853", rtol, atol_vec)
    t_s, x_s = advance_adaptive(model.kernel, seg, t0, x0, t1, samples, settings,
                                lambda t, x: got_scipy.append(x), lambda y: False, counters)

    c = np.zeros(N_COUNTERS, dtype=np.int64)
    buffer = np.empty((100, run.n_out))
    times = np.empty(100)
    status, t_c, x_c, f, h, k, n = dop853_segment(
        t0, x0.copy(), np.empty(0), 0.0, t1, model.kernel, seg, rtol, atol, np.inf, samples, 0,
        buffer, 0, times, PENDULUM_SWITCH_LIMIT, c)

    assert status == REACHED_END and t_c == t_s == t1
    assert c[1] >= 4 and abs(int(c[1]) - counters.steps) <= max(1, 0.15 * counters.steps)
    scale = np.maximum(np.abs(x_s), 1e-3)
    assert np.max(np.abs(x_c - x_s) / scale) < 100 * rtol
    assert n == len(samples)
    np.testing.assert_allclose(times[:n], samples)
    scipy_omega = np.array(got_scipy)[:, 9:12]
    np.testing.assert_allclose(buffer[:n, 9:12], scipy_omega, rtol=100 * rtol)


def test_small_buffer_gives_the_same_run():
    """Chunking only moves where the stream is cut, never what is computed wrongly."""
    doc = multi_tank_spacecraft(25.0)
    model = compile_model(build(doc))
    from propdyn.engine import simulate as sim

    full = sim.simulate(model)
    original = sim.CHUNK
    try:
        sim.CHUNK = 3
        small = sim.simulate(model)
    finally:
        sim.CHUNK = original
    assert len(small.time) == len(full.time)
    np.testing.assert_allclose(small["hub/omega_BN_B"], full["hub/omega_BN_B"], rtol=1e-9)


def test_dop853_tables_are_scipys():
    """The copied coefficient tables (imported without scipy) are scipy's, entry for entry."""
    from scipy.integrate._ivp import dop853_coefficients as scipy_tables

    from propdyn.engine.stepping import dop853_coefficients as tables

    for name in ("A", "B", "C", "D", "E3", "E5"):
        ours, theirs = getattr(tables, name), getattr(scipy_tables, name)
        assert ours.dtype == theirs.dtype and ours.shape == theirs.shape, name
        assert np.array_equal(ours, theirs), name
    for name in ("N_STAGES", "N_STAGES_EXTENDED", "INTERPOLATOR_POWER"):
        assert getattr(tables, name) == getattr(scipy_tables, name), name


def test_engine_import_leaves_scipy_integrate_and_optimize_unloaded():
    """Importing the engine (what every `propdyn run` does) loads neither scipy.integrate nor
    scipy.optimize: they cost 0.1-0.4 s and only the RK45 path, a transfer's summary and the
    force mapping need them (issue 12)."""
    import subprocess
    import sys

    code = ("import sys, propdyn.engine.simulate, propdyn.engine.stepping.dop853; "
            "print(sorted(m for m in ('scipy.integrate', 'scipy.optimize') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_sample_due_at_the_start_is_taken_first_by_both_steppers():
    """The run's first sample comes from the stepper called on the empty stretch [t0, t0]
    (simulate._first_sample: no kernel of its own to compile): the row is the diagnostics row
    of the state as it is, exactly; called on a longer stretch, the stepper takes it first
    and the later samples as before."""
    from propdyn.engine.stepping.rk4 import rk4_segment
    from propdyn.engine.stepping.segment import outputs

    model = compile_model(build(multi_tank_spacecraft(30.0)))
    run = _Run(model)
    t0 = 1.4
    seg = run.segment(t0, 4.0)
    x0 = model.x0.copy()
    expected = outputs(t0, x0, model.kernel, seg, run.n_out)
    samples = np.array([t0, 2.0, 3.0])

    def rows(t_end):
        out = {}
        for method in ("dop853", "rk4"):
            c = np.zeros(N_COUNTERS, dtype=np.int64)
            buffer, times = np.full((10, run.n_out), np.nan), np.full(10, np.nan)
            if method == "dop853":
                status, t, *_, k, n = dop853_segment(
                    t0, x0.copy(), np.empty(0), 0.0, t_end, model.kernel, seg, 1e-10, 1e-12,
                    np.inf, samples, 0, buffer, 0, times, PENDULUM_SWITCH_LIMIT, c)
            else:
                status, t, _, k, n = rk4_segment(
                    t0, x0.copy(), t_end, 0.05, model.kernel, seg, samples, 0, buffer, 0,
                    times, PENDULUM_SWITCH_LIMIT, c, 0, np.zeros(3))
            assert status == REACHED_END and t == t_end
            assert k == n
            out[method] = times[:n], buffer[:n]
        return out

    for method, (times, buffer) in rows(t0).items():  # the empty stretch: that sample only
        np.testing.assert_array_equal(times, [t0], err_msg=method)
        np.testing.assert_array_equal(buffer[0], expected, err_msg=method)
    for method, (times, buffer) in rows(3.5).items():
        np.testing.assert_array_equal(times, samples, err_msg=method)
        np.testing.assert_array_equal(buffer[0], expected, err_msg=method)
        assert not np.array_equal(buffer[1], expected)


@pytest.mark.parametrize("integrator", [{"integrator": "dop853"},
                                        {"integrator": "rk4", "step": 0.05}])
def test_a_sample_at_a_pointed_burns_start_is_the_steppers_row_after_the_jump(integrator):
    """A sample falling on the start of a slaved pointing is held back until that segment is
    known and then taken by the run's stepper on [t, t] (simulate._sample_row; no outputs
    kernel to compile): exactly outputs' row of the segment starting there, whose attitude is
    the burn's frame, not the state's."""
    from propdyn.engine import simulate
    from propdyn.engine.effectors.hub import O, X
    from propdyn.engine.model import POINT_FIXED
    from propdyn.engine.stepping.segment import outputs

    doc = multi_tank_spacecraft(30.0, **integrator)
    doc["burn"] = [{**doc["burn"][0], "direction_N": [0.0, 0.0, 1.0]}]  # starts at 1.0 s
    model = compile_model(build(doc))
    run = _Run(model)
    seg = run.segment(1.0, 2.0)
    assert seg.point_mode == POINT_FIXED
    x = model.x0.copy()
    expected = outputs(1.0, x, model.kernel, seg, run.n_out)
    row = simulate._sample_row(run, seg, 1.0, x)
    np.testing.assert_array_equal(row, expected)
    sigma_BN = row[O.sigma_BN:O.sigma_BN + 3]  # B's third axis along direction_N (0, 0, 1)
    assert not np.allclose(sigma_BN, x[X.sigma_BN:X.sigma_BN + 3])
    with pytest.raises(ValueError, match="no sample is due"):
        simulate._sample_row(run, seg, 1.1, x)  # output_interval 0.5
