"""Plan a campaign: every scenario x sweep point x Monte Carlo run, as plain tasks.

A scenario that does not load is bad input (ScenarioError); a run whose own (swept or
dispersed) scenario is invalid is planned as a failed run with the reason.
"""

from __future__ import annotations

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
from propdyn.campaigns.sweeps import Sweep, SweepPoint, sweep_grid
from propdyn.scenarios.errors import Problem, ScenarioError
from propdyn.scenarios.load import LoadedScenario, load_scenario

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


def plan_campaign(sources: list[str], sweeps: list[Sweep], out_dir: Path,
                  overrides: list[str] | tuple[str, ...] = ()) -> list[PlannedRun]:
    """Every run: each scenario (with the `--set` overrides) x each sweep point x each Monte
    Carlo run. A scenario that does not load, or a sweep of a field it does not have, is bad
    input (ScenarioError); a run whose own scenario is invalid is planned as a failed run."""
    overrides = tuple(overrides)
    scenarios = [load_scenario(source, overrides) for source in sources]
    _refuse_duplicate_names(scenarios)
    for nominal in scenarios:
        _check_sweep_paths(nominal, sweeps, overrides)
    grid = sweep_grid(sweeps)
    plan = []
    for nominal in scenarios:
        prefix = SINGLE_SCENARIO_PREFIX if len(scenarios) == 1 else nominal.scenario.name
        cases = [case for point in grid for case in _cases(nominal, point, overrides)]
        digits = max(MIN_ID_DIGITS, len(str(len(cases) - 1)))
        for index, (inputs, loaded, problem) in enumerate(cases):
            run_id = f"{prefix}-{index:0{digits}d}"
            plan.append(_planned(run_id, inputs, loaded, problem, out_dir))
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


def _cases(nominal: LoadedScenario, point: SweepPoint,
           overrides: tuple[str, ...] = ()) -> list[Case]:
    """The runs of one sweep point: its Monte Carlo runs, or the point itself."""
    inputs = {"scenario": nominal.scenario.name}
    for path, value in point.values:
        inputs.update(value_columns(path, value))
    try:  # exactly as `run --set` does
        swept = load_scenario(nominal.source, overrides + tuple(point.overrides))
    except ScenarioError as err:
        # the loader marks what `--set` changed; here the sweep did
        reason = _reason(err).replace("(set by --set)", "(set by --sweep)")
        return [(_with_run(inputs, k), None, reason) for k in _mc_runs(nominal)]
    if swept.scenario.montecarlo is None:
        return [(inputs, swept, "")]
    nominal_of_point = nominal_values(swept)
    return [_dispersed_case(inputs, swept, draw_values(swept.scenario.montecarlo,
                                                       nominal_of_point, k))
            for k in range(swept.scenario.montecarlo.runs)]


def _mc_runs(loaded: LoadedScenario) -> list[int | None]:
    """The Monte Carlo run indices of a scenario; [None]: one plain run."""
    montecarlo = loaded.scenario.montecarlo
    return list(range(montecarlo.runs)) if montecarlo is not None else [None]


def _with_run(inputs: dict[str, Any], run: int | None) -> dict[str, Any]:
    return inputs if run is None else {**inputs, "mc_run": run}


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
