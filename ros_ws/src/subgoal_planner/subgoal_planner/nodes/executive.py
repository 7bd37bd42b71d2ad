"""The subgoal executive node: ROS around `executive.Executive`, the ROS-free task machine.

It subscribes to /map, /objects, /robot_pose, /driver/status and /perception/candidates, hands
their contents to the machine, ticks it every decision period, and turns the commands it returns
into /goal_pose goals, /driver/lift and /driver/cancel calls, /executive/events, /executive/state
and /executive/markers. The explorer drives only while the state is "idle".

Restart: a new node rebuilds everything from the transient-local `/objects` and `/map` and the
current `/robot_pose`; if the robot may be carrying an object it first lowers it in place.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, String
from std_srvs.srv import SetBool, Trigger
from subgoal_common.scenario import ScenarioError, load_scenario
from visualization_msgs.msg import MarkerArray

from ..core.library import LibraryError, load_library
from ..executive import (
    DEFAULTS,
    PARAM_DOCS,
    RANGES,
    Command,
    DriverLinks,
    Event,
    Executive,
    ExecutiveError,
    ExecutiveParams,
    Log,
    LogLevel,
    Markers,
    PublishState,
    RequestCancel,
    RequestLift,
    SendGoal,
    params_from,
)
from .conversions import (
    ConversionError,
    candidates_from_posearray,
    delete_all,
    grid_from_map,
    json_msg,
    marker_array,
    objects_from_markers,
    outline_marker,
    pose_from_msg,
    pose_stamped,
    text_marker,
)

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
EVENTS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
WARN_PERIOD_S = 5.0
CURRENT = ColorRGBA(r=1.0, g=0.6, b=0.0, a=1.0)  # the current intermediate goal
REST = ColorRGBA(r=0.5, g=0.5, b=1.0, a=0.5)  # the rest of the series


def read_params(node: Node) -> ExecutiveParams:
    """Declare every parameter (described, with its range) and validate the values given."""
    for name, default in DEFAULTS.items():
        desc = ParameterDescriptor(description=PARAM_DOCS[name], dynamic_typing=isinstance(default, float))
        lo_hi = RANGES.get(name)
        if lo_hi is not None and isinstance(default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo_hi[0]), to_value=1e9)]
        elif lo_hi is not None and isinstance(default, int) and not isinstance(default, bool):
            desc.integer_range = [IntegerRange(from_value=int(lo_hi[0]), to_value=2**31 - 1, step=1)]
        node.declare_parameter(name, default, desc)
    return params_from({name: node.get_parameter(name).value for name in DEFAULTS})


class ExecutiveNode(Node):
    """Turns recognized objects into driver commands, following the subgoal library."""

    def __init__(self) -> None:
        super().__init__("executive")
        if not self.has_parameter("use_sim_time"):
            self.declare_parameter("use_sim_time", False)
        params = read_params(self)
        scen = load_scenario(params.scenario)
        library = load_library(Path(params.library), scen) if params.library else None
        self.core = Executive(params, scen, library)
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
        self.lift_client = self.create_client(SetBool, "/driver/lift")
        self.cancel_client = self.create_client(Trigger, "/driver/cancel")
        self.create_timer(params.decision_period_s, self._tick)
        self._apply([PublishState(self.core.state_doc())])
        self.get_logger().info(
            f"executive: scenario {scen.name}, library {params.library or '(none: straight to the goals)'}")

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
            grid, occupied = grid_from_map(msg)
        except ConversionError as exc:
            self.warn("map", f"map rejected: {exc}")
            return
        self._apply(self.core.on_map(grid, occupied, self.now()))

    def _on_candidates(self, msg: PoseArray) -> None:
        try:
            self.core.on_candidates(candidates_from_posearray(msg))
        except ConversionError as exc:
            self.warn("candidates", f"/perception/candidates rejected: {exc}")

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            pose = pose_from_msg(msg.pose)
        except ConversionError as exc:
            self.warn("pose", f"robot pose rejected: {exc}")
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self._apply(self.core.on_pose(pose, stamp, self.now()))

    def _on_objects(self, msg: MarkerArray) -> None:
        try:
            objects = objects_from_markers(msg)
        except ConversionError as exc:
            self.warn("objects", f"/objects rejected: {exc}")
            return
        self._apply(self.core.on_objects(objects, self.now()))

    def _on_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
            goal, state, message = str(status["goal"]), str(status["state"]), str(status.get("message", ""))
        except (ValueError, KeyError, TypeError):
            self.warn("status", "driver status rejected: not the documented JSON")
            return
        self._apply(self.core.on_status(goal, state, message, self.now()))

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
                stamp = Time(sec=c.stamp_ns // 1_000_000_000, nanosec=c.stamp_ns % 1_000_000_000)
                self.pub_goal.publish(pose_stamped(c.pose, stamp))
            elif isinstance(c, RequestLift):
                future = self.lift_client.call_async(SetBool.Request(data=c.up))
                future.add_done_callback(lambda f, rid=c.request_id: self._lift_answered(rid, f))
            elif isinstance(c, RequestCancel):
                future = self.cancel_client.call_async(Trigger.Request())
                future.add_done_callback(lambda _f, rid=c.request_id: self._cancel_answered(rid))
            elif isinstance(c, Event):
                self.pub_events.publish(json_msg(c.data))
            elif isinstance(c, Log):
                (self.get_logger().info if c.level is LogLevel.INFO else self.get_logger().warning)(c.text)
            elif isinstance(c, Markers):
                self._publish_markers(c)
            elif isinstance(c, PublishState):
                self.pub_state.publish(json_msg(c.doc))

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
        stamp = self.get_clock().now().to_msg()
        markers = [delete_all(stamp)]
        for o in m.outlines:
            markers.append(outline_marker(o.ns, o.mid, o.pose, o.size, stamp, CURRENT if o.current else REST,
                                          0.03 if o.current else 0.01))
        markers.append(text_marker("executive_text", 0, m.text, m.text_xy[0], m.text_xy[1], stamp))
        self.pub_markers.publish(marker_array(markers))


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node: ExecutiveNode | None = None
    try:
        node = ExecutiveNode()
        rclpy.spin(node)
    except (ExecutiveError, ScenarioError, LibraryError) as exc:
        print(f"executive: error: {exc}", file=sys.stderr)
        return 2
    except ParameterException as exc:  # a value of the wrong type or outside its declared range
        print(f"executive: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
