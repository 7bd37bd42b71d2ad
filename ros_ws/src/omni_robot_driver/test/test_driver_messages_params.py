"""The driver's parameters, status reports and message conversions (no node)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from omni_robot_driver import conversions as conv
from omni_robot_driver.goals import GoalState, ProgressMonitor, Status, stamp_text
from omni_robot_driver.params import defaults, parse_params
from qr_perception.conversions import objects_to_markers
from qr_perception.geometry import Pose2D
from qr_perception.tracker import TrackedObject
from sensor_msgs.msg import LaserScan
from subgoal_common.errors import InputError
from subgoal_common.payload import Payload


def test_defaults_are_valid() -> None:
    p = parse_params(defaults())
    assert (p.max_speed, p.max_angular_speed, p.control_rate) == (0.4, 1.0, 20.0)
    assert p.initial_pose == () and p.scenario == "field3"


@pytest.mark.parametrize(
    ("name", "value", "needle"),
    [
        ("max_speed", -0.1, "parameter max_speed = -0.1: must be in (0, 2]"),
        ("max_speed", True, "must be a number"),
        ("control_rate", "fast", "must be a number"),
        ("scan_min_points", 2.5, "must be an integer"),
        ("scan_sigma", math.nan, "must be a finite number"),
        ("initial_pose", [1.0, 2.0], "must be a list of numbers of length 0 or 3"),
        ("initial_pose", "origin", "must be a list of numbers"),
        ("scenario", "  ", "must be a non-empty string"),
        ("carry_max_speed", 0.5, "must not exceed max_speed"),
    ],
)
def test_bad_values_name_the_parameter(name: str, value: object, needle: str) -> None:
    values = defaults()
    values[name] = value
    with pytest.raises(InputError, match=None) as err:
        parse_params(values)
    assert needle in str(err.value) and f"parameter {name}" in str(err.value)


def test_integers_are_accepted_for_floats_and_lists_become_tuples() -> None:
    values = defaults()
    values.update(max_speed=1, initial_pose=[1, 2, 0])
    p = parse_params(values)
    assert p.max_speed == 1.0 and isinstance(p.max_speed, float)
    assert p.initial_pose == (1.0, 2.0, 0.0)


def test_status_json_has_exactly_the_contract_keys() -> None:
    s = Status(stamp_text(12, 5_000_000), GoalState.ACTIVE, 1.23456, "following a 1.23 m path")
    data = json.loads(s.to_json())
    assert data == {"goal": "12.005000000", "state": "active", "remaining_m": 1.2346,
                    "message": "following a 1.23 m path"}
    assert json.loads(Status("0.000000000", GoalState.REFUSED, math.nan, "x").to_json())["remaining_m"] == -1.0


def test_progress_monitor_flags_a_stall_after_the_timeout() -> None:
    m = ProgressMonitor(timeout_ns=2_000_000_000, distance=0.02)
    assert not m.stalled(0, 1.0)
    assert not m.stalled(1_000_000_000, 0.95)  # progress: the clock restarts at 1 s
    assert not m.stalled(2_500_000_000, 0.94)  # 1 cm is no progress, but only 1.5 s
    assert m.stalled(3_100_000_000, 0.94)
    assert m.idle_s(3_100_000_000) == pytest.approx(2.1)
    starved = ProgressMonitor(timeout_ns=2_000_000_000, distance=0.02, min_updates=10)
    assert not starved.stalled(0, 1.0)
    assert not starved.stalled(30_000_000_000, 1.0)  # 30 s of sim time, but only one look at it


def _goal(frame: str = "map", x: float = 1.0, qz: float = 0.0, qw: float = 1.0, qx: float = 0.0) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp = Time(sec=7, nanosec=42)
    msg.pose.position.x, msg.pose.position.y = x, 2.0
    msg.pose.orientation.x, msg.pose.orientation.z, msg.pose.orientation.w = qx, qz, qw
    return msg


def test_goals_are_read_or_rejected_with_a_reason() -> None:
    g = conv.goal_from_msg(_goal(qz=math.sin(0.5), qw=math.cos(0.5)))
    assert g.stamp == "7.000000042" and g.pose == pytest.approx([1.0, 2.0, 1.0])
    unnormalised = conv.goal_from_msg(_goal(qz=0.0, qw=2.0))
    assert unnormalised.pose[2] == pytest.approx(0.0)
    for msg, kind, needle in [
        (_goal(frame="odom"), "goal_frame", "frame 'odom', goals must be in 'map'"),
        (_goal(x=math.nan), "goal_nan", "non-finite position"),
        (_goal(qx=0.7, qw=0.7), "goal_orientation", "not a rotation about z"),
        (_goal(qw=0.0), "goal_orientation", "zero quaternion"),
    ]:
        with pytest.raises(InputError) as err:
            conv.goal_from_msg(msg)
        assert err.value.kind == kind and needle in str(err.value)
        assert str(err.value).startswith("goal 7.000000042 refused")


def test_map_cells_above_50_and_unknown_are_occupied() -> None:
    msg = OccupancyGrid()
    msg.header.frame_id = "map"
    msg.info.resolution = 0.05
    msg.info.width, msg.info.height = 3, 2
    msg.info.origin.position.x, msg.info.origin.position.y = 1.0, -2.0
    msg.info.origin.orientation.w = 1.0
    msg.data = [0, 51, -1, 50, 100, 0]
    grid = conv.map_from_msg(msg)
    assert grid.occupied.tolist() == [[False, True, True], [False, True, False]]  # row 0 = lowest y
    assert grid.origin == (1.0, -2.0) and grid.width == pytest.approx(0.15)
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = math.sin(0.25), math.cos(0.25)
    with pytest.raises(InputError, match="rotated origin"):
        conv.map_from_msg(msg)
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = 0.0, 1.0
    msg.data = [0, 0]
    with pytest.raises(InputError, match="cells"):
        conv.map_from_msg(msg)
    msg.header.frame_id = "odom"
    with pytest.raises(InputError, match="frame"):
        conv.map_from_msg(msg)


def test_objects_from_perceptions_own_markers() -> None:
    """The contract with qr_perception: its /objects message, read back by the driver."""
    payload = Payload(id="A", target=(2.45, 3.175, 0.0), face=1, size=(0.4, 0.3), holding=(-0.45, 0.0, 0.0))
    tracked = TrackedObject(payload=payload, pose=Pose2D(0.55, 1.6, math.pi / 2), weight=1.0, index=3, faces={1})
    msg = objects_to_markers([tracked], "map", Time(sec=1), 0.25)
    objects, problems = conv.objects_from_msg(msg)
    assert problems == []
    (a,) = objects
    assert a.id == "A" and a.pose == pytest.approx([0.55, 1.6, math.pi / 2])
    assert a.size == pytest.approx([0.4, 0.3]) and a.holding == pytest.approx([-0.45, 0.0, 0.0])
    assert a.holding_pose() == pytest.approx([0.55, 1.15, math.pi / 2])
    next(m for m in msg.markers if m.ns == "objects_info").text = "{not json"
    objects, problems = conv.objects_from_msg(msg)
    assert objects == [] and "not JSON" in problems[0]


def test_odometry_and_scans_to_core_values() -> None:
    odom = Odometry()
    odom.header.stamp = Time(sec=2, nanosec=500)
    odom.pose.pose.position.x = 0.3
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(0.1), math.cos(0.1)
    odom.twist.twist.linear.x = 0.2
    stamp, pose, twist = conv.odom_from_msg(odom)
    assert stamp == 2_000_000_500 and pose == pytest.approx([0.3, 0.0, 0.2]) and twist == (0.2, 0.0, 0.0)
    scan = LaserScan()
    scan.header.stamp = Time(sec=3)
    scan.angle_min, scan.angle_increment = -math.pi / 2, math.pi / 2
    scan.range_min, scan.range_max = 0.05, 8.0
    scan.ranges = [1.0, math.inf, 2.0]
    parsed_scan = conv.scan_from_msg(scan)
    assert parsed_scan[0] == 3_000_000_000
    assert parsed_scan[1] == pytest.approx(np.array([[0.0, -1.0], [0.0, 2.0]]), abs=1e-7)
    scan.ranges = []
    with pytest.raises(InputError, match="empty scan"):
        conv.scan_from_msg(scan)


def test_outgoing_messages() -> None:
    twist = conv.twist_msg((0.1, -0.2, 0.3), 1_500_000_000)
    assert twist.header.frame_id == "base_link"
    assert (twist.header.stamp.sec, twist.header.stamp.nanosec) == (1, 5 * 10**8)
    assert (twist.twist.linear.x, twist.twist.linear.y, twist.twist.angular.z) == (0.1, -0.2, 0.3)
    path = conv.path_msg(np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2]]), 10)
    assert path.header.frame_id == "map" and len(path.poses) == 2
    assert path.poses[1].pose.orientation.z == pytest.approx(math.sin(math.pi / 4))
    status = conv.status_msg(Status("1.000000000", GoalState.REACHED, 0.004, "reached"))
    assert json.loads(status.data)["state"] == "reached"
