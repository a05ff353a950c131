"""The field-path language of `--set`, `--sweep` and `[montecarlo]`: `tank[main].r_TB_B[2]`.

A path is dotted keys with `[index]` or `[name]` selectors. `parse_field_path` reads one,
`format_field_path` writes one, `field_value` looks a path up in a validated scenario, and
`set_field` / `apply_overrides` change raw TOML data at a path (what `--set` does).
"""

from __future__ import annotations

import copy
import difflib
import re
import tomllib
from dataclasses import dataclass
from typing import Any, Iterable, Union

from pydantic import BaseModel

from propdyn.scenarios.errors import Problem, ScenarioError


@dataclass(frozen=True)
class ByName:
    """A `[name]` selector in a field path: the element of an array whose `name` matches."""

    name: str


PathStep = Union[str, int, ByName]
_SEGMENT = re.compile(r"([A-Za-z0-9_-]+)((?:\[[^\[\]]+\])*)")


def parse_field_path(path: str) -> tuple[PathStep, ...]:
    """`tank[main].r_TB_B[2]` -> ("tank", ByName("main"), "r_TB_B", 2)."""
    steps: list[PathStep] = []
    for segment in path.split("."):
        match = _SEGMENT.fullmatch(segment.strip())
        if match is None:
            raise ValueError(f"malformed field path {path!r} (expected e.g. tank[0].mass)")
        steps.append(match[1])
        for selector in re.findall(r"\[([^\[\]]+)\]", match[2]):
            selector = selector.strip()
            steps.append(int(selector) if selector.isdigit() else ByName(selector))
    return tuple(steps)


def format_field_path(steps: tuple[PathStep, ...]) -> str:
    text = ""
    for step in steps:
        if isinstance(step, str):
            text += f".{step}" if text else step
        else:
            text += f"[{step.name if isinstance(step, ByName) else step}]"
    return text


def field_value(node: Any, path: str) -> Any:
    """The value at a field path of a validated scenario (LookupError if there is none)."""
    for step in parse_field_path(path):
        node = _step_into(node, step)
    return node


def _step_into(node: Any, step: PathStep) -> Any:
    if isinstance(step, str):
        if not isinstance(node, BaseModel) or step not in type(node).model_fields:
            raise LookupError(f"no field {step!r} here")
        return getattr(node, step)
    if not isinstance(node, (list, tuple)):
        raise LookupError("not an array")
    if isinstance(step, ByName):
        for item in node:
            if getattr(item, "name", None) == step.name:
                return item
        names = [str(getattr(item, "name", "")) for item in node]
        raise LookupError(f"no element named {step.name!r}{_suggestion(step.name, names)} "
                          f"(names: {', '.join(names) or 'none'})")
    if step >= len(node):
        raise LookupError(f"index {step} out of range (there are {len(node)})")
    return node[step]


def apply_overrides(data: dict[str, Any], overrides: Iterable[str],
                    label: str = "<overrides>") -> tuple[dict[str, Any], list[str]]:
    """A copy of `data` with each `path=value` applied, and the canonical path of each."""
    data = copy.deepcopy(data)
    paths, problems = [], []
    for override in overrides:
        try:
            path_text, value = _split_override(override)
            paths.append(set_field(data, path_text, value))
        except FieldPathError as exc:
            problems.append(Problem(exc.path, f"--set {_shortened(override)!r}: {exc.reason}"))
    if problems:
        raise ScenarioError(label, problems)
    return data, paths


class FieldPathError(ValueError):
    """A field path or value that cannot be applied to the raw data (`path`: how far it got)."""

    def __init__(self, path: str, reason: str):
        super().__init__(reason)
        self.path, self.reason = path, reason


_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")


def _split_override(override: str) -> tuple[str, Any]:
    path, sep, text = override.partition("=")
    if not sep or not path.strip():
        raise FieldPathError("", "expected PATH=VALUE, e.g. simulation.duration=200")
    return path.strip(), parse_toml_value(text.strip(), path.strip())


def parse_toml_value(text: str, path: str = "") -> Any:
    """A TOML value; a bare word that is not TOML (rk4) is taken as a string for convenience."""
    try:
        parsed = tomllib.loads(f"value = {text}")
    except tomllib.TOMLDecodeError:
        if _BARE_WORD.fullmatch(text):
            return text
        hint = ""
        if "," in text and not text.lstrip().startswith(("[", "{", '"', "'")):
            hint = f"; a list is written in brackets: [{text}]"
        raise FieldPathError(path, f"{_shortened(text)!r} is not a TOML value{hint}") from None
    except (RecursionError, ValueError) as exc:
        from propdyn.scenarios.load import unreadable_toml_reason

        raise FieldPathError(path, unreadable_toml_reason(exc)) from None
    if list(parsed) != ["value"]:
        raise FieldPathError(path, f"{text!r} is not a single TOML value")
    return parsed["value"]


def _suggestion(word: str, known: list[str]) -> str:
    close = difflib.get_close_matches(word, known, n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _shortened(text: str, width: int = 60) -> str:
    return text if len(text) <= width else text[:width - 3] + "..."


def set_field(data: dict[str, Any], path: str, value: Any) -> str:
    """Set the field at `path` (syntax of parse_field_path) in raw data; returns the path with
    names resolved to indices. Missing tables on the way are created; arrays are not."""
    try:
        steps = parse_field_path(path)
    except ValueError as exc:
        raise FieldPathError(path, str(exc)) from None
    node, done = data, []
    for step, following in zip(steps[:-1], steps[1:]):
        node, resolved = _descend(node, step, isinstance(following, str), done)
        done.append(resolved)
    done.append(_assign(node, steps[-1], value, done))
    return format_field_path(tuple(done))


def _descend(node: Any, step: PathStep, table_follows: bool,
             done: list[PathStep]) -> tuple[Any, PathStep]:
    if isinstance(step, str):
        where = format_field_path(tuple(done + [step]))
        if not isinstance(node, dict):
            raise FieldPathError(where, f"{format_field_path(tuple(done))} is not a table")
        if step not in node and not table_follows:
            raise FieldPathError(where, f"the scenario has no {where}, so it has no elements")
        child = node.setdefault(step, {})
        if not isinstance(child, (dict, list)):
            raise FieldPathError(where, f"{where} is a value, not a table or an array")
        return child, step
    index = _index(node, step, done)
    return node[index], index


def _assign(node: Any, step: PathStep, value: Any, done: list[PathStep]) -> PathStep:
    if isinstance(step, str):
        if not isinstance(node, dict):
            raise FieldPathError(format_field_path(tuple(done + [step])),
                                 f"{format_field_path(tuple(done))} is not a table")
        node[step] = value
        return step
    index = _index(node, step, done)
    node[index] = value
    return index


def _index(node: Any, step: int | ByName, done: list[PathStep]) -> int:
    where = format_field_path(tuple(done))
    if not isinstance(node, list):
        raise FieldPathError(where, f"{where} is not an array")
    if isinstance(step, ByName):
        for index, item in enumerate(node):
            if isinstance(item, dict) and item.get("name") == step.name:
                return index
        names = [str(item.get("name")) for item in node
                 if isinstance(item, dict) and "name" in item]
        raise FieldPathError(where, f"no element of {where} is named {step.name!r}"
                                    f"{_suggestion(step.name, names)} (names: "
                                    f"{', '.join(names) or 'none'})")
    if step >= len(node):
        raise FieldPathError(where, f"{where} has {len(node)} element(s); there is no "
                                    f"{where}[{step}]")
    return step


def set_field_or_default(data: dict[str, Any], path: str, value: Any, validated: Any) -> str:
    """`set_field`, where an array on the way that the file leaves at its default (e.g.
    `tank[0].dcm_TB[0]`) is first written out with its default value from `validated` (the
    validated scenario of `data`), so that one element of it can be set."""
    try:
        return set_field(data, path, value)
    except FieldPathError:
        steps = parse_field_path(path)
        for k in range(1, len(steps)):
            if _raw_missing(data, steps[:k]):
                prefix = format_field_path(steps[:k])
                try:
                    default = field_value(validated, prefix)
                except LookupError:
                    raise FieldPathError(prefix, f"the scenario has no {prefix}") from None
                set_field(data, prefix, _plain_data(default))
                return set_field(data, path, value)
        raise


def _raw_missing(data: Any, steps: tuple[PathStep, ...]) -> bool:
    node = data
    for step in steps:
        if isinstance(step, str):
            if not isinstance(node, dict) or step not in node:
                return True
            node = node[step]
        elif isinstance(step, ByName):
            found = [item for item in node if isinstance(item, dict)
                     and item.get("name") == step.name] if isinstance(node, list) else []
            if not found:
                return False  # not a default: an element that does not exist
            node = found[0]
        else:
            if not isinstance(node, list) or step >= len(node):
                return False
            node = node[step]
    return False


def _plain_data(value: Any) -> Any:
    """A validated value as raw TOML data (tuples as lists, models as tables)."""
    if isinstance(value, BaseModel):
        return {k: _plain_data(v) for k, v in value.model_dump().items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [_plain_data(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain_data(v) for k, v in value.items()}
    return value
