"""Cover points, line of sight, tours, coverage bookkeeping and approach poses on hand-made maps."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from subgoal_common.occupancy import MapGrid
from subgoal_common.scenario import load_scenario
from subgoal_common.world import occupancy_from_scenario
from subgoal_planner.exploration.approach import Candidate, approach_poses, near_known_object
from subgoal_planner.exploration.coverage import COVERED, NOT_COVERED, OCCUPIED, CoverageGrid
from subgoal_planner.exploration.grid import DiskSpace, KnownObject
from subgoal_planner.exploration.planner import CoverMethod, ExplorationPlanner
from subgoal_planner.exploration.tour import distance_matrix, nearest_neighbour, tour_length, two_opt
from subgoal_planner.exploration.visibility import build_template, visibility

CELL = 0.05


def room_with_door() -> MapGrid:
    """4 m x 3 m: a wall at x = 2.0-2.1 with a 0.8 m door at y = 1.1-1.9, and a closed box
    (0.6 m square walls around a 0.3 x 0.2 m pocket nobody can see into) in the right room."""
    occ = np.zeros((60, 80), dtype=bool)
    occ[:, 40:42] = True
    occ[22:38, 40:42] = False  # the door
    occ[POCKET[0].start - 4 : POCKET[0].stop + 4, POCKET[1].start - 3 : POCKET[1].stop + 3] = True  # the box...
    occ[POCKET] = False  # ...with a pocket inside
    return MapGrid(occ, CELL)


POCKET = (slice(40, 44), slice(59, 65))  # rows (y 2.0-2.2), columns (x 2.95-3.25)


def sees(grid: MapGrid, a: np.ndarray, b: np.ndarray, radius: float) -> bool:
    """Brute force: b within radius of a and the segment (sampled every 5 mm) crosses no occupied
    cell other than its end cells."""
    if np.hypot(*(b - a)) > radius + 1e-9:
        return False
    n = max(2, math.ceil(np.hypot(*(b - a)) / 0.005))
    for t in np.linspace(0, 1, n + 1):
        p = a + (b - a) * t
        c = grid.cell_of(float(p[0]), float(p[1]))
        if c is None or grid.occupied[c]:
            return False
    return True


def test_every_coverable_cell_is_in_some_points_circle_in_line_of_sight() -> None:
    grid = room_with_door()
    pl = ExplorationPlanner(grid, 0.2, 0.8)
    start = (0.5, 0.5, 0.0)
    for method in CoverMethod:
        plan = pl.plan(start, method=method, plan_legs=False)
        pocket = np.zeros(grid.shape, dtype=bool)
        pocket[POCKET] = True
        # the target: every free cell but the sealed pocket
        assert not (plan.target & pocket).any()
        assert (plan.target == (grid.free & ~pocket)).all()
        # every target cell is sensed (brute-force line of sight, plan radius) from the start or a point
        stops = np.array([start[:2], *[p.pose[:2] for p in plan.points]])
        # cells are sensed from the standing cell's centre: the start is snapped to its cell
        sc = grid.cell_of(*start[:2])
        assert sc is not None
        stops[0] = grid.centre(*sc)
        for r, q in np.argwhere(plan.target):
            c = grid.centre(r, q)
            assert any(sees(grid, s, c, pl.plan_radius) for s in stops), (method, r, q)
        # every point: the disk robot stands there and can get there
        space = DiskSpace(grid, 0.2)
        reach = space.reachable(space.static_free, *start[:2])
        for p in plan.points:
            assert space.standable(space.static_free, *p.pose[:2]) and reach[grid.cell_of(*p.pose[:2])]
        assert plan.points, method
        assert plan.grid_length <= plan.grid_length_nn + 1e-9


def grazes(grid: MapGrid, a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    """Whether the segment a-b passes within tol of an occupied cell other than its end cells."""
    ends = {grid.cell_of(*a), grid.cell_of(*b)}
    n = max(2, math.ceil(np.hypot(*(b - a)) / 0.001))
    c = grid.cell
    for t in np.linspace(0, 1, n + 1):
        p = a + (b - a) * t
        r0, q0 = math.floor(p[1] / c), math.floor(p[0] / c)
        for r in (r0 - 1, r0, r0 + 1):
            for q in (q0 - 1, q0, q0 + 1):
                if (r, q) in ends or not (0 <= r < grid.shape[0] and 0 <= q < grid.shape[1]) or not grid.occupied[r, q]:
                    continue
                dx = max(q * c - p[0], 0.0, p[0] - (q + 1) * c)
                dy = max(r * c - p[1], 0.0, p[1] - (r + 1) * c)
                if math.hypot(dx, dy) <= tol:
                    return True
    return False


def test_visibility_template_agrees_with_brute_force_and_errs_towards_blocked() -> None:
    rng = np.random.default_rng(3)
    n = 24
    occ = rng.random((n, n)) < 0.08
    grid = MapGrid(occ, CELL)
    tmpl = build_template(0.6, CELL)
    sources = np.argwhere(~occ)[::25]
    V = visibility(occ, sources, tmpl).toarray()
    agree = disagree = 0
    for i, (r, q) in enumerate(sources):
        a = grid.centre(r, q)
        for rr, qq in np.argwhere(~occ):
            b = grid.centre(rr, qq)
            truth = sees(grid, a, b, 0.6)
            got = bool(V[i, rr * n + qq])
            assert not (got and not truth), ((r, q), (rr, qq))  # never sees through a wall
            if got != truth:  # only a ray grazing a cell (within 3 % of a cell) is taken as blocked
                assert grazes(grid, a, b, 0.03 * CELL), ((r, q), (rr, qq))
                disagree += 1
            else:
                agree += 1
    assert agree > 1000 and disagree / (agree + disagree) < 0.03
    assert not V[:, occ.reshape(-1)].any()  # occupied cells are never targets


def test_two_opt_untangles_a_bad_nearest_neighbour_tour() -> None:
    # points on a line, start at 0: nearest neighbour zig-zags 1, -2, 4, -8 ...; 2-opt goes one way then back
    xs = np.array([0.0, 1.0, -2.1, 4.3, -8.7, 17.5])
    dist = np.abs(xs[:, None] - xs[None, :])
    nn = nearest_neighbour(dist)
    assert nn == [0, 1, 2, 3, 4, 5]
    opt = two_opt(nn, dist)
    assert opt[0] == 0 and sorted(opt) == list(range(6))
    assert tour_length(opt, dist) < tour_length(nn, dist) - 1.0
    assert tour_length(opt, dist) == pytest.approx(2 * (17.5 + 8.7))
    # open tour (no return): 2-opt as well
    opt_open = two_opt(nn, dist, closed=False)
    assert tour_length(opt_open, dist, closed=False) < tour_length(nn, dist, closed=False)


def test_grid_distances_are_octile_in_the_open_and_go_round_walls() -> None:
    free = np.ones((20, 30), dtype=bool)
    cells = np.array([[0, 0], [10, 25], [19, 3]])
    d = distance_matrix(free, cells, CELL)
    for i, a in enumerate(cells):
        for j, b in enumerate(cells):
            dr, dq = abs(a - b)
            octile = CELL * (max(dr, dq) + (math.sqrt(2) - 1) * min(dr, dq))
            assert d[i, j] == pytest.approx(octile)
    free[:, 15] = False
    free[19, 15] = True  # a gap at the top
    d2 = distance_matrix(free, cells[:2], CELL)
    assert d2[0, 1] > d[0, 1] + 0.3
    free[19, 15] = False
    assert math.isinf(distance_matrix(free, cells[:2], CELL)[0, 1])


def test_field3_plan_is_fast_complete_and_shorter_than_nearest_neighbour() -> None:
    scen = load_scenario("field3")
    grid = MapGrid(occupancy_from_scenario(scen), scen.cell)
    ExplorationPlanner(grid, scen.robot_radius, 0.8).plan(scen.robot_start)  # warm-up (numba cache load)
    t0 = time.perf_counter()
    pl = ExplorationPlanner(grid, scen.robot_radius, 0.8)
    plan = pl.plan(scen.robot_start)
    seconds = time.perf_counter() - t0
    print(f"\nfield3: {len(plan.points)} points, tour {plan.length:.2f} m (grid NN {plan.grid_length_nn:.2f} m, "
          f"2-opt {plan.grid_length:.2f} m), {plan.n_target}/{plan.n_free} cells, {seconds * 1000:.0f} ms")
    assert plan.n_target == plan.n_free  # nothing in field3 is hidden
    assert seconds < 1.5  # target < 1 s; generous for a shared, loaded machine
    assert plan.grid_length < plan.grid_length_nn
    assert 6 <= len(plan.points) <= 16
    legs = plan.legs
    assert len(legs) == len(plan.points) + 1 and np.allclose(legs[-1][-1, :2], scen.robot_start[:2])
    # a robot following the planned legs senses everything (the mission's bookkeeping, sensing radius)
    cov = CoverageGrid(grid, 0.8, plan.target)
    for leg in legs:
        for x, y, _ in leg:
            cov.mark(float(x), float(y))
    assert cov.fraction == 1.0
    path_pruned = pl.plan(scen.robot_start, prune_along_path=True)
    assert len(path_pruned.points) <= len(plan.points)


def test_coverage_bookkeeping_follows_a_path_and_walls_block_it() -> None:
    grid = room_with_door()
    cov = CoverageGrid(grid, 0.5)
    assert cov.fraction == 0.0 and cov.n_target == int(grid.free.sum())
    cov.mark(0.5, 0.5)
    cov.mark(1.5, 0.5)  # a 1 m jump: filled in along the way
    covered = cov.covered
    for r, q in np.argwhere(grid.free):
        c = grid.centre(r, q)
        # sensed: within 0.5 m of the segment (0.5, 0.5)-(1.5, 0.5), in the left room; a cell clearly
        # inside is covered, one clearly outside is not
        d = math.hypot(max(0.0, abs(c[0] - 1.0) - 0.5), c[1] - 0.5)
        if d < 0.42:
            assert covered[r, q], (r, q)
        if d > 0.56:
            assert not covered[r, q], (r, q)
    # nothing behind the wall: stand next to it
    cov2 = CoverageGrid(grid, 0.8)
    cov2.mark(1.75, 0.3)
    assert not cov2.covered[:, 42:][:20].any()
    grid_msg = cov.as_occupancy()
    assert set(np.unique(grid_msg)) == {COVERED, NOT_COVERED, OCCUPIED}
    assert ((grid_msg == OCCUPIED) == grid.occupied).all()
    assert 0 < cov.fraction < 1


def test_approach_pose_in_front_of_the_face_looking_at_it() -> None:
    grid = MapGrid(np.zeros((60, 60), dtype=bool), CELL)
    space = DiskSpace(grid, 0.2)
    cand = Candidate(1.5, 1.0, math.pi / 2)  # a face looking up (+y)
    poses = approach_poses(cand, space, space.static_free)
    best = poses[0]
    assert best.pose[:2] == pytest.approx((1.5, 1.6)) and best.pose[2] == pytest.approx(-math.pi / 2)
    assert best.distance == pytest.approx(0.6) and best.angle == 0.0
    for p in poses:
        x, y, th = p.pose
        assert math.hypot(x - 1.5, y - 1.0) == pytest.approx(p.distance)
        assert (y - 1.0) > 0  # in front
        assert abs(math.remainder(math.atan2(1.0 - y, 1.5 - x) - th, 2 * math.pi)) < 1e-9  # facing the centre
        assert abs(math.remainder(math.atan2(y - 1.0, x - 1.5) - math.pi / 2, 2 * math.pi)) <= math.radians(30) + 1e-9
    # a wall 0.7 m in front of the face: only poses that keep the robot clear of it remain
    occ = np.zeros((60, 60), dtype=bool)
    occ[34:, :] = True  # y >= 1.7
    space2 = DiskSpace(MapGrid(occ, CELL), 0.2)
    near = approach_poses(cand, space2, space2.static_free)
    assert near and all(p.pose[1] <= 1.7 - 0.2 for p in near)
    assert near[0].distance < 0.6
    # a known object next to where the robot would stand: the poses keep the disk clear of it
    blocker = KnownObject("Z", (1.75, 1.6, 0.0), (0.2, 0.2))
    free = space.free_mask([blocker])
    around = approach_poses(cand, space, free)
    assert around and around[0].angle != 0.0
    assert not any(near_known_object(p.pose[0], p.pose[1], [blocker], 0.2) for p in around)
    # nowhere to stand: none
    occ3 = np.zeros((60, 60), dtype=bool)
    occ3[21:, :] = True  # y >= 1.05
    space3 = DiskSpace(MapGrid(occ3, CELL), 0.2)
    assert approach_poses(cand, space3, space3.static_free) == []
    # unreachable (another component) counts as none
    reach = np.zeros(grid.shape, dtype=bool)
    assert approach_poses(cand, space, space.static_free, reach) == []


def test_near_known_object_measures_to_the_footprint() -> None:
    obj = KnownObject("A", (1.0, 1.0, math.pi / 2), (0.4, 0.2))  # rotated: 0.2 along x, 0.4 along y
    assert near_known_object(1.0, 1.2, [obj], 0.01)  # on the (rotated) long side's end
    assert near_known_object(1.19, 1.0, [obj], 0.1)
    assert not near_known_object(1.25, 1.0, [obj], 0.1)
    assert not near_known_object(1.0, 1.0, [], 1.0)


def test_plan_with_known_objects_avoids_them_and_mop_up_targets_only_what_is_left() -> None:
    scen = load_scenario("field3")
    grid = MapGrid(occupancy_from_scenario(scen), scen.cell)
    pl = ExplorationPlanner(grid, scen.robot_radius, 0.8)
    full = pl.plan(scen.robot_start)
    left = np.zeros(grid.shape, dtype=bool)
    left[60:66, 5:10] = True  # a patch at the top left (y ~ 3.0-3.3, x ~ 0.25-0.5)
    obj = KnownObject("A", (0.55, 2.9, 0.0), (0.4, 0.3))
    mop = pl.plan((2.0, 0.5, 0.0), objects=[obj], target=left & full.target, closed=False,
                  method=CoverMethod.GREEDY)
    # the object leaves no standing room above or left of it: the patch is sensed from below
    assert mop.points and not (mop.target & ~left).any() and mop.n_target > 0.5 * int(left.sum())
    free = pl.free_mask([obj])
    sensed = np.zeros(grid.shape, dtype=bool)
    for p in mop.points:
        assert free[grid.cell_of(*p.pose[:2])]
        assert not near_known_object(p.pose[0], p.pose[1], [obj], 0.2)
        sensed.reshape(-1)[p.cells] = True
    assert (sensed | ~mop.target).all()
    assert not mop.closed and len(mop.legs) == len(mop.points)
