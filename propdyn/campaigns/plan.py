"""Plan a campaign: every scenario x sweep point x Monte Carlo run, as plain tasks.

The plan is lazy (CampaignPlan): a run is built when it is about to run, so a campaign of a
billion runs plans in no time and no memory; what it would store is checked against the disk
before anything runs (see execute.check_room). A scenario that does not load is bad input
(ScenarioError); a run whose own (swept or dispersed) scenario is invalid is planned as a
failed run with the reason.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from propdyn.campaigns.montecarlo import (
    DispersedValues,
    dispersed_scenario,
    draw_values,
    nominal_values,
    value_columns,
)
from propdyn.campaigns.sweeps import SWEEP_LABEL, Sweep, SweepPoint, _refuse_repeated_paths
from propdyn.scenarios.errors import Problem, ScenarioError
from propdyn.scenarios.load import LoadedScenario, load_scenario
from propdyn.scenarios.schema import MAX_RUNS

RUNS_DIR = "runs"
SINGLE_SCENARIO_PREFIX = "run"
MIN_ID_DIGITS = 4


@dataclass(frozen=True)
class RunTask:
    """What a worker needs to do one run: plain data, cheap to send to another process."""

    run_id: str
    result_path: str
    scenario_toml: str
    scenario_sha256: str
    attrs: dict[str, Any]


@dataclass(frozen=True)
class PlannedRun:
    run_id: str
    inputs: dict[str, Any]  # table columns: scenario, mc_run, swept and dispersed values
    task: RunTask | None  # None: the run's scenario is invalid (see `problem`)
    problem: str = ""


class CampaignPlan(Sequence):
    """Every run of a campaign, made on demand: `plan[i]` builds run i (its sweep point's
    scenario, its Monte Carlo draws, validated) and iterating builds them one at a time, so a
    campaign of any size costs no memory or time before its first run. The runs are in the
    order of nested loops: scenario, then sweep point (the first sweep slowest), then Monte
    Carlo run. `len(plan)` is known without building any."""

    def __init__(self, scenarios: list[LoadedScenario], sweeps: list[Sweep], out_dir: Path,
                 overrides: tuple[str, ...] = ()):
        self.scenarios = scenarios
        self.sweeps = list(sweeps)
        self.out_dir = Path(out_dir)
        self.overrides = tuple(overrides)
        self.points = math.prod(len(s.texts) for s in self.sweeps)
        self.runs_per_point = [_runs_per_point(nominal, self.sweeps) for nominal in scenarios]
        self._offsets = [0]
        for runs in self.runs_per_point:
            self._offsets.append(self._offsets[-1] + self.points * runs)

    def __len__(self) -> int:
        return self._offsets[-1]

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        index = self._checked(index)
        scenario, point, mc_run = self._coordinates(index)
        nominal = self.scenarios[scenario]
        inputs, swept, problem = self._point(scenario, point)
        inputs = _with_run(inputs, mc_run)
        run_id = self.run_id(index)
        if swept is None:
            return PlannedRun(run_id, inputs, None, problem)
        if mc_run is None:
            return _planned(run_id, inputs, swept, "", self.out_dir)
        values = draw_values(swept.scenario.montecarlo, self._nominal_values(scenario, point),
                             mc_run)
        inputs, loaded, problem = _dispersed_case(inputs, swept, values)
        return _planned(run_id, inputs, loaded, problem, self.out_dir)

    def inputs_of(self, index: int) -> tuple[str, dict[str, Any]]:
        """(run id, table inputs) of run `index` without building its scenario: for the
        table rows of runs that never started."""
        index = self._checked(index)
        scenario, point, mc_run = self._coordinates(index)
        inputs, swept, _ = self._point(scenario, point)
        inputs = _with_run(inputs, mc_run)
        if swept is not None and mc_run is not None:
            values = draw_values(swept.scenario.montecarlo,
                                 self._nominal_values(scenario, point), mc_run)
            for path, value in values.values.items():
                inputs.update(value_columns(path, value))
        return self.run_id(index), inputs

    def run_id(self, index: int) -> str:
        index = self._checked(index)
        scenario, _, _ = self._coordinates(index)
        nominal = self.scenarios[scenario]
        prefix = SINGLE_SCENARIO_PREFIX if len(self.scenarios) == 1 else nominal.scenario.name
        count = self._offsets[scenario + 1] - self._offsets[scenario]
        digits = max(MIN_ID_DIGITS, len(str(count - 1)))
        return f"{prefix}-{index - self._offsets[scenario]:0{digits}d}"

    def _checked(self, index: int) -> int:
        """The index counted from 0 (a negative one from the end); IndexError if none."""
        index = int(index)
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(f"run {index} of a campaign of {len(self)} runs")
        return index

    def _coordinates(self, index: int) -> tuple[int, int, int | None]:
        """(scenario, sweep point, Monte Carlo run or None) of run `index` (0 <= index)."""
        scenario = bisect.bisect_right(self._offsets, index) - 1
        within = index - self._offsets[scenario]
        point, mc_run = divmod(within, self.runs_per_point[scenario])
        has_mc = self.scenarios[scenario].scenario.montecarlo is not None
        return scenario, point, mc_run if has_mc else None

    def _grid_point(self, point: int) -> SweepPoint:
        """Point `point` of the sweep grid (the first sweep varies slowest)."""
        choices = []
        for sweep in reversed(self.sweeps):
            point, k = divmod(point, len(sweep.texts))
            choices.append(k)
        chosen = list(zip(self.sweeps, reversed(choices)))
        return SweepPoint(tuple(f"{s.path}={s.texts[k]}" for s, k in chosen),
                          tuple((s.path, s.values[k]) for s, k in chosen))

    @functools.lru_cache(maxsize=16)  # runs come in order: a point's runs reuse its scenario
    def _point(self, scenario: int, point: int) -> tuple[dict[str, Any], LoadedScenario | None,
                                                          str]:
        nominal = self.scenarios[scenario]
        inputs, swept, problem = _point_case(nominal, self._grid_point(point), self.overrides)
        return dict(inputs), swept, problem

    @functools.lru_cache(maxsize=16)
    def _nominal_values(self, scenario: int, point: int) -> dict[str, Any]:
        return nominal_values(self._point(scenario, point)[1])

    def __hash__(self) -> int:  # lru_cache keys on self: identity, as for any object
        return id(self)

    def __eq__(self, other: object) -> bool:
        return self is other


def plan_campaign(sources: list[str], sweeps: list[Sweep], out_dir: Path,
                  overrides: list[str] | tuple[str, ...] = ()) -> CampaignPlan:
    """Every run: each scenario (with the `--set` overrides) x each sweep point x each Monte
    Carlo run, made on demand (CampaignPlan). A scenario that does not load, or a sweep of a
    field it does not have, is bad input (ScenarioError); a run whose own scenario is invalid
    is planned as a failed run."""
    overrides = tuple(overrides)
    scenarios = [load_scenario(source, overrides) for source in sources]
    _refuse_duplicate_names(scenarios)
    _refuse_repeated_paths(sweeps)
    _refuse_sweeping_the_run_count(sweeps)
    for nominal in scenarios:
        _check_sweep_paths(nominal, sweeps, overrides)
    plan = CampaignPlan(scenarios, sweeps, out_dir, overrides)
    if plan._offsets[-1] > MAX_RUNS:
        raise ScenarioError(SWEEP_LABEL, [Problem("", (
            f"{plan._offsets[-1]:.3g} runs (scenarios x sweep points x Monte Carlo runs): a "
            f"run's index is a 64-bit integer (at most {MAX_RUNS:.3g} runs)"))])
    return plan


def _refuse_duplicate_names(scenarios: list[LoadedScenario]) -> None:
    seen: dict[str, str] = {}
    for loaded in scenarios:
        name = loaded.scenario.name
        if name in seen:
            raise ScenarioError(loaded.source, [Problem("name", f"{name!r} is also the name "
                                                        f"of {seen[name]}; run ids would clash")])
        seen[name] = loaded.source


Case = tuple[dict[str, Any], LoadedScenario | None, str]


def _refuse_sweeping_the_run_count(sweeps: list[Sweep]) -> None:
    """Every sweep point has the same Monte Carlo runs (that is what makes the plan
    addressable without building it): `montecarlo.runs` takes one value at most."""
    for sweep in sweeps:
        if _is_run_count(sweep) and len(set(sweep.texts)) > 1:
            raise ScenarioError(SWEEP_LABEL, [Problem(sweep.path, (
                "the number of Monte Carlo runs cannot be swept over several values (every "
                "sweep point has the same runs): one campaign per value, each with "
                "--set montecarlo.runs=N"))])


def _check_sweep_paths(nominal: LoadedScenario, sweeps: list[Sweep],
                       overrides: tuple[str, ...]) -> None:
    """A sweep of a field the scenario does not have (or that is not in the format) would
    fail every point: bad input, found before anything runs."""
    for sweep in sweeps:
        try:
            load_scenario(nominal.source, overrides + (f"{sweep.path}={sweep.texts[0]}",))
        except ScenarioError as err:
            bad = [p for p in err.problems if p.reason.startswith("--set") or (
                "unknown key" in p.reason and sweep.path.startswith(p.path))]
            if bad:
                raise ScenarioError(nominal.source, [Problem(p.path, p.reason.replace(
                    f"--set '{sweep.path}={sweep.texts[0]}'", f"--sweep {sweep.path}").replace(
                    "(set by --set)", "(swept by --sweep)")) for p in bad]) from None


def _point_case(nominal: LoadedScenario, point: SweepPoint,
                overrides: tuple[str, ...] = ()) -> Case:
    """One sweep point: its table inputs and its scenario (None and why, if invalid)."""
    inputs = {"scenario": nominal.scenario.name}
    for path, value in point.values:
        inputs.update(value_columns(path, value))
    try:  # exactly as `run --set` does
        swept = load_scenario(nominal.source, overrides + tuple(point.overrides))
    except ScenarioError as err:
        # the loader marks what `--set` changed; here the sweep did
        return inputs, None, _reason(err).replace("(set by --set)", "(set by --sweep)")
    return inputs, swept, ""


def _runs_per_point(loaded: LoadedScenario, sweeps: list[Sweep]) -> int:
    """Runs of each sweep point: the Monte Carlo table's (a one-value sweep of
    montecarlo.runs sets it for every point, as --set would), or one plain run."""
    montecarlo = loaded.scenario.montecarlo
    if montecarlo is None:
        return 1
    for sweep in sweeps:
        value = sweep.values[0]
        if _is_run_count(sweep) and isinstance(value, int) and not isinstance(value, bool) \
                and value >= 1:
            return value  # an invalid value fails each point's runs, named by the loader
    return montecarlo.runs


def _is_run_count(sweep: Sweep) -> bool:
    return sweep.path.replace(" ", "") == "montecarlo.runs"


def _with_run(inputs: dict[str, Any], run: int | None) -> dict[str, Any]:
    return dict(inputs) if run is None else {**inputs, "mc_run": run}


def _dispersed_case(inputs: dict[str, Any], swept: LoadedScenario,
                    values: DispersedValues) -> Case:
    inputs = {**inputs, "mc_run": values.run}
    for path, value in values.values.items():
        inputs.update(value_columns(path, value))
    try:
        return inputs, dispersed_scenario(swept, values), ""
    except ScenarioError as err:
        return inputs, None, _reason(err)


def _reason(err: ScenarioError) -> str:
    """A ScenarioError on one line, for the table: `invalid scenario: path: reason; ...`."""
    details = "; ".join(f"{p.path or '(file)'}: {p.reason}" for p in err.problems)
    return f"invalid scenario: {details}"


def _planned(run_id: str, inputs: dict[str, Any], loaded: LoadedScenario | None, problem: str,
             out_dir: Path) -> PlannedRun:
    if loaded is None:
        return PlannedRun(run_id, inputs, None, problem)
    attrs = {"scenario_source": loaded.source, "campaign_run_id": run_id}
    if "mc_run" in inputs:
        attrs["montecarlo_run"] = int(inputs["mc_run"])
    path = str(out_dir / RUNS_DIR / f"{run_id}.h5")
    return PlannedRun(run_id, inputs, RunTask(run_id, path, loaded.toml_text, loaded.sha256,
                                              attrs))
