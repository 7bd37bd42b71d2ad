"""What one camera frame and one scan tell (no ROS): the QR codes read in a frame, each turned into
an observation of its object, fused with the laser scan nearest in time where a reflector strip
confirms the face; the reflector candidates of a scan.

`FrameWork.process` is the perception node's work per frame: it finds the codes (looking closely
only where the scan shows a strip, the whole frame without a scan), checks each payload, estimates
the face pose from the code's corners, refines it with the scan, and hands the object pose to the
tracker. What it refuses is counted and warned about through the node's `warn`; what it
recognizes is logged through `info`.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from subgoal_common.payload import FieldBounds, Payload, PayloadError, parse_payload

from .geometry import Pose2D, face_width, object_from_face
from .params import Config
from .qr import QrReader, code_regions, estimate_face_pose, fuse_with_scan
from .reflectors import ReflectorParams, Scan, find_reflectors, scan_points
from .stats import Stats
from .timeline import ScanRecord
from .tracker import CandidateParams, CandidateTracker, ObjectTracker, TrackerParams

if TYPE_CHECKING:  # the camera's intrinsics as the node reads them (conversions is the ROS side)
    from .conversions import CameraModel


class FrameWork:
    """The per-frame and per-scan pipeline over the node's reader, trackers and counters."""

    def __init__(self, cfg: Config, reader: QrReader, objects: ObjectTracker, candidates: CandidateTracker,
                 fusion: ReflectorParams, stats: Stats, warn: Callable[[str, str, str], None],
                 info: Callable[[str], None]) -> None:
        self.cfg, self.reader, self.objects, self.candidates, self.stats = cfg, reader, objects, candidates, stats
        self.fusion_params = fusion
        self._warn, self._info = warn, info

    @classmethod
    def from_config(cls, c: Config, stats: Stats, warn: Callable[[str, str, str], None],
                    info: Callable[[str], None]) -> FrameWork:
        """The reader, the reflector search and both trackers as the parameters set them."""
        reflectors = ReflectorParams(sensing_radius=c.sensing_radius, intensity_threshold=c.intensity_threshold,
                                     cluster_gap=c.cluster_gap, min_points=c.min_cluster_points,
                                     max_width=2.0 * c.reflector_width, max_nan_fraction=c.max_nan_fraction)
        # clusters for fusing with a code are looked for as far as codes are used; candidates only
        # inside the sensing radius
        fusion = replace(reflectors, sensing_radius=max(c.sensing_radius, c.max_code_distance))
        objects = ObjectTracker(TrackerParams(moved_dist=c.moved_dist, moved_angle=math.radians(c.moved_angle_deg),
                                              max_weight=c.max_weight))
        candidates = CandidateTracker(CandidateParams(merge_dist=c.candidate_merge_dist,
                                                      min_hits=c.candidate_min_hits,
                                                      miss_limit=c.candidate_miss_limit,
                                                      associate_dist=c.associate_dist))
        return cls(c, QrReader(c.qr_backend, c.qr_upscale), objects, candidates, fusion, stats, warn, info)

    def scan(self, scan: Scan, t: float, robot: Pose2D | None, scans: deque[ScanRecord]) -> None:
        """One scan stamped `t`: kept in `scans` (for fusing frames with) and searched for candidates."""
        if robot is None:
            self._warn("dropped", "scan_no_pose", f"no robot pose within {self.cfg.pose_max_dt} s of scan {t:.3f}")
            return
        pts = scan_points(scan)
        clusters = [c.transformed(robot) for c in find_reflectors(scan, self.fusion_params, pts)]
        scans.append(ScanRecord(t, robot, robot.transform_array(pts[0]), clusters))
        radius = self.cfg.sensing_radius
        near = [c for c in clusters if math.hypot(c.x - robot.x, c.y - robot.y) <= radius]
        fov = (min(scan.angle_min, scan.angle_max), max(scan.angle_min, scan.angle_max))
        self.candidates.update(near, self.objects, robot, radius, fov, t)
        self.stats.bump("scans")

    def process(self, gray: np.ndarray, t: float, camera: CameraModel, robot: Pose2D | None,
                scans: Iterable[ScanRecord], bounds: FieldBounds | None) -> None:
        """One frame stamped `t`, with the robot's pose then (None: none known within pose_max_dt)."""
        c = self.cfg
        if robot is None:
            self._warn("dropped", "image_no_pose", f"no robot pose within {c.pose_max_dt} s of frame {t:.3f}")
            return
        scan = min(scans, key=lambda s: abs(s.stamp - t), default=None)
        if scan is not None and abs(scan.stamp - t) > c.scan_image_max_dt:
            scan = None
        regions = None  # without a scan: search the whole frame
        if scan is not None:  # with one: look closely only where a strip is (+ around codes found)
            base = [robot.inverse_transform(cl.x, cl.y) for cl in scan.clusters_map]
            size = (camera.width, camera.height)
            regions = code_regions(
                base, camera.k, size, c.code_size, c.code_height, c.camera_height, c.max_code_distance
            )
        detections = self.reader.read(gray, regions)
        for _ in range(detections.errors):  # seen at an edge or blurred, usually: counted, not warned
            self.stats.count("dropped", "unreadable_code")
        if not detections.codes:
            return
        if bounds is None:
            self._warn("dropped", "no_map", "no valid /map yet: cannot check payload targets")
            return
        for det in detections.codes:
            try:
                payload = parse_payload(det.data, bounds)
            except PayloadError as exc:
                self._warn("rejected", exc.reason, f"{exc} in {det.data[:48]!r}")
                continue
            self.stats.bump("decoded")
            self._observe(payload, det.corners, camera, robot, t, scan)

    def _observe(self, payload: Payload, corners: np.ndarray, camera: CameraModel, robot: Pose2D, t: float,
                 scan: ScanRecord | None) -> None:
        c = self.cfg
        est = estimate_face_pose(corners, camera.k, camera.dist, c.code_size, c.code_height, c.camera_height)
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
            self._info(f"{verb} object {payload.id} (face {payload.face}) at {where}{how}")
        self.candidates.drop_known(self.objects)
