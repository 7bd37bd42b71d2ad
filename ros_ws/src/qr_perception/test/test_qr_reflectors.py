"""Reflector clustering: hand-computed scans, scan validation, and ray-cast boxes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from qr_perception.geometry import Pose2D, angle_diff, face_pose
from qr_perception.reflectors import (
    Cluster,
    ReflectorParams,
    Scan,
    ScanError,
    find_reflectors,
    fit_face_line,
    validate_scan,
)
from qr_perception.synth import SynthObject, render_scan
from subgoal_common.payload import Payload

STEP = 0.01  # rad


def wall_scan(distance: float, bright: list[tuple[float, float]], n: int = 101, high: float = 1000.0) -> Scan:
    """Rays at angles -0.5 .. 0.5 rad (step 0.01) onto a wall x = distance; returns whose y lies in
    one of the `bright` (y_lo, y_hi) intervals are reflective."""
    a = -0.5 + STEP * np.arange(n)
    r = distance / np.cos(a)
    y = distance * np.tan(a)
    inten = np.full(n, 100.0)
    for lo, hi in bright:
        inten[(y >= lo) & (y <= hi)] = high
    return Scan(float(a[0]), float(a[-1]), STEP, 0.05, 10.0, r, inten)


def test_one_strip_straight_ahead_hand_computed() -> None:
    scan = wall_scan(0.6, [(-0.03, 0.03)])
    (c,) = find_reflectors(scan)
    # bright rays: |0.6 tan a| <= 0.03 -> |a| <= 0.04998 -> a = -0.04 .. 0.04 (9 rays)
    assert c.n == 9
    assert c.width == pytest.approx(2 * 0.6 * math.tan(0.04), abs=1e-9)
    assert (c.x, c.y) == pytest.approx((0.6, 0.0), abs=1e-9)
    assert c.normal_fitted
    assert abs(angle_diff(c.normal_yaw, math.pi)) < 1e-9  # the wall faces the sensor


def test_two_strips_are_two_clusters_nearest_first() -> None:
    scan = wall_scan(0.5, [(-0.20, -0.14), (0.10, 0.16)])
    cs = find_reflectors(scan)
    assert len(cs) == 2
    ys = sorted(c.y for c in cs)
    # rays hitting y in [-0.20, -0.14]: a in [atan(-0.4), atan(-0.28)] = [-0.3805, -0.2730] -> -0.38..-0.28
    exp_lo = np.mean(0.5 * np.tan(np.arange(-0.38, -0.2799, STEP)))
    exp_hi = np.mean(0.5 * np.tan(np.arange(0.20, 0.3101, STEP)))
    assert ys[0] == pytest.approx(exp_lo, abs=0.003)  # projected onto the fitted line: ~ the mean
    assert ys[1] == pytest.approx(exp_hi, abs=0.003)
    assert math.hypot(cs[0].x, cs[0].y) <= math.hypot(cs[1].x, cs[1].y)


def test_strip_beyond_the_sensing_radius_is_ignored() -> None:
    scan = wall_scan(0.9, [(-0.03, 0.03)])
    assert find_reflectors(scan) == []
    assert len(find_reflectors(scan, ReflectorParams(sensing_radius=1.0))) == 1


def test_too_wide_or_too_small_bright_clusters_are_not_reflectors() -> None:
    assert find_reflectors(wall_scan(0.5, [(-0.15, 0.15)])) == []  # 0.3 m of bright wall
    # two rays only (min_points = 3): y = 0.5 tan(0.00), 0.5 tan(0.01)
    assert find_reflectors(wall_scan(0.5, [(-0.001, 0.006)])) == []


def test_below_threshold_is_not_bright() -> None:
    assert find_reflectors(wall_scan(0.5, [(-0.03, 0.03)], high=400.0)) == []
    assert (
        len(find_reflectors(wall_scan(0.5, [(-0.03, 0.03)], high=400.0), ReflectorParams(intensity_threshold=300))) == 1
    )


def test_a_single_dropout_inside_a_strip_does_not_split_it() -> None:
    scan = wall_scan(0.6, [(-0.03, 0.03)])
    r = scan.ranges.copy()
    r[50] = np.nan
    (c,) = find_reflectors(Scan(scan.angle_min, scan.angle_max, STEP, 0.05, 10.0, r, scan.intensities))
    assert c.n == 8


def test_oblique_wall_normal_is_fitted() -> None:
    # wall through (0.5, 0) at 30 deg to the beam: points p = (0.5, 0) + s (sin30, cos30)
    a = -0.5 + STEP * np.arange(101)
    d = np.array([math.sin(math.radians(30)), math.cos(math.radians(30))])
    n = np.array([d[1], -d[0]])  # normal
    # ray t (cos a, sin a) hits where (t u - p0) . n = 0
    u = np.column_stack([np.cos(a), np.sin(a)])
    t = (np.array([0.5, 0.0]) @ n) / (u @ n)
    pts = u * t[:, None]
    s = (pts - np.array([0.5, 0.0])) @ d
    inten = np.where(np.abs(s) <= 0.03, 1000.0, 100.0)
    (c,) = find_reflectors(Scan(a[0], a[-1], STEP, 0.05, 10.0, t, inten))
    assert c.normal_fitted
    assert abs(angle_diff(c.normal_yaw, math.atan2(-n[1], -n[0]))) < 1e-6  # toward the sensor
    assert math.hypot(c.x - 0.5, c.y) < 0.005


def test_cluster_to_map_frame() -> None:
    c = Cluster(0.6, 0.0, math.pi, True, 0.05, 9)
    m = c.transformed(Pose2D(1.0, 2.0, math.pi / 2))
    assert (m.x, m.y) == pytest.approx((1.0, 2.6))
    assert abs(angle_diff(m.normal_yaw, -math.pi / 2)) < 1e-12  # points back at the robot


@pytest.mark.parametrize(
    ("mutate", "reason"),
    [
        (
            lambda s: Scan(s.angle_min, s.angle_max, s.angle_increment, 0.05, 10.0, s.ranges[:0], s.intensities[:0]),
            "empty",
        ),
        (
            lambda s: Scan(s.angle_min, s.angle_max, s.angle_increment, 0.05, 10.0, s.ranges, s.intensities[:-1]),
            "size_mismatch",
        ),
        (
            lambda s: Scan(s.angle_min, s.angle_max + 0.5, s.angle_increment, 0.05, 10.0, s.ranges, s.intensities),
            "size_mismatch",
        ),
        (lambda s: Scan(s.angle_min, s.angle_max, 0.0, 0.05, 10.0, s.ranges, s.intensities), "bad_header"),
        (lambda s: Scan(float("nan"), s.angle_max, STEP, 0.05, 10.0, s.ranges, s.intensities), "bad_header"),
        (lambda s: Scan(s.angle_min, s.angle_max, STEP, 0.05, float("inf"), s.ranges, s.intensities), "bad_header"),
        (lambda s: Scan(s.angle_min, s.angle_max, STEP, 0.05, 10.0, s.ranges * np.nan, s.intensities), "nan"),
        (
            lambda s: Scan(
                s.angle_min,
                s.angle_max,
                STEP,
                0.05,
                10.0,
                np.where(np.arange(101) % 3 == 0, s.ranges, np.nan),
                s.intensities,
            ),
            "nan",
        ),
    ],
)
def test_unusable_scans_are_rejected(mutate, reason: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ScanError) as info:
        validate_scan(mutate(wall_scan(0.5, [])))
    assert info.value.kind == reason


def test_all_inf_scan_is_valid_and_has_no_reflectors() -> None:
    s = wall_scan(0.5, [(-0.03, 0.03)])
    s = Scan(s.angle_min, s.angle_max, STEP, 0.05, 10.0, s.ranges * np.inf, s.intensities)
    validate_scan(s)
    assert find_reflectors(s) == []


def test_fit_face_line_needs_points() -> None:
    assert fit_face_line(np.zeros((0, 2)), (0.0, 0.0), 0.1, 0.03) is None
    assert fit_face_line(np.array([[1.0, 0.0], [1.0, 0.01]]), (1.0, 0.0), 0.1, 0.03) is None


def test_ray_cast_box_faces_are_found_where_they_are() -> None:
    p = Payload("A", 0, (0.4, 0.3), (1.0, 1.0, 0.0), (0.0, 0.0, 0.0))
    obj = SynthObject(p, Pose2D(1.0, 1.0, 0.3))
    rng = np.random.default_rng(3)
    errs, angs = [], []
    for k in range(40):
        # robot 0.45-0.7 m in front of a face, looking roughly at it
        face = k % 4
        fp = face_pose(obj.pose, face, p.size)
        d = 0.45 + 0.25 * rng.random()
        off = math.radians(rng.uniform(-40, 40))
        rx, ry = fp.x + d * math.cos(fp.yaw + off), fp.y + d * math.sin(fp.yaw + off)
        robot = Pose2D(rx, ry, math.atan2(fp.y - ry, fp.x - rx) + rng.uniform(-0.3, 0.3))
        a0, inc, r, inten = render_scan([obj], robot, rng=rng)
        scan = Scan(a0, a0 + inc * (len(r) - 1), inc, 0.05, 10.0, r, inten)
        validate_scan(scan)
        clusters = [c.transformed(robot) for c in find_reflectors(scan)]
        near = min(clusters, key=lambda c: math.hypot(c.x - fp.x, c.y - fp.y))
        errs.append(math.hypot(near.x - fp.x, near.y - fp.y))
        if near.normal_fitted:
            angs.append(abs(angle_diff(near.normal_yaw, fp.yaw)))
        for c in clusters:  # nothing but strips: every cluster is on some face's strip
            assert (
                min(
                    math.hypot(c.x - face_pose(obj.pose, f, p.size).x, c.y - face_pose(obj.pose, f, p.size).y)
                    for f in range(4)
                )
                < 0.03
            )
    print(
        f"\nreflector centre error: mean {np.mean(errs) * 100:.2f} cm, max {np.max(errs) * 100:.2f} cm; "
        f"normal error (fitted {len(angs)}/40): mean {math.degrees(np.mean(angs)):.2f} deg, "
        f"max {math.degrees(np.max(angs)):.2f} deg"
    )
    assert max(errs) < 0.02
    assert len(angs) >= 30
    assert math.degrees(max(angs)) < 6.0
