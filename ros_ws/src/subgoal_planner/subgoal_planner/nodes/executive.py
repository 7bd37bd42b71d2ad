"""The subgoal executive node: ROS around `executive.Executive`, the ROS-free task machine.

It subscribes to /map, /objects, /robot_pose, /driver/status, /perception/candidates and
/exploration/state (the watchdog's waits end when exploration has), hands
their contents to the machine, ticks it every decision period, and turns the commands it returns
into /goal_pose goals, /driver/lift and /driver/cancel calls, /executive/events, /executive/state
and /executive/markers. The explorer drives only while the state is "idle".

Restart: a new node rebuilds everything from the transient-local `/objects` and `/map` and the
current `/robot_pose`; if the robot may be carrying an object it first lowers it in place. Started
by hand, it takes the scenario and seed from the simulator and its library from the explorer's
copy of `/executive/library`. It keeps, in turn, copies of the others' restart state
(`/executive/keep/...`, docs/restart.md).
"""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, PoseArray, PoseStamped, TransformStamped
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from subgoal_common.cspace import GridSpec
from subgoal_common.errors import InputError
from subgoal_common.geometry import rect_corners
from subgoal_common.objects import recognized_object
from subgoal_common.protocol import ProtocolError, parse_exploration_state
from subgoal_common.scenario import ScenarioError, load_scenario
from subgoal_ros.conversions import (
    Rgba,
    driver_status_from_msg,
    map_from_msg,
    marker,
    objects_from_msg,
    planar_pose,
    pose_msg,
    pose_stamped,
    stamp_sec,
)
from subgoal_ros.graph import SIM_NODE, Keeper, keep_topic, learn
from subgoal_ros.node import run_node
from subgoal_ros.params import declare_params
from subgoal_ros.qos import EVENTS, LATCHED
from visualization_msgs.msg import Marker, MarkerArray

from ..core.library import LibraryError, load_library
from ..executive import (
    SPECS,
    Command,
    DriverLinks,
    Event,
    Executive,
    ExecutiveParams,
    Log,
    LogLevel,
    Markers,
    PublishState,
    RequestCancel,
    RequestLift,
    SaveLibrary,
    SendGoal,
    goal_key,
    params_from,
)

WARN_PERIOD_S = 5.0
KEPT_LIBRARY = keep_topic("explorer", "/executive/library")
# the others' restart state the executive keeps (subgoal_ros.graph.Keeper; docs/restart.md)
KEPT_FOR_OTHERS: dict[str, type] = {"/objects": MarkerArray, "/driver/map_odom": TransformStamped,
                                    "/driver/goal": PathMsg, "/exploration/start_pose": PoseStamped,
                                    "/exploration/coverage": OccupancyGrid}
CURRENT: Rgba = (1.0, 0.6, 0.0, 1.0)  # the current intermediate goal
REST: Rgba = (0.5, 0.5, 1.0, 0.5)  # the rest of the series
TEXT: Rgba = (1.0, 1.0, 1.0, 1.0)


def _json(data: dict[str, Any]) -> String:
    return String(data=json.dumps(data, separators=(",", ":"), default=_jsonable))


def _jsonable(x: object) -> object:
    if isinstance(x, np.ndarray):
        return [round(float(v), 4) for v in x.ravel()]
    if isinstance(x, np.floating | np.integer):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


class ExecutiveNode(Node):
    """Turns recognized objects into driver commands, following the subgoal library."""

    def __init__(self, context: Context | None = None) -> None:
        super().__init__("executive", context=context)
        if not self.has_parameter("use_sim_time"):
            self.declare_parameter("use_sim_time", False)
        params = self._from_graph(params_from(declare_params(self, SPECS)), context)
        try:
            scen = load_scenario(params.scenario)
            library = load_library(Path(params.library), scen) if params.library else None
        except (ScenarioError, LibraryError) as exc:
            raise InputError(str(exc), "parameter") from None
        self.core = Executive(params, scen, library)
        self.library_path = params.library
        self._warned: dict[str, float] = {}
        self.pub_goal = self.create_publisher(PoseStamped, "/goal_pose", 10)
        self.pub_state = self.create_publisher(String, "/executive/state", LATCHED)
        self.pub_events = self.create_publisher(String, "/executive/events", EVENTS)
        self.pub_markers = self.create_publisher(MarkerArray, "/executive/markers", LATCHED)
        self.create_subscription(OccupancyGrid, "/map", self._on_map, LATCHED)
        self.create_subscription(MarkerArray, "/objects", self._on_objects, LATCHED)
        self.create_subscription(PoseStamped, "/robot_pose", self._on_pose, 10)
        self.create_subscription(String, "/driver/status", self._on_status, LATCHED)
        self.create_subscription(PoseArray, "/perception/candidates", self._on_candidates, 10)
        self.create_subscription(String, "/exploration/state", self._on_exploration, LATCHED)
        self.lift_client = self.create_client(SetBool, "/driver/lift")
        self.cancel_client = self.create_client(Trigger, "/driver/cancel")
        self.create_timer(params.decision_period_s, self._tick)
        # what a node started by hand cannot keep across its own restart: copies of the others' state
        self._keeper = Keeper(self, KEPT_FOR_OTHERS)
        self.create_publisher(String, "/executive/library", LATCHED).publish(String(data=params.library))
        self._apply([PublishState(self.core.state_doc())])
        self.get_logger().info(
            f"executive: scenario {scen.name}, library {params.library or '(none: straight to the goals)'}")

    def _from_graph(self, params: ExecutiveParams, context: Context | None) -> ExecutiveParams:
        """Started by hand (docs/restart.md): the scenario and seed not given are the simulator's, the
        library not given is the one the explorer keeps for the executive (its last library)."""
        given = self._parameter_overrides
        wanted = [n for n in ("scenario", "seed") if n not in given]
        facts = learn("executive", {SIM_NODE: wanted} if wanted else {},
                      {} if "library" in given else {KEPT_LIBRARY: String}, "explorer", context)
        # a seed of 0 is a seed (the simulator's default); an empty scenario is none
        changes: dict[str, Any] = {n: facts.param(SIM_NODE, n) for n in wanted
                                   if facts.param(SIM_NODE, n) not in (None, "")}
        kept = facts.messages.get(KEPT_LIBRARY)
        if kept is not None and kept.data:
            changes["library"] = str(kept.data)
        if changes:
            self.get_logger().info("from the graph: " + ", ".join(f"{k} {v}" for k, v in sorted(changes.items())))
        return replace(params, **changes)

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def warn(self, kind: str, text: str) -> None:
        """A rejected message: at most one warning per kind every WARN_PERIOD_S."""
        t = self.now()
        if t - self._warned.get(kind, -math.inf) >= WARN_PERIOD_S or self._warned.get(kind, 0.0) > t:
            self._warned[kind] = t
            self.get_logger().warning(text)

    # --- inputs -----------------------------------------------------------------------------------
    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            grid = map_from_msg(msg)
            if grid.origin != (0.0, 0.0):
                raise InputError("map origin must be the map frame's origin (the field's lower-left corner)", "map")
        except InputError as exc:
            self.warn("map", f"map rejected: {exc}")
            return
        spec = GridSpec(grid.width, grid.height, grid.cell)
        self._apply(self.core.on_map(spec, grid.occupied, self.now()))

    def _on_candidates(self, msg: PoseArray) -> None:
        try:
            self.core.on_candidates(np.array([planar_pose(p) for p in msg.poses], dtype=np.float64).reshape(-1, 3))
        except InputError as exc:
            self.warn("candidates", f"/perception/candidates rejected: {exc}")

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            pose = np.array(planar_pose(msg.pose), dtype=np.float64)
        except InputError as exc:
            self.warn("pose", f"robot pose rejected: {exc}")
            return
        self._apply(self.core.on_pose(pose, stamp_sec(msg.header.stamp), self.now()))

    def _on_objects(self, msg: MarkerArray) -> None:
        markers, problems = objects_from_msg(msg)
        try:
            if problems:  # all or nothing: a partial set would look like objects that vanished
                raise InputError(problems[0], "objects")
            objects = [recognized_object(m.id, m.pose, m.info) for m in markers]
        except InputError as exc:
            self.warn("objects", f"/objects rejected: {exc}")
            return
        self._apply(self.core.on_objects(objects, self.now()))

    def _on_exploration(self, msg: String) -> None:
        try:
            state, coverage = parse_exploration_state(msg.data)
        except ProtocolError as exc:
            self.warn("exploration", f"/exploration/state rejected: {exc}")
            return
        self._apply(self.core.on_exploration(state, coverage, self.now()))

    def _on_status(self, msg: String) -> None:
        try:
            status = driver_status_from_msg(msg)
        except InputError as exc:
            self.warn("status", f"driver status rejected: {exc}")
            return
        if status.goal_ns is not None:
            self._apply(self.core.on_status(goal_key(status.goal_ns), status.state.value, status.message,
                                            self.now()))

    def _tick(self) -> None:
        if not self.context.ok():
            return  # shutting down (Ctrl-C): nothing may be published any more
        links = DriverLinks(goal_subscribed=self.pub_goal.get_subscription_count() > 0,
                            lift_ready=self.lift_client.service_is_ready(),
                            cancel_ready=self.cancel_client.service_is_ready())
        self._apply(self.core.tick(self.now(), links))

    # --- outputs ----------------------------------------------------------------------------------
    def _apply(self, commands: list[Command]) -> None:
        for c in commands:
            if isinstance(c, SendGoal):
                self.pub_goal.publish(pose_stamped(float(c.pose[0]), float(c.pose[1]), float(c.pose[2]), c.stamp_ns))
            elif isinstance(c, RequestLift):
                future = self.lift_client.call_async(SetBool.Request(data=c.up))
                future.add_done_callback(lambda f, rid=c.request_id: self._lift_answered(rid, f))
            elif isinstance(c, RequestCancel):
                future = self.cancel_client.call_async(Trigger.Request())
                future.add_done_callback(lambda _f, rid=c.request_id: self._cancel_answered(rid))
            elif isinstance(c, Event):
                self.pub_events.publish(_json(c.data))
            elif isinstance(c, Log) and c.level is LogLevel.INFO:  # one call site per severity (rclpy)
                self.get_logger().info(c.text)
            elif isinstance(c, Log):
                self.get_logger().warning(c.text)
            elif isinstance(c, Markers):
                self._publish_markers(c)
            elif isinstance(c, PublishState):
                self.pub_state.publish(_json(c.doc))
            elif isinstance(c, SaveLibrary):
                self._save_library(c.series)

    def _save_library(self, series: int) -> None:
        """Write the grown library to its file (atomically: a reader sees the old or the new file)."""
        if self.core.library is None or not self.library_path:
            return
        try:
            size = self.core.library.save(Path(self.library_path))
        except OSError as exc:
            self.get_logger().warning(f"library {self.library_path}: not written ({exc})")
            return
        self.get_logger().info(f"library {self.library_path}: {series} series, {size / 1e6:.1f} MB")

    def _lift_answered(self, request_id: int, future: Any) -> None:
        if not self.context.ok():
            return
        res = future.result()
        success = None if res is None else bool(res.success)
        self._apply(self.core.on_lift_result(request_id, success, "" if res is None else str(res.message), self.now()))

    def _cancel_answered(self, request_id: int) -> None:
        if self.context.ok():
            self._apply(self.core.on_cancel_done(request_id, self.now()))

    def _publish_markers(self, m: Markers) -> None:
        """The series still to go as object outlines (LINE_STRIP), and the decision as text."""
        stamp = self.get_clock().now().to_msg()
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id, clear.header.stamp = "map", stamp
        markers = [clear]
        for o in m.outlines:
            width = 0.03 if o.current else 0.01
            line = marker(o.ns, o.mid, Marker.LINE_STRIP, pose_msg(0.0, 0.0, 0.0), (width, 0.0, 0.0),
                          CURRENT if o.current else REST, "map", stamp)
            corners = rect_corners(o.pose, np.array(o.size))
            line.points = [Point(x=float(c[0]), y=float(c[1]), z=0.02) for c in [*corners, corners[0]]]
            markers.append(line)
        at = pose_msg(m.text_xy[0], m.text_xy[1], 0.0, 0.5)
        markers.append(marker("executive_text", 0, Marker.TEXT_VIEW_FACING, at, (0.0, 0.0, 0.12), TEXT, "map", stamp,
                              m.text))
        self.pub_markers.publish(MarkerArray(markers=markers))


def main(args: list[str] | None = None) -> int:
    return run_node(ExecutiveNode, args, "executive")
