"""Laser: ranges against hand-computed distances, REP-117 range conventions, reflector intensities."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from omni_robot_sim.world import SimWorld
from subgoal_common.scenario import Scenario

MakeWorld = Callable[..., SimWorld]
MakeScenario = Callable[..., Scenario]


DEG = math.pi / 180.0


def ray(angle_deg: float) -> int:
    """Index of the ray at a bearing (deg, 0 = forward) of the 541-ray, 0.5-deg, 270-deg scan."""
    k = (angle_deg + 135.0) / 0.5
    assert k == int(k)
    return int(k)


def test_geometry_of_the_scan(make_world: MakeWorld) -> None:
    w = make_world()
    s = w.scan()
    assert len(s.ranges) == 541 and len(s.intensities) == 541
    assert s.angle_min == pytest.approx(-135 * DEG)
    assert s.angle_min + 540 * s.angle_increment == pytest.approx(135 * DEG)
    assert s.stamp_ns == w.time_ns


def test_ranges_to_walls_are_the_hand_computed_distances(make_world: MakeWorld) -> None:
    # robot at (1.0, 0.8) facing +x in the 3 x 2 m field; object X spans x 2.2..2.6, y 1.45..1.75
    w = make_world(laser_noise=0.0)
    r = w.scan().ranges
    assert r[ray(0)] == pytest.approx(2.0, abs=1e-5)  # east wall x = 3
    assert r[ray(-90)] == pytest.approx(0.8, abs=1e-5)  # south wall y = 0
    assert r[ray(90)] == pytest.approx(1.2, abs=1e-5)  # north wall y = 2
    assert r[ray(45)] == pytest.approx(1.2 / math.sin(45 * DEG), abs=1e-5)  # north wall at x = 2.2
    assert r[ray(-135)] == pytest.approx(0.8 / math.sin(45 * DEG), abs=1e-5)  # south wall at x = 0.2
    assert r[ray(135)] == pytest.approx(1.0 / math.cos(45 * DEG), abs=1e-5)  # west wall at y = 1.8


def test_ranges_follow_the_robot_heading(make_world: MakeWorld) -> None:
    w = make_world(laser_noise=0.0)
    assert w.teleport_robot((1.0, 0.8, math.pi / 2))
    r = w.scan().ranges
    assert r[ray(0)] == pytest.approx(1.2, abs=1e-5)  # now facing the north wall
    assert r[ray(-90)] == pytest.approx(2.0, abs=1e-5)  # right hand side: east wall
    assert r[ray(90)] == pytest.approx(1.0, abs=1e-5)  # left hand side: west wall


def test_range_to_an_object_face_and_its_reflector(make_world: MakeWorld) -> None:
    # from (1.0, 1.6) the -x face of X is at x = 2.2, 1.2 m ahead; its strip spans y 1.57..1.63
    w = make_world(laser_noise=0.0)
    s = w.scan_from((1.0, 1.6, 0.0))
    assert s.ranges[ray(0)] == pytest.approx(1.2, abs=1e-5)
    assert s.ranges[ray(5)] == pytest.approx(1.2 / math.cos(5 * DEG), abs=1e-5)
    # lateral offset on the face: 1.2 tan(a); on the strip for |offset| <= 0.03 m (a <= 1.43 deg)
    for a in (-1.0, -0.5, 0.0, 0.5, 1.0):
        assert s.intensities[ray(a)] == 1000.0, a
    for a in (-5.0, -1.5, 1.5, 5.0):
        assert s.intensities[ray(a)] == 100.0, a
    assert s.intensities[ray(-90)] == 100.0  # walls are plain surfaces


def test_reflector_of_a_rotated_object_uses_its_own_face_frame(
    make_world: MakeWorld, open_scenario: MakeScenario
) -> None:
    # X turned by 90 deg: its +y face (face 1, 0.4 m wide) now faces -x, strip centred at y = 1.0
    scen = open_scenario(
        objects=[
            {
                "id": "X",
                "size": [0.4, 0.3],
                "start": [2.4, 1.0, math.pi / 2],
                "goal": [2.4, 0.4, 0.0],
                "holding": [-0.45, 0.0, 0.0],
            }
        ]
    )
    w = make_world(scen, laser_noise=0.0)
    s = w.scan_from((1.0, 1.0, 0.0))
    assert s.ranges[ray(0)] == pytest.approx(2.4 - 0.15 - 1.0, abs=1e-5)
    assert s.intensities[ray(0)] == 1000.0
    assert s.intensities[ray(0.5)] == 1000.0  # 0.011 m off centre
    assert s.intensities[ray(1.5)] == 100.0  # 0.033 m off centre
    assert s.intensities[ray(5)] == 100.0


def test_too_close_returns_are_minus_inf_and_no_returns_plus_inf(make_world: MakeWorld) -> None:
    w = make_world(laser_noise=0.0, laser_range_max=1.5)
    near = w.scan_from((2.97, 1.0, 0.0))  # the east wall 0.03 m ahead: closer than range_min 0.05
    assert near.ranges[ray(0)] == -np.inf
    assert near.intensities[ray(0)] == 0.0
    assert near.ranges[ray(90)] == pytest.approx(1.0, abs=1e-5)
    far = w.scan_from((1.0, 0.8, 0.0))
    assert far.ranges[ray(0)] == np.inf  # the wall 2.0 m away is beyond range_max 1.5
    assert far.intensities[ray(0)] == 0.0
    assert far.ranges[ray(-90)] == pytest.approx(0.8, abs=1e-5)
    finite = far.ranges[np.isfinite(far.ranges)]
    assert (finite >= 0.05).all() and (finite <= 1.5).all()


def test_range_noise_is_gaussian_with_the_configured_sigma(make_world: MakeWorld) -> None:
    w = make_world(laser_noise=0.01, seed=3)
    samples = np.array([w.scan().ranges[ray(0)] for _ in range(400)])
    assert samples.mean() == pytest.approx(2.0, abs=0.002)
    assert samples.std() == pytest.approx(0.01, rel=0.15)


def test_scan_is_reproducible_from_the_seed(make_world: MakeWorld) -> None:
    a = make_world(seed=7).scan().ranges
    b = make_world(seed=7).scan().ranges
    c = make_world(seed=8).scan().ranges
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_the_laser_does_not_see_the_robot_itself_but_sees_a_carried_object(
    make_world: MakeWorld, field3: Scenario
) -> None:
    w = make_world(field3, laser_noise=0.0)
    hold = w.holding_pose("C")  # C at (1.45, 2.3, 0), robot 0.45 m behind it, facing it
    assert w.teleport_robot(tuple(hold))
    before = w.scan().ranges[ray(0)]
    assert before == pytest.approx(0.45 - 0.2, abs=1e-5)  # C's -x face, not the robot's own body
    assert w.lift().ok
    assert w.scan().ranges[ray(0)] == pytest.approx(0.25, abs=1e-5)
