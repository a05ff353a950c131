"""propdyn against Basilisk: work-precision tables for the same cases, on the same machine.

    python bench/bench_vs_basilisk.py [--cases gps depletion] [--bsk-python PATH]
                                      [--rounds N] [--cold-jit] [--quick] [--no-memory]

Run with propdyn's Python. Basilisk lives in its own environment (never a propdyn
dependency): its side, bench/basilisk_cases.py, is launched with `--bsk-python` (default
$BSK_PYTHON, else /work/bskvenv/bin/python) -- unless this Python can import Basilisk
itself, in which case it is imported directly. Per case there is one process launch per
tool, one after the other (never both at once): the propdyn worker (this file with
`--worker`) runs every propdyn setting and writes the Basilisk spec (same spacecraft, and
the initial state of the centre of mass C from propdyn's t = 0 sample), then the Basilisk
worker runs every RK4 step. Wall times are measured inside each process around the
integration only (propdyn: `simulate(model)` after a short warm-up run of each integrator,
so numba compilation is excluded and reported separately; Basilisk: `ExecuteSimulation()`).
A run shorter than 2 s is repeated five times and the best kept, on both sides.

Cases
- gps: the built-in gps-slosh scenario (seed 002: hub + one undamped spherical pendulum,
  GPS orbit) for one orbit, samples every 10 s on both sides. Errors: the drift of the four
  seed-002 quantities (Basilisk totOrbEnergy, totRotEnergy, totOrbAngMomPntN_N,
  totRotAngMomPntC_N; relative to their t = 0 value, worst over the run) and the state
  difference from one reference for both tools, propdyn dop853 at rtol 1e-14 (tighter than
  every setting in the table; Basilisk's own convergence, h = 0.1 and 0.05 s and their
  Richardson extrapolation, is the cross-check that both tools agree on the physics).
- depletion: one constant-volume tank and one thruster firing through the centre of mass
  (on the body z axis) for the whole 300 s run, free space, spinning, samples every 1 s.
  Energy and momentum are not conserved (thrust), so the errors are the state differences,
  each tool against ITS OWN tight reference (RK4 at 2 ms on both sides; propdyn's dop853 at
  rtol 1e-13 is a row of the table): with its mass-rate terms on, Basilisk 2.12.1 is not a
  reference for depletion. The difference between the two references is printed as
  information, with and without the mass-rate terms (Basilisk `updateOnly`, propdyn
  `quasi-static`).

Then, per case, the headline: Basilisk's error at its usual 0.1 s RK4 step, the fastest
propdyn setting reaching at least that accuracy (per measure, and on all of them at once),
and the speed ratio. Last, the RHS cost of the GPS case (inside numba, and from Python) and
the peak memory of `propdyn run gps-slosh` stored at 1 s through the real CLI.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_BSK_PYTHON = "/work/bskvenv/bin/python"
REPEAT_BELOW, REPEATS = 2.0, 5  # [s], runs: best of five for short runs, on both sides
ROUNDOFF = 1e-13  # relative: below this, state differences after a run are double round-off

# ------------------------------------------------------------------------------ the cases


def depletion_doc(duration: float = 300.0) -> dict:
    """One constant-volume tank on the body z axis, one nozzle on the same axis firing along
    +z through the centre of mass for the whole run; free space, spinning, tumbling slowly."""
    return {
        "format": 1, "name": "bench-depletion",
        "description": "one tank, one thruster through the centre of mass, free space",
        "simulation": {"duration": duration, "output_interval": 1.0, "integrator": "dop853",
                       "rtol": 1e-10, "atol": 1e-12, "mass_model": "full"},
        "environment": {"central_body": "none"},
        "initial": {"attitude": {"sigma_BN": [0.1, -0.2, 0.3],
                                 "omega_BN_B": [0.02, -0.01, 0.05]}},
        "hub": {"mass": 800.0, "r_BcB_B": [0.0, 0.0, 0.0],
                "inertia_Bc_B": [[600.0, 0.0, 0.0], [0.0, 550.0, 0.0], [0.0, 0.0, 400.0]]},
        "tank": [{"name": "main", "model": "constant_volume", "mass": 200.0,
                  "r_TB_B": [0.0, 0.0, 0.5], "radius": 0.4}],
        "thruster": [{"name": "engine", "r_NB_B": [0.0, 0.0, -1.0], "exhaust_B": [0.0, 0.0, -1.0],
                      "thrust": 1000.0, "isp": 250.0, "exit_radius": 0.1, "model": "impulsive",
                      "feed": {"main": 1.0}}],
        "burn": [{"thruster": "engine", "start": 0.0, "duration": duration}],
    }


# propdyn's adaptive settings, the same in both cases: atol two decades under rtol
DOP853_SWEEP = [("dop853", f"rtol=1e-{k}", {"integrator": "dop853", "rtol": 10.0**-k,
                                            "atol": 10.0**-(k + 2)}) for k in range(8, 14)]

CASES = {
    "gps": {
        "title": "GPS slosh (built-in gps-slosh), one orbit, samples every 10 s",
        "conserved": True,
        "propdyn": [  # label, simulation overrides
            *DOP853_SWEEP,
            ("rk4", "h=1 s", {"integrator": "rk4", "step": 1.0}),
            ("rk4", "h=0.5 s", {"integrator": "rk4", "step": 0.5}),
            ("rk45", "rtol=1e-8", {"integrator": "rk45", "rtol": 1e-8, "atol": 1e-10}),
        ],
        # tighter than every setting of the table (1e-13 is one of them, 2.7e-12 rad from it)
        "propdyn_ref": ("dop853", "rtol=1e-14", {"integrator": "dop853", "rtol": 1e-14,
                                                  "atol": 1e-16}),
        "basilisk_steps": [0.5, 0.2, 0.1, 0.05],
        "basilisk_ref_step": None,  # trusted here: both measured against propdyn's reference
    },
    "depletion": {
        "title": ("depletion: 1000 kg, constant-volume tank 200 kg, 1 kN Isp 250 s through "
                  "C for the whole run (122 kg), free space, samples every 1 s"),
        "conserved": False,
        "propdyn": [
            *DOP853_SWEEP,
            ("rk4", "h=0.5 s", {"integrator": "rk4", "step": 0.5}),
            ("rk4", "h=0.2 s", {"integrator": "rk4", "step": 0.2}),
            ("rk45", "rtol=1e-8", {"integrator": "rk45", "rtol": 1e-8, "atol": 1e-10}),
            # resolution of the reference (round-off of the mass and rates over many steps):
            # the same integrator at 10 and 2 times its step
            ("rk4", "h=20 ms", {"integrator": "rk4", "step": 0.02}),
            ("rk4", "h=4 ms", {"integrator": "rk4", "step": 0.004}),
        ],
        # each tool's own reference: RK4 at 2 ms on both sides (propdyn's dop853 at rtol 1e-13
        # is only good to ~1e-12 rad here, so it is a row of the table, not the reference)
        "propdyn_ref": ("rk4", "h=2 ms", {"integrator": "rk4", "step": 0.002}),
        "propdyn_info": ("rk4 quasi-static", "h=2 ms",
                         {"integrator": "rk4", "step": 0.002, "mass_model": "quasi-static"}),
        "basilisk_steps": [0.5, 0.2, 0.1, 0.05, 0.02, 0.004],
        "basilisk_ref_step": 0.002,
    },
}
QUICK_DURATION = {"gps": 4000.0, "depletion": 60.0}

STATE_MEASURES = [("att", "attitude [rad]"), ("omega", "omega [rad/s]"), ("pos", "position [m]")]
CONSERVED = [("dE_orb", "orbital_energy"), ("dE_rot", "rotational_energy"),
             ("dH_orb", "orbital_angular_momentum_N"),
             ("dH_rot", "rotational_angular_momentum_C_N")]

# ------------------------------------------------------------------------ propdyn worker


def _scenario(case: str, sim: dict, duration: float | None):
    from propdyn.scenarios.load import load_scenario, scenario_from_data

    if case == "gps":
        overrides = [f"simulation.{k}={json.dumps(v)}" for k, v in sim.items()]
        if duration is not None:
            overrides.append(f"simulation.duration={duration}")
        return load_scenario("gps-slosh", overrides).scenario
    doc = depletion_doc(duration if duration is not None else 300.0)
    doc["simulation"].update(sim)
    if "step" in sim:
        doc["simulation"].pop("rtol"), doc["simulation"].pop("atol")
    return scenario_from_data(doc, "bench-depletion")


def _series(r) -> dict[str, np.ndarray]:
    data = {"time": np.round(np.asarray(r.time), 6),
            "sigma_BN": r["hub/sigma_BN"], "omega_BN_B": r["hub/omega_BN_B"],
            "r_BN_N": r["hub/r_BN_N"], "v_BN_N": r["hub/v_BN_N"], "r_CN_N": r["hub/r_CN_N"]}
    for _, name in CONSERVED:
        data[name] = r[f"conserved/{name}"]
    tanks = [k for k in r.series if k.startswith("tank/") and k.endswith("/mass")]
    if tanks:
        data["propellant"] = np.sum([r[k] for k in tanks], axis=0)
    return {k: np.asarray(v, dtype=float) for k, v in data.items()}


def _timed_simulate(model, simulate):
    """Best wall time of simulate(model) (repeated when short), and the last result."""
    best, n = np.inf, 0
    while n == 0 or (n < REPEATS and best < REPEAT_BELOW):
        n += 1
        t0 = time.perf_counter()
        r = simulate(model)
        best = min(best, time.perf_counter() - t0)
    return best, n, r


def rhs_costs(model) -> dict[str, float]:
    """One RHS evaluation: a jitted loop calling `dynamics` N times (no Python between
    calls), and calls from Python (the jitted `rhs` wrapper, and `dynamics` itself)."""
    from numba import njit

    from propdyn.engine.stepping.segment import rhs
    from propdyn.engine.dynamics import dynamics
    from propdyn.engine.simulate import _Run

    k = model.kernel
    seg = _Run(model).segment(0.0, model.duration)
    x = model.x0.copy()
    x[model.layout.pendulum(0)] = [0.01, -0.02, 1e-3, 2e-3]  # generic, not all zeros
    xdot, out = np.empty_like(x), np.empty(0)

    @njit
    def loop(t0, x, k, seg, xdot, out, n):
        acc = 0.0
        for i in range(n):
            dynamics(t0 + 1e-6 * i, x, k, seg, xdot, out, np.bool_(False))
            acc += xdot[9]
        return acc

    loop(0.0, x, k, seg, xdot, out, 10)
    n = 50_000
    best = np.inf
    for _ in range(20):  # best of 20 batches: the quietest moment of a shared machine
        t0 = time.perf_counter()
        loop(0.0, x, k, seg, xdot, out, n)
        best = min(best, (time.perf_counter() - t0) / n)
    m = 50_000
    t0 = time.perf_counter()
    for i in range(m):
        rhs(1e-3 * i, x, k, seg)
    py_rhs = (time.perf_counter() - t0) / m
    t0 = time.perf_counter()
    for i in range(m):
        dynamics(1e-3 * i, x, k, seg, xdot, out, np.bool_(False))
    py_dyn = (time.perf_counter() - t0) / m
    return {"numba_loop": best, "python_rhs": py_rhs, "python_dynamics": py_dyn}


def rotational_diagnostic_floor(model, r) -> dict:
    """How much of propdyn's rotational energy / angular momentum about C (seed 002 eqs. 69-72)
    comes from B's translation: each sample re-evaluated with r_BN_N = v_BN_N = 0, which
    leaves every quantity about C unchanged in exact arithmetic (no internal flow here).
    Samples before the first pendulum-frame switch only (the re-evaluation needs the frame)."""
    from propdyn.engine.stepping.segment import outputs
    from propdyn.engine.simulate import _Run

    k, lay = model.kernel, model.layout
    seg = _Run(model).segment(0.0, model.duration)
    names = [n for n in model.pendulum_names]
    theta = np.asarray(r[f"pendulum/{names[0]}/theta"])
    jumps = np.nonzero(np.abs(np.diff(theta)) > 0.3)[0]
    n_ok = int(jumps[0]) + 1 if jumps.size else len(theta)
    n_out = k.at.n_out
    H, H0, T, T0 = [], [], [], []
    for i in range(n_ok):
        x = model.x0.copy()
        x[lay.R], x[lay.V] = 0.0, 0.0
        x[lay.SIGMA], x[lay.OMEGA] = r["hub/sigma_BN"][i], r["hub/omega_BN_B"][i]
        for p, name in enumerate(names):
            x[lay.pendulum(p)] = [r[f"pendulum/{name}/{q}"][i]
                                  for q in ("phi", "theta", "phi_dot", "theta_dot")]
        still = outputs(float(r.time[i]), x, k, seg, n_out)
        x[lay.R], x[lay.V] = r["hub/r_BN_N"][i], r["hub/v_BN_N"][i]
        moving = outputs(float(r.time[i]), x, k, seg, n_out)
        H.append(moving[36:39]), H0.append(still[36:39]), T.append(moving[32]), T0.append(still[32])
    H, H0, T, T0 = map(np.asarray, (H, H0, T, T0))
    h, e = np.linalg.norm(H0[0]), abs(T0[0])
    return {"n": n_ok, "t_end": float(r.time[n_ok - 1]),
            "dH_translation": float(np.max(np.linalg.norm(H - H0, axis=1)) / h),
            "dT_translation": float(np.max(np.abs(T - T0)) / e),
            "dH_rot_output": drift(H), "dT_rot_output": drift(T),
            "dH_rot_still": drift(H0), "dT_rot_still": drift(T0)}


def propdyn_worker(case: str, out: Path, duration: float | None) -> None:
    t0 = time.perf_counter()
    import propdyn  # noqa: F401  (sets NUMBA_CACHE_DIR)
    cache = Path(os.environ["NUMBA_CACHE_DIR"])
    cache_warm = cache.is_dir() and any(cache.rglob("*.nbi"))
    from propdyn.engine.simulate import compile_model, simulate
    import_s = time.perf_counter() - t0

    spec = CASES[case]
    runs = list(spec["propdyn"]) + [spec["propdyn_ref"]]
    if "propdyn_info" in spec:
        runs.append(spec["propdyn_info"])
    # warm-up: a short run of every integrator and mass model used (numba compile or load)
    warm = {}
    for integ, _, sim in runs:
        key = sim["integrator"] + ("" if sim.get("mass_model", "full") == "full"
                                   else " " + sim["mass_model"])
        if key in warm:
            continue
        short = 20.0 if case == "gps" else 2.0
        tw = time.perf_counter()
        simulate(compile_model(_scenario(case, sim, short)))
        warm[key] = time.perf_counter() - tw
    arrays, meta_runs = {}, []
    ref_result = None
    for i, (integ, setting, sim) in enumerate(runs):
        tc = time.perf_counter()
        model = compile_model(_scenario(case, sim, duration))
        compile_s = time.perf_counter() - tc
        wall, n, r = _timed_simulate(model, simulate)
        arrays.update({f"{i}/{k}": v for k, v in _series(r).items()})
        meta_runs.append({"integrator": integ, "setting": setting, "wall": wall, "repeats": n,
                          "compile_model": compile_s, "rhs": r.stats.rhs_evaluations,
                          "steps": r.stats.steps, "rejected": r.stats.rejected_steps})
        if (integ, setting, sim) == spec["propdyn_ref"]:
            ref_result, ref_model = r, model
    meta = {"runs": meta_runs, "import_seconds": import_s, "warmup_seconds": warm,
            "numba_cache_warm": cache_warm, "numba_cache": str(cache),
            "ref_index": len(spec["propdyn"]), "info_index": len(spec["propdyn"]) + 1}
    if case == "gps":
        meta["rhs_cost"] = rhs_costs(ref_model)
        meta["rot_floor"] = rotational_diagnostic_floor(ref_model, ref_result)
    meta["basilisk_spec"] = basilisk_spec(case, ref_model, ref_result)
    np.savez(out, meta=json.dumps(meta), **arrays)


def dcm_BN(sigma) -> np.ndarray:
    """[BN] of an MRP set (Schaub & Junkins eq. 3.147)."""
    s = np.asarray(sigma, dtype=float)
    s2 = s @ s
    S = np.array([[0.0, -s[2], s[1]], [s[2], 0.0, -s[0]], [-s[1], s[0], 0.0]])
    return np.eye(3) + (8.0 * S @ S - 4.0 * (1.0 - s2) * S) / (1.0 + s2) ** 2


def basilisk_spec(case: str, model, r) -> dict:
    """The same spacecraft for Basilisk, from the scenario the reference ran, and the state
    of C at t = 0 from propdyn's first sample (Basilisk initialises C, propdyn B). Basilisk
    forms B's initial velocity as v_C - [NB](omega x c), without c' (its thruster is not yet
    firing when the spacecraft initialises), so C's velocity is passed as B's plus
    [NB](omega x c): both tools then start B with the same velocity."""
    spec = CASES[case]
    sc = _scenario(case, spec["propdyn_ref"][2], model.duration)
    hub = sc.hub
    pends = [{"mass": p.mass, "length": p.length, "d_B": list(p.r_TB_B), "p1_B": list(p.p1_B),
              "p2_B": list(p.p2_B), "p3_B": list(p.p3_B),
              "damping": [list(row) for row in p.damping], "phi": p.phi, "theta": p.theta,
              "phi_dot": p.phi_dot, "theta_dot": p.theta_dot} for p in (sc.pendulum or [])]
    tanks = [{"model": t.model, "mass": t.mass, "radius": t.radius, "r_TB_B": list(t.r_TB_B),
              "dcm_TB": [list(row) for row in (t.dcm_TB or np.eye(3).tolist())]}
             for t in (sc.tank or [])]
    burns = {b.thruster: b for b in (sc.burn or [])}
    thrusters = []
    for th in sc.thruster or []:
        b = burns[th.name]
        if b.start != 0.0 or b.start + b.duration < model.duration or th.model != "impulsive":
            raise ValueError("the bench wires a thruster firing for the whole run only")
        thrusters.append({"r_NB_B": list(th.r_NB_B),
                          "thrust_dir_B": [-c for c in th.exhaust_B], "thrust": th.thrust,
                          "isp": th.isp, "exit_radius": th.exit_radius,
                          "on_time": model.duration + 100.0})
    att = sc.initial.attitude
    mu = None if model.kernel.gravity.model == 0 else model.kernel.gravity.mu
    steps = list(spec["basilisk_steps"])
    runs = [{"step": h, "update_only": False} for h in steps]
    if spec["basilisk_ref_step"] is not None:
        runs.append({"step": spec["basilisk_ref_step"], "update_only": False, "ref": True})
        runs.append({"step": spec["basilisk_ref_step"], "update_only": True, "info": True})
    return {
        "case": case, "duration": model.duration, "output_interval": model.output_interval,
        "hub": {"mass": hub.mass, "r_BcB_B": list(hub.r_BcB_B),
                "inertia_Bc_B": [list(row) for row in hub.inertia_Bc_B]},
        "sigma_BN": list(att.sigma_BN), "omega_BN_B": list(att.omega_BN_B),
        "r_CN_N": r["hub/r_CN_N"][0].tolist(),
        "v_CN_N": (r["hub/v_BN_N"][0] + dcm_BN(r["hub/sigma_BN"][0]).T
                   @ np.cross(r["hub/omega_BN_B"][0], r["hub/r_CB_B"][0])).tolist(),
        "mu": mu, "pendulums": pends, "tanks": tanks, "thrusters": thrusters,
        "runs": runs, "repeats": REPEATS, "repeat_below": REPEAT_BELOW,
    }

# --------------------------------------------------------------------------- launching


def _bsk_importable() -> bool:
    try:
        import Basilisk  # noqa: F401
    except ImportError:
        return False
    return True


def run_basilisk(spec: dict, out: Path, bsk_python: str | None) -> None:
    if bsk_python is None and _bsk_importable():  # both in this Python: import directly
        sys.path.insert(0, str(HERE))
        import basilisk_cases
        arrays, meta = basilisk_cases.run_spec(spec)
        np.savez(out, meta=json.dumps(meta), **arrays)
        return
    exe = bsk_python or os.environ.get("BSK_PYTHON", DEFAULT_BSK_PYTHON)
    spec_path = out.with_suffix(".json")
    spec_path.write_text(json.dumps(spec))
    subprocess.run([exe, str(HERE / "basilisk_cases.py"), str(spec_path), str(out)], check=True)


def load(path: Path) -> tuple[list[dict], dict]:
    z = np.load(path, allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    runs = []
    for i in range(len(meta["runs"])):
        runs.append({k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(f"{i}/")})
    return runs, meta

# ----------------------------------------------------------------------------- errors


def _quat(sigma: np.ndarray) -> np.ndarray:
    s2 = np.sum(sigma * sigma, axis=-1, keepdims=True)
    return np.concatenate([(1.0 - s2), 2.0 * sigma], axis=-1) / (1.0 + s2)


def attitude_angle(sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
    """Principal angle of the rotation between two attitudes given as MRPs (either set)."""
    qa, qb = _quat(sa), _quat(sb)
    w = np.sum(qa * qb, axis=-1)  # scalar part of conj(qb) * qa
    v = (qb[:, :1] * qa[:, 1:] - qa[:, :1] * qb[:, 1:]
         - np.cross(qb[:, 1:], qa[:, 1:]))
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))


def _common(a: dict, b: dict) -> tuple[np.ndarray, np.ndarray]:
    _, ia, ib = np.intersect1d(a["time"], b["time"], return_indices=True)
    return ia, ib


def state_difference(a: dict, b: dict) -> dict[str, float]:
    ia, ib = _common(a, b)
    d = {"att": float(np.max(attitude_angle(a["sigma_BN"][ia], b["sigma_BN"][ib]))),
         "omega": float(np.max(np.linalg.norm(a["omega_BN_B"][ia] - b["omega_BN_B"][ib],
                                              axis=-1))),
         "pos": float(np.max(np.linalg.norm(a["r_BN_N"][ia] - b["r_BN_N"][ib], axis=-1))),
         "n": int(ia.size)}
    if "r_CN_N" in a and "r_CN_N" in b:
        d["pos_C"] = float(np.max(np.linalg.norm(a["r_CN_N"][ia] - b["r_CN_N"][ib], axis=-1)))
    if "propellant" in a and "propellant" in b:
        d["mass"] = float(np.max(np.abs(a["propellant"][ia] - b["propellant"][ib])))
    return d


def drift(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    x = x.reshape(len(x), -1)
    return float(np.max(np.linalg.norm(x - x[0], axis=-1)) / np.linalg.norm(x[0]))


def errors(run: dict, ref: dict, conserved: bool) -> dict[str, float]:
    e = state_difference(run, ref)
    if conserved:
        for key, name in CONSERVED:
            e[key] = drift(run[name])
    return e


def floors(resolution: dict[str, float], ref: dict) -> dict[str, float]:
    """What the comparison resolves, per state measure: the larger of the reference's measured
    resolution and double round-off (ROUNDOFF times the quantity's scale: pi rad, the
    largest |omega|, the largest |r_BN_N| of the reference)."""
    scale = {"att": np.pi, "omega": np.max(np.linalg.norm(ref["omega_BN_B"], axis=-1)),
             "pos": np.max(np.linalg.norm(ref["r_BN_N"], axis=-1))}
    return {m: max(resolution[m], ROUNDOFF * scale[m]) for m in resolution}


def richardson(coarse: dict, fine: dict) -> dict:
    """RK4 (order 4) extrapolation of two runs at h and h/2, on their common samples."""
    ia, ib = _common(coarse, fine)
    out = {"time": fine["time"][ib]}
    for k in ("omega_BN_B", "r_BN_N", "propellant"):
        if k in fine:
            out[k] = fine[k][ib] + (fine[k][ib] - coarse[k][ia]) / 15.0
    # attitude: extrapolate the quaternion (same hemisphere), back to MRPs
    qa, qb = _quat(coarse["sigma_BN"][ia]), _quat(fine["sigma_BN"][ib])
    qa *= np.sign(np.sum(qa * qb, axis=-1))[:, None]
    q = qb + (qb - qa) / 15.0
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    out["sigma_BN"] = q[:, 1:] / (1.0 + q[:, :1])
    return out

# ------------------------------------------------------------------------------ report


def fmt(x, width=9) -> str:
    if x is None:
        return f"{'-':>{width}}"
    return f"{x:>{width}.2e}"


def table(case: str, rows: list[dict]) -> list[str]:
    conserved = CASES[case]["conserved"]
    cols = ([k for k, _ in CONSERVED] if conserved else []) + ["att", "omega", "pos"]
    if not conserved:
        cols.append("mass")
    heads = {"dE_orb": "dE_orb", "dE_rot": "dE_rot", "dH_orb": "dH_orb", "dH_rot": "dH_rot",
             "att": "att[rad]", "omega": "w[rad/s]", "pos": "pos[m]", "mass": "m[kg]"}
    lines = [f"{'tool':<9}{'integrator':<11}{'setting':<12}{'wall[s]':>9}{'RHS evals':>11}"
             f"{'steps':>9} " + " ".join(f"{heads[c]:>9}" for c in cols) + "  reference"]
    for r in rows:
        lines.append(f"{r['tool']:<9}{r['integrator']:<11}{r['setting']:<12}"
                     f"{r['wall']:>9.3f}{r.get('rhs', '-'):>11}{r['steps']:>9} "
                     + " ".join(fmt(r['err'].get(c)) for c in cols) + f"  {r['against']}")
    return lines


def headline(case: str, rows: list[dict], floor: dict[str, float]) -> list[str]:
    """Per measure: Basilisk's error at h = 0.1 s and the fastest propdyn setting reaching at
    least that accuracy. For the state differences an error below `floor` (what the
    reference resolves: below it two errors cannot be told apart) counts as the floor; the
    strict comparison is shown where it differs. Drifts are compared strictly."""
    conserved = CASES[case]["conserved"]
    drifts = [k for k, _ in CONSERVED] if conserved else []
    states = ["att", "omega", "pos"]
    bsk = next(r for r in rows if r["tool"] == "Basilisk" and r["setting"] == "h=0.1 s")
    cands = [r for r in rows if r["tool"] == "propdyn" and not r.get("ref")]

    def fastest(ms, aware):
        def eff(r, m):
            return max(r["err"][m], floor.get(m, 0.0)) if aware else r["err"][m]
        ok = [r for r in cands if all(eff(r, m) <= eff(bsk, m) for m in ms)]
        return min(ok, key=lambda r: r["wall"]) if ok else None

    def show(r):
        return "none of the settings" if r is None else f"{r['integrator']} {r['setting']}"

    groups = [(m, [m]) for m in drifts + states] + [("state: att+w+pos", states)]
    if conserved:
        groups.append(("all seven measures", drifts + states))
    lines = [f"headline ({case}): Basilisk RK4 h=0.1 s takes {bsk['wall']:.3f} s",
             f"  {'measure':<20}{'Basilisk 0.1 s':>15}{'floor':>10}  "
             f"{'fastest propdyn reaching it':<28}{'its error':>10}{'wall[s]':>9}"
             f"{'speed ratio':>13}"]
    for name, ms in groups:
        aware = any(m in floor for m in ms)
        best, strict = fastest(ms, aware), fastest(ms, False)
        one = len(ms) == 1
        berr = bsk["err"][ms[0]] if one else None
        fl = floor.get(ms[0]) if one else None
        line = f"  {name:<20}{fmt(berr, 15)}{fmt(fl, 10)}  {show(best):<28}"
        if best is not None:
            line += (f"{fmt(best['err'][ms[0]] if one else None, 10)}{best['wall']:>9.3f}"
                     f"{bsk['wall'] / best['wall']:>12.1f}x")
        if aware and strict is not best:
            line += f"   (strict, no floor: {show(strict)}" + (
                f", {bsk['wall'] / strict['wall']:.1f}x)" if strict is not None else ")")
        lines.append(line)
    return lines


def run_case(case: str, tmp: Path, bsk_python: str | None, duration: float | None,
             rounds: int = 1, cold_jit: bool = False) -> list[str]:
    spec = CASES[case]
    loads = [os.getloadavg()[0]]
    p_walls, b_walls = [], []
    for k in range(rounds):  # the tools alternate; each setting keeps its best wall time
        p_out, b_out = tmp / f"{case}-propdyn-{k}.npz", tmp / f"{case}-basilisk-{k}.npz"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", case, str(p_out)]
        if duration is not None:
            cmd += ["--duration", str(duration)]
        env = dict(os.environ)
        if cold_jit and k == 0:  # a fresh numba cache: the warm-up measures compilation
            env["NUMBA_CACHE_DIR"] = str(tmp / f"numba-cache-{case}")
        subprocess.run(cmd, check=True, env=env)
        loads.append(os.getloadavg()[0])
        p_runs, p_meta = load(p_out)
        if k == 0:
            first_calls = (p_meta["warmup_seconds"], p_meta["numba_cache_warm"])
        run_basilisk(p_meta["basilisk_spec"], b_out, bsk_python)
        loads.append(os.getloadavg()[0])
        b_runs, b_meta = load(b_out)
        p_walls.append([m["wall"] for m in p_meta["runs"]])
        b_walls.append([m["wall"] for m in b_meta["runs"]])
    for meta, walls in ((p_meta, p_walls), (b_meta, b_walls)):
        for i, m in enumerate(meta["runs"]):
            m["wall"] = min(w[i] for w in walls)

    p_ref = p_runs[p_meta["ref_index"]]
    b_refs = [i for i, r in enumerate(b_meta["runs"]) if r.get("ref")]
    b_ref = b_runs[b_refs[0]] if b_refs else None
    conserved = spec["conserved"]
    rows = []
    for i, m in enumerate(p_meta["runs"]):
        if i == p_meta.get("info_index") and "propdyn_info" in spec:
            continue
        is_ref = i == p_meta["ref_index"]
        rows.append({"tool": "propdyn", "integrator": m["integrator"], "setting": m["setting"],
                     "wall": m["wall"], "rhs": m["rhs"], "steps": m["steps"], "ref": is_ref,
                     "err": errors(p_runs[i], p_ref, conserved),
                     "against": "itself" if is_ref else "propdyn ref"})
    for i, m in enumerate(b_meta["runs"]):
        if m.get("info"):
            continue
        own = b_ref is not None
        rows.append({"tool": "Basilisk", "integrator": "rk4", "setting": f"h={m['step']:g} s",
                     "wall": m["wall"], "rhs": 4 * m["steps"], "steps": m["steps"],
                     "ref": bool(m.get("ref")),
                     "err": errors(b_runs[i], b_ref if own else p_ref, conserved),
                     "against": ("itself" if m.get("ref") else "Basilisk ref") if own
                     else "propdyn ref"})

    t_end = p_ref["time"][-1]
    lines = [f"== {spec['title']}: {t_end:.6g} s" + (" [--quick]" if duration else ""),
             f"({rounds} round(s) of propdyn worker then Basilisk worker, best wall per setting; "
             "1-min load average before and after each worker: "
             + ", ".join(f"{x:.2f}" for x in loads) + ")", ""]
    lines += table(case, rows)
    w, cache_warm = first_calls
    lines += ["", f"propdyn: import {p_meta['import_seconds']:.2f} s; first call (numba JIT "
              "compile, or load from its cache: "
              f"{'warm' if cache_warm else 'cold'} at start) per integrator: "
              + ", ".join(f"{k} {v:.2f} s" for k, v in w.items())
              + f"; compile_model {np.median([r['compile_model'] for r in p_meta['runs']]):.3f} s"
              + f"; Basilisk {b_meta['version']}: import {b_meta['import_seconds']:.2f} s, build+"
              f"InitializeSimulation {np.median([r['build_init'] for r in b_meta['runs']]):.3f} s"]
    if conserved:
        fine = [i for i, m in enumerate(b_meta["runs"]) if m["step"] in (0.1, 0.05)]
        if len(fine) == 2:
            ex = richardson(b_runs[fine[0]], b_runs[fine[1]])
            d = state_difference(ex, p_ref)
            d05 = state_difference(b_runs[fine[1]], p_ref)
            floor = floors({m: min(d[m], d05[m]) for m in ("att", "omega", "pos")}, p_ref)
            lines += [f"cross-check (both tools, same physics): Basilisk h=0.05 s vs propdyn ref: "
                      f"att {d05['att']:.2e} rad, w {d05['omega']:.2e} rad/s, pos "
                      f"{d05['pos']:.2e} m; Basilisk Richardson (0.1, 0.05 s) vs propdyn ref: "
                      f"att {d['att']:.2e} rad, w {d['omega']:.2e} rad/s, pos {d['pos']:.2e} m",
                      "  t = 0 values, propdyn / Basilisk: " + "; ".join(
                          f"{name} {np.linalg.norm(p_ref[name][0]):.12e} / "
                          f"{np.linalg.norm(b_runs[0][name][0]):.12e}" for _, name in CONSERVED)]
        else:
            floor = {}
    else:
        fine_p = [state_difference(p_runs[i], p_ref) for i, m in enumerate(p_meta["runs"])
                  if m["setting"] in ("h=20 ms", "h=4 ms")]
        fine_b = [state_difference(b_runs[i], b_ref) for i, m in enumerate(b_meta["runs"])
                  if m["step"] in (0.02, 0.004) and not m.get("info")]
        fp = {m: max(d[m] for d in fine_p) for m in ("att", "omega", "pos")}
        fb = {m: max(d[m] for d in fine_b) for m in ("att", "omega", "pos")}
        floor = floors({m: max(fp[m], fb[m]) for m in fp}, p_ref)
        lines += ["resolution of each own reference (largest difference of RK4 at 20 and 4 ms "
                  f"from it, round-off): propdyn att {fp['att']:.2e} rad, w {fp['omega']:.2e} "
                  f"rad/s, pos {fp['pos']:.2e} m; Basilisk att {fb['att']:.2e} rad, w "
                  f"{fb['omega']:.2e} rad/s, pos {fb['pos']:.2e} m"]
        info = [i for i, m in enumerate(b_meta["runs"]) if m.get("info")]
        p_info = p_runs[p_meta["info_index"]]
        d_full = state_difference(b_ref, p_ref)
        d_qs = state_difference(b_runs[info[0]], p_info)
        lines += ["cross-difference between the two references (information, not an error):",
                  f"  mass-rate terms on  (propdyn full / Basilisk updateOnly=False): "
                  f"att {d_full['att']:.2e} rad, w {d_full['omega']:.2e} rad/s, pos "
                  f"{d_full['pos']:.2e} m, propellant {d_full['mass']:.2e} kg",
                  f"  mass-rate terms off (propdyn quasi-static / Basilisk updateOnly=True): "
                  f"att {d_qs['att']:.2e} rad, w {d_qs['omega']:.2e} rad/s, pos "
                  f"{d_qs['pos']:.2e} m (of C: {d_qs['pos_C']:.2e} m), propellant "
                  f"{d_qs['mass']:.2e} kg",
                  f"  final propellant: propdyn {p_ref['propellant'][-1]:.9f} kg, Basilisk "
                  f"{b_ref['propellant'][-1]:.9f} kg"]
    if "rot_floor" in p_meta:
        f = p_meta["rot_floor"]
        floor_seen = max(f["dT_translation"], f["dH_translation"]) > 1e-12
        lines += [f"check of propdyn's rotational diagnostics, first {f['n']} samples (to t = "
                  f"{f['t_end']:.0f} s, before the first pendulum-frame switch): reference dE_rot"
                  f" / dH_rot {f['dT_rot_output']:.1e} / {f['dH_rot_output']:.1e}; the same "
                  f"states re-evaluated with r_BN_N = v_BN_N = 0: {f['dT_rot_still']:.1e} / "
                  f"{f['dH_rot_still']:.1e}; B's translation changes them by up to "
                  f"{f['dT_translation']:.1e} / {f['dH_translation']:.1e} of the value"
                  + (" -- a diagnostic floor (effectors/hub.outputs: v_B . X_N, r_B x X_N with "
                     "X_N a difference that is 0 without flow), not integration error"
                     if floor_seen else " (none: exact without flow)")]
    lines += [""] + headline(case, rows, floor)
    if "rhs_cost" in p_meta:
        c = p_meta["rhs_cost"]
        lines += ["", "one RHS evaluation of the GPS case (dynamics.dynamics): "
                  f"{c['numba_loop'] * 1e6:.2f} us inside numba (jitted loop, N = 50000, best of "
                  "20); from Python: "
                  f"{c['python_rhs'] * 1e6:.2f} us (jitted rhs wrapper), "
                  f"{c['python_dynamics'] * 1e6:.2f} us (dynamics with preallocated arrays)"]
    return lines


def peak_memory(tmp: Path) -> list[str]:
    """`propdyn run gps-slosh` stored every 1 s through the real CLI, under /usr/bin/time -v
    (rerun once if the numba cache was cold: compilation is not the run's footprint); and
    the same for 10 s only, to show what the footprint does not owe to the run's length."""
    import propdyn  # noqa: F401
    cache = Path(os.environ["NUMBA_CACHE_DIR"])
    exe = Path(sys.executable).parent / "propdyn"
    exe = str(exe) if exe.exists() else shutil.which("propdyn")
    out = tmp / "x.h5"

    from propdyn.scenarios.load import load_scenario

    duration = load_scenario("gps-slosh").scenario.simulation.duration
    n_samples = len(np.unique(np.append(np.arange(0.0, duration, 1.0), duration)))

    def measure(extra):
        cmd = ["/usr/bin/time", "-v", exe, "run", "gps-slosh", "--set",
               "simulation.output_interval=1.0", *extra, "-o", str(out), "-q"]
        for _ in range(2):
            warm = cache.is_dir() and any(cache.rglob("*.nbi"))
            t0 = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if p.returncode != 0:
                raise RuntimeError(f"propdyn run failed: {p.stderr.strip()[-400:]}")
            if warm:
                break
        rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr).group(1))
        return rss, wall, warm, out.stat().st_size / 2**20

    try:
        rss, wall, warm, size = measure([])
        rss10, _, _, _ = measure(["--set", "simulation.duration=10"])
    except RuntimeError as err:
        return [f"peak memory: {err}"]
    return [f"peak memory, `propdyn run gps-slosh --set simulation.output_interval=1.0 -o "
            f"x.h5` (one orbit, {n_samples} samples, {size:.1f} MiB file): maximum resident set "
            f"size {rss / 1024:.0f} MB ({rss} kB), process wall {wall:.1f} s"
            + ("" if warm else " (numba cache cold on both tries)"),
            f"  the same run for 10 s only: {rss10 / 1024:.0f} MB (imports and the compiled "
            "kernels; the samples are streamed, so the footprint does not grow with the run)"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--bsk-python", default=None,
                        help=f"Python with Basilisk (default $BSK_PYTHON or {DEFAULT_BSK_PYTHON};"
                             " if this Python imports Basilisk, it is used directly)")
    parser.add_argument("--quick", action="store_true",
                        help="shorter runs (a smoke test of the harness, not the figures)")
    parser.add_argument("--rounds", type=int, default=1,
                        help="run both workers this many times, alternating, and keep each "
                             "setting's best wall time (steadier ratios on a busy machine)")
    parser.add_argument("--cold-jit", action="store_true",
                        help="first propdyn worker on an empty numba cache, so that the "
                             "first-call times are compilation (a few minutes more)")
    parser.add_argument("--no-memory", action="store_true", help="skip the CLI memory run")
    parser.add_argument("--worker", nargs=2, metavar=("CASE", "OUT"), help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=float, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        propdyn_worker(args.worker[0], Path(args.worker[1]), args.duration)
        return
    if args.bsk_python is None and not _bsk_importable():
        args.bsk_python = os.environ.get("BSK_PYTHON", DEFAULT_BSK_PYTHON)
    import platform
    rev = subprocess.run(["git", "-C", str(HERE), "describe", "--always", "--dirty"],
                         capture_output=True, text=True).stdout.strip() or "?"
    print(f"propdyn vs Basilisk -- propdyn at {rev}; {platform.node()}, {os.cpu_count()} CPUs, "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
          f"load average at start {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(prefix="bench-vs-bsk-") as tmpdir:
        tmp = Path(tmpdir)
        for case in args.cases:
            duration = QUICK_DURATION[case] if args.quick else None
            print("\n".join(run_case(case, tmp, args.bsk_python, duration, args.rounds,
                                      args.cold_jit)), "\n", flush=True)
        if not args.no_memory:
            print("\n".join(peak_memory(tmp)))
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
