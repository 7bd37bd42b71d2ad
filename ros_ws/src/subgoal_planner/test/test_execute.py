"""Planned transitions along a series (`core.execute`) on a small hand-made world."""
from __future__ import annotations

import numpy as np
from subgoal_common.scenario import parse_scenario
from subgoal_common.world import TransferStatus, World
from subgoal_planner.core.execute import farthest_transition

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


def world(text: str) -> World:
    return World.from_scenario(parse_scenario(text, "test"))


def test_the_farthest_goal_one_transition_reaches_is_found_past_an_unreachable_one() -> None:
    """Goals 0 and 2 are free places, goal 1 lies in the wall: the scan from the far end takes 2
    (stopping at the first unreachable goal would take 0); bounded by `last` it takes 0."""
    w = world(WALL_WITH_DOOR)
    state = np.array([[0.5, 0.7, 0.0]])
    robot = np.array([0.2, 0.2, 0.0])
    goals = np.array([[[0.5, 0.4, 0.0]], [[1.0, 0.3, 0.0]], [[1.6, 0.7, 0.0]]])
    assert w.transfer(state, robot, 0, goals[1][0]).status is not TransferStatus.DONE
    assert farthest_transition(w, state, robot, goals, 0) == (2, [0])
    assert farthest_transition(w, state, robot, goals, 0, last=1) == (0, [0])
    assert farthest_transition(w, state, robot, goals[1:2], 0) is None
