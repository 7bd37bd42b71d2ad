"""The explorer's tour back from the executive's copies of its start pose and coverage
(`subgoal_planner.nodes.explorer_restart`, docs/restart.md)."""
from __future__ import annotations

import numpy as np
import pytest
from subgoal_common.statefile import StateError
from subgoal_planner.nodes.explorer_restart import KEPT_COVERAGE, KEPT_START, start_msg, state_from_graph
from subgoal_ros.conversions import grid_msg
from subgoal_ros.graph import GraphFacts


def _coverage() -> np.ndarray:
    values = np.full((4, 6), 100, dtype=np.int8)
    values[0, :3] = 0
    values[3, 5] = -1
    return values


def test_start_and_sensed_cells_make_the_restart_state() -> None:
    facts = GraphFacts(messages={KEPT_START: start_msg((0.3, 1.5, 0.1), "map", 0),
                                 KEPT_COVERAGE: grid_msg(_coverage(), 0.05, 0)})
    state = state_from_graph(facts, "map", need_start=True)
    assert state is not None
    assert state["start"] == pytest.approx([0.3, 1.5, 0.1])
    assert state["covered"] == [0, 1, 2] and state["shape"] == [4, 6]


def test_a_start_pose_parameter_wins_over_the_kept_one() -> None:
    facts = GraphFacts(messages={KEPT_START: start_msg((0.3, 1.5, 0.1), "map", 0)})
    state = state_from_graph(facts, "map", need_start=False)
    assert state is not None and state["start"] is None and state["covered"] == []


def test_nothing_kept_is_a_first_start() -> None:
    assert state_from_graph(GraphFacts(), "map", need_start=True) is None


def test_a_start_in_another_frame_is_refused() -> None:
    with pytest.raises(StateError, match="not a finite pose"):
        state_from_graph(GraphFacts(messages={KEPT_START: start_msg((0.3, 1.5, 0.1), "odom", 0)}), "map", True)
