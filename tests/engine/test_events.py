"""A run that ends during a burn, and the events a run records (issue 13, part 3).

Events are stored in the result's root attribute `events` (RunStats.events), one string per
event in time order, `t=<time> s: <what>` (docs/results.md); counted ones are summary keys
(`pendulum_frame_switches`, `control_saturated_ticks`); `segments` counts the pieces
integrated between discontinuities.
"""

from __future__ import annotations

import re
import tomllib

import numpy as np
import pytest

from builders import build, free_space
from console import propdyn
from propdyn.engine.model import G0
from propdyn.engine.simulate import compile_model, simulate
from propdyn.results.hdf5 import read_result
from propdyn.scenarios.load import builtin_path, scenario_from_data

EVENT = re.compile(r"^t=(\S+) s: (.*)$")


def run(doc):
    r = simulate(compile_model(build(doc)))
    assert r.status == "complete", r.message
    return r


def parsed(events):
    out = []
    for e in events:
        m = EVENT.match(e)
        assert m, e
        out.append((float(m.group(1)), m.group(2)))
    assert [t for t, _ in out] == sorted(t for t, _ in out)  # time order
    return out


OUTLASTING = """
format = 1
name = "cut"
description = "a burn outlasting the run (issue 13's numbers), a second one after its end"
[simulation]
duration = 2504.5
output_interval = 0.25
integrator = "dop853"
[environment]
central_body = "none"
[initial.attitude]
sigma_BN = [0.0, 0.0, 0.0]
omega_BN_B = [0.0, 0.0, 0.0]
[hub]
mass = 500.0
r_BcB_B = [0.0, 0.0, 0.0]
inertia_Bc_B = [[300.0, 0.0, 0.0], [0.0, 250.0, 0.0], [0.0, 0.0, 200.0]]
[[tank]]
name = "t"
model = "constant_volume"
mass = 300.0
r_TB_B = [0.0, 0.0, 0.0]
radius = 0.5
[[thruster]]
name = "main"
r_NB_B = [0.0, 0.0, -1.0]
exhaust_B = [0.0, 0.0, -1.0]
thrust = 400.0
isp = 300.0
exit_radius = 0.05
feed = { t = 1.0 }
[[burn]]
thruster = "main"
start = 2503.75
duration = 423.7
[[burn]]
thruster = "main"
start = 3000.0
duration = 10.0
"""


def outlasting_burn() -> dict:
    return tomllib.loads(OUTLASTING)


def test_a_burn_outlasting_the_run_is_cut_at_its_end():
    r = run(outlasting_burn())
    flow = 400.0 / (300.0 * G0)
    s = r.summary
    assert r.time[-1] == 2504.5
    assert r["thruster/main/thrust"][-1] == pytest.approx(400.0, rel=1e-14)  # still firing
    assert s["burn_0_cut_at_end"] == 1.0
    assert s["burn_0_propellant"] == pytest.approx(0.75 * flow, rel=1e-12)
    assert s["propellant_used"] == pytest.approx(0.75 * flow, rel=1e-12)
    assert "burn_1_delta_v" not in s
    events = parsed(r.stats.events)
    assert events == [(2503.75, "burn 0 (thruster 'main') start, throttle 1"),
                      (2504.5, "burn 0 (thruster 'main') cut at the end of the run: 0.75 s of "
                               "423.7 s fired"),
                      (2504.5, "burn 1 (thruster 'main') not fired: it starts at 3000 s, after "
                               "the end of the run")]


def test_the_console_says_it_once_and_the_file_keeps_it(tmp_path):
    (tmp_path / "cut.toml").write_text(OUTLASTING)
    done = propdyn("run", "cut.toml", "-o", "cut.h5", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("cut at the end of the run") == 1
    assert "t=2503.75 s: burn 0 (thruster 'main') start" in done.stdout
    stored = read_result(tmp_path / "cut.h5")
    assert sum("cut at the end of the run" in e for e in stored.stats.events) == 1
    assert stored.summary["burn_0_cut_at_end"] == 1.0


def test_burns_valves_and_tank_empty_are_told_at_their_times():
    doc = free_space(30.0, output_interval=0.5)
    doc["tank"] = [{"name": "small", "model": "constant_volume", "mass": 2.0,
                    "r_TB_B": [0.0, 0.0, 0.5], "radius": 0.2},
                   {"name": "big", "model": "constant_volume", "mass": 50.0,
                    "r_TB_B": [0.0, 0.0, -0.5], "radius": 0.4}]
    doc["thruster"] = [
        {"name": "m", "r_NB_B": [0, 0, -1], "exhaust_B": [0, 0, -1], "thrust": 500.0,
         "isp": 250.0, "exit_radius": 0.05, "feed": {"small": 1.0}},
        {"name": "r", "r_NB_B": [0, 0, -1], "exhaust_B": [0, 0, -1], "thrust": 100.0,
         "isp": 250.0, "exit_radius": 0.05, "model": "ramping", "ramp_time": 0.5,
         "feed": {"big": 1.0}}]
    doc["burn"] = [{"thruster": "m", "start": 1.0, "duration": 25.0},
                   {"thruster": "r", "start": 3.0, "duration": 10.0, "throttle": 0.5}]
    doc["valve"] = [{"time": 20.0, "thruster": "m", "feed": {"big": 1.0}}]
    r = run(doc)
    t_empty = 1.0 + 2.0 / (500.0 / (250.0 * G0))  # the small tank alone feeds m
    events = parsed(r.stats.events)
    texts = [e for _, e in events]
    assert texts == ["burn 0 (thruster 'm') start, throttle 1",
                     "burn 1 (thruster 'r') start, throttle 0.5",
                     "tank 'small' empty",
                     "burn 1 (thruster 'r') stop",
                     "valve switch: thruster 'm' fed by big 1",
                     "burn 0 (thruster 'm') stop"]
    times = [t for t, _ in events]
    assert times[0] == 1.0 and times[1] == 3.0
    assert times[2] == pytest.approx(t_empty, rel=1e-9)
    assert times[3] == 13.5  # the ramp-down ends ramp_time after the valve closes
    assert times[4] == 20.0 and times[5] == 26.0
    # the story the series tell: empty at t_empty, m fires again from the big tank after 20 s
    small = r["tank/small/mass"]
    assert np.all(small[r.time > t_empty + 1e-9] == 0.0) and small[r.time < t_empty][-1] > 0.0
    thrust_m = r["thruster/m/thrust"]
    assert np.all(thrust_m[(r.time > t_empty + 0.1) & (r.time < 20.0)] == 0.0)
    assert np.all(thrust_m[(r.time > 20.0) & (r.time < 26.0)] == 500.0)
    # segments: the pieces between 0, 1, 3, 3.5, t_empty, 13, 13.5, 20, 26, 30
    assert r.stats.segments == 9


def test_controller_saturation_is_one_event_per_spell():
    """An ideal-torque de-tumble with a torque limit: saturated from the first tick until
    the rates are down. Independent: the held torque series hits the limit exactly on the
    ticks counted, and the spell starts and ends where the series says."""
    period, limit = 0.5, 2.0
    doc = free_space(60.0, output_interval=period, rtol=1e-11, atol=1e-13)
    doc["initial"]["attitude"] = {"sigma_BN": [0.3, -0.4, 0.5], "omega_BN_B": [0.2, -0.3, 0.25]}
    doc["control"] = {"period": period, "K": 30.0, "P": 120.0, "reference": "inertial",
                      "max_torque": limit}
    r = run(doc)
    ticks = np.isclose(r.time / period, np.round(r.time / period)) & (r.time < 60.0)
    u = r["control/torque_B"][ticks]
    at_limit = np.isclose(np.max(np.abs(u), axis=1), limit, rtol=1e-12)
    n = int(at_limit.sum())
    assert n >= 3 and not at_limit[-1]
    assert r.summary["control_saturated_ticks"] == n
    t_ticks = r.time[ticks]
    spells = [e for e in parsed(r.stats.events) if "saturated" in e[1]]
    edges = np.flatnonzero(np.diff(at_limit.astype(int)))
    starts = [t_ticks[0]] if at_limit[0] else []
    starts += [t_ticks[i + 1] for i in edges if not at_limit[i]]
    assert [t for t, _ in spells] == starts
    first_free = t_ticks[np.flatnonzero(~at_limit & (t_ticks > starts[0]))[0]]
    assert f"until t={first_free:.9g} s" in spells[0][1]
    assert "max_torque" in spells[0][1]


def test_builtin_files_still_load():
    """The schema's burn check only changed for burns past the end."""
    data = tomllib.loads(builtin_path("leo-to-geo").read_text())
    data["simulation"]["duration"] = 500.0  # burn 1 ends at 424.7 s; burn 2 would be later
    scenario_from_data(data, "leo-to-geo (short)")
