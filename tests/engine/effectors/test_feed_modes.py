"""Feed modes (issue 16): parallel tanks of one propellant vs a bipropellant mixture ratio."""

from __future__ import annotations

import re

import numpy as np
import pytest

from propdyn.engine.formulas import G0
from propdyn.scenarios.errors import ScenarioError
from propdyn.scenarios.load import scenario_from_data
from tests.engine.builders import free_space, run

THRUST, ISP = 200.0, 300.0
Q = THRUST / (ISP * G0)


def biprop(mode: str) -> dict:
    """Oxidiser 0.62, fuel 0.38 of the flow; the fuel tank holds too little: it runs dry
    first, at 2 kg / (0.38 Q)."""
    doc = free_space(120.0, output_interval=1.0)
    doc["tank"] = [
        {"name": "ox", "model": "constant_density", "mass": 20.0, "r_TB_B": [0.0, 0.3, 0.0],
         "density": 1440.0},
        {"name": "fuel", "model": "constant_density", "mass": 2.0, "r_TB_B": [0.0, -0.3, 0.0],
         "density": 880.0},
    ]
    doc["thruster"] = [{"name": "engine", "r_NB_B": [0.0, 0.0, -1.0], "exhaust_B": [0, 0, -1],
                        "thrust": THRUST, "isp": ISP, "exit_radius": 0.05,
                        "feed": {"ox": 0.62, "fuel": 0.38}, "feed_mode": mode}]
    doc["burn"] = [{"thruster": "engine", "start": 1.0, "duration": 110.0}]
    return doc


def event_time(r, words: str) -> float:
    [t] = [float(re.match(r"t=(\S+) s", e).group(1)) for e in r.stats.events if words in e]
    return t


def test_mixture_thruster_stops_when_its_fuel_runs_dry():
    r = run(biprop("mixture"))
    t_dry = 1.0 + 2.0 / (0.38 * Q)
    assert event_time(r, "tank 'fuel' empty") == pytest.approx(t_dry, rel=5e-9)
    assert event_time(r, "thruster 'engine' stopped") == pytest.approx(t_dry, rel=5e-9)
    after = r.time > t_dry
    assert after.sum() > 20
    assert np.all(r["thruster/engine/thrust"][after] == 0.0)
    ox = r["tank/ox/mass"]
    np.testing.assert_allclose(ox[after], 20.0 - 0.62 * Q * (t_dry - 1.0), rtol=1e-12)


def test_parallel_tanks_fire_on_at_their_share():
    r = run(biprop("parallel"))
    t_dry = 1.0 + 2.0 / (0.38 * Q)
    assert not any("stopped" in e for e in r.stats.events)
    late = (r.time > t_dry + 1.0) & (r.time < 110.0)
    assert late.sum() > 20
    np.testing.assert_allclose(r["thruster/engine/thrust"][late], 0.62 * THRUST, rtol=1e-12)


def test_a_mixture_needs_two_tanks():
    doc = biprop("mixture")
    doc["thruster"][0]["feed"] = {"ox": 1.0}
    with pytest.raises(ScenarioError) as info:
        scenario_from_data(doc)
    assert any(p.path == "thruster[0].feed" and "at least two tanks" in p.reason
               for p in info.value.problems)
