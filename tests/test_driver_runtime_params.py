"""The real `driver` (with `sim`) takes parameter changes at run time through the standard parameter
services (`ros2 param set /driver max_speed 0.1`): a lower maximum speed shows in the robot's ground-truth
speed on the path it is following; a bad value is refused with the reason and the old one kept; a
structural parameter is read-only and its descriptor says so.
"""
from __future__ import annotations

import math
from typing import Any

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from test_driver_topics import Rig, t_of

pytestmark = [pytest.mark.subgraph, pytest.mark.topic]


def value(kind: int, v: Any) -> ParameterValue:
    field = {ParameterType.PARAMETER_DOUBLE: "double_value", ParameterType.PARAMETER_STRING: "string_value",
             ParameterType.PARAMETER_INTEGER: "integer_value", ParameterType.PARAMETER_BOOL: "bool_value"}[kind]
    return ParameterValue(type=kind, **{field: v})


def set_param(probe: Any, name: str, kind: int, v: Any) -> Any:
    """One SetParameters call on /driver/set_parameters: its result (successful, reason)."""
    request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value(kind, v))])
    return probe.call(SetParameters, "/driver/set_parameters", request, timeout=20.0).results[0]


def get_param(probe: Any, name: str) -> Any:
    response = probe.call(GetParameters, "/driver/get_parameters", GetParameters.Request(names=[name]), timeout=20.0)
    return response.values[0]


def speeds(probe: Any, since: float) -> list[float]:
    """Ground-truth speeds (m/s) over 0.2 s (sim) windows of /sim/robot_pose after `since`."""
    with probe._lock:
        msgs = list(probe.messages["/sim/robot_pose"])
    poses = [(t_of(m.header.stamp), m.pose.position.x, m.pose.position.y) for m in msgs]
    poses = [p for p in poses if p[0] > since]
    out = []
    j = 0
    for i in range(len(poses)):
        while j < len(poses) and poses[j][0] < poses[i][0] + 0.2:
            j += 1
        if j < len(poses):
            dt = poses[j][0] - poses[i][0]
            out.append(math.hypot(poses[j][1] - poses[i][1], poses[j][2] - poses[i][2]) / dt)
    return out


def test_max_speed_set_at_run_time_slows_the_robot_and_bad_values_are_refused(launch: Any, probe: Any) -> None:
    rig = Rig(launch, probe)
    double, string = ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_STRING
    # refusals first: each with its reason, the old value kept
    refused = {
        "max_speed": (double, 0.0, "must be in (0, 2]"),
        "carry_max_speed": (double, 0.9, "must not exceed max_speed"),
        "heading_gain": (string, "fast", "Wrong parameter type"),
        "control_rate": (double, 10.0, "read-only parameter: control_rate"),
    }
    for name, (kind, v, reason) in refused.items():
        result = set_param(probe, name, kind, v)
        assert not result.successful and reason in result.reason, (name, result.reason)
    assert get_param(probe, "max_speed").double_value == 0.4 and get_param(probe, "control_rate").double_value == 20.0
    described = probe.call(DescribeParameters, "/driver/describe_parameters",
                           DescribeParameters.Request(names=["control_rate", "max_speed"]), timeout=20.0).descriptors
    assert described[0].read_only and "read-only" in described[0].additional_constraints
    assert not described[1].read_only and described[1].floating_point_range[0].to_value == 2.0
    # a 2 m goal at the default 0.4 m/s; once the robot is fast, the maximum goes down to 0.1 m/s
    key = rig.goal(0.4, 2.4, math.pi / 2)
    t0 = rig.truth()[0]
    probe.wait_for(lambda: max(speeds(probe, t0), default=0.0) > 0.25, 60.0, "the robot above 0.25 m/s")
    # the carrying speed may not exceed the maximum: lowering the maximum alone below it is refused
    result = set_param(probe, "max_speed", double, 0.1)
    assert not result.successful and "carry_max_speed = 0.25: must not exceed max_speed (0.1)" in result.reason
    for name in ("carry_max_speed", "max_speed"):
        result = set_param(probe, name, double, 0.1)
        assert result.successful, (name, result.reason)
    assert get_param(probe, "max_speed").double_value == 0.1
    t_set = rig.truth()[0]

    def state() -> str:
        mine = rig.statuses(key)
        return str(mine[-1]["state"]) if mine else "active"

    probe.wait_for(lambda: rig.truth()[0] > t_set + 3.0 or state() != "active", 60.0, "3 s (sim) at the new speed")
    after = speeds(probe, t_set + 1.0)  # 1 s (sim) to brake from 0.4 to 0.1 m/s
    moving = state() == "active"
    assert after and max(after) < 0.13, (max(after), moving)
    assert moving, "the goal ended before the slower part could be measured"
    status = rig.final(key, timeout=120.0)
    assert status["state"] == "reached", status
    assert "parameters changed: max_speed = 0.1" in rig.driver.log()
    assert get_param(probe, "carry_max_speed").double_value == 0.1
    assert rig.alive() and "Traceback" not in rig.driver.log()
