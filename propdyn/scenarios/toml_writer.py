"""A TOML writer: the text of a scenario changed by overrides, read back identical by tomllib."""

from __future__ import annotations

import datetime
import math
import re
from typing import Any


def dump_toml(data: dict[str, Any]) -> str:
    """TOML text that tomllib reads back as `data` exactly (floats keep repr precision).

    Tables become [sections] and arrays of tables [[sections]]; inside an array-of-tables
    element everything is written inline, which is always valid and keeps each element whole.
    """
    lines: list[str] = []
    _emit_table(lines, (), data)
    return "\n".join(lines).lstrip("\n") + "\n"


def _emit_table(lines: list[str], path: tuple[str, ...], table: dict[str, Any]) -> None:
    sections = {k: v for k, v in table.items() if _is_table(v) or _is_table_array(v)}
    for key, value in table.items():
        if key not in sections:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in sections.items():
        child = path + (key,)
        if _is_table(value):
            if not value or any(not (_is_table(v) or _is_table_array(v)) for v in value.values()):
                lines += ["", f"[{_dotted(child)}]"]
            _emit_table(lines, child, value)
        else:
            for element in value:
                lines += ["", f"[[{_dotted(child)}]]"]
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in element.items()]


def _is_table(value: Any) -> bool:
    return isinstance(value, dict)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and bool(value) and all(map(_is_table, value))


def _dotted(path: tuple[str, ...]) -> str:
    return ".".join(_toml_key(k) for k in path)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _toml_float(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        items = ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())
        return "{ " + items + " }" if items else "{}"
    if isinstance(value, (datetime.date, datetime.time)):  # datetime is a date
        return value.isoformat()
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def _toml_float(value: float) -> str:
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(value)  # shortest text that reads back as the same double


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}


def _toml_string(text: str) -> str:
    return '"' + "".join(_escape(c) for c in text) + '"'


def _escape(char: str) -> str:
    if char in _ESCAPES:
        return _ESCAPES[char]
    if ord(char) < 0x20 or ord(char) == 0x7F:
        return f"\\u{ord(char):04X}"
    return char
