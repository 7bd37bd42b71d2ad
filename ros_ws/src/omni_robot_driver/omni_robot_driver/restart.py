"""A restarted driver's state, from its state file or from the graph (docs/restart.md).

From the graph, for a driver started with nothing but `use_sim_time`:
- the scenario (robot radius, start): the simulator's `scenario` parameter (the world);
- the map->odom correction: the driver publishes it latched on `/driver/map_odom`
  (geometry_msgs/TransformStamped, `map` -> `odom`) and the executive keeps it
  (`/executive/keep/driver/map_odom`); the start-up scan search refines it;
- the object on the lift: the simulator's latched `/sim/lifted`;
- the goal in flight: the driver publishes it latched on `/driver/goal` (nav_msgs/Path: the goal
  pose, header stamp = the goal's stamp; no pose when none is in flight), kept by the executive.
The state file, when the demo runner gives one, is read first (it also keeps the objects set down).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Path
from std_msgs.msg import String
from subgoal_common.geometry import wrap_angle
from subgoal_common.statefile import StateError, read_state, write_state
from subgoal_ros import conversions as rc
from subgoal_ros.graph import SIM_NODE, GraphFacts, keep_topic, learn

from .core import DriverCore
from .goals import stamp_text
from .params import DriverParams

KEEPER = "executive"
MAP_ODOM_TOPIC = "/driver/map_odom"
GOAL_TOPIC = "/driver/goal"
GRAPH_TOPICS: dict[str, type] = {keep_topic(KEEPER, MAP_ODOM_TOPIC): TransformStamped,
                                 keep_topic(KEEPER, GOAL_TOPIC): Path, "/sim/lifted": String}
MAP_ODOM_STEP = 1e-3  # m and rad: a smaller change of the correction is not published again


def map_odom_msg(map_odom: Any, ns: int) -> TransformStamped:
    """The map->odom correction as a TransformStamped (planar: z rotation only)."""
    msg = TransformStamped()
    rc.set_stamp(msg.header.stamp, ns)
    msg.header.frame_id, msg.child_frame_id = "map", "odom"
    x, y, th = (float(v) for v in map_odom)
    msg.transform.translation.x, msg.transform.translation.y = x, y
    msg.transform.rotation.z, msg.transform.rotation.w = math.sin(th / 2.0), math.cos(th / 2.0)
    return msg


def map_odom_from_msg(msg: TransformStamped) -> tuple[float, float, float]:
    """(x, y, theta) of a map->odom TransformStamped; StateError when it is not one."""
    t, q = msg.transform.translation, msg.transform.rotation
    vals = (t.x, t.y, q.x, q.y, q.z, q.w)
    if (msg.header.frame_id, msg.child_frame_id) != ("map", "odom") or not all(math.isfinite(v) for v in vals):
        raise StateError(f"{MAP_ODOM_TOPIC}: not a finite map->odom transform")
    return float(t.x), float(t.y), wrap_angle(2.0 * math.atan2(q.z, q.w))


def goal_msg(stamp: str | None, pose: Any, ns: int) -> Path:
    """`/driver/goal`: the goal in flight (one pose, stamped with the goal's stamp) or none (no pose)."""
    msg = Path()
    msg.header.frame_id = "map"
    if stamp is None:
        rc.set_stamp(msg.header.stamp, ns)
        return msg
    sec, nsec = stamp.split(".")
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(sec), int(nsec)
    ps = PoseStamped(header=msg.header)
    rc.set_pose(ps.pose, float(pose[0]), float(pose[1]), float(pose[2]))
    msg.poses.append(ps)
    return msg


def state_from_graph(facts: GraphFacts) -> dict[str, Any] | None:
    """A snapshot as `DriverCore.restore` takes it, from what the graph keeps; None when the graph
    keeps no correction (a first start: the scenario's start is the robot's)."""
    kept = facts.messages.get(keep_topic(KEEPER, MAP_ODOM_TOPIC))
    if kept is None:
        return None
    state: dict[str, Any] = {"map_odom": list(map_odom_from_msg(kept)), "carried": None, "active": None,
                             "final": None, "placed": {}}
    lifted = facts.messages.get("/sim/lifted")
    if lifted is not None and str(lifted.data):
        state["carried"] = str(lifted.data)
    goal = facts.messages.get(keep_topic(KEEPER, GOAL_TOPIC))
    if goal is not None and goal.poses:
        p = goal.poses[0].pose
        yaw = rc.planar_yaw(p.orientation)
        if all(math.isfinite(v) for v in (p.position.x, p.position.y, yaw)):
            state["active"] = {"stamp": stamp_text(goal.header.stamp.sec, goal.header.stamp.nanosec),
                               "pose": [float(p.position.x), float(p.position.y), yaw]}
    return state


def initial_state(params: DriverParams, scenario_given: bool, log: Any) -> tuple[str, dict[str, Any] | None, str]:
    """The scenario to load (the simulator's unless the parameter was given), the restart state
    (the state file's, else the graph's; None: a first start) and where it came from."""
    restart = read_file_state(params.state_file, log.warning)
    # the state file, when one is given, is the restart's source; without one, the graph
    facts = learn("driver", {} if scenario_given else {SIM_NODE: ["scenario"]},
                  {} if params.state_file else GRAPH_TOPICS, KEEPER)
    scenario = params.scenario
    if facts.param(SIM_NODE, "scenario"):
        scenario = str(facts.param(SIM_NODE, "scenario"))
        log.info(f"scenario {scenario} (the simulator's)")
    if params.state_file:
        return scenario, restart, f"from {params.state_file}"
    try:
        return scenario, state_from_graph(facts), "from the graph"
    except StateError as exc:
        log.warning(f"starting afresh: {exc}")
        return scenario, None, ""


def read_file_state(path: str, warn: Any) -> dict[str, Any] | None:
    """The state a killed driver left in `path` (None: no file given, a first start, an unusable file)."""
    if not path:
        return None
    try:
        state = read_state(path, "driver")
        if state is not None:
            DriverCore.restarted_pose(state)
    except StateError as exc:
        warn(f"state file not used: {exc}")
        return None
    return state


class StateOutputs:
    """Keeps the restart state where the next driver finds it: the state file (when given) and the
    latched `/driver/map_odom` and `/driver/goal`, each written or published when it changed."""

    def __init__(self, path: str, pub_map_odom: Any, pub_goal: Any) -> None:
        self.path = path
        self._pub_map_odom, self._pub_goal = pub_map_odom, pub_goal
        self._saved: str | None = None
        self._map_odom: Any = None
        self._goal: tuple[str | None] | None = None

    def update(self, core: DriverCore, ns: int) -> None:
        snap = core.snapshot()
        mo = np.array(snap["map_odom"], dtype=np.float64)
        if self._map_odom is None or float(np.max(np.abs(mo - self._map_odom))) >= MAP_ODOM_STEP:
            self._map_odom = mo
            self._pub_map_odom.publish(map_odom_msg(mo, ns))
        active = snap["active"]
        key = (None if active is None else str(active["stamp"]),)
        if key != self._goal:
            self._goal = key
            self._pub_goal.publish(goal_msg(key[0], None if active is None else active["pose"], ns))
        if self.path:
            snap["map_odom"] = [round(v, 3) for v in snap["map_odom"]]
            text = repr(snap)
            if text != self._saved:
                write_state(self.path, "driver", snap)
                self._saved = text
