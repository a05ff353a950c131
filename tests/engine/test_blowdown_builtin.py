"""The built-in `blowdown-stationkeeping` (issue 16): a monopropellant blow-down system whose
pressure falls from 2.4 MPa to 0.70 MPa over ten along-track burns, the tenth cut when the
tank runs dry."""

from __future__ import annotations

import re

import numpy as np
import pytest

from propdyn.engine.simulate import compile_model, simulate
from propdyn.scenarios.load import load_scenario

pytestmark = pytest.mark.slow  # 16 h of orbit with ten slaved burns


@pytest.fixture(scope="module")
def result():
    r = simulate(compile_model(load_scenario("blowdown-stationkeeping").scenario))
    assert r.status == "complete", r.message
    return r


def test_pressure_falls_from_2_4_to_0_7_mpa_by_boyle(result):
    p, vg = result["tank/hydrazine/pressure"], result["tank/hydrazine/ullage_volume"]
    m = result["tank/hydrazine/mass"]
    V = 4.0 / 3.0 * np.pi * 0.212157**3
    np.testing.assert_allclose(vg, V - m / 1004.0, rtol=1e-12)
    np.testing.assert_allclose(p * vg, 2.4e6 * (V - 28.4 / 1004.0), rtol=1e-12)
    assert p[0] == 2.4e6 and p[-1] == pytest.approx(0.7028e6, rel=1e-3) and m[-1] == 0.0


def test_tank_runs_dry_in_the_last_burn_and_thrust_falls_burn_by_burn(result):
    [empty] = [float(re.match(r"t=(\S+) s", e).group(1)) for e in result.stats.events
               if "empty" in e]
    assert 52311.1 < empty < 52311.1 + 3200.0
    s = result.summary
    dv = [s[f"burn_{i}_delta_v"] for i in range(10)]
    assert all(a > b for a, b in zip(dv[:9], dv[1:9]))  # each full burn gains less
    F = result["thruster/main/thrust"]
    assert F.max() == pytest.approx(4.0, rel=2e-3)  # (sampled 10 s apart as p falls)
    assert F[F > 0.1].min() == pytest.approx(1.3, rel=0.02)  # (a ramp sample aside)
