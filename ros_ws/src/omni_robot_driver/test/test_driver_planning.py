"""The driver's planning on the lead's World: checks, refusals, rescues, carrying, the object book (no ROS)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from omni_robot_driver.planning import (
    DriverPlanner,
    Footprint,
    KnownObject,
    ObjectBook,
    PlanOutcome,
    build_world,
    moved_objects,
    world_key,
)
from subgoal_common.occupancy import MapGrid

RADIUS = 0.2
CELL = 0.05


def obj(oid: str, x: float, y: float, th: float = 0.0) -> KnownObject:
    return KnownObject(oid, np.array([x, y, th]), np.array([0.4, 0.3]), np.array([-0.45, 0.0, 0.0]))


def planner(objects: list[KnownObject], occupied: np.ndarray | None = None) -> DriverPlanner:
    """A 3 m x 2 m field (60 x 40 cells of 5 cm), walls outside, optional occupied cells."""
    occ = np.zeros((40, 60), dtype=bool) if occupied is None else occupied
    grid = MapGrid(occ, CELL)
    return DriverPlanner(grid, RADIUS, build_world(grid, RADIUS, objects))


def min_clearance(pl: DriverPlanner, poses: np.ndarray, objects: dict[str, KnownObject],
                  carried: str | None = None) -> float:
    """Least clearance of the footprint along the whole polyline (sampled every 5 mm)."""
    fp = Footprint(RADIUS, objects[carried] if carried else None)
    least = math.inf
    for a, b in itertools.pairwise(poses):
        if math.hypot(*(b[:2] - a[:2])) < 1e-9:
            continue  # a turn in place: checked by the planner's sweep masks
        least = min(least, pl.hop_clearance(fp, a, np.array([b[0], b[1], b[2] if carried else a[2]]), objects,
                                            carried))
    return least


X = obj("X", 2.4, 1.6)


@pytest.fixture(scope="module")
def pl() -> DriverPlanner:
    return planner([X])


def test_a_goal_outside_the_map_is_refused(pl: DriverPlanner) -> None:
    plan = pl.plan(np.array([1.0, 0.8, 0.0]), np.array([-0.5, 1.0, 0.0]), {"X": X})
    assert plan.outcome is PlanOutcome.OUTSIDE_MAP and "outside the map [0, 3] x [0, 2]" in plan.message


def test_a_goal_too_close_to_a_wall_is_refused(pl: DriverPlanner) -> None:
    plan = pl.plan(np.array([1.0, 0.8, 0.0]), np.array([0.1, 1.0, 0.0]), {"X": X})
    assert plan.outcome is PlanOutcome.GOAL_IN_OBSTACLE
    assert "too close to a wall or static obstacle" in plan.message and "overlap it by 0.100 m" in plan.message


def test_a_goal_inside_an_obstacle_is_refused() -> None:
    occ = np.zeros((40, 60), dtype=bool)
    occ[10:30, 28:32] = True  # a 0.2 m x 1 m block at x in [1.4, 1.6], y in [0.5, 1.5]
    plan = planner([], occ).plan(np.array([0.5, 1.0, 0.0]), np.array([1.5, 1.0, 0.0]), {})
    assert plan.outcome is PlanOutcome.GOAL_IN_OBSTACLE and "is inside a wall or static obstacle" in plan.message


def test_a_goal_on_an_object_is_refused(pl: DriverPlanner) -> None:
    plan = pl.plan(np.array([1.0, 0.8, 0.0]), np.array([2.3, 1.6, 0.0]), {"X": X})
    assert plan.outcome is PlanOutcome.GOAL_IN_OBJECT and "overlap object X" in plan.message


def test_a_path_goes_around_an_object_with_clearance(pl: DriverPlanner) -> None:
    blocker = obj("X", 1.5, 1.0, math.pi / 2)  # across the middle of the field
    p = planner([blocker])
    start, goal = np.array([0.6, 1.0, 0.0]), np.array([2.4, 1.0, 1.0])
    plan = p.plan(start, goal, {"X": blocker})
    assert plan.ok
    assert plan.poses[0] == pytest.approx(start) and plan.poses[-1] == pytest.approx(goal)
    assert plan.length > 1.8 + 0.1  # a detour
    assert min_clearance(p, plan.poses, {"X": blocker}) > 0.03


def test_a_start_too_close_for_the_grid_is_moved_by_a_short_hop(pl: DriverPlanner) -> None:
    start = np.array([0.232, 1.0, 0.0])  # 3.2 cm from the west wall: the grid wants 3.8 cm
    plan = pl.plan(start, np.array([1.5, 1.0, 0.0]), {"X": X})
    assert plan.ok and plan.poses[0] == pytest.approx(start)
    assert min_clearance(pl, plan.poses, {"X": X}) >= 0.03


def test_holding_poses_of_objects_off_the_grid_are_reachable() -> None:
    """Perceived objects sit anywhere: the holding pose (5 cm from the object) is always planned to."""
    rng = np.random.default_rng(4)
    for _ in range(12):
        o = obj("X", 1.8 + rng.uniform(-0.05, 0.05), 1.0 + rng.uniform(-0.05, 0.05), rng.uniform(-0.1, 0.1))
        p = planner([o])
        hold = o.holding_pose()
        plan = p.plan(np.array([0.5, 0.5, 0.0]), hold, {"X": o})
        assert plan.ok, plan.message
        assert plan.poses[-1] == pytest.approx(hold)
        assert min_clearance(p, plan.poses, {"X": o}) > 0.0


def test_carrying_plans_with_the_load_and_needs_to_know_it(pl: DriverPlanner) -> None:
    hold = X.holding_pose()  # (1.95, 1.6, 0)
    goal = np.array([1.0, 0.5, 0.0])
    carried = {"X": X.with_pose(np.array([2.4, 1.6, 0.0]))}
    plan = pl.plan(hold, goal, carried, carried="X")
    assert plan.ok and plan.carrying == "X"
    assert min_clearance(pl, plan.poses, carried, carried="X") > 0.0
    unknown = pl.plan(hold, goal, {}, carried="Y")
    assert unknown.outcome is PlanOutcome.UNKNOWN_LOAD and "does not know" in unknown.message


def test_carrying_a_load_that_cannot_fit_is_refused(pl: DriverPlanner) -> None:
    """The robot would fit at (2.75, 1.0), but with X ahead of it (0.45 m) the load hits the east wall."""
    plan = pl.plan(X.holding_pose(), np.array([2.7, 1.0, 0.0]), {"X": X}, carried="X")
    assert plan.outcome is PlanOutcome.GOAL_IN_OBSTACLE and "carrying object X" in plan.message


def test_no_path_through_a_wall_across_the_field() -> None:
    occ = np.zeros((40, 60), dtype=bool)
    occ[:, 29:31] = True  # a wall across the whole field at x in [1.45, 1.55]
    plan = planner([], occ).plan(np.array([0.5, 1.0, 0.0]), np.array([2.5, 1.0, 0.0]), {})
    assert plan.outcome is PlanOutcome.NO_PATH and "no collision-free path" in plan.message


def test_world_key_ignores_poses() -> None:
    assert world_key([obj("A", 1, 1), obj("B", 2, 2)]) == world_key([obj("B", 0, 0), obj("A", 5, 5)])
    other = KnownObject("A", np.zeros(3), np.array([0.5, 0.3]), np.array([-0.45, 0.0, 0.0]))
    assert world_key([other]) != world_key([obj("A", 1, 1)])


def test_the_carried_object_moves_with_the_robot_and_stays_where_it_was_lowered() -> None:
    book = ObjectBook()
    book.set_perceived([obj("A", 1.0, 1.0, 0.0)], 0)
    book.lifted("A")
    robot = np.array([0.6, 0.3, math.pi / 2])
    assert book.current(robot)["A"].pose == pytest.approx([0.6, 0.75, math.pi / 2])  # 0.45 m ahead
    placed = book.lowered(robot, now_ns=10**9)
    assert placed is not None and placed == pytest.approx([0.6, 0.75, math.pi / 2])
    # perception still reports the old pose: the driver's own placement wins
    book.set_perceived([obj("A", 1.0, 1.0, 0.0)], 5 * 10**9)
    assert book.current(robot)["A"].pose == pytest.approx([0.6, 0.75, math.pi / 2])
    # an estimate that changed right after the lowering may predate it: still ignored
    book.set_perceived([obj("A", 0.61, 0.74, 1.5)], 10**9 + 10**8)
    assert book.current(robot)["A"].pose == pytest.approx([0.6, 0.75, math.pi / 2])
    # a fresh estimate later: perception is trusted again
    book.set_perceived([obj("A", 0.605, 0.748, 1.57)], 6 * 10**9)
    assert book.current(robot)["A"].pose == pytest.approx([0.605, 0.748, 1.57])


def test_moved_objects_names_appeared_and_moved_ones() -> None:
    a = {"A": obj("A", 1.0, 1.0), "B": obj("B", 2.0, 1.0)}
    b = {"A": obj("A", 1.01, 1.0), "B": obj("B", 2.05, 1.0), "C": obj("C", 0.5, 0.5)}
    assert moved_objects(a, b, 0.02) == ["B", "C"]
    assert moved_objects(a, b, 0.02, skip="B") == ["C"]
    turned = {"A": obj("A", 1.0, 1.0, 0.1), "B": obj("B", 2.0, 1.0)}
    assert moved_objects(a, turned, 0.02) == ["A"]


def test_a_start_inside_a_perceived_object_finds_a_way_out_that_gets_no_closer(pl: DriverPlanner) -> None:
    """The robot really stands where perception puts object X 8 cm deep into it (an estimate that is
    off): beyond the 6 cm rescue of a tight start, it leaves by a hop that does not go deeper."""
    start = np.array([2.4 - 0.2 - RADIUS + 0.08, 1.6, 0.0])  # 8 cm into X's near face
    plan = pl.plan(start, np.array([1.0, 0.8, 0.0]), {"X": X})
    assert plan.outcome is PlanOutcome.OK, plan.message
    fp = Footprint(RADIUS, None)
    d0 = pl.pose_clearance(fp, start, {"X": X}, None)[0]
    assert d0 < -0.07
    assert pl.hop_clearance(fp, plan.poses[0], plan.poses[1], {"X": X}, None) >= d0 - 1e-3
    assert min_clearance(pl, plan.poses[1:], {"X": X}) >= 0.0


def test_a_start_deep_inside_a_wall_is_still_refused(pl: DriverPlanner) -> None:
    plan = pl.plan(np.array([0.12, 1.0, 0.0]), np.array([1.0, 0.8, 0.0]), {"X": X})
    assert plan.outcome is PlanOutcome.START_BLOCKED and "within 0.06 m" in plan.message
