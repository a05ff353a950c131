"""Read a scenario (a file or a built-in), apply `--set` overrides, validate it.

The field-path language of the overrides is in field_paths.py, the TOML writer that
re-serialises an overridden scenario in toml_writer.py; both are re-exported here.

Every bad input ends as one `ScenarioError` listing all the problems found, each with its
TOML path and a reason in plain words. The text actually run is kept (re-serialised as TOML
when overrides changed it) so that a result file can store it and reproduce the run.
"""

from __future__ import annotations

import difflib
import hashlib
import re
import stat
import tomllib
import typing
from contextlib import nullcontext
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterable

from pydantic import BaseModel, ValidationError

from propdyn import _jit_cache
from propdyn.scenarios.errors import Problem, ScenarioError
from propdyn.scenarios.field_paths import (  # noqa: F401  (re-exported: the loader's API)
    ByName,
    FieldPathError,
    PathStep,
    apply_overrides,
    format_field_path,
    parse_field_path,
    parse_toml_value,
    set_field,
)
from propdyn.scenarios.schema import (
    NAME_PATTERN,
    SCENARIO_NAME_PATTERN,
    TANK_MODELS,
    FieldProblems,
    Scenario,
)
from propdyn.scenarios.toml_writer import _toml_value, dump_toml  # noqa: F401  (re-exported)

BUILTIN_PREFIX = "builtin:"


@dataclass(frozen=True)
class LoadedScenario:
    scenario: Scenario
    toml_text: str  # the exact text run (after overrides)
    source: str  # the file, or "builtin:NAME"
    sha256: str  # of toml_text, UTF-8

    @property
    def data(self) -> dict[str, Any]:
        """A fresh copy of the raw TOML data, e.g. to disperse or sweep it."""
        return tomllib.loads(self.toml_text)


# ------------------------------------------------------------------------------- built-ins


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
    return (f"no built-in scenario named {name!r}{did_you_mean(name, builtin_names())} "
            f"(built-ins: {', '.join(builtin_names())})")


def did_you_mean(word: str, known: Iterable[str]) -> str:
    """"; did you mean 'x'?" for the closest known word, or "" when none is close."""
    close = difflib.get_close_matches(word, list(known), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


# ---------------------------------------------------------------------------------- loading


def load_scenario(source: str | Path, overrides: Iterable[str] = (),
                  building: Callable[[], ContextManager] = nullcontext) -> LoadedScenario:
    """Load a file path or a built-in name (optionally written `builtin:NAME`). `building()`:
    a context around the checks that build the scenario's model (`builds_model`; on an empty
    kernel cache they compile: `propdyn validate` shows the compile notice there)."""
    loaded = read_scenario(source, overrides)
    _jit_cache.expect_run(loaded.scenario)  # (the compile notice's estimate)
    if builds_model(loaded.scenario):
        with building():
            check_torque_authority(loaded.scenario, loaded.source)
    return loaded


def read_scenario(source: str | Path, overrides: Iterable[str] = ()) -> LoadedScenario:
    """`load_scenario` without the checks that build the model (which compile kernels on an
    empty cache): what a scenario is, for tools that only ask (the warm-up's kernel list)."""
    label, original = _read_source(source)
    overrides = list(overrides)
    data = _parse_toml(original, label)
    data, set_paths = apply_overrides(data, overrides, label)
    text = dump_toml(data) if overrides else original
    scenario = scenario_from_data(data, label, set_paths)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return LoadedScenario(scenario=scenario, toml_text=text, source=label, sha256=digest)


def builds_model(scenario: Scenario) -> bool:
    """Whether loading checks what only the engine's model can tell (check_torque_authority)."""
    return scenario.control is not None and bool(scenario.control.thrusters)


def check_torque_authority(scenario: Scenario, label: str) -> None:
    """`[control] thrusters` must torque about every body axis. The check is the engine's
    (its compile step, with the mass properties at t = 0); run here, at validation, it is
    bad input (exit 2) instead of a failed run. Imports the engine only for such scenarios."""
    if not builds_model(scenario):
        return
    from propdyn.engine.compile import compile_model

    try:
        compile_model(scenario, source=label)
    except ScenarioError:
        raise
    except Exception as exc:  # noqa: BLE001 - the force mapping's: no torque at all about B
        if not isinstance(exc, ValueError) or "torque" not in str(exc):
            from propdyn.run_control import failure_sentence

            raise ScenarioError(label, [Problem("control", (
                "the engine cannot build this scenario's flight software: "
                f"{failure_sentence(exc)}"))]) from None
        names = ", ".join(scenario.control.thrusters)
        raise ScenarioError(label, [Problem("control.thrusters", (
            f"the thrusters {names} cannot produce torque ({exc}); the attitude cannot be "
            "controlled with them: add or turn thrusters, or leave thrusters empty for an "
            "ideal torque"))]) from None


def _read_source(source: str | Path) -> tuple[str, str]:
    path = Path(source)
    if path.is_file():
        return str(source), _read_text(path, str(source))
    name = str(source).removeprefix(BUILTIN_PREFIX)
    if name in builtin_names():
        return BUILTIN_PREFIX + name, builtin_path(name).read_text(encoding="utf-8")
    kind = _not_a_file(path)
    if kind:  # a device, FIFO or folder: never read (/dev/zero would never end)
        raise ScenarioError(str(source), [Problem("", f"is {kind}, not a scenario file")])
    reason = "no such file" + ("" if path.suffix else f", and {_no_such_builtin(name)}")
    raise ScenarioError(str(source), [Problem("", reason)])


MAX_SCENARIO_BYTES = 16 * 2**20  # the built-ins are a few KB; a larger file is not a scenario
_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISSOCK, "a socket"))


def _not_a_file(path: Path) -> str:
    """What a path that exists but is not a regular file is ("" if none or absent)."""
    try:
        mode = path.stat().st_mode
    except (OSError, ValueError):
        return ""
    return next((kind for is_kind, kind in _KINDS if is_kind(mode)), "")


def _read_text(path: Path, label: str) -> str:
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(label, [Problem("", (
                f"the file is {size / 2**20:.4g} MiB; a scenario is text of a few KB (at most "
                f"{MAX_SCENARIO_BYTES // 2**20} MiB are read)"))])
        return path.read_text(encoding="utf-8").removeprefix(BOM)  # editors may write one
    except UnicodeDecodeError as exc:
        raise ScenarioError(label, [Problem("", f"not UTF-8 text ({exc.reason} at byte "
                                                f"{exc.start})")]) from None
    except OSError as exc:
        raise ScenarioError(label, [Problem("", f"cannot read: {exc.strerror}")]) from None


BOM = "\ufeff"
_TOML_POSITION = re.compile(r"^(.*) \(at line (\d+), column (\d+)\)$")


def _parse_toml(text: str, label: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(label, [Problem("", _syntax_reason(str(exc)))]) from None
    except (RecursionError, ValueError) as exc:
        raise ScenarioError(label, [Problem("", unreadable_toml_reason(exc))]) from None


def unreadable_toml_reason(exc: Exception) -> str:
    """What tomllib cannot read although it is TOML: too deep, or too long an integer."""
    if isinstance(exc, RecursionError):
        return "arrays or tables nested too deeply to read (a scenario needs at most 3 levels)"
    digits = re.search(r"limit \((\d+) digits\)", str(exc))
    if digits:
        return (f"an integer with more than {digits[1]} digits; no field takes one (numbers "
                "beyond 1.8e308 are not doubles either)")
    return f"cannot read this TOML: {exc}"


def _syntax_reason(message: str) -> str:
    match = _TOML_POSITION.match(message)
    if match is None:
        return f"TOML syntax error: {message}"
    return f"TOML syntax error at line {match[2]}, column {match[3]}: {match[1]}"


def scenario_from_data(data: dict[str, Any], label: str = "<data>",
                       set_paths: Iterable[str] = ()) -> Scenario:
    """Validate raw TOML data; `set_paths` marks fields an override changed."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        problems = _problems_from(exc, data)
    raise ScenarioError(label, [_mark_override(p, list(set_paths)) for p in problems])


def _mark_override(problem: Problem, set_paths: list[str]) -> Problem:
    for path in set_paths:
        if problem.path == path or problem.path.startswith((path + ".", path + "[")):
            return Problem(problem.path, f"{problem.reason} (set by --set)")
    return problem


# ----------------------------------------------------------------- validation error wording


def _problems_from(exc: ValidationError, data: Any) -> list[Problem]:
    problems: list[Problem] = []
    for error in exc.errors():
        loc = tuple(error["loc"])
        found = (error.get("ctx") or {}).get("error")
        if isinstance(found, FieldProblems):
            entries = [(loc + rel, reason) for rel, reason in found.problems]
        else:
            reason = _reason(error)
            if error["type"] == "extra_forbidden":
                reason += did_you_mean(str(loc[-1]), _known_keys(loc[:-1], data))
            entries = [(loc + _extra_loc(error), reason)]
        for where, reason in entries:
            problem = Problem(_toml_path(where, data), reason)
            if problem not in problems:
                problems.append(problem)
    return problems


def _known_keys(loc: tuple[Any, ...], data: Any) -> list[str]:
    """The keys the format allows in the table at `loc` (pydantic's location)."""
    models: list[type[BaseModel]] = [Scenario]
    node = data
    for item in loc:
        if _is_union_tag(node, item):
            continue
        node = _child(node, item)
        if isinstance(item, int):
            continue
        models = [m for model in models if item in model.model_fields
                  for m in _models_in(model.model_fields[item].annotation)]
        tag = node.get("model", node.get("distribution")) if isinstance(node, dict) else None
        tagged = [m for m in models if tag is not None and _tag_of(m) == tag]
        models = tagged or models
    return sorted({key for model in models for key in model.model_fields})


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def _tag_of(model: type[BaseModel]) -> Any:
    for key in ("model", "distribution"):
        field = model.model_fields.get(key)
        if field is not None and typing.get_origin(field.annotation) is typing.Literal:
            return typing.get_args(field.annotation)[0]
    return None


def _extra_loc(error: dict[str, Any]) -> tuple[str, ...]:
    """A missing or unknown union tag is a problem of the tag's own key."""
    if error["type"] in ("union_tag_invalid", "union_tag_not_found"):
        return (error["ctx"]["discriminator"].strip("'"),)
    return ()


def _toml_path(loc: tuple[Any, ...], data: Any) -> str:
    steps: list[PathStep] = []
    node = data
    for item in loc:
        if _is_union_tag(node, item):
            continue  # pydantic names the union member it tried; the TOML has no such level
        steps.append(item)
        node = _child(node, item)
    return format_field_path(tuple(steps))


def _is_union_tag(node: Any, item: Any) -> bool:
    return (isinstance(node, dict) and isinstance(item, str) and item not in node
            and item in (node.get("model"), node.get("distribution")))


def _child(node: Any, item: Any) -> Any:
    if isinstance(node, dict):
        return node.get(item)
    if isinstance(node, list) and isinstance(item, int) and item < len(node):
        return node[item]
    return None


_PLAIN_TYPES = {
    "float_type": "expected a number",
    "int_type": "expected an integer",
    "string_type": "expected a string (in double quotes)",
    "bool_type": "expected true or false",
    "finite_number": "must be a finite number (not nan or inf)",
    "list_type": "expected an array",
    "tuple_type": "expected an array",
    "dict_type": "expected a table",
    "model_type": "expected a table",
    "model_attributes_type": "expected a table",
    "missing": "required but missing",
    "extra_forbidden": "unknown key (not part of the scenario format)",
}
_BOUNDS = {"greater_than": ("gt", "greater than"), "greater_than_equal": ("ge", "at least"),
           "less_than": ("lt", "less than"), "less_than_equal": ("le", "at most")}
_TAGS = {"model": TANK_MODELS, "distribution": ("normal", "uniform")}
_PATTERNS = {
    NAME_PATTERN: "names may use only letters, digits, '_' and '-', and start with a "
                  "letter or '_'",
    SCENARIO_NAME_PATTERN: "may use only letters, digits, '_', '.' and '-', and start with "
                           "a letter or a digit",
}


def _reason(error: dict[str, Any]) -> str:
    kind, ctx, given = error["type"], error.get("ctx") or {}, error.get("input")
    if kind == "float_type" and isinstance(given, int) and not isinstance(given, bool):
        return f"{_shown(given)} is beyond the range of a double (about 1.8e308)"
    if kind in _PLAIN_TYPES:
        return _PLAIN_TYPES[kind] + ("" if kind in ("missing", "extra_forbidden")
                                     else f"; got {_shown(given)}")
    if kind in _BOUNDS:
        key, words = _BOUNDS[kind]
        return f"must be {words} {ctx[key]:g}; got {_shown(given)}"
    if kind == "value_error":
        return str(ctx["error"])
    if kind == "literal_error":
        return f"must be one of {ctx['expected']}; got {_shown(given)}"
    if kind == "union_tag_invalid":
        return f"unknown {_tag_name(ctx)} {ctx['tag']!r}; expected one of {ctx['expected_tags']}"
    if kind == "union_tag_not_found":
        options = ", ".join(repr(t) for t in _TAGS.get(_tag_name(ctx), ()))
        return f"required but missing (one of {options})"
    if kind == "string_pattern_mismatch":
        return f"{_PATTERNS.get(ctx['pattern'], 'malformed')}; got {_shown(given)}"
    return error["msg"]


def _tag_name(ctx: dict[str, Any]) -> str:
    return str(ctx.get("discriminator", "")).strip("'")


def _shown(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    text = _toml_value(value) if _is_emittable(value) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_emittable(value: Any) -> bool:
    try:
        _toml_value(value)
    except TypeError:
        return False
    return True
