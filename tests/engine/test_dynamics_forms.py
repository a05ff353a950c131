"""`dynamics` is compiled in forms, one per combination of the effector kinds a model has
(engine/dynamics._form): a form has no code of the kinds the model lacks, and each is cached
under the name propdyn._jit_cache.dynamics_form gives it (issue 12: compile time)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from builders import free_space

from propdyn import _jit_cache
from propdyn.engine.compile import compile_model, dynamics_forms
from propdyn.engine.model import Kinds
from propdyn.scenarios.load import load_scenario


@pytest.mark.parametrize("name, kinds, forms", [
    ("gps-slosh", Kinds(None, None, True), [(False, False, True, False)]),
    ("rocket-centrifugal", Kinds(True, True, None), [(True, True, False, False)]),
    ("blowdown-stationkeeping", Kinds(True, True, None),
     [(True, True, False, False), (True, True, False, True)]),  # its pointed burns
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
    [kernel] = _jit_cache.form_kernels([(False, False, True, False)] * 2)
    assert kernel.label == "engine/dynamics.dynamics_pendulums"


# A rigid spacecraft in a fresh kernel cache: what its run compiled, and what the cache holds
RIGID_RUN = """
import json, sys
from propdyn import _jit_cache
from propdyn.engine.compile import compile_model, dynamics_forms
from propdyn.engine.simulate import simulate
from propdyn.scenarios.schema import Scenario
from propdyn.engine.effectors import pendulums, pressurisation, tanks, thrusters, flow_lines
from propdyn.engine.effectors import hub
from propdyn.engine.stepping import switches

model = compile_model(Scenario.model_validate(json.loads(sys.argv[1])))
result = simulate(model)
absent = [tanks.outputs, tanks.momentum, thrusters.outputs, thrusters.outflow_moment,
          flow_lines.momentum, pendulums.outputs, pendulums.momentum,
          pressurisation.next_tank_event, switches.switch_frames]
forms = [k.name for k in _jit_cache.form_kernels(model.dynamics_forms)]
status = _jit_cache.cache_status(model.dynamics_forms)
print(json.dumps({
    "status": result.status,
    "compiled_absent": [f.py_func.__name__ for f in absent if f.signatures],
    "compiled_hub": bool(hub.outputs.signatures),
    "forms": forms,
    "forms_cached": [k.name for k in status.cached if k.name in forms],
}))
"""


@pytest.mark.slow
def test_a_rigid_run_compiles_no_code_of_absent_kinds_and_caches_its_form(tmp_path):
    doc = free_space(1.0)
    assert not doc.get("tank") and not doc.get("thruster") and not doc.get("pendulum")
    env = {**os.environ, "PROPDYN_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", RIGID_RUN, json.dumps(doc)], env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.splitlines()[-1])
    assert found["status"] == "complete"
    assert found["compiled_hub"]  # (the positive control: the cache was cold)
    assert found["compiled_absent"] == []
    assert found["forms"] == found["forms_cached"] == ["dynamics_rigid"]
