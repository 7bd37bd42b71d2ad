"""The transform tree from odometry and localisation (subgoal_common.frames)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from subgoal_common.frames import (
    BASE_FRAME,
    CAMERA_FRAME,
    MAP_FRAME,
    ODOM_FRAME,
    OPTICAL_QUATERNION,
    StampedPoses,
    TfBuilder,
    Transform,
    compose,
    inverse,
    static_transforms,
)


def quaternion_matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def test_camera_optical_looks_along_base_x_with_x_right_and_y_down() -> None:
    r = quaternion_matrix(OPTICAL_QUATERNION)
    # columns: the optical axes in base_link (perception's R_BASE_OPTICAL)
    assert np.allclose(r, [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cam = next(t for t in static_transforms() if t.child == CAMERA_FRAME)
    assert cam.parent == BASE_FRAME and cam.translation == (0.0, 0.0, 0.17)


def test_map_odom_times_odom_base_is_the_localised_pose() -> None:
    b = TfBuilder()
    odom = (1.0, 2.0, 0.5)
    localised = (1.2, 1.9, 0.55)
    out = b.on_odom(10, odom)
    assert [(t.parent, t.child) for t in out] == [(ODOM_FRAME, BASE_FRAME)]
    (mo,) = b.on_localised(10, localised)
    assert (mo.parent, mo.child, mo.stamp_ns) == (MAP_FRAME, ODOM_FRAME, 10)
    est = compose(mo.pose2d(), out[0].pose2d())
    assert est == pytest.approx(localised, abs=1e-12)


def test_localised_pose_waits_for_its_odometry_and_interpolates_a_lost_sample() -> None:
    b = TfBuilder()
    b.on_odom(0, (0.0, 0.0, 0.0))
    assert b.on_localised(20, (2.0, 0.0, 0.0)) == []  # odometry at 20 not there yet
    out = b.on_odom(30, (3.0, 0.0, 0.0))  # the sample at 20 was lost: interpolated
    assert [(t.parent, t.child) for t in out] == [(ODOM_FRAME, BASE_FRAME), (MAP_FRAME, ODOM_FRAME)]
    assert out[1].pose2d() == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert b.on_localised(-5, (0.0, 0.0, 0.0)) == []  # older than the buffer: nothing


def test_stamped_poses_interpolate_yaw_the_short_way() -> None:
    buf = StampedPoses()
    buf.add(0, (0.0, 0.0, math.pi - 0.1))
    buf.add(10, (1.0, 0.0, -math.pi + 0.1))
    x, _, th = buf.at(5) or (None, None, None)
    assert x == pytest.approx(0.5) and th is not None
    assert abs(abs(th) - math.pi) < 1e-9
    assert buf.at(11) is None and buf.at(-1) is None


def test_transform_yaw_round_trip() -> None:
    for th in (-3.0, -1.0, 0.0, 0.7, 3.1):
        assert Transform.planar("a", "b", 0, (0.0, 0.0, th)).yaw() == pytest.approx(th)
    p = (0.3, -1.2, 2.0)
    assert compose(p, inverse(p)) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
