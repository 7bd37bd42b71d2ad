"""Base motion: commanded body velocity, limits, watchdog, collisions (no passing through), odometry."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from omni_robot_sim.world import SimWorld
from subgoal_common.scenario import Scenario

MakeWorld = Callable[..., SimWorld]
MakeScenario = Callable[..., Scenario]


def drive(w: SimWorld, vx: float, vy: float, wz: float, seconds: float) -> None:
    """Re-send a command every physics step (as a controller would) for `seconds` of sim time."""
    for _ in range(round(seconds / w.cfg.physics_dt)):
        w.set_command(vx, vy, wz)
        w.step()


def test_body_velocity_is_integrated_exactly_without_acceleration_limits(make_world: MakeWorld) -> None:
    w = make_world(max_accel=0.0, max_angular_accel=0.0)
    drive(w, 0.4, 0.0, 0.0, 1.0)
    assert w.robot_pose == pytest.approx([1.4, 0.8, 0.0], abs=1e-9)
    drive(w, 0.0, 0.3, 0.0, 1.0)  # body +y = world +y at heading 0
    assert w.robot_pose == pytest.approx([1.4, 1.1, 0.0], abs=1e-9)
    drive(w, 0.0, 0.0, 1.0, 1.0)
    assert w.robot_pose == pytest.approx([1.4, 1.1, 1.0], abs=1e-9)
    drive(w, 0.2, 0.0, 0.0, 1.0)  # forward is now along heading 1 rad
    assert w.robot_pose == pytest.approx([1.4 + 0.2 * math.cos(1.0), 1.1 + 0.2 * math.sin(1.0), 1.0], abs=1e-9)
    assert w.time == pytest.approx(4.0)


def test_acceleration_limit_ramps_the_speed(make_world: MakeWorld) -> None:
    # 2 m/s^2 at 10 ms steps: +0.02 m/s per step, 0.4 m/s after 20 steps (0.042 m), then 0.004 m/step
    w = make_world()
    drive(w, 0.4, 0.0, 0.0, 2.0)
    assert w.robot_pose[0] == pytest.approx(1.0 + 0.01 * 0.02 * sum(range(1, 21)) + 180 * 0.004, abs=1e-9)
    assert w.velocity == pytest.approx([0.4, 0.0, 0.0])


def test_commands_are_clamped_to_the_speed_limits(make_world: MakeWorld) -> None:
    w = make_world(max_accel=0.0, max_angular_accel=0.0)
    drive(w, 3.0, 4.0, 9.0, 0.1)
    assert math.hypot(*w.velocity[:2]) == pytest.approx(0.5)
    assert w.velocity[0] / w.velocity[1] == pytest.approx(0.75)
    assert w.velocity[2] == pytest.approx(1.5)
    with pytest.raises(ValueError, match="non-finite"):
        w.set_command(math.nan, 0.0, 0.0)


def test_watchdog_stops_the_base_half_a_second_after_the_last_command(make_world: MakeWorld) -> None:
    w = make_world(max_accel=0.0)
    w.set_command(0.2, 0.0, 0.0)
    for _ in range(40):
        w.step()
    assert w.command_active() and w.velocity[0] == pytest.approx(0.2)  # 0.4 s: still moving
    for _ in range(60):
        w.step()
    assert not w.command_active() and w.watchdog_stops == 1
    moved = w.robot_pose[0] - 1.0
    assert 0.5 * 0.2 <= moved <= 0.52 * 0.2  # moved for 0.5 s (+ one step), then stopped
    x = w.robot_pose[0]
    for _ in range(100):
        w.step()
    assert w.robot_pose[0] == x and not w.velocity.any()


def test_watchdog_brakes_within_the_acceleration_limit(make_world: MakeWorld) -> None:
    w = make_world()  # 2 m/s^2: from 0.4 m/s to 0 in 0.2 s after the 0.5 s timeout
    drive(w, 0.4, 0.0, 0.0, 1.0)
    for _ in range(50):
        w.step()
    assert w.velocity[0] == pytest.approx(0.4)
    for _ in range(21):
        w.step()
    assert w.velocity[0] == pytest.approx(0.0, abs=1e-12)


def test_the_robot_cannot_pass_through_a_wall(make_world: MakeWorld) -> None:
    w = make_world()
    drive(w, 0.5, 0.0, 0.0, 6.0)  # 3 m of command towards the east wall at x = 3, 2 m away
    x = w.robot_pose[0]
    assert 3.0 - 0.2 - 0.006 <= x <= 3.0 - 0.2 + 1e-4
    assert w.last_step.blocked and w.last_step.blocker == "east wall"
    assert w.velocity[0] == pytest.approx(0.0, abs=1e-9)  # the wheels slip, the base does not move
    drive(w, 0.5, 0.0, 0.0, 1.0)
    assert w.robot_pose[0] == x


def test_the_robot_slides_along_a_wall_it_pushes_diagonally(make_world: MakeWorld) -> None:
    w = make_world()
    drive(w, 0.0, 0.5, 0.0, 3.0)  # to the north wall: y stops at 2.0 - 0.2
    assert w.robot_pose[1] == pytest.approx(1.8, abs=0.006)
    x0 = w.robot_pose[0]
    drive(w, -0.3, 0.3, 0.0, 1.0)  # pushing into the wall while moving west: slides west
    assert w.robot_pose[1] <= 1.8 + 1e-4
    assert w.robot_pose[0] < x0 - 0.2


def test_the_robot_cannot_pass_through_an_object_or_a_static_obstacle(make_world: MakeWorld, field3: Scenario) -> None:
    w = make_world(field3)
    assert w.teleport_robot((1.0, 2.3, 0.0))  # C's holding pose: C's -x face is 0.25 m ahead
    drive(w, 0.3, 0.0, 0.0, 2.0)
    assert w.robot_pose[0] == pytest.approx(1.45 - 0.2 - 0.2, abs=0.004)
    assert w.last_step.blocker == "object C"
    assert w.teleport_robot((2.2, 2.45, 0.0))
    drive(w, 0.0, 0.3, 0.0, 2.0)  # the bay's lower wall starts at y = 2.75
    assert w.robot_pose[1] == pytest.approx(2.75 - 0.2, abs=0.004)
    assert w.last_step.blocker == "obstacle 0"
    assert w.object_pose("C") == pytest.approx([1.45, 2.3, 0.0])  # objects are never pushed


def test_teleport_refuses_occupied_poses(make_world: MakeWorld) -> None:
    w = make_world()
    assert not w.teleport_robot((2.9, 1.0, 0.0))  # overlaps the east wall
    assert w.robot_pose == pytest.approx([1.0, 0.8, 0.0])
    assert not w.teleport_robot((2.4, 1.6, 0.0))  # inside X
    assert w.teleport_robot((1.5, 1.0, 0.3))


def test_odometry_without_drift_equals_the_true_motion(make_world: MakeWorld) -> None:
    w = make_world(
        odom_linear_scale_error=0.0, odom_angular_scale_error=0.0, odom_heading_noise=0.0, odom_position_noise=0.0
    )
    drive(w, 0.3, 0.1, 0.4, 3.0)
    start = np.array([1.0, 0.8, 0.0])
    truth = w.robot_pose
    c, s = math.cos(-start[2]), math.sin(-start[2])
    d = truth[:2] - start[:2]
    assert w.odometry.pose[:2] == pytest.approx([c * d[0] - s * d[1], s * d[0] + c * d[1]], abs=1e-9)
    assert w.odometry.pose[2] == pytest.approx(truth[2] - start[2], abs=1e-9)


def test_odometry_drifts_by_the_configured_scale_error(make_world: MakeWorld) -> None:
    w = make_world(odom_heading_noise=0.0, odom_position_noise=0.0, seed=1)
    drive(w, 0.4, 0.0, 0.0, 3.0)
    true_dist = w.robot_pose[0] - 1.0
    odom_dist = math.hypot(*w.odometry.pose[:2])
    assert abs(odom_dist / true_dist - 1.0) == pytest.approx(0.015, abs=1e-9)
    assert w.odometry.twist[0] == pytest.approx(0.4 * w.odometry.linear_scale)


def test_odometry_drift_with_default_noise_is_realistic_and_seeded(make_world: MakeWorld) -> None:
    finals = []
    for seed in (0, 0, 1):
        w = make_world(seed=seed)
        for _ in range(3):  # a 3 x (1.2 m out + back) shuttle with turns, ~7 m of travel
            drive(w, 0.4, 0.0, 0.0, 3.0)
            drive(w, 0.0, 0.0, 1.0, math.pi)
            drive(w, 0.4, 0.0, 0.0, 3.0)
            drive(w, 0.0, 0.0, 1.0, math.pi)
        start = np.array([1.0, 0.8])
        odom_in_map = start + w.odometry.pose[:2]  # start heading is 0: odom axes = map axes
        err = float(np.hypot(*(odom_in_map - w.robot_pose[:2])))
        finals.append((err, float(w.odometry.pose[2])))
    assert finals[0] == finals[1]  # same seed, same drift
    assert finals[0] != finals[2]
    for err, _ in finals:
        assert 0.005 < err < 0.5  # drift is there, but it is odometry, not noise
