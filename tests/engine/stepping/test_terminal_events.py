"""Events that end a run, located on the step's interpolant (engine/stepping/events.py):
surface impact (the run ends `complete`, told and in the summary) and a pointed burn whose
velocity vanishes (the run fails there, naming the burn and the time)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from builders import build, free_space
from propdyn.engine.simulate import compile_model, simulate
from propdyn.scenarios.bodies import CENTRAL_BODIES

EARTH = CENTRAL_BODIES["earth"]


def fall_time(r0: float, r: float, mu: float) -> float:
    """Radial free fall from rest at r0 down to r (Kepler's radial orbit, closed form):
    t = sqrt(r0^3 / (2 mu)) (sqrt(x (1 - x)) + acos(sqrt(x))), x = r / r0."""
    x = r / r0
    return math.sqrt(r0 ** 3 / (2.0 * mu)) * (math.sqrt(x * (1.0 - x)) + math.acos(math.sqrt(x)))


def drop(height: float, duration: float, **sim) -> dict:
    doc = free_space(duration, output_interval=duration / 4, **sim)
    doc["environment"] = {"central_body": "earth"}
    doc["initial"]["orbit"] = {"r_BN_N": [EARTH.radius + height, 0.0, 0.0],
                               "v_BN_N": [0.0, 0.0, 0.0]}
    return doc


@pytest.mark.parametrize("integrator, tol", [("dop853", 1e-6), ("rk4", 1e-4)])
def test_a_fall_ends_complete_at_the_surface_at_the_closed_form_instant(integrator, tol):
    h = 10_000.0
    sim = {"step": 0.5} if integrator == "rk4" else {}
    result = simulate(compile_model(build(drop(h, 200.0, integrator=integrator, **sim))))
    t_expected = fall_time(EARTH.radius + h, EARTH.radius, EARTH.mu)  # 45.2 s
    assert result.status == "complete"
    assert abs(result.time[-1] - t_expected) < tol
    assert result.summary["surface_impact_time"] == result.time[-1]
    r = np.linalg.norm(result["hub/r_BN_N"], axis=1)
    assert abs(r[-1] - EARTH.radius) < 1e-6 * EARTH.radius * tol
    assert np.all(r[:-1] > EARTH.radius)
    assert np.all(np.diff(result.time) > 0)
    [told] = [e for e in result.stats.events if "surface impact" in e]
    assert told.startswith(f"t={result.time[-1]:.9g} s: ")
    assert all(math.isfinite(v) for v in result.summary.values())  # a radial fall: no i
    assert "final_i_deg" not in result.summary and "final_a" in result.summary


def test_the_closed_loop_ends_at_the_same_instant():
    doc = drop(10_000.0, 200.0)
    doc["control"] = {"period": 0.5, "K": 5.0, "P": 50.0, "reference": "inertial"}
    result = simulate(compile_model(build(doc)))
    t_expected = fall_time(EARTH.radius + 10_000.0, EARTH.radius, EARTH.mu)
    assert result.status == "complete" and abs(result.time[-1] - t_expected) < 1e-6
    assert result.summary["surface_impact_time"] == result.time[-1]
    assert result.summary["control_ticks"] == math.ceil(result.time[-1] / 0.5)
    assert np.linalg.norm(result["hub/r_BN_N"][-1]) == pytest.approx(EARTH.radius, abs=1e-3)
    assert result["control/sigma_BR"].shape == (len(result.time), 3)


def kepler_time(a: float, e: float, mu: float, nu0: float, nu1: float) -> float:
    """Time of flight from true anomaly nu0 to nu1 (nu1 > nu0, one revolution at most)."""
    def mean(nu):
        E = 2.0 * math.atan2(math.sqrt(1 - e) * math.sin(nu / 2),
                             math.sqrt(1 + e) * math.cos(nu / 2))
        return E - e * math.sin(E)
    dM = (mean(nu1) - mean(nu0)) % (2 * math.pi)
    return dM / math.sqrt(mu / a ** 3)


@pytest.mark.parametrize("depth", [50_000.0, 1.0])
def test_an_orbit_whose_periapsis_is_below_the_surface_ends_at_its_crossing(depth):
    """From apoapsis (elements, accepted: the start is above the surface) down to the surface
    on the conic: Kepler's equation gives the instant. 1 m deep, the trajectory stays below
    for ~1 s only, inside one step: found by the minimum of |r| within the step."""
    rp, ra = EARTH.radius - depth, EARTH.radius + 400_000.0
    a, e = 0.5 * (rp + ra), (ra - rp) / (ra + rp)
    doc = free_space(6000.0, output_interval=600.0)
    doc["environment"] = {"central_body": "earth"}
    doc["initial"]["orbit"] = {"a": a, "e": e, "i_deg": 20.0, "raan_deg": 10.0,
                               "argp_deg": 30.0, "nu_deg": 180.0}
    result = simulate(compile_model(build(doc)))
    p = a * (1 - e * e)
    nu_hit = 2 * math.pi - math.acos((p / EARTH.radius - 1) / e)  # descending, before periapsis
    t_expected = kepler_time(a, e, EARTH.mu, math.pi, nu_hit)
    assert result.status == "complete"
    assert result.time[-1] == pytest.approx(t_expected, abs=1e-4)
    assert np.linalg.norm(result["hub/r_BN_N"][-1]) == pytest.approx(EARTH.radius, abs=1e-3)


def test_allow_below_surface_passes_through_and_accepts_a_start_inside():
    doc = drop(10_000.0, 60.0)
    doc["environment"]["allow_below_surface"] = True
    result = simulate(compile_model(build(doc)))
    r = np.linalg.norm(result["hub/r_BN_N"], axis=1)
    assert result.status == "complete" and result.time[-1] == 60.0 and r[-1] < EARTH.radius
    assert "surface_impact_time" not in result.summary
    doc["initial"]["orbit"]["r_BN_N"] = [EARTH.radius - 10.0, 0.0, 0.0]
    build(doc)  # accepted
    del doc["environment"]["allow_below_surface"]
    with pytest.raises(Exception, match="inside the body"):
        build(doc)


def ascent(v_tangential: float) -> dict:
    """Almost straight up from 100 km with a burn pointed along the velocity, too weak to
    hold against gravity: at the apex the velocity vanishes (its tangential part is
    1e-6 m/s, so r x v is not zero and the scenario is valid)."""
    doc = free_space(30.0, output_interval=1.0)
    doc["environment"] = {"central_body": "earth"}
    doc["hub"]["r_BcB_B"] = [0.0, 0.0, 0.0]
    doc["initial"]["orbit"] = {"r_BN_N": [EARTH.radius + 1e5, 0.0, 0.0],
                               "v_BN_N": [100.0, v_tangential, 0.0]}
    doc["tank"] = [{"name": "t", "model": "constant_density", "mass": 20.0,
                    "r_TB_B": [0.0, 0.0, 0.0], "density": 1000.0}]
    doc["thruster"] = [{"name": "main", "r_NB_B": [0.0, 0.0, -0.5], "exhaust_B": [0, 0, -1.0],
                        "thrust": 50.0, "isp": 200.0, "exit_radius": 0.01, "feed": {"t": 1.0}}]
    doc["burn"] = [{"thruster": "main", "start": 0.0, "duration": 30.0, "attitude": "velocity"}]
    return doc


@pytest.mark.parametrize("integrator", ["dop853", "rk4"])
def test_a_burn_along_a_vanishing_velocity_fails_there_naming_it(integrator):
    from scipy.integrate import solve_ivp

    from propdyn.engine.effectors.pointing import VELOCITY_FLOOR
    from propdyn.engine.formulas import G0

    doc = ascent(1e-6)
    if integrator == "rk4":
        doc["simulation"].update(integrator="rk4", step=0.01)
    result = simulate(compile_model(build(doc)))
    assert result.status == "failed"
    prefix = "burn 0 (thruster 'main') points along the velocity, which vanishes at t = "
    assert prefix in result.message, result.message
    t_fail = float(result.message.split(prefix)[1].split()[0])
    # independent: the radial motion (thrust along +r while rising), mass by Tsiolkovsky
    m0, F, mdot = 520.0, 50.0, 50.0 / (200.0 * G0)
    def radial(t, y):
        return [y[1], -EARTH.mu / y[0] ** 2 + F / (m0 - mdot * t)]
    floor = lambda t, y: y[1] - VELOCITY_FLOOR  # noqa: E731
    floor.terminal, floor.direction = True, -1
    ref = solve_ivp(radial, (0.0, 30.0), [EARTH.radius + 1e5, 100.0], events=floor,
                    rtol=1e-12, atol=1e-9)
    t_ref = float(ref.t_events[0][0])
    assert 10.0 < t_ref < 12.0
    assert abs(t_fail - t_ref) < (1e-6 if integrator == "dop853" else 1e-5)
    assert len(result.time) and result.time[-1] < t_fail


@pytest.mark.parametrize("control", [False, True])
def test_scipys_rk45_ends_at_the_surface_too(control):
    doc = drop(10_000.0, 200.0, integrator="rk45", rtol=1e-10)
    if control:
        doc["control"] = {"period": 1.0, "K": 5.0, "P": 50.0, "reference": "inertial"}
    result = simulate(compile_model(build(doc)))
    t_expected = fall_time(EARTH.radius + 10_000.0, EARTH.radius, EARTH.mu)
    # RK45 at rtol 1e-10 of |r| = 6.4e6 m: 0.6 mm a step, 1e-4 s at 443 m/s is 4 cm
    assert result.status == "complete" and abs(result.time[-1] - t_expected) < 1e-4
    assert result.summary["surface_impact_time"] == result.time[-1]


DROP_TOML = """format = 1
name = "drop"
description = "10 km above the Earth, at rest"
[simulation]
duration = 100.0
output_interval = 10.0
[environment]
central_body = "earth"
[initial.orbit]
r_BN_N = [{r}, 0.0, 0.0]
v_BN_N = [0.0, 0.0, 0.0]
[hub]
mass = 500.0
inertia_Bc_B = [[300.0, 0.0, 0.0], [0.0, 250.0, 0.0], [0.0, 0.0, 200.0]]
"""


def test_the_command_line_run_ends_complete_at_the_surface_and_refuses_a_start_below(tmp_path):
    from console import propdyn

    from propdyn.results.hdf5 import read_result

    (tmp_path / "drop.toml").write_text(DROP_TOML.format(r=EARTH.radius + 10_000.0))
    done = propdyn("run", "drop.toml", "-o", "drop.h5", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "surface impact" in done.stdout
    stored = read_result(tmp_path / "drop.h5")
    t_expected = fall_time(EARTH.radius + 10_000.0, EARTH.radius, EARTH.mu)
    assert stored.status == "complete" and abs(stored.time[-1] - t_expected) < 1e-6
    assert stored.summary["surface_impact_time"] == stored.time[-1]

    (tmp_path / "below.toml").write_text(DROP_TOML.format(r=EARTH.radius - 10.0))
    done = propdyn("validate", "below.toml", cwd=tmp_path)
    assert done.returncode == 2
    assert "initial.orbit.r_BN_N" in done.stderr + done.stdout
    assert "inside the body" in done.stderr + done.stdout and "Traceback" not in done.stderr
    allowed = DROP_TOML.format(r=EARTH.radius - 10.0).replace(
        'central_body = "earth"', 'central_body = "earth"\nallow_below_surface = true')
    (tmp_path / "allowed.toml").write_text(allowed)
    assert propdyn("validate", "allowed.toml", cwd=tmp_path).returncode == 0


def test_the_command_line_run_of_the_ascent_fails_naming_the_burn(tmp_path):
    from console import propdyn

    from propdyn.results.hdf5 import read_result
    from propdyn.scenarios.toml_writer import dump_toml

    (tmp_path / "ascent.toml").write_text(dump_toml(ascent(1e-6)))
    done = propdyn("run", "ascent.toml", "-o", "ascent.h5", cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    words = "burn 0 (thruster 'main') points along the velocity, which vanishes at t = "
    assert words in done.stdout + done.stderr and "Traceback" not in done.stderr
    stored = read_result(tmp_path / "ascent.h5", allow_failed=True)
    assert stored.status == "failed" and words in stored.message and len(stored.time) > 5


def coast_up(period: float) -> tuple[dict, float]:
    """Almost straight up from 100 km at 100 m/s, coasting, under a [control] law following
    the velocity (ideal torque); the control period puts tick 50 at the apex found by an
    independent radial integration (solve_ivp), where |v_BN_N| is far below the floor."""
    doc = free_space(30.0, output_interval=1.0)
    doc["environment"] = {"central_body": "earth"}
    doc["initial"]["orbit"] = {"r_BN_N": [EARTH.radius + 1e5, 0.0, 0.0],
                               "v_BN_N": [100.0, 1e-6, 0.0]}
    doc["control"] = {"period": period, "K": 5.0, "P": 50.0, "reference": "velocity"}
    return doc


def radial_apex() -> float:
    """The apex of the radial coast: r'' = -mu / r^2 from r0 = R + 100 km, r' = 100 m/s
    (the 1e-6 m/s tangential part changes it by ~1e-15 s)."""
    from scipy.integrate import solve_ivp

    apex = lambda t, y: y[1]  # noqa: E731
    apex.terminal, apex.direction = True, -1
    ref = solve_ivp(lambda t, y: [y[1], -EARTH.mu / y[0] ** 2], (0.0, 30.0),
                    [EARTH.radius + 1e5, 100.0], events=apex, rtol=1e-12, atol=1e-9)
    return float(ref.t_events[0][0])


@pytest.mark.parametrize("integrator", ["dop853", "rk4", "rk45"])
def test_a_control_law_following_a_vanishing_velocity_fails_at_that_tick(integrator):
    from propdyn.engine.effectors.pointing import VELOCITY_FLOOR

    t_apex = radial_apex()
    assert 10.0 < t_apex < 11.0
    period = t_apex / 50.0
    doc = coast_up(period)
    if integrator != "dop853":
        doc["simulation"].update(integrator=integrator, rtol=1e-10, atol=1e-10)
    if integrator == "rk4":
        doc["simulation"]["step"] = period / 20.0
    result = simulate(compile_model(build(doc)))
    assert result.status == "failed"
    prefix = ('the [control] reference "velocity" follows the velocity, which vanishes at '
              "t = ")
    assert prefix in result.message, result.message
    assert "relative to the central body" in result.message
    t_fail = float(result.message.split(prefix)[1].split()[0])
    # at tick 50 (to the 9 printed digits), not before: |v| was g * period = 2 m/s at 49
    assert abs(t_fail - 50 * period) < 1e-7 and abs(t_fail - t_apex) < 1e-7
    assert VELOCITY_FLOOR / 9.6 > 1e-5  # |v| ~ g |t_tick - t_apex| << the floor at tick 50
    assert len(result.time) > 5 and result.time[-1] < t_fail
    # a tick 20 ms past the apex sees |v| ~ 0.2 m/s (the velocity reversed): defined there
    late = coast_up(t_apex / 50.0 * 1.002)
    late["simulation"]["duration"] = 12.0
    assert simulate(compile_model(build(late))).status == "complete"


def test_a_burn_pointed_along_the_velocity_under_control_fails_at_the_tick_naming_it():
    """Under [control] the burn's velocity frame is the tick's reference: a tick where
    |v_BN_N| is at the floor ends the run naming the burn (compiled tick, unit level)."""
    from propdyn.engine.gnc import compiled_tick as ct

    doc = ascent(1e-6)
    doc["control"] = {"period": 0.5, "K": 5.0, "P": 50.0, "reference": "inertial"}
    model = compile_model(build(doc))
    law, pts, busy, st = ct.from_spec(model.flight_software)
    r, a, sigma, omega = (np.array([EARTH.radius + 1e5, 0.0, 0.0]), np.array([-9.5, 0, 0]),
                          np.zeros(3), np.zeros(3))
    slow, fast = np.array([5e-4, 1e-6, 0.0]), np.array([2e-3, 1e-6, 0.0])
    assert ct.tick(1.0, r, slow, a, sigma, omega, law, pts, busy, st) == ct.TICK_UNDEFINED
    assert st.counts[ct.N_TICKS] == 0  # nothing commanded, not counted
    assert ct.tick(1.0, r, fast, a, sigma, omega, law, pts, busy, st) == ct.TICK_CONTROL
    # after the burn the [control] reference (inertial) needs no velocity
    assert ct.tick(31.0, r, slow, a, sigma, omega, law, pts, busy, st) == ct.TICK_CONTROL


def test_the_command_line_run_of_the_controlled_coast_fails_at_the_apex(tmp_path):
    from console import propdyn

    from propdyn.results.hdf5 import read_result
    from propdyn.scenarios.toml_writer import dump_toml

    (tmp_path / "up.toml").write_text(dump_toml(coast_up(radial_apex() / 50.0)))
    done = propdyn("run", "up.toml", "-o", "up.h5", cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    words = 'the [control] reference "velocity" follows the velocity, which vanishes at t = '
    assert words in done.stdout + done.stderr and "Traceback" not in done.stderr
    stored = read_result(tmp_path / "up.h5", allow_failed=True)
    assert stored.status == "failed" and words in stored.message and len(stored.time) > 5
