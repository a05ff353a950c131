"""Basilisk 2.12.1 side of bench/bench_closed_loop.py: the built-in detumble in Basilisk.

    /work/bskvenv/bin/python bench/basilisk_detumble.py SPEC.json OUT.npz

Runs in Basilisk's own venv (never a propdyn dependency), launched by bench_closed_loop.py.
The spec (written by the propdyn side from the compiled detumble scenario) gives the hub,
the tanks, the 8 thrusters (position, thrust direction, max thrust, Isp), the initial state
and the list of RK4 steps. Flight software at spec["fsw_period"]: simpleNav -> inertial3D
-> attTrackingError -> mrpFeedback (K, P, Ki = -1: no integral term) -> thrForceMapping
(body control axes) -> thrFiringSchmitt (pulsed on-times), the usual Basilisk chain.
Timed: ExecuteSimulation() only (build and InitializeSimulation separately); runs shorter
than 2 s repeated (best of spec["repeats"]).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
from Basilisk.architecture import messaging
from Basilisk.fswAlgorithms import (attTrackingError, inertial3D, mrpFeedback,
                                    thrFiringSchmitt, thrForceMapping)
from Basilisk.simulation import fuelTank, simpleNav, spacecraft, thrusterDynamicEffector
from Basilisk.utilities import SimulationBaseClass, fswSetupThrusters, macros

try:
    from Basilisk.simulation import svIntegrators
except ImportError:  # pragma: no cover - older layouts
    from Basilisk.architecture import svIntegrators  # type: ignore


def _col(v):
    return [[float(c)] for c in v]


def build(spec: dict, step: float):
    sim = SimulationBaseClass.SimBaseClass()
    dyn = sim.CreateNewProcess("dyn", 20)
    dyn.addTask(sim.CreateNewTask("dynamics", macros.sec2nano(step)), 20)
    dyn.addTask(sim.CreateNewTask("log", macros.sec2nano(spec["output_interval"])), 5)
    fsw = sim.CreateNewProcess("fsw", 10)
    fsw.addTask(sim.CreateNewTask("fsw", macros.sec2nano(spec["fsw_period"])), 10)
    keep = []

    sc = spacecraft.Spacecraft()
    sc.ModelTag = "sc"
    sc.hub.mHub = spec["hub_mass"]
    sc.hub.r_BcB_B = _col(spec["r_BcB_B"])
    sc.hub.IHubPntBc_B = spec["inertia_Bc_B"]
    sc.hub.sigma_BNInit = _col(spec["sigma_BN"])
    sc.hub.omega_BN_BInit = _col(spec["omega_BN_B"])
    sc.setIntegrator(svIntegrators.svIntegratorRK4(sc))
    keep.append(sc)

    thr = thrusterDynamicEffector.ThrusterDynamicEffector()
    thr.ModelTag = "acs"
    for t in spec["thrusters"]:
        cfg = thrusterDynamicEffector.THRSimConfig()
        cfg.thrLoc_B = _col(t["r_NB_B"])
        cfg.thrDir_B = _col(t["g_B"])
        cfg.MaxThrust = t["thrust"]
        cfg.steadyIsp = t["isp"]
        cfg.MinOnTime = 0.0
        thr.addThruster(cfg)
        keep.append(cfg)
    sc.addDynamicEffector(thr)
    sim.AddModelToTask("dynamics", thr, 300)

    for i, t in enumerate(spec["tanks"]):
        tank = fuelTank.FuelTank()
        tank.ModelTag = f"tank{i}"
        model = fuelTank.FuelTankModelConstantVolume()
        model.propMassInit = t["mass"]
        model.r_TcT_TInit = [[0.0], [0.0], [0.0]]
        model.radiusTankInit = t["radius"]
        tank.setTankModel(model)
        tank.setR_TB_B(t["r_TB_B"])
        tank.addThrusterSet(thr)
        sc.addStateEffector(tank)
        sim.AddModelToTask("dynamics", tank, 100)
        keep += [tank, model]
    sim.AddModelToTask("dynamics", sc, 200)

    nav = simpleNav.SimpleNav()
    nav.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    sim.AddModelToTask("dynamics", nav, 50)

    ref = inertial3D.inertial3D()
    ref.sigma_R0N = list(spec["sigma_RN"])
    att = attTrackingError.attTrackingError()
    att.attNavInMsg.subscribeTo(nav.attOutMsg)
    att.attRefInMsg.subscribeTo(ref.attRefOutMsg)

    veh = messaging.VehicleConfigMsgPayload()
    veh.ISCPntB_B = list(np.asarray(spec["inertia_Bc_B"], float).ravel())
    veh_msg = messaging.VehicleConfigMsg().write(veh)

    fb = mrpFeedback.mrpFeedback()
    fb.K, fb.P, fb.Ki = spec["K"], spec["P"], -1.0
    fb.guidInMsg.subscribeTo(att.attGuidOutMsg)
    fb.vehConfigInMsg.subscribeTo(veh_msg)

    fswSetupThrusters.clearSetup()
    for t in spec["thrusters"]:
        fswSetupThrusters.create(t["r_NB_B"], t["g_B"], t["thrust"])
    thr_cfg_msg = fswSetupThrusters.writeConfigMessage()

    fmap = thrForceMapping.thrForceMapping()
    fmap.controlAxes_B = [1, 0, 0, 0, 1, 0, 0, 0, 1]
    fmap.thrForceSign = 1
    fmap.cmdTorqueInMsg.subscribeTo(fb.cmdTorqueOutMsg)
    fmap.thrConfigInMsg.subscribeTo(thr_cfg_msg)
    fmap.vehConfigInMsg.subscribeTo(veh_msg)

    fire = thrFiringSchmitt.thrFiringSchmitt()
    fire.thrMinFireTime = 0.002
    fire.level_on = 0.75
    fire.level_off = 0.25
    fire.baseThrustState = 0
    fire.thrConfInMsg.subscribeTo(thr_cfg_msg)
    fire.thrForceInMsg.subscribeTo(fmap.thrForceCmdOutMsg)
    thr.cmdsInMsg.subscribeTo(fire.onTimeOutMsg)
    for i, mod in enumerate((ref, att, fb, fmap, fire)):
        sim.AddModelToTask("fsw", mod, 100 - i)
    keep += [nav, ref, att, veh, veh_msg, fb, thr_cfg_msg, fmap, fire, thr]

    log = sc.scStateOutMsg.recorder()
    sim.AddModelToTask("log", log)
    sim._bench_keep = keep
    return sim, log


def run(spec: dict, step: float) -> tuple[dict, dict]:
    best, n = np.inf, 0
    while n == 0 or (n < spec["repeats"] and best < 2.0):
        n += 1
        t0 = time.perf_counter()
        sim, log = build(spec, step)
        sim.InitializeSimulation()
        sim.ConfigureStopTime(macros.sec2nano(spec["duration"]))
        t1 = time.perf_counter()
        sim.ExecuteSimulation()
        best = min(best, time.perf_counter() - t1)
        build_s = t1 - t0
    data = {"time": np.round(log.times() * 1e-9, 6), "omega_BN_B": np.asarray(log.omega_BN_B),
            "sigma_BN": np.asarray(log.sigma_BN)}
    return data, {"wall": best, "build_init": build_s, "repeats": n, "step": step}


def main(argv: list[str]) -> None:
    if len(argv) != 2:
        sys.exit("usage: basilisk_detumble.py SPEC.json OUT.npz")
    with open(argv[0]) as f:
        spec = json.load(f)
    arrays, runs = {}, []
    for i, step in enumerate(spec["steps"]):
        data, meta = run(spec, step)
        arrays.update({f"{i}/{k}": v for k, v in data.items()})
        runs.append(meta)
    import Basilisk
    np.savez(argv[1], meta=json.dumps({"runs": runs,
                                       "version": getattr(Basilisk, "__version__", "?")}),
             **arrays)


if __name__ == "__main__":
    main(sys.argv[1:])
