"""The perception node's parameters: defaults, ranges and validation (no ROS).

Every parameter is declared by the node with the default below; `validate` turns the values
the node got into a Config or raises ConfigError with one line naming the first bad one.
Floats accept integers (`-p sensing_radius:=1`), never booleans.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .qr import BACKENDS


class ConfigError(ValueError):
    """A parameter value is out of range or of the wrong type."""


@dataclass(frozen=True)
class Spec:
    default: float | int | str
    lo: float | None = None  # inclusive bounds unless open
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    doc: str = ""
    empty_ok: bool = False  # a string parameter that may be empty


SPECS: dict[str, Spec] = {
    # reflectors
    "sensing_radius": Spec(0.8, 0.0, 30.0, True, doc="m, reflectors are looked for within this radius"),
    "intensity_threshold": Spec(500.0, 0.0, 1e9, True, doc="scan intensity at or above which a return is a reflector"),
    "reflector_width": Spec(0.06, 0.0, 1.0, True, doc="m, width of a reflector strip (clusters up to 2x are kept)"),
    "cluster_gap": Spec(0.05, 0.0, 1.0, True, doc="m, max distance between neighbouring returns of one strip"),
    "min_cluster_points": Spec(3, 1, 1000, doc="returns a strip needs to count"),
    "max_nan_fraction": Spec(0.5, 0.0, 1.0, doc="scans with more NaN ranges than this fraction are rejected"),
    # the printed code and the camera mount
    "code_size": Spec(0.12, 0.0, 1.0, True, doc="m, side of the QR symbol (finder-pattern outer edges)"),
    "code_height": Spec(0.17, 0.0, 3.0, doc="m, height of the code centre above the floor"),
    "camera_height": Spec(0.17, 0.0, 3.0, doc="m, height of camera_optical above the floor"),
    "object_height": Spec(0.25, 0.0, 3.0, True, doc="m, box height (marker scale z)"),
    "qr_backend": Spec("zxing", choices=BACKENDS, doc="QR decoder"),
    "qr_upscale": Spec(2.0, 0.0, 4.0, doc="zxing: second pass on the frame enlarged this much (<= 1: off)"),
    "max_code_distance": Spec(1.5, 0.0, 20.0, True, doc="m, code pose estimates further away are ignored"),
    "max_reproj_px": Spec(3.0, 0.0, 100.0, True, doc="px, RMS corner error above which a code pose is refused"),
    # fusion and tracking
    "fuse_max_dist": Spec(0.15, 0.0, 2.0, doc="m, camera face estimate to reflector cluster distance for fusion"),
    "fuse_max_angle_deg": Spec(25.0, 0.0, 90.0, doc="deg, camera/laser face-normal disagreement allowed for fusion"),
    "camera_weight": Spec(0.2, 0.0, 1.0, True, doc="weight of a camera-only sighting (laser-refined: 1)"),
    "moved_dist": Spec(0.08, 0.0, 10.0, True, doc="m, two consecutive sightings this far from the estimate restart it"),
    "moved_angle_deg": Spec(12.0, 0.0, 180.0, True, doc="deg, same for yaw"),
    "max_weight": Spec(10.0, 1.0, 1e6, doc="cap on an estimate's accumulated weight"),
    "candidate_merge_dist": Spec(0.15, 0.0, 2.0, True, doc="m, clusters this close are one candidate"),
    "candidate_min_hits": Spec(2, 1, 1000, doc="scans a candidate must be seen in before it is published"),
    "candidate_miss_limit": Spec(10, 1, 100000, doc="scans in view without it before a candidate is forgotten"),
    "associate_dist": Spec(0.1, 0.0, 2.0, doc="m, a cluster this close to a known object's footprint is that object"),
    # time and rates
    "image_rate_hz": Spec(15.0, 0.0, 1000.0, True, doc="max camera frames processed per second"),
    "publish_rate_hz": Spec(5.0, 0.0, 1000.0, True, doc="rate of /perception/candidates and checks for changes"),
    "pose_max_dt": Spec(0.1, 0.0, 10.0, True, doc="s, max stamp gap between a sensor message and a robot pose"),
    "pose_wait_s": Spec(
        0.2, 0.0, 5.0, doc="s (wall), how long a scan/frame waits for a robot pose at or after its stamp"
    ),
    "pose_history_s": Spec(3.0, 0.1, 600.0, doc="s, robot poses kept for stamp lookup"),
    "scan_image_max_dt": Spec(0.3, 0.0, 10.0, True, doc="s, max stamp gap between a frame and the scan fused with it"),
    "warn_throttle_s": Spec(5.0, 0.0, 3600.0, doc="s, one warning per reason per this period"),
    "map_frame": Spec("map", doc="frame of /robot_pose, /map and the outputs"),
    "state_file": Spec("", doc="JSON file keeping the recognized objects for a restart (docs/restart.md); "
                       "empty: none", empty_ok=True),
}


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
    return {name: spec.default for name, spec in SPECS.items()}


def _check(name: str, spec: Spec, value: object) -> float | int | str:
    if isinstance(spec.default, str):
        if not isinstance(value, str):
            raise ConfigError(f"parameter {name} must be a string, got {value!r}")
        if spec.choices and value not in spec.choices:
            raise ConfigError(f"parameter {name} must be one of {', '.join(spec.choices)}, got {value!r}")
        if not spec.choices and not spec.empty_ok and not value.strip():
            raise ConfigError(f"parameter {name} must not be empty")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"parameter {name} must be a number, got {value!r}")
    if isinstance(spec.default, int) and not isinstance(value, int):
        raise ConfigError(f"parameter {name} must be an integer, got {value!r}")
    num: float | int = value if isinstance(spec.default, int) else float(value)
    if not math.isfinite(num):
        raise ConfigError(f"parameter {name} must be finite, got {value!r}")
    lo_bad = spec.lo is not None and (num <= spec.lo if spec.lo_open else num < spec.lo)
    hi_bad = spec.hi is not None and num > spec.hi
    if lo_bad or hi_bad:
        lo = "(" if spec.lo_open else "["
        raise ConfigError(f"parameter {name}={value!r} outside {lo}{spec.lo}, {spec.hi}]")
    return num


def validate(values: Mapping[str, object]) -> Config:
    """A Config from the given values (missing ones take their defaults), or ConfigError."""
    unknown = sorted(set(values) - set(SPECS))
    if unknown:
        raise ConfigError(f"unknown parameter(s) {', '.join(unknown)}")
    out: dict[str, Any] = {}
    for name, spec in SPECS.items():
        out[name] = _check(name, spec, values.get(name, spec.default))
    return Config(**out)
