"""The simulator's settings: one frozen dataclass with every default, and its validator.

The node declares one ROS parameter per field (same name, same default) and builds a
`SimConfig` from them, so the defaults live here only. Units are SI and radians (REP-103).
The physical constants (object height, QR and reflector geometry, sensor mounting) are
shared with the perception package: change them on both sides or not at all.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any

from subgoal_common.params import ParamSpec

# Face numbering in the object frame (as in subgoal_common.payload): 0=+x, 1=+y, 2=-x, 3=-y.
N_FACES = 4
CAMERA_RENDERERS = ("columns", "tinyrenderer")


@dataclass(frozen=True)
class SimConfig:
    """Every tunable of the simulator; `validate()` lists what is wrong with a value."""

    scenario: str = "field3"
    seed: int = 0
    # time
    physics_dt: float = 0.01
    real_time_factor: float = 0.0
    # /clock at the driver's control rate: every node on sim time wakes for each /clock message (at
    # 100 Hz, 400 wake-ups a wall second per node at 4x, most of an idle node's CPU); the nodes' sim-time
    # timers (20, 10, 5, 4, 2 Hz) all fall on 50 ms ticks
    clock_rate: float = 20.0
    scan_rate: float = 10.0
    camera_rate: float = 5.0
    odom_rate: float = 50.0
    ground_truth_rate: float = 50.0
    cmd_timeout: float = 0.5
    # base
    max_speed: float = 0.5
    max_angular_speed: float = 1.5
    max_accel: float = 2.0
    max_angular_accel: float = 6.0
    lift_tolerance_xy: float = 0.05
    lift_tolerance_theta: float = 0.1
    robot_height: float = 0.3
    # field and objects
    wall_height: float = 0.3
    obstacle_height: float = 0.3
    object_height: float = 0.25
    qr_size: float = 0.12
    qr_center_height: float = 0.17
    reflector_width: float = 0.06
    reflector_height: float = 0.12
    # laser
    laser_height: float = 0.10
    laser_fov: float = 1.5 * math.pi
    laser_increment: float = math.pi / 360.0
    laser_range_min: float = 0.05
    laser_range_max: float = 8.0
    laser_noise: float = 0.01
    reflector_intensity: float = 1000.0
    surface_intensity: float = 100.0
    # camera
    camera_height: float = 0.17
    image_width: int = 640
    image_height: int = 480
    camera_hfov: float = math.pi / 3.0
    camera_near: float = 0.05
    camera_far: float = 6.0
    camera_renderer: str = "columns"  # "columns" (columns.py, same images, ~5x faster) or "tinyrenderer"
    # odometry drift: scale errors (fraction, sign drawn from the seed) and random walks
    odom_linear_scale_error: float = 0.015
    odom_angular_scale_error: float = 0.01
    odom_heading_noise: float = 0.01
    odom_position_noise: float = 0.002

    @property
    def n_rays(self) -> int:
        """Number of laser rays: fov / increment + 1 (541 for 270 deg at 0.5 deg)."""
        return round(self.laser_fov / self.laser_increment) + 1

    @property
    def focal_px(self) -> float:
        """Pinhole focal length in pixels (square pixels) for the horizontal FOV."""
        return 0.5 * self.image_width / math.tan(0.5 * self.camera_hfov)

    def validate(self) -> list[str]:
        """One line per invalid value (empty when the configuration is usable)."""
        errors: list[str] = []

        def need(ok: bool, name: str, problem: str) -> None:
            if not ok:
                errors.append(f"parameter {name} = {getattr(self, name)!r}: {problem}")

        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float):
                need(math.isfinite(value), f.name, "must be a finite number")
        if errors:
            return errors
        need(bool(self.scenario.strip()), "scenario", "must be a built-in scenario name or a YAML path")
        need(self.seed >= 0, "seed", "must be >= 0")
        need(0.0005 <= self.physics_dt <= 0.05, "physics_dt", "must be in [0.0005, 0.05] s")
        need(self.real_time_factor >= 0.0, "real_time_factor", "must be >= 0 (0 = unthrottled)")
        for name in ("clock_rate", "scan_rate", "camera_rate", "odom_rate", "ground_truth_rate"):
            rate = getattr(self, name)
            need(
                0.0 < rate <= 1.0 / self.physics_dt + 1e-9,
                name,
                f"must be > 0 and at most the physics rate {1.0 / self.physics_dt:g} Hz",
            )
        need(self.cmd_timeout > 0.0, "cmd_timeout", "must be > 0 s")
        for name in (
            "max_speed",
            "max_angular_speed",
            "lift_tolerance_xy",
            "lift_tolerance_theta",
            "robot_height",
            "wall_height",
            "obstacle_height",
            "object_height",
            "qr_size",
            "qr_center_height",
            "reflector_width",
            "reflector_height",
            "laser_height",
            "laser_fov",
            "laser_increment",
            "laser_range_min",
            "camera_height",
            "camera_hfov",
            "camera_near",
        ):
            need(getattr(self, name) > 0.0, name, "must be > 0")
        for name in ("max_accel", "max_angular_accel"):
            need(getattr(self, name) >= 0.0, name, "must be >= 0 (0 = no limit)")
        for name in (
            "laser_noise",
            "reflector_intensity",
            "surface_intensity",
            "odom_linear_scale_error",
            "odom_angular_scale_error",
            "odom_heading_noise",
            "odom_position_noise",
        ):
            need(getattr(self, name) >= 0.0, name, "must be >= 0")
        need(self.laser_fov <= 2.0 * math.pi, "laser_fov", "must be at most 2*pi")
        need(self.laser_fov / self.laser_increment <= 10000, "laser_increment", "more than 10000 rays")
        need(self.laser_range_max > self.laser_range_min, "laser_range_max", "must exceed laser_range_min")
        need(self.camera_hfov < math.pi * 0.9, "camera_hfov", "must be below 0.9*pi")
        need(16 <= self.image_width <= 4096, "image_width", "must be in [16, 4096] px")
        need(16 <= self.image_height <= 4096, "image_height", "must be in [16, 4096] px")
        need(self.camera_far > self.camera_near, "camera_far", "must exceed camera_near")
        need(
            self.camera_renderer in CAMERA_RENDERERS, "camera_renderer", f"must be one of {', '.join(CAMERA_RENDERERS)}"
        )
        need(
            self.camera_renderer != "columns"
            or self.camera_height < min(self.object_height, self.wall_height, self.obstacle_height),
            "camera_height",
            "the columns renderer needs the camera below every top (else use tinyrenderer)",
        )
        need(self.odom_linear_scale_error < 0.5, "odom_linear_scale_error", "must be below 0.5")
        need(self.odom_angular_scale_error < 0.5, "odom_angular_scale_error", "must be below 0.5")
        need(
            self.qr_center_height + 0.5 * self.qr_size <= self.object_height,
            "qr_center_height",
            "the QR symbol must fit below the object's top",
        )
        need(
            self.qr_center_height - 0.5 * self.qr_size >= 0.0,
            "qr_center_height",
            "the QR symbol must lie above the floor",
        )
        need(self.reflector_height <= self.object_height, "reflector_height", "must not exceed object_height")
        need(
            self.laser_height < min(self.object_height, self.wall_height, self.obstacle_height),
            "laser_height",
            "the laser plane must cut walls, obstacles and objects",
        )
        need(self.camera_height < self.robot_height + 1.0, "camera_height", "unreasonably high")
        return errors


def config_defaults() -> dict[str, Any]:
    """Field name -> default value, in declaration order (what the node declares)."""
    base = SimConfig()
    return {f.name: getattr(base, f.name) for f in fields(SimConfig)}


# What each parameter means (the README's parameter table is generated from this and the defaults).
PARAM_DOCS: Mapping[str, str] = MappingProxyType({
    "scenario": "built-in scenario name or YAML path (schema v1): field, obstacles, objects, robot",
    "seed": "seed of the laser noise and the odometry drift (numpy Generator)",
    "physics_dt": "s, one physics step; /clock advances by this",
    "real_time_factor": "sim seconds per wall second to hold; 0: as fast as the machine allows",
    "clock_rate": "Hz (sim) of /clock",
    "scan_rate": "Hz (sim) of /scan",
    "camera_rate": "Hz (sim) of /camera/image_raw and /camera/camera_info",
    "odom_rate": "Hz (sim) of /odom",
    "ground_truth_rate": "Hz (sim) of /sim/robot_pose",
    "cmd_timeout": "s (sim) without /cmd_vel before the watchdog brakes the base",
    "max_speed": "m/s, commanded linear speed is clamped to this",
    "max_angular_speed": "rad/s, commanded turn rate is clamped to this",
    "max_accel": "m/s^2 of the base (0: no limit)",
    "max_angular_accel": "rad/s^2 of the base (0: no limit)",
    "lift_tolerance_xy": "m, how close to an object's holding pose the robot must be to lift it",
    "lift_tolerance_theta": "rad, and within this heading",
    "robot_height": "m, the base cylinder",
    "wall_height": "m",
    "obstacle_height": "m, static boxes",
    "object_height": "m, object boxes",
    "qr_size": "m, side of the printed QR symbol on each face",
    "qr_center_height": "m, height of the code centre above the floor",
    "reflector_width": "m, width of the retro-reflector strip on each face",
    "reflector_height": "m, height of the strip",
    "laser_height": "m, height of the laser plane",
    "laser_fov": "rad, the laser's field of view (270 deg)",
    "laser_increment": "rad between rays",
    "laser_range_min": "m, closer returns read -inf (REP-117)",
    "laser_range_max": "m, no return within this reads +inf",
    "laser_noise": "m, sigma of the Gaussian range noise",
    "reflector_intensity": "intensity of a return from a reflector strip",
    "surface_intensity": "intensity of a return from any other surface",
    "camera_height": "m, height of camera_optical",
    "image_width": "px",
    "image_height": "px",
    "camera_hfov": "rad, horizontal field of view",
    "camera_near": "m, near clipping plane",
    "camera_far": "m, far clipping plane",
    "camera_renderer": "columns (fast, same images as pybullet's) or tinyrenderer (pybullet's own)",
    "odom_linear_scale_error": "fraction, odometry's linear scale error (sign drawn from the seed)",
    "odom_angular_scale_error": "fraction, odometry's angular scale error",
    "odom_heading_noise": "rad per sqrt(m of travel), heading random walk of the odometry",
    "odom_position_noise": "m per sqrt(m of travel), position random walk of the odometry",
})

# The node's parameters: one per SimConfig field, its default and doc; the type (an integer is
# accepted for a float) is checked on declaration, the ranges and cross-checks by SimConfig.validate.
SPECS: tuple[ParamSpec, ...] = tuple(
    ParamSpec(name, default, PARAM_DOCS[name]) for name, default in config_defaults().items()
)
