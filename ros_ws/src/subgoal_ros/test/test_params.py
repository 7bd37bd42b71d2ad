"""One parameter specification: validation (no ROS) and its declaration on a real rclpy node."""
from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import Any

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from subgoal_common.errors import InputError
from subgoal_common.params import settable
from subgoal_ros.params import READ_ONLY_NOTE, Kind, ParamSpec, Range, RuntimeParams, declare_params, validate

SPECS = [
    ParamSpec("timeout_s", 120.0, "s, a goal not reached by then is given up", Range(0.0, 3600.0, lo_open=True)),
    ParamSpec("attempts", 3, "tries", Range(1, 20)),
    ParamSpec("method", "lattice", "how", choices=("lattice", "greedy")),
    ParamSpec("prune", False, "also prune"),
    ParamSpec("start", None, "[x, y, theta]; unset: the first pose", kind=Kind.FLOATS, length=(2, 3)),
    ParamSpec("pose", (), "[x, y, theta] or empty", kind=Kind.FLOATS, length=(0, 3)),
]


def test_integer_accepted_for_a_float_and_lists_of_integers() -> None:
    v = validate(SPECS, {"timeout_s": 60, "start": [1, 2], "pose": [1, 2.5, 0]})
    assert v["timeout_s"] == 60.0 and isinstance(v["timeout_s"], float)
    assert v["start"] == (1.0, 2.0) and v["pose"] == (1.0, 2.5, 0.0)
    assert v["attempts"] == 3 and v["method"] == "lattice" and v["prune"] is False


@pytest.mark.parametrize(("values", "text"), [
    ({"timeout_s": 0.0}, "parameter timeout_s = 0.0: must be in (0, 3600] (s, a goal not reached"),
    ({"timeout_s": 5000}, "must be in (0, 3600]"),
    ({"timeout_s": True}, "must be a number"),
    ({"timeout_s": math.nan}, "must be a finite number"),
    ({"timeout_s": "10"}, "must be a number"),
    ({"attempts": 2.0}, "parameter attempts = 2.0: must be an integer"),
    ({"attempts": 0}, "must be in [1, 20]"),
    ({"method": "best"}, "must be one of lattice, greedy"),
    ({"prune": 1}, "must be true or false"),
    ({"start": [1.0]}, "must be a list of numbers of length 2 or 3"),
    ({"pose": [1, "a", 2]}, "must be a number"),
])
def test_bad_values_are_one_line_naming_the_parameter(values: dict[str, object], text: str) -> None:
    with pytest.raises(InputError) as err:
        validate(SPECS, values)
    assert text in str(err.value) and "\n" not in str(err.value) and err.value.kind == "parameter"


def test_a_default_outside_its_range_is_a_bug() -> None:
    with pytest.raises(InputError):
        ParamSpec("x", 0.0, "", Range(0.0, 1.0, lo_open=True))
    with pytest.raises(ValueError, match="kind"):
        ParamSpec("y", None)


@pytest.fixture()
def context(ros_domain: int) -> Iterator[Context]:
    """A private rclpy Context on the test's own domain (so these tests are node tests: docs/testing.md)."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def make_node(context: Context, overrides: list[Parameter]) -> Node:
    return Node("params_test", context=context, parameter_overrides=overrides,
                start_parameter_services=False, enable_rosout=False)


def test_declared_with_descriptors_int_for_float(context: Context) -> None:
    node = make_node(context, [Parameter("timeout_s", Parameter.Type.INTEGER, 60),
                               Parameter("pose", Parameter.Type.INTEGER_ARRAY, [1, 2, 3])])
    try:
        values = declare_params(node, SPECS)
        assert values["timeout_s"] == 60.0
        p = node.get_parameter("timeout_s")
        assert p.type_ is Parameter.Type.DOUBLE and p.value == 60.0
        assert list(node.get_parameter("pose").value) == [1.0, 2.0, 3.0]
        d = node.describe_parameter("timeout_s")
        assert d.type == ParameterType.PARAMETER_DOUBLE and d.read_only
        assert d.description.startswith("s, a goal")
        assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 3600.0)
        a = node.describe_parameter("attempts")
        assert (a.integer_range[0].from_value, a.integer_range[0].to_value) == (1, 20)
        assert node.get_parameter("start").value is None
        assert node.describe_parameter("method").additional_constraints == f"one of lattice, greedy; {READ_ONLY_NOTE}"
        # read-only: the declared value stays
        assert not node.set_parameters([Parameter("timeout_s", Parameter.Type.DOUBLE, 5.0)])[0].successful
    finally:
        node.destroy_node()


def test_out_of_range_override_is_an_input_error(context: Context) -> None:
    node = make_node(context, [Parameter("attempts", Parameter.Type.INTEGER, 99)])
    try:
        with pytest.raises(InputError, match=r"parameter attempts = 99: must be in \[1, 20\]"):
            declare_params(node, SPECS)
    finally:
        node.destroy_node()


RUNTIME_SPECS = settable(SPECS, ["timeout_s", "attempts", "method"])


def test_settable_flags_only_the_named_specs() -> None:
    flags = {s.name: s.read_only for s in RUNTIME_SPECS}
    assert flags == {"timeout_s": False, "attempts": False, "method": False, "prune": True, "start": True,
                     "pose": True}
    with pytest.raises(ValueError, match="no parameter spec named speed"):
        settable(SPECS, ["speed"])


def no_more_attempts_than_timeout(values: Mapping[str, Any]) -> dict[str, Any]:
    """A node's own cross-field rule, as DriverParams' carry speed <= max speed."""
    if values["attempts"] > values["timeout_s"]:
        raise InputError(f"parameter attempts = {values['attempts']}: must not exceed timeout_s", "parameter")
    return dict(values)


def test_runtime_changes_are_validated_by_the_spec_and_applied(context: Context) -> None:
    node = make_node(context, [])
    applied: list[tuple[dict[str, Any], frozenset[str]]] = []
    try:
        values = declare_params(node, RUNTIME_SPECS)
        runtime = RuntimeParams(node, RUNTIME_SPECS, values, no_more_attempts_than_timeout,
                                lambda p, changed: applied.append((p, changed)))
        assert runtime.writable == ("timeout_s", "attempts", "method")
        assert not node.describe_parameter("timeout_s").read_only
        assert READ_ONLY_NOTE in node.describe_parameter("prune").additional_constraints
        # accepted, stored, and handed to the node with what changed
        ok = node.set_parameters([Parameter("timeout_s", Parameter.Type.DOUBLE, 30.0)])[0]
        assert ok.successful and node.get_parameter("timeout_s").value == 30.0
        assert applied[-1][1] == {"timeout_s"} and applied[-1][0]["timeout_s"] == 30.0
        # an integer for a float parameter is that float (as at start-up)
        assert node.set_parameters([Parameter("timeout_s", Parameter.Type.INTEGER, 40)])[0].successful
        assert node.get_parameter("timeout_s").value == 40.0 and applied[-1][0]["timeout_s"] == 40.0
        refusals = {
            "open bound": (Parameter("timeout_s", Parameter.Type.DOUBLE, 0.0), "must be in (0, 3600]"),
            "range": (Parameter("attempts", Parameter.Type.INTEGER, 50), "out of range"),
            "type": (Parameter("attempts", Parameter.Type.STRING, "many"), "Wrong parameter type"),
            "choice": (Parameter("method", Parameter.Type.STRING, "best"), "must be one of lattice, greedy"),
            "cross-field": (Parameter("attempts", Parameter.Type.INTEGER, 20), None),
            "read-only": (Parameter("prune", Parameter.Type.BOOL, True), "read-only parameter: prune"),
        }
        node.set_parameters([Parameter("timeout_s", Parameter.Type.DOUBLE, 10.0)])
        count = len(applied)
        for what, (param, reason) in refusals.items():
            result = node.set_parameters([param])[0]
            assert not result.successful, what
            assert (reason or "must not exceed timeout_s") in result.reason, (what, result.reason)
        # nothing changed: the old values kept, nothing applied
        assert len(applied) == count
        assert (node.get_parameter("timeout_s").value, node.get_parameter("attempts").value,
                node.get_parameter("method").value, node.get_parameter("prune").value) == (10.0, 3, "lattice", False)
        # several at once are atomic: one bad value refuses them all
        both = node.set_parameters_atomically([Parameter("attempts", Parameter.Type.INTEGER, 5),
                                               Parameter("method", Parameter.Type.STRING, "best")])
        assert not both.successful and node.get_parameter("attempts").value == 3 and len(applied) == count
    finally:
        node.destroy_node()
