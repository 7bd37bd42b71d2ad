"""The simulator node `sim`: steps a SimWorld in simulated time and speaks the docs/interfaces.md topics.

Time: the node is the clock source. It advances the world in fixed physics steps (`physics_dt`,
default 10 ms) and publishes `/clock` (`clock_rate`, default 20 Hz: every node on sim time wakes
for each one), so the rest of the graph runs with use_sim_time. Sensors are published when their
period has elapsed in sim time, stamped with the sim time of the measurement. `real_time_factor`
throttles: 0 runs as fast as the machine allows (the default; ~7-12x real time with the camera on
this 2-core machine), R > 0 keeps sim time at R x wall time when the machine can (it never bursts
to catch up a backlog). The loop is a steady-clock timer (`timing.py`: every 1 ms unthrottled,
every two physics steps' worth of wall time throttled) that runs up to `MAX_STEPS_PER_CALL`
physics steps per call and returns, so commands and service calls are handled at most 50 ms of
sim time late. A controller on /clock sees its commands arrive late in sim time by its own wall
latency times the factor: measured with a 20 Hz sim-time controller, ~45 ms at 5x and ~95 ms
at ~10x (max 250 ms), never near the 0.5 s watchdog; the status line logged every 10 s wall
reports these lags and the watchdog stops, so a run can be throttled when a controller lags.

The camera is rendered only while /camera/image_raw has a subscriber (rendering is the largest
cost), and an unchanged view reuses the previous, identical render. `/sim/odometer` (latched) is
sent only when its value changed.

Parameters: one per field of `config.SimConfig` (same name and default, any numeric type for a
float); invalid values end the node at start-up with one error line and exit code 2.
"""

from __future__ import annotations

import math
import time
from typing import Any

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool
from subgoal_common.scenario import ScenarioError, load_scenario
from subgoal_ros import conversions as rc
from subgoal_ros.errors import InputError
from subgoal_ros.node import run_node
from subgoal_ros.params import declare_params
from subgoal_ros.qos import LATCHED, RELIABLE, SENSOR
from visualization_msgs.msg import MarkerArray

from . import conversions as conv
from .config import SPECS, SimConfig
from .timing import MAX_BACKLOG_WALL, MAX_CALL_WALL, MAX_STEPS_PER_CALL, Every, loop_period
from .world import SimWorld

# ground truth for evaluation: a deep history so a recorder or evaluator that stalls briefly loses nothing
GROUND_TRUTH = QoSProfile(
    depth=200,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
OBJECTS_PERIOD_NS = 100_000_000  # ground-truth objects re-published at most at 10 Hz sim while moving
STATUS_PERIOD_WALL = 10.0  # s between status log lines
LAG_STAT_LIMIT_NS = 60_000_000_000  # stamps further than this from sim time are not sim-time stamps
WARN_PERIOD_WALL = 2.0  # s between two warnings about the same kind of bad input


class SimNode(Node):
    """Owns the SimWorld; publishes clock, sensors and ground truth; serves /lift; obeys /cmd_vel."""

    def __init__(self) -> None:
        super().__init__("sim")
        self.cfg = self._read_config()
        if self.get_parameter("use_sim_time").value:
            raise InputError("parameter use_sim_time = True: the simulator is the clock source, it cannot use /clock")
        try:
            scenario = load_scenario(self.cfg.scenario)
        except ScenarioError as exc:
            raise InputError(f"parameter scenario: {exc}") from None
        try:
            self.world = SimWorld(scenario, self.cfg)
        except ValueError as exc:  # e.g. a face too small for its QR label
            raise InputError(f"parameter scenario = {self.cfg.scenario!r}: {exc}") from None
        self._sizes = {o.id: o.size for o in scenario.objects}
        self._step_ns = round(self.cfg.physics_dt * 1e9)
        self._rejected = 0
        self._warned: dict[str, float] = {}
        self._lag_max_ns = self._lag_sum_ns = self._lag_count = 0
        self._make_interfaces()
        self._sched = {
            name: Every(getattr(self.cfg, f"{name}_rate"))
            for name in ("clock", "scan", "camera", "odom", "ground_truth")
        }
        self._objects_dirty = False
        self._objects_last_ns = 0
        self._wall_anchor = time.monotonic()
        self._sim_anchor_ns = 0
        self._status_wall = self._wall_anchor
        self._status_sim_ns = 0
        self._renders = 0
        self._publish_static()
        self._tick_publish()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(loop_period(self.cfg), self._loop, clock=steady)
        self.get_logger().info(
            f"scenario {scenario.name} ({scenario.source}), {len(scenario.objects)} objects, physics_dt "
            f"{self.cfg.physics_dt:g} s, real_time_factor {self.cfg.real_time_factor:g} (0 = unthrottled), "
            f"seed {self.cfg.seed}"
        )

    # ------------------------------------------------------------------ set-up
    def _read_config(self) -> SimConfig:
        """Declare one parameter per SimConfig field (config.SPECS) and build the validated config."""
        values: dict[str, Any] = declare_params(self, SPECS)
        cfg = SimConfig(**values)
        problems = cfg.validate()
        if problems:
            raise InputError(problems[0], "parameter")
        return cfg

    def _make_interfaces(self) -> None:
        # the high-rate publishers go without QoS event handlers: each handler is one more entity
        # in every executor wait set (measured ~25 % of the node's CPU); subscribers still warn
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pub_clock = self.create_publisher(ClockMsg, "/clock", RELIABLE, event_callbacks=quiet)
        self._pub_scan = self.create_publisher(LaserScan, "/scan", SENSOR, event_callbacks=quiet)
        self._pub_image = self.create_publisher(
            Image, "/camera/image_raw", SENSOR, event_callbacks=quiet
        )
        self._pub_info = self.create_publisher(
            CameraInfo, "/camera/camera_info", SENSOR, event_callbacks=quiet
        )
        self._pub_odom = self.create_publisher(Odometry, "/odom", SENSOR, event_callbacks=quiet)
        self._pub_robot = self.create_publisher(PoseStamped, "/sim/robot_pose", GROUND_TRUTH, event_callbacks=quiet)
        # messages published every few steps are filled in place rather than rebuilt
        self._clock_msg = conv.clock_msg(0)
        self._odom_msg = conv.odom_msg((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)
        self._robot_msg = conv.pose_stamped_msg((0.0, 0.0, 0.0), 0)
        self._image_msg: Image | None = None
        self._pub_map = self.create_publisher(OccupancyGrid, "/map", LATCHED)
        self._pub_objects = self.create_publisher(MarkerArray, "/sim/objects", LATCHED)
        self._pub_lifted = self.create_publisher(String, "/sim/lifted", LATCHED)
        # the base's travelled distance (m, ground truth, summed every physics step): the moving distance of
        # a run from the last message alone, whatever samples of /sim/robot_pose a subscriber missed
        self._pub_odometer = self.create_publisher(Float64, "/sim/odometer", LATCHED)
        self._odometer_msg = Float64()
        self._odometer_sent = False
        self.create_subscription(TwistStamped, "/cmd_vel", self._on_cmd, RELIABLE)
        self.create_service(SetBool, "/lift", self._on_lift)

    def _publish_static(self) -> None:
        now = self.world.time_ns
        self._pub_map.publish(rc.grid_msg(self.world.occupancy(), self.world.scenario.cell, now))
        self._publish_objects()
        self._pub_lifted.publish(String(data=""))

    # ------------------------------------------------------------------ inputs
    def _on_cmd(self, msg: TwistStamped) -> None:
        try:
            command = conv.twist_from_msg(msg)
        except InputError as exc:
            self._rejected += 1
            self._warn_throttled(exc.kind, f"{exc} ({self._rejected} rejected so far)")
            return
        self.world.set_command(*command)
        sent_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        lag = self.world.time_ns - sent_ns
        if sent_ns > 0 and abs(lag) < LAG_STAT_LIMIT_NS:  # sim-time stamps only (not wall clock, not zero)
            # how late (in sim time) the command arrived: a controller falling behind shows here
            self._lag_max_ns = max(self._lag_max_ns, lag)
            self._lag_sum_ns += lag
            self._lag_count += 1

    def _warn_throttled(self, kind: str, text: str) -> None:
        """At most one warning per kind of problem every WARN_PERIOD_WALL seconds."""
        now = time.monotonic()
        if now - self._warned.get(kind, -math.inf) >= WARN_PERIOD_WALL:
            self._warned[kind] = now
            self.get_logger().warning(text)

    def _on_lift(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        result = self.world.lift() if request.data else self.world.lower()
        response.success = result.ok
        response.message = result.message
        if result.ok:
            self.get_logger().info(f"{'lift' if request.data else 'lower'}: {result.message}")
            self._pub_lifted.publish(String(data=self.world.lifted or ""))
            self._publish_objects()
        else:
            self.get_logger().info(f"{'lift' if request.data else 'lower'} {result.message}")
        return response

    # ------------------------------------------------------------------ loop
    def _loop(self) -> None:
        """Run a few physics steps (as many as the throttle allows), then return to the executor."""
        try:
            self._run_steps()
        except Exception:
            if self.context.ok():
                raise
            # SIGTERM/SIGINT shut the context down while this callback ran: stop quietly

    def _run_steps(self) -> None:
        start = time.monotonic()
        rtf = self.cfg.real_time_factor
        steps = MAX_STEPS_PER_CALL
        if rtf > 0.0:
            target_ns = self._sim_anchor_ns + (start - self._wall_anchor) * rtf * 1e9
            behind_ns = target_ns - self.world.time_ns
            if behind_ns > MAX_BACKLOG_WALL * rtf * 1e9:  # machine too slow: do not burst, re-anchor
                self._wall_anchor, self._sim_anchor_ns = start, self.world.time_ns
                behind_ns = 0.0
            steps = min(steps, int(behind_ns // self._step_ns))
        for k in range(steps):
            self.world.step()
            self._tick_publish()
            if k + 1 < steps and time.monotonic() - start > MAX_CALL_WALL:
                break
        if start - self._status_wall > STATUS_PERIOD_WALL:
            self._log_status(start)

    def _tick_publish(self) -> None:
        """Publish whatever is due at the world's current sim time."""
        w = self.world
        now = w.time_ns
        if self._sched["clock"].due(now):
            rc.set_stamp(self._clock_msg.clock, now)
            self._pub_clock.publish(self._clock_msg)
        if self._sched["odom"].due(now):
            conv.fill_odom(self._odom_msg, w.odometry.pose, w.odometry.twist, now)
            self._pub_odom.publish(self._odom_msg)
        if self._sched["ground_truth"].due(now):
            conv.fill_pose_stamped(self._robot_msg, w.robot_pose, now)
            self._pub_robot.publish(self._robot_msg)
            if float(w.travelled) != self._odometer_msg.data or not self._odometer_sent:
                # latched: while the base stands still the last value stays true, nothing to send
                self._odometer_msg.data = float(w.travelled)
                self._pub_odometer.publish(self._odometer_msg)
                self._odometer_sent = True
        if self._sched["scan"].due(now):
            scan = w.scan()
            self._pub_scan.publish(
                conv.scan_msg(scan, self.cfg.laser_range_min, self.cfg.laser_range_max, 1.0 / self.cfg.scan_rate)
            )
        if self._sched["camera"].due(now):
            if self._pub_image.get_subscription_count() > 0:  # nobody looks: skip the costly render
                self._renders += 1
                if self._image_msg is None:
                    self._image_msg = conv.image_msg(w.camera(), now)
                else:
                    conv.fill_image(self._image_msg, w.camera(), now)
                self._pub_image.publish(self._image_msg)
            self._pub_info.publish(
                conv.camera_info_msg(self.cfg.image_width, self.cfg.image_height, *w.intrinsics(), now)
            )
        if w.lifted is not None:
            self._objects_dirty = True
        if self._objects_dirty and now - self._objects_last_ns >= OBJECTS_PERIOD_NS:
            self._publish_objects()

    def _publish_objects(self) -> None:
        w = self.world
        self._pub_objects.publish(
            conv.objects_msg(w.object_poses(), self._sizes, self.cfg.object_height, w.lifted, w.time_ns)
        )
        self._objects_dirty = False
        self._objects_last_ns = w.time_ns

    def _log_status(self, wall: float) -> None:
        sim_s = (self.world.time_ns - self._status_sim_ns) * 1e-9
        rtf = sim_s / max(wall - self._status_wall, 1e-9)
        pose = self.world.robot_pose
        lag = ""
        if self._lag_count:
            lag = (
                f", {self._lag_count} commands {1e-6 * self._lag_sum_ns / self._lag_count:.0f} ms late on average "
                f"(max {1e-6 * self._lag_max_ns:.0f} ms sim)"
            )
        self.get_logger().info(
            f"sim time {self.world.time:.1f} s, real-time factor {rtf:.1f}, robot ({pose[0]:.2f}, {pose[1]:.2f}, "
            f"{math.degrees(pose[2]):.0f} deg), lifted {self.world.lifted or '-'}, images {self._renders}, "
            f"watchdog stops {self.world.watchdog_stops}, rejected commands {self._rejected}{lag}"
        )
        self._status_wall, self._status_sim_ns = wall, self.world.time_ns
        self._lag_max_ns = self._lag_sum_ns = self._lag_count = 0

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()  # type: ignore[no-untyped-call]  # rclpy leaves Node.destroy_node unannotated


def main(args: list[str] | None = None) -> int:
    """Start the simulator; exit code 2 (one error line) on a bad parameter or scenario."""
    return run_node(SimNode, args, "sim")
