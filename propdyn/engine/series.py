"""Named output series (the result contract's HDF5 paths) from the kernel's flat vector.

`series_layout` names every slice of the diagnostics row, as the effectors declare them;
`SeriesWriter` buffers samples, hands chunks to the sink and keeps the running figures for
the summary (conservation errors, propellant used) without holding the run.
"""

from __future__ import annotations

import numpy as np

from propdyn.engine.effectors.pointing import OUTPUTS as POINTING_OUTPUTS
from propdyn.engine.flight_software.spec import CONTROL_SERIES
from propdyn.engine.model import GRAVITY_NONE, GRAVITY_POINT
from propdyn.engine.output import SeriesSpec, Sink

PRESCRIBED_TORQUE = POINTING_OUTPUTS[0].name


def _slices(model) -> list[tuple[str, SeriesSpec, slice]]:
    """Every series of the row, from the model's declared layout (layout.py), then the held
    flight-software values (runs with [control]). The prescribed-pointing torque is always
    in the row; it is a series of the runs with pointed burns and no [control] only."""
    spec = model.flight_software
    pointed = spec is not None and spec.law is None
    entries = [(name, SeriesSpec(f.shape, f.units, f.description), sl)
               for name, f, sl in model.layout.series if pointed or name != PRESCRIBED_TORQUE]
    o = model.layout.n_out
    if spec is not None and spec.law is not None:
        for f in CONTROL_SERIES:
            entries.append((f.name, SeriesSpec(f.shape, f.units, f.description),
                            slice(o, o + f.size)))
            o += f.size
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
    damped = k.pendulums.n > 0 and bool(np.any(k.pendulums.damping_B != 0.0))
    out = set()
    if not impulsive and not ideal:
        if k.gravity.model == GRAVITY_NONE:
            out.add("closed_linear_momentum")
        if k.gravity.model in (GRAVITY_NONE, GRAVITY_POINT):
            out.add("closed_angular_momentum")
    if not fires and not ideal:
        if k.gravity.model in (GRAVITY_NONE, GRAVITY_POINT):
            out.add("rotational_angular_momentum")
        if not damped:
            out.add("total_energy")
    return out
