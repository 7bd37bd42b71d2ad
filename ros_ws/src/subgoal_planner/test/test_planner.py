"""The rearrangement planner (`core.planner`) on small hand-made worlds."""
from __future__ import annotations

import math

import numpy as np
import pytest
from subgoal_common.scenario import parse_scenario
from subgoal_common.world import TransferStatus, World, same_configs
from subgoal_planner.core.acquire import acquire
from subgoal_planner.core.planner import (
    Mode,
    NoPlanReason,
    PlannerSettings,
    PlanStatus,
    TransferCache,
    _FirstPlan,
    _overlaps_many,
    candidate_set,
    plan_rearrangement,
)

OPEN_ONE = """
name: open_one
field: {width: 2.0, height: 1.0}
cell: 0.05
robot: {radius: 0.1, start: [0.25, 0.5, 0.0]}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.5, 0.5, 0.0], goal: [1.5, 0.5, 0.0], holding: [-0.25, 0.0, 0.0]}
"""

OPEN_TWO = """
name: open_two
field: {width: 2.5, height: 1.5}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.2, 0.0]}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.5, 0.4, 0.0], goal: [2.0, 0.4, 0.0], holding: [-0.25, 0.0, 0.0]}
  - {id: B, size: [0.2, 0.2], start: [0.5, 1.1, 0.0], goal: [2.0, 1.1, 0.0], holding: [-0.25, 0.0, 0.0]}
"""

SWAP = """
name: swap
field: {width: 2.0, height: 1.5}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.2, 0.0]}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.6, 0.75, 0.0], goal: [1.3, 0.75, 0.0], holding: [-0.25, 0.0, 0.0]}
  - {id: B, size: [0.2, 0.2], start: [1.3, 0.75, 0.0], goal: [0.6, 0.75, 0.0], holding: [-0.25, 0.0, 0.0]}
"""

# A's goal lies in a pocket whose mouth (0.1 m) no robot passes
POCKET = """
name: pocket
field: {width: 2.0, height: 1.5}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.2, 0.0]}
obstacles:
  - {x: 1.2, y: 0.5, width: 0.8, height: 0.05}
  - {x: 1.2, y: 0.55, width: 0.05, height: 0.3}
  - {x: 1.2, y: 1.0, width: 0.05, height: 0.5}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.5, 0.75, 0.0], goal: [1.7, 0.9, 0.0], holding: [-0.25, 0.0, 0.0]}
"""

# a corridor too narrow for anything to pass an object: the order of A and B along it never changes
CORRIDOR = """
name: corridor
field: {width: 2.0, height: 0.35}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.175, 0.0]}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.7, 0.175, 0.0], goal: [1.6, 0.175, 0.0], holding: [-0.25, 0.0, 0.0]}
  - {id: B, size: [0.2, 0.2], start: [1.2, 0.175, 0.0], goal: [0.7, 0.175, 0.0], holding: [-0.25, 0.0, 0.0]}
"""


def setup(text: str) -> tuple[World, np.ndarray, np.ndarray, np.ndarray]:
    scen = parse_scenario(text, "test")
    return World.from_scenario(scen), scen.start_state(), np.array(scen.robot_start), scen.goal_state()


def replay(world: World, plan_states: np.ndarray, robot: np.ndarray, steps: list[tuple[int, np.ndarray]]) -> float:
    """Execute the plan's transfers with World.transfer; every one must be feasible. Total distance."""
    state = plan_states[0]
    total = 0.0
    for i, target in steps:
        res = world.transfer(state, robot, i, target)
        assert res.status is TransferStatus.DONE
        state, robot = res.state, res.robot
        total += res.distance
    return total


def test_one_object_in_the_open_costs_the_straight_line() -> None:
    """Robot at the holding pose, nothing in the way: one transfer, 1.0 m of loaded travel (hand sum)."""
    w, start, robot, goal = setup(OPEN_ONE)
    plan = plan_rearrangement(w, start, robot, goal)
    assert plan.status is PlanStatus.OPTIMAL
    assert len(plan) == 1 and not plan.steps[0].temporary
    assert plan.cost == pytest.approx(1.0, abs=1e-9)


def test_optimal_cost_is_the_cheaper_order_of_the_direct_transfers() -> None:
    """Two independent objects: the optimum is the cheaper of the two direct orders (summed by hand
    from World.transfer), no temporary helps, and the plan replays to exactly its cost."""
    w, start, robot, goal = setup(OPEN_TWO)
    sums = []
    for order in ((0, 1), (1, 0)):
        state, r, total = start, robot, 0.0
        for i in order:
            res = w.transfer(state, r, i, goal[i])
            assert res.status is TransferStatus.DONE
            state, r, total = res.state, res.robot, total + res.distance
        sums.append(total)
    plan = plan_rearrangement(w, start, robot, goal)
    assert plan.status is PlanStatus.OPTIMAL
    assert plan.cost == pytest.approx(min(sums), abs=1e-9)
    assert plan.lower_bound == pytest.approx(plan.cost)
    assert replay(w, plan.states(), robot, [(s.obj, s.target) for s in plan.steps]) == pytest.approx(plan.cost)


def test_a_swap_needs_a_temporary_and_the_series_comes_from_the_plan() -> None:
    w, start, robot, goal = setup(SWAP)
    plan = plan_rearrangement(w, start, robot, goal)
    assert plan.status is PlanStatus.OPTIMAL
    assert len(plan) >= 3 and sum(s.temporary for s in plan.steps) >= 1
    states = plan.states()
    assert same_configs(states[0], start).all() and same_configs(states[-1], goal).all()
    assert replay(w, states, robot, [(s.obj, s.target) for s in plan.steps]) == pytest.approx(plan.cost)
    assert plan.robots().shape == (len(plan) + 1, 3)
    series = acquire(states, goal)  # eqs. 1-6 take the planner's series unchanged
    assert same_configs(series.goal, goal).all() and len(series) >= 2


def test_no_plan_when_the_goal_cannot_be_reached_even_alone() -> None:
    w, start, robot, goal = setup(POCKET)
    plan = plan_rearrangement(w, start, robot, goal)
    assert plan.status is PlanStatus.NO_PLAN
    assert plan.reason is NoPlanReason.OBJECT_ALONE
    assert "A" in plan.detail and plan.time_s < 5.0


def test_no_plan_when_the_candidate_set_is_searched_to_the_end() -> None:
    w, start, robot, goal = setup(CORRIDOR)
    plan = plan_rearrangement(w, start, robot, goal, PlannerSettings(spacing=0.25))
    assert plan.status is PlanStatus.NO_PLAN
    assert plan.reason in (NoPlanReason.EXHAUSTED, NoPlanReason.NO_FIRST_MOVE)
    assert plan.time_s < 10.0


def test_goals_that_overlap_are_rejected() -> None:
    w, start, robot, goal = setup(OPEN_TWO)
    goal = goal.copy()
    goal[1] = goal[0] + np.array([0.1, 0.0, 0.0])
    plan = plan_rearrangement(w, start, robot, goal)
    assert plan.status is PlanStatus.NO_PLAN and plan.reason is NoPlanReason.GOAL_OVERLAP


def test_same_seed_same_plan() -> None:
    w, start, robot, goal = setup(SWAP)
    cfg = PlannerSettings(seed=7, mode=Mode.ANYTIME, max_evaluations=400)
    a = plan_rearrangement(w, start, robot, goal, cfg)
    b = plan_rearrangement(w, start, robot, goal, cfg)
    assert a.ok and b.ok
    assert np.array_equal(a.states(), b.states()) and a.cost == b.cost and a.evaluations == b.evaluations


def test_memoised_legs_equal_world_transfer() -> None:
    """The planner's split of a transfer into its empty and loaded legs gives World.transfer's
    distance, and fails exactly when it does."""
    w, start, robot, goal = setup(SWAP)
    cands = candidate_set(w, start, goal, 0.25)
    cache = TransferCache(w, cands, robot)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(60):
        idx = tuple(int(rng.integers(len(p))) for p in cands.poses)
        state = cache.state(idx)
        if not (w.liftable(0, state[0]) and w.liftable(1, state[1])):
            continue
        last = int(rng.integers(-1, 2))
        i = int(rng.integers(2))
        if i == last:
            continue
        to = int(rng.integers(len(cands.poses[i])))
        if to == idx[i]:
            continue
        res = w.transfer(state, cache.robot_at(idx, last), i, cands.poses[i][to])
        got = cache.cost(idx, last, i, to)
        if res.status is TransferStatus.DONE:
            assert got is not None and math.isclose(got, res.distance, abs_tol=1e-9)
        else:
            assert got is None
        checked += 1
    assert checked >= 20


def test_bad_settings_are_a_typed_no_plan() -> None:
    w, start, robot, goal = setup(OPEN_ONE)
    plan = plan_rearrangement(w, start, robot, goal, PlannerSettings(spacing=-1.0))
    assert plan.status is PlanStatus.NO_PLAN and plan.reason is NoPlanReason.BAD_INPUT
    assert "spacing" in plan.detail


# --- the greedy first plan (`_FirstPlan`) ------------------------------------------------------------

# B stands in the mouth of a dead-end alcove (0.5 m wide: nothing passes it) and A's goal lies at its
# far end; B's goal is out in the open, where it is in nobody's way
ALCOVE = """
name: alcove_blocker
field: {width: 2.5, height: 1.5}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.2, 0.0]}
obstacles:
  - {x: 1.4, y: 1.0, width: 1.1, height: 0.05}
  - {x: 1.4, y: 0.45, width: 1.1, height: 0.05}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.6, 1.25, 0.0], goal: [2.25, 0.75, 0.0], holding: [-0.25, 0.0, 0.0]}
  - {id: B, size: [0.2, 0.2], start: [1.65, 0.75, 0.0], goal: [0.6, 0.3, 0.0], holding: [-0.25, 0.0, 0.0]}
"""

# two goals one behind the other in a dead-end bay: A's (deepest) must be filled first
BAY_TWO = """
name: bay_two
field: {width: 2.5, height: 1.5}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.2, 0.0]}
obstacles:
  - {x: 1.0, y: 1.0, width: 1.5, height: 0.05}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.6, 0.4, 0.0], goal: [2.3, 1.275, 0.0], holding: [-0.25, 0.0, 0.0]}
  - {id: B, size: [0.2, 0.2], start: [1.4, 0.4, 0.0], goal: [1.8, 1.275, 0.0], holding: [-0.25, 0.0, 0.0]}
"""


def first_plan(text: str) -> tuple[World, np.ndarray, np.ndarray, np.ndarray, _FirstPlan]:
    w, start, robot, goal = setup(text)
    cands = candidate_set(w, start, goal, 0.25)
    return w, start, robot, goal, _FirstPlan(TransferCache(w, cands, robot), lambda: False)


def test_first_plan_swap_parks_one_object_then_places_both() -> None:
    """A and B exchange places: the goal of each is occupied by the other, so the construction finds B
    as A's blocker (B stands on A's goal), parks B on a temporary clear of both goals, and places A,
    then B: three transfers, which is the least any plan needs; it replays under World.transfer to
    its cost, and the exact optimum (in travel, not in transfers) is no more."""
    w, start, robot, goal, fp = first_plan(SWAP)
    found = fp.blockers(0, fp.cands.goal_index[0], frozenset({0}))
    assert found is not None and found[0] == [1]
    steps = fp.run()
    assert steps is not None
    assert [(i, to == fp.cands.goal_index[i]) for i, to, _ in steps] == [(1, False), (0, True), (1, True)]
    buffer = fp.cands.poses[1][steps[0][1]]
    for j in (0, 1):  # the buffer overlaps neither goal
        corners = np.array([goal[j]])
        assert not _overlaps_many(buffer[None], w.sizes[1], corners, w.sizes[j][None])[0]
    cost = sum(c for *_, c in steps)
    targets = [(i, fp.cands.poses[i][to]) for i, to, _ in steps]
    assert replay(w, start[None], robot, targets) == pytest.approx(cost, abs=1e-9)
    exact = plan_rearrangement(w, start, robot, goal, PlannerSettings(spacing=0.25, mode=Mode.EXACT))
    assert exact.status is PlanStatus.OPTIMAL and len(exact) >= 3
    assert exact.cost <= cost + 1e-9


def test_first_plan_moves_the_alcove_blocker_straight_to_its_goal() -> None:
    """B in the alcove's mouth blocks A's way in; B's goal blocks nobody, so B is parked at its goal
    (no temporary) and then A goes in: two transfers, the optimum's count."""
    w, start, robot, goal, fp = first_plan(ALCOVE)
    direct = w.transfer(start, robot, 0, goal[0])
    assert direct.status is not TransferStatus.DONE  # A cannot go in while B stands there
    found = fp.blockers(0, fp.cands.goal_index[0], frozenset({0}))
    assert found is not None and found[0] == [1]
    steps = fp.run()
    assert steps is not None
    assert [(i, to == fp.cands.goal_index[i]) for i, to, _ in steps] == [(1, True), (0, True)]
    cost = sum(c for *_, c in steps)
    assert replay(w, start[None], robot, [(i, fp.cands.poses[i][to]) for i, to, _ in steps]) == pytest.approx(cost)
    exact = plan_rearrangement(w, start, robot, goal, PlannerSettings(spacing=0.25, mode=Mode.EXACT))
    assert exact.status is PlanStatus.OPTIMAL and len(exact) == 2
    assert exact.cost <= cost + 1e-9


def test_goal_dependencies_order_a_bay_deepest_first() -> None:
    """B at its goal cuts A's way to the deeper goal, not the other way round: A goes first, and the
    construction places A then B with no temporary."""
    _, _, _, _, fp = first_plan(BAY_TWO)
    assert fp.blocks == [set(), {0}]
    assert fp.agenda() == [0, 1]
    steps = fp.run()
    assert steps is not None and [i for i, *_ in steps] == [0, 1]
    assert all(to == fp.cands.goal_index[i] for i, to, _ in steps)


def test_the_first_plan_comes_before_the_passes_and_prunes_them() -> None:
    """With the construction on, the plan's first pass entry is the greedy one (weight 0), the first
    plan time is recorded, and the exact result is the same optimum as with the passes alone."""
    w, start, robot, goal = setup(SWAP)
    on = plan_rearrangement(w, start, robot, goal, PlannerSettings(mode=Mode.EXACT))
    off = plan_rearrangement(w, start, robot, goal, PlannerSettings(mode=Mode.EXACT, first_plan=False))
    assert on.status is PlanStatus.OPTIMAL and off.status is PlanStatus.OPTIMAL
    assert on.passes[0][0] == 0.0 and math.isfinite(on.first_s) and on.first_s <= on.time_s
    assert all(w_ != 0.0 for w_, _ in off.passes)
    assert on.cost == pytest.approx(off.cost, abs=1e-9)


def test_construction_gives_up_where_no_plan_exists_and_the_search_says_why() -> None:
    """In the corridor no order change is possible: the construction returns None, and the planner
    still ends with a proof (no plan on the candidate set) and its reason."""
    _, _, _, _, fp = first_plan(CORRIDOR)
    assert fp.run() is None
    w, start, robot, goal = setup(CORRIDOR)
    plan = plan_rearrangement(w, start, robot, goal, PlannerSettings(spacing=0.25))
    assert plan.status is PlanStatus.NO_PLAN and plan.reason in (NoPlanReason.EXHAUSTED, NoPlanReason.NO_FIRST_MOVE)


def test_recost_accepts_only_feasible_plans_that_end_at_the_goal() -> None:
    """The local search's judge: the construction's own plan costs what it did; the same plan with
    its last move dropped (B left on its temporary) or with a move to where the object already is
    is no plan."""
    _, _, _, _, fp = first_plan(SWAP)
    steps = fp.run()
    assert steps is not None
    again = fp.recost(steps)
    assert again is not None and sum(c for *_, c in again) == pytest.approx(sum(c for *_, c in steps))
    assert fp.recost(steps[:-1]) is None
    i, to, c = steps[0]
    assert fp.recost([(i, to, c), (i, to, c), *steps[1:]]) is None
