"""The driver node's parameters: one table of defaults and ranges, and its validator (no ROS).

The node declares one ROS parameter per entry of `SPECS` (`subgoal_ros.params.declare_params`)
and builds a `DriverParams` with `parse_params`; the first bad value raises `InputError` whose
text is the one-line reason the node prints before exiting with code 2. Floats accept integers, never
booleans. `use_sim_time` is not in this table: it is rclpy's own parameter (the node defaults
it to true).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from subgoal_common.errors import InputError
from subgoal_common.params import Kind, ParamSpec, Range, settable
from subgoal_common.params import validate as check_all

_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('scenario', 'field3', "scenario name or YAML path: robot radius and start pose (nothing else is read); "
              "not given: the simulator's"),
    ParamSpec("initial_pose", (), "[x, y, theta] of the robot in map at odom (0, 0, 0); empty: the scenario's start",
              kind=Kind.FLOATS, length=(0, 3)),
    ParamSpec('robot_radius', 0.0, "m; 0: the scenario's robot radius", Range(0.0, 5.0)),
    ParamSpec('control_rate', 20.0, 'Hz (sim time) of the controller and /cmd_vel', Range(1.0, 200.0)),
    ParamSpec('max_speed', 0.4, 'm/s, empty robot', Range(0.0, 2.0, lo_open=True)),
    ParamSpec('carry_max_speed', 0.25, 'm/s, robot carrying an object', Range(0.0, 2.0, lo_open=True)),
    ParamSpec('max_angular_speed', 1.0, 'rad/s', Range(0.0, 5.0, lo_open=True)),
    ParamSpec('max_accel', 0.5, 'm/s^2', Range(0.0, 10.0, lo_open=True)),
    ParamSpec('max_angular_accel', 2.0, 'rad/s^2', Range(0.0, 50.0, lo_open=True)),
    ParamSpec('goal_tolerance_xy', 0.005, 'm, the goal is reached within this distance', Range(0.001, 0.5)),
    ParamSpec('goal_tolerance_yaw', math.radians(1.0), 'rad, and within this heading error', Range(0.001, 0.5)),
    ParamSpec('position_gain', 2.0, '1/s, P gain on position near stops and the goal', Range(0.0, 20.0, lo_open=True)),
    ParamSpec('heading_gain', 2.5, '1/s, P gain on heading', Range(0.0, 20.0, lo_open=True)),
    ParamSpec('cross_track_gain', 3.0, '1/s, P gain on the distance from the path', Range(0.0, 20.0, lo_open=True)),
    ParamSpec('corner_deviation', 0.015,
              'm, overshoot allowed past a corner: sets the corner speeds', Range(0.001, 0.2)),
    ParamSpec('min_speed', 0.02, 'm/s, floor of the along-path speed before a stop (no creeping)', Range(0.0, 0.2)),
    ParamSpec('pose_timeout', 0.5, 's (sim), the base is stopped when the pose is older than this', Range(0.05, 10.0)),
    ParamSpec('stall_timeout', 6.0, "s (sim) without progress before replanning, then 'blocked'", Range(0.5, 120.0)),
    ParamSpec('stall_distance', 0.02, 'm of remaining path that count as progress', Range(0.001, 1.0)),
    ParamSpec('replan_interval', 0.5, 's (sim), least time between two replans on object updates', Range(0.0, 60.0)),
    ParamSpec('object_move_threshold', 0.02, 'm (and 0.05 rad): an object update this large replans', Range(0.0, 1.0)),
    ParamSpec('rescue_radius', 0.06, 'm, how far a start/goal may be moved to reach the cell grid', Range(0.0, 0.5)),
    ParamSpec('unknown_obstacle_range', 1.0,
              'm; at a stall, laser returns this close to the robot that no wall or known object explains are '
              'obstacles for the replan (0: off)', Range(0.0, 10.0)),
    ParamSpec('unknown_obstacle_margin', 0.03,
              'm; a laser return farther than this from every wall and known object is unexplained', Range(0.005, 0.5)),
    ParamSpec('unknown_obstacle_keep', 30.0,
              's (sim) the unknown obstacles seen at a stall are planned around (later goals too), unless a known '
              'object comes to explain them', Range(0.0, 3600.0)),
    ParamSpec('unknown_ahead', False,
              'replan a followed path at once when a new scan shows unexplained returns within unknown_path_margin '
              'of the footprint along the rest of it (off: only at a stall; see the driver core for why off)'),
    ParamSpec('unknown_path_margin', 0.01,
              'm; with unknown_ahead, unexplained returns this close to the footprint somewhere on the rest of the '
              'path are in the way', Range(0.0, 0.5)),
    ParamSpec('pose_rate', 20.0, 'Hz (sim), /robot_pose at most this often (on odometry stamps); 0: one per '
              'odometry message', Range(0.0, 1000.0)),
    ParamSpec('status_rate', 2.0, 'Hz (sim), progress updates of an active goal on /driver/status', Range(0.1, 100.0)),
    ParamSpec('lift_timeout', 5.0,
              "s (wall), how long /driver/lift waits for the simulator's /lift", Range(0.1, 120.0)),
    ParamSpec('scan_sigma', 0.01, 'm, range noise of a scan point against the map', Range(0.0, 1.0, lo_open=True)),
    ParamSpec('scan_gate', 0.1, 'm, points further from the map than this are outliers (first pass)', Range(0.01, 1.0)),
    ParamSpec('scan_min_points', 30, 'inliers a scan needs to correct the pose', Range(3, 100000)),
    ParamSpec('scan_effective_points', 50,
              'information of a scan capped at this many independent points', Range(1, 100000)),
    ParamSpec('scan_object_margin', 0.05, 'm, points this close to a known object are not matched', Range(0.0, 1.0)),
    ParamSpec('scan_max_correction', 0.25,
              'm (and rad), larger corrections of one scan are refused', Range(0.001, 5.0)),
    ParamSpec('odom_noise_per_m', 0.03, 'odometry position sigma per metre travelled', Range(0.0, 1.0)),
    ParamSpec('odom_noise_per_rad', 0.03, 'odometry heading sigma per radian turned (and per metre)', Range(0.0, 1.0)),
    ParamSpec('init_search_xy', 0.15, 'm, half-width of the start-up correlative search (0: off)', Range(0.0, 2.0)),
    ParamSpec('init_search_yaw', 0.15, 'rad, half-width of the start-up search in heading', Range(0.0, math.pi)),
    ParamSpec('warn_throttle', 2.0, 's (wall), one warning per kind of bad input per this period', Range(0.0, 3600.0)),
    # restart
    ParamSpec("state_file", "", "JSON file keeping what a restarted driver needs (docs/restart.md); "
              "empty: none (a restart then takes it from the graph)",
              allow_empty=True),
)
# settable at run time (`ros2 param set /driver max_speed 0.3`): the core takes the new value at its next control
# tick (speeds, accelerations, gains, tolerances: also on the path being followed), its next plan (stall_*) or its
# next use (the rest). The others are structural (the scenario, the control rate, the localiser's model, the
# planner's grid) and stay read-only, as their descriptors say.
RUNTIME = (
    "max_speed", "carry_max_speed", "max_angular_speed", "max_accel", "max_angular_accel", "goal_tolerance_xy",
    "goal_tolerance_yaw", "position_gain", "heading_gain", "cross_track_gain", "corner_deviation", "min_speed",
    "pose_timeout", "stall_timeout", "stall_distance", "replan_interval", "object_move_threshold",
    "unknown_obstacle_range", "unknown_obstacle_margin", "unknown_obstacle_keep", "unknown_ahead",
    "unknown_path_margin", "status_rate", "lift_timeout", "warn_throttle",
)
SPECS = settable(_SPECS, RUNTIME)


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
    unknown_ahead: bool
    unknown_path_margin: float
    pose_rate: float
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
    """Parameter name -> default, in declaration order."""
    return {spec.name: (list(spec.default) if isinstance(spec.default, tuple) else spec.default) for spec in SPECS}


def parse_params(values: Mapping[str, Any]) -> DriverParams:
    """Check every value against `SPECS`; raise InputError naming the first bad one."""
    checked: dict[str, Any] = check_all(SPECS, values)
    params = DriverParams(**checked)
    if params.carry_max_speed > params.max_speed:
        raise InputError(f"parameter carry_max_speed = {params.carry_max_speed!r}: must not exceed max_speed "
                         f"({params.max_speed:g})", "parameter")
    return params


assert [f.name for f in fields(DriverParams)] == [s.name for s in SPECS], "DriverParams and SPECS: the same names"
