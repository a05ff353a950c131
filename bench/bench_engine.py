"""Engine benchmark: a depletion case (four tanks of different models, two ramping nozzles,
spinning) for each integrator. Prints RHS evaluations per second and wall seconds per
simulated hour, plus the closed-system momentum error reached; then the cost of one RHS
evaluation inside compiled code (no Python dispatch), min and median of --repeat rounds, for
the depletion case and the GPS slosh built-in. Prints the load average it saw.

    python bench/bench_engine.py [--hours 0.25] [--repeat 15]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "engine"))
from builders import build, multi_tank_spacecraft  # noqa: E402

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from propdyn.engine.dynamics import dynamics  # noqa: E402
from propdyn.engine.stepping.segment import rhs  # noqa: E402
from propdyn.engine.simulate import _Run, compile_model, simulate  # noqa: E402
from propdyn.scenarios.load import load_scenario  # noqa: E402

CASES = [("dop853", {"rtol": 1e-10, "atol": 1e-12}), ("rk45", {"rtol": 1e-8, "atol": 1e-10}),
         ("rk4", {"step": 0.05})]


def depletion_case(hours: float, integrator: str, **sim) -> dict:
    duration = 3600.0 * hours
    doc = multi_tank_spacecraft(duration, integrator=integrator, **sim)
    doc["simulation"]["output_interval"] = 1.0
    # a realistic attitude: main engine nearly through the centre of mass, a small side jet
    doc["initial"]["attitude"]["omega_BN_B"] = [0.01, -0.02, 0.05]
    doc["thruster"][0].update(r_NB_B=[0.09, -0.03, -1.2], exhaust_B=[0.0, 0.0, -1.0])
    doc["thruster"][1].update(thrust=5.0)
    # burns long enough to drain a good part of the tanks, then coast
    doc["burn"] = [{"thruster": "main", "start": 1.0, "duration": min(0.4 * duration, 60.0)},
                   {"thruster": "side", "start": 4.0, "duration": min(0.5 * duration, 200.0),
                    "throttle": 0.8}]
    return doc


def time_single_rhs(model) -> float:
    k = model.kernel
    seg = _Run(model).segment(1.5, 2.0)
    x = model.x0.copy()
    rhs(1.6, x, k, seg)
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        rhs(1.6, x, k, seg)
    return (time.perf_counter() - t0) / n


@njit(cache=True)
def _rhs_loop(n, t, x, m, seg):
    xdot = np.empty_like(x)
    acc = 0.0
    for _ in range(n):
        x[9] += 1e-15  # a changing input: nothing is hoisted out of the loop
        dynamics(t, x, m, seg, xdot, np.empty(0), np.bool_(False))  # as the steppers call it
        acc += xdot[9]
    return acc


def time_rhs_compiled(model, t0: float, t1: float, repeat: int) -> tuple[float, float]:
    """(min, median) CPU seconds of one RHS evaluation called from compiled code (thread CPU
    time: on a shared, oversubscribed machine wall time mostly measures the waiting)."""
    seg = _Run(model).segment(t0, t1)
    x = model.x0.copy()
    _rhs_loop(10, 0.5 * (t0 + t1), x, model.kernel, seg)
    n, runs = 20000, []
    for _ in range(repeat):
        start = time.thread_time()
        _rhs_loop(n, 0.5 * (t0 + t1), x, model.kernel, seg)
        runs.append((time.thread_time() - start) / n)
    return float(np.min(runs)), float(np.median(runs))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=0.25, help="simulated hours per case")
    parser.add_argument("--repeat", type=int, default=15, help="rounds of the RHS timing")
    args = parser.parse_args()
    print(f"load average at start: {open('/proc/loadavg').read().split()[:3]}")
    print(f"depletion case, {args.hours} simulated hours, output every 1 s")
    print(f"{'integrator':<10} {'settings':<28} {'RHS evals':>10} {'evals/s':>10} "
          f"{'wall s/sim h':>13} {'closed dH':>10}")
    for integrator, sim in CASES:
        model = compile_model(build(depletion_case(args.hours, integrator, **sim)))
        simulate(compile_model(build(depletion_case(0.005, integrator, **sim))))  # warm JIT
        t0 = time.perf_counter()
        r = simulate(model)
        wall = time.perf_counter() - t0
        evals = r.stats.rhs_evaluations
        settings = ", ".join(f"{k}={v:g}" for k, v in sim.items())
        print(f"{integrator:<10} {settings:<28} {evals:>10d} {evals / wall:>10.0f} "
              f"{wall / args.hours:>13.3f} {r.summary['rel_error_closed_angular_momentum']:>10.1e}")
    model = compile_model(build(depletion_case(0.01, "dop853")))
    print(f"one RHS evaluation (called from Python, dispatch included): "
          f"{time_single_rhs(model) * 1e6:.2f} us")
    gps = compile_model(load_scenario("gps-slosh").scenario)
    for label, m, (t0, t1) in (("depletion", model, (1.5, 2.0)), ("gps-slosh", gps, (0.0, 10.0))):
        lo, med = time_rhs_compiled(m, t0, t1, args.repeat)
        print(f"one RHS evaluation in compiled code (CPU time), {label}: min {lo * 1e6:.2f} us, "
              f"median {med * 1e6:.2f} us ({args.repeat} rounds of 20000)")
    print(f"load average at end: {open('/proc/loadavg').read().split()[:3]}")


if __name__ == "__main__":
    main()
