"""Monte Carlo dispersion: run k of a `[montecarlo]` table as a scenario of its own.

Each run draws from its own random stream, `SeedSequence(seed, spawn_key=(k,))`: the same
stream `SeedSequence(seed).spawn(...)` would hand to child k, but reachable without drawing
the k runs before it, so any run can be reproduced alone (`propdyn run ... --mc-run k`) and a
campaign gives the same cases whatever order, worker or machine runs them.

Within a run the draws follow the table: the dispersions in the order written, the components
of a vector in order. A dispersed scenario is the nominal one with the drawn values set, its
`[montecarlo]` table removed (the text stored in a result is what was run: running it again
gives the same run) and validated again through the schema, so a draw that makes a mass
negative is an invalid run, named and explained, never a simulation of nonsense.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from propdyn.scenarios.errors import Problem, ScenarioError
from propdyn.scenarios.field_paths import FieldPathError, set_field_or_default
from propdyn.scenarios.load import LoadedScenario, dump_toml, scenario_from_data
from propdyn.scenarios.schema import MonteCarlo, NormalDispersion, UniformDispersion, field_value

Value = float | tuple[float, float, float]


@dataclass(frozen=True)
class DispersedValues:
    """The values drawn for one run, by field path, in the order of the table."""

    run: int
    values: dict[str, Value]


def run_generator(seed: int, run: int) -> np.random.Generator:
    """The random stream of run `run` of a campaign seeded `seed` (see the module docstring)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(run,))))


def draw_values(montecarlo: MonteCarlo, nominal: dict[str, Value], run: int) -> DispersedValues:
    """Draw run `run`'s value of every dispersed field around its nominal value."""
    rng = run_generator(montecarlo.seed, run)
    values = {d.field: _draw(d, nominal[d.field], rng) for d in montecarlo.dispersion}
    return DispersedValues(run, values)


def _draw(dispersion: NormalDispersion | UniformDispersion, nominal: Value,
          rng: np.random.Generator) -> Value:
    centre = np.atleast_1d(np.asarray(nominal, dtype=float))
    if isinstance(dispersion, NormalDispersion):
        sigma = np.broadcast_to(np.asarray(dispersion.sigma, dtype=float), centre.shape)
        drawn = centre + sigma * _standard_normals(rng, len(centre), dispersion.limit)
    else:
        low = np.broadcast_to(np.asarray(dispersion.low, dtype=float), centre.shape)
        high = np.broadcast_to(np.asarray(dispersion.high, dtype=float), centre.shape)
        drawn = np.array([rng.uniform(lo, hi) for lo, hi in zip(low, high)])
    return float(drawn[0]) if np.ndim(nominal) == 0 else tuple(float(v) for v in drawn)


def _standard_normals(rng: np.random.Generator, count: int, limit: float | None) -> np.ndarray:
    """N(0, 1) per component; with a limit, truncated at +-limit by rejection (each component
    redrawn until it falls inside), which keeps the draw exact and its order reproducible."""
    out = np.empty(count)
    for i in range(count):
        z = rng.standard_normal()
        while limit is not None and abs(z) > limit:
            z = rng.standard_normal()
        out[i] = z
    return out


def nominal_values(loaded: LoadedScenario) -> dict[str, Value]:
    """The validated nominal value of each dispersed field (defaults included)."""
    montecarlo = loaded.scenario.montecarlo
    return {d.field: field_value(loaded.scenario, d.field) for d in montecarlo.dispersion}


def dispersed_scenario(loaded: LoadedScenario, values: DispersedValues) -> LoadedScenario:
    """The scenario of one run: the drawn values set, `[montecarlo]` removed, re-validated
    (ScenarioError naming the run and the field if a draw makes it invalid)."""
    data = loaded.data
    data.pop("montecarlo", None)
    label = f"{loaded.source} (Monte Carlo run {values.run})"
    for path, value in values.values.items():
        try:
            set_field_or_default(data, path, _toml_ready(value), loaded.scenario)
        except FieldPathError as exc:  # e.g. a row of a matrix the file leaves at its default
            raise ScenarioError(label, [Problem(exc.path, exc.reason)]) from None
    scenario = scenario_from_data(data, label)  # problems name the file and the field
    text = dump_toml(data)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return LoadedScenario(scenario=scenario, toml_text=text, source=loaded.source, sha256=digest)


def _toml_ready(value: Value) -> Any:
    return list(value) if isinstance(value, tuple) else value


def montecarlo_run(loaded: LoadedScenario, run: int) -> tuple[LoadedScenario, DispersedValues]:
    """Run `run` (0-based) of the scenario's Monte Carlo table: its scenario and its values."""
    montecarlo = loaded.scenario.montecarlo
    if montecarlo is None:
        raise ScenarioError(loaded.source, [Problem("montecarlo", "the scenario has no "
                                                    "[montecarlo] table, so it has no runs")])
    if not 0 <= run < montecarlo.runs:
        raise ScenarioError(loaded.source, [Problem(
            "montecarlo.runs", f"there is no run {run}: runs are 0 to {montecarlo.runs - 1}")])
    values = draw_values(montecarlo, nominal_values(loaded), run)
    return dispersed_scenario(loaded, values), values


def value_columns(path: str, value: Any) -> dict[str, Any]:
    """One table column per component: `tank[0].mass`, `initial.attitude.omega_BN_B[0]`..."""
    if isinstance(value, (list, tuple)):
        return {f"{path}[{i}]": v for i, v in enumerate(value)}
    return {path: value}
