"""Closed-loop speed (issue 11): whole runs, the flight software per tick, Basilisk's detumble.

    python bench/bench_closed_loop.py [--repeats N] [--skip-leo] [--skip-basilisk]
                                      [--bsk-python PATH] [--mapping-mc [N]]

Run with propdyn's Python. Sections (each prints its figures; nothing here is a timed test):
1. `propdyn run detumble` / `propdyn run leo-to-geo` through the real CLI (whole process,
   wall clock of the subprocess) and in process (`simulate(model)` after a warm-up, its own
   RunStats.wall_seconds = in-simulation time, RHS evaluations, steps): min and median of
   `--repeats` (leo-to-geo: one in-process run unless --repeats-leo).
2. Flight-software cost per tick of the Python flight software (the reference kept in
   tests/engine/reference_flight_software.py, the live path before issue 11: tick + the
   segment's held throttles + held_row, on the detumble's states): microseconds per tick.
3. The compiled tick (engine/gnc/compiled_tick.py) alone: called from an njit loop (the way
   the stepping loop will call it) and from Python, median us per tick over repeats.
4. Basilisk 2.12.1 detumble (bench/basilisk_detumble.py in its own venv, default
   /work/bskvenv/bin/python), thrusters at 5 N, RK4 at dt 0.1 s and 0.01 s, against its own
   converged run at dt 0.001 s; propdyn's detumble with the same 5 N thrusters at its own
   tolerances, looser ones and RK4 (0.05 s; 0.25 s, one step per segment: its zero-order
   hold switches exactly at the ticks) against its own converged run (rtol 1e-13), all timed
   in this one run. Error: the largest |omega_BN(t) - omega_ref(t)| over the 0.25 s samples
   [deg/s]. Two ratios: at propdyn's own tolerances, and at equal accuracy (the fastest
   propdyn row at least as accurate as Basilisk at dt 0.01 s).
5. --mapping-mc: the detumble Monte Carlo (runs 0..N-1 of its [montecarlo] table) with
   control.saturation = "scale" (the default: whole thrust vector scaled) and
   "torque_priority": detumble time and propellant per run.
The machine is shared (2 cores, other developers compiling and testing): the load average
is printed with every section; use ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_BSK_PYTHON = "/work/bskvenv/bin/python"
THRUST_5N = [f"thruster[acs{i}].thrust=5.0" for i in range(1, 9)]


def load() -> str:
    return "load average %.1f %.1f %.1f" % os.getloadavg()


def stats(values) -> str:
    return f"min {min(values):.3f}  median {statistics.median(values):.3f}  (n={len(values)})"


def _model(name, overrides=(), mc_run=None):
    from propdyn.campaigns.single import select_mc_run
    from propdyn.engine.compile import compile_model
    from propdyn.scenarios.load import load_scenario
    return compile_model(select_mc_run(load_scenario(name, list(overrides)), mc_run).scenario)


def in_process(name, repeats, overrides=()):
    from propdyn.engine.simulate import simulate
    model = _model(name, overrides)
    simulate(model)  # warm-up (numba compile / cache load excluded)
    walls, res = [], None
    for _ in range(repeats):
        res = simulate(model)
        walls.append(res.stats.wall_seconds)
    return walls, res


def whole_process(name, repeats):
    exe = Path(sys.executable).with_name("propdyn")
    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            t0 = time.perf_counter()
            subprocess.run([str(exe), "run", name, "-o", f"{tmp}/{i}.h5"], check=True,
                           stdout=subprocess.DEVNULL)
            walls.append(time.perf_counter() - t0)
    return walls


def section_runs(args):
    print(f"\n## 1. The closed loop, whole runs ({load()})")
    for name, reps in (("detumble", args.repeats), ("leo-to-geo", args.repeats_leo)):
        if name == "leo-to-geo" and args.skip_leo:
            continue
        walls, res = in_process(name, reps)
        s = res.stats
        print(f"{name}: in simulation [s] {stats(walls)}; RHS evaluations {s.rhs_evaluations}, "
              f"steps {s.steps}, rejected {s.rejected_steps}")
        keys = [k for k in ("detumble_time", "propellant_used", "final_angle_to_reference_deg",
                            "final_rate_to_reference_deg_s") if k in res.summary]
        print("   summary: " + ", ".join(f"{k} {res.summary[k]:.6g}" for k in keys))
        print(f"{name}: whole process [s] {stats(whole_process(name, reps))}  ({load()})")


def _detumble_states(model, n):
    from propdyn.engine.simulate import simulate
    res = simulate(model)
    idx = np.linspace(0, len(res.time) - 1, n).astype(int)
    return res.time[idx], res["hub/sigma_BN"][idx], res["hub/omega_BN_B"][idx]


def section_python_tick(model, times, sig, om, repeats):
    sys.path.insert(0, str(HERE.parent / "tests" / "engine"))
    from reference_flight_software import FlightSoftware  # the Python flight software
    x = model.x0.copy()
    per_tick, cpu = [], []
    for _ in range(repeats):
        fsw = FlightSoftware(model)
        t0, c0 = time.perf_counter(), time.process_time()
        for t, s, w in zip(times, sig, om):
            x[6:9], x[9:12] = s, w
            fsw.tick(float(t), x, None)
            fsw.throttles(float(t), float(t) + 0.02)
            fsw.throttles(float(t) + 0.02, float(t) + 0.25)
            fsw.held_row()
        per_tick.append((time.perf_counter() - t0) / len(times) * 1e6)
        cpu.append((time.process_time() - c0) / len(times) * 1e6)
    print(f"\n## 2. Python flight software per tick [us] (tick + 2 segment throttles + held row, "
          f"{len(times)} detumble states): {stats(per_tick)}  ({load()})")
    print(f"   CPU time of this process: {stats(cpu)}")


def section_compiled_tick(model, times, sig, om, repeats):
    from numba import njit

    from propdyn.engine.gnc import compiled_tick as ct

    @njit
    def drive(times, sig, om, r, v, law, pts, busy, state, thr_a, thr_b):
        a = np.zeros(3)
        for i in range(len(times)):
            s, w = sig[i].copy(), om[i].copy()
            ct.tick(times[i], r, v, a, s, w, law, pts, busy, state)
            thr_a[:] = 0.0
            thr_b[:] = 0.0
            ct.segment_throttles(times[i], times[i] + 0.02, law, busy, state, thr_a, thr_b)
            ct.segment_throttles(times[i] + 0.02, times[i] + 0.25, law, busy, state, thr_a, thr_b)

    law, pts, busy, state = ct.from_spec(model.flight_software)
    r, v = model.x0[0:3].copy(), model.x0[3:6].copy()
    a8, b8 = np.zeros(model.kernel.n_thr), np.zeros(model.kernel.n_thr)
    sig, om = np.ascontiguousarray(sig), np.ascontiguousarray(om)
    drive(times[:2], sig[:2], om[:2], r, v, law, pts, busy, state, a8, b8)  # compile
    inside, outside, cpu = [], [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        drive(times, sig, om, r, v, law, pts, busy, state, a8, b8)
        inside.append((time.perf_counter() - t0) / len(times) * 1e6)
        cpu.append((time.process_time() - c0) / len(times) * 1e6)
        t0 = time.perf_counter()
        for t, s, w in zip(times, sig, om):
            ct.tick(float(t), r, v, np.zeros(3), s.copy(), w.copy(), law, pts, busy, state)
        outside.append((time.perf_counter() - t0) / len(times) * 1e6)
    print(f"\n## 3. Compiled tick [us per tick] ({len(times)} detumble states, {load()})")
    print(f"   from an njit loop (tick + 2 segment throttles): {stats(inside)}  target <= 20")
    print(f"   the same, CPU time of this process (preemption by the other jobs excluded): "
          f"{stats(cpu)}")
    print(f"   one call from Python (dispatch included):       {stats(outside)}")


def _omega_error(t_a, w_a, t_ref, w_ref):
    common, ia, ib = np.intersect1d(np.round(t_a, 6), np.round(t_ref, 6), return_indices=True)
    return float(np.degrees(np.max(np.linalg.norm(w_a[ia] - w_ref[ib], axis=1)))), len(common)


def section_basilisk(args):
    print(f"\n## 4. Detumble, thrusters at 5 N: propdyn vs Basilisk 2.12.1 ({load()})")
    from propdyn.engine.simulate import simulate
    model = _model("detumble", THRUST_5N)
    ref_model = _model("detumble", THRUST_5N + ["simulation.rtol=1e-13", "simulation.atol=1e-14"])
    ref = simulate(ref_model)
    rows = []  # (label, in-simulation walls, error)
    for label, tol in (("dop853 rtol 1e-10 (its own tolerances)", ()),
                       ("dop853 rtol 1e-6, atol 1e-8", ("simulation.rtol=1e-6", "simulation.atol=1e-8")),
                       ("rk4 step 0.05 s", ("simulation.integrator=rk4", "simulation.step=0.05")),
                       ("rk4 step 0.25 s (one step per segment)",
                        ("simulation.integrator=rk4", "simulation.step=0.25"))):
        w, res = in_process("detumble", args.repeats, THRUST_5N + list(tol))
        err, n = _omega_error(res.time, res["hub/omega_BN_B"], ref.time, ref["hub/omega_BN_B"])
        rows.append((label, w, err))
        s = res.stats
        print(f"propdyn {label}: in simulation [s] {stats(w)}; max |omega - omega_ref| "
              f"{err:.2e} deg/s over {n} samples (ref: its own rtol 1e-13); RHS evaluations "
              f"{s.rhs_evaluations}, steps {s.steps}, segments {s.segments}; detumble_time "
              f"{res.summary.get('detumble_time', float('nan')):.3f} s")
    k = model.kernel
    spec = {"hub_mass": 750.0, "r_BcB_B": [0.0, 0.0, 0.0],
            "inertia_Bc_B": [[400.0, 10.0, -5.0], [10.0, 350.0, 8.0], [-5.0, 8.0, 300.0]],
            "sigma_BN": [0.2, -0.1, 0.3], "omega_BN_B": [0.1, -0.05, 0.08],
            "sigma_RN": [0.0, 0.0, 0.0], "K": 30.0, "P": 100.0, "fsw_period": 0.25,
            "output_interval": 0.25, "duration": float(model.duration), "repeats": 5,
            "steps": [0.1, 0.01, 0.001],
            "tanks": [{"mass": 40.0, "radius": 0.3, "r_TB_B": [0.0, 0.5, 0.1]},
                      {"mass": 40.0, "radius": 0.3, "r_TB_B": [0.0, -0.5, 0.1]}],
            "thrusters": [{"r_NB_B": k.thrusters.r_NB_B[j].tolist(), "g_B": (-k.thrusters.exhaust_B[j]).tolist(),
                           "thrust": float(k.thrusters.max_flow[j] * k.thrusters.exhaust_speed[j]),
                           "isp": float(k.thrusters.exhaust_speed[j] / 9.80665)}
                          for j in range(k.thrusters.n)]}
    with tempfile.TemporaryDirectory() as tmp:
        sp, out = Path(tmp) / "spec.json", Path(tmp) / "out.npz"
        sp.write_text(json.dumps(spec))
        exe = args.bsk_python or os.environ.get("BSK_PYTHON", DEFAULT_BSK_PYTHON)
        subprocess.run([exe, str(HERE / "basilisk_detumble.py"), str(sp), str(out)], check=True)
        d = np.load(out)
        meta = json.loads(str(d["meta"]))
    ref_i = len(spec["steps"]) - 1
    for i, m in enumerate(meta["runs"][:-1]):
        err, n = _omega_error(d[f"{i}/time"], d[f"{i}/omega_BN_B"], d[f"{ref_i}/time"],
                              d[f"{ref_i}/omega_BN_B"])
        print(f"Basilisk {meta['version']} RK4 dt {m['step']:g} s: ExecuteSimulation [s] "
              f"{m['wall']:.3f} (best of {m['repeats']}); max |omega - omega_ref| {err:.2e} deg/s "
              f"(ref: its own RK4 dt {spec['steps'][ref_i]:g} s)")
    wall01 = meta["runs"][1]["wall"]
    err01, _ = _omega_error(d["1/time"], d["1/omega_BN_B"], d[f"{ref_i}/time"],
                            d[f"{ref_i}/omega_BN_B"])
    own = rows[0]
    print(f"speed ratio Basilisk dt 0.01 / propdyn at its own tolerances (best of each; "
          f"propdyn {own[2]:.2e} deg/s, Basilisk {err01:.2e} deg/s): "
          f"{wall01 / min(own[1]):.2f}x  ({load()})")
    # at equal accuracy: the fastest propdyn row at least as accurate as Basilisk at dt 0.01
    label, walls, err = min((r for r in rows if r[2] <= err01), key=lambda r: min(r[1]))
    print(f"speed ratio at equal accuracy (propdyn {label}: {err:.2e} deg/s; Basilisk dt 0.01: "
          f"{err01:.2e} deg/s; best of each): {wall01 / min(walls):.2f}x (issue 11: >= 10x)")


def section_mapping_mc(n_runs):
    from propdyn.engine.simulate import simulate
    print(f"\n## 5. Detumble Monte Carlo: control.saturation = scale (default) vs torque_priority "
          f"({load()})")
    print("run  detumble_time[s] scale / prio   propellant[kg] scale / prio   final angle[deg] scale / prio")
    rows = []
    for run in range(n_runs):
        out = []
        for mode in ("scale", "torque_priority"):
            res = simulate(_model("detumble", [f"control.saturation={mode}"], mc_run=run))
            out.append((res.summary.get("detumble_time", np.nan), res.summary["propellant_used"],
                        res.summary["final_angle_to_reference_deg"]))
        rows.append(out)
        (d0, p0, a0), (d1, p1, a1) = out
        print(f"{run:3d}  {d0:10.3f} / {d1:8.3f}      {p0:9.4f} / {p1:8.4f}        {a0:8.4f} / {a1:8.4f}",
              flush=True)
    arr = np.array(rows)
    for j, name in enumerate(("scale (default)", "torque_priority")):
        dt = arr[:, j, 0]
        print(f"{name}: detumbled {np.sum(np.isfinite(dt))}/{len(dt)}, detumble time median "
              f"{np.nanmedian(dt):.2f} s max {np.nanmax(dt):.2f} s, propellant median "
              f"{np.median(arr[:, j, 1]):.4f} kg max {np.max(arr[:, j, 1]):.4f} kg")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--repeats-leo", type=int, default=1)
    p.add_argument("--skip-leo", action="store_true")
    p.add_argument("--skip-runs", action="store_true")
    p.add_argument("--skip-basilisk", action="store_true")
    p.add_argument("--bsk-python", default=None)
    p.add_argument("--mapping-mc", type=int, nargs="?", const=50, default=0)
    args = p.parse_args()
    rev = subprocess.run(["git", "-C", str(HERE), "describe", "--always", "--dirty"],
                         capture_output=True, text=True).stdout.strip()
    print(f"# bench_closed_loop at {rev}, {os.cpu_count()} cores, {load()}")
    if not args.skip_runs:
        section_runs(args)
    model = _model("detumble")
    times, sig, om = _detumble_states(model, 1200)
    section_python_tick(model, times, sig, om, max(args.repeats, 3))
    section_compiled_tick(model, times, sig, om, max(args.repeats, 20))
    if not args.skip_basilisk:
        section_basilisk(args)
    if args.mapping_mc:
        section_mapping_mc(args.mapping_mc)


if __name__ == "__main__":
    main()
