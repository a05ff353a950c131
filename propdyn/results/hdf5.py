"""The result file: an HDF5 sink that streams a run to disk, and a validating reader.

Layout (the public contract, see docs/results.md): root attributes with the provenance, the
run status and the integrator statistics; `/time`; one dataset per series at its name
(`hub/r_BN_N`, `tank/main/mass`, ...), time on the first axis, a `units` and a `description`
attribute on each; `/summary` holds the key figures as attributes.

The writer never holds the run: it buffers at most `buffer_rows` samples, then appends them to
chunked, compressed, resizable datasets. It writes to a hidden temporary name in the target
directory and renames it over the final name only when the run has ended (complete or failed),
so a file at the final name is always whole, and its `status` says how the run ended.

Output places (`check_target`, run before any simulation): a symbolic link is written through
(its target is replaced, the link stays); a device, FIFO, socket or folder is refused, never
replaced. A run that fails never replaces a complete result: the failed one is written beside
it (`<name>.failed.h5`, `HDF5Sink.path` says where). Hidden temporary files left by a killed
writer (its process is gone) are removed when the next run writes the same name. A write that
fails (disk full, file size limit) ends the run as a failed result holding no samples, written
once the partial file is gone.
"""

from __future__ import annotations

import errno
import hashlib
import math
import os
import re
import resource
import stat
import sys
import traceback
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
METADATA_BYTES_PER_DATASET = 4096  # chunk index and attributes added by one append, at most
CLOSING_RESERVE_BYTES = 256 * 1024  # kept free for closing the file (end attributes, summary)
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


class OutputPathError(Exception):
    """An output place that cannot be written: names it and why (bad input, exit 2)."""

    def __init__(self, file: str | os.PathLike, reason: str):
        self.file = str(file)
        self.reason = reason
        super().__init__(f"{self.file}: {reason}")


PARTIAL_MARK = ".partial-"
FAILED_SUFFIX = ".failed.h5"
_NON_REGULAR = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"),
                (stat.S_ISDIR, "a folder"))


def name_max(folder: Path) -> int:
    """The longest file name (bytes) the file system of `folder` takes."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def check_target(path: str | os.PathLike) -> Path:
    """The file a result at `path` really replaces (a symbolic link is followed), checked:
    not a device, FIFO, socket or folder; its folder exists and is writable; its name fits
    the file system. OutputPathError otherwise."""
    path = Path(path)
    longest = len(os.fsencode(path.name))
    if longest > name_max(path.parent if path.parent.is_dir() else Path(".")):
        raise OutputPathError(path, f"the file name is {longest} bytes long; this file system "
                                    f"takes at most {name_max(path.parent)}: give a shorter -o")
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise OutputPathError(path, f"cannot examine it: {exc.strerror}") from None
    for is_kind, kind in _NON_REGULAR if mode is not None else ():
        if is_kind(mode):
            via = f" (through the link to {target})" if target != path else ""
            raise OutputPathError(path, f"is {kind}{via}, not a regular file; a result is "
                                        "never written over it: give a file name")
    folder = target.parent
    if not folder.is_dir():
        raise OutputPathError(path, f"folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputPathError(path, f"folder {folder} is not writable")
    if mode is not None and not os.access(target, os.W_OK) and not os.access(folder, os.W_OK):
        raise OutputPathError(path, "is not writable")
    return target


def temporary_path(final: Path, pid: int | None = None) -> Path:
    """Hidden sibling of `final` (same directory, so the rename is atomic); a long name is
    shortened (with a hash of the whole) so that the hidden name fits the file system."""
    pid = os.getpid() if pid is None else pid
    tail = f"{PARTIAL_MARK}{pid}.h5"
    room = name_max(final.parent) - len(os.fsencode(tail)) - 1
    stem = final.stem
    if len(os.fsencode(stem)) > room:
        digest = hashlib.sha256(os.fsencode(stem)).hexdigest()[:12]
        stem = os.fsencode(stem)[:room - 13].decode("utf-8", "ignore") + "-" + digest
    return final.with_name(f".{stem}{tail}")


def stale_partials(final: Path) -> list[Path]:
    """Hidden temporary files of `final` whose writer process is gone."""
    pattern = temporary_path(final, 0).name.replace(f"{PARTIAL_MARK}0.h5", f"{PARTIAL_MARK}*.h5")
    stale = []
    for partial in final.parent.glob(pattern):
        pid = partial.name.rsplit(PARTIAL_MARK, 1)[-1].removesuffix(".h5")
        if pid.isdigit() and int(pid) != os.getpid() and not _process_alive(int(pid)):
            stale.append(partial)
    return stale


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def failed_beside(final: Path) -> Path:
    """Where a failed run goes when `final` holds a complete result."""
    return final.with_name(final.name.removesuffix(".h5") + FAILED_SUFFIX)


def holds_complete_result(path: Path) -> bool:
    try:
        with open_result(path):
            return True
    except ResultFileError:
        return False


class NonFiniteSample(ValueError):
    """A sample holds nan or inf: the run cannot be complete; names the dataset and time."""


class ResultWriteError(OSError):
    """Writing the result file failed (disk full, file size limit): the run cannot go on."""


def sample_count(duration: float, output_interval: float) -> int:
    """Samples a run stores: every output_interval from 0, and the end (engine's time grid)."""
    return int(math.floor(duration / output_interval)) + 2


def estimated_file_bytes(layout: dict[str, SeriesSpec], samples: int) -> int:
    """Upper bound of a result's size (uncompressed doubles): time plus every series."""
    values = 1 + sum(math.prod(spec.shape) if spec.shape else 1 for spec in layout.values())
    return 8 * values * samples


def chunk_rows(sample_shape: tuple[int, ...]) -> int:
    values_per_sample = math.prod(sample_shape) if sample_shape else 1
    return max(1, CHUNK_BYTES // (8 * values_per_sample))


class HDF5Sink:
    """A `Sink` that writes the result file of the contract (see module docstring)."""

    def __init__(self, path: str | os.PathLike, scenario_toml: str, scenario_sha256: str,
                 extra_attrs: dict[str, object] | None = None, buffer_rows: int = 4096):
        self.requested_path = Path(path)  # where the caller asked for the result
        self.path = check_target(self.requested_path)  # where it goes (a link: its target)
        self.temp_path = temporary_path(self.path)
        self.replaced_nothing_complete = True  # False: a failed run went beside a complete one
        self.progress = None  # optional callable(t): told the time of each sample appended
        # True (the CLI's runs): a nan or inf ends the run failed, naming the dataset; off for
        # writers of test files that hold nan on purpose
        self.refuse_non_finite = False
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
        self._write_error: OSError | None = None  # the file on disk is not to be trusted
        self._out_of_room: OSError | None = None  # no more samples fit; the file is whole
        self._last_time = 0.0  # of the last sample on disk
        self._appended_time = 0.0  # of the last sample handed over
        self._appended_any = False
        self._traceback = ""  # of an error that failed the run (not a stop request)
        self._non_finite: NonFiniteSample | None = None  # a complete result holds none
        self._bad_time = math.nan

    @property
    def closed(self) -> bool:
        return self.status in (STATUS_COMPLETE, STATUS_FAILED)

    @property
    def has_samples(self) -> bool:
        """Whether any sample has been handed to this result."""
        return self._appended_any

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
        if self._non_finite is not None:
            return  # the run is ending at its first non-finite sample: nothing after it
        if self.progress is not None and len(time):
            self.progress(float(time[-1]))  # may raise RunStopped: nothing is half-done yet
        if len(time):
            self._appended_time, self._appended_any = float(time[-1]), True
        if self._write_error is not None or self._out_of_room is not None:
            raise self._write_error or self._out_of_room
        chunk = {name: self._checked(name, data, len(time)) for name in self._layout}
        bad = self._first_non_finite(time, chunk) if self.refuse_non_finite else None
        if bad is not None:  # keep the samples before it, then end the run there
            row, name = bad
            time, chunk = time[:row], {k: v[:row] for k, v in chunk.items()}
            self._non_finite = NonFiniteSample(
                f"a non-finite value (nan or inf) in {name} at t = {self._bad_time:.9g}"
                " s: the run fails at this instant (the samples before it are kept)")
            self._store(time, chunk)
            raise self._non_finite
        self._store(time, chunk)

    def _first_non_finite(self, time: np.ndarray,
                          chunk: dict[str, np.ndarray]) -> tuple[int, str] | None:
        """(row, dataset) of the first sample holding a nan or an inf, if any."""
        first: tuple[int, str] | None = None
        for name, values in ((TIME, time), *chunk.items()):
            finite = np.isfinite(values).reshape(len(time), -1).all(axis=1)
            if not finite.all():
                row = int(np.argmin(finite))
                if first is None or row < first[0]:
                    first = (row, f"/{name}")
        if first is not None:
            self._bad_time = float(time[first[0]])
        return first

    def _store(self, time: np.ndarray, chunk: dict[str, np.ndarray]) -> None:
        self._buffer.append((time, chunk))
        self._buffered += len(time)
        if self._buffered >= self._buffer_rows:
            self._flush_buffer()

    def finish(self, stats: RunStats, summary: dict[str, float]) -> None:
        self._close(STATUS_COMPLETE, "", stats, summary)

    def fail(self, message: str, stats: RunStats, summary: dict[str, float]) -> None:
        """End the run failed. Called while an exception is handled (the engine's way), the
        message is made a sentence (no Python class name, see run_control.failure_sentence)
        and the traceback is kept in the `traceback` attribute for a bug report."""
        self._close(STATUS_FAILED, self._user_message(message, sys.exc_info()[1]), stats,
                    summary)

    def _user_message(self, message: str, active: BaseException | None) -> str:
        from propdyn.run_control import RunStopped, failure_sentence

        if active is None or isinstance(active, (NonFiniteSample, ResultWriteError)):
            return message
        if message.startswith(f"{type(active).__name__}:") or not message:
            message = failure_sentence(active)
        if isinstance(active, RunStopped):
            if "at t =" not in message and "before the first sample" not in message:
                message += (f" at t = {self._appended_time:.9g} s" if self._appended_any
                            else " before the first sample")
        else:
            self._traceback = "".join(traceback.format_exception(active))
        return message

    # -- internals -----------------------------------------------------------------------------
    def _open(self) -> None:
        for partial in stale_partials(self.path):  # a killed writer's: never a result
            partial.unlink(missing_ok=True)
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
        """Append the buffered samples, if the file has room for them: past a file size
        limit or a full disk, HDF5 fails inside its caches (errors while closing, then a
        crash), so the room is checked first and the run stops with the file still whole."""
        if not self._buffer:
            return
        time = np.concatenate([t for t, _ in self._buffer])
        values = {name: np.concatenate([chunk[name] for _, chunk in self._buffer])
                  for name in self._layout}
        self._buffer.clear()
        self._buffered = 0
        if not len(time):  # e.g. a run whose first sample was non-finite: nothing to write
            return
        row_bytes = time.itemsize + sum(v[:1].nbytes for v in values.values())
        overhead = METADATA_BYTES_PER_DATASET * (len(self._layout) + 1) + CLOSING_RESERVE_BYTES
        room, limit = self._room()
        rows = len(time) if room >= overhead + row_bytes * len(time) else \
            max(0, (room - overhead) // row_bytes)  # as many as surely fit (uncompressed)
        try:
            if rows:
                self._write_rows(time[:rows], {k: v[:rows] for k, v in values.items()})
                self._file.flush()  # on disk now: the next check sees the file's real size
        except OSError as exc:  # an I/O error all the same: keep the reason
            self._write_error = ResultWriteError(
                exc.errno or errno.EIO, f"cannot write the result file {self.temp_path}: "
                                        f"{_os_reason(exc)}")
            raise self._write_error from None
        if rows < len(time):
            self._out_of_room = ResultWriteError(
                errno.EFBIG if "ulimit" in limit else errno.ENOSPC,
                f"stopped at t = {time[rows - 1] if rows else self._last_time:.9g} s, before "
                f"the result file outgrew {limit} ({format_bytes(room)} were left); the samples "
                "up to then are kept")
            raise self._out_of_room
        self._last_time = float(time[-1])

    def _room(self) -> tuple[int, str]:
        """Bytes the temporary file may still grow by, and what limits it."""
        size = self.temp_path.stat().st_size
        found = []
        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY:
            found.append((soft - size, "the file size limit (ulimit -f)"))
        disk = os.statvfs(self.temp_path.parent)
        found.append((disk.f_bavail * disk.f_frsize, "the free space of the disk"))
        return min(found)

    def _write_rows(self, time: np.ndarray, values: dict[str, np.ndarray]) -> None:
        self._extend(TIME, time)
        for name, rows in values.items():
            self._extend(name, rows)

    def _extend(self, name: str, values: np.ndarray) -> None:
        dataset = self._file[name]
        start = dataset.shape[0]
        dataset.resize(start + len(values), axis=0)
        dataset[start:] = values

    def _close(self, status: str, message: str, stats: RunStats, summary: dict[str, float]):
        if self.closed:
            raise RuntimeError(f"{self.path}: the run was already closed ({self.status})")
        if status == STATUS_FAILED and self._write_error is None:
            try:
                self._flush_buffer()
            except ResultWriteError:
                pass
        if self._non_finite is not None:
            status, message = STATUS_FAILED, str(self._non_finite)
        if self._out_of_room is not None:
            status = STATUS_FAILED
            message = str(self._out_of_room.strerror)  # the cause, whatever the engine says
        if self._write_error is None:
            try:
                self._write_end(status, message, stats, summary)
            except OSError as exc:
                self._write_error = ResultWriteError(exc.errno or errno.EIO, _os_reason(exc))
        if self._write_error is not None:  # what is on disk cannot be trusted: start again
            status = STATUS_FAILED
            why = f"the result file could not be written ({self._write_error.strerror})"
            message = f"{message}; {why}" if message else why
            self._discard()
            try:  # a small file without samples; the partial one's space is free again
                self._write_end(status, message, stats, summary)
            except OSError as exc:
                self._discard()
                self.status, self.message = status, message
                raise ResultWriteError(exc.errno or errno.EIO, f"{self.path}: no result could "
                                       f"be written: {_os_reason(exc)}") from None
        final = self.path
        if status == STATUS_FAILED and holds_complete_result(final):
            final = failed_beside(final)
            self.replaced_nothing_complete = False
        os.replace(self.temp_path, final)
        self.path = final
        self.status, self.message = status, message

    def _write_end(self, status: str, message: str, stats: RunStats, summary) -> None:
        if self._file is None:  # failed before begin (or discarded): still leave a file
            self._open()
            self._create_dataset(TIME, SeriesSpec((), "s", "simulation time"))
        self._flush_buffer()
        self._write_end_attrs(status, message, stats, summary)
        self._file.flush()
        self._file.close()
        self._file = None

    def _discard(self) -> None:
        """Close and remove the temporary file after a write error (its space is freed)."""
        if self._file is not None:
            try:
                self._file.close()
            except Exception:  # noqa: BLE001 - h5py may fail again on a full disk
                pass
            self._file = None
        self.temp_path.unlink(missing_ok=True)
        self._write_error = None
        self._layout = {}
        self._buffer.clear()
        self._buffered = 0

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
        if status == STATUS_FAILED and self._traceback:
            attrs["traceback"] = self._traceback  # where the error came from (--debug)
        group = self._group(SUMMARY_GROUP)  # key figures in the order the engine gives them
        units = group.require_group(SUMMARY_UNITS)  # /summary/units: the unit of each key
        for key, value in summary.items():
            count = is_count(key) and math.isfinite(value) and float(value).is_integer()
            group.attrs[key] = int(value) if count else float(value)
            units.attrs[key] = summary_unit(key)


def format_bytes(n: float) -> str:
    """A byte count for people: 1.5 GiB."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.4g} {unit}"
        n /= 1024
    return f"{n:.4g} TiB"


def _os_reason(exc: OSError) -> str:
    code = exc.errno
    if code is None:  # h5py: "... errno = 27, error message = 'File too large' ..."
        found = re.search(r"errno = (\d+)", str(exc))
        code = int(found[1]) if found else None
    if code == errno.EFBIG:
        return "file too large (the file size limit, ulimit -f, was reached)"
    if code == errno.ENOSPC:
        return "no space left on the device"
    if code == errno.EDQUOT:
        return "disk quota exceeded"
    return str(exc)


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
        _check_root_types(path, attrs)
        _check_status(path, attrs, allow_failed)
        layout = _layout(path, handle)
        _check_summary(path, handle)
    except (OSError, RuntimeError, KeyError) as exc:  # damaged metadata inside a valid header
        raise ResultFileError(path, f"corrupt result file: {exc}") from None
    return ResultFile(path, handle, attrs, layout)


def _root_attrs(path: Path, handle: h5py.File) -> dict[str, object]:
    attrs = {}
    for key, value in handle.attrs.items():
        try:
            attrs[key] = _plain(value)
        except UnicodeDecodeError as exc:
            raise ResultFileError(path, f"root attribute {key!r} is not UTF-8 text "
                                        f"({exc.reason} at byte {exc.start})") from None
    missing = [key for key in REQUIRED_ROOT_ATTRS if key not in attrs]
    if missing:
        raise ResultFileError(path, "not a propdyn result file: missing root attribute(s) "
                                    + ", ".join(missing))
    if attrs["format"] != FORMAT:
        raise ResultFileError(path, f"unsupported result format {attrs['format']!r} "
                                    f"(this propdyn reads format {FORMAT})")
    return attrs


_ROOT_TYPES = {  # attribute: (accepted Python types, what the layout says)
    "propdyn_version": (str, "text"), "scenario_toml": (str, "text"),
    "scenario_sha256": (str, "text"), "created_utc": (str, "text"), "status": (str, "text"),
    "message": (str, "text"), "format": (int, "an integer"),
    "rhs_evaluations": (int, "an integer"), "steps": (int, "an integer"),
    "rejected_steps": (int, "an integer"), "segments": (int, "an integer"),
    "wall_seconds": ((int, float), "a number"),
}
STATUSES = (STATUS_RUNNING, STATUS_COMPLETE, STATUS_FAILED)


def _check_root_types(path: Path, attrs: dict[str, object]) -> None:
    for key, (types, words) in _ROOT_TYPES.items():
        value = attrs.get(key)
        if key in attrs and (not isinstance(value, types) or isinstance(value, bool)):
            raise ResultFileError(path, f"root attribute {key!r} must be {words} (docs/results.md);"
                                        f" it is {_shown(value)}")
    if attrs["status"] not in STATUSES:
        raise ResultFileError(path, f"root attribute 'status' is {attrs['status']!r}; expected "
                                    f"one of {', '.join(STATUSES)}")


def _check_summary(path: Path, handle: h5py.File) -> None:
    group = handle.get(SUMMARY_GROUP)
    if group is None:
        return
    if not isinstance(group, h5py.Group):
        raise ResultFileError(path, f"/{SUMMARY_GROUP} must be a group")
    for key, value in group.attrs.items():
        value = np.asarray(value)
        if value.shape != () or value.dtype.kind not in "fiu":
            shown = _shown(_plain(value[()] if value.shape == () else value))
            raise ResultFileError(path, f"summary attribute {key!r} must be a number; it is "
                                        f"{shown}")


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _expected_sample_shape(name: str) -> tuple[int, ...] | None:
    """The shape of one sample that a series' name implies (notation of docs/results.md):
    inertia matrices 3x3, frame-suffixed vectors and MRPs 3; None: not implied."""
    leaf = name.rsplit("/", 1)[-1]
    if leaf.startswith("inertia"):
        return (3, 3)
    if leaf.startswith("sigma_") or leaf.endswith(("_B", "_N")):
        return (3,)
    return None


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
    _check_time(path, handle[TIME])
    layout = {}
    for name, dataset in _datasets(handle):
        if "units" not in dataset.attrs:
            raise ResultFileError(path, f"dataset /{name} has no 'units' attribute")
        if dataset.ndim == 0 or dataset.shape[0] != n:
            raise ResultFileError(path, f"dataset /{name} has shape {dataset.shape}: its first "
                                        f"axis must be time ({n} samples)")
        if dataset.dtype.kind not in "fiu":
            raise ResultFileError(path, f"dataset /{name} holds {dataset.dtype} values, not "
                                        "numbers")
        expected = _expected_sample_shape(name) if name != TIME else ()
        if expected is not None and tuple(dataset.shape[1:]) != expected:
            raise ResultFileError(path, f"dataset /{name} has shape {dataset.shape}; the layout "
                                        f"wants {(n, *expected)}")
        if name != TIME:
            layout[name] = SeriesSpec(tuple(dataset.shape[1:]), str(_plain(dataset.attrs["units"])),
                                      str(_plain(dataset.attrs.get("description", ""))))
    return layout


def _check_time(path: Path, dataset: h5py.Dataset) -> None:
    """/time: finite and strictly increasing (every reader, comparison and figure assumes it).
    Read in blocks: a long run's time axis is not held whole."""
    if dataset.dtype.kind not in "fiu":
        raise ResultFileError(path, f"dataset /{TIME} holds {dataset.dtype} values, not numbers")
    block, previous = 1 << 20, None
    for start in range(0, dataset.shape[0], block):
        t = np.asarray(dataset[start:start + block], dtype=float)
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise ResultFileError(path, f"dataset /{TIME} holds a non-finite value at sample "
                                        f"{start + bad[0]} ({t[bad[0]]})")
        joined = t if previous is None else np.concatenate(([previous], t))
        back = np.flatnonzero(np.diff(joined) <= 0.0)
        if back.size:
            i = start + back[0] + (0 if previous is None else -1)  # the earlier of the two
            raise ResultFileError(path, f"dataset /{TIME} is not strictly increasing: sample "
                                        f"{i + 1} (t = {joined[back[0] + 1]:.9g} s) does not "
                                        f"follow sample {i} (t = {joined[back[0]]:.9g} s)")
        if t.size:
            previous = t[-1]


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
