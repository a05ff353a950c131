"""The tank-empty instant of a segment (schedule.first_empty_time) against numpy's roots of the
same quadratic, over random and degenerate cases."""

import numpy as np
import pytest

from propdyn.engine.schedule import first_empty_time


def _by_roots(mass, mdot, mddot, horizon):
    """Smallest positive real root of mass + mdot t + mddot t^2 / 2 within the horizon."""
    roots = np.roots([0.5 * mddot, mdot, mass]) if mddot != 0.0 else np.roots([mdot, mass])
    real = [r.real for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 * max(1.0, abs(r)) and r.real > 0]
    tau = min(real) if real else np.inf
    return tau if tau <= horizon else np.inf


def test_first_empty_time_equals_the_smallest_positive_root():
    rng = np.random.default_rng(7)
    for _ in range(2000):
        mass = rng.uniform(0.1, 50.0)
        mdot = rng.uniform(-5.0, 2.0)
        mddot = rng.uniform(-1.0, 1.0) * rng.choice([0.0, 1e-3, 1.0])
        horizon = rng.uniform(1.0, 200.0)
        got, want = first_empty_time(mass, mdot, mddot, horizon), _by_roots(mass, mdot, mddot, horizon)
        if np.isinf(want):
            assert np.isinf(got), (mass, mdot, mddot, horizon, got)
        else:
            assert got == pytest.approx(want, rel=1e-9), (mass, mdot, mddot, horizon)
            assert abs(mass + mdot * got + 0.5 * mddot * got * got) < 1e-9 * mass


def test_first_empty_time_limits():
    assert first_empty_time(0.0, -1.0, 0.0, 10.0) == 0.0  # already empty
    assert np.isinf(first_empty_time(5.0, 0.0, 0.0, 10.0))  # no flow
    assert first_empty_time(5.0, -1.0, 0.0, 10.0) == pytest.approx(5.0)  # constant flow
    assert np.isinf(first_empty_time(5.0, -1.0, 0.0, 4.0))  # beyond the horizon
    assert np.isinf(first_empty_time(5.0, -1.0, 1.0, 100.0))  # flow reverses before empty (disc < 0)
