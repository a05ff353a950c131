"""Named output series (the result contract's HDF5 paths) from the kernel's flat vector.

`series_layout` names every slice of the diagnostics vector filled by `rhs._fill_outputs`;
`SeriesWriter` buffers samples, hands chunks to the sink and keeps the running figures for
the summary (conservation errors, propellant used) without holding the run.
"""

from __future__ import annotations

import numpy as np

from propdyn.engine.flight_software import CONTROL_SERIES
from propdyn.engine.model import GRAVITY_NONE, GRAVITY_POINT
from propdyn.engine.output import SeriesSpec, Sink
from propdyn.engine.rhs import OUT_HUB, OUT_PER_PEND, OUT_PER_TANK, OUT_PER_THR, OUT_TAIL

PRESCRIBED_TORQUE = (
    "control/prescribed_torque_B", (3,), "N m",
    "torque (a couple on the hub) an ideal attitude system must deliver for the prescribed "
    "pointing of the burns (zero outside them), body frame")

_HUB = [  # (name, shape, units, description) in the kernel's order
    ("hub/r_BN_N", (3,), "m", "position of body origin B from N, inertial frame"),
    ("hub/v_BN_N", (3,), "m/s", "inertial velocity of B, inertial frame"),
    ("hub/sigma_BN", (3,), "-", "MRP attitude of B relative to N (|sigma| <= 1)"),
    ("hub/omega_BN_B", (3,), "rad/s", "angular velocity of B relative to N, body frame"),
    ("hub/r_CN_N", (3,), "m", "spacecraft centre of mass C from N, inertial frame"),
    ("hub/v_CN_N", (3,), "m/s", "inertial velocity of C"),
    ("hub/mass", (), "kg", "whole spacecraft mass"),
    ("hub/r_CB_B", (3,), "m", "centre of mass C from B, body frame"),
    ("hub/inertia_C_B", (3, 3), "kg m^2", "whole spacecraft inertia about C, body frame"),
    ("conserved/orbital_energy", (), "J", "1/2 m |v_C|^2 + m Phi(r_C)"),
    ("conserved/rotational_energy", (), "J", "kinetic energy about C (seed 002 eq. 69)"),
    ("conserved/orbital_angular_momentum_N", (3,), "kg m^2/s", "m r_C x v_C"),
    ("conserved/rotational_angular_momentum_C_N", (3,), "kg m^2/s",
     "angular momentum about C (seed 002 eq. 71), internal flow included"),
    ("conserved/linear_momentum_N", (3,), "kg m/s",
     "linear momentum of everything inside the spacecraft, internal flow included"),
    ("conserved/angular_momentum_N", (3,), "kg m^2/s",
     "angular momentum about N of everything inside the spacecraft"),
    ("exhaust/linear_momentum_N", (3,), "kg m/s", "linear momentum carried away by the exhaust"),
    ("exhaust/angular_momentum_N", (3,), "kg m^2/s",
     "angular momentum about N carried away by the exhaust"),
    ("hub/mass_rate", (), "kg/s", "rate of change of the spacecraft mass"),
]
_TANK = [
    ("mass", (), "kg", "propellant mass"),
    ("mass_rate", (), "kg/s", "rate of change of propellant mass (negative while feeding)"),
    ("r_TcB_B", (3,), "m", "fuel centre of mass from B, body frame"),
]
_THRUSTER = [
    ("thrust", (), "N", "thrust magnitude"),
    ("mass_rate", (), "kg/s", "rate of change of spacecraft mass through this nozzle (<= 0)"),
    ("propellant_used", (), "kg", "mass expelled by this nozzle since t = 0"),
    ("delta_v", (), "m/s", "integral of thrust / spacecraft mass since t = 0"),
]
_PENDULUM = [
    ("phi", (), "rad", "pendulum angle phi in its current frame"),
    ("theta", (), "rad", "pendulum angle theta in its current frame"),
    ("phi_dot", (), "rad/s", "rate of phi"),
    ("theta_dot", (), "rad/s", "rate of theta"),
    ("l_B", (3,), "m", "pendulum vector from the pivot to the slosh mass, body frame"),
]


def _size(shape: tuple[int, ...]) -> int:
    return int(np.prod(shape)) if shape else 1


def _slices(model) -> list[tuple[str, SeriesSpec, slice]]:
    entries = []
    o = 0
    for name, shape, units, desc in _HUB:
        entries.append((name, SeriesSpec(shape, units, desc), slice(o, o + _size(shape))))
        o += _size(shape)
    assert o == OUT_HUB
    groups = (("tank", model.tank_names, _TANK, OUT_PER_TANK),
              ("thruster", model.thruster_names, _THRUSTER, OUT_PER_THR),
              ("pendulum", model.pendulum_names, _PENDULUM, OUT_PER_PEND))
    for group, names, fields, per in groups:
        for who in names:
            start = o
            for field, shape, units, desc in fields:
                entries.append((f"{group}/{who}/{field}", SeriesSpec(shape, units, desc),
                                slice(o, o + _size(shape))))
                o += _size(shape)
            assert o - start == per
    spec = getattr(model, "flight_software", None)
    if spec is not None and spec.law is None:  # prescribed pointing: the slaving torque
        name, shape, units, desc = PRESCRIBED_TORQUE
        entries.append((name, SeriesSpec(shape, units, desc), slice(o, o + OUT_TAIL)))
    o += OUT_TAIL
    if spec is not None and spec.law is not None:  # held flight-software values, appended
        for name, shape, units, desc in CONTROL_SERIES:
            entries.append((name, SeriesSpec(shape, units, desc), slice(o, o + _size(shape))))
            o += _size(shape)
    return entries


def series_layout(model) -> dict[str, SeriesSpec]:
    return {name: spec for name, spec, _ in _slices(model)}


class SeriesWriter:
    """Buffers samples of the flat vector and streams named chunks to the sink."""

    def __init__(self, model, sink: Sink, chunk: int):
        self.sink = sink
        self.chunk = chunk
        self.entries = _slices(model)
        self.index = {name: sl for name, _, sl in self.entries}
        self.tank_names = model.tank_names
        self.times: list[np.ndarray] = []
        self.rows: list[np.ndarray] = []
        self.n_buffered = 0
        self.first: np.ndarray | None = None
        self.last: np.ndarray | None = None
        self.last_time = 0.0
        self.worst = {"closed_linear_momentum": 0.0, "closed_angular_momentum": 0.0,
                      "total_energy": 0.0, "rotational_angular_momentum": 0.0}
        self.scale = {"p": 0.0, "h": 0.0}

    def sample(self, t: float, row: np.ndarray) -> None:
        self.block(np.array([t]), row[None, :])

    def block(self, times: np.ndarray, rows: np.ndarray) -> None:
        """Samples in time order; copied, so the caller may reuse its buffer."""
        if len(times) == 0:
            return
        if self.first is None:
            self.first = rows[0].copy()
        self.last, self.last_time = rows[-1].copy(), float(times[-1])
        self._track(rows)
        self.times.append(np.array(times, dtype=float))
        self.rows.append(np.array(rows, dtype=float))
        self.n_buffered += len(times)
        if self.n_buffered >= self.chunk:
            self.flush()

    def _get(self, rows: np.ndarray, name: str) -> np.ndarray:
        return rows[..., self.index[name]]

    def _track(self, rows: np.ndarray) -> None:
        """Running worst relative errors of the quantities a closed system conserves."""
        g, f = self._get, self.first
        norm = lambda v: np.linalg.norm(v, axis=-1)  # noqa: E731
        inside_p = g(rows, "conserved/linear_momentum_N")
        inside_h = g(rows, "conserved/angular_momentum_N")
        p = inside_p + g(rows, "exhaust/linear_momentum_N")
        h = inside_h + g(rows, "exhaust/angular_momentum_N")
        p0 = g(f, "conserved/linear_momentum_N")
        h0 = g(f, "conserved/angular_momentum_N")
        # worst absolute change; relative to the largest momentum of the whole run, at the end
        self.scale["p"] = max(self.scale["p"], norm(inside_p).max(), norm(p0))
        self.scale["h"] = max(self.scale["h"], norm(inside_h).max(), norm(h0))
        worst = self.worst
        worst["closed_linear_momentum"] = max(worst["closed_linear_momentum"], norm(p - p0).max())
        worst["closed_angular_momentum"] = max(worst["closed_angular_momentum"], norm(h - h0).max())
        energy = lambda r: (g(r, "conserved/orbital_energy")  # noqa: E731
                            + g(r, "conserved/rotational_energy"))[..., 0]
        e0 = energy(f)
        worst["total_energy"] = max(worst["total_energy"],
                                    np.abs(energy(rows) - e0).max() / max(abs(e0), 1e-300))
        hr = g(rows, "conserved/rotational_angular_momentum_C_N")
        hr0 = g(f, "conserved/rotational_angular_momentum_C_N")
        worst["rotational_angular_momentum"] = max(
            worst["rotational_angular_momentum"], norm(hr - hr0).max() / max(norm(hr0), 1e-300))

    def flush(self) -> None:
        if not self.rows:
            return
        block = np.concatenate(self.rows)
        data = {name: block[:, sl].reshape((len(block), *spec.shape))
                for name, spec, sl in self.entries}
        self.sink.append(np.concatenate(self.times), data)
        self.times, self.rows, self.n_buffered = [], [], 0

    def summary(self, empty: np.ndarray, conserved: set[str] | None = None) -> dict[str, float]:
        """Key figures; of the conservation errors only those this run's physics conserves
        (`conserved`, from `conserved_quantities`), so that no figure misleads."""
        if self.first is None:
            return {}
        m0 = float(self._get(self.first, "hub/mass")[0])
        m1 = float(self._get(self.last, "hub/mass")[0])
        out = {"final_time": float(self.last_time), "initial_mass": m0, "final_mass": m1,
               "propellant_used": m0 - m1, "tanks_empty": float(np.count_nonzero(empty))}
        relative = dict(self.worst)
        relative["closed_linear_momentum"] /= max(self.scale["p"], 1e-300)
        relative["closed_angular_momentum"] /= max(self.scale["h"], 1e-300)
        out.update({f"rel_error_{k}": float(v) for k, v in relative.items()
                    if conserved is None or k in conserved})
        return out


def conserved_quantities(model) -> set[str]:
    """Which of the tracked quantities the physics of this run conserves.

    Spacecraft plus exhaust is closed in free space (linear momentum) and under a central
    point-mass gravity acting at C (angular momentum about N), unless an ideal actuator acts
    from outside; an impulsive switch makes the internal-flow momentum jump (ERRATA 11), so
    closure is then only between switches and is not claimed. Energy and the rotational
    angular momentum about C are conserved only when nothing fires (and, for energy, no
    damping)."""
    k = model.kernel
    fires = bool(model.burns) or bool(model.extras.get("control"))
    ideal = bool(model.extras.get("ideal_actuators"))
    impulsive = (any(model.ramp_times[b.thruster] <= 0.0 for b in model.burns)
                 or bool(model.extras.get("impulsive_control")))
    damped = k.n_pend > 0 and bool(np.any(k.pend_damping_B != 0.0))
    out = set()
    if not impulsive and not ideal:
        if k.gravity_model == GRAVITY_NONE:
            out.add("closed_linear_momentum")
        if k.gravity_model in (GRAVITY_NONE, GRAVITY_POINT):
            out.add("closed_angular_momentum")
    if not fires and not ideal:
        if k.gravity_model in (GRAVITY_NONE, GRAVITY_POINT):
            out.add("rotational_angular_momentum")
        if not damped:
            out.add("total_energy")
    return out
