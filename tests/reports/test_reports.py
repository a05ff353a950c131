"""Figures and the report document, from synthetic runs built with MemorySink."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from propdyn.engine.output import MemorySink, RunStats, SeriesSpec
from propdyn.reports import figures
from propdyn.reports.document import PDF_NAME, write_report
from propdyn.results.hdf5 import HDF5Sink, read_result

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SCENARIO = """format = 1
name = "synthetic-rocket"
description = "Axisymmetric spinning body in orbit with two tanks, one pendulum and control"
[simulation]
duration = 600.0
integrator = "dop853"
mass_model = "full"
"""
SUMMARY = {"final_mass": 95.0, "propellant_used": 5.0, "rel_energy_error": 3e-13,
           "rel_angular_momentum_error": -2e-12}
STATS = RunStats(rhs_evaluations=13000, steps=1000, rejected_steps=4, wall_seconds=1.5)


def full_layout() -> dict[str, SeriesSpec]:
    vector = {"hub/r_BN_N": "m", "hub/v_BN_N": "m/s", "hub/sigma_BN": "", "hub/omega_BN_B":
              "rad/s", "hub/r_CN_N": "m", "hub/v_CN_N": "m/s", "hub/r_CB_B": "m",
              "tank/main/r_TcB_B": "m", "tank/aux/r_TcB_B": "m", "pendulum/p1/l_B": "m",
              "control/sigma_BR": "", "control/omega_BR_B": "rad/s", "control/torque_B": "N m",
              "conserved/orbital_angular_momentum_N": "kg m^2/s",
              "conserved/rotational_angular_momentum_C_N": "kg m^2/s",
              "conserved/linear_momentum_N": "kg m/s", "conserved/angular_momentum_N":
              "kg m^2/s", "exhaust/linear_momentum_N": "kg m/s",
              "exhaust/angular_momentum_N": "kg m^2/s"}
    scalar = {"hub/mass": "kg", "tank/main/mass": "kg", "tank/main/mass_rate": "kg/s",
              "tank/aux/mass": "kg", "tank/aux/mass_rate": "kg/s", "thruster/main/thrust": "N",
              "thruster/main/mass_rate": "kg/s", "thruster/acs/thrust": "N",
              "thruster/acs/mass_rate": "kg/s", "pendulum/p1/phi": "rad",
              "pendulum/p1/theta": "rad", "pendulum/p1/phi_dot": "rad/s",
              "pendulum/p1/theta_dot": "rad/s", "conserved/orbital_energy": "J",
              "conserved/rotational_energy": "J"}
    layout = {name: SeriesSpec((3,), units) for name, units in vector.items()}
    layout |= {name: SeriesSpec((), units) for name, units in scalar.items()}
    layout["hub/inertia_C_B"] = SeriesSpec((3, 3), "kg m^2")
    return layout


def samples(time: np.ndarray, layout) -> dict[str, np.ndarray]:
    """Plausible shapes: a circular orbit, a coning spin, draining tanks, a decaying slosh."""
    n, w = len(time), 2 * np.pi / 5400.0
    data = {name: np.zeros((n, *spec.shape)) for name, spec in layout.items()}
    orbit = 6.8e6 * np.column_stack([np.cos(w * time), np.sin(w * time), 0 * time])
    data["hub/r_BN_N"] = data["hub/r_CN_N"] = orbit
    coning = 0.02 * np.exp(-time / 300.0)
    data["hub/omega_BN_B"] = np.column_stack(
        [coning * np.cos(time), coning * np.sin(time), 2.0 + 0 * time])
    data["hub/sigma_BN"] = np.column_stack([0.01 * np.sin(time / 50), 0 * time,
                                            np.tan(2.0 * time / 4)]) % 1.0
    main = 4.0 - np.clip(time - 100.0, 0, 400.0) * 0.01
    data["tank/main/mass"], data["tank/aux/mass"] = main, 1.0 - time / 1200.0
    data["hub/mass"] = 90.0 + main + data["tank/aux/mass"]
    firing = (time > 100) & (time < 500)
    data["thruster/main/thrust"] = np.where(firing, 22.5, 0.0)
    data["thruster/main/mass_rate"] = np.where(firing, 0.01, 0.0)
    data["thruster/acs/thrust"] = np.where(np.sin(time / 7) > 0.9, 1.0, 0.0)
    data["pendulum/p1/phi"] = 0.05 * np.exp(-time / 200) * np.sin(time / 3)
    data["pendulum/p1/theta"] = 0.03 * np.exp(-time / 200) * np.cos(time / 3)
    data["pendulum/p1/l_B"] = 0.3 * np.column_stack(
        [np.cos(data["pendulum/p1/phi"]), np.sin(data["pendulum/p1/phi"]), 0 * time])
    data["control/sigma_BR"] = data["hub/sigma_BN"] * np.exp(-time / 100)[:, None]
    data["control/torque_B"] = -0.1 * data["control/sigma_BR"]
    data["hub/inertia_C_B"] = np.diag([10.0, 10.0, 4.0])[None] * (1 - time / 6000)[:, None, None]
    data["hub/r_CB_B"][:, 2] = -0.1 * main / 4.0
    drift = 1e-13 * time / time[-1]
    data["conserved/orbital_energy"] = -2.9e7 * (1 + drift)
    data["conserved/rotational_energy"] = 8.0 * (1 - 5 * drift)
    data["conserved/orbital_angular_momentum_N"][:, 2] = 5.2e10 * (1 + drift)
    data["conserved/rotational_angular_momentum_C_N"][:, 2] = 8.0 * (1 - drift)
    data["conserved/rotational_angular_momentum_C_N"][:, 0] = 1e-12 * np.sin(time)
    data["conserved/linear_momentum_N"][:, 0] = 10.0 * np.clip(time - 100, 0, 400) / 400
    data["exhaust/linear_momentum_N"][:, 0] = -data["conserved/linear_momentum_N"][:, 0] + \
        1e-14 * np.sin(time)
    return data


def synthetic_result(layout=None, seconds=600.0, rows=3001):
    layout = full_layout() if layout is None else layout
    sink = MemorySink()
    sink.begin(layout)
    time = np.linspace(0.0, seconds, rows)
    data = samples(time, full_layout())
    for block in np.array_split(np.arange(rows), 5):
        sink.append(time[block], {name: data[name][block] for name in layout})
    sink.finish(STATS, SUMMARY)
    return sink.result


def pdf_pages(path) -> int:
    return len(re.findall(rb"/Type\s*/Page[^s]", path.read_bytes()))


ALL_FIGURES = list(figures.FIGURES)
IN_ORBIT = ("orbit", "elements")  # the synthetic scenario is in free space: "trajectory" instead
NOT_SHOWN = IN_ORBIT + ("spin", "pressure")  # nor a spin figure: the synthetic craft is
#   controlled; nor the pressure-fed one: its thrusters have a constant performance


def test_every_figure_for_a_full_run(tmp_path):
    written = write_report(synthetic_result(), tmp_path, scenario_toml=SCENARIO)
    pngs = [path for path in written if path.suffix == ".png"]
    assert [path.stem for path in pngs] == [name for name in ALL_FIGURES if name not in NOT_SHOWN]
    for path in pngs:
        assert path.read_bytes()[:8] == PNG_SIGNATURE
    pdf = tmp_path / PDF_NAME
    assert written[-1] == pdf and pdf.read_bytes()[:5] == b"%PDF-"
    assert pdf_pages(pdf) == 1 + len(pngs)  # the summary page, then the figures
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in written)


def test_figures_follow_what_the_run_contains(tmp_path):
    minimal = {name: spec for name, spec in full_layout().items()
               if name in ("hub/sigma_BN", "hub/omega_BN_B", "hub/mass")}
    written = write_report(synthetic_result(minimal), tmp_path)
    assert [p.stem for p in written if p.suffix == ".png"] == ["attitude", "rates", "mass"]
    assert pdf_pages(tmp_path / PDF_NAME) == 4


@pytest.mark.parametrize("name", ALL_FIGURES)
def test_each_figure_is_none_without_its_data(name):
    empty = synthetic_result({"hub/r_CB_B": SeriesSpec((3,), "m")})
    assert figures.FIGURES[name](empty) is None


def test_figures_have_titles_and_labelled_axes():
    result = synthetic_result()
    for name, make in figures.FIGURES.items():
        figure = make(result)
        if name in NOT_SHOWN:
            assert figure is None
            continue
        assert figure.get_suptitle(), name
        visible = [axes for axes in figure.axes if axes.get_visible()]
        assert all(any(a.get_ylabel() for a in axes.get_shared_y_axes().get_siblings(axes))
                   for axes in visible), f"{name}: unlabelled y axis"
        time_axes = [axes for axes in visible if axes.get_xlabel().startswith("time [")]
        assert time_axes, f"{name}: no time axis with units"


def test_spin_figure_only_for_axisymmetric_uncontrolled_bodies():
    result = synthetic_result()
    assert figures.spin_and_transverse_rates(result) is None  # 3-axis controlled
    del result.series["control/sigma_BR"]
    assert figures.spin_and_transverse_rates(result) is not None
    result.series["hub/inertia_C_B"] = np.repeat(np.diag([10.0, 11.0, 4.0])[None],
                                                 len(result.time), axis=0)
    assert figures.spin_and_transverse_rates(result) is None


def test_relative_error_is_the_norm_of_the_change_over_the_initial_norm():
    values = np.array([[3.0, 4.0, 0.0], [3.0, 4.0, 1e-9], [3.5, 4.0, 0.0]])
    relative, label = figures.relative_error(values)
    np.testing.assert_allclose(relative, [0, 2e-10, 0.1])
    assert "|X₀|" in label
    at_rest = np.array([[0.0], [2.0], [-4.0]])  # sign flips do not matter: a norm
    relative, label = figures.relative_error(at_rest)
    np.testing.assert_allclose(relative, [0, 0.5, 1.0])
    assert "max" in label


def test_closed_system_error_is_relative_to_the_spacecraft_momentum():
    inside = np.array([[0.0, 20.0, 0.0], [0.0, 20.0, 1000.0], [0.0, 20.0, 2000.0]])
    carried = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1000.0], [0.0, 0.0, -1998.0]])
    relative, label = figures.closed_system_error(inside, carried)
    np.testing.assert_allclose(relative[2], 2.0 / np.hypot(20.0, 2000.0))
    assert "sc" in label


def test_conservation_panels_are_log_axes_without_mathtext_ticks():
    figure = figures.conservation(synthetic_result())
    for axes in figure.axes:
        if axes.get_visible():
            assert axes.get_yscale() == "log"
    assert figures.decade_label(1e-12) == "10⁻¹²" and figures.decade_label(1.0) == "1"
    assert figures.decade_label(3e-5) == ""


def test_long_runs_use_hours_and_are_decimated():
    result = synthetic_result(seconds=36000.0, rows=40001)
    axes = figures.rates(result).axes[0]
    assert axes.get_xlabel() == "time [h]"
    assert len(axes.lines[0].get_xdata()) <= figures.MAX_POINTS + 10


def test_slosh_deflection_is_the_angle_from_the_rest_direction():
    result = synthetic_result()
    zoom, whole = figures.slosh(result).axes
    expected = np.degrees(np.abs(result["pendulum/p1/phi"]))  # l_B turns by phi about z
    assert whole.get_xlabel() == "time [s]"
    drawn = np.searchsorted(result.time, whole.lines[0].get_xdata())
    np.testing.assert_allclose(whole.lines[0].get_ydata(), expected[drawn], atol=1e-5)
    assert zoom.lines[0].get_xdata().max() <= figures.SLOSH_ZOOM  # the first minutes
    tilted = figures.Run(result, scenario={"pendulum": [{"name": "p1", "p1_B": [0, 1, 0]}]})
    np.testing.assert_allclose(figures.deflection_deg(result["pendulum/p1/l_B"],
                                                      figures.rest_direction(tilted, "p1")),
                               90.0 - np.degrees(result["pendulum/p1/phi"]), atol=1e-9)


def test_momentum_figure_drops_linear_momentum_in_orbit(tmp_path):
    for body, panels in (("none", 2), ("earth", 1)):
        sink = HDF5Sink(tmp_path / f"{body}.h5", f'[environment]\ncentral_body = "{body}"\n',
                        "0" * 64)
        sink.begin(full_layout())
        time = np.linspace(0.0, 10.0, 21)
        sink.append(time, samples(time, full_layout()))
        sink.finish(STATS, {})
        figure = figures.closed_system_momentum(read_result(tmp_path / f"{body}.h5"))
        assert len(figure.axes) == panels


def test_constant_mass_without_tanks_has_no_mass_figure():
    result = synthetic_result({"hub/mass": SeriesSpec((), "kg")})
    result.series["hub/mass"] = np.full(len(result.time), 3900.0)
    assert figures.mass(result) is None


def test_thinning_keeps_the_envelope_of_fast_oscillations():
    time = np.linspace(0.0, 1000.0, 400_001)
    spin = np.column_stack([np.sin(2 * np.pi * 1.37 * time), np.cos(2 * np.pi * 0.5 * time)])
    rows = figures.envelope_rows(spin)
    assert len(rows) <= figures.MAX_POINTS + 10 and rows[0] == 0 and rows[-1] == len(time) - 1
    assert np.all(np.diff(rows) > 0)
    kept = spin[rows]
    for k in range(2):  # striding by 80 would alias 1.37 Hz into a slow wave of small amplitude
        buckets = np.array_split(kept[:, k], 50)
        assert min(b.max() for b in buckets) > 0.99 and max(b.min() for b in buckets) < -0.99
    assert len(figures.envelope_rows(spin[:100])) == 100


def test_report_from_a_stored_failed_run_uses_its_scenario_text(tmp_path):
    sink = HDF5Sink(tmp_path / "run.h5", SCENARIO, "0" * 64)
    sink.begin(full_layout())
    time = np.linspace(0.0, 100.0, 201)
    sink.append(time, samples(time, full_layout()))
    sink.fail("integrator step size underflow", STATS, {})
    stored = read_result(tmp_path / "run.h5", allow_failed=True)
    written = write_report(stored, tmp_path / "report")
    assert written[-1].name == PDF_NAME
    assert b"synthetic-rocket" in (tmp_path / "report" / PDF_NAME).read_bytes()  # PDF title


def test_report_of_an_orbit_imports_neither_the_schema_nor_the_kernels(tmp_path):
    """A report is a plotting job: the central body's mu and radius come from
    scenarios/bodies.py, not from the pydantic schema (0.3 s); numba and scipy stay out."""
    sink = HDF5Sink(tmp_path / "orbit.h5", SCENARIO + '[environment]\ncentral_body = "earth"\n',
                    "0" * 64)
    sink.begin(full_layout())
    time = np.linspace(0.0, 600.0, 601)
    sink.append(time, samples(time, full_layout()))
    sink.finish(STATS, SUMMARY)
    code = ("import sys; from propdyn.reports.document import write_report; "
            "from propdyn.results.hdf5 import read_result; "
            f"written = write_report(read_result({str(tmp_path / 'orbit.h5')!r}), "
            f"{str(tmp_path / 'report')!r}); print(*[path.stem for path in written]); "
            "print(*[name for name in ('pydantic', 'numba', 'scipy') if name in sys.modules])")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    written, imported = done.stdout.split("\n")[:2]
    assert {"orbit", "elements"} <= set(written.split())  # the body was found
    assert imported == ""


def test_empty_run_gives_a_summary_page_only(tmp_path):
    sink = MemorySink()
    sink.begin(full_layout())
    sink.fail("failed at t=0", RunStats(), {})
    written = write_report(sink.result, tmp_path, title="empty")
    assert written == [tmp_path / PDF_NAME] and pdf_pages(written[0]) == 1


@pytest.mark.parametrize("name", ["conservation", "momentum"])
def test_fixed_height_titles_sit_above_their_axes_and_clear_of_them(name):
    """Titles placed at a fixed height (no per-draw layout) still clear the axes they name:
    drawn above the axes box, below the figure's top, none overlapping another axes."""
    figure = figures.FIGURES[name](synthetic_result())
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    titled = [axes for axes in figure.axes if axes.get_visible() and axes.get_title(loc="left")
              + axes.get_title() + axes.get_title(loc="right")]
    assert titled
    for axes in titled:
        box = axes.get_window_extent(renderer)
        for title in (axes.title, axes._left_title, axes._right_title):
            if not title.get_text():
                continue
            extent = title.get_window_extent(renderer)
            assert extent.y0 >= box.y1 - 0.5 and extent.y1 <= figure.bbox.y1
            for other in figure.axes:
                if other is not axes and other.get_visible():
                    assert not extent.overlaps(other.get_window_extent(renderer))
