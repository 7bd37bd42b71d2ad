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
from dataclasses import replace
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, LaserScan
from std_msgs.msg import String
from subgoal_common.payload import FieldBounds, Payload, PayloadError, parse_payload
from subgoal_common.statefile import StateError, read_state, write_state
from subgoal_ros.errors import InputError
from subgoal_ros.graph import learn
from subgoal_ros.node import run_node
from subgoal_ros.params import declare_params
from subgoal_ros.qos import LATCHED, RELIABLE, SENSOR
from visualization_msgs.msg import MarkerArray

from . import conversions as conv
from . import restart
from .geometry import Pose2D, face_width, object_from_face
from .params import SPECS, Config, validate
from .qr import QrReader, code_regions, estimate_face_pose, fuse_with_scan
from .reflectors import ReflectorParams, Scan, find_reflectors, scan_points, validate_scan
from .stats import Stats, frame_ms_summary
from .timeline import RESTART_AFTER, PoseHistory, ScanRecord, Stamp, StampOrder
from .tracker import CandidateParams, CandidateTracker, ObjectTracker, TrackerParams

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
        self.reader = QrReader(c.qr_backend, c.qr_upscale)
        self.reflector_params = ReflectorParams(
            sensing_radius=c.sensing_radius,
            intensity_threshold=c.intensity_threshold,
            cluster_gap=c.cluster_gap,
            min_points=c.min_cluster_points,
            max_width=2.0 * c.reflector_width,
            max_nan_fraction=c.max_nan_fraction,
        )
        # clusters for fusing with a code are looked for as far as codes are used; candidates only
        # inside the sensing radius
        self.fusion_params = replace(self.reflector_params, sensing_radius=max(c.sensing_radius, c.max_code_distance))
        self.objects = ObjectTracker(
            TrackerParams(moved_dist=c.moved_dist, moved_angle=math.radians(c.moved_angle_deg), max_weight=c.max_weight)
        )
        self.candidates = CandidateTracker(
            CandidateParams(
                merge_dist=c.candidate_merge_dist,
                min_hits=c.candidate_min_hits,
                miss_limit=c.candidate_miss_limit,
                associate_dist=c.associate_dist,
            )
        )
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
        self._restore(kwargs.get("context"))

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

    def _restore(self, context: Any = None) -> None:
        """A restart: the recognized objects back from `state_file` if one is given, else from the graph
        (the copy of /objects the executive keeps; docs/restart.md)."""
        origin, state = self.cfg.state_file, None
        try:
            if self.cfg.state_file:
                state = read_state(self.cfg.state_file, "perception")
            else:
                kept = learn("perception", {}, restart.GRAPH_TOPICS, restart.KEEPER, context).messages.get(
                    restart.KEPT_OBJECTS)
                origin, state = restart.KEPT_OBJECTS, (None if kept is None else
                                                       restart.state_from_objects(kept, self.cfg.max_weight))
            ids = [] if state is None else self.objects.restore(state)
        except StateError as exc:
            self.get_logger().warning(f"starting with no objects: {exc}")
            return
        self._saved_version = self.objects.version
        if ids:
            self.get_logger().info(f"restarted: {len(ids)} recognized object(s) back from {origin}: {', '.join(ids)}")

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
                self._process_scan(scan, t)
            else:
                assert self.pending_frame is not None
                _a, t, gray, convert_s = self.pending_frame
                self.pending_frame = None
                t0 = time.perf_counter()
                self.process_frame(gray, t)
                self.frame_ms.append(1000.0 * (time.perf_counter() - t0 + convert_s))
                self.stats.bump("frames")

    def _process_scan(self, scan: Scan, t: float) -> None:
        robot = self.poses.at(t)
        if robot is None:
            self._warn("dropped", "scan_no_pose", f"no robot pose within {self.cfg.pose_max_dt} s of scan {t:.3f}")
            return
        pts = scan_points(scan)
        clusters = [c.transformed(robot) for c in find_reflectors(scan, self.fusion_params, pts)]
        self.scans.append(ScanRecord(t, robot, robot.transform_array(pts[0]), clusters))
        radius = self.cfg.sensing_radius
        near = [c for c in clusters if math.hypot(c.x - robot.x, c.y - robot.y) <= radius]
        fov = (min(scan.angle_min, scan.angle_max), max(scan.angle_min, scan.angle_max))
        self.candidates.update(near, self.objects, robot, radius, fov, t)
        self.stats.bump("scans")

    # ------------------------------------------------------------ the work

    def process_frame(self, gray: np.ndarray, t: float) -> None:
        c = self.cfg
        assert self.camera is not None
        robot = self.poses.at(t)
        if robot is None:
            self._warn("dropped", "image_no_pose", f"no robot pose within {c.pose_max_dt} s of frame {t:.3f}")
            return
        scan = min(self.scans, key=lambda s: abs(s.stamp - t), default=None)
        if scan is not None and abs(scan.stamp - t) > c.scan_image_max_dt:
            scan = None
        regions = None  # without a scan: search the whole frame
        if scan is not None:  # with one: look closely only where a strip is (+ around codes found)
            base = [robot.inverse_transform(cl.x, cl.y) for cl in scan.clusters_map]
            size = (self.camera.width, self.camera.height)
            regions = code_regions(
                base, self.camera.k, size, c.code_size, c.code_height, c.camera_height, c.max_code_distance
            )
        detections = self.reader.read(gray, regions)
        for _ in range(detections.errors):  # seen at an edge or blurred, usually: counted, not warned
            self.stats.count("dropped", "unreadable_code")
        if not detections.codes:
            return
        if self.bounds is None:
            self._warn("dropped", "no_map", "no valid /map yet: cannot check payload targets")
            return
        for det in detections.codes:
            try:
                payload = parse_payload(det.data, self.bounds)
            except PayloadError as exc:
                self._warn("rejected", exc.reason, f"{exc} in {det.data[:48]!r}")
                continue
            self.stats.bump("decoded")
            self._observe(payload, det.corners, robot, t, scan)

    def _observe(self, payload: Payload, corners: np.ndarray, robot: Pose2D, t: float, scan: ScanRecord | None) -> None:
        c = self.cfg
        assert self.camera is not None
        est = estimate_face_pose(corners, self.camera.k, self.camera.dist, c.code_size, c.code_height, c.camera_height)
        if est is None or est.distance > c.max_code_distance or est.reproj_px > c.max_reproj_px:
            why = "no solution" if est is None else f"{est.distance:.2f} m, {est.reproj_px:.1f} px"
            self._warn("dropped", "code_pose", f"unusable pose for {payload.id} face {payload.face}: {why}")
            return
        face_map = robot.compose(est.pose)
        fused_laser = False
        if scan is not None:
            fused = fuse_with_scan(
                face_map,
                face_width(payload.face, payload.size),
                scan.points_map,
                [(cl.x, cl.y) for cl in scan.clusters_map],
                (scan.robot.x, scan.robot.y),
                c.fuse_max_dist,
                math.radians(c.fuse_max_angle_deg),
            )
            face_map, fused_laser = fused.pose, fused.laser
        pose = object_from_face(face_map, payload.face, payload.size)
        status = self.objects.observe(payload, pose, 1.0 if fused_laser else c.camera_weight, t)
        self.stats.bump("sightings_laser" if fused_laser else "sightings_camera")
        if status in ("conflict", "invalid"):
            self._warn("rejected", status, f"code for {payload.id} face {payload.face} contradicts the known object")
            return
        if status == "pending":
            self.stats.bump("sightings_held")
        if status in ("new", "moved"):
            obj = self.objects.objects[payload.id]
            verb = "recognized" if status == "new" else "moved"
            where = f"({obj.pose.x:.3f}, {obj.pose.y:.3f}, {math.degrees(obj.pose.yaw):.1f} deg)"
            how = "" if fused_laser else " [camera only]"
            self.get_logger().info(f"{verb} object {payload.id} (face {payload.face}) at {where}{how}")
        self.candidates.drop_known(self.objects)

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
