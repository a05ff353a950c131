"""campaign.csv: one row per run, from its result file; written whole or not at all."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from propdyn.results.hdf5 import STATUS_FAILED, ResultFileError, open_result

TABLE_NAME = "campaign.csv"
FIRST_COLUMNS = ("run_id", "status", "message")


def result_row(path: Path) -> dict[str, Any]:
    """Status, message, wall time and key metrics of a result file, as table columns."""
    try:
        with open_result(path, allow_failed=True) as stored:
            row = {"status": stored.status, "message": str(stored.attrs["message"]),
                   "wall_seconds": float(stored.attrs["wall_seconds"])}
            row.update(stored.summary())
            row.update(_final_state_metrics(stored))
    except ResultFileError as err:
        return {"status": STATUS_FAILED, "message": f"unreadable result: {err.reason}"}
    return row


def _final_state_metrics(stored) -> dict[str, float]:
    """Figures of the last sample that the engine's summary does not give."""
    n = stored.length()
    if n == 0:
        return {}
    last = slice(n - 1, n)
    metrics = {}
    if "hub/omega_BN_B" in stored.layout:
        metrics["final_angular_rate"] = float(np.linalg.norm(stored.read("hub/omega_BN_B", last)))
    if "control/sigma_BR" in stored.layout:  # principal angle of the MRP: 4 atan |sigma|
        sigma = float(np.linalg.norm(stored.read("control/sigma_BR", last)))
        metrics["final_attitude_error_deg"] = math.degrees(4.0 * math.atan(sigma))
    return metrics


def write_table(rows: list[dict[str, Any]], path: Path) -> None:
    """campaign.csv, written to a temporary name and renamed: a reader never sees half."""
    columns = _columns(rows)
    temporary = path.with_name(f".{path.name}.partial-{os.getpid()}")
    with open(temporary, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, columns, restval="")
        writer.writeheader()
        writer.writerows({k: _cell(v) for k, v in row.items()} for row in rows)
    os.replace(temporary, path)


def _columns(rows: list[dict[str, Any]]) -> list[str]:
    """run_id, status, message; the inputs; wall_seconds; the metrics, in first-seen order."""
    inputs, metrics = {}, {}
    for row in rows:
        before_wall = True
        for key in row:
            if key == "wall_seconds":
                before_wall = False
            elif key not in FIRST_COLUMNS:
                (inputs if before_wall else metrics)[key] = None
    return [*FIRST_COLUMNS, *inputs, "wall_seconds", *metrics]


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value)  # the exact double, read back identical
    if isinstance(value, str):
        return " ".join(value.split())  # one line per run, whatever the message
    return value
