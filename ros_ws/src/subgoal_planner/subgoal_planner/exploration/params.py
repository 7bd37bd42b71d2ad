"""The explorer node's parameters: defaults, ranges, validation (no ROS).

One `ParamSpec` table (`SPECS`: what the node declares and tools/param_docs.py documents);
`validate` turns the values the node got into a NodeConfig or raises InputError with one line
naming the first bad value. Floats accept integers, never booleans.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from subgoal_common.errors import InputError
from subgoal_common.params import Kind, ParamSpec, Range
from subgoal_common.params import validate as check_all

from .mission import MissionConfig
from .planner import CoverMethod

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('sensing_radius', 0.8,
              'm, radius within which the laser finds reflectors', Range(0.0, 10.0, lo_open=True)),
    ParamSpec('plan_margin', 0.05, 'm, tour points are planned for sensing_radius - plan_margin', Range(0.0, 1.0)),
    ParamSpec('robot_radius', 0.2, "m, the disk robot (as the driver plans it); not given: the simulator's scenario's",
              Range(0.0, 2.0, lo_open=True)),
    ParamSpec('candidate_spacing', 0.1,
              'm, spacing of the standing positions tried as tour points', Range(0.0, 1.0, lo_open=True)),
    ParamSpec('cover_method', 'lattice',
              'lattice: r*sqrt(2) square lattice moved to standable cells + greedy rest; greedy',
              choices=tuple(m.value for m in CoverMethod)),
    ParamSpec('prune_along_path', False, 'also drop points the planned legs of the others sense anyway'),
    ParamSpec('approach_distance', 0.6,
              'm, preferred distance from a candidate face to the robot centre', Range(0.25, 1.5)),
    ParamSpec('approach_attempts', 3,
              'approach poses tried per candidate (blocked, or code not read); also tries of a candidate without a '
              'reachable approach pose', Range(1, 20)),
    ParamSpec('dwell_s', 1.0, 's (ROS time), pause at an approach pose for the camera', Range(0.0, 60.0)),
    ParamSpec('goal_timeout_s', 120.0,
              's (ROS time), a goal not reached by then is given up', Range(0.0, 3600.0, lo_open=True)),
    ParamSpec('status_timeout_s', 5.0,
              's, a goal with no /driver/status by then is re-sent', Range(0.0, 600.0, lo_open=True)),
    ParamSpec('retry_delay_s', 1.0, 's, wait before re-sending an aborted goal', Range(0.0, 60.0)),
    ParamSpec('max_aborts', 2, 'aborts of one goal in a row before it is given up', Range(0, 100)),
    ParamSpec('object_settle_s', 2.0,
              's, no goal for this long after the recognized set changes (the driver rebuilds its planner)',
              Range(0.0, 60.0)),
    ParamSpec('foreign_hold_s', 5.0,
              "s, no goal is sent while another commander's goal is active, for at most this long after its last "
              'status', Range(0.0, 600.0)),
    ParamSpec('candidate_merge_dist', 0.3,
              'm, a candidate this close to one approached is not new', Range(0.0, 5.0, lo_open=True)),
    ParamSpec('object_margin', 0.15,
              'm, a candidate this close to a recognized object is that object', Range(0.0, 2.0)),
    ParamSpec('mop_up_rounds', 2, 'extra tours for cells still not sensed after the tour', Range(0, 20)),
    ParamSpec('return_attempts', 3, 'tries to drive back to the start', Range(1, 100)),
    ParamSpec('return_tolerance', 0.15,
              'm, farther from the start than this after an interruption: return again', Range(0.0, 5.0, lo_open=True)),
    ParamSpec('tick_rate_hz', 10.0, 'Hz (ROS time), mission updates', Range(0.0, 1000.0, lo_open=True)),
    ParamSpec('coverage_period_s', 1.0,
              's (ROS time), at most one /exploration/coverage per period', Range(0.0, 600.0, lo_open=True)),
    ParamSpec('map_frame', 'map', 'frame of /map, /robot_pose, the candidates and the goals'),
    ParamSpec("state_file", "", "JSON file keeping the tour's progress for a restart (docs/restart.md); "
              "empty: none (a restart then takes it from the graph)",
              allow_empty=True),
    ParamSpec('start_pose', None, '[x, y, theta] in map; unset: the one the executive keeps, else the first '
              '/robot_pose',
              kind=Kind.FLOATS,
              length=(2, 3)),
)
_START = SPECS[-1]


@dataclass(frozen=True)
class NodeConfig:
    mission: MissionConfig
    start_pose: tuple[float, float, float] | None
    tick_rate_hz: float
    coverage_period_s: float
    map_frame: str
    state_file: str = ""


def defaults() -> dict[str, Any]:
    return {s.name: s.default for s in SPECS}


def parse_start_pose(value: object) -> tuple[float, float, float] | None:
    """None (unset) or a list of 2-3 finite numbers -> (x, y, theta)."""
    pose = _START.check(value)
    if pose is None:
        return None
    assert isinstance(pose, tuple)
    return (float(pose[0]), float(pose[1]), float(pose[2]) if len(pose) == 3 else 0.0)


def validate(values: Mapping[str, object], start_pose: object = None) -> NodeConfig:
    """A NodeConfig from these values (missing ones take their defaults), or InputError."""
    merged = dict(values)
    if start_pose is not None:
        merged["start_pose"] = start_pose
    v: dict[str, Any] = check_all(SPECS, merged, strict=True)
    if float(v["plan_margin"]) >= float(v["sensing_radius"]):
        raise InputError(f"parameter plan_margin = {v['plan_margin']}: must be below sensing_radius "
                         f"({v['sensing_radius']})", "parameter")
    mission_fields = set(MissionConfig.__dataclass_fields__)
    kw: dict[str, Any] = {k: val for k, val in v.items() if k in mission_fields}
    kw["cover_method"] = CoverMethod(v["cover_method"])
    return NodeConfig(MissionConfig(**kw), parse_start_pose(v["start_pose"]), float(v["tick_rate_hz"]),
                      float(v["coverage_period_s"]), str(v["map_frame"]), str(v["state_file"]))
