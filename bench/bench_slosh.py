"""Slosh benchmark: the GPS scenario of seed 002 (built-in `gps-slosh`: hub + one undamped
spherical pendulum) for exactly one orbit (2 pi sqrt(a^3/mu) = 43079.217 s), with each
integrator at a few settings. Prints wall time, right-hand-side evaluations, steps and the
conservation errors reached: the worst relative change over the orbit of the orbital energy,
the rotational energy (about C), the orbital angular momentum and the rotational angular
momentum about C, from the engine's series (the same momentum rebuilt from the states, which
avoids the series' round-off floor of ~1e-9 in orbit, is checked by
tests/engine/test_slosh_engine.py; the bench imports no test module, so it runs without
pytest).

    python bench/bench_slosh.py [--span SECONDS]

Each integrator first runs a short warm-up, so the times exclude numba compilation.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from propdyn.engine.simulate import compile_model, simulate
from propdyn.scenarios.load import load_scenario, scenario_from_data

GPS = load_scenario("gps-slosh")
ORBIT = 2.0 * math.pi * math.sqrt(GPS.scenario.initial.orbit.a ** 3 / GPS.scenario.environment.mu)

CASES = [
    ("dop853", {"rtol": 1e-10, "atol": 1e-12}),  # the built-in's setting
    ("dop853", {"rtol": 1e-12, "atol": 1e-14}),
    ("dop853", {"rtol": 1e-13, "atol": 1e-15}),
    ("rk45", {"rtol": 1e-8, "atol": 1e-10}),
    ("rk45", {"rtol": 1e-10, "atol": 1e-12}),
    ("rk45", {"rtol": 1e-12, "atol": 1e-14}),
    ("rk4", {"step": 0.1}),
    ("rk4", {"step": 1.0}),
    ("rk4", {"step": 5.0}),
]


def gps(**simulation) -> dict:
    """The built-in gps-slosh scenario as TOML data, with [simulation] entries replaced."""
    doc = GPS.data
    doc["simulation"].update(simulation)
    if doc["simulation"].get("integrator") == "rk4":
        doc["simulation"].pop("rtol", None)
        doc["simulation"].pop("atol", None)
    return doc


def rel_drift(series) -> float:
    """Largest |x(t) - x(0)| / |x(0)| over the run (norms for vectors)."""
    x = np.asarray(series, float)
    dev = np.abs(x - x[0]) if x.ndim == 1 else np.linalg.norm(x - x[0], axis=1)
    return float(dev.max() / np.linalg.norm(x[0]))


def one_run(integrator: str, settings: dict, span: float):
    doc = gps(duration=span, integrator=integrator, **settings)
    model = compile_model(scenario_from_data(doc, "gps-slosh"))
    t0 = time.perf_counter()
    result = simulate(model)
    wall = time.perf_counter() - t0
    assert result.status == "complete", result.message
    return result, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--span", type=float, default=ORBIT,
                        help="simulated seconds (default: one orbit)")
    args = parser.parse_args()
    for integrator in ("dop853", "rk45", "rk4"):  # warm-up: compile outside the timings
        one_run(integrator, {"step": 1.0} if integrator == "rk4" else {}, 50.0)
    print(f"gps-slosh, {args.span:.3f} s simulated (one orbit = {ORBIT:.3f} s), "
          f"samples every 10 s; relative conservation errors (worst over the run)")
    head = (f"{'integrator':<8} {'setting':<22} {'wall s':>7} {'RHS evals':>10} {'steps':>8} "
            f"{'rejected':>8} {'switches':>8} {'E_orb':>8} {'E_rot':>8} {'H_orb':>8} "
            f"{'H_rot':>8}")
    print(head)
    print("-" * len(head))
    for integrator, settings in CASES:
        r, wall = one_run(integrator, settings, args.span)
        setting = ", ".join(f"{k} {v:g}" for k, v in settings.items())
        errors = [rel_drift(r["conserved/orbital_energy"]),
                  rel_drift(r["conserved/rotational_energy"]),
                  rel_drift(r["conserved/orbital_angular_momentum_N"]),
                  rel_drift(r["conserved/rotational_angular_momentum_C_N"])]
        print(f"{integrator:<8} {setting:<22} {wall:>7.2f} {r.stats.rhs_evaluations:>10d} "
              f"{r.stats.steps:>8d} {r.stats.rejected_steps:>8d} "
              f"{r.summary['pendulum_frame_switches']:>8.0f} "
              + " ".join(f"{e:>8.1e}" for e in errors),
              flush=True)


if __name__ == "__main__":
    main()
