"""Declare a node's parameters from one `ParamSpec` table (the spec itself is ROS-free:
`subgoal_common.params`, re-exported here).

`declare_params` reads the raw overrides (`-p`, `--params-file`) the node was started with,
validates them against the table -- so an integer given for a float (`-p goal_timeout_s:=60`) is
accepted, which rclpy itself refuses with InvalidParameterTypeException, and a value out of range
is one `InputError` line instead of a traceback -- and then declares each parameter with its
validated value and a `ParameterDescriptor` (type, description, FloatingPointRange /
IntegerRange, read_only), ignoring the override rclpy would otherwise apply unchecked.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from subgoal_common.errors import InputError
from subgoal_common.params import Kind, ParamSpec, ParamValue, Range, defaults, spec_table, validate

__all__ = ["InputError", "Kind", "ParamSpec", "ParamValue", "Range", "declare_params", "defaults", "descriptor",
           "raw_overrides", "spec_table", "validate"]

# parameters rclpy or the middleware declare themselves: never "unknown"
FRAMEWORK_PARAMS = ("use_sim_time", "start_type_description_service")
ROS_TYPE = {
    Kind.BOOL: ParameterType.PARAMETER_BOOL, Kind.INT: ParameterType.PARAMETER_INTEGER,
    Kind.FLOAT: ParameterType.PARAMETER_DOUBLE, Kind.STR: ParameterType.PARAMETER_STRING,
    Kind.FLOATS: ParameterType.PARAMETER_DOUBLE_ARRAY, Kind.INTS: ParameterType.PARAMETER_INTEGER_ARRAY,
    Kind.STRS: ParameterType.PARAMETER_STRING_ARRAY,
}
INT64 = (-(2**63), 2**63 - 1)


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of a spec: type, description, range, read_only."""
    kind = spec.value_kind
    d = ParameterDescriptor(name=spec.name, type=ROS_TYPE[kind], description=spec.description,
                            read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = "one of " + ", ".join(spec.choices)
    elif spec.range is not None and spec.range.text() and (spec.range.lo_open or spec.range.hi_open):
        d.additional_constraints = f"in {spec.range.text()}"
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
    known = set(table) | set(extra) | set(FRAMEWORK_PARAMS)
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
