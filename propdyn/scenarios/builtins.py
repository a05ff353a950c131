"""The built-in scenarios (propdyn/scenarios/builtin/*.toml), found without pydantic.

`propdyn list` and `show` use these to start without the schema; load.py (builtin_path, and
its error naming the built-ins) is the loader's own, imported only for a name that is not here.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def builtin_dir() -> Path:
    return Path(str(resources.files("propdyn.scenarios") / "builtin"))


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.toml"))


def builtin_file(name: str) -> Path | None:
    """The TOML file of built-in `name` (optionally written `builtin:NAME`), None if none."""
    path = builtin_dir() / f"{name.removeprefix('builtin:')}.toml"
    return path if path.stem in builtin_names() else None
