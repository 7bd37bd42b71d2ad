"""A restarted explorer's tour, from its state file or from the graph (docs/restart.md).

The explorer publishes the mission's start pose latched on `/exploration/start_pose`
(geometry_msgs/PoseStamped) and its coverage on `/exploration/coverage` (nav_msgs/OccupancyGrid:
0 sensed); the executive keeps both (`/executive/keep/exploration/...`), so an explorer started by
hand with nothing but `use_sim_time` drives home to the robot's start, not to where it stood at
its restart, and skips the tour points whose cells are sensed. The robot radius comes with the
simulator's `scenario` parameter. The explorer in turn keeps the executive's library path
(`/executive/library`, std_msgs/String: a file path) for a restarted executive.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import String
from subgoal_common.statefile import StateError
from subgoal_ros import conversions as conv
from subgoal_ros.graph import GraphFacts, keep_topic

from ..exploration.coverage import COVERED

KEEPER = "executive"
START_TOPIC = "/exploration/start_pose"
COVERAGE_TOPIC = "/exploration/coverage"
KEPT_START = keep_topic(KEEPER, START_TOPIC)
KEPT_COVERAGE = keep_topic(KEEPER, COVERAGE_TOPIC)
GRAPH_TOPICS: dict[str, type] = {KEPT_START: PoseStamped, KEPT_COVERAGE: OccupancyGrid}
KEPT_FOR_EXECUTIVE: dict[str, type] = {"/executive/library": String}


def start_from_msg(msg: PoseStamped, frame: str) -> list[float]:
    """[x, y, theta] of a kept start pose; StateError when it is not a finite pose in `frame`."""
    p = msg.pose.position
    if msg.header.frame_id not in (frame, "") or not (math.isfinite(p.x) and math.isfinite(p.y)):
        raise StateError(f"{KEPT_START}: not a finite pose in {frame!r}")
    return [float(p.x), float(p.y), conv.yaw_of(msg.pose.orientation)]


def state_from_graph(facts: GraphFacts, frame: str, need_start: bool) -> dict[str, Any] | None:
    """A snapshot as `Explorer.restore` takes it from the kept start pose and coverage; None when the
    graph keeps neither (a first start)."""
    start_msg: PoseStamped | None = facts.messages.get(KEPT_START)
    cov: OccupancyGrid | None = facts.messages.get(KEPT_COVERAGE)
    if start_msg is None and cov is None:
        return None
    state: dict[str, Any] = {"start": None, "covered": [], "shape": None, "handled": [], "approached": 0,
                             "mop_ups": 0}
    if start_msg is not None and need_start:
        state["start"] = start_from_msg(start_msg, frame)
    if cov is not None:
        ny, nx = int(cov.info.height), int(cov.info.width)
        if len(cov.data) != nx * ny or nx <= 0 or ny <= 0:
            raise StateError(f"{KEPT_COVERAGE}: {nx}x{ny} cells with {len(cov.data)} values")
        values = np.asarray(cov.data, dtype=np.int8)
        state["covered"] = np.flatnonzero(values == COVERED).tolist()
        state["shape"] = [ny, nx]
    return state


def start_msg(start: tuple[float, float, float], frame: str, ns: int) -> PoseStamped:
    return conv.pose_stamped(start[0], start[1], start[2], ns, frame)
