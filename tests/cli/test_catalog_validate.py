"""`propdyn list | show | validate | schema` through a real subprocess, as a user runs them."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from propdyn.scenarios.load import builtin_names, builtin_path, dump_toml

S2 = math.sqrt(0.5)

# A valid scenario touching every part the invalid cases below break.
BASE_TOML = f"""
format = 1
name = "cli-base"
description = "valid base of the CLI cases"

[simulation]
duration = 60.0
output_interval = 0.1

[[tank]]
name = "main"
model = "emptying"
mass = 50.0
r_TB_B = [0.0, 0.0, 0.5]
radius = 0.3
density = 1000.0

[[tank]]
name = "aux"
model = "constant_volume"
mass = 10.0
r_TB_B = [0.0, 0.4, 0.0]
radius = 0.2

[hub]
mass = 500.0
inertia_Bc_B = [[300.0, 0.0, 0.0], [0.0, 250.0, 0.0], [0.0, 0.0, 200.0]]

[[thruster]]
name = "main"
r_NB_B = [0.0, 0.0, -1.0]
exhaust_B = [0.0, 0.0, -1.0]
thrust = 445.0
isp = 230.0
exit_radius = 0.05
feed = {{ main = 0.75, aux = 0.25 }}

[[burn]]
thruster = "main"
start = 10.0
duration = 5.0

[[burn]]
thruster = "main"
start = 20.0
duration = 5.0

[[pendulum]]
name = "slosh"
mass = 20.0
length = 0.2
r_TB_B = [0.0, 0.0, 0.5]
p1_B = [{S2!r}, 0.0, {S2!r}]
p2_B = [0.0, 1.0, 0.0]
p3_B = [{-S2!r}, 0.0, {S2!r}]
damping = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
tank = "main"
"""


def propdyn(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "propdyn", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


def base() -> dict:
    return tomllib.loads(BASE_TOML)


def edited(edit) -> str:
    doc = base()
    edit(doc)
    return dump_toml(doc)


def _drop(table: dict, key: str) -> None:
    del table[key]


# name, scenario text, TOML path the message must name
INVALID = [
    ("syntax-error", BASE_TOML.replace("duration = 60.0", "duration = 60.0.0"), "line 7"),
    ("unknown-key", edited(lambda d: d["hub"].update(colour="red")), "hub.colour"),
    ("wrong-shape", edited(lambda d: d["hub"].update(inertia_Bc_B=[[1.0, 0.0], [0.0, 1.0]])),
     "hub.inertia_Bc_B"),
    ("negative-mass", edited(lambda d: d["tank"][1].update(mass=-10.0)), "tank[1].mass"),
    ("non-unit-axis", edited(lambda d: d["thruster"][0].update(exhaust_B=[0.0, 0.1, -1.0])),
     "thruster[0].exhaust_B"),
    ("bad-A-column", edited(lambda d: d["thruster"][0].update(feed={"main": 0.7, "aux": 0.2})),
     "thruster[0].feed"),
    ("duplicate-names", edited(lambda d: d["tank"][1].update(name="main")), "tank[1].name"),
    ("overlapping-burns", edited(lambda d: d["burn"][1].update(start=12.0)), "burn[1].start"),
    ("pendulum-frame", edited(lambda d: d["pendulum"][0].update(p2_B=[S2, 0.0, S2])),
     "pendulum[0].p2_B"),
    ("damping-not-psd", edited(lambda d: d["pendulum"][0].update(
        damping=[[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])), "pendulum[0].damping"),
    ("triangle-inequality", edited(lambda d: d["hub"].update(
        inertia_Bc_B=[[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 250.0]])),
     "hub.inertia_Bc_B"),
    ("emptying-overfilled", edited(lambda d: d["tank"][0].update(mass=120.0)), "tank[0].mass"),
    ("missing-geometry", edited(lambda d: _drop(d["tank"][0], "density")), "tank[0].density"),
    ("extra-geometry", edited(lambda d: d["tank"][1].update(half_height=0.2)),
     "tank[1].half_height"),
    ("unknown-feed-tank", edited(lambda d: d["thruster"][0].update(feed={"tank9": 1.0})),
     "thruster[0].feed.tank9"),
    ("unknown-burn-thruster", edited(lambda d: d["burn"][0].update(thruster="rcs")),
     "burn[0].thruster"),
    ("string-number", edited(lambda d: d["simulation"].update(duration="60")),
     "simulation.duration"),
    ("bad-integrator", edited(lambda d: d["simulation"].update(integrator="euler")),
     "simulation.integrator"),
    ("orbit-without-body", edited(lambda d: d.update(initial={"orbit": {
        "a": 7e6, "e": 0.01, "i_deg": 10.0, "raan_deg": 0.0, "argp_deg": 0.0, "nu_deg": 0.0}})),
     "initial.orbit"),
    ("format-2", edited(lambda d: d.update(format=2)), "format"),
]


def test_the_base_case_is_valid(tmp_path):
    path = tmp_path / "base.toml"
    path.write_text(BASE_TOML)
    result = propdyn("validate", str(path))
    assert result.returncode == 0, result.stderr
    assert f"{path}: ok" in result.stdout


@pytest.mark.parametrize("name, text, field", INVALID, ids=[c[0] for c in INVALID])
def test_an_invalid_scenario_exits_2_naming_file_and_field(tmp_path, name, text, field):
    path = tmp_path / f"bad-{name}.toml"
    path.write_text(text)
    result = propdyn("validate", str(path))
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert str(path) in result.stderr and field in result.stderr, result.stderr
    assert "Traceback" not in result.stderr and "pydantic" not in result.stderr.lower()


def test_several_files_every_problem_reported(tmp_path):
    good, bad1, bad2 = (tmp_path / n for n in ("good.toml", "bad1.toml", "bad2.toml"))
    good.write_text(BASE_TOML)
    bad1.write_text(INVALID[3][1])
    bad2.write_text(INVALID[7][1])
    result = propdyn("validate", str(bad1), str(good), str(bad2))
    assert result.returncode == 2
    assert f"{good}: ok" in result.stdout
    assert f"{bad1}: 1 problem(s)" in result.stderr and f"{bad2}: 1 problem(s)" in result.stderr


def test_validate_with_an_override():
    result = propdyn("validate", "gps-slosh", "--set", "simulation.duration=-5")
    assert result.returncode == 2
    assert "builtin:gps-slosh" in result.stderr and "simulation.duration" in result.stderr
    assert propdyn("validate", "gps-slosh", "--set", "simulation.duration=5").returncode == 0


def test_a_missing_file_exits_2(tmp_path):
    result = propdyn("validate", str(tmp_path / "nothing.toml"))
    assert result.returncode == 2 and "nothing.toml" in result.stderr


def test_all_builtins_validate_by_name_and_by_path():
    names = builtin_names()
    paths = [str(builtin_path(n)) for n in names]
    result = propdyn("validate", *names, *paths)
    assert result.returncode == 0, result.stderr
    assert result.stdout.count(": ok") == 2 * len(names)


def test_list_shows_every_builtin_with_its_description():
    result = propdyn("list")
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    for name in builtin_names():
        description = tomllib.loads(builtin_path(name).read_text())["description"]
        assert any(line.startswith(name) and description in line for line in lines)


def test_show_prints_the_exact_toml():
    result = propdyn("show", "gps-slosh")
    assert result.returncode == 0
    assert result.stdout == builtin_path("gps-slosh").read_text()


def test_show_an_unknown_name_exits_2():
    result = propdyn("show", "leo-to-mars")
    assert result.returncode == 2 and "leo-to-mars" in result.stderr
    assert "gps-slosh" in result.stderr


def test_schema_prints_a_json_schema():
    result = propdyn("schema")
    assert result.returncode == 0
    schema = json.loads(result.stdout)
    assert schema["$schema"].startswith("https://json-schema.org/")
    assert schema["title"] == "Scenario" and "tank" in schema["properties"]


def test_the_console_script_is_installed():
    script = Path(sys.executable).parent / "propdyn"
    if not script.exists():
        pytest.skip("no console script beside this interpreter")
    result = subprocess.run([str(script), "list"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and "gps-slosh" in result.stdout
