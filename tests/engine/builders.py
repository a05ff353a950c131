"""Scenario dictionaries in the TOML shape, validated through the real schema."""

from __future__ import annotations

import copy

import numpy as np

from propdyn.scenarios.schema import Scenario


def build(doc: dict) -> Scenario:
    return Scenario.model_validate(copy.deepcopy(doc))


def free_space(duration: float, integrator: str = "dop853", rtol: float = 1e-12,
               atol: float = 1e-12, output_interval: float = 1.0, **sim) -> dict:
    return {
        "format": 1, "name": "test", "description": "engine test",
        "simulation": {"duration": duration, "output_interval": output_interval,
                       "integrator": integrator, "rtol": rtol, "atol": atol, **sim},
        "environment": {"central_body": "none"},
        "initial": {"attitude": {"sigma_BN": [0.0, 0.0, 0.0], "omega_BN_B": [0.0, 0.0, 0.0]}},
        "hub": {"mass": 500.0, "r_BcB_B": [0.0, 0.0, 0.0],
                "inertia_Bc_B": [[300.0, 0.0, 0.0], [0.0, 250.0, 0.0], [0.0, 0.0, 200.0]]},
    }


def unit(v) -> list[float]:
    v = np.asarray(v, float)
    return (v / np.linalg.norm(v)).tolist()


def rotation(axis, angle) -> list[list[float]]:
    """[TB] for a frame T rotated by `angle` about `axis` from B."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K  # T axes in B
    return R.T.tolist()


def multi_tank_spacecraft(duration: float = 30.0, model: str = "ramping", **sim) -> dict:
    """Spinning spacecraft, four offset/rotated tanks of different models, off-axis nozzles."""
    doc = free_space(duration, output_interval=0.5, **sim)
    doc["hub"] = {"mass": 800.0, "r_BcB_B": [0.12, -0.05, 0.03],
                  "inertia_Bc_B": [[420.0, 12.0, -5.0], [12.0, 380.0, 8.0], [-5.0, 8.0, 300.0]]}
    doc["initial"]["attitude"] = {"sigma_BN": [0.1, -0.2, 0.3], "omega_BN_B": [0.05, -0.03, 0.4]}
    doc["tank"] = [
        {"name": "sphere", "model": "emptying", "mass": 60.0, "r_TB_B": [0.4, 0.3, 0.5],
         "dcm_TB": rotation([1, 2, 0.5], 0.7), "radius": 0.3, "density": 1000.0},
        {"name": "grain", "model": "centrifugal_burn", "mass": 50.0, "r_TB_B": [-0.3, 0.2, -0.4],
         "dcm_TB": rotation([0.3, -1, 0.2], 1.1), "radius": 0.25, "half_height": 0.3,
         "density": 1200.0},
        {"name": "bladder", "model": "constant_density", "mass": 40.0,
         "r_TB_B": [0.2, -0.5, 0.1], "density": 900.0},
        {"name": "gas", "model": "uniform_burn", "mass": 30.0, "r_TB_B": [-0.4, -0.3, 0.3],
         "dcm_TB": rotation([1, 0, 1], -0.6), "radius": 0.2, "half_height": 0.35},
    ]
    ramp = {"model": model, "ramp_time": 0.4} if model == "ramping" else {"model": "impulsive"}
    doc["thruster"] = [
        {"name": "main", "r_NB_B": [0.15, -0.1, -1.2], "exhaust_B": unit([0.1, 0.05, -1.0]),
         "thrust": 400.0, "isp": 230.0, "exit_radius": 0.08,
         "feed": {"sphere": 0.5, "grain": 0.3, "gas": 0.2}, **ramp},
        {"name": "side", "r_NB_B": [0.6, 0.5, 0.2], "exhaust_B": [0.0, 1.0, 0.0],
         "thrust": 60.0, "isp": 200.0, "exit_radius": 0.02,
         "feed": {"bladder": 0.7, "sphere": 0.3}, **ramp},
    ]
    doc["burn"] = [{"thruster": "main", "start": 1.0, "duration": 20.0, "throttle": 1.0},
                   {"thruster": "side", "start": 4.0, "duration": 15.0, "throttle": 0.8}]
    return doc


# ------------------------------------------------------------------ running and checking


def run(doc: dict):
    """Validate and simulate a scenario document; the run must complete."""
    from propdyn.engine.simulate import compile_model, simulate

    result = simulate(compile_model(build(doc)))
    assert result.status == "complete", result.message
    return result


def rel_drift(series) -> float:
    """Largest |x(t) - x(0)| / |x(0)| over the run (norms of each sample for vectors and
    matrices)."""
    x = np.asarray(series, float)
    dev = np.linalg.norm((x - x[0]).reshape(len(x), -1), axis=1)
    return float(dev.max() / np.linalg.norm(x[0]))


def closed_system_drift(r, inside: str, exhaust: str) -> tuple[float, float]:
    """Spacecraft + exhaust: (largest change of inside + exhaust relative to the largest
    inside value, that scale). `inside` e.g. "conserved/angular_momentum_N", `exhaust`
    "exhaust/angular_momentum_N"."""
    total = r[inside] + r[exhaust]
    scale = np.max(np.linalg.norm(r[inside], axis=1))
    return float(np.max(np.linalg.norm(total - total[0], axis=1)) / scale), float(scale)


CLOSED_PAIRS = (("conserved/linear_momentum_N", "exhaust/linear_momentum_N"),
                ("conserved/angular_momentum_N", "exhaust/angular_momentum_N"))
