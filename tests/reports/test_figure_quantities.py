"""The quantities the figures draw, against analytic cases: spin-axis and nutation angles of
a torque-free axisymmetric body, osculating elements of a Keplerian orbit, burn intervals
and events, and the report's pages (one size, the summary's units and events)."""

from __future__ import annotations

import re

import numpy as np
from scipy.spatial.transform import Rotation

from propdyn.engine.orbits import Elements, elements_to_rv
from propdyn.engine.output import MemorySink, RunStats, SeriesSpec
from propdyn.reports import figures
from propdyn.reports.document import PDF_NAME, write_report


def run_of(series: dict[str, np.ndarray], time: np.ndarray, summary=None, events=(),
           scenario=None) -> figures.Run:
    layout = {name: SeriesSpec(values.shape[1:], "") for name, values in series.items()}
    sink = MemorySink()
    sink.begin(layout)
    sink.append(time, series)
    sink.finish(RunStats(events=list(events)), summary or {})
    return figures.Run(sink.result, scenario=scenario or {"name": "case"})


def torque_free_axisymmetric(time, spin=2.0, transverse=0.1, I_t=10.0, I_a=4.0):
    """Euler's equations' closed form: omega_t turns in B at (I_a - I_t)/I_t * spin, the
    angular momentum H is fixed in N; the body axis b3 cones about H at the nutation angle
    atan(I_t omega_t / (I_a spin))."""
    lam = (I_a - I_t) / I_t * spin
    omega = np.column_stack([transverse * np.cos(lam * time), transverse * np.sin(lam * time),
                             np.full_like(time, spin)])
    inertia = np.repeat(np.diag([I_t, I_t, I_a])[None], len(time), axis=0)
    # attitude: integrate d(R)/dt = R [omega~] exactly enough with many small rotations
    rotations, current = [], Rotation.identity()
    for k, t in enumerate(time):
        if k:
            dt = t - time[k - 1]
            mid = 0.5 * (omega[k] + omega[k - 1])
            current = current * Rotation.from_rotvec(mid * dt)
        rotations.append(current)
    sigma = Rotation.concatenate(rotations).as_mrp()  # B relative to N
    return omega, inertia, sigma, np.degrees(np.arctan(I_t * transverse / (I_a * spin)))


def test_nutation_and_cone_of_a_torque_free_axisymmetric_body():
    time = np.linspace(0.0, 20.0, 20001)
    omega, inertia, sigma, nutation = torque_free_axisymmetric(time)
    run = run_of({"hub/omega_BN_B": omega, "hub/inertia_C_B": inertia, "hub/sigma_BN": sigma},
                 time)
    axis, cone, nut = figures.spin_axis_angles(run)
    assert axis == 2
    np.testing.assert_allclose(nut, nutation, atol=1e-9)  # constant without torque
    # b3 stays on a cone of half-angle `nutation` about H: its angle from b3(0) spans 0..2x
    assert abs(cone.max() - 2 * nutation) < 0.01 and cone[0] == 0.0


def test_osculating_elements_of_a_keplerian_orbit():
    mu = 3.986004418e14
    truth = Elements(a=2.4e7, e=0.7, i=np.radians(28.5), raan=np.radians(40.0),
                     argp=np.radians(350.0), nu=0.0)
    r, v = zip(*(elements_to_rv(Elements(truth.a, truth.e, truth.i, truth.raan, truth.argp, nu),
                                mu) for nu in np.linspace(0, 6, 50)))
    elements = figures.osculating_elements(np.array(r), np.array(v), mu)
    np.testing.assert_allclose(elements["a"], truth.a / 1000.0, rtol=1e-9)
    np.testing.assert_allclose(elements["e"], truth.e, rtol=1e-9)
    np.testing.assert_allclose(elements["i"], 28.5, rtol=1e-9)
    np.testing.assert_allclose(elements["raan"], 40.0, rtol=1e-9)
    assert np.ptp(elements["argp"]) < 1e-6  # unwrapped: no jump at 360 deg
    circular = figures.osculating_elements(np.array([[7e6, 0, 0]]), np.array([[0, 7546.05, 0]]),
                                           mu)
    assert np.isnan(circular["raan"][0])  # equatorial: no node to draw


def test_burns_from_main_thrust_and_tank_empty_events_from_tank_masses():
    time = np.arange(0.0, 100.0, 1.0)
    main = np.where((time >= 10) & (time <= 40), 500.0, 0.0)
    acs = np.where(time % 7 == 0, 1.0, 0.0)
    tank = np.clip(30.0 - time, 0.0, None)
    run = run_of({"thruster/main/thrust": main, "thruster/acs1/thrust": acs,
                  "tank/t1/mass": tank}, time,
                 scenario={"name": "c", "control": {"thrusters": ["acs1"]}})
    assert run.burns == [(10.0, 40.0)]  # the attitude thruster's pulses are not burns
    assert run.events == [(30.0, "tank 't1' empty")]
    recorded = run_of({"tank/t1/mass": tank}, time, events=["t=29.5 s: tank 't1' empty"])
    assert recorded.events == [(29.5, "tank 't1' empty")]  # the result's own record wins


def test_report_pages_have_one_size_and_the_summary_has_units_and_events(tmp_path):
    time = np.linspace(0.0, 100.0, 201)
    tank = np.clip(30.0 - time, 0.0, None)
    run = run_of({"hub/mass": 100 + tank, "tank/t1/mass": tank,
                  "hub/omega_BN_B": np.zeros((201, 3)), "hub/sigma_BN": np.zeros((201, 3)),
                  "thruster/main/thrust": np.where(time < 30, 10.0, 0.0)}, time,
                 summary={"final_mass": 100.0, "propellant_used": 30.0, "tanks_empty": 1.0,
                          "burn_0_delta_v": 12.5})
    write_report(run.result, tmp_path, scenario_toml='name = "case"\n')
    pdf = (tmp_path / PDF_NAME).read_bytes()
    boxes = set(re.findall(rb"/MediaBox\s*\[([^\]]*)\]", pdf))
    assert len(boxes) == 1
    summary = figures.Run(run.result)
    from propdyn.reports.document import event_lines, key_figure_rows
    rows = dict(key_figure_rows(summary.result))
    assert rows["  final_mass"] == "100 kg" and rows["  burn_0_delta_v"] == "12.5 m/s"
    assert rows["  tanks_empty"] == "1"  # a count, as an integer
    assert any("tank 't1' empty" in line and "30" in line for line in event_lines(summary))


class _Series:
    """A stand-in run: a time axis and one stored series."""

    def __init__(self, time, values):
        self.time, self._values = np.asarray(time, float), np.asarray(values, float)

    def __getitem__(self, key):
        return self._values


def test_active_window_zooms_only_on_a_short_active_span():
    t = np.linspace(0.0, 20000.0, 20001)
    torque = np.zeros((len(t), 3))
    torque[(t > 400) & (t < 700), 0] = np.sin(t[(t > 400) & (t < 700)])  # 1.5 % of the run
    start, end = figures.active_window([_Series(t, torque)], "control/torque_B")
    assert 380 <= start < 401 and 699 < end <= 720  # the span, padded by 5 %
    busy = np.ones((len(t), 3))
    busy[t > 12000] = 0.0  # acting over 60 % of the run: the whole run tells it
    assert figures.active_window([_Series(t, busy)], "control/torque_B") is None
    assert figures.active_window([_Series(t, np.zeros((len(t), 3)))], "control/torque_B") is None
    below = torque.copy()
    below[t > 15000, 1] = 1e-4 * np.abs(torque).max()  # under ACTIVE_FRACTION: not acting
    assert figures.active_window([_Series(t, below)], "control/torque_B") == (start, end)


def test_an_event_name_stays_inside_the_top_panel_of_a_stack():
    """A long event name along its line in the top panel of a three-panel stack: wrapped into
    lines side by side, it ends above the panel's foot (written in one line it ran under the
    next panel, which hid it: detumble's mass page)."""
    time = np.linspace(0.0, 300.0, 301)
    name = "controller saturated (thrust), 4 ticks, until t=1 s, and a longer tail"
    run = run_of({"hub/mass": 830.0 - 0.1 * time / 300.0}, time,
                 events=[f"t=0.5 s: {name}"])
    page = figures.Page([run], "a stack")
    panels = page.subplots(3, 1, sharex=True)
    for axes in panels:
        axes.plot(page.t(run), run.result["hub/mass"])
    page.finish_stack(panels)
    renderer = page.figure.canvas.get_renderer()
    [label] = panels[0].texts
    assert label.get_text().replace("\n", " ") == name  # every word kept
    assert "\n" in label.get_text()
    box, top = label.get_window_extent(renderer), panels[0].get_window_extent(renderer)
    assert top.y0 < box.y0 and box.y1 <= top.y1 + 1.0
