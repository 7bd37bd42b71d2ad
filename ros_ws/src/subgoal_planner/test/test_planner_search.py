"""The planner's bounds (`core.bounds`), static geodesics (`core.geodesic`) and local search
(`core.local_search`) on hand-computed cases."""
from __future__ import annotations

import math

import numpy as np
import pytest
from subgoal_common.scenario import load_scenario, parse_scenario
from subgoal_common.world import World
from subgoal_planner.core.bounds import min_feedback_vertex_set, root_lower_bound
from subgoal_planner.core.candidates import candidate_set
from subgoal_planner.core.first_plan import _FirstPlan
from subgoal_planner.core.geodesic import StaticFields
from subgoal_planner.core.local_search import plan_cost
from subgoal_planner.core.planner import Mode, PlannerSettings, PlanStatus, plan_rearrangement
from subgoal_planner.core.transfers import TransferCache

pytestmark = pytest.mark.unit

OPEN_ONE = """
name: open_one
field: {width: 2.0, height: 1.0}
cell: 0.05
robot: {radius: 0.1, start: [0.25, 0.5, 0.0]}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.5, 0.5, 0.0], goal: [1.5, 0.5, 0.0], holding: [-0.25, 0.0, 0.0]}
"""

# a wall from the bottom up to y = 1.2 at x 1.0-1.1: from (0.5, 0.3) to (1.6, 0.3) the way goes over it
WALL = """
name: wall
field: {width: 2.0, height: 1.6}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 1.4, 0.0]}
obstacles:
  - {x: 1.0, y: 0.0, width: 0.1, height: 1.2}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.5, 1.4, 0.0], goal: [1.5, 1.4, 0.0], holding: [-0.25, 0.0, 0.0]}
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


def test_minimum_feedback_vertex_sets_of_hand_made_graphs() -> None:
    assert min_feedback_vertex_set([set(), {0}, {1}]) == frozenset()  # a chain
    assert min_feedback_vertex_set([{1}, {0}]) in (frozenset({0}), frozenset({1}))  # a swap: one buffer
    # two disjoint 2-cycles: two objects; a 3-cycle sharing node 0 with a 2-cycle: node 0 alone
    assert len(min_feedback_vertex_set([{1}, {0}, {3}, {2}]) or ()) == 2
    assert min_feedback_vertex_set([{1, 3}, {2}, {0}, {0}]) == frozenset({0})
    # a complete graph of 4: all but one
    k4 = [{j for j in range(4) if j != i} for i in range(4)]
    assert len(min_feedback_vertex_set(k4) or ()) == 3
    assert min_feedback_vertex_set(k4, max_size=2) is None


def test_static_geodesics_go_round_the_wall() -> None:
    w = World.from_scenario(parse_scenario(WALL, "test"))
    f = StaticFields(w)
    d = float(f.dists(np.array([0.5, 0.3]), np.array([[1.6, 0.3]]))[0])
    # over the wall's top (y 1.2) with the robot's clearance: at least 2 x (1.2 - 0.3) + 1.1 m
    assert d > 2 * 0.9 + 1.0
    assert d < 2 * 1.3 + 1.5  # and not far beyond the way round
    assert float(f.dists(np.array([0.5, 1.4]), np.array([[1.5, 1.4]]))[0]) == pytest.approx(1.0, abs=0.06)


def test_the_root_bound_is_the_optimum_of_one_object_in_the_open() -> None:
    """One object in the open: the optimum is the straight carry (1.0 m) plus the empty leg to its
    holding pose (0.0 m, the robot starts on it); the bound equals it within the grid's tolerance."""
    scen = parse_scenario(OPEN_ONE, "test")
    w = World.from_scenario(scen)
    bound = root_lower_bound(w, scen.start_state(), np.array(scen.robot_start), scen.goal_state())
    plan = plan_rearrangement(w, scen.start_state(), np.array(scen.robot_start), scen.goal_state(),
                              PlannerSettings(mode=Mode.EXACT))
    assert plan.status is PlanStatus.OPTIMAL
    assert bound <= plan.cost + 1e-9 and bound == pytest.approx(plan.cost, rel=2e-3)


def test_the_bound_never_exceeds_the_optimum_and_the_swap_forces_one_move() -> None:
    scen = parse_scenario(SWAP, "test")
    w = World.from_scenario(scen)
    plan = plan_rearrangement(w, scen.start_state(), np.array(scen.robot_start), scen.goal_state(),
                              PlannerSettings(mode=Mode.EXACT))
    assert plan.status is PlanStatus.OPTIMAL
    assert root_lower_bound(w, scen.start_state(), np.array(scen.robot_start), scen.goal_state()) <= plan.cost
    assert plan.forced_moves == 1 and len(plan.steps) >= 2 + plan.forced_moves


def test_local_search_and_ruin_and_recreate_keep_plans_feasible_and_never_worse() -> None:
    scen = load_scenario("bay4")
    w = World.from_scenario(scen)
    start, goal, robot = scen.start_state(), scen.goal_state(), np.array(scen.robot_start)
    cache = TransferCache(w, candidate_set(w, start, goal, 0.5), robot)
    fp = _FirstPlan(cache, lambda: cache.evaluations > 20_000)
    steps = fp.run()
    assert steps is not None
    better = fp.improve(steps, 300)
    assert fp.recost(better) is not None and plan_cost(better) <= plan_cost(steps) + 1e-9
    again = fp.search.recreate(better, np.random.default_rng(0), 3, 100)
    assert fp.recost(again) is not None and plan_cost(again) <= plan_cost(better) + 1e-9
    assert math.isfinite(plan_cost(again))
