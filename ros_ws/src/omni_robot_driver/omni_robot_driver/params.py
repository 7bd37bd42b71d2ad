"""The driver node's parameters: one table of defaults and ranges, and its validator (no ROS).

The node declares one ROS parameter per entry of `SPECS` (same name, same default) and builds
a `DriverParams` with `parse_params`; the first bad value raises `ParamError` whose text is the
one-line reason the node prints before exiting with code 2. Floats accept integers, never
booleans. `use_sim_time` is not in this table: it is rclpy's own parameter (the node defaults
it to true).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any


class ParamError(ValueError):
    """A parameter value is of the wrong type or out of range; str() is the one-line reason."""


@dataclass(frozen=True)
class Spec:
    """Default and allowed range of one parameter (bounds inclusive unless `lo_open`)."""

    default: float | int | str | tuple[float, ...]
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    doc: str = ""


SPECS: Mapping[str, Spec] = MappingProxyType({
    # the robot and where it starts
    "scenario": Spec("field3", doc="scenario name or YAML path: robot radius and start pose (nothing else is read)"),
    "initial_pose": Spec((), doc="[x, y, theta] of the robot in map at odom (0, 0, 0); empty: the scenario's start"),
    "robot_radius": Spec(0.0, 0.0, 5.0, doc="m; 0: the scenario's robot radius"),
    # control
    "control_rate": Spec(20.0, 1.0, 200.0, doc="Hz (sim time) of the controller and /cmd_vel"),
    "max_speed": Spec(0.4, 0.0, 2.0, True, doc="m/s, empty robot"),
    "carry_max_speed": Spec(0.25, 0.0, 2.0, True, doc="m/s, robot carrying an object"),
    "max_angular_speed": Spec(1.0, 0.0, 5.0, True, doc="rad/s"),
    "max_accel": Spec(0.5, 0.0, 10.0, True, doc="m/s^2"),
    "max_angular_accel": Spec(2.0, 0.0, 50.0, True, doc="rad/s^2"),
    "goal_tolerance_xy": Spec(0.005, 0.001, 0.5, doc="m, the goal is reached within this distance"),
    "goal_tolerance_yaw": Spec(math.radians(1.0), 0.001, 0.5, doc="rad, and within this heading error"),
    "position_gain": Spec(2.0, 0.0, 20.0, True, doc="1/s, P gain on position near stops and the goal"),
    "heading_gain": Spec(2.5, 0.0, 20.0, True, doc="1/s, P gain on heading"),
    "cross_track_gain": Spec(3.0, 0.0, 20.0, True, doc="1/s, P gain on the distance from the path"),
    "corner_deviation": Spec(0.015, 0.001, 0.2, doc="m, overshoot allowed past a corner: sets the corner speeds"),
    "min_speed": Spec(0.02, 0.0, 0.2, doc="m/s, floor of the along-path speed before a stop (no creeping)"),
    "pose_timeout": Spec(0.5, 0.05, 10.0, doc="s (sim), the base is stopped when the pose is older than this"),
    # planning and supervision
    "stall_timeout": Spec(6.0, 0.5, 120.0, doc="s (sim) without progress before replanning, then 'blocked'"),
    "stall_distance": Spec(0.02, 0.001, 1.0, doc="m of remaining path that count as progress"),
    "replan_interval": Spec(0.5, 0.0, 60.0, doc="s (sim), least time between two replans on object updates"),
    "object_move_threshold": Spec(0.02, 0.0, 1.0, doc="m (and 0.05 rad): an object update this large replans"),
    "rescue_radius": Spec(0.06, 0.0, 0.5, doc="m, how far a start/goal may be moved to reach the cell grid"),
    "unknown_obstacle_range": Spec(1.0, 0.0, 10.0, doc="m; at a stall, laser returns this close to the robot that no "
                                   "wall or known object explains are obstacles for the replan (0: off)"),
    "unknown_obstacle_margin": Spec(0.03, 0.005, 0.5, doc="m; a laser return farther than this from every wall "
                                    "and known object is unexplained"),
    "unknown_obstacle_keep": Spec(30.0, 0.0, 3600.0, doc="s (sim) the unknown obstacles seen at a stall are planned "
                                  "around (later goals too), unless a known object comes to explain them"),
    "status_rate": Spec(2.0, 0.1, 100.0, doc="Hz (sim), progress updates of an active goal on /driver/status"),
    "lift_timeout": Spec(5.0, 0.1, 120.0, doc="s (wall), how long /driver/lift waits for the simulator's /lift"),
    # localisation
    "scan_sigma": Spec(0.01, 0.0, 1.0, True, doc="m, range noise of a scan point against the map"),
    "scan_gate": Spec(0.1, 0.01, 1.0, doc="m, points further from the map than this are outliers (first pass)"),
    "scan_min_points": Spec(30, 3, 100000, doc="inliers a scan needs to correct the pose"),
    "scan_effective_points": Spec(50, 1, 100000, doc="information of a scan capped at this many independent points"),
    "scan_object_margin": Spec(0.05, 0.0, 1.0, doc="m, points this close to a known object are not matched"),
    "scan_max_correction": Spec(0.25, 0.001, 5.0, doc="m (and rad), larger corrections of one scan are refused"),
    "odom_noise_per_m": Spec(0.03, 0.0, 1.0, doc="odometry position sigma per metre travelled"),
    "odom_noise_per_rad": Spec(0.03, 0.0, 1.0, doc="odometry heading sigma per radian turned (and per metre)"),
    "init_search_xy": Spec(0.15, 0.0, 2.0, doc="m, half-width of the start-up correlative search (0: off)"),
    "init_search_yaw": Spec(0.15, 0.0, math.pi, doc="rad, half-width of the start-up search in heading"),
    "warn_throttle": Spec(2.0, 0.0, 3600.0, doc="s (wall), one warning per kind of bad input per this period"),
    # restart
    "state_file": Spec("", doc="JSON file keeping what a restarted driver needs (docs/restart.md); empty: none"),
})
EMPTY_OK = ("state_file",)  # string parameters that may be empty


@dataclass(frozen=True)
class DriverParams:
    """Validated parameter values (see `SPECS` for meaning and units)."""

    scenario: str
    initial_pose: tuple[float, ...]
    robot_radius: float
    control_rate: float
    max_speed: float
    carry_max_speed: float
    max_angular_speed: float
    max_accel: float
    max_angular_accel: float
    goal_tolerance_xy: float
    goal_tolerance_yaw: float
    position_gain: float
    heading_gain: float
    cross_track_gain: float
    corner_deviation: float
    min_speed: float
    pose_timeout: float
    stall_timeout: float
    stall_distance: float
    replan_interval: float
    object_move_threshold: float
    rescue_radius: float
    unknown_obstacle_range: float
    unknown_obstacle_margin: float
    unknown_obstacle_keep: float
    status_rate: float
    lift_timeout: float
    scan_sigma: float
    scan_gate: float
    scan_min_points: int
    scan_effective_points: int
    scan_object_margin: float
    scan_max_correction: float
    odom_noise_per_m: float
    odom_noise_per_rad: float
    init_search_xy: float
    init_search_yaw: float
    warn_throttle: float
    state_file: str


def defaults() -> dict[str, Any]:
    """Parameter name -> default, in declaration order (what the node declares)."""
    return {name: (list(spec.default) if isinstance(spec.default, tuple) else spec.default)
            for name, spec in SPECS.items()}


def _number(name: str, value: Any, spec: Spec) -> float | int:
    kind = type(spec.default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParamError(f"parameter {name} = {value!r}: must be a number ({spec.doc})")
    if kind is int:
        if not isinstance(value, int):
            raise ParamError(f"parameter {name} = {value!r}: must be an integer ({spec.doc})")
    elif not math.isfinite(value):
        raise ParamError(f"parameter {name} = {value!r}: must be a finite number ({spec.doc})")
    lo_bad = spec.lo is not None and (value <= spec.lo if spec.lo_open else value < spec.lo)
    hi_bad = spec.hi is not None and value > spec.hi
    if lo_bad or hi_bad:
        lo = "(" if spec.lo_open else "["
        raise ParamError(f"parameter {name} = {value!r}: must be in {lo}{spec.lo:g}, {spec.hi:g}] ({spec.doc})")
    return value if kind is int else float(value)


def parse_params(values: Mapping[str, Any]) -> DriverParams:
    """Check every value against `SPECS`; raise ParamError naming the first bad one."""
    out: dict[str, Any] = {}
    for name, spec in SPECS.items():
        value = values.get(name, spec.default)
        if isinstance(spec.default, str):
            if not isinstance(value, str) or (not value.strip() and name not in EMPTY_OK):
                raise ParamError(f"parameter {name} = {value!r}: must be a non-empty string ({spec.doc})")
            out[name] = value.strip()
        elif isinstance(spec.default, tuple):
            seq = list(value) if isinstance(value, list | tuple) else None
            if seq is None or any(isinstance(v, bool) or not isinstance(v, int | float) for v in seq):
                raise ParamError(f"parameter {name} = {value!r}: must be a list of numbers ({spec.doc})")
            if len(seq) not in (0, 3) or not all(math.isfinite(v) for v in seq):
                raise ParamError(f"parameter {name} = {value!r}: must be empty or 3 finite numbers ({spec.doc})")
            out[name] = tuple(float(v) for v in seq)
        else:
            out[name] = _number(name, value, spec)
    params = DriverParams(**out)
    if params.carry_max_speed > params.max_speed:
        raise ParamError(f"parameter carry_max_speed = {params.carry_max_speed!r}: must not exceed max_speed "
                         f"({params.max_speed:g})")
    return params


assert [f.name for f in fields(DriverParams)] == list(SPECS), "DriverParams and SPECS must list the same names"
