"""qr_perception's decoding, pose and fusion on the simulator's own renderer and laser (no ROS).

omni_robot_sim.world.SimWorld renders the camera (pybullet TinyRenderer) and casts the laser for
the field3 scenario; for every face of every object, views from 0.4-1.0 m and 0-45 deg (from inside the field) go
through the same functions the perception node uses. Complements the synthetic views of
ros_ws/src/qr_perception/test/test_qr_codes.py with the images the node will really get.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import pytest
from qr_perception.geometry import Pose2D, angle_diff, face_pose, face_width, object_from_face
from qr_perception.qr import QrReader, code_regions, estimate_face_pose, fuse_with_scan
from qr_perception.reflectors import ReflectorParams, Scan, find_reflectors, scan_points
from subgoal_common.payload import FieldBounds, PayloadError, parse_payload

pytestmark = pytest.mark.unit

world_mod = pytest.importorskip("omni_robot_sim.world")
scenario_mod = pytest.importorskip("subgoal_common.scenario")


@dataclass
class View:
    oid: str
    face: int
    d: float
    angle: int
    decoded: bool = False
    cam: tuple[float, float] = (math.nan, math.nan)
    fused: bool = False
    fus: tuple[float, float] = (math.nan, math.nan)


@pytest.fixture(scope="module")
def views() -> Iterator[list[View]]:
    sc = scenario_mod.load_scenario("field3")
    world: Any = world_mod.SimWorld(sc)
    try:
        fx, fy, cx, cy = world.intrinsics()
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        bounds = FieldBounds(sc.width, sc.height)
        reader = QrReader("zxing")
        rng = np.random.default_rng(0)
        out = []
        for spec in sc.objects:
            obj = Pose2D(*(float(v) for v in world.object_pose(spec.id)))
            size = (float(spec.size[0]), float(spec.size[1]))
            for face in range(4):
                for d in (0.4, 0.6, 0.8, 1.0):
                    for ang in (0, 30, 45):
                        fp = face_pose(obj, face, size)
                        b = fp.yaw + math.radians(ang) * (1 if rng.random() < 0.5 else -1)
                        rx, ry = fp.x + d * math.cos(b), fp.y + d * math.sin(b)
                        robot = Pose2D(rx, ry, math.atan2(fp.y - ry, fp.x - rx))
                        r = sc.robot_radius
                        if not (r <= rx <= sc.width - r and r <= ry <= sc.height - r):
                            continue  # the robot would stand outside the field (behind a wall)
                        out.append(
                            evaluate(
                                world, reader, k, bounds, spec.id, obj, size, face, robot, View(spec.id, face, d, ang)
                            )
                        )
        yield out
    finally:
        world.close()


def evaluate(
    world: Any,
    reader: QrReader,
    k: np.ndarray,
    bounds: FieldBounds,
    oid: str,
    obj: Pose2D,
    size: tuple[float, float],
    face: int,
    robot: Pose2D,
    v: View,
) -> View:
    img = world.render_from((robot.x, robot.y, robot.yaw))
    gray = np.asarray(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), np.uint8)
    sd = world.scan_from((robot.x, robot.y, robot.yaw))
    r = np.asarray(sd.ranges, np.float64)
    scan = Scan(
        sd.angle_min,
        sd.angle_min + sd.angle_increment * (len(r) - 1),
        sd.angle_increment,
        0.05,
        10.0,
        r,
        np.asarray(sd.intensities, np.float64),
    )
    strips = [(c.x, c.y) for c in find_reflectors(scan, ReflectorParams(sensing_radius=1.5))]
    regions = code_regions(strips, k, (gray.shape[1], gray.shape[0]), 0.12, 0.17, 0.17, 1.5)  # as the node
    for det in reader.read(gray, regions).codes:
        try:
            p = parse_payload(det.data, bounds)
        except PayloadError:
            continue
        if (p.id, p.face) != (oid, face):
            continue
        v.decoded = True
        est = estimate_face_pose(det.corners, k, None, 0.12, 0.17, 0.17)
        if est is None:
            continue
        fm = robot.compose(est.pose)
        o = object_from_face(fm, face, size)
        v.cam = (math.hypot(o.x - obj.x, o.y - obj.y), abs(angle_diff(o.yaw, obj.yaw)))
        pts, _ = scan_points(scan)
        cl = [c.transformed(robot) for c in find_reflectors(scan, ReflectorParams(sensing_radius=1.5))]
        f = fuse_with_scan(
            fm,
            face_width(face, size),
            robot.transform_array(pts),
            [(c.x, c.y) for c in cl],
            (robot.x, robot.y),
            0.15,
            math.radians(25),
        )
        of = object_from_face(f.pose, face, size)
        v.fused = f.laser
        v.fus = (math.hypot(of.x - obj.x, of.y - obj.y), abs(angle_diff(of.yaw, obj.yaw)))
    return v


def test_simulator_views_decode_and_locate_the_objects(views: list[View]) -> None:
    print()
    for d in (0.4, 0.6, 0.8, 1.0):
        sel = [v for v in views if v.d == d]
        dec = [v for v in sel if v.decoded]
        fus = [v for v in dec if v.fused]
        print(
            f"d={d}: decoded {len(dec)}/{len(sel)}; camera only max {max(v.cam[0] for v in dec) * 100:.2f} cm "
            f"{math.degrees(max(v.cam[1] for v in dec)):.2f} deg; fused {len(fus)}/{len(dec)} max "
            f"{max((v.fus[0] for v in fus), default=0) * 100:.2f} cm "
            f"{math.degrees(max((v.fus[1] for v in fus), default=0)):.2f} deg"
        )
    missed = [(v.oid, v.face, v.d, v.angle) for v in views if not v.decoded]
    print("missed:", missed)
    # field3: C's face 1 looks at the bay's lower wall 0.3 m away, so it is hidden beyond ~0.5 m
    assert all(v.decoded for v in views if (v.oid, v.face) != ("C", 1))
    dec = [v for v in views if v.decoded]
    assert max(v.cam[0] for v in dec) <= 0.03 and math.degrees(max(v.cam[1] for v in dec)) <= 5.0
    fus = [v for v in dec if v.fused]
    assert len(fus) >= 0.9 * len(dec)
    assert max(v.fus[0] for v in fus) <= 0.03 and math.degrees(max(v.fus[1] for v in fus)) <= 5.0
