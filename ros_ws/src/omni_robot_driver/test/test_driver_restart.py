"""The driver's restart state as the graph keeps it (`omni_robot_driver.restart`, docs/restart.md):
the messages a driver publishes for its successor, read back into the snapshot `DriverCore.restore` takes."""
from __future__ import annotations

import math

import pytest
from omni_robot_driver.restart import (
    GOAL_TOPIC,
    MAP_ODOM_TOPIC,
    goal_msg,
    map_odom_from_msg,
    map_odom_msg,
    state_from_graph,
)
from std_msgs.msg import String
from subgoal_common.statefile import StateError
from subgoal_ros.graph import GraphFacts, keep_topic


def _facts(**messages: object) -> GraphFacts:
    return GraphFacts(messages=dict(messages))


def test_the_correction_goes_out_and_comes_back_the_same() -> None:
    msg = map_odom_msg((0.31, -0.12, 3.1), 5_000_000_000)
    assert (msg.header.frame_id, msg.child_frame_id) == ("map", "odom")
    assert map_odom_from_msg(msg) == pytest.approx((0.31, -0.12, 3.1), abs=1e-12)


def test_the_kept_correction_load_and_goal_make_the_restart_state() -> None:
    facts = _facts(**{keep_topic("executive", MAP_ODOM_TOPIC): map_odom_msg((1.0, 2.0, -0.5), 0),
                      keep_topic("executive", GOAL_TOPIC): goal_msg("41.500000000", (1.5, 0.9, 0.25), 0),
                      "/sim/lifted": String(data="C")})
    state = state_from_graph(facts)
    assert state is not None
    assert state["map_odom"] == pytest.approx([1.0, 2.0, -0.5])
    assert state["carried"] == "C"
    assert state["active"]["stamp"] == "41.500000000"
    assert state["active"]["pose"] == pytest.approx([1.5, 0.9, 0.25])


def test_no_goal_in_flight_and_nothing_lifted() -> None:
    facts = _facts(**{keep_topic("executive", MAP_ODOM_TOPIC): map_odom_msg((0.0, 0.0, 0.0), 0),
                      keep_topic("executive", GOAL_TOPIC): goal_msg(None, None, 7),
                      "/sim/lifted": String(data="")})
    state = state_from_graph(facts)
    assert state is not None and state["active"] is None and state["carried"] is None


def test_nothing_kept_is_a_first_start() -> None:
    assert state_from_graph(_facts(**{"/sim/lifted": String(data="A")})) is None


def test_a_kept_transform_between_other_frames_is_refused() -> None:
    msg = map_odom_msg((0.0, 0.0, 0.0), 0)
    msg.child_frame_id = "base_link"
    with pytest.raises(StateError, match="map->odom"):
        state_from_graph(_facts(**{keep_topic("executive", MAP_ODOM_TOPIC): msg}))
    msg = map_odom_msg((math.nan, 0.0, 0.0), 0)
    with pytest.raises(StateError, match="finite"):
        map_odom_from_msg(msg)
