"""Cell decomposition and path queries on small hand-made worlds."""
from __future__ import annotations

import math

import numpy as np
import pytest
from subgoal_common.scenario import parse_scenario
from subgoal_common.world import Obstacles, PlanStatus, TransferStatus, World

OPEN = """
name: open
field: {width: 2.0, height: 1.0}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.5, 0.0]}
objects:
  - {id: A, size: [0.2, 0.2], start: [1.0, 0.5, 0.0], goal: [1.6, 0.5, 0.0], holding: [-0.25, 0.0, 0.0]}
"""

WALL_WITH_DOOR = """
name: door
field: {width: 2.0, height: 1.0}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.2, 0.0]}
obstacles:
  - {x: 0.95, y: 0.0, width: 0.1, height: 0.6}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.5, 0.7, 0.0], goal: [1.6, 0.7, 0.0], holding: [-0.25, 0.0, 0.0]}
"""

# A corridor 0.5 m wide: a robot carrying a 0.6 m bar 0.45 m ahead can never turn in it.
CORRIDOR = """
name: corridor
field: {width: 3.0, height: 0.5}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.25, 0.0]}
objects:
  - {id: BAR, size: [0.5, 0.1], start: [1.2, 0.25, 0.0], goal: [2.4, 0.25, 0.0], holding: [-0.4, 0.0, 0.0]}
"""


def world(text: str) -> World:
    return World.from_scenario(parse_scenario(text, "test.yaml"))


def test_straight_path_in_open_field_has_the_straight_length() -> None:
    w = world(OPEN).subset([])
    none = np.zeros((0, 3))
    p = w.plan_empty(np.array([0.2, 0.5, 0.0]), np.array([1.8, 0.5, 0.0]), none)
    assert p.status is PlanStatus.OK
    assert p.length == pytest.approx(1.6, abs=1e-9)
    np.testing.assert_allclose(p.poses[0, :2], [0.2, 0.5])
    np.testing.assert_allclose(p.poses[-1, :2], [1.8, 0.5])


def test_diagonal_path_is_straight_after_shortcuts() -> None:
    w = world(OPEN).subset([])
    p = w.plan_empty(np.array([0.225, 0.225, 0.0]), np.array([0.725, 0.725, 0.0]), np.zeros((0, 3)))
    assert p.ok and p.length == pytest.approx(0.5 * math.sqrt(2), abs=1e-9)
    # a knight-like offset: the grid path is octile, the shortcut path is the straight line
    p = w.plan_empty(np.array([0.225, 0.225, 0.0]), np.array([1.225, 0.725, 0.0]), np.zeros((0, 3)))
    assert p.ok and p.length == pytest.approx(math.hypot(1.0, 0.5), abs=1e-9)


def test_path_goes_through_the_door_not_the_wall() -> None:
    w = world(WALL_WITH_DOOR).subset([])
    none = np.zeros((0, 3))
    p = w.plan_empty(np.array([0.3, 0.2, 0.0]), np.array([1.7, 0.2, 0.0]), none)
    assert p.ok
    # the wall forces a detour over its top: longer than straight, crossing x = 1 above y = 0.7
    assert p.length > 1.4 + 0.3
    # every point of the path (sampled at 1 mm) keeps the robot disk off the wall [0.95, 1.05] x [0, 0.6]
    pts = np.concatenate([np.linspace(a[:2], b[:2], 1 + int(np.hypot(*(b[:2] - a[:2])) / 1e-3))
                          for a, b in zip(p.poses[:-1], p.poses[1:], strict=True)])
    dx = np.maximum(np.maximum(0.95 - pts[:, 0], pts[:, 0] - 1.05), 0)
    dy = np.maximum(pts[:, 1] - 0.6, 0)
    assert (np.hypot(dx, dy) >= 0.1).all()
    assert pts[np.abs(pts[:, 0] - 1.0) < 0.01, 1].min() >= 0.7


def test_goal_inside_obstacle_is_refused() -> None:
    w = world(WALL_WITH_DOOR).subset([])
    p = w.plan_empty(np.array([0.3, 0.2, 0.0]), np.array([1.0, 0.3, 0.0]), np.zeros((0, 3)))
    assert p.status is PlanStatus.GOAL_BLOCKED


def test_objects_block_paths() -> None:
    w = world(OPEN)
    # a 0.2 m object in the middle of a 1 m high field does not block; a wall of objects does
    state = np.array([[1.0, 0.5, 0.0]])
    assert w.plan_empty(np.array([0.2, 0.5, 0.0]), np.array([1.8, 0.5, 0.0]), state).ok
    big = World(w.grid, w.occupied, w.robot_radius, ["W"], np.array([[0.2, 1.0]]), np.array([[-0.25, 0, 0]]))
    assert big.plan_empty(np.array([0.2, 0.5, 0.0]), np.array([1.8, 0.5, 0.0]), np.array([[1.0, 0.5, 0.0]])).status \
        is PlanStatus.NO_PATH


def test_extra_obstacles_block_paths_like_objects_and_only_where_they_are() -> None:
    """The door's gap (x 0.95-1.05, y 0.6-1.0) closed by small squares (what a laser sees): no path,
    empty or carrying; the same squares elsewhere change nothing."""
    w = world(WALL_WITH_DOOR)
    away = np.array([[0.5, 0.7, 0.0]])  # A where it starts, off the way
    a, b = np.array([0.3, 0.2, 0.0]), np.array([1.7, 0.2, 0.0])
    ys = np.arange(0.61, 1.0, 0.02)
    door = Obstacles(np.column_stack([np.full(len(ys), 1.0), ys, np.zeros(len(ys))]), np.full((len(ys), 2), 0.02))
    aside = Obstacles(door.poses + np.array([0.6, 0.0, 0.0]), door.sizes)  # x = 1.6: out of the way
    assert w.plan_empty(a, b, away).ok
    assert w.plan_empty(a, b, away, extra=door).status is PlanStatus.NO_PATH
    assert w.plan_empty(a, b, away).ok  # nothing cached from the query with extras
    with_aside = w.plan_empty(a, b, away, extra=aside)
    assert with_aside.ok and with_aside.length == pytest.approx(w.plan_empty(a, b, away).length, abs=1e-9)
    hold = np.array([0.25, 0.7, 0.0])
    assert w.plan_carry(0, hold, np.array([1.35, 0.8, 0.0]), away).ok
    assert w.plan_carry(0, hold, np.array([1.35, 0.8, 0.0]), away, extra=door).status is PlanStatus.NO_PATH


def test_loaded_robot_cannot_turn_in_a_corridor_but_can_in_the_open() -> None:
    w = world(CORRIDOR)
    none = np.zeros((0, 3))
    start = np.array([0.8, 0.25, 0.0])
    # heading pi fits in the corridor lengthwise, but getting there means sweeping through pi/2
    back = np.array([2.0, 0.25, math.pi])
    assert w.plan_carry(0, start, back, none).status is PlanStatus.NO_PATH
    assert w.plan_carry(0, start, np.array([2.0, 0.25, 0.0]), none).ok
    wide = world(CORRIDOR.replace("height: 0.5", "height: 2.0"))
    p = wide.plan_carry(0, start, back, none)
    assert p.ok
    # the detour to a place wide enough to turn makes it longer than the straight line
    assert p.length > 1.2


def test_transfer_outcomes() -> None:
    scen = parse_scenario(OPEN, "t.yaml")
    w = World.from_scenario(scen)
    state = scen.start_state()
    robot = np.array(scen.robot_start)
    assert w.transfer(state, robot, 0, state[0]).status is TransferStatus.NOOP
    res = w.transfer(state, robot, 0, scen.goal_state()[0])
    assert res.status is TransferStatus.DONE
    np.testing.assert_allclose(res.state[0], scen.goal_state()[0])
    np.testing.assert_allclose(res.robot, [1.35, 0.5, 0.0])  # the holding pose at the goal
    # empty part 0.2 -> 0.75 (holding pose at the start), loaded part 0.75 -> 1.35
    assert res.distance == pytest.approx(0.55 + 0.6, abs=1e-9)
    # target outside the field: blocked, nothing moves
    bad = w.transfer(state, robot, 0, np.array([1.95, 0.5, 0.0]))
    assert bad.status is TransferStatus.BLOCKED
    np.testing.assert_array_equal(bad.state, state)
    assert bad.distance == 0.0


def test_random_temporary_configurations_are_free_and_seeded() -> None:
    w = world(WALL_WITH_DOOR)
    a = [w.random_temporary(0, np.random.default_rng(7)) for _ in range(3)]
    b = [w.random_temporary(0, np.random.default_rng(7)) for _ in range(3)]
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(1)
    for _ in range(200):
        x, y, th = w.random_temporary(0, rng)
        assert th in (0.0, math.pi / 2, -math.pi, -math.pi / 2)
        assert 0.1 <= x <= 1.9 and 0.1 <= y <= 0.9
        assert not (0.85 < x < 1.15 and y < 0.7)  # not on the wall


def test_a_holding_pose_at_a_slightly_rotated_object_is_reachable() -> None:
    """field3, A and B at their goals, C perceived 1.3 cm off its grid pose and rotated by 0.7 deg: C's
    holding pose is 5 cm from C's face (0.0373 m from the one grid centre within the clearance:
    blocked); the planner connects it to a farther centre with an exact hop check, and the path
    keeps off every object."""
    from subgoal_common.cspace import footprint_hits_any
    from subgoal_common.geometry import rect_corners
    from subgoal_common.scenario import load_scenario

    scen = load_scenario("field3")
    world = World.from_scenario(scen)
    state = np.array([[2.45, 3.175, 0.0], [1.95, 3.175, 0.0], [1.8123, 2.2697, 0.01266]])
    robot = np.array([1.5, 3.175, 0.0])
    hold = world.holding_pose(2, state[2])
    plan = world.plan_empty(robot, hold, state)
    assert plan.status is PlanStatus.OK
    assert np.allclose(plan.poses[-1], hold)
    corners = rect_corners(state, world.sizes).reshape(-1, 4, 2)
    a, b = plan.poses[-2, :2], plan.poses[-1, :2]
    for t in np.linspace(0.0, 1.0, 50):  # the last hop, densely
        assert not footprint_hits_any(a + t * (b - a), world.disk.footprint, np.array([0.0]), corners, 0.0)
    assert world.transfer(state, robot, 2, np.array(scen.objects[2].goal)).status is TransferStatus.DONE


def test_footprint_test_flags_every_pose_within_clearance_and_none_far_off() -> None:
    """The compiled separating-axis test against Euclidean distances: sound (every footprint
    closer than the clearance is flagged) and tight (a flagged one is closer than clearance * sqrt 2,
    the axis-aligned inflation's worst case)."""
    from subgoal_common.cspace import Footprint, footprint_hits_rect
    from subgoal_common.geometry import rect_corners, rect_rect_distance

    rng = np.random.default_rng(5)
    clearance = 0.04
    for _ in range(20):
        fp = Footprint(0.15, (0.3 * rng.random(), 0.05 * rng.standard_normal(), 6 * rng.random()),
                       (0.1 + 0.4 * rng.random(), 0.1 + 0.3 * rng.random()))
        obstacle = rect_corners(np.array([0.0, 0.0, 6 * rng.random()]), np.array([0.05 + 0.4 * rng.random(),
                                                                                 0.05 + 0.4 * rng.random()]))
        points = rng.uniform(-1.0, 1.0, (400, 2))
        heading = 6 * rng.random()
        hit = footprint_hits_rect(points, fp, np.array([heading]), obstacle, clearance)
        rect = fp.rect_corners_at(heading)[None] + points[:, None, :]
        d_rect = rect_rect_distance(rect, obstacle[None])
        centre = obstacle.mean(axis=0)
        u, v = obstacle[1] - obstacle[0], obstacle[3] - obstacle[0]
        rel = points - centre
        du = np.maximum(np.abs(rel @ u) / np.linalg.norm(u) - 0.5 * np.linalg.norm(u), 0)
        dv = np.maximum(np.abs(rel @ v) / np.linalg.norm(v) - 0.5 * np.linalg.norm(v), 0)
        d_disk = np.hypot(du, dv) - fp.radius
        d = np.minimum(d_rect, d_disk)
        assert hit[d < clearance].all()
        assert (d[hit] < clearance * math.sqrt(2) + 1e-9).all()
        assert 0 < hit.sum() < len(hit)  # the sample holds both kinds


def test_a_cspace_pool_shares_cspaces_across_object_sets_and_plans_as_a_fresh_world() -> None:
    from subgoal_common.world import CSpacePool

    scen = parse_scenario(WALL_WITH_DOOR, "door")
    fresh = World.from_scenario(scen)
    pool = CSpacePool(fresh.grid, fresh.occupied, fresh.robot_radius)
    one = pool.world(["A"], fresh.sizes, fresh.holdings)
    two = pool.world(["A", "B"], np.vstack([fresh.sizes, [0.3, 0.2]]), np.vstack([fresh.holdings, [-0.3, 0, 0]]))
    assert two.carry[0] is one.carry[0] and two.disk is one.disk and two.carry[1] is not one.carry[0]
    state = scen.start_state()
    robot = np.array(scen.robot_start)
    goal = np.array(scen.objects[0].goal)
    a, b = fresh.transfer(state, robot, 0, goal), one.transfer(state, robot, 0, goal)
    assert a.status is b.status is TransferStatus.DONE
    assert a.distance == pytest.approx(b.distance)


def test_an_object_set_down_in_the_door_cuts_the_free_space_and_one_beside_it_does_not() -> None:
    world = World.from_scenario(parse_scenario(WALL_WITH_DOOR, "door"))
    state = np.array([[0.5, 0.7, 0.0]])  # A, on the lift
    robot = np.array([0.6, 0.3, 0.0])
    assert world.cuts_free_space(state, 0, np.array([1.0, 0.8, 0.0]), robot)  # in the 0.4 m door
    assert not world.cuts_free_space(state, 0, np.array([0.5, 0.5, 0.0]), robot)
    assert not world.cuts_free_space(state, 0, np.array([1.6, 0.3, 0.0]), robot)


def test_a_transfer_plans_around_extra_obstacles_and_refuses_a_target_they_take() -> None:
    """Issue 17: what the sensors show of objects not recognized yet (here B, unknown to a World of A
    alone) blocks the transfer's paths and its target, as the objects of the state do."""
    from subgoal_common.scenario import load_scenario

    scen = load_scenario("ring4")
    world = World.from_scenario(scen).subset([0])  # only A recognized
    a, b = scen.objects[0], scen.objects[1]
    state = np.array([a.start])
    robot = np.array(scen.robot_start)
    b_seen = Obstacles(np.array([b.start]), np.array([b.size]))
    # A's goal is where B stands: feasible for a World that does not know B, blocked with B seen
    assert world.transfer(state, robot, 0, np.array(a.goal)).status is TransferStatus.DONE
    assert world.transfer(state, robot, 0, np.array(a.goal), extra=b_seen).status is TransferStatus.BLOCKED
    # elsewhere the paths keep the clearance from B
    target = np.array([2.625, 2.325, -math.pi / 2])
    tr = world.transfer(state, robot, 0, target, extra=b_seen)
    assert tr.status is TransferStatus.DONE and tr.loaded is not None
    both = World.from_scenario(scen).subset([0, 1])
    known = both.transfer(np.array([a.start, b.start]), robot, 0, target)
    assert known.status is TransferStatus.DONE
    assert tr.distance == pytest.approx(known.distance, rel=1e-6)  # B as an extra rectangle = B known


@pytest.mark.parametrize("layers", [1, 4])
def test_connected_agrees_with_a_breadth_first_flood_on_random_grids(layers: int) -> None:
    """The directed lockstep search gives the same answer as a plain flood from a (issue 19: it
    replaced a breadth-first lockstep flood for speed; the answers must not change)."""
    from subgoal_common.gridsearch import FLOOD_DISCONNECTED, FLOOD_REACHED, bounded_flood, connected

    rng = np.random.default_rng(19)
    seen = {True: 0, False: 0}
    for trial in range(300):
        density = (0.3, 0.55, 0.7)[trial % 3]  # open to beyond the percolation threshold
        free = rng.random((layers, 24, 31)) > density
        rot = free & np.roll(free, -1, axis=0) & (rng.random(free.shape) > 0.7)
        cells = np.argwhere(free)
        a, b = cells[rng.integers(len(cells), size=2)].astype(np.int64)
        expect = bounded_flood(free, rot, a, b, free.size + 16)
        assert expect in (FLOOD_REACHED, FLOOD_DISCONNECTED)
        got = connected(free, rot, a, b)
        assert got == (expect == FLOOD_REACHED), (trial, a, b)
        assert connected(free, rot, b, a) == got
        seen[bool(got)] += 1
    assert min(seen.values()) > 30, seen  # both answers well represented


def test_stamping_a_templates_runs_equals_or_ing_the_template_clipped_to_the_grid() -> None:
    """Masks stamp templates as runs (issue 19, for speed); the cells set must be exactly those of
    the clipped slice-OR they replaced, at offsets inside, across and outside the grid edges."""
    from subgoal_common.cspace import template_runs
    from subgoal_common.gridsearch import stamp_runs

    rng = np.random.default_rng(7)
    H, W = 30, 40
    for trial in range(200):
        h, w = (int(v) for v in rng.integers(1, 25, size=2))
        tmpl = rng.random((2, 3, h, w)) < (0.2, 0.5, 0.9)[trial % 3]
        base = rng.random((2, 3, H, W)) < 0.1
        r0, q0 = int(rng.integers(-h - 2, H + 2)), int(rng.integers(-w - 2, W + 2))
        expect = base.copy()
        ra, qa, rb, qb = max(r0, 0), max(q0, 0), min(r0 + h, H), min(q0 + w, W)
        if ra < rb and qa < qb:
            expect[:, :, ra:rb, qa:qb] |= tmpl[:, :, ra - r0 : rb - r0, qa - q0 : qb - q0]
        got = base.copy()
        stamp_runs(got, template_runs(tmpl), r0, q0)
        assert (got == expect).all(), trial
