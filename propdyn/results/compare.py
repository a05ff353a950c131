"""Compare two result files dataset by dataset (regression checks, cross-platform runs).

An element matches when `|a - b| <= atol + rtol * |b|` (numpy.allclose: `b` is the reference;
NaN matches NaN at the same place). Every series, `/time` and each key figure of `/summary`
(`summary/<key>`) is compared; a dataset present in one file only, a shape or a units
difference is a mismatch too. Data are read in blocks of samples, so memory stays bounded.

Attitudes (MRP series `.../sigma_*`) are compared as the angle of the rotation between the
two attitudes [rad], matching when it is <= atol + rtol: their components are not comparable
(sigma and its shadow set describe one attitude, and differ by up to 2).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from propdyn.results.hdf5 import TIME, ResultFile, open_result
from propdyn.results.rotations import angle_between_deg

DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-9
BLOCK_ROWS = 65536

MATCH = "match"
MISMATCH = "mismatch"          # values beyond tolerance
SHAPE = "shape mismatch"
UNITS = "units mismatch"
ONLY_IN_A = "only in A"
ONLY_IN_B = "only in B"
ROTATION_ANGLE = "rad (rotation angle)"


@dataclass(frozen=True)
class DatasetComparison:
    """One dataset: verdict, worst differences and how many elements are out of tolerance."""

    name: str
    status: str
    units: str = ""
    shape_a: tuple[int, ...] | None = None
    shape_b: tuple[int, ...] | None = None
    max_abs: float = 0.0    # worst |a - b|
    max_rel: float = 0.0    # worst |a - b| / |b| over elements where b != 0
    mismatched: int = 0     # elements outside atol + rtol |b|
    elements: int = 0

    @property
    def ok(self) -> bool:
        return self.status == MATCH


@dataclass(frozen=True)
class ComparisonReport:
    a: Path
    b: Path
    rtol: float
    atol: float
    datasets: list[DatasetComparison]
    notes: list[str] = field(default_factory=list)  # differences that are not mismatches

    @property
    def ok(self) -> bool:
        return all(d.ok for d in self.datasets)

    @property
    def mismatches(self) -> list[DatasetComparison]:
        return [d for d in self.datasets if not d.ok]

    @property
    def lengths(self) -> tuple[int, int] | None:
        """(samples in A, samples in B) when the runs have different lengths, else None."""
        time = next((d for d in self.datasets if d.name == TIME), None)
        if time is None or time.status != SHAPE or not time.shape_a or not time.shape_b:
            return None
        return time.shape_a[0], time.shape_b[0]

    def only_longer(self, d: DatasetComparison) -> bool:
        """A shape mismatch that is only the difference in length of the two runs."""
        lengths = self.lengths
        return (lengths is not None and d.status == SHAPE and d.shape_a is not None
                and d.shape_b is not None and (d.shape_a[0], d.shape_b[0]) == lengths
                and d.shape_a[1:] == d.shape_b[1:])


def compare_results(a: str | os.PathLike, b: str | os.PathLike, rtol: float = DEFAULT_RTOL,
                    atol: float = DEFAULT_ATOL) -> ComparisonReport:
    """Compare result files `a` and `b` (the reference). Unreadable files raise
    ResultFileError; failed runs are refused (their status already says they differ)."""
    with open_result(a) as file_a, open_result(b) as file_b:
        names = _union(list(file_a.layout), list(file_b.layout))
        datasets = [_compare_series(TIME, file_a, file_b, rtol, atol, "s")]
        datasets += [_compare_named(name, file_a, file_b, rtol, atol) for name in names]
        datasets += _compare_summaries(file_a.summary(), file_b.summary(), rtol, atol)
        notes = _provenance_notes(file_a, file_b)
    return ComparisonReport(Path(a), Path(b), rtol, atol, datasets, notes)


def _union(first: list[str], second: list[str]) -> list[str]:
    return first + [name for name in second if name not in first]


def _compare_named(name, file_a: ResultFile, file_b: ResultFile, rtol, atol):
    spec_a, spec_b = file_a.layout.get(name), file_b.layout.get(name)
    if spec_a is None or spec_b is None:
        status = ONLY_IN_B if spec_a is None else ONLY_IN_A
        return DatasetComparison(name, status, units=(spec_a or spec_b).units)
    if spec_a.units != spec_b.units:
        return DatasetComparison(name, UNITS, units=f"{spec_a.units} vs {spec_b.units}")
    if is_attitude(name, spec_a.shape):
        return _compare_attitude(name, file_a, file_b, rtol, atol)
    return _compare_series(name, file_a, file_b, rtol, atol, spec_a.units)


def is_attitude(name: str, shape: tuple[int, ...]) -> bool:
    """An MRP series: `hub/sigma_BN`, `control/sigma_BR`, ..."""
    return name.rpartition("/")[2].startswith("sigma_") and tuple(shape) == (3,)


def _compare_attitude(name, file_a: ResultFile, file_b: ResultFile, rtol, atol):
    """The rotation angle between the attitudes of A and B, sample by sample [rad]."""
    shape_a, shape_b = file_a.handle[name].shape, file_b.handle[name].shape
    if shape_a != shape_b:
        return DatasetComparison(name, SHAPE, ROTATION_ANGLE, shape_a, shape_b)
    worst, bad = 0.0, 0
    for start in range(0, shape_a[0], BLOCK_ROWS):
        rows = slice(start, start + BLOCK_ROWS)
        angle = np.radians(angle_between_deg(file_a.read(name, rows), file_b.read(name, rows)))
        angle = np.where(np.isnan(angle), np.inf, angle)
        worst = max(worst, float(angle.max(initial=0.0)))
        bad += int(np.count_nonzero(angle > atol + rtol))
    return DatasetComparison(name, MATCH if bad == 0 else MISMATCH, ROTATION_ANGLE, shape_a,
                             shape_b, worst, worst, bad, shape_a[0])


def _compare_series(name, file_a: ResultFile, file_b: ResultFile, rtol, atol, units):
    shape_a, shape_b = file_a.handle[name].shape, file_b.handle[name].shape
    if shape_a != shape_b:
        return DatasetComparison(name, SHAPE, units, shape_a, shape_b)
    totals = _Worst()
    for start in range(0, shape_a[0] if shape_a else 0, BLOCK_ROWS):
        rows = slice(start, start + BLOCK_ROWS)
        totals.add(file_a.read(name, rows), file_b.read(name, rows), rtol, atol)
    status = MATCH if totals.mismatched == 0 else MISMATCH
    return DatasetComparison(name, status, units, shape_a, shape_b, totals.max_abs,
                             totals.max_rel, totals.mismatched, totals.elements)


def _compare_summaries(summary_a, summary_b, rtol, atol) -> list[DatasetComparison]:
    found = []
    for key in _union(list(summary_a), list(summary_b)):
        name = f"summary/{key}"
        if key not in summary_a or key not in summary_b:
            found.append(DatasetComparison(name, ONLY_IN_B if key not in summary_a else ONLY_IN_A))
            continue
        worst = _Worst()
        worst.add(np.array([summary_a[key]]), np.array([summary_b[key]]), rtol, atol)
        status = MATCH if worst.mismatched == 0 else MISMATCH
        found.append(DatasetComparison(name, status, "", (), (), worst.max_abs, worst.max_rel,
                                       worst.mismatched, 1))
    return found


class _Worst:
    """Running worst differences over the blocks of one dataset."""

    def __init__(self) -> None:
        self.max_abs = self.max_rel = 0.0
        self.mismatched = self.elements = 0

    def add(self, a: np.ndarray, b: np.ndarray, rtol: float, atol: float) -> None:
        both_nan = np.isnan(a) & np.isnan(b)
        diff = np.where(both_nan, 0.0, np.abs(a - b))
        diff = np.where(np.isnan(diff), np.inf, diff)  # NaN on one side only: worst possible
        nonzero = np.abs(b) > 0
        rel = diff[nonzero] / np.abs(b[nonzero])
        close = np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True)
        self.max_abs = max(self.max_abs, float(diff.max(initial=0.0)))
        self.max_rel = max(self.max_rel, float(rel.max(initial=0.0)))
        self.mismatched += int(close.size - np.count_nonzero(close))
        self.elements += int(close.size)


def _provenance_notes(file_a: ResultFile, file_b: ResultFile) -> list[str]:
    notes = []
    for key in ("scenario_sha256", "propdyn_version"):
        value_a, value_b = file_a.attrs.get(key), file_b.attrs.get(key)
        if value_a != value_b:
            notes.append(f"{key} differs: {_short(value_a)} vs {_short(value_b)}")
    return notes


def _short(value: object) -> str:
    text = str(value)
    return text[:12] + "..." if len(text) > 16 else text  # a sha256 prefix tells them apart
