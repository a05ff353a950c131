"""Key figures of burns and orbit transfers, for the run summary.

`BurnLedger` snapshots the exhaust bookkeeping (mass expelled and int T/m dt per thruster)
exactly at each burn's start and stop (its ramp-down included): both are segment
boundaries. From those and the first and last samples:

- per burn i (in [[burn]] order): `burn_<i>_delta_v` (int T/m dt of its thruster over the
  burn), `burn_<i>_propellant` (that thruster's), `burn_<i>_propellant_all_thrusters`
  (every thruster's over the same window: the ACS share included), `burn_<i>_start_mass`,
  `burn_<i>_tsiolkovsky_propellant` = m_start (1 - exp(-delta_v / (Isp g0))) (constant-
  performance thrusters only; equal to
  burn_<i>_propellant when nothing else fires), and around a central body
  `burn_<i>_plane_change_deg` (angle between B's orbit normals before and after);
- with [control] thrusters: `propellant_used_control_thrusters` and
  `propellant_used_other_thrusters`;
- around a central body, the final osculating elements of C: `final_a`, `final_e`,
  `final_i_deg`, `final_raan_deg`;
- for a two-burn transfer (exactly two [[burn]] tables) from a near-circular orbit
  (e < 0.01) to a near-circular one (e < 0.05), the impulsive comparison: the Hohmann
  transfer between circular orbits of radius a(0) and final a, with the plane change (the
  angle between the initial and final orbit normals) split between the two impulses as the
  burns split it: `impulsive_delta_v`; the best split: `impulsive_delta_v_optimal_split`;
  `delta_v_burns` (the sum of the burns' delta_v), `finite_burn_loss` = delta_v_burns -
  impulsive_delta_v; and when both burns use one thruster, the Tsiolkovsky propellant of the
  impulsive transfer from the initial mass, `impulsive_propellant`, next to
  `propellant_used_burns`.
"""

from __future__ import annotations

import math

import numpy as np

from propdyn.engine.effectors.pressurisation import PC_MODEL
from propdyn.engine.model import GRAVITY_NONE
from propdyn.engine.orbits import rv_to_elements
from propdyn.engine.pressure_formulas import PERF_CONSTANT

CIRCULAR_START_E = 0.01
CIRCULAR_END_E = 0.05


def spacecraft_mass(kernel, x: np.ndarray) -> float:
    """Hub + tanks (their pendulums included) + pendulums that belong to no tank."""
    pend = kernel.pendulums
    free = sum(pend.mass[k] for k in range(pend.n) if pend.tank[k] < 0)
    tanks = x[kernel.at.i_tank:kernel.at.i_tank + kernel.tanks.n]
    return kernel.hub.mass + float(np.sum(tanks)) + free


class _Snapshot:
    def __init__(self, model, x: np.ndarray):
        layout = model.layout
        self.mass = spacecraft_mass(model.kernel, x)
        self.expelled = x[layout.thruster_mass].copy()
        self.delta_v = x[layout.thruster_dv].copy()
        self.h_N = np.cross(x[layout.R], x[layout.V])


class BurnLedger:
    def __init__(self, model):
        self.model = model
        ramps = model.ramp_times
        self.windows = [(b.start, b.start + b.duration + float(ramps[b.thruster]))
                        for b in model.burns]
        self.at_start: list[_Snapshot | None] = [None] * len(self.windows)
        self.at_stop: list[_Snapshot | None] = [None] * len(self.windows)
        self.final: np.ndarray | None = None
        self.cut = [False] * len(self.windows)

    def close(self, t: float, x: np.ndarray) -> None:
        """At the end of the run: a burn still on is cut there; its figures cover what fired."""
        for i in range(len(self.windows)):
            if (self.at_start[i] is not None and self.at_stop[i] is None
                    and self.windows[i][0] < t):
                self.at_stop[i] = _Snapshot(self.model, x)
                self.cut[i] = True

    def mark(self, t: float, x: np.ndarray) -> None:
        """Called at every segment start and at the end of the run."""
        for i, (start, stop) in enumerate(self.windows):
            if self.at_start[i] is None and t >= start:
                self.at_start[i] = _Snapshot(self.model, x)
            if self.at_stop[i] is None and t >= stop:
                self.at_stop[i] = _Snapshot(self.model, x)
        self.final = x

    def summary(self, first_row: np.ndarray | None, last_row: np.ndarray | None,
                index: dict) -> dict[str, float]:
        out = {}
        for i in range(len(self.windows)):
            out.update(self._burn_figures(i))
        out.update(self._thruster_groups())
        if first_row is not None and self.model.kernel.gravity.model != GRAVITY_NONE:
            orbit = _OrbitEnds(self.model, first_row, last_row, index)
            out.update(orbit.final_elements())
            out.update(self._transfer_figures(orbit, out))
        return out

    def _burn_figures(self, i: int) -> dict[str, float]:
        a, b = self.at_start[i], self.at_stop[i]
        if a is None or b is None:
            return {}
        j = self.model.burns[i].thruster
        dv = float(b.delta_v[j] - a.delta_v[j])
        c = float(self.model.kernel.thrusters.exhaust_speed[j])
        out = {f"burn_{i}_delta_v": dv,
               f"burn_{i}_propellant": float(b.expelled[j] - a.expelled[j]),
               f"burn_{i}_propellant_all_thrusters": float(np.sum(b.expelled - a.expelled)),
               f"burn_{i}_start_mass": a.mass}
        if self.model.kernel.pressure.perf_codes[j, PC_MODEL] == PERF_CONSTANT:  # one Isp
            out[f"burn_{i}_tsiolkovsky_propellant"] = a.mass * -math.expm1(-dv / c)
        if self.model.kernel.gravity.model != GRAVITY_NONE:
            out[f"burn_{i}_plane_change_deg"] = math.degrees(_angle(a.h_N, b.h_N))
        if self.cut[i]:
            out[f"burn_{i}_cut_at_end"] = 1.0
        return out

    def _thruster_groups(self) -> dict[str, float]:
        fsw = getattr(self.model, "flight_software", None)
        law = fsw.law if fsw is not None else None
        if law is None or not len(law.thrusters) or self.final is None:
            return {}
        expelled = self.final[self.model.layout.thruster_mass]
        controlled = np.zeros(len(expelled), dtype=bool)
        controlled[law.thrusters] = True
        return {"propellant_used_control_thrusters": float(np.sum(expelled[controlled])),
                "propellant_used_other_thrusters": float(np.sum(expelled[~controlled]))}

    def _transfer_figures(self, orbit: "_OrbitEnds", burns: dict) -> dict[str, float]:
        if len(self.windows) != 2 or "burn_1_delta_v" not in burns or any(self.cut):
            return {}
        if orbit.start.e >= CIRCULAR_START_E or orbit.end.e >= CIRCULAR_END_E:
            return {}
        mu = self.model.kernel.gravity.mu
        total = _angle(orbit.h0, orbit.h1)
        first = min(math.radians(burns["burn_0_plane_change_deg"]), total)
        r1, r2 = orbit.start.a, orbit.end.a
        impulsive = hohmann_delta_v(mu, r1, r2, first, total - first)
        best = optimal_split_delta_v(mu, r1, r2, total)
        flown = burns["burn_0_delta_v"] + burns["burn_1_delta_v"]
        out = {"impulsive_delta_v": impulsive, "impulsive_delta_v_optimal_split": best,
               "delta_v_burns": flown, "finite_burn_loss": flown - impulsive,
               "propellant_used_burns": burns["burn_0_propellant"] + burns["burn_1_propellant"]}
        j0, j1 = (b.thruster for b in self.model.burns)
        if j0 == j1:
            c = float(self.model.kernel.thrusters.exhaust_speed[j0])
            out["impulsive_propellant"] = orbit.mass0 * -math.expm1(-impulsive / c)
        return out


class _OrbitEnds:
    """Osculating elements of C at the first and last samples."""

    def __init__(self, model, first_row, last_row, index):
        mu = model.kernel.gravity.mu
        get = lambda row, name: np.asarray(row[index[name]], dtype=float)  # noqa: E731
        r0, v0 = get(first_row, "hub/r_CN_N"), get(first_row, "hub/v_CN_N")
        r1, v1 = get(last_row, "hub/r_CN_N"), get(last_row, "hub/v_CN_N")
        with np.errstate(invalid="ignore", divide="ignore"):  # a radial path: no plane
            self.start, self.end = rv_to_elements(r0, v0, mu), rv_to_elements(r1, v1, mu)
        self.h0, self.h1 = np.cross(r0, v0), np.cross(r1, v1)
        self.mass0 = float(get(first_row, "hub/mass")[0])

    def final_elements(self) -> dict[str, float]:
        e = self.end
        out = {"final_a": float(e.a), "final_e": float(e.e), "final_i_deg": math.degrees(e.i),
               "final_raan_deg": math.degrees(e.raan)}
        return {k: v for k, v in out.items() if math.isfinite(v)}  # radial: no i, no node


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    return math.atan2(float(np.linalg.norm(np.cross(u, v))), float(np.dot(u, v)))


def hohmann_delta_v(mu: float, r1: float, r2: float, plane_1: float, plane_2: float) -> float:
    """Two impulses between circular orbits of radii r1, r2 (coplanar Hohmann ellipse), the
    first turning the plane by plane_1, the second by plane_2 [rad]: law of cosines."""
    a_t = 0.5 * (r1 + r2)
    v1, v2 = math.sqrt(mu / r1), math.sqrt(mu / r2)
    vp, va = math.sqrt(mu * (2 / r1 - 1 / a_t)), math.sqrt(mu * (2 / r2 - 1 / a_t))
    return (math.sqrt(v1**2 + vp**2 - 2 * v1 * vp * math.cos(plane_1))
            + math.sqrt(va**2 + v2**2 - 2 * va * v2 * math.cos(plane_2)))


def optimal_split_delta_v(mu: float, r1: float, r2: float, plane: float) -> float:
    """hohmann_delta_v minimised over the split of the plane change `plane` [rad]."""
    from scipy.optimize import minimize_scalar  # only for a transfer's summary (start-up)

    if plane == 0.0:
        return hohmann_delta_v(mu, r1, r2, 0.0, 0.0)
    best = minimize_scalar(lambda p1: hohmann_delta_v(mu, r1, r2, p1, plane - p1),
                           bounds=(0.0, plane), method="bounded", options={"xatol": 1e-12})
    return float(best.fun)

