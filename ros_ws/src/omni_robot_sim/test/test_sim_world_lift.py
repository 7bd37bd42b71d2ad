"""Lift: only at an object's holding pose (within tolerance), carried objects move and collide rigidly."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from omni_robot_sim.world import LiftStatus, SimWorld
from subgoal_common.geometry import compose
from subgoal_common.scenario import Scenario

MakeWorld = Callable[..., SimWorld]
MakeScenario = Callable[..., Scenario]


def drive(w: SimWorld, vx: float, vy: float, wz: float, seconds: float) -> None:
    for _ in range(round(seconds / w.cfg.physics_dt)):
        w.set_command(vx, vy, wz)
        w.step()


@pytest.mark.parametrize("oid", ["A", "B", "C"])
def test_lift_succeeds_at_each_holding_pose(make_world: MakeWorld, field3: Scenario, oid: str) -> None:
    w = make_world(field3)
    obj = field3.objects[field3.index(oid)]
    hold = compose(np.array(obj.start), np.array(obj.holding))
    assert w.holding_pose(oid) == pytest.approx(hold)
    assert w.teleport_robot(tuple(hold))
    result = w.lift()
    assert result.status is LiftStatus.LIFTED and result.ok
    assert result.object_id == oid and result.message == oid
    assert w.lifted == oid


def test_lift_is_refused_away_from_a_holding_pose_with_the_nearest_object_and_error(
    make_world: MakeWorld, field3: Scenario
) -> None:
    w = make_world(field3)  # the robot starts at (0.4, 0.4, 0), far from every holding pose
    result = w.lift()
    assert result.status is LiftStatus.REFUSED and not result.ok and w.lifted is None
    # nearest holding pose: A's at (0.55, 1.15, pi/2), 0.764 m and 1.571 rad away
    d = math.hypot(0.55 - 0.4, 1.15 - 0.4)
    assert "not at a holding pose" in result.message
    assert "nearest is object A" in result.message
    assert f"{d:.3f} m" in result.message and "1.571 rad" in result.message
    assert "tolerance 0.05 m, 0.1 rad" in result.message


@pytest.mark.parametrize(
    ("offset", "ok"),
    [
        ((0.04, 0.0, 0.0), True),
        ((0.0, -0.049, 0.0), True),
        ((0.0, 0.0, 0.095), True),
        ((0.06, 0.0, 0.0), False),
        ((0.0, 0.0, 0.12), False),
        ((0.0, 0.0, -0.12), False),
    ],
)
def test_lift_tolerance(make_world: MakeWorld, field3: Scenario, offset: tuple[float, float, float], ok: bool) -> None:
    w = make_world(field3)
    hold = w.holding_pose("B")  # B at (1.95, 1.2, pi): robot at (2.4, 1.2, pi)
    assert w.teleport_robot((hold[0] + offset[0], hold[1] + offset[1], hold[2] + offset[2]))
    result = w.lift()
    assert result.ok is ok, result.message
    if not ok:
        assert "nearest is object B" in result.message


def test_lift_twice_and_lower_without_load_are_refused(make_world: MakeWorld, field3: Scenario) -> None:
    w = make_world(field3)
    low = w.lower()
    assert low.status is LiftStatus.REFUSED and "nothing is lifted" in low.message
    assert w.teleport_robot(tuple(w.holding_pose("C")))
    assert w.lift().ok
    again = w.lift()
    assert not again.ok and "already carrying object C" in again.message


def test_a_lifted_object_moves_rigidly_by_the_commanded_displacement(make_world: MakeWorld, field3: Scenario) -> None:
    w = make_world(field3, max_accel=0.0, max_angular_accel=0.0)
    assert w.teleport_robot(tuple(w.holding_pose("C")))  # robot (1.0, 2.3, 0), C (1.45, 2.3, 0)
    assert w.lift().ok
    drive(w, 0.0, -0.3, 0.0, 1.0)  # sideways, 0.3 m to the south
    assert w.robot_pose == pytest.approx([1.0, 2.0, 0.0], abs=1e-9)
    assert w.object_pose("C") == pytest.approx([1.45, 2.0, 0.0], abs=1e-9)
    drive(w, 0.0, 0.0, 0.5, 1.0)  # turn 0.5 rad in place: C swings around the robot
    assert w.robot_pose[2] == pytest.approx(0.5)
    expected = compose(w.robot_pose, np.array([0.45, 0.0, 0.0]))
    assert w.object_pose("C") == pytest.approx(expected, abs=1e-9)
    lowered = w.lower()
    assert lowered.status is LiftStatus.LOWERED and lowered.object_id == "C" and w.lifted is None
    put = w.object_pose("C")
    drive(w, -0.3, 0.0, 0.0, 0.5)  # back away: the object stays where it was put down
    assert w.object_pose("C") == pytest.approx(put)
    assert w.holding_pose("C") == pytest.approx(compose(put, np.array([-0.45, 0.0, 0.0])))


def test_a_carried_object_collides_like_part_of_the_robot(make_world: MakeWorld, field3: Scenario) -> None:
    w = make_world(field3)
    assert w.teleport_robot(tuple(w.holding_pose("C")))
    assert w.lift().ok
    drive(w, 0.4, 0.0, 0.0, 5.0)  # C's +x face (x = 1.65) meets the east wall (x = 2.7) first
    assert w.object_pose("C")[0] == pytest.approx(2.7 - 0.2, abs=0.005)
    assert w.object_pose("C")[0] <= 2.5 + 1e-4
    assert w.robot_pose[0] == pytest.approx(2.05, abs=0.005)
    assert w.last_step.blocker == "east wall"


def test_a_carried_object_cannot_be_pushed_through_another_object(make_world: MakeWorld, field3: Scenario) -> None:
    w = make_world(field3, max_accel=0.0)
    assert w.teleport_robot(tuple(w.holding_pose("B")))  # robot (2.4, 1.2, pi), B (1.95, 1.2, pi)
    assert w.lift().ok
    drive(w, 0.0, -0.35, 0.0, 1.0)  # body -y at heading pi is world +y: B to y 1.55 (1.4..1.7)
    assert w.object_pose("B")[1] == pytest.approx(1.55, abs=1e-9)
    drive(w, 0.4, 0.0, 0.0, 5.0)  # body +x is world -x: towards A (x 0.4..0.7, y 1.4..1.8)
    assert w.object_pose("B")[0] == pytest.approx(0.7 + 0.2, abs=0.005)
    assert w.object_pose("B")[0] >= 0.9 - 1e-4
    assert w.last_step.blocker == "object A"
    assert w.object_pose("A") == pytest.approx([0.55, 1.6, math.pi / 2])
