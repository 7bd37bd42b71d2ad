"""Scan-to-map localisation: the signed distance field, the matcher and the odometry blending (no ROS)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from omni_robot_driver.localization import (
    Localizer,
    LocalizerSettings,
    MatchSettings,
    MatchStatus,
    ScanMatcher,
    ScanOutcome,
    SignedDistanceField,
    scan_points,
    transform,
)
from omni_robot_sim.world import SimWorld
from subgoal_common.geometry import rect_corners
from subgoal_common.occupancy import MapGrid

# a 3 m x 2 m field of 0.5 m cells with one occupied block [1.0, 2.0] x [0.5, 1.5] (the distance
# field's lattice is cell / 5 = 10 cm: coarse, to check exactness along walls by hand)
BLOCK = np.zeros((4, 6), dtype=bool)
BLOCK[1:3, 2:4] = True


def room(block: bool = False, cell: float = 0.1) -> MapGrid:
    """The 3 m x 2 m room (no block: 0.1 m cells, a 2 cm lattice, as fine as the sim's 5 cm map)."""
    if block:
        return MapGrid(BLOCK.copy(), 0.5)
    return MapGrid(np.zeros((round(2.0 / cell), round(3.0 / cell)), dtype=bool), cell)


def raycast(pose: tuple[float, float, float], boxes: list[tuple[float, float, float, float]],
            n: int = 541, fov: float = 1.5 * math.pi) -> np.ndarray:
    """Exact laser points (robot frame) inside the 3 x 2 m room with extra boxes (x0, y0, x1, y1)."""
    x, y, th = pose
    angles = -0.5 * fov + fov * np.arange(n) / (n - 1)
    pts = []
    for a in angles:
        dx, dy = math.cos(th + a), math.sin(th + a)
        best = math.inf
        # room walls from inside
        for t in ((0.0 - x) / dx if dx < 0 else (3.0 - x) / dx if dx > 0 else math.inf,
                  (0.0 - y) / dy if dy < 0 else (2.0 - y) / dy if dy > 0 else math.inf):
            best = min(best, t)
        for x0, y0, x1, y1 in boxes:  # slab test
            tx = sorted(((x0 - x) / dx, (x1 - x) / dx)) if abs(dx) > 1e-12 else [-math.inf, math.inf]
            ty = sorted(((y0 - y) / dy, (y1 - y) / dy)) if abs(dy) > 1e-12 else [-math.inf, math.inf]
            t0, t1 = max(tx[0], ty[0]), min(tx[1], ty[1])
            if t1 >= t0 > 0:
                best = min(best, t0)
        pts.append((best * math.cos(a), best * math.sin(a)))
    return np.array(pts)


def test_signed_distance_is_exact_along_walls_and_negative_inside() -> None:
    sdf = SignedDistanceField(room(block=True))  # 0.5 m cells
    pts = np.array([[0.25, 0.25], [0.05, 0.3], [-0.1, 0.3], [0.8, 1.0], [1.2, 1.0], [2.5, 1.8], [1.5, 0.3]])
    d, grad, valid = sdf.lookup(pts)
    assert valid.all()
    # (0.25, 0.25): 0.25 from the west and south walls; (0.05, 0.3): 5 cm from the west wall;
    # (-0.1, 0.3): 10 cm inside it; (0.8, 1.0): 20 cm left of the block; (1.2, 1.0): 20 cm inside
    # the block; (2.5, 1.8): 20 cm below the north wall; (1.5, 0.3): 20 cm below the block
    assert d == pytest.approx([0.25, 0.05, -0.1, 0.2, -0.2, 0.2, 0.2], abs=1e-9)
    assert grad[1] == pytest.approx([1.0, 0.0], abs=1e-9)  # distance grows away from the west wall
    assert grad[3] == pytest.approx([-1.0, 0.0], abs=1e-9)  # and away from the block's west face
    assert grad[5] == pytest.approx([0.0, -1.0], abs=1e-9)


def test_points_off_the_lattice_are_invalid() -> None:
    sdf = SignedDistanceField(room())
    _, _, valid = sdf.lookup(np.array([[1.0, 1.0], [-5.0, 1.0], [1.0, 9.0]]))
    assert valid.tolist() == [True, False, False]


def test_scan_points_keep_only_valid_returns() -> None:
    ranges = np.array([1.0, math.inf, -math.inf, 0.01, 2.0, math.nan], dtype=np.float32)
    pts = scan_points(0.0, math.pi / 2, ranges, 0.05, 8.0)
    # ray 0 at 0 rad (1 m ahead), ray 4 at 2 pi (2 m ahead); inf, -inf, too close and NaN dropped
    assert pts == pytest.approx(np.array([[1.0, 0.0], [2.0, 0.0]]), abs=1e-6)


@pytest.mark.parametrize("offset", [(0.05, -0.04, 0.05), (-0.08, 0.06, -0.08), (0.0, 0.0, 0.0)])
def test_match_recovers_the_true_pose_from_an_offset_prior(offset: tuple[float, float, float]) -> None:
    true = (1.2, 0.7, 0.4)
    pts = raycast(true, [])
    m = ScanMatcher(SignedDistanceField(room()))
    prior = np.array(true) + np.array(offset)
    res = m.match(pts, prior, np.diag([0.1**2, 0.1**2, 0.1**2]))
    assert res.status is MatchStatus.OK
    assert res.pose[:2] == pytest.approx(true[:2], abs=1e-3)
    assert res.pose[2] == pytest.approx(true[2], abs=2e-3)


def test_points_on_an_unknown_box_are_outliers() -> None:
    """A box that is not in the map (an object) ahead of the robot does not pull the match."""
    true = (0.6, 1.0, 0.0)
    pts = raycast(true, [(1.2, 0.7, 1.6, 1.3)])  # a 0.4 x 0.6 box 0.6 m ahead
    m = ScanMatcher(SignedDistanceField(room()))
    res = m.match(pts, np.array([0.63, 0.98, 0.02]), np.diag([0.05**2] * 3))
    assert res.ok
    assert res.pose == pytest.approx(np.array(true), abs=2e-3)
    assert res.inliers < len(pts[:: math.ceil(len(pts) / 240)])  # the box's points were left out


def test_a_direction_the_scan_cannot_see_keeps_the_prior() -> None:
    """In a long corridor (walls only along x, ends out of range) x comes from the prior."""
    grid = MapGrid(np.zeros((2, 200), dtype=bool), 0.5)  # 100 m x 1 m
    true = np.array([50.0, 0.5, 0.0])
    ang = np.linspace(-0.75 * math.pi, 0.75 * math.pi, 541)
    r = np.where(np.sin(ang) > 0.05, 0.5 / np.maximum(np.sin(ang), 1e-9), np.where(np.sin(ang) < -0.05,
                 -0.5 / np.minimum(np.sin(ang), -1e-9), np.inf))
    ok = r < 8.0
    pts = np.stack([r[ok] * np.cos(ang[ok]), r[ok] * np.sin(ang[ok])], axis=1)
    m = ScanMatcher(SignedDistanceField(grid))
    prior = true + np.array([0.07, 0.03, 0.0])
    res = m.match(pts, prior, np.diag([0.02**2] * 3))
    assert res.ok
    assert res.pose[0] == pytest.approx(prior[0], abs=2e-3)  # unobservable: stays at the prior
    assert res.pose[1] == pytest.approx(true[1], abs=2e-3)  # observable: corrected
    assert res.cov[0, 0] > 50 * res.cov[1, 1]


def test_too_few_points_refuse_the_match() -> None:
    m = ScanMatcher(SignedDistanceField(room()), MatchSettings(min_points=30))
    res = m.match(np.array([[0.5, 0.0]] * 10), np.array([1.0, 1.0, 0.0]), np.eye(3) * 1e-4)
    assert res.status is MatchStatus.TOO_FEW_POINTS
    assert res.pose == pytest.approx([1.0, 1.0, 0.0])


def test_correlative_search_finds_a_pose_10_cm_off() -> None:
    true = (1.2, 0.8, 0.3)
    pts = raycast(true, [])
    m = ScanMatcher(SignedDistanceField(room()))
    best, score = m.search(pts, np.array([1.3, 0.72, 0.38]), 0.15, 0.15)
    assert best[:2] == pytest.approx(true[:2], abs=0.021)
    assert best[2] == pytest.approx(true[2], abs=0.021)
    assert score > 0.8


def _localizer(initial: tuple[float, float, float], **kw: Any) -> Localizer:
    return Localizer(ScanMatcher(SignedDistanceField(room())), np.array(initial),
                     LocalizerSettings(init_search_xy=0.0, init_search_yaw=0.0, **kw))


def test_odometry_is_interpolated_by_stamp_and_mapped_through_the_correction() -> None:
    loc = _localizer((1.0, 0.5, math.pi / 2))
    loc.add_odometry(0, np.array([0.0, 0.0, 0.0]))
    pose = loc.add_odometry(100_000_000, np.array([0.2, 0.0, 0.2]))
    # odom (0.2, 0, 0.2) seen from map: start (1, 0.5) heading +y, so 0.2 m forward is +y
    assert pose == pytest.approx([1.0, 0.7, math.pi / 2 + 0.2])
    mid = loc.odom_at(50_000_000)
    assert mid is not None and mid == pytest.approx([0.1, 0.0, 0.1])
    assert loc.odom_at(200_000_000) is None


def test_scans_wait_for_their_odometry_and_correct_the_drift() -> None:
    """Odometry says the robot is 4 cm and 0.03 rad off; the scan puts map->odom right."""
    true = (1.2, 0.7, 0.4)
    loc = _localizer((1.16, 0.7, 0.37))  # the believed start is off (as after drift)
    pts = raycast(true, [])
    assert loc.add_scan(0, pts).outcome is ScanOutcome.WAIT  # no odometry yet
    loc.add_odometry(0, np.zeros(3))
    loc.add_odometry(20_000_000, np.zeros(3))
    up = loc.add_scan(0, pts)
    assert up.outcome is ScanOutcome.CORRECTED
    assert loc.latest is not None
    assert loc.latest[1] == pytest.approx(np.array(true), abs=2e-3)
    assert loc.scans_used == 1


def test_scans_older_than_the_history_are_stale() -> None:
    loc = _localizer((1.0, 1.0, 0.0))
    loc.add_odometry(1_000_000_000, np.zeros(3))
    assert loc.add_scan(500_000_000, raycast((1.0, 1.0, 0.0), [])).outcome is ScanOutcome.STALE


def test_known_objects_are_masked_out_of_the_scan() -> None:
    """Points on a known object near the wall (so within the outlier gate) are not matched."""
    true = (1.5, 1.0, 0.0)
    box = (2.975, 0.6, 2.995, 1.4)  # its face 2.5 cm in front of the east wall: a wall 2.5 cm early
    pts = raycast(true, [box])
    corners = rect_corners(np.array([2.985, 1.0, 0.0]), np.array([0.02, 0.8]))[None]
    masked = _localizer(true, object_margin=0.05)
    masked.add_odometry(0, np.zeros(3))
    masked.add_scan(0, pts, corners)
    naive = _localizer(true, object_margin=0.05)
    naive.add_odometry(0, np.zeros(3))
    naive.add_scan(0, pts, None)
    assert masked.latest is not None and naive.latest is not None
    err_masked = abs(masked.latest[1][0] - true[0])
    err_naive = abs(naive.latest[1][0] - true[0])
    assert err_masked < 1e-3 < err_naive


def test_matching_a_simulated_scan_in_field3(make_world: Callable[..., SimWorld], field3: object) -> None:
    """The simulator's own laser (noise 1 cm, objects not in the map) matched at several poses."""
    world = make_world(field3)
    grid = MapGrid(world.occupancy() > 50, world.scenario.cell)
    m = ScanMatcher(SignedDistanceField(grid))
    cfg = world.cfg
    for true in [(0.4, 0.4, 0.0), (1.3, 1.9, 0.7), (0.55, 1.15, math.pi / 2), (2.0, 3.1, -2.0)]:
        scan = world.scan_from(true)
        pts = scan_points(scan.angle_min, scan.angle_increment, scan.ranges, cfg.laser_range_min,
                          cfg.laser_range_max)
        res = m.match(pts, np.array(true) + np.array([0.03, -0.03, 0.03]), np.diag([0.03**2] * 3))
        assert res.ok
        assert math.hypot(res.pose[0] - true[0], res.pose[1] - true[1]) < 0.01
        assert abs(res.pose[2] - true[2]) < 0.005


def test_transform_places_points_in_the_parent_frame() -> None:
    out = transform(np.array([[1.0, 0.0], [0.0, 2.0]]), np.array([1.0, 1.0, math.pi / 2]))
    assert out == pytest.approx(np.array([[1.0, 2.0], [-1.0, 1.0]]))
