"""`propdyn schema`: the JSON Schema of a scenario file.

Building it needs pydantic and the whole schema module (most of a second); the text is kept
in propdyn's cache folder, keyed on the scenario sources and pydantic's version, so the next
`propdyn schema` only reads a file.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import typer

from propdyn import _jit_cache

SCENARIOS_DIR = Path(__file__).parents[1] / "scenarios"


def schema_text() -> str:
    """The JSON Schema as printed (from the cache when the sources have not changed)."""
    cached = _cache_file()
    try:
        return cached.read_text(encoding="utf-8")
    except OSError:
        pass
    from propdyn.scenarios.schema import scenario_json_schema

    text = json.dumps(scenario_json_schema(), indent=2)
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_name(f"{cached.name}.{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, cached)  # atomic: a concurrent reader sees the whole file or none
    except OSError:
        pass  # a read-only cache folder: the schema is only rebuilt next time
    return text


def _cache_file() -> Path:
    from importlib import metadata

    h = hashlib.sha256(metadata.version("pydantic").encode())
    for path in sorted(SCENARIOS_DIR.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return _jit_cache.cache_root() / "schema" / f"scenario-{h.hexdigest()[:16]}.json"


def schema() -> None:
    """Print the JSON Schema (draft 2020-12) of the scenario format."""
    typer.echo(schema_text())


def register(app: typer.Typer) -> None:
    app.command("schema")(schema)
