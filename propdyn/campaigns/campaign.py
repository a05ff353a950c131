"""A campaign: plan the runs, execute them on a backend, keep the output folder consistent.

    plan = plan_campaign(["gps-slosh"], [parse_sweep("tank[0].mass=20,30")])
    with make_backend(workers=2) as backend: ...
    summary = run_campaign(plan, Path("out"), backend)

The output folder (docs/campaigns.md, the contract of docs/scenario-format.md):
`runs/<run-id>.h5`, one result per run, each written by `HDF5Sink` under a hidden temporary
name and renamed when the run ends, so a file at a final name is always whole; and
`campaign.csv`, one row per run. A run that fails (invalid dispersed scenario, engine error,
dead worker) is a row saying why; the others go on; `campaign.json`, the campaign's identity
(a hash of every run's scenario text, and the command's scenarios, sweeps and overrides).
An interruption (SIGINT, SIGTERM) stops submitting and asks the running runs to stop: each
ends within about a second as a failed result ("interrupted") with its samples (on a local
pool; Dask runs finish); a second one kills them, and their partial files are removed.
`resume=True` continues the same campaign only (another identity is refused, both named),
keeps the runs whose file is complete and holds the same scenario text, and redoes the others.

The code: plan.py (the runs), execute.py (running them), table.py (campaign.csv); the
names are re-exported here.
"""

from __future__ import annotations

from propdyn.campaigns.execute import (  # noqa: F401
    LOCK_NAME,
    POLL_INTERVAL,
    STATUS_NOT_RUN,
    TABLE_WRITE_INTERVAL,
    CampaignError,
    CampaignSummary,
    RunOutcome,
    StopRequest,
    Tally,
    campaign_identity,
    check_output_folder,
    check_room,
    room_needed,
    execute_run,
    is_complete,
    run_campaign,
)
from propdyn.campaigns.plan import (  # noqa: F401
    MIN_ID_DIGITS,
    RUNS_DIR,
    CampaignPlan,
    SINGLE_SCENARIO_PREFIX,
    PlannedRun,
    RunTask,
    plan_campaign,
)
from propdyn.campaigns.table import (  # noqa: F401
    FIRST_COLUMNS,
    TABLE_NAME,
    result_row,
    write_table,
)
from propdyn.results.hdf5 import STATUS_COMPLETE, STATUS_FAILED  # noqa: F401
