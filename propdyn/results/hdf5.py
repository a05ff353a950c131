"""The result file: an HDF5 sink that streams a run to disk, and a validating reader.

Layout (the public contract, see docs/results.md): root attributes with the provenance, the
run status and the integrator statistics; `/time`; one dataset per series at its name
(`hub/r_BN_N`, `tank/main/mass`, ...), time on the first axis, a `units` and a `description`
attribute on each; `/summary` holds the key figures as attributes.

The writer never holds the run: it buffers at most `buffer_rows` samples, then appends them to
chunked, compressed, resizable datasets. It writes to a hidden temporary name in the target
directory and renames it over the final name only when the run has ended (complete or failed),
so a file at the final name is always whole, and its `status` says how the run ended.
"""

from __future__ import annotations

import math
import os
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np

from propdyn import __version__
from propdyn.engine.output import Result, RunStats, SeriesSpec
from propdyn.results.units import is_count, summary_unit

FORMAT = 1
SUMMARY_GROUP = "summary"
SUMMARY_UNITS = "units"  # /summary/units: one string attribute per key figure
TIME = "time"
STATUS_RUNNING = "running"  # only ever seen in a temporary file (a crashed writer's leftovers)
STATUS_COMPLETE = "complete"
STATUS_FAILED = "failed"

REQUIRED_ROOT_ATTRS = (
    "propdyn_version", "format", "scenario_toml", "scenario_sha256", "created_utc",
    "status", "message", "rhs_evaluations", "steps", "rejected_steps", "wall_seconds",
)
STAT_ATTRS = ("rhs_evaluations", "steps", "rejected_steps", "wall_seconds", "segments")

# gzip (not lzf) because other tools (MATLAB, HDFView, netCDF readers) all read it.
COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True,
               "fletcher32": True}  # checksum: a damaged chunk is an error, not bad data
CHUNK_BYTES = 64 * 1024  # HDF5 chunk target: big enough to compress, small enough to cache


class ResultFileError(Exception):
    """A result file that cannot be used: names the file and why, for users, no traceback."""

    def __init__(self, file: str | os.PathLike, reason: str):
        self.file = str(file)
        self.reason = reason
        super().__init__(f"{self.file}: {reason}")


@dataclass
class StoredResult(Result):
    """A `Result` read from a file, with the file's path and root attributes (provenance)."""

    path: Path | None = None
    attrs: dict[str, object] = field(default_factory=dict)

    @property
    def scenario_toml(self) -> str:
        return str(self.attrs.get("scenario_toml", ""))

    def to_dataframe(self, group: str | None = None):
        """pandas table of a group's series, indexed by time (propdyn.results.tables)."""
        from propdyn.results.tables import to_dataframe
        return to_dataframe(self, group)

    def to_xarray(self, group: str | None = None):
        """xarray Dataset of a group's series on the time coordinate (results.tables)."""
        from propdyn.results.tables import to_xarray
        return to_xarray(self, group)


def temporary_path(final: Path, pid: int | None = None) -> Path:
    """Hidden sibling of `final` (same directory, so the rename is atomic)."""
    pid = os.getpid() if pid is None else pid
    return final.with_name(f".{final.stem}.partial-{pid}.h5")


def chunk_rows(sample_shape: tuple[int, ...]) -> int:
    values_per_sample = math.prod(sample_shape) if sample_shape else 1
    return max(1, CHUNK_BYTES // (8 * values_per_sample))


class HDF5Sink:
    """A `Sink` that writes the result file of the contract (see module docstring)."""

    def __init__(self, path: str | os.PathLike, scenario_toml: str, scenario_sha256: str,
                 extra_attrs: dict[str, object] | None = None, buffer_rows: int = 4096):
        self.path = Path(path)
        self.temp_path = temporary_path(self.path)
        self._root_attrs = {
            "propdyn_version": __version__,
            "format": FORMAT,
            "scenario_toml": scenario_toml,
            "scenario_sha256": scenario_sha256,
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            **(extra_attrs or {}),
        }
        self._buffer_rows = buffer_rows
        self._file: h5py.File | None = None
        self._layout: dict[str, SeriesSpec] = {}
        self._buffer: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []
        self._buffered = 0
        self.status: str | None = None  # None until begin; then running, complete or failed
        self.message = ""  # why the run failed, once it has

    @property
    def closed(self) -> bool:
        return self.status in (STATUS_COMPLETE, STATUS_FAILED)

    # -- Sink protocol -------------------------------------------------------------------------
    def begin(self, layout: dict[str, SeriesSpec]) -> None:
        if self._file is not None:
            raise RuntimeError(f"{self.path}: begin called twice")
        self._open()
        self._layout = dict(layout)
        self._create_dataset(TIME, SeriesSpec((), "s", "simulation time"))
        for name, spec in self._layout.items():
            self._create_dataset(name, spec)

    def append(self, time: np.ndarray, data: dict[str, np.ndarray]) -> None:
        time = np.asarray(time, dtype=float).reshape(-1)
        chunk = {name: self._checked(name, data, len(time)) for name in self._layout}
        self._buffer.append((time, chunk))
        self._buffered += len(time)
        if self._buffered >= self._buffer_rows:
            self._flush_buffer()

    def finish(self, stats: RunStats, summary: dict[str, float]) -> None:
        self._close(STATUS_COMPLETE, "", stats, summary)

    def fail(self, message: str, stats: RunStats, summary: dict[str, float]) -> None:
        self._close(STATUS_FAILED, message, stats, summary)

    # -- internals -----------------------------------------------------------------------------
    def _open(self) -> None:
        # track_order: readers list the series in the order the engine announced them
        self._file = h5py.File(self.temp_path, "w", track_order=True)
        self._file.attrs.update(self._root_attrs)
        self._file.attrs["status"] = STATUS_RUNNING
        self._file.attrs["message"] = ""
        self.status = STATUS_RUNNING

    def _create_dataset(self, name: str, spec: SeriesSpec) -> None:
        shape = tuple(spec.shape)
        parent, _, leaf = name.rpartition("/")
        dataset = self._group(parent).create_dataset(
            leaf, shape=(0, *shape), maxshape=(None, *shape), dtype="f8",
            chunks=(chunk_rows(shape), *shape), **COMPRESSION)
        dataset.attrs["units"] = spec.units
        dataset.attrs["description"] = spec.description
        # /time is an HDF5 dimension scale, attached to every scalar series: netCDF readers
        # (xarray's h5netcdf engine) see a `time` coordinate. Not to vectors and matrices:
        # their other axes would need scale datasets of their own, which are not time series.
        if name == TIME:
            dataset.make_scale(TIME)
        elif not shape:
            dataset.dims[0].attach_scale(self._file[TIME])

    def _group(self, path: str) -> h5py.Group:
        group = self._file
        for part in filter(None, path.split("/")):
            group = group[part] if part in group else group.create_group(part, track_order=True)
        return group

    def _checked(self, name: str, data: dict[str, np.ndarray], rows: int) -> np.ndarray:
        if name not in data:
            raise ValueError(f"{self.path}: chunk lacks series {name!r}")
        values = np.asarray(data[name], dtype=float)
        expected = (rows, *self._layout[name].shape)
        if values.shape != expected:
            raise ValueError(f"{self.path}: series {name!r} chunk has shape {values.shape}, "
                             f"expected {expected}")
        return values

    def _flush_buffer(self) -> None:
        if not self._buffer:
            return
        time = np.concatenate([t for t, _ in self._buffer])
        self._extend(TIME, time)
        for name in self._layout:
            self._extend(name, np.concatenate([chunk[name] for _, chunk in self._buffer]))
        self._buffer.clear()
        self._buffered = 0

    def _extend(self, name: str, values: np.ndarray) -> None:
        dataset = self._file[name]
        start = dataset.shape[0]
        dataset.resize(start + len(values), axis=0)
        dataset[start:] = values

    def _close(self, status: str, message: str, stats: RunStats, summary: dict[str, float]):
        if self.closed:
            raise RuntimeError(f"{self.path}: the run was already closed ({self.status})")
        if self._file is None:  # failed before begin: still leave a file saying so
            self._open()
            self._create_dataset(TIME, SeriesSpec((), "s", "simulation time"))
        self._flush_buffer()
        self._write_end_attrs(status, message, stats, summary)
        self._file.flush()
        self._file.close()
        os.replace(self.temp_path, self.path)
        self.status, self.message = status, message

    def _write_end_attrs(self, status, message, stats: RunStats, summary) -> None:
        attrs = self._file.attrs
        attrs["status"] = status
        attrs["message"] = message
        attrs["rhs_evaluations"] = int(stats.rhs_evaluations)
        attrs["steps"] = int(stats.steps)
        attrs["rejected_steps"] = int(stats.rejected_steps)
        attrs["wall_seconds"] = float(stats.wall_seconds)
        attrs["segments"] = int(stats.segments)
        attrs["events"] = np.array([str(e) for e in stats.events], dtype=h5py.string_dtype())
        group = self._group(SUMMARY_GROUP)  # key figures in the order the engine gives them
        units = group.require_group(SUMMARY_UNITS)  # /summary/units: the unit of each key
        for key, value in summary.items():
            count = is_count(key) and math.isfinite(value) and float(value).is_integer()
            group.attrs[key] = int(value) if count else float(value)
            units.attrs[key] = summary_unit(key)


# -- reading ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ResultFile:
    """An open, validated result file: root attributes and the series layout, data on demand."""

    path: Path
    handle: h5py.File
    attrs: dict[str, object]
    layout: dict[str, SeriesSpec]

    @property
    def status(self) -> str:
        return str(self.attrs["status"])

    def summary(self) -> dict[str, float]:
        group = self.handle.get(SUMMARY_GROUP)
        return {} if group is None else {k: float(v) for k, v in group.attrs.items()}

    def read(self, name: str, rows: slice = slice(None)) -> np.ndarray:
        """Samples of one series (or of `time`); corrupt data raises ResultFileError."""
        try:
            return np.asarray(self.handle[name][rows], dtype=float)
        except (OSError, KeyError, ValueError) as exc:
            raise ResultFileError(self.path, f"cannot read dataset /{name}: {exc}") from None

    def length(self) -> int:
        return int(self.handle[TIME].shape[0])


@contextmanager
def open_result(path: str | os.PathLike, allow_failed: bool = False) -> Iterator[ResultFile]:
    """Open and validate a result file; any problem is a ResultFileError naming the file."""
    path = Path(path)
    handle = _open_hdf5(path)
    try:
        yield _validated(path, handle, allow_failed)
    finally:
        handle.close()


def read_result(path: str | os.PathLike, allow_failed: bool = False) -> StoredResult:
    """The whole run in memory. A file whose status is not `complete` is refused unless
    `allow_failed` (a failed run keeps its data up to the failure)."""
    with open_result(path, allow_failed) as stored:
        series = {name: stored.read(name) for name in stored.layout}
        return StoredResult(
            time=stored.read(TIME), series=series, layout=stored.layout,
            stats=_stats(stored.attrs), summary=stored.summary(), status=stored.status,
            message=str(stored.attrs["message"]), path=path, attrs=stored.attrs)


def _open_hdf5(path: Path) -> h5py.File:
    if not path.exists():
        raise ResultFileError(path, "no such file")
    if path.is_dir():
        raise ResultFileError(path, "is a directory, not a result file")
    try:
        if not h5py.is_hdf5(path):
            raise ResultFileError(path, "not an HDF5 file")
        return h5py.File(path, "r")
    except OSError as exc:
        raise ResultFileError(path, f"unreadable HDF5 file (truncated or corrupt): {exc}") \
            from None


def _validated(path: Path, handle: h5py.File, allow_failed: bool) -> ResultFile:
    try:
        attrs = _root_attrs(path, handle)
        _check_status(path, attrs, allow_failed)
        layout = _layout(path, handle)
    except (OSError, RuntimeError, KeyError) as exc:  # damaged metadata inside a valid header
        raise ResultFileError(path, f"corrupt result file: {exc}") from None
    return ResultFile(path, handle, attrs, layout)


def _root_attrs(path: Path, handle: h5py.File) -> dict[str, object]:
    attrs = {key: _plain(value) for key, value in handle.attrs.items()}
    missing = [key for key in REQUIRED_ROOT_ATTRS if key not in attrs]
    if missing:
        raise ResultFileError(path, "not a propdyn result file: missing root attribute(s) "
                                    + ", ".join(missing))
    if attrs["format"] != FORMAT:
        raise ResultFileError(path, f"unsupported result format {attrs['format']!r} "
                                    f"(this propdyn reads format {FORMAT})")
    return attrs


def _check_status(path: Path, attrs: dict[str, object], allow_failed: bool) -> None:
    status, message = attrs["status"], attrs["message"]
    if status == STATUS_COMPLETE or (allow_failed and status == STATUS_FAILED):
        return
    detail = f": {message}" if message else ""
    raise ResultFileError(path, f"run status is {status!r}, not 'complete'{detail}")


def _layout(path: Path, handle: h5py.File) -> dict[str, SeriesSpec]:
    if TIME not in handle or not isinstance(handle[TIME], h5py.Dataset):
        raise ResultFileError(path, "no /time dataset")
    n = handle[TIME].shape[0] if handle[TIME].ndim == 1 else None
    if n is None:
        raise ResultFileError(path, f"/time has shape {handle[TIME].shape}, expected (n,)")
    layout = {}
    for name, dataset in _datasets(handle):
        if "units" not in dataset.attrs:
            raise ResultFileError(path, f"dataset /{name} has no 'units' attribute")
        if dataset.ndim == 0 or dataset.shape[0] != n:
            raise ResultFileError(path, f"dataset /{name} has shape {dataset.shape}: its first "
                                        f"axis must be time ({n} samples)")
        if name != TIME:
            layout[name] = SeriesSpec(tuple(dataset.shape[1:]), str(_plain(dataset.attrs["units"])),
                                      str(_plain(dataset.attrs.get("description", ""))))
    return layout


def _datasets(group: h5py.Group, prefix: str = "") -> Iterator[tuple[str, h5py.Dataset]]:
    """Every dataset below `group`, in creation order (visititems would sort them by name)."""
    for key, obj in group.items():
        if isinstance(obj, h5py.Dataset):
            yield prefix + key, obj
        elif isinstance(obj, h5py.Group):
            yield from _datasets(obj, f"{prefix}{key}/")


def _stats(attrs: dict[str, object]) -> RunStats:
    events = attrs.get("events", [])
    return RunStats(
        rhs_evaluations=int(attrs["rhs_evaluations"]), steps=int(attrs["steps"]),
        rejected_steps=int(attrs["rejected_steps"]), wall_seconds=float(attrs["wall_seconds"]),
        segments=int(attrs.get("segments", 0)), events=[str(e) for e in np.atleast_1d(events)])


def _plain(value: object) -> object:
    """h5py attribute values as plain Python (bytes -> str, numpy scalars -> int/float)."""
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value
