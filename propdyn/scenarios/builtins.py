"""The built-in scenarios (propdyn/scenarios/builtin/*.toml): their names and files.

Kept apart from load.py so that `propdyn list` and `show` start without pydantic and the
schema; load.py re-exports these.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from propdyn.scenarios.errors import Problem, ScenarioError

BUILTIN_PREFIX = "builtin:"


def _builtin_dir() -> Path:
    return Path(str(resources.files("propdyn.scenarios") / "builtin"))


def builtin_names() -> list[str]:
    return sorted(p.stem for p in _builtin_dir().glob("*.toml"))


def builtin_path(name: str) -> Path:
    name = name.removeprefix(BUILTIN_PREFIX)
    if name not in builtin_names():
        raise ScenarioError(BUILTIN_PREFIX + name, [Problem("", _no_such_builtin(name))])
    return _builtin_dir() / f"{name}.toml"


def _no_such_builtin(name: str) -> str:
    return f"no built-in scenario named {name!r} (built-ins: {', '.join(builtin_names())})"
