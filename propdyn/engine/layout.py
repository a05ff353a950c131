"""The declared layout: every effector's state block and output fields, and what follows.

Each effector module declares, with `Field` (name, shape, units, description):
- `STATE`: its block of the flat state vector (per instance, or shared by the kind);
- `OUTPUTS`: its fields of the flat diagnostics row (per instance).
`Layout` composes the blocks of one model in a declared order; every offset used by the
kernel (`Offsets`, a NamedTuple numba reads as constants), every series name, shape and
unit used by series.py and the HDF5 writer come from here. No literal offset elsewhere.

Pure Python (no numba): the CLI, the schema and the docs can read it cheaply.
"""

from __future__ import annotations

import re
from collections import namedtuple
from dataclasses import dataclass
from math import prod
from typing import NamedTuple


@dataclass(frozen=True)
class Field:
    name: str  # a series path ("hub/r_BN_N") or a per-instance field name ("mass")
    shape: tuple[int, ...]  # () scalar, (3,) vector, (3, 3) matrix
    units: str
    description: str

    @property
    def size(self) -> int:
        return prod(self.shape) if self.shape else 1


def _identifier(name: str) -> str:
    """'hub/r_BN_N' -> 'r_BN_N', 'conserved/orbital_energy' -> 'conserved_orbital_energy'."""
    name = name[4:] if name.startswith("hub/") else name
    return re.sub(r"\W", "_", name)


def field_offsets(type_name: str, fields: tuple[Field, ...]):
    """A NamedTuple instance: the offset of each field within its block, and `size`, the
    block's length. Module-level instances are compile-time constants inside numba."""
    names = [_identifier(f.name) for f in fields]
    if len(set(names)) != len(names):
        raise ValueError(f"{type_name}: field names collide: {names}")
    cls = namedtuple(type_name, [*names, "size"])
    o, values = 0, []
    for f in fields:
        values.append(o)
        o += f.size
    return cls(*values, o)


def block_size(fields: tuple[Field, ...]) -> int:
    return sum(f.size for f in fields)


class Offsets(NamedTuple):
    """Where each kind's block starts (state vector and diagnostics row), for the kernel."""

    i_tank: int  # first tank mass
    i_pend: int  # first pendulum (4 per pendulum)
    i_exh: int  # exhaust bookkeeping (shared block, then the per-thruster fields)
    i_thr: int  # first per-thruster quadrature
    n_state: int
    o_tank: int  # first tank output block
    o_thr: int
    o_pend: int
    o_point: int  # the prescribed-pointing torque (effectors/pointing.py)
    n_out: int


@dataclass(frozen=True)
class Kind:
    """One kind of effector as the layout sees it."""

    group: str  # output group ("tank" -> "tank/<name>/<field>"); "" for the hub's own paths
    state: tuple[Field, ...] = ()  # per instance
    shared_state: tuple[Field, ...] = ()  # once for the kind (before the per-instance part)
    outputs: tuple[Field, ...] = ()  # per instance (the hub: once, full paths)
    field_major: bool = False  # per-instance state stored field by field (all masses, ...)


class Layout:
    """The layout of one model: kinds in state order and in output order, with counts."""

    def __init__(self, state_order: list[tuple[Kind, tuple[str, ...]]],
                 output_order: list[tuple[Kind, tuple[str, ...]]]):
        self.state_order = state_order
        self.output_order = output_order
        self._state_start: dict[str, int] = {}
        self._shared_start: dict[str, int] = {}
        o = 0
        for kind, names in state_order:
            self._shared_start[kind.group] = o
            o += block_size(kind.shared_state)
            self._state_start[kind.group] = o
            o += block_size(kind.state) * len(names)
        self.n_state = o
        self._out_start: dict[str, int] = {}
        self.series: list[tuple[str, Field, slice]] = []
        o = 0
        for kind, names in output_order:
            self._out_start[kind.group] = o
            for who in names:
                for f in kind.outputs:
                    path = f.name if not kind.group or kind.group == "hub" else \
                        f"{kind.group}/{who}/{f.name}"
                    self.series.append((path, f, slice(o, o + f.size)))
                    o += f.size
        self.n_out = o
        self.names = {kind.group: names for kind, names in state_order + output_order}

    # -- the state vector
    def state_start(self, group: str) -> int:
        return self._state_start[group]

    def shared_state_start(self, group: str) -> int:
        return self._shared_start[group]

    def state_slice(self, group: str, index: int, field: str | None = None) -> slice:
        """The block of instance `index` of `group` (or one field of it)."""
        kind = self._kind(group)
        n = len(self.names[group])
        start = self._state_start[group]
        o = 0
        for f in kind.state:
            if field is None or f.name == field:
                if kind.field_major:
                    first = start + o * n + index * f.size
                    if field is not None:
                        return slice(first, first + f.size)
                elif field is not None:
                    first = start + index * block_size(kind.state) + o
                    return slice(first, first + f.size)
            o += f.size
        if field is not None:
            raise KeyError(f"{group} has no state field {field!r}")
        if kind.field_major:
            raise ValueError(f"{group}'s state is stored field by field: name the field")
        first = start + index * block_size(kind.state)
        return slice(first, first + block_size(kind.state))

    def field_slice(self, group: str, field: str) -> slice:
        """One field of every instance (a field-major block), or one shared field."""
        kind = self._kind(group)
        o = self._shared_start[group]
        for f in kind.shared_state:
            if f.name == field:
                return slice(o, o + f.size)
            o += f.size
        n = len(self.names[group])
        o = self._state_start[group]
        for f in kind.state:
            if f.name == field:
                if kind.field_major:
                    return slice(o, o + n * f.size)
                if f.size == 1:
                    step = block_size(kind.state)
                    return slice(o, o + n * step, step if step > 1 else None)
                raise ValueError(f"{group}.{field}: not contiguous across instances")
            o += (n if kind.field_major else 1) * f.size
        raise KeyError(f"{group} has no state field {field!r}")

    def _kind(self, group: str) -> Kind:
        for kind, _ in self.state_order + self.output_order:
            if kind.group == group:
                return kind
        raise KeyError(group)

    def state_names(self) -> list[str]:
        """A name for every entry of the state vector ("tank/main/mass", "hub/sigma_BN[2]")."""
        names: list[str] = []

        def add(prefix: str, f: Field) -> None:
            names.extend([f"{prefix}{f.name}"] if f.size == 1 else
                         [f"{prefix}{f.name}[{i}]" for i in range(f.size)])

        for kind, who in self.state_order:
            for f in kind.shared_state:
                add(f"{kind.group}s/", f)
            if kind.field_major:
                for f in kind.state:
                    for w in who:
                        add(f"{kind.group}/{w}/", f)
            else:
                for w in who:
                    for f in kind.state:
                        add("hub/" if kind.group == "hub" else f"{kind.group}/{w}/", f)
        return names

    # -- the diagnostics row
    def output_start(self, group: str) -> int:
        return self._out_start[group]
