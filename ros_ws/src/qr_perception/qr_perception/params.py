"""The perception node's parameters: defaults, ranges and validation (no ROS).

Every parameter of `SPECS` is declared by the node (`subgoal_ros.params.declare_params`);
`validate` turns the values the node got into a Config or raises InputError with one line
naming the first bad one.
Floats accept integers (`-p sensing_radius:=1`), never booleans.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from subgoal_common.params import ParamSpec, Range
from subgoal_common.params import validate as check_all

from .qr import BACKENDS

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('sensing_radius', 0.8, 'm, reflectors are looked for within this radius', Range(0.0, 30.0, lo_open=True)),
    ParamSpec('intensity_threshold', 500.0,
              'scan intensity at or above which a return is a reflector', Range(0.0, 1e9, lo_open=True)),
    ParamSpec('reflector_width', 0.06,
              'm, width of a reflector strip (clusters up to 2x are kept)', Range(0.0, 1.0, lo_open=True)),
    ParamSpec('cluster_gap', 0.05,
              'm, max distance between neighbouring returns of one strip', Range(0.0, 1.0, lo_open=True)),
    ParamSpec('min_cluster_points', 3, 'returns a strip needs to count', Range(1, 1000)),
    ParamSpec('max_nan_fraction', 0.5, 'scans with more NaN ranges than this fraction are rejected', Range(0.0, 1.0)),
    ParamSpec('code_size', 0.12,
              'm, side of the QR symbol (finder-pattern outer edges)', Range(0.0, 1.0, lo_open=True)),
    ParamSpec('code_height', 0.17, 'm, height of the code centre above the floor', Range(0.0, 3.0)),
    ParamSpec('camera_height', 0.17, 'm, height of camera_optical above the floor', Range(0.0, 3.0)),
    ParamSpec('object_height', 0.25, 'm, box height (marker scale z)', Range(0.0, 3.0, lo_open=True)),
    ParamSpec('qr_backend', 'zxing', 'QR decoder', choices=BACKENDS),
    ParamSpec('qr_upscale', 2.0, 'zxing: second pass on the frame enlarged this much (<= 1: off)', Range(0.0, 4.0)),
    ParamSpec('max_code_distance', 1.5,
              'm, code pose estimates further away are ignored', Range(0.0, 20.0, lo_open=True)),
    ParamSpec('max_reproj_px', 3.0,
              'px, RMS corner error above which a code pose is refused', Range(0.0, 100.0, lo_open=True)),
    ParamSpec('fuse_max_dist', 0.15,
              'm, camera face estimate to reflector cluster distance for fusion', Range(0.0, 2.0)),
    ParamSpec('fuse_max_angle_deg', 25.0,
              'deg, camera/laser face-normal disagreement allowed for fusion', Range(0.0, 90.0)),
    ParamSpec('camera_weight', 0.2,
              'weight of a camera-only sighting (laser-refined: 1)', Range(0.0, 1.0, lo_open=True)),
    ParamSpec('moved_dist', 0.08,
              'm, two consecutive sightings this far from the estimate restart it', Range(0.0, 10.0, lo_open=True)),
    ParamSpec('moved_angle_deg', 12.0, 'deg, same for yaw', Range(0.0, 180.0, lo_open=True)),
    ParamSpec('max_weight', 10.0, "cap on an estimate's accumulated weight", Range(1.0, 1e6)),
    ParamSpec('candidate_merge_dist', 0.15, 'm, clusters this close are one candidate', Range(0.0, 2.0, lo_open=True)),
    ParamSpec('candidate_min_hits', 2, 'scans a candidate must be seen in before it is published', Range(1, 1000)),
    ParamSpec('candidate_miss_limit', 10, 'scans in view without it before a candidate is forgotten', Range(1, 100000)),
    ParamSpec('associate_dist', 0.1,
              "m, a cluster this close to a known object's footprint is that object", Range(0.0, 2.0)),
    ParamSpec('image_rate_hz', 15.0, 'max camera frames processed per second', Range(0.0, 1000.0, lo_open=True)),
    ParamSpec('publish_rate_hz', 5.0,
              'rate of /perception/candidates and checks for changes', Range(0.0, 1000.0, lo_open=True)),
    ParamSpec('pose_max_dt', 0.1,
              's, max stamp gap between a sensor message and a robot pose', Range(0.0, 10.0, lo_open=True)),
    ParamSpec('pose_wait_s', 0.2,
              's (wall), how long a scan/frame waits for a robot pose at or after its stamp', Range(0.0, 5.0)),
    ParamSpec('pose_history_s', 3.0, 's, robot poses kept for stamp lookup', Range(0.1, 600.0)),
    ParamSpec('scan_image_max_dt', 0.3,
              's, max stamp gap between a frame and the scan fused with it', Range(0.0, 10.0, lo_open=True)),
    ParamSpec('warn_throttle_s', 5.0, 's, one warning per reason per this period', Range(0.0, 3600.0)),
    ParamSpec('map_frame', 'map', 'frame of /robot_pose, /map and the outputs'),
    ParamSpec("state_file", "", "JSON file keeping the recognized objects for a restart (docs/restart.md); "
              "empty: none (a restart then takes them from the graph)", allow_empty=True),
)


@dataclass(frozen=True)
class Config:
    sensing_radius: float
    intensity_threshold: float
    reflector_width: float
    cluster_gap: float
    min_cluster_points: int
    max_nan_fraction: float
    code_size: float
    code_height: float
    camera_height: float
    object_height: float
    qr_backend: str
    qr_upscale: float
    max_code_distance: float
    max_reproj_px: float
    fuse_max_dist: float
    fuse_max_angle_deg: float
    camera_weight: float
    moved_dist: float
    moved_angle_deg: float
    max_weight: float
    candidate_merge_dist: float
    candidate_min_hits: int
    candidate_miss_limit: int
    associate_dist: float
    image_rate_hz: float
    publish_rate_hz: float
    pose_max_dt: float
    pose_wait_s: float
    pose_history_s: float
    scan_image_max_dt: float
    warn_throttle_s: float
    map_frame: str
    state_file: str


def defaults() -> dict[str, Any]:
    return {spec.name: spec.default for spec in SPECS}


def validate(values: Mapping[str, object]) -> Config:
    """A Config from the given values (missing ones take their defaults), or InputError."""
    checked: dict[str, Any] = check_all(SPECS, values, strict=True)
    return Config(**checked)
