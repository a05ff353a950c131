"""Output places of the commands, checked before anything runs (a bad one is exit 2).

`-o` of `run`: a file name; an existing folder, or a name ending in `/`, is a folder that
receives `<scenario name>.h5` (created if missing, like `mkdir -p`). A report folder: absent
(its nearest existing parent must be a writable folder) or a writable folder, never a file.
"""

from __future__ import annotations

import os
import shutil
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from propdyn.results.hdf5 import OutputPathError, check_target, name_max

RESULT_SUFFIX = ".h5"


def result_target(output: Path | str | None, default_name: str) -> tuple[Path, Path]:
    """(the path asked for, the file actually replaced); OutputPathError if unusable."""
    text = str(output) if output is not None else ""
    if output is None:
        out = Path.cwd() / f"{default_name}{RESULT_SUFFIX}"
    elif text.endswith(os.sep) or _is_dir(Path(text)):
        folder = Path(text)
        _check_folder_to_make(folder)
        out = folder / f"{default_name}{RESULT_SUFFIX}"
    else:
        out = Path(text)
    if len(os.fsencode(out.name)) > name_max(_existing_parent(out.parent)):
        reason = (f"the file name is {len(os.fsencode(out.name))} bytes long; this file system "
                  f"takes at most {name_max(_existing_parent(out.parent))}")
        if output is None or out.name == f"{default_name}{RESULT_SUFFIX}":
            reason += " (it comes from the scenario name): give a shorter one with -o"
        raise OutputPathError(out, reason)
    if not out.parent.exists() and text.endswith(os.sep):
        out.parent.mkdir(parents=True, exist_ok=True)
    return out, check_target(out)


def report_folder(folder: Path | str) -> Path:
    """A folder a report may be written into, checked (it is created when writing)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(folder, "is a file, not a folder: give a folder for the report")
    _check_folder_to_make(folder)
    return folder


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:  # e.g. a name too long for the file system: not a folder; said later
        return False


def _check_folder_to_make(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(folder, "is a file, not a folder")
    parent = _existing_parent(folder)
    if not parent.is_dir():
        raise OutputPathError(folder, f"{parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(folder, "is not writable" if parent == folder.absolute()
                              else f"folder {parent} is not writable")


def _existing_parent(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def free_bytes(path: Path) -> int:
    """Free space (bytes) of the file system that holds `path` (or its nearest parent)."""
    return shutil.disk_usage(_existing_parent(path)).free


def available_memory_bytes() -> int | None:
    """Memory this machine can still give (Linux: MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return None


@contextmanager
def report_or_none(folder: Path | str) -> Iterator[None]:
    """Draw a report inside: a SIGINT or SIGTERM meanwhile stops the drawing at once, removes
    the files it had written (a report is whole or absent; other files in the folder stay)
    and exits 130 / 143 without a traceback."""
    from propdyn.run_control import Interrupted, hard_exit, raise_on_signals

    folder = Path(folder)
    before = _snapshot(folder)
    try:
        with raise_on_signals():
            yield
    except Interrupted as stop:
        removed = [path for path, stamp in _snapshot(folder).items()
                   if path != folder and before.get(path) != stamp]
        for path in removed:
            path.unlink(missing_ok=True)
        if folder.is_dir() and not any(folder.iterdir()) and folder not in before:
            folder.rmdir()
        sys.stderr.write(f"{stop} while drawing the report: the {len(removed)} file(s) it "
                         f"had written in {folder} removed\n")
        hard_exit(stop.exit_code)  # the result file (if any) is closed already


def _snapshot(folder: Path) -> dict[Path, tuple[int, int]]:
    """Every file in the folder with its (mtime, size); the folder itself, if it exists."""
    if not folder.is_dir():
        return {}
    found: dict[Path, tuple[int, int]] = {folder: (0, 0)}
    for path in folder.iterdir():
        if path.is_file():
            info = path.stat()
            found[path] = (info.st_mtime_ns, info.st_size)
    return found
