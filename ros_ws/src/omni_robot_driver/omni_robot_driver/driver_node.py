"""The driver node `driver`: goal poses in, a collision-free path followed on /cmd_vel, lift pass-through,
and the robot's pose localised against the map.

Topics and services (docs/interfaces.md):
- in: `/goal_pose` PoseStamped (map, reliable), `/odom` Odometry (sensor), `/scan` LaserScan (sensor),
  `/map` OccupancyGrid (latched), `/objects` MarkerArray (latched, from perception);
- out: `/cmd_vel` TwistStamped (base_link, reliable, `control_rate` Hz sim time while a goal is
  active, then a few zero commands), `/driver/status` String JSON (latched), `/driver/path` Path
  (latched), `/robot_pose` PoseStamped (map, reliable, on odometry messages at most `pose_rate` Hz
  sim, stamped with the odometry's stamp);
- services: `/driver/cancel` Trigger, `/driver/lift` SetBool (passed to the simulator's `/lift`
  without blocking the executor; the answer is the simulator's);
- restart state: `/driver/map_odom` TransformStamped and `/driver/goal` Path (latched, kept by the
  executive), read back by a restarted driver with the simulator's `scenario` (`restart`).

The behaviour lives in `omni_robot_driver.core.DriverCore` (no ROS); this node converts messages
(`driver_conversions`) and runs timers: the control tick on the node clock (sim time by default:
`use_sim_time` defaults to true here), and a steady-clock housekeeping timer that builds the
planner's World in a worker thread whenever the map or the known object set changes.
Parameters: `omni_robot_driver.params.SPECS`; a bad value ends the node at start-up with one
error line and exit code 2.
"""

from __future__ import annotations

import time
from concurrent.futures import Future as ThreadFuture
from concurrent.futures import ThreadPoolExecutor

from geometry_msgs.msg import PoseStamped, TransformStamped, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String
from std_srvs.srv import Trigger
from subgoal_common.scenario import ScenarioError, load_scenario
from subgoal_common.statefile import StateError
from subgoal_common.world import World
from subgoal_ros.errors import InputError
from subgoal_ros.node import run_node
from subgoal_ros.params import RuntimeParams, declare_params
from subgoal_ros.qos import LATCHED, RELIABLE, SENSOR
from visualization_msgs.msg import MarkerArray

from . import conversions as conv
from . import restart as restart_state
from .core import CoreConfig, DriverCore, Output, WorldRequest
from .goals import GoalState, stamp_text
from .lift_relay import LiftRelay
from .localization import ScanOutcome, ScanUpdate
from .params import SPECS, DriverParams, parse_params
from .planning import build_world
from .rates import StampRate
from .retune import retune

HOUSEKEEPING_PERIOD = 0.05  # s wall
REPORT_PERIOD_WALL = 10.0  # s between localisation summary lines
STATE_PERIOD_WALL = 0.5  # s between checks whether the restart state (state_file) changed


class DriverNode(Node):
    """Thin ROS shell around DriverCore (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("driver")
        # use_sim_time defaults to true for this node (the simulator publishes /clock); -p wins
        if "use_sim_time" not in self._parameter_overrides:
            self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        self.params = self._read_params()
        # a restart: the state file, else the graph; the scenario from the simulator unless given
        scenario_name, restart, origin = restart_state.initial_state(
            self.params, "scenario" in self._parameter_overrides, self.get_logger())
        try:
            scenario = load_scenario(scenario_name)
        except ScenarioError as exc:
            raise InputError(f"parameter scenario: {exc}", "parameter") from None
        radius = self.params.robot_radius or scenario.robot_radius
        start = self.params.initial_pose or scenario.robot_start
        if restart is not None:
            start = DriverCore.restarted_pose(restart)  # validated by read_file_state / state_from_graph
            self.get_logger().info(f"restarting {origin}: map->odom ({start[0]:.3f}, {start[1]:.3f}, "
                                   f"{start[2]:.3f})")
        self.core = DriverCore(CoreConfig.from_params(self.params, radius, start))
        self._runtime = RuntimeParams(self, SPECS, self._declared, parse_params, self._retune)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._warned: dict[str, float] = {}
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="driver_world")
        self._build: tuple[WorldRequest, ThreadFuture[World]] | None = None
        self._failed_key: tuple[object, ...] | None = None
        self._report_wall = time.monotonic()
        self._state_wall = time.monotonic()
        self._pose_rate = StampRate(self.params.pose_rate)

        self._pub_cmd = self.create_publisher(TwistStamped, "/cmd_vel", RELIABLE)
        self._pub_status = self.create_publisher(String, "/driver/status", LATCHED)
        self._pub_path = self.create_publisher(Path, "/driver/path", LATCHED)
        self._pub_pose = self.create_publisher(PoseStamped, "/robot_pose", RELIABLE)
        self._state = restart_state.StateOutputs(
            self.params.state_file, self.create_publisher(TransformStamped, restart_state.MAP_ODOM_TOPIC, LATCHED),
            self.create_publisher(Path, restart_state.GOAL_TOPIC, LATCHED))
        self.create_subscription(Odometry, "/odom", self._on_odom, SENSOR)
        self.create_subscription(LaserScan, "/scan", self._on_scan, SENSOR)
        self.create_subscription(OccupancyGrid, "/map", self._on_map, LATCHED)
        self.create_subscription(MarkerArray, "/objects", self._on_objects, LATCHED)
        self.create_subscription(PoseStamped, "/goal_pose", self._on_goal, RELIABLE)
        self.create_service(Trigger, "/driver/cancel", self._on_cancel)
        self._lift = LiftRelay(self, self.core, lambda: self.params.lift_timeout, self._save_state)
        self.create_timer(1.0 / self.params.control_rate, self._on_tick)
        self.create_timer(HOUSEKEEPING_PERIOD, self._housekeeping, clock=self._steady)
        if restart is not None:
            try:
                self._emit(self.core.restore(restart, self._now_ns()))
            except StateError as exc:
                self.get_logger().warning(f"restart state only partly used: {exc}")
        self.get_logger().info(
            f"robot radius {radius:g} m, initial pose ({start[0]:g}, {start[1]:g}, {start[2]:g}), control "
            f"{self.params.control_rate:g} Hz, use_sim_time {self.get_parameter('use_sim_time').value}")

    # ------------------------------------------------------------------ set-up
    def _read_params(self) -> DriverParams:
        if not isinstance(self.get_parameter("use_sim_time").value, bool):
            raise InputError("parameter use_sim_time: must be a boolean", "parameter")
        self._declared = declare_params(self, SPECS)
        return parse_params(self._declared)

    def _retune(self, params: DriverParams, changed: frozenset[str]) -> None:
        """A run-time parameter change (RuntimeParams): the core's settings rebuilt from the new values."""
        self.params = params
        retune(self.core, params)

    def _save_state(self) -> None:
        """The restart state out (state file, /driver/map_odom, /driver/goal) where it changed."""
        self._state.update(self.core, self._now_ns())

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _warn(self, kind: str, text: str) -> None:
        """At most one warning per kind every `warn_throttle` seconds (wall)."""
        now = time.monotonic()
        if now - self._warned.get(kind, -1e18) >= self.params.warn_throttle:
            self._warned[kind] = now
            self.get_logger().warning(text)

    # ------------------------------------------------------------------ outputs
    def _emit(self, out: Output) -> None:
        now = self._now_ns()
        if out.statuses:  # a goal started or ended: on disk before its commander hears of it
            self._save_state()
        if out.cmd is not None:
            self._pub_cmd.publish(conv.twist_msg(out.cmd, now))
        if out.path is not None:
            self._pub_path.publish(conv.path_msg(out.path, now))
        for status in out.statuses:
            self._pub_status.publish(conv.status_msg(status))
            text = f"goal {status.goal}: {status.state.value}: {status.message}"
            if status.state in (GoalState.BLOCKED, GoalState.REFUSED):
                self.get_logger().warning(text)
            elif status.state is not GoalState.ACTIVE or status.message.startswith(("following", "waiting")):
                self.get_logger().info(text)
        for line in out.log:
            self.get_logger().info(line)
        for kind, text in out.warnings:
            self._warn(kind, text)

    # ------------------------------------------------------------------ inputs
    def _on_odom(self, msg: Odometry) -> None:
        try:
            stamp, odom, twist = conv.odom_from_msg(msg)
        except InputError as exc:
            self._warn(exc.kind, str(exc))
            return
        pose, update = self.core.on_odom(stamp, odom, twist)
        if pose is not None and self._pose_rate.due(stamp):
            self._pub_pose.publish(conv.pose_msg(pose, stamp))
        if update is not None:
            self._check_scan(update)

    def _on_scan(self, msg: LaserScan) -> None:
        try:
            parsed = conv.scan_from_msg(msg)
        except InputError as exc:
            self._warn(exc.kind, str(exc))
            return
        self._check_scan(self.core.on_scan(*parsed))

    def _check_scan(self, update: ScanUpdate) -> None:
        if update.outcome is ScanOutcome.ODOMETRY_ONLY and update.match is not None:
            m = update.match
            self._warn("scan_refused", f"scan match refused ({m.status.value}, {m.inliers} inliers): odometry only")
        elif update.outcome is ScanOutcome.STALE and self.core.last_scan is not None:  # not at start-up
            self._warn("scan_stale", "scan without odometry at its stamp dropped")

    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            grid = conv.map_from_msg(msg)
        except InputError as exc:
            self._warn(exc.kind, str(exc))
            return
        self.core.set_map(grid)
        self.get_logger().info(f"map {grid.nx}x{grid.ny} cells of {grid.cell:g} m at {grid.origin}")

    def _on_objects(self, msg: MarkerArray) -> None:
        objects, problems = conv.objects_from_msg(msg)
        for text in problems:
            self._warn("objects", f"/objects: {text}")
        self.core.on_objects(objects, self._now_ns())

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            goal = conv.goal_from_msg(msg)
        except InputError as exc:
            self._warn(exc.kind, str(exc))
            stamp = stamp_text(msg.header.stamp.sec, msg.header.stamp.nanosec)
            self._emit(self.core.refuse(stamp, str(exc)))
            return
        self._emit(self.core.on_goal(goal, self._now_ns()))

    def _on_cancel(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        ok, text, out = self.core.cancel(self._now_ns())
        self._emit(out)
        response.success, response.message = ok, text
        return response

    # ------------------------------------------------------------------ timers
    def _on_tick(self) -> None:
        self._emit(self.core.tick(self._now_ns()))

    def _housekeeping(self) -> None:
        """Build the planner's World off the executor thread; install it when done."""
        if self._build is not None and self._build[1].done():
            request, future = self._build
            self._build = None
            try:
                world = future.result()
            except Exception as exc:  # a bad map or object set must not end the node
                self._failed_key = request.key
                self.get_logger().error(f"planner World could not be built: {exc}")
            else:
                self._emit(self.core.set_world(request, world))
        if self._build is None:
            wanted = self.core.world_request()
            if wanted is not None and wanted.key != self._failed_key:
                self._build = (wanted, self._pool.submit(build_world, wanted.grid, wanted.robot_radius,
                                                         wanted.objects))
        now = time.monotonic()
        if now - self._state_wall >= STATE_PERIOD_WALL:
            self._state_wall = now
            self._save_state()
        if now - self._report_wall > REPORT_PERIOD_WALL and self.core.localizer is not None:
            self._report_wall = now
            loc = self.core.localizer
            last = self.core.last_scan
            extra = ""
            if last is not None and last.match is not None:
                extra = f", last: {last.match.inliers} inliers, rms {last.match.rms * 1000:.1f} mm"
            pose = self.core.pose()
            where = "" if pose is None else f", pose ({pose[0]:.3f}, {pose[1]:.3f}, {pose[2]:.3f})"
            self.get_logger().info(f"localisation: {loc.scans_used} scans matched, {loc.scans_refused} refused"
                                   f"{extra}{where}")

    def destroy_node(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()  # type: ignore[no-untyped-call]  # rclpy leaves Node.destroy_node unannotated


def main(args: list[str] | None = None) -> int:
    """Start the driver; exit code 2 (one error line) on a bad parameter or scenario."""
    return run_node(DriverNode, args, "driver")
