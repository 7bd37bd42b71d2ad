"""The holonomic path follower on hand-computed cases and in a small kinematic simulation (no ROS)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from omni_robot_driver.control import ControlSettings, HeadingMode, PathFollower, Phase, make_legs
from subgoal_common.geometry import point_segment_distance

ST = ControlSettings()  # 0.4 m/s, 0.5 m/s^2, 1 rad/s, corner deviation 0.015 m, period 0.05 s
FAST = replace(ST, max_accel=100.0, max_angular_accel=100.0)  # to see the unlimited command


def path(*poses: tuple[float, float, float]) -> np.ndarray:
    return np.array(poses, dtype=np.float64)


def test_corner_speed_bounds_the_overshoot() -> None:
    legs = make_legs(path((0, 0, 0), (1, 0, 0), (1, 1, 0)), HeadingMode.FREE, ST)
    assert len(legs) == 2
    # 90 deg corner: v = sqrt(2 a dev) / (2 sin 45 deg) = sqrt(2 * 0.5 * 0.015) / sqrt(2)
    assert legs[0].v_end == pytest.approx(math.sqrt(0.015) / math.sqrt(2.0))
    assert legs[1].v_end == 0.0


def test_straight_continuation_and_short_next_leg() -> None:
    straight = make_legs(path((0, 0, 0), (1, 0, 0), (2, 0, 0)), HeadingMode.FREE, ST)
    assert straight[0].v_end == pytest.approx(0.4)  # no corner: full speed (1 m left to brake)
    short = make_legs(path((0, 0, 0), (1, 0, 0), (1.01, 0, 0)), HeadingMode.FREE, ST)
    assert short[0].v_end == pytest.approx(math.sqrt(2 * 0.5 * 0.01))  # must brake within 1 cm after


def test_turns_in_place_stop_the_move_before_them() -> None:
    legs = make_legs(path((0, 0, 0), (1, 0, 0), (1, 0, math.pi / 2), (1, 1, math.pi / 2)), HeadingMode.PATH, ST)
    assert [lg.is_turn for lg in legs] == [False, True, False]
    assert legs[0].v_end == 0.0 and legs[1].turn == pytest.approx(math.pi / 2)
    # without a load the heading is free: the turn disappears
    free = make_legs(path((0, 0, 0), (1, 0, 0), (1, 0, math.pi / 2), (1, 1, math.pi / 2)), HeadingMode.FREE, ST)
    assert [lg.is_turn for lg in free] == [False, False]


def test_a_move_that_turns_is_slow_enough_for_the_turn() -> None:
    legs = make_legs(path((0, 0, 0), (0.1, 0, 0.5)), HeadingMode.PATH, ST)
    assert legs[0].v_max == pytest.approx(0.8 * 1.0 * 0.1 / 0.5)


def test_first_command_accelerates_along_the_path() -> None:
    f = PathFollower(path((0, 0, 0), (1, 0, 0)), HeadingMode.FREE, ST)
    cmd = f.step(np.array([0.0, 0.0, 0.0]), 0.0)
    assert cmd.phase is Phase.FOLLOW
    assert (cmd.vx, cmd.vy, cmd.wz) == pytest.approx((0.5 * 0.05, 0.0, 0.0))  # a * dt
    assert cmd.remaining == pytest.approx(1.0)


def test_commands_are_in_base_link() -> None:
    """Robot facing +y, path along +x: base_link's -y is map's +x."""
    f = PathFollower(path((0, 0, math.pi / 2), (1, 0, math.pi / 2)), HeadingMode.FREE, ST)
    cmd = f.step(np.array([0.0, 0.0, math.pi / 2]), 0.0)
    assert (cmd.vx, cmd.vy) == pytest.approx((0.0, -0.025), abs=1e-12)


def test_cross_track_error_is_corrected_toward_the_path() -> None:
    f = PathFollower(path((0, 0, 0), (2, 0, 0)), HeadingMode.FREE, FAST)
    cmd = f.step(np.array([0.5, 0.1, 0.0]), 0.0)
    # along 0.4 m/s, across -3 * 0.1 = -0.3 clipped to -0.2, then the total scaled to 0.4 m/s
    scale = 0.4 / math.hypot(0.4, 0.2)
    assert (cmd.vx, cmd.vy) == pytest.approx((0.4 * scale, -0.2 * scale))


def test_final_approach_is_proportional() -> None:
    f = PathFollower(path((0, 0, 0), (1, 0, 0)), HeadingMode.FREE, FAST)
    cmd = f.step(np.array([0.96, 0.0, 0.0]), 0.0)
    assert cmd.phase is Phase.FINAL
    assert cmd.vx == pytest.approx(2.0 * 0.04)  # position gain 2/s times 4 cm


def test_heading_turns_toward_the_goal_heading_with_a_limit() -> None:
    f = PathFollower(path((0, 0, 0), (1, 0, math.pi)), HeadingMode.FREE, FAST)
    cmd = f.step(np.array([0.0, 0.0, 0.0]), 0.0)
    assert abs(cmd.wz) == pytest.approx(1.0)  # saturated at max_angular_speed


def test_reached_needs_tolerance_settling_and_time() -> None:
    f = PathFollower(path((0, 0, 0), (1, 0, 0)), HeadingMode.FREE, ST)
    at = np.array([0.997, 0.001, 0.001])
    assert f.step(at, 0.0, (0.0, 0.0, 0.0)).phase is Phase.FINAL  # within tolerance: the clock starts
    assert f.step(at, 0.1, (0.0, 0.0, 0.0)).phase is Phase.FINAL  # 0.1 s < settle_time 0.15 s
    done = f.step(at, 0.2, (0.0, 0.0, 0.0))
    assert done.phase is Phase.REACHED and (done.vx, done.vy, done.wz) == (0.0, 0.0, 0.0)
    moving = PathFollower(path((0, 0, 0), (1, 0, 0)), HeadingMode.FREE, ST)
    for k in range(10):  # passing through the goal at 5 cm/s is not reaching it
        assert moving.step(at, 0.05 * k, (0.05, 0.0, 0.0)).phase is Phase.FINAL


def test_a_jump_in_time_limits_acceleration_as_for_max_dt() -> None:
    f = PathFollower(path((0, 0, 0), (5, 0, 0)), HeadingMode.FREE, ST)
    f.step(np.array([0.0, 0.0, 0.0]), 0.0)
    cmd = f.step(np.array([0.0, 0.0, 0.0]), 10.0)  # sim time jumped 10 s
    assert cmd.vx == pytest.approx(0.025 + 0.5 * 0.25)  # the jump counts as MAX_DT = 0.25 s
    back = f.step(np.array([0.0, 0.0, 0.0]), 9.0)  # time going back: no acceleration at all
    assert back.vx == pytest.approx(cmd.vx)


def test_turn_in_place_holds_the_position() -> None:
    f = PathFollower(path((1, 0, 0), (1, 0, math.pi / 2)), HeadingMode.PATH, FAST)
    cmd = f.step(np.array([1.0, 0.0, 0.0]), 0.0)
    assert cmd.phase is Phase.TURN
    assert cmd.wz == pytest.approx(1.0) and (cmd.vx, cmd.vy) == pytest.approx((0.0, 0.0))


def simulate(poses: np.ndarray, mode: HeadingMode, settings: ControlSettings, delay_ticks: int = 2,
             seconds: float = 40.0) -> tuple[list[np.ndarray], Phase]:
    """Integrate body-frame commands exactly (constant over each period), applied `delay_ticks` late."""
    f = PathFollower(poses, mode, settings)
    pose = poses[0].astype(np.float64).copy()
    queue = [(0.0, 0.0, 0.0)] * delay_ticks
    track = [pose.copy()]
    dt = settings.period
    phase = Phase.FOLLOW
    for k in range(round(seconds / dt)):
        cmd = f.step(pose, k * dt, queue[-1] if queue else None)
        phase = cmd.phase
        if phase is Phase.REACHED:
            break
        queue.insert(0, (cmd.vx, cmd.vy, cmd.wz))
        vx, vy, wz = queue.pop()
        for _ in range(10):  # sub-steps
            h = dt / 10
            c, s = math.cos(pose[2]), math.sin(pose[2])
            pose += np.array([(c * vx - s * vy) * h, (s * vx + c * vy) * h, wz * h])
        track.append(pose.copy())
    return track, phase


def _deviation(track: list[np.ndarray], poses: np.ndarray) -> float:
    pts = np.array([p[:2] for p in track])
    d = np.min([point_segment_distance(pts, a[:2], b[:2]) for a, b in itertools.pairwise(poses)],
               axis=0)
    return float(d.max())


@pytest.mark.parametrize(("delay_ticks", "bound"), [(0, 0.005), (1, 0.01), (2, 0.025)])
def test_an_l_shaped_path_is_followed_closely_to_the_goal(delay_ticks: int, bound: float) -> None:
    """Corners of 90 and 124 deg at full speed in between; commands acting 0-2 periods late."""
    poses = path((0.3, 0.3, 0.0), (1.5, 0.3, 0.0), (1.5, 1.2, 0.0), (0.6, 1.8, 1.0))
    track, phase = simulate(poses, HeadingMode.FREE, ST, delay_ticks)
    assert phase is Phase.REACHED
    end = track[-1]
    assert math.hypot(end[0] - 0.6, end[1] - 1.8) < ST.goal_tolerance_xy
    assert abs(end[2] - 1.0) < ST.goal_tolerance_yaw
    assert _deviation(track, poses) < bound


def test_carrying_follows_headings_and_turns_only_in_place() -> None:
    poses = path((0.5, 0.5, 0.0), (1.5, 0.5, 0.0), (1.5, 0.5, math.pi / 4), (1.5, 0.5, math.pi / 2),
                 (1.5, 1.5, math.pi / 2))
    st = replace(ST, max_speed=0.25, corner_deviation=0.01)
    track, phase = simulate(poses, HeadingMode.PATH, st)
    assert phase is Phase.REACHED
    assert _deviation(track, poses) < 0.01
    # along the first move the heading stays 0, along the last pi/2 (within 3 deg)
    first = [p for p in track if p[0] < 1.4]
    last = [p for p in track if p[1] > 0.6]
    assert max(abs(p[2]) for p in first) < math.radians(3)
    assert max(abs(p[2] - math.pi / 2) for p in last) < math.radians(3)
