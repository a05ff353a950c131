"""Output places of the commands, checked before anything runs (a bad one is exit 2).

`-o` of `run`: a file name; an existing folder, or a name ending in `/`, is a folder that
receives `<scenario name>.h5` (created if missing, like `mkdir -p`). A report folder: absent
(its nearest existing parent must be a writable folder) or a writable folder, never a file.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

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
