"""The perception node: reflector candidates from /scan, objects from the QR codes on /camera.

Subscribes /scan, /camera/image_raw, /camera/camera_info, /robot_pose, /map; publishes
/perception/candidates, /objects, /perception/stats (docs/interfaces.md). All geometry and
bookkeeping lives in the plain modules; this file wires messages to them, checks stamps and
counts and throttles what it refuses. No input message can stop it: a callback that fails
unexpectedly is counted (bad_inputs/internal_<callback>) and logged, and the node goes on.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, LaserScan
from std_msgs.msg import String
from subgoal_common.payload import FieldBounds
from subgoal_common.statefile import write_state
from subgoal_ros.errors import InputError
from subgoal_ros.node import run_node
from subgoal_ros.params import declare_params
from subgoal_ros.qos import LATCHED, RELIABLE, SENSOR
from visualization_msgs.msg import MarkerArray

from . import conversions as conv
from . import restart
from .frames import FrameWork
from .params import SPECS, Config, validate
from .reflectors import Scan, validate_scan
from .stats import Stats, frame_ms_summary
from .timeline import RESTART_AFTER, PoseHistory, ScanRecord, Stamp, StampOrder

# depth 1: the middleware keeps only the newest frame, so a slow frame never builds a queue
LATEST_IMAGE = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE,
                          history=HistoryPolicy.KEEP_LAST)
MAX_PENDING_SCANS = 20


class PerceptionNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("perception", **kwargs)
        self.cfg: Config = self._load_parameters()
        c = self.cfg
        self.stats = Stats(c.warn_throttle_s)
        self.frames = FrameWork.from_config(c, self.stats, self._warn, self.get_logger().info)
        self.reader, self.objects, self.candidates = self.frames.reader, self.frames.objects, self.frames.candidates
        self.poses = PoseHistory(c.pose_history_s, c.pose_max_dt)
        self.scans: deque[ScanRecord] = deque(maxlen=50)
        self.pending_scans: deque[tuple[float, float, Scan]] = deque()
        self.pending_frame: tuple[float, float, np.ndarray, float] | None = None
        self.camera: conv.CameraModel | None = None
        self.bounds: FieldBounds | None = None
        self.stamp_order = StampOrder()
        self.last_frame_stamp: float | None = None
        self.frame_ms: deque[float] = deque(maxlen=500)
        self.stamp_order.clock_jumped(self._now())
        self._published = (-1, -1)
        self._saved_version = self.objects.version
        if restart.restore(self.objects, self.cfg, kwargs.get("context"), self.get_logger()):
            self._saved_version = self.objects.version

        self.pub_candidates = self.create_publisher(PoseArray, "/perception/candidates", RELIABLE)
        self.pub_objects = self.create_publisher(MarkerArray, "/objects", LATCHED)
        self.pub_stats = self.create_publisher(String, "/perception/stats", LATCHED)
        self.create_subscription(LaserScan, "/scan", self._guard("scan", self.on_scan), SENSOR)
        self.create_subscription(Image, "/camera/image_raw", self._guard("image", self.on_image), LATEST_IMAGE)
        # the same frames as PNG/JPEG (image_transport's name; what a bag with --compress-images replays)
        self.create_subscription(CompressedImage, "/camera/image_raw/compressed",
                                 self._guard("image", self.on_compressed_image), LATEST_IMAGE)
        self.create_subscription(
            CameraInfo,
            "/camera/camera_info",
            self._guard("camera_info", self.on_camera_info),
            SENSOR,
        )
        self.create_subscription(PoseStamped, "/robot_pose", self._guard("robot_pose", self.on_pose), RELIABLE)
        self.create_subscription(OccupancyGrid, "/map", self._guard("map", self.on_map), LATCHED)
        self.create_timer(1.0 / c.publish_rate_hz, self._guard("timer", self.on_timer))
        self._publish(force=True)
        self.get_logger().info(
            f"perception up: backend {c.qr_backend}, sensing radius {c.sensing_radius} m, code {c.code_size} m"
        )

    # ------------------------------------------------------------ setup

    def _load_parameters(self) -> Config:
        return validate(declare_params(self, SPECS))

    def _save(self) -> None:
        """Keep the recognized objects in `state_file` after a change (before it is published)."""
        if self.cfg.state_file and self._saved_version != self.objects.version:
            write_state(self.cfg.state_file, "perception", self.objects.to_state())
            self._saved_version = self.objects.version

    def _guard(self, name: str, fn: Callable[..., None]) -> Callable[..., None]:
        """Wrap a callback so that nothing it raises reaches the executor."""

        def run(*args: Any) -> None:
            try:
                fn(*args)
            except Exception as exc:
                self._warn("bad_inputs", f"internal_{name}", f"{type(exc).__name__}: {str(exc)[:200]}", error=True)

        return run

    def _warn(self, category: str, reason: str, detail: str, error: bool = False) -> None:
        line = self.stats.warn(category, reason, detail)
        if line is not None:
            (self.get_logger().error if error else self.get_logger().warning)(line)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _reset_time(self, why: str) -> None:
        self.get_logger().warning(f"{why}: clearing stamp and pose histories")
        self.poses.clear()
        self.scans.clear()
        self.pending_scans.clear()
        self.pending_frame = None
        self.last_frame_stamp = None

    def _check_stamp(self, topic: str, stamp: float) -> bool:
        """False (counted) when a message is older than the last accepted one on its topic; the clock
        going back, or a topic restarting (timeline.StampOrder), clears every history first."""
        if self.stamp_order.clock_jumped(self._now()):
            self.stamp_order.clear()
            self._reset_time("clock jumped backwards")
        last = self.stamp_order.last.get(topic)
        verdict = self.stamp_order.check(topic, stamp)
        if verdict is Stamp.NON_FINITE:
            self._warn("bad_stamps", topic, "non-finite stamp")
        elif verdict is Stamp.OLDER:
            self._warn("bad_stamps", topic, f"stamp {stamp:.3f} older than the last one {last:.3f}")
        elif verdict is Stamp.RESTART:
            self._reset_time(f"{RESTART_AFTER} {topic} messages in a row went back in time")
        return verdict in (Stamp.OK, Stamp.RESTART)

    # ------------------------------------------------------------ inputs

    def on_map(self, msg: OccupancyGrid) -> None:
        try:
            self.bounds = conv.bounds_from_map(msg)
        except InputError as exc:
            self._warn("bad_inputs", exc.kind, str(exc))

    def on_camera_info(self, msg: CameraInfo) -> None:
        try:
            self.camera = conv.camera_from_msg(msg)
        except InputError as exc:
            self._warn("bad_inputs", exc.kind, str(exc))

    def on_pose(self, msg: PoseStamped) -> None:
        frame = msg.header.frame_id
        if frame and frame.lstrip("/") != self.cfg.map_frame:
            self._warn("bad_poses", "frame", f"robot pose in frame {frame[:32]!r}, expected {self.cfg.map_frame!r}")
            return
        try:
            pose = conv.pose_from_msg(msg)
        except InputError as exc:
            self._warn("bad_poses", exc.kind, str(exc))
            return
        t = conv.stamp_sec(msg.header.stamp)
        if self._check_stamp("robot_pose", t):
            self.poses.add(t, pose)
            self._drain()

    def on_scan(self, msg: LaserScan) -> None:
        t = conv.stamp_sec(msg.header.stamp)
        if not self._check_stamp("scan", t):
            return
        try:
            scan = conv.scan_from_msg(msg)
            validate_scan(scan, self.cfg.max_nan_fraction)
        except InputError as exc:
            self._warn("bad_scans", exc.kind, str(exc))
            return
        if len(self.pending_scans) >= MAX_PENDING_SCANS:
            self.pending_scans.popleft()
            self._warn("dropped", "scan_backlog", "scans wait for robot poses that do not come")
        self.pending_scans.append((time.monotonic(), t, scan))
        self._drain()

    def on_image(self, msg: Image) -> None:
        self._on_frame(msg, lambda expected: conv.image_to_gray(msg, expected))

    def on_compressed_image(self, msg: CompressedImage) -> None:
        self._on_frame(msg, lambda expected: conv.compressed_to_gray(msg, expected))

    def _on_frame(self, msg: Image | CompressedImage,
                  to_gray: Callable[[tuple[int, int]], conv.UInt8Array]) -> None:
        t = conv.stamp_sec(msg.header.stamp)
        if not self._check_stamp("image", t):
            return
        if t == self.last_frame_stamp:
            self._warn("bad_stamps", "image_repeated", f"frame stamp {t:.3f} repeated: not a new frame")
            return
        # 10 % slack: a camera running at exactly the limit (with jitter) is not halved
        if self.last_frame_stamp is not None and t - self.last_frame_stamp < 0.9 / self.cfg.image_rate_hz:
            self.stats.count("dropped", "rate_limited")
            return
        if self.camera is None:
            self._warn("dropped", "no_camera_info", "no valid /camera/camera_info yet")
            return
        t0 = time.perf_counter()
        try:
            gray = to_gray((self.camera.width, self.camera.height))
        except InputError as exc:
            self._warn("bad_images", exc.kind, str(exc))
            return
        self.last_frame_stamp = t
        if self.pending_frame is not None:  # only the newest frame is worth processing
            self.stats.count("dropped", "superseded")
        self.pending_frame = (time.monotonic(), t, gray, time.perf_counter() - t0)
        self._drain()

    def _drain(self) -> None:
        """Process waiting scans and the waiting frame in stamp order, each once a robot pose at or
        after its stamp has arrived (so its pose is interpolated, not extrapolated from an older
        one), or once it waited pose_wait_s (then the nearest pose within pose_max_dt, if any)."""
        now = time.monotonic()
        latest = self.poses.stamps[-1] if self.poses.stamps else None
        while self.pending_scans or self.pending_frame is not None:
            scan_t = self.pending_scans[0][1] if self.pending_scans else math.inf
            frame_t = self.pending_frame[1] if self.pending_frame is not None else math.inf
            if scan_t <= frame_t:
                arrival, t = self.pending_scans[0][0], scan_t
            else:
                assert self.pending_frame is not None
                arrival, t = self.pending_frame[0], frame_t
            if not ((latest is not None and latest >= t) or now - arrival >= self.cfg.pose_wait_s):
                return
            if scan_t <= frame_t:
                _a, t, scan = self.pending_scans.popleft()
                self.frames.scan(scan, t, self.poses.at(t), self.scans)
            else:
                assert self.pending_frame is not None
                _a, t, gray, convert_s = self.pending_frame
                self.pending_frame = None
                t0 = time.perf_counter()
                self.process_frame(gray, t)
                self.frame_ms.append(1000.0 * (time.perf_counter() - t0 + convert_s))
                self.stats.bump("frames")

    # ------------------------------------------------------------ the work (qr_perception.frames)

    def process_frame(self, gray: np.ndarray, t: float) -> None:
        assert self.camera is not None
        self.frames.process(gray, t, self.camera, self.poses.at(t), self.scans, self.bounds)

    # ------------------------------------------------------------ outputs

    def on_timer(self) -> None:
        self._drain()
        self._publish()

    def _publish(self, force: bool = False) -> None:
        stamp = self.get_clock().now().to_msg()
        frame = self.cfg.map_frame
        self.pub_candidates.publish(conv.candidates_to_pose_array(self.candidates.published(), frame, stamp))
        if force or self._published[0] != self.objects.version:
            self._save()
            self.pub_objects.publish(
                conv.objects_to_markers(self.objects.objects.values(), frame, stamp, self.cfg.object_height)
            )
        if force or self._published[1] != self.stats.version:
            text = self.stats.to_json(objects=len(self.objects.objects), candidates=len(self.candidates.published()),
                                      frame_ms=frame_ms_summary(self.frame_ms))
            self.pub_stats.publish(conv.stats_to_msg(text))
        self._published = (self.objects.version, self.stats.version)


def main(args: list[str] | None = None) -> int:
    """Start perception; exit code 2 (one error line) on a bad parameter."""
    return run_node(PerceptionNode, args, "perception")
