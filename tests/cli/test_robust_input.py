"""Hostile but valid-looking input (issue 14) through the real console script: every case is
refused at validation with exit 2, the TOML path and a reason, never a traceback or a bare
Python exception name. The robust tier: `-m robust`."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import pytest
from console import propdyn
from robust_cases import coast, write_scenario

from propdyn.scenarios.load import builtin_path

pytestmark = pytest.mark.robust
EXCEPTION_NAMES = ("Traceback", "Error:", "RecursionError", "OverflowError", "ZeroDivision",
                   "MemoryError", "ValueError")


def _with(data: dict, path: tuple, value) -> dict:
    data = copy.deepcopy(data)
    node = data
    for key in path[:-1]:
        node = node.setdefault(key, {})
    node[path[-1]] = value
    return data


def _burn_from_rest() -> dict:
    data = coast(duration=10.0)
    data["initial"]["orbit"] = {"r_BN_N": [7.0e6, 0.0, 0.0], "v_BN_N": [0.0, 0.0, 0.0]}
    data["tank"] = [{"name": "t", "model": "constant_volume", "mass": 10.0,
                     "r_TB_B": [0.0, 0.0, 0.0], "radius": 0.3}]
    data["thruster"] = [{"name": "eng", "r_NB_B": [0.0, 0.0, -1.0], "exhaust_B": [0.0, 0.0, -1.0],
                         "thrust": 100.0, "isp": 300.0, "exit_radius": 0.1, "feed": {"t": 1.0}}]
    data["burn"] = [{"thruster": "eng", "start": 1.0, "duration": 2.0, "attitude": "velocity"}]
    return data


def _no_torque_authority() -> dict:
    data = _burn_from_rest()
    data["initial"]["orbit"]["v_BN_N"] = [0.0, 7500.0, 0.0]
    data["burn"][0].pop("attitude")
    data["thruster"][0]["r_NB_B"] = [0.0, 0.0, -1.0]  # on the axis through B: no torque
    data["control"] = {"period": 0.5, "K": 1.0, "P": 5.0, "thrusters": ["eng"]}
    return data


def _mc(limit: float = 2.0, runs: int = 4) -> dict:
    data = coast()
    data["montecarlo"] = {"runs": runs, "dispersion": [
        {"field": "hub.mass", "distribution": "normal", "sigma": 1.0, "limit": limit}]}
    return data


CASES = {  # file stem: (scenario data or TOML text, the path named, words of the reason)
    "no_orbit": (_with(coast(), ("initial",), {}), "initial.orbit", "centre"),
    "burn_from_rest": (_burn_from_rest(), "burn[0].attitude", "v_BN_N is zero"),
    "no_torque": (_no_torque_authority(), "control.thrusters", "cannot produce torque"),
    "radial_burn": (_with(_burn_from_rest(), ("initial", "orbit", "v_BN_N"), [40.0, 0.0, 0.0]),
                    "burn[0].attitude", "parallel"),
    "atol": (_with(coast(), ("simulation", "atol"), 5e-324), "simulation.atol", "1e-30"),
    "rtol": (_with(coast(), ("simulation", "rtol"), 1e-20), "simulation.rtol", "1e-14"),
    "exit_radius": (_with(_burn_from_rest(), ("thruster",), [{
        **_burn_from_rest()["thruster"][0], "exit_radius": 1e308}]), "thruster[0].exit_radius",
        "at most 100"),
    "duration": (_with(coast(), ("simulation", "duration"), 1e12), "simulation.output_interval",
                 "GiB"),
    "mu": (_with(coast(), ("environment", "mu"), 1e308), "environment.mu", "at most 1e+22"),
    "truncation": (_mc(limit=1e-300), "montecarlo.dispersion[0].limit", "rejection"),
    "runs": (_mc(runs=2**62 + 1), "montecarlo.runs", "64-bit"),
    "deep": ('format = 1\nname = "x"\ndescription = ' + "[" * 5000 + "]" * 5000 + "\n",
             "(file)", "nested too deeply"),
    "digits": ('format = 1\nname = "x"\n[simulation]\nduration = ' + "9" * 5000 + "\n",
               "(file)", "4300 digits"),
    "spin": (_with(coast(), ("initial", "attitude"), {"omega_BN_B": [1e21, 0.0, 0.0]}),
             "initial.attitude.omega_BN_B", "would not end"),
    "unknown_key": (_with(coast(), ("simulation", "durration"), 3.0), "simulation.durration",
                    "did you mean 'duration'?"),
}


def test_hostile_files_are_refused_each_with_its_path_and_reason(tmp_path: Path):
    files = []
    for stem, (content, _, _) in CASES.items():
        if isinstance(content, str):
            (tmp_path / f"{stem}.toml").write_text(content, encoding="utf-8")
        else:
            write_scenario(tmp_path, content, f"{stem}.toml")
        files.append(f"{stem}.toml")
    done = propdyn("validate", *files, cwd=tmp_path)
    assert done.returncode == 2
    for word in EXCEPTION_NAMES:
        assert word not in done.stderr, done.stderr
    text = done.stderr
    for stem, (_, path, words) in CASES.items():
        section = text.split(f"{stem}.toml:")[1].split(".toml:")[0]
        assert path in section and words in section, (stem, section)


def test_a_bom_is_read_as_the_file_start(tmp_path: Path):
    text = builtin_path("detumble").read_text(encoding="utf-8")
    (tmp_path / "bom.toml").write_text("\ufeff" + text, encoding="utf-8")
    done = propdyn("validate", "bom.toml", cwd=tmp_path)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("override, words", [
    ("simulation.duration=" + "9" * 5000, "4300 digits"),
    ("description=" + "[" * 5000 + "]" * 5000, "nested too deeply"),
    ("initial.attitude.omega_BN_B=0.1,0,0", "[0.1,0,0]"),
    ("tank[acs_c].mass=3", "did you mean 'acs_b'? (names: acs_a, acs_b)"),
])
def test_hostile_overrides(tmp_path: Path, override: str, words: str):
    done = propdyn("validate", "detumble", "--set", override, cwd=tmp_path)
    assert done.returncode == 2 and words in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr) < 2000  # not echoed whole


def test_a_misspelt_builtin_gets_a_suggestion(tmp_path: Path):
    done = propdyn("validate", "detumbel", cwd=tmp_path)
    assert done.returncode == 2 and "did you mean 'detumble'?" in done.stderr


def test_run_refuses_what_validate_refuses_and_writes_nothing(tmp_path: Path):
    path = write_scenario(tmp_path, _no_torque_authority())
    done = propdyn("run", path, "-q", "-o", "out.h5", cwd=tmp_path)
    assert done.returncode == 2 and "control.thrusters" in done.stderr
    assert not list(tmp_path.glob("*.h5")) and not list(tmp_path.glob(".*.h5"))


def test_what_is_not_a_scenario_file_is_never_read(tmp_path: Path):
    """A device (/dev/zero would be read forever), a FIFO (would block), a folder, a huge
    file: each refused by what it is, exit 2, at once."""
    os.mkfifo(tmp_path / "pipe.toml")
    (tmp_path / "folder.toml").mkdir()
    with open(tmp_path / "huge.toml", "wb") as handle:
        handle.truncate(17 * 2**20)
    for source, words in (("/dev/zero", "a character device"), ("pipe.toml", "a FIFO"),
                          ("folder.toml", "a folder"), ("huge.toml", "17 MiB")):
        for command in ("validate", "run"):
            done = propdyn(command, source, cwd=tmp_path, timeout=60)
            assert done.returncode == 2, (source, done.stderr)
            assert words in done.stderr and "Traceback" not in done.stderr, done.stderr
