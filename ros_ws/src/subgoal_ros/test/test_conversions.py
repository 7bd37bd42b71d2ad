"""The shared codecs: stamps, yaw <-> quaternion, the /map rule (threshold and origin pinned),
/objects both ways, /driver/status (no DDS)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import String
from subgoal_common.errors import InputError
from subgoal_common.geometry import quaternion_from_yaw, wrap_angle, yaw_from_quaternion
from subgoal_common.occupancy import OCCUPIED_ABOVE
from subgoal_common.protocol import DriverState
from subgoal_ros import conversions as conv
from visualization_msgs.msg import Marker, MarkerArray


def test_stamps_round_trip() -> None:
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_234_567_890_123):
        t = conv.to_stamp(ns)
        assert conv.stamp_ns(t) == ns
        assert conv.stamp_sec(t) == pytest.approx(ns * 1e-9)
    assert conv.stamp_ns(conv.sec_to_stamp(12.9999999999)) == 13_000_000_000
    t = Time()
    conv.set_stamp(t, 3_000_000_007)
    assert (t.sec, t.nanosec) == (3, 7)


def test_quaternion_round_trip_and_one_wrap() -> None:
    for yaw in np.linspace(-3 * math.pi, 3 * math.pi, 61):
        q = conv.quaternion(float(yaw))
        assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0)
        back = conv.yaw_of(q)
        assert abs(wrap_angle(back - yaw)) < 1e-12
        assert abs(wrap_angle(conv.planar_yaw(q) - yaw)) < 1e-12
        assert abs(wrap_angle(yaw_from_quaternion(*quaternion_from_yaw(float(yaw))) - yaw)) < 1e-12
    # a non-normalised quaternion has the same yaw
    assert conv.yaw_of(Quaternion(z=2 * math.sin(0.4), w=2 * math.cos(0.4))) == pytest.approx(0.8)
    assert wrap_angle(math.pi) == -math.pi and isinstance(wrap_angle(1.0), float)
    assert wrap_angle(np.array([3 * math.pi, 0.5])).tolist() == pytest.approx([-math.pi, 0.5])


def test_planar_yaw_refuses_what_is_not_a_rotation_about_z() -> None:
    for q, text in [(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0), "zero quaternion"),
                    (Quaternion(x=math.nan, w=1.0), "non-finite"),
                    (Quaternion(x=0.5, y=0.0, z=0.0, w=math.sqrt(0.75)), "not a rotation about z")]:
        with pytest.raises(InputError, match=text) as err:
            conv.planar_yaw(q)
        assert err.value.kind == "orientation"


def grid(values: list[int], w: int, h: int, ox: float = 0.0, oy: float = 0.0, yaw: float = 0.0) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = "map"
    msg.info.width, msg.info.height, msg.info.resolution = w, h, 0.1
    msg.info.origin = conv.pose_msg(ox, oy, yaw)
    msg.data = values
    return msg


def test_map_occupancy_threshold_is_pinned() -> None:
    """> 50 or unknown is occupied; 0..50 free (one threshold for every node)."""
    assert OCCUPIED_ABOVE == 50
    values = [0, 1, 49, 50, 51, 99, 100, -1]
    g = conv.map_from_msg(grid(values, 8, 1))
    assert g.occupied.tolist() == [[False, False, False, False, True, True, True, True]]


def test_map_origin_rule_rows_are_y_from_the_lower_left_cell() -> None:
    g = conv.map_from_msg(grid([0, 100, 0, 0, 0, 100], 3, 2, ox=-1.0, oy=2.0))
    assert g.shape == (2, 3) and g.cell == pytest.approx(0.1) and g.origin == (-1.0, 2.0)
    assert g.occupied[0, 1] and g.occupied[1, 2] and g.occupied.sum() == 2
    assert g.cell_of(-1.0 + 0.15, 2.0 + 0.05) == (0, 1)  # data[1]: row 0 (lowest y), column 1
    assert g.cell_of(-1.0 + 0.25, 2.0 + 0.15) == (1, 2)
    assert g.centre(0, 0).tolist() == pytest.approx([-0.95, 2.05])


@pytest.mark.parametrize(("msg", "kind"), [
    (grid([0, 0], 3, 1), "map_size"),
    (grid([], 0, 0), "map_size"),
    (grid([0], 1, 1, yaw=0.1), "map_origin"),
    (grid([0], 1, 1, ox=math.inf), "map_origin"),
])
def test_map_refusals(msg: OccupancyGrid, kind: str) -> None:
    with pytest.raises(InputError) as err:
        conv.map_from_msg(msg)
    assert err.value.kind == kind and "\n" not in str(err.value)


def test_grid_msg_round_trip() -> None:
    values = np.array([[0, 100, -1], [0, 0, 100]], dtype=np.int8)
    msg = conv.grid_msg(values, 0.05, 1_500_000_000, origin=(0.5, -0.5))
    assert msg.header.stamp.sec == 1 and msg.header.stamp.nanosec == 500_000_000
    g = conv.map_from_msg(msg)
    assert g.origin == (0.5, -0.5) and g.occupied.tolist() == [[False, True, True], [False, False, True]]


def test_objects_round_trip_and_skips() -> None:
    objs = [conv.ObjectMarker("B", 1, (1.0, 2.0, 0.5), (0.3, 0.2), 0.25, {"id": "B", "holding": [0, 0, 0]}),
            conv.ObjectMarker("A", 0, (0.5, 0.5, -3.0), (0.4, 0.4), 0.25, {"id": "A"})]
    msg = conv.objects_msg(objs, "map", conv.to_stamp(5))
    assert [m.ns for m in msg.markers] == ["objects", "objects_label", "objects_info"] * 2
    assert msg.markers[1].text == "A" and msg.markers[2].color.a == 0.0
    assert msg.markers[0].pose.position.z == pytest.approx(0.125) and msg.markers[0].text == "A"
    back, problems = conv.objects_from_msg(msg)
    assert problems == []
    assert [o.id for o in back] == ["A", "B"]
    for got, want in zip(back, sorted(objs, key=lambda o: o.index), strict=True):
        assert got.pose == pytest.approx(want.pose) and got.size == pytest.approx(want.size)
        assert got.info == want.info and got.height == pytest.approx(0.25)
    # a cube without its info text keeps its id from the cube's text; bad ones are named, not raised
    bad = MarkerArray()
    bad.markers = [msg.markers[0], msg.markers[1],
                   conv.marker("objects", 5, Marker.CUBE, conv.pose_msg(0, 0, 0), (0.0, 1.0, 1.0),
                               conv.OBJECT_RGBA, "map", Time(), "Z"),
                   conv.marker("objects", 6, Marker.CUBE, conv.pose_msg(0, 0, 0), (1.0, 1.0, 1.0),
                               conv.OBJECT_RGBA, "odom", Time(), "Y"),
                   conv.marker("objects", 7, Marker.CUBE, conv.pose_msg(0, 0, 0), (1.0, 1.0, 1.0),
                               conv.OBJECT_RGBA, "map", Time(), "X"),
                   conv.marker("objects_info", 7, Marker.TEXT_VIEW_FACING, conv.pose_msg(0, 0, 0), (1.0, 1.0, 1.0),
                               conv.OBJECT_RGBA, "map", Time(), "{not json")]
    back, problems = conv.objects_from_msg(bad)
    assert [o.id for o in back] == ["A"] and back[0].info == {}
    assert len(problems) == 3 and "invalid size" in problems[0] and "frame" in problems[1]
    assert "not JSON" in problems[2]


def test_driver_status_both_ways() -> None:
    msg = conv.driver_status_msg("12.000000005", "reached", math.inf, "done")
    assert json.loads(msg.data) == {"goal": "12.000000005", "state": "reached", "remaining_m": -1.0,
                                    "message": "done"}
    st = conv.driver_status_from_msg(msg)
    assert st.goal_ns == 12_000_000_005 and st.state is DriverState.REACHED
    with pytest.raises(InputError) as err:
        conv.driver_status_from_msg(String(data="{"))
    assert err.value.kind == "protocol"
