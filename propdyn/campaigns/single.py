"""`propdyn run SCENARIO --mc-run K`: run K of the scenario's Monte Carlo table, alone.

The run's scenario is built exactly as the campaign builds it (`montecarlo_run`: the same
random stream, the same text), so its result is bit-identical to `runs/run-000K.h5` of a
`propdyn batch` of the same scenario with the same `--set` overrides. `propdyn run` calls
the two names below; nothing else of the campaign machinery is involved.
"""

from __future__ import annotations

import typer

from propdyn.campaigns.montecarlo import montecarlo_run
from propdyn.scenarios.load import LoadedScenario

MC_RUN_OPTION = typer.Option(
    None, "--mc-run", metavar="K", min=0,
    help="Run only Monte Carlo run K (0-based) of the scenario's \\[montecarlo] table, with "
         "the values a campaign draws for it.")


def select_mc_run(loaded: LoadedScenario, run: int | None) -> LoadedScenario:
    """The scenario itself without `--mc-run`; else its run `run` (ScenarioError when the
    scenario has no such run, or when the run's dispersed scenario is invalid)."""
    if run is None:
        return loaded
    dispersed, _ = montecarlo_run(loaded, run)
    return dispersed
