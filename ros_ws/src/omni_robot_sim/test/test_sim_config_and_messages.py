"""Parameter validation, the static map, and the message conversions of the simulator node."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import fields, replace
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped
from omni_robot_sim import conversions as conv
from omni_robot_sim.config import SimConfig, config_defaults
from omni_robot_sim.world import ScanData, SimWorld
from subgoal_common.errors import InputError
from subgoal_common.scenario import Scenario
from subgoal_ros import conversions as rc

MakeWorld = Callable[..., SimWorld]
MakeScenario = Callable[..., Scenario]


def test_defaults_are_valid_and_match_the_shared_constants() -> None:
    cfg = SimConfig()
    assert cfg.validate() == []
    assert cfg.n_rays == 541
    assert (cfg.object_height, cfg.qr_size, cfg.qr_center_height) == (0.25, 0.12, 0.17)
    assert (cfg.reflector_width, cfg.reflector_height, cfg.laser_height, cfg.camera_height) == (0.06, 0.12, 0.10, 0.17)
    assert (cfg.laser_range_min, cfg.laser_range_max, cfg.laser_noise) == (0.05, 8.0, 0.01)
    assert (cfg.image_width, cfg.image_height) == (640, 480)
    assert math.degrees(cfg.camera_hfov) == pytest.approx(60.0)
    assert (cfg.scan_rate, cfg.camera_rate, cfg.odom_rate, cfg.cmd_timeout) == (10.0, 5.0, 50.0, 0.5)
    assert (cfg.clock_rate, cfg.ground_truth_rate) == (20.0, 50.0)
    assert list(config_defaults()) == [f.name for f in fields(SimConfig)]


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("scan_rate", 0.0),
        ("scan_rate", 1000.0),
        ("physics_dt", 0.5),
        ("real_time_factor", -1.0),
        ("laser_noise", -0.1),
        ("laser_range_max", 0.01),
        ("image_width", 8),
        ("camera_hfov", 3.0),
        ("max_speed", 0.0),
        ("lift_tolerance_xy", -1.0),
        ("seed", -3),
        ("qr_center_height", 0.24),
        ("cmd_timeout", float("nan")),
        ("laser_height", 0.3),
        ("scenario", " "),
    ],
)
def test_each_bad_value_is_named_in_one_line(name: str, value: Any) -> None:
    problems = replace(SimConfig(), **{name: value}).validate()
    assert problems, name
    assert problems[0].startswith(f"parameter {name} = ")
    assert "\n" not in problems[0]


def test_static_map_holds_the_obstacles_cell_exactly(make_world: MakeWorld, field3: Scenario) -> None:
    grid = make_world(field3).occupancy()
    assert grid.shape == (70, 54)  # 3.5 m / 0.05 rows, 2.7 m / 0.05 columns
    assert set(np.unique(grid)) == {0, 100}
    rows, cols = np.nonzero(grid == 100)
    # the bay's lower wall: x 1.0..2.7 (columns 20..53), y 2.75..2.85 (rows 55..56)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (55, 56, 20, 53)
    assert len(rows) == 2 * 34
    msg = rc.grid_msg(grid, 0.05, 0)
    assert (msg.info.width, msg.info.height, msg.info.resolution) == (54, 70, 0.05)
    assert msg.header.frame_id == "map" and msg.info.origin.position.x == 0.0
    assert msg.data[55 * 54 + 20] == 100 and msg.data[54 * 54 + 20] == 0 and msg.data[55 * 54 + 19] == 0


def test_scan_message() -> None:
    n = 541
    ranges = np.linspace(0.5, 2.0, n).astype(np.float32)
    ranges[3], ranges[4] = np.inf, -np.inf
    scan = ScanData(
        stamp_ns=1_500_000_000,
        angle_min=-0.75 * math.pi,
        angle_increment=math.pi / 360,
        ranges=ranges,
        intensities=np.full(n, 100.0, dtype=np.float32),
    )
    msg = conv.scan_msg(scan, 0.05, 8.0, 0.1)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (1, 500_000_000, "laser")
    assert len(msg.ranges) == n and len(msg.intensities) == n
    assert msg.angle_max == pytest.approx(0.75 * math.pi, abs=1e-6)
    assert (msg.range_min, msg.range_max, msg.scan_time) == pytest.approx((0.05, 8.0, 0.1))
    assert msg.ranges[3] == math.inf and msg.ranges[4] == -math.inf
    assert msg.ranges[0] == pytest.approx(0.5)


def test_image_and_camera_info_messages() -> None:
    img = np.zeros((480, 640, 3), dtype=np.uint8)
    img[1, 2] = (10, 20, 30)
    msg = conv.image_msg(img, 7)
    assert (msg.width, msg.height, msg.encoding, msg.step, msg.header.frame_id) == (
        640,
        480,
        "rgb8",
        1920,
        "camera_optical",
    )
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(480, 640, 3)
    assert np.array_equal(data, img)
    conv.fill_image(msg, img[::-1].copy(), 9)  # the node reuses one message: pixels and stamp replaced
    assert np.array_equal(np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(480, 640, 3), img[::-1])
    assert msg.header.stamp.nanosec == 9 and len(msg.data) == 640 * 480 * 3
    info = conv.camera_info_msg(640, 480, 554.0, 554.0, 320.0, 239.0, 7)
    assert list(info.k) == [554.0, 0.0, 320.0, 0.0, 554.0, 239.0, 0.0, 0.0, 1.0]
    assert list(info.p) == [554.0, 0.0, 320.0, 0.0, 0.0, 554.0, 239.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert info.distortion_model == "plumb_bob" and list(info.d) == [0.0] * 5


def test_commands_in_a_wrong_frame_or_not_finite_are_rejected() -> None:
    msg = TwistStamped()
    msg.header.frame_id = "base_link"
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z = 0.1, -0.2, 0.3
    assert conv.twist_from_msg(msg) == (0.1, -0.2, 0.3)
    msg.header.frame_id = ""
    assert conv.twist_from_msg(msg) == (0.1, -0.2, 0.3)
    msg.header.frame_id = "map"
    with pytest.raises(InputError) as err:
        conv.twist_from_msg(msg)
    assert err.value.kind == "frame" and "frame 'map' rejected" in str(err.value)
    msg.header.frame_id = "base_link"
    msg.twist.linear.y = math.nan
    for _ in range(2):
        with pytest.raises(InputError) as err:
            conv.twist_from_msg(msg)
        assert err.value.kind == "non-finite" and "non-finite velocity" in str(err.value)
        msg.twist.linear.y, msg.twist.angular.z = 0.0, math.inf


def test_ground_truth_markers() -> None:
    poses = {"A": np.array([1.0, 2.0, 0.5]), "B": np.array([0.5, 0.5, 0.0])}
    msg = conv.objects_msg(poses, {"A": (0.4, 0.3), "B": (0.2, 0.2)}, 0.25, "B", 3)
    assert [m.text for m in msg.markers] == ["A", "B"]
    a = msg.markers[0]
    assert (a.ns, a.type, a.header.frame_id) == ("sim_objects", a.CUBE, "map")
    assert (a.pose.position.x, a.pose.position.y, a.pose.position.z) == pytest.approx((1.0, 2.0, 0.125))
    assert 2 * math.atan2(a.pose.orientation.z, a.pose.orientation.w) == pytest.approx(0.5)
    assert (a.scale.x, a.scale.y, a.scale.z) == pytest.approx((0.4, 0.3, 0.25))
    assert len({m.id for m in msg.markers}) == 2


def test_the_loop_timer_wakes_for_about_two_physics_steps_when_throttled() -> None:
    from omni_robot_sim.timing import LOOP_PERIOD, loop_period

    assert loop_period(SimConfig(real_time_factor=0.0)) == LOOP_PERIOD  # unthrottled: always due
    assert loop_period(SimConfig(real_time_factor=4.0)) == pytest.approx(0.005)  # 2 x 10 ms / 4
    assert loop_period(SimConfig(real_time_factor=1.0)) == pytest.approx(0.02)
    assert loop_period(SimConfig(real_time_factor=100.0)) == LOOP_PERIOD
