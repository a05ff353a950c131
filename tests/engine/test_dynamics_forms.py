"""`dynamics` is compiled in forms, one per combination of the effector kinds a model has
(engine/dynamics._form): a form has no code of the kinds the model lacks, and each is cached
under the name propdyn._jit_cache.dynamics_form gives it (issue 12: compile time)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from builders import free_space, multi_tank_spacecraft

from propdyn import _jit_cache
from propdyn.engine.compile import compile_model, dynamics_forms
from propdyn.engine.model import Kinds
from propdyn.scenarios.load import load_scenario


@pytest.mark.parametrize("name, kinds, forms", [
    ("gps-slosh", Kinds(None, None, True, None), [(False, False, True, False, False)]),
    ("rocket-centrifugal", Kinds(True, True, None, None), [(True, True, False, False, False)]),
    ("blowdown-stationkeeping", Kinds(True, True, None, True),  # its blowdown thrusters
     [(True, True, False, True, True)]),  # pointed burns: the slaved passes' form only
])
def test_a_model_says_which_kinds_it_has_and_which_forms_it_compiles(name, kinds, forms):
    scenario = load_scenario(name).scenario
    model = compile_model(scenario)
    assert model.kernel.kinds == kinds
    assert model.dynamics_forms == forms == dynamics_forms(scenario)  # (the latter compiles
    # nothing: the kernel-cache check asks it of every built-in)


def test_form_names():
    assert _jit_cache.dynamics_form(True, True, False) == "dynamics_tanks_thrusters"
    assert _jit_cache.dynamics_form(False, False, False) == "dynamics_rigid"
    assert _jit_cache.dynamics_form(True, True, True, slaved=True) == \
        "slaved_tanks_thrusters_pendulums"
    assert _jit_cache.dynamics_form(True, True, False, pressure_fed=True) == \
        "dynamics_tanks_pressure_fed_thrusters"
    [kernel] = _jit_cache.form_kernels([(False, False, True, False)] * 2)
    assert kernel.label == "engine/dynamics.dynamics_pendulums"


# A model in a fresh kernel cache: what its run compiled, what the cache holds, and what warnings
# its compilation raised
FRESH_RUN = """
import itertools, json, sys, warnings
from propdyn import _jit_cache
from propdyn.engine.compile import compile_model
from propdyn.engine.simulate import simulate
from propdyn.scenarios.schema import Scenario
from propdyn.engine.effectors import (
    flow_lines, hub, pendulums, pressurisation, tanks, thrusters,
)
from propdyn.engine import dynamics
from propdyn.engine.stepping import rk4, segment, switches
from propdyn.scenarios.load import load_scenario

doc, absent, present = json.loads(sys.argv[1])
# a document, or a built-in's name
scenario = (load_scenario(doc).scenario if isinstance(doc, str) else
            Scenario.model_validate(doc))
with warnings.catch_warnings(record=True) as caught:  # while its kernels compile
    warnings.simplefilter("always")
    model = compile_model(scenario)
    result = simulate(model)
functions = lambda names: [eval(name) for name in names]
forms = [k.name for k in _jit_cache.form_kernels(model.dynamics_forms)]
status = _jit_cache.cache_status(model.dynamics_forms)
# every form of `dynamics` the run compiled (of all 32 there can be), from the cache's index
every_form = {k.name for k in _jit_cache.form_kernels(itertools.product((False, True), repeat=5))}
compiled_forms = sorted({path.name.split(".")[1].split("-")[0] for path in
                         _jit_cache.numba_cache_dir().rglob("dynamics.*.nbi")} & every_form)
print(json.dumps({
    "status": result.status,
    "compiled_absent": [f.py_func.__name__ for f in functions(absent) if f.signatures],
    "compiled_present": all(f.signatures for f in functions(present)),
    "forms": forms,
    "forms_cached": [k.name for k in status.cached if k.name in forms],
    "compiled_forms": compiled_forms,
    "warnings": [f"{w.filename}:{w.lineno}: {w.message}" for w in caught],
}))
"""
# the code of the pressure-fed nozzles: thrust and Isp at the feed, the tank-mass ODE
PRESSURE_FED_CODE = ["thrusters.pressure_fed_flows", "pressurisation.full_throttle",
                     "pressurisation.next_tank_event", "pressurisation.mass_rates"]


def pointed_burn(duration: float) -> dict:
    """multi_tank_spacecraft with its burn pointed along a fixed inertial direction."""
    doc = multi_tank_spacecraft(duration)
    doc["burn"] = [{**doc["burn"][0], "direction_N": [0.0, 0.0, 1.0]}]
    return doc


@pytest.mark.slow
@pytest.mark.parametrize("doc, absent, present, form", [
    (free_space(1.0),  # rigid: no code of any effector kind
     ["tanks.outputs", "tanks.momentum", "thrusters.outputs", "thrusters.outflow_moment",
      "flow_lines.momentum", "pendulums.outputs", "pendulums.momentum",
      "pressurisation.affine_tank_event", "switches.switch_frames", *PRESSURE_FED_CODE],
     ["hub.outputs"], "dynamics_rigid"),
    (multi_tank_spacecraft(2.0),  # tanks and constant-performance thrusters (firing at 1 s)
     ["pendulums.outputs", "pendulums.momentum", "switches.switch_frames", *PRESSURE_FED_CODE],
     ["hub.outputs", "tanks.outputs", "thrusters.outputs", "pressurisation.affine_tank_event"],
     "dynamics_tanks_thrusters"),
    ("detumble",  # the compiled closed loop under DOP853: no RK4 loop, no kernel of rhs
     # (full_throttle: in every closed loop, for control.mapping_thrust = "feed_pressure")
     ["rk4.rk4_segment", "segment.hermite", "segment.rhs",
      *(name for name in PRESSURE_FED_CODE if name != "pressurisation.full_throttle")],
     ["thrusters.outputs", "pressurisation.affine_tank_event"], "dynamics_tanks_thrusters"),
    (pointed_burn(2.0),  # a burn slaved to a fixed direction: one form, the slaved passes'
     # (its sample at the burn's start, after the jump to the burn's frame: by the stepper)
     ["switches.switch_frames", "segment.outputs", *PRESSURE_FED_CODE],
     ["dynamics.slaved_dynamics", "dynamics.slaved_state", "thrusters.outputs"],
     "slaved_tanks_thrusters"),
], ids=["rigid", "constant-thrust", "closed-loop", "pointed-burn"])
def test_a_run_compiles_no_code_of_absent_kinds_and_caches_its_form(tmp_path, doc, absent,
                                                                    present, form):
    assert isinstance(doc, str) or not doc.get("pendulum")
    env = {**os.environ, "PROPDYN_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", FRESH_RUN, json.dumps([doc, absent, present])],
                          env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.splitlines()[-1])
    assert found["status"] == "complete"
    assert found["compiled_present"]  # (the positive control: the cache was cold)
    assert found["compiled_absent"] == []
    assert found["warnings"] == []  # numba's compile-time hints reach the user's console
    assert found["forms"] == found["forms_cached"] == found["compiled_forms"] == [form]
