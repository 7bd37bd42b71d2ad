"""The exploration node `explorer`: covers the field with a tour of grid points, through the driver.

A thin rclpy shell around `subgoal_planner.exploration.mission.Explorer` (all decisions are
there, testable without ROS): messages in -> mission events, a timer on the node's clock
(simulated time with use_sim_time) -> `tick` -> /goal_pose, and the latched outputs.

Topics (docs/interfaces.md):
  in   /map (OccupancyGrid, latched), /robot_pose (PoseStamped, reliable),
       /driver/status (String JSON, latched), /perception/candidates (PoseArray, reliable),
       /objects (MarkerArray, latched), /executive/state (String JSON, latched)
  out  /goal_pose (PoseStamped, reliable), only while the executive is "idle"/"done" or silent;
       /exploration/state (String JSON, latched), /exploration/events (String JSON, reliable,
       transient local, depth 100: the milestones `exploration_started`, `returning`, `returned`),
       /exploration/coverage (OccupancyGrid, latched:
       0 sensed, 100 free and not yet sensed, -1 occupied), /exploration/path (Path, latched:
       the tour's waypoints, start first and last)

Start pose: the parameter `start_pose` [x, y, theta] (map frame) if set, else the state file's,
else the one the executive keeps (`/exploration/start_pose`, latched, published once known), else
the first /robot_pose received. The tour is planned from it and the robot returns to it at the end.
A restarted explorer takes the sensed cells back the same way (`explorer_restart`, docs/restart.md).
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.node import Node
from std_msgs.msg import String
from subgoal_common.protocol import MilestoneTracker, parse_executive_state
from subgoal_common.scenario import ScenarioError, load_scenario
from subgoal_common.statefile import StateError, read_state, write_state
from subgoal_ros import conversions as conv
from subgoal_ros.errors import InputError
from subgoal_ros.graph import SIM_NODE, Keeper, learn
from subgoal_ros.node import run_node
from subgoal_ros.params import declare_params
from subgoal_ros.qos import EVENTS, LATCHED, RELIABLE
from visualization_msgs.msg import MarkerArray

from ..exploration.approach import Candidate
from ..exploration.grid import KnownObject
from ..exploration.mission import Explorer, GoalCommand
from ..exploration.params import SPECS, NodeConfig, validate
from . import explorer_restart

WARN_PERIOD_NS = 5_000_000_000  # one warning per kind per 5 s (ROS time)
STATE_PERIOD_WALL_S = 1.0  # the restart state (state_file) is written at most this often, when it changed


def objects_from_markers(msg: MarkerArray) -> list[KnownObject]:
    """The recognized set (the CUBEs of /objects, per qr_perception); malformed ones are skipped."""
    objects, _problems = conv.objects_from_msg(msg)
    return [KnownObject(o.id, o.pose, o.size) for o in objects]


class ExplorerNode(Node):
    """Parameters, subscriptions and publications around the mission."""

    def __init__(self) -> None:
        super().__init__("explorer")
        self.cfg: NodeConfig = self._load_parameters()
        state = self._file_state()
        # started by hand (docs/restart.md): the robot radius with the simulator's scenario, the start
        # pose and the coverage from the copies the executive keeps
        facts = learn("explorer", {} if "robot_radius" in self._parameter_overrides else {SIM_NODE: ["scenario"]},
                      {} if self.cfg.state_file else explorer_restart.GRAPH_TOPICS, explorer_restart.KEEPER)
        self._radius_from(facts.param(SIM_NODE, "scenario"))
        self.mission = Explorer(self.cfg.mission, self.cfg.start_pose, log=self.get_logger().info)
        self._saved_state = ""
        self._saved_wall = -math.inf
        try:
            if not self.cfg.state_file:
                state = explorer_restart.state_from_graph(facts, self.cfg.map_frame, self.cfg.start_pose is None)
            if state is not None:
                self.mission.restore(state)
        except StateError as exc:
            self.get_logger().warning(f"starting the tour afresh: {exc}")
        self._start_sent: tuple[float, float, float] | None = None
        self.start_pub = self.create_publisher(PoseStamped, explorer_restart.START_TOPIC, LATCHED)
        self._keeper = Keeper(self, explorer_restart.KEPT_FOR_EXECUTIVE)
        self._warned: dict[str, int] = {}
        self._published_state = ""
        self._coverage_version = -1
        self._coverage_ns = -(1 << 62)
        self._path_points = -1
        self._last_now = 0
        self.goal_pub = self.create_publisher(PoseStamped, "/goal_pose", RELIABLE)
        self.state_pub = self.create_publisher(String, "/exploration/state", LATCHED)
        self.events_pub = self.create_publisher(String, "/exploration/events", EVENTS)
        self._milestones = MilestoneTracker()
        self.coverage_pub = self.create_publisher(OccupancyGrid, "/exploration/coverage", LATCHED)
        self.path_pub = self.create_publisher(Path, "/exploration/path", LATCHED)
        self.create_subscription(OccupancyGrid, "/map", self._guard("map", self.on_map), LATCHED)
        self.create_subscription(PoseStamped, "/robot_pose", self._guard("pose", self.on_pose), RELIABLE)
        self.create_subscription(String, "/driver/status", self._guard("status", self.on_status), LATCHED)
        self.create_subscription(PoseArray, "/perception/candidates", self._guard("candidates", self.on_candidates),
                                 RELIABLE)
        self.create_subscription(MarkerArray, "/objects", self._guard("objects", self.on_objects), LATCHED)
        self.create_subscription(String, "/executive/state", self._guard("executive", self.on_executive), LATCHED)
        self.create_timer(1.0 / self.cfg.tick_rate_hz, self._guard("timer", self.on_timer))
        self._publish_state()
        self._publish_start()
        start = "first /robot_pose" if self.cfg.start_pose is None else str(list(self.cfg.start_pose))
        self.get_logger().info(f"explorer up: sensing radius {self.cfg.mission.sensing_radius} m, start {start}")

    # ------------------------------------------------------------------ set-up
    def _load_parameters(self) -> NodeConfig:
        return validate(declare_params(self, SPECS))

    def _file_state(self) -> dict[str, Any] | None:
        """The tour a killed explorer left in `state_file` (None: none given, none there, unusable)."""
        try:
            return read_state(self.cfg.state_file, "explorer") if self.cfg.state_file else None
        except StateError as exc:
            self.get_logger().warning(f"state file not used: {exc}")
            return None

    def _radius_from(self, scenario: object) -> None:
        """The robot radius of the simulator's scenario (when the parameter was not given)."""
        if not scenario:
            return
        try:
            radius = load_scenario(str(scenario)).robot_radius
        except ScenarioError as exc:
            self.get_logger().warning(f"the simulator's scenario is not usable here, robot radius stays: {exc}")
            return
        self.cfg = replace(self.cfg, mission=replace(self.cfg.mission, robot_radius=float(radius)))
        self.get_logger().info(f"robot radius {radius:g} m (the simulator's scenario {scenario})")

    def _now(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _warn(self, kind: str, text: str) -> None:
        now = self._now()
        last = self._warned.get(kind)
        if last is None or now - last >= WARN_PERIOD_NS or now < last:
            self._warned[kind] = now
            self.get_logger().warning(text)

    def _guard(self, name: str, fn: Callable[..., None]) -> Callable[..., None]:
        """Nothing a callback raises reaches the executor: bad input is warned about (throttled)."""

        def run(*args: Any) -> None:
            try:
                fn(*args)
            except (InputError, ValueError) as exc:
                self._warn(name, f"ignored bad {name} input: {exc}")
            except Exception as exc:
                self._warn(f"internal_{name}", f"internal error in {name}: {type(exc).__name__}: {exc}")

        return run

    def _frame_ok(self, frame: str, topic: str) -> bool:
        if frame not in (self.cfg.map_frame, ""):
            self._warn(f"frame{topic}", f"{topic} in frame {frame!r}, expected {self.cfg.map_frame!r}: ignored")
            return False
        return True

    # ------------------------------------------------------------------ inputs
    def on_map(self, msg: OccupancyGrid) -> None:
        if self._frame_ok(msg.header.frame_id, "/map"):
            self.mission.set_map(conv.map_from_msg(msg))

    def on_pose(self, msg: PoseStamped) -> None:
        if not self._frame_ok(msg.header.frame_id, "/robot_pose"):
            return
        p, q = msg.pose.position, msg.pose.orientation
        vals = (p.x, p.y, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in vals) or abs(math.sqrt(q.x**2 + q.y**2 + q.z**2 + q.w**2) - 1) > 0.1:
            raise ValueError("/robot_pose not finite or quaternion not normalised")
        self.mission.on_pose(float(p.x), float(p.y), conv.yaw_of(q), self._now())

    def on_status(self, msg: String) -> None:
        self.mission.on_driver_status(conv.driver_status_from_msg(msg), self._now())

    def on_candidates(self, msg: PoseArray) -> None:
        if not self._frame_ok(msg.header.frame_id, "/perception/candidates"):
            return
        cands = [Candidate(float(p.position.x), float(p.position.y), conv.yaw_of(p.orientation)) for p in msg.poses
                 if math.isfinite(p.position.x) and math.isfinite(p.position.y)]
        self.mission.on_candidates(cands)

    def on_objects(self, msg: MarkerArray) -> None:
        self.mission.on_objects(objects_from_markers(msg), self._now())

    def on_executive(self, msg: String) -> None:
        self.mission.on_executive(parse_executive_state(msg.data))

    # ------------------------------------------------------------------ the clock
    def on_timer(self) -> None:
        now = self._now()
        if now + 1_000_000_000 < self._last_now:
            self.get_logger().warning("the clock jumped back: restarting timers of the goal in flight")
            self.mission.clock_jumped()
        self._last_now = now
        cmd = self.mission.tick(now)
        if cmd is not None:
            self._publish_goal(cmd)
        self._publish_state()
        self._publish_start()
        self._publish_coverage(now)
        self._publish_path()
        self._save_state()

    def _save_state(self) -> None:
        """The tour's progress to `state_file` when it changed (a restart goes on from there)."""
        if not self.cfg.state_file or time.monotonic() - self._saved_wall < STATE_PERIOD_WALL_S:
            return
        self._saved_wall = time.monotonic()
        snap = self.mission.snapshot()
        text = json.dumps(snap)
        if text != self._saved_state:
            write_state(self.cfg.state_file, "explorer", snap)
            self._saved_state = text

    # ------------------------------------------------------------------ outputs
    def _publish_goal(self, cmd: GoalCommand) -> None:
        x, y, th = cmd.pose
        msg = conv.pose_stamped(x, y, th, cmd.stamp_ns, self.cfg.map_frame)
        self.goal_pub.publish(msg)
        self.get_logger().info(f"goal {cmd.kind.value} ({x:.2f}, {y:.2f}, {th:.2f})")

    def _publish_state(self) -> None:
        state = self.mission.state_dict()
        text = json.dumps(state)
        if text != self._published_state:
            self._published_state = text
            # stamped with the (sim) time of the change, so a bag's timeline needs no receive times
            t = round(self.get_clock().now().nanoseconds * 1e-9, 3)
            self.state_pub.publish(String(data=json.dumps({**state, "t": t})))
            for milestone in self._milestones.update(str(state["state"])):
                event = {"t": t, "type": milestone.value, "coverage": state["coverage"]}
                self.events_pub.publish(String(data=json.dumps(event)))

    def _publish_start(self) -> None:
        """The mission's start pose, latched, once known (the executive keeps it for a restart)."""
        start = self.mission.start
        if start is not None and start != self._start_sent:
            self._start_sent = start
            self.start_pub.publish(explorer_restart.start_msg(start, self.cfg.map_frame, self._now()))

    def _publish_coverage(self, now: int) -> None:
        cov = self.mission.coverage
        if cov is None or cov.version == self._coverage_version:
            return
        if now - self._coverage_ns < self.cfg.coverage_period_s * 1e9 and now >= self._coverage_ns:
            return
        self._coverage_version, self._coverage_ns = cov.version, now
        g = cov.grid
        msg = conv.grid_msg(cov.as_occupancy(), g.cell, int(self.get_clock().now().nanoseconds), g.origin,
                            self.cfg.map_frame)
        self.coverage_pub.publish(msg)

    def _publish_path(self) -> None:
        m = self.mission
        if m.start is None or len(m.points) == self._path_points or m.plan is None:
            return
        self._path_points = len(m.points)
        msg = Path()
        msg.header.frame_id = self.cfg.map_frame
        msg.header.stamp = self.get_clock().now().to_msg()
        for x, y, th in [m.start, *[p.point.pose for p in m.points], m.start]:
            ps = PoseStamped(header=msg.header)
            conv.set_pose(ps.pose, x, y, th)
            msg.poses.append(ps)
        self.path_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    """Start the explorer; exit code 2 with one error line on a bad parameter."""
    return run_node(ExplorerNode, args, "explorer")
