"""Declare a node's parameters from one `ParamSpec` table (the spec itself is ROS-free:
`subgoal_common.params`, re-exported here).

`declare_params` reads the raw overrides (`-p`, `--params-file`) the node was started with,
validates them against the table -- so an integer given for a float (`-p goal_timeout_s:=60`) is
accepted, which rclpy itself refuses with InvalidParameterTypeException, and a value out of range
is one `InputError` line instead of a traceback -- and then declares each parameter with its
validated value and a `ParameterDescriptor` (type, description, FloatingPointRange /
IntegerRange, read_only), ignoring the override rclpy would otherwise apply unchecked.

`RuntimeParams` makes the specs with `read_only=False` settable at run time through the standard
parameter services (`ros2 param set`, `set_parameters`), validated by the same specs: rclpy
refuses a read-only one ("Trying to set a read-only parameter"), a wrong type and a value outside
the descriptor's range; our callback then applies `ParamSpec.check` (open bounds, choices, lengths,
finiteness) and the node's own cross-field check, and refuses with that one-line reason, so the
node keeps the old value. An accepted change is handed to the node's `apply` after rclpy stored it.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Generic, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from subgoal_common.errors import InputError
from subgoal_common.params import Kind, ParamSpec, ParamValue, Range, defaults, spec_table, validate

__all__ = ["InputError", "Kind", "ParamSpec", "ParamValue", "Range", "RuntimeParams", "declare_params", "defaults",
           "descriptor", "raw_overrides", "spec_table", "validate"]

# parameters rclpy or the middleware declare themselves: never "unknown"
FRAMEWORK_PARAMS = ("use_sim_time", "start_type_description_service")
# the graph's shared values: a params file's `/**` section gives them to every node, which takes those it declares
GRAPH_SHARED = ("scenario", "seed", "real_time_factor", "library")
ROS_TYPE = {
    Kind.BOOL: ParameterType.PARAMETER_BOOL, Kind.INT: ParameterType.PARAMETER_INTEGER,
    Kind.FLOAT: ParameterType.PARAMETER_DOUBLE, Kind.STR: ParameterType.PARAMETER_STRING,
    Kind.FLOATS: ParameterType.PARAMETER_DOUBLE_ARRAY, Kind.INTS: ParameterType.PARAMETER_INTEGER_ARRAY,
    Kind.STRS: ParameterType.PARAMETER_STRING_ARRAY,
}
INT64 = (-(2**63), 2**63 - 1)
READ_ONLY_NOTE = "read-only: given at start-up (-p, --params-file)"
T = TypeVar("T")


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of a spec: type, description, range, read_only."""
    kind = spec.value_kind
    d = ParameterDescriptor(name=spec.name, type=ROS_TYPE[kind], description=spec.description,
                            read_only=spec.read_only)
    notes = []
    if spec.choices:
        notes.append("one of " + ", ".join(spec.choices))
    elif spec.range is not None and spec.range.text() and (spec.range.lo_open or spec.range.hi_open):
        notes.append(f"in {spec.range.text()}")
    if spec.read_only:
        notes.append(READ_ONLY_NOTE)
    d.additional_constraints = "; ".join(notes)
    r = spec.range
    if r is not None and kind in (Kind.FLOAT, Kind.FLOATS):
        lo = -math.inf if r.lo is None else float(r.lo)
        hi = math.inf if r.hi is None else float(r.hi)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif r is not None and kind in (Kind.INT, Kind.INTS):
        lo_i = INT64[0] if r.lo is None else math.ceil(r.lo)
        hi_i = INT64[1] if r.hi is None else math.floor(r.hi)
        d.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=0)]
    return d


def raw_overrides(node: Node) -> dict[str, object]:
    """Name -> value of every parameter override the node was started with (-p, --params-file)."""
    overrides = getattr(node, "_parameter_overrides", None) or {}
    return {name: p.value for name, p in overrides.items()}


def declare_params(node: Node, specs: Sequence[ParamSpec] | Mapping[str, ParamSpec],
                   extra: Iterable[str] = ()) -> dict[str, Any]:
    """Validate the overrides against `specs`, declare every parameter, return name -> value.

    Raises InputError (one line, kind "parameter") on the first bad value. Overrides no spec
    names (nor `extra`, nor rclpy's own) are warned about once and ignored."""
    table = spec_table(specs.values() if isinstance(specs, Mapping) else specs)
    raw = raw_overrides(node)
    known = set(table) | set(extra) | set(FRAMEWORK_PARAMS) | set(GRAPH_SHARED)
    unknown = sorted(n for n in raw if n not in known and not n.startswith("qos_overrides."))
    if unknown:
        node.get_logger().warning(f"ignoring unknown parameter(s): {', '.join(unknown)}")
    values = validate(table, {n: v for n, v in raw.items() if n in table})
    for name, spec in table.items():
        value = values[name]
        desc = descriptor(spec)
        if value is None or value == ():
            # rclpy cannot type an unset or empty value: declare it dynamically typed
            desc.dynamic_typing = True
            desc.type = ParameterType.PARAMETER_NOT_SET
            node.declare_parameter(name, None if value is None else [], desc, ignore_override=True)
        else:
            node.declare_parameter(name, list(value) if isinstance(value, tuple) else value, desc,
                                   ignore_override=True)
    return values


class RuntimeParams(Generic[T]):
    """Run-time changes of a node's writable parameters, validated by its spec table.

    `check(values)` turns a full name -> value mapping into the node's typed parameters (or raises
    InputError: a cross-field rule such as carry speed <= max speed); `apply(params, changed)` is
    called with them and the names that changed, after rclpy stored the new values. `values` is
    what `declare_params` returned."""

    def __init__(self, node: Node, specs: Sequence[ParamSpec] | Mapping[str, ParamSpec], values: Mapping[str, Any],
                 check: Callable[[Mapping[str, Any]], T], apply: Callable[[T, frozenset[str]], None]) -> None:
        self.table = spec_table(specs.values() if isinstance(specs, Mapping) else specs)
        self.values: dict[str, Any] = dict(values)
        self.check = check
        self.apply = apply
        self.node = node
        node.add_pre_set_parameters_callback(self._widen)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._applied)

    @property
    def writable(self) -> tuple[str, ...]:
        """The names that may change at run time, in declaration order."""
        return tuple(n for n, s in self.table.items() if not s.read_only)

    def _widen(self, params: list[Parameter]) -> list[Parameter]:
        """An integer for a float parameter is taken as that float (as at start-up: `-p max_speed:=1`)."""
        out = []
        for p in params:
            spec = self.table.get(p.name)
            if (spec is not None and not spec.read_only and spec.value_kind is Kind.FLOAT
                    and p.type_ is Parameter.Type.INTEGER):
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        return out

    def _merged(self, params: Sequence[Parameter]) -> tuple[dict[str, Any], frozenset[str]]:
        """The current values with `params` checked and put in (InputError on the first bad one)."""
        merged = dict(self.values)
        changed = set()
        for p in params:
            spec = self.table.get(p.name)
            if spec is None:
                continue  # rclpy's own (use_sim_time): not ours to check
            if spec.read_only:  # rclpy refuses these first; kept for a caller that bypasses it
                raise InputError(f"parameter {p.name}: {READ_ONLY_NOTE}", "parameter")
            merged[p.name] = spec.check(p.value)
            changed.add(p.name)
        return merged, frozenset(changed)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        try:
            merged, changed = self._merged(params)
            if changed:
                self.check(merged)
        except InputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _applied(self, params: list[Parameter]) -> None:
        merged, changed = self._merged(params)  # validated a moment ago by _validate: cannot fail now
        if not changed:
            return
        typed = self.check(merged)
        self.values = merged
        self.apply(typed, changed)
        self.node.get_logger().info("parameters changed: " + ", ".join(f"{n} = {merged[n]!r}" for n in sorted(changed)))
