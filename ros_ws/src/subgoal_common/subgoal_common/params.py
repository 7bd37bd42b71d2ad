"""One parameter specification for every node: name, default, description, range, read-only (no ROS).

`ParamSpec` tables are what the nodes declare (`subgoal_ros.params.declare_params` turns each
into a ROS parameter with a `ParameterDescriptor`) and what `tools/param_docs.py` documents.
`ParamSpec.check` validates one raw value: a float parameter accepts an integer (`-p x:=60`),
never a boolean; a float list accepts integers; strings may be limited to `choices`. The first
bad value raises `InputError` (kind "parameter") with one line naming it.
"""
from __future__ import annotations

import array
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any

from .errors import InputError

ParamValue = bool | int | float | str | tuple[float, ...] | tuple[int, ...] | tuple[str, ...] | None


class Kind(Enum):
    """Type of a parameter's value (the ROS parameter type it is declared with)."""

    BOOL = "bool"
    INT = "integer"
    FLOAT = "number"
    STR = "string"
    FLOATS = "list of numbers"
    INTS = "list of integers"
    STRS = "list of strings"


@dataclass(frozen=True)
class Range:
    """Allowed interval of a number: [lo, hi] inclusive unless lo_open / hi_open; None = unbounded."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def contains(self, v: float) -> bool:
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        return not (self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi))

    def text(self) -> str:
        """The interval as written in messages and docs, e.g. (0, 2]."""
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        return f"{left}{lo}, {hi}{right}"


def _kind_of(value: ParamValue) -> Kind | None:
    if isinstance(value, bool):
        return Kind.BOOL
    if isinstance(value, int):
        return Kind.INT
    if isinstance(value, float):
        return Kind.FLOAT
    if isinstance(value, str):
        return Kind.STR
    if isinstance(value, tuple) and value:
        first = value[0]
        return Kind.STRS if isinstance(first, str) else Kind.INTS if isinstance(first, int) else Kind.FLOATS
    return None


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its name, default, what it means (with units), allowed range, read-only.

    `kind` is inferred from the default; give it when the default is None (the parameter may be
    left unset) or an empty tuple. `choices` limits a string; `length` the lengths of a list."""

    name: str
    default: ParamValue
    description: str = ""
    range: Range | None = None
    read_only: bool = True
    choices: tuple[str, ...] = ()
    kind: Kind | None = None
    length: tuple[int, ...] = ()
    allow_empty: bool = False  # a string parameter where "" means something (e.g. "none")

    def __post_init__(self) -> None:
        if self.value_kind is None:
            raise ValueError(f"parameter spec {self.name}: give kind= for the default {self.default!r}")
        if self.default is not None:
            self.check(self.default)  # a default outside its own range is a bug here, not a user error

    @property
    def value_kind(self) -> Kind:
        kind = self.kind or _kind_of(self.default)
        return kind  # type: ignore[return-value]  # None only before __post_init__ rejects it

    @property
    def doc(self) -> str:
        return self.description

    def range_text(self) -> str:
        """Range or choices as written in the parameter docs ('' when unconstrained)."""
        if self.choices:
            return " | ".join(self.choices)
        return "" if self.range is None else self.range.text()

    def _bad(self, value: object, must: str) -> InputError:
        about = f" ({self.description})" if self.description else ""
        return InputError(f"parameter {self.name} = {value!r}: must be {must}{about}", "parameter")

    def check(self, value: object) -> ParamValue:
        """The validated value (int -> float for a float parameter, lists -> tuples), or InputError."""
        kind = self.value_kind
        if value is None:
            if self.default is None:
                return None
            raise self._bad(value, f"a {kind.value}")
        if kind is Kind.BOOL:
            if not isinstance(value, bool):
                raise self._bad(value, "true or false")
            return value
        if kind is Kind.STR:
            if not isinstance(value, str):
                raise self._bad(value, "a string")
            if self.choices and value not in self.choices:
                raise self._bad(value, f"one of {', '.join(self.choices)}")
            if not value.strip() and not self.allow_empty:
                raise self._bad(value, "a non-empty string")
            return value
        if kind in (Kind.INT, Kind.FLOAT):
            return self._number(value, value, kind)
        if isinstance(value, array.array):  # rclpy may hand array parameters over as array.array
            value = value.tolist()
        if not isinstance(value, list | tuple):
            raise self._bad(value, f"a {kind.value}")
        if self.length and len(value) not in self.length:
            lengths = " or ".join(str(n) for n in self.length)
            raise self._bad(value, f"a {kind.value} of length {lengths}")
        if kind is Kind.STRS:
            if not all(isinstance(v, str) for v in value):
                raise self._bad(value, "a list of strings")
            return tuple(str(v) for v in value)
        item = Kind.INT if kind is Kind.INTS else Kind.FLOAT
        return tuple(self._number(v, value, item) for v in value)

    def _number(self, v: object, whole: object, kind: Kind) -> int | float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self._bad(whole, "a number" if kind is Kind.FLOAT else "an integer")
        if kind is Kind.INT and not isinstance(v, int):
            raise self._bad(whole, "an integer")
        num: int | float = int(v) if kind is Kind.INT else float(v)
        if not math.isfinite(num):
            raise self._bad(whole, "a finite number")
        if self.range is not None and not self.range.contains(num):
            raise self._bad(whole, f"in {self.range.text()}")
        return num


def spec_table(specs: Iterable[ParamSpec]) -> Mapping[str, ParamSpec]:
    """Name -> spec, in declaration order; a name given twice is a bug."""
    out: dict[str, ParamSpec] = {}
    for s in specs:
        if s.name in out:
            raise ValueError(f"parameter {s.name} specified twice")
        out[s.name] = s
    return out


def settable(specs: Iterable[ParamSpec], names: Iterable[str]) -> tuple[ParamSpec, ...]:
    """`specs` with the named ones settable at run time (`read_only=False`): the tunables whose new value the
    node's core takes (subgoal_ros.params.RuntimeParams). A name no spec has is a bug."""
    table = spec_table(specs)
    wanted = set(names)
    if unknown := sorted(wanted - set(table)):
        raise ValueError(f"settable: no parameter spec named {', '.join(unknown)}")
    return tuple(replace(s, read_only=False) if s.name in wanted else s for s in table.values())


def defaults(specs: Iterable[ParamSpec]) -> dict[str, ParamValue]:
    """Name -> default, in declaration order."""
    return {s.name: s.default for s in specs}


def validate(specs: Sequence[ParamSpec] | Mapping[str, ParamSpec], values: Mapping[str, object],
             strict: bool = False) -> dict[str, Any]:
    """Every spec's checked value (missing ones take their defaults), or InputError naming the first
    bad one; with `strict`, a name no spec has is an error too. The values are of their specs' kinds
    (typed Any, so that a table's values go straight into its typed config dataclass)."""
    table = specs if isinstance(specs, Mapping) else spec_table(specs)
    if strict and (unknown := sorted(set(values) - set(table))):
        raise InputError(f"unknown parameter(s) {', '.join(unknown)}", "parameter")
    return {name: s.check(values.get(name, s.default)) for name, s in table.items()}
