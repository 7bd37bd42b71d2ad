"""The explorer node's parameters: defaults, ranges, validation (no ROS).

`validate` turns the values the node got into a NodeConfig or raises ParamError with one line
naming the first bad value. Floats accept integers, never booleans.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .mission import MissionConfig
from .planner import CoverMethod


class ParamError(ValueError):
    """A parameter value is out of range or of the wrong type; str() is the one-line reason."""


@dataclass(frozen=True)
class Spec:
    default: float | int | str | bool
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    doc: str = ""


SPECS: dict[str, Spec] = {
    "sensing_radius": Spec(0.8, 0.0, 10.0, True, doc="m, radius within which the laser finds reflectors"),
    "plan_margin": Spec(0.05, 0.0, 1.0, doc="m, tour points are planned for sensing_radius - plan_margin"),
    "robot_radius": Spec(0.2, 0.0, 2.0, True, doc="m, the disk robot (as the driver plans it)"),
    "candidate_spacing": Spec(0.1, 0.0, 1.0, True, doc="m, spacing of the standing positions tried as tour points"),
    "cover_method": Spec("lattice", choices=tuple(m.value for m in CoverMethod),
                         doc="lattice: r*sqrt(2) square lattice moved to standable cells + greedy rest; greedy"),
    "prune_along_path": Spec(False, doc="also drop points the planned legs of the others sense anyway"),
    "approach_distance": Spec(0.6, 0.25, 1.5, doc="m, preferred distance from a candidate face to the robot centre"),
    "approach_attempts": Spec(3, 1, 20, doc="approach poses tried per candidate (blocked, or code not read); "
                                           "also tries of a candidate without a reachable approach pose"),
    "dwell_s": Spec(1.0, 0.0, 60.0, doc="s (ROS time), pause at an approach pose for the camera"),
    "goal_timeout_s": Spec(120.0, 0.0, 3600.0, True, doc="s (ROS time), a goal not reached by then is given up"),
    "status_timeout_s": Spec(5.0, 0.0, 600.0, True, doc="s, a goal with no /driver/status by then is re-sent"),
    "retry_delay_s": Spec(1.0, 0.0, 60.0, doc="s, wait before re-sending an aborted goal"),
    "max_aborts": Spec(2, 0, 100, doc="aborts of one goal in a row before it is given up"),
    "object_settle_s": Spec(2.0, 0.0, 60.0, doc="s, no goal for this long after the recognized set changes "
                                                 "(the driver rebuilds its planner)"),
    "foreign_hold_s": Spec(5.0, 0.0, 600.0, doc="s, no goal is sent while another commander's goal is active, "
                                                "for at most this long after its last status"),
    "candidate_merge_dist": Spec(0.3, 0.0, 5.0, True, doc="m, a candidate this close to one approached is not new"),
    "object_margin": Spec(0.15, 0.0, 2.0, doc="m, a candidate this close to a recognized object is that object"),
    "mop_up_rounds": Spec(2, 0, 20, doc="extra tours for cells still not sensed after the tour"),
    "return_attempts": Spec(3, 1, 100, doc="tries to drive back to the start"),
    "return_tolerance": Spec(0.15, 0.0, 5.0, True, doc="m, farther from the start than this after an interruption: "
                                                         "return again"),
    "tick_rate_hz": Spec(10.0, 0.0, 1000.0, True, doc="Hz (ROS time), mission updates"),
    "coverage_period_s": Spec(1.0, 0.0, 600.0, True, doc="s (ROS time), at most one /exploration/coverage per period"),
    "map_frame": Spec("map", doc="frame of /map, /robot_pose, the candidates and the goals"),
    "state_file": Spec("", doc="JSON file keeping the tour's progress for a restart (docs/restart.md); empty: none"),
}
EMPTY_OK = ("state_file",)  # string parameters that may be empty
# start_pose is declared apart: [x, y, theta] (map), or unset = the first /robot_pose


@dataclass(frozen=True)
class NodeConfig:
    mission: MissionConfig
    start_pose: tuple[float, float, float] | None
    tick_rate_hz: float
    coverage_period_s: float
    map_frame: str
    state_file: str = ""


def defaults() -> dict[str, Any]:
    return {name: spec.default for name, spec in SPECS.items()}


def _check(name: str, spec: Spec, value: object) -> float | int | str | bool:
    if isinstance(spec.default, bool):
        if not isinstance(value, bool):
            raise ParamError(f"parameter {name} must be true or false, got {value!r}")
        return value
    if isinstance(spec.default, str):
        if not isinstance(value, str):
            raise ParamError(f"parameter {name} must be a string, got {value!r}")
        if spec.choices and value not in spec.choices:
            raise ParamError(f"parameter {name} must be one of {', '.join(spec.choices)}, got {value!r}")
        if not value.strip() and name not in EMPTY_OK:
            raise ParamError(f"parameter {name} must not be empty")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParamError(f"parameter {name} must be a number, got {value!r}")
    if isinstance(spec.default, int) and not isinstance(value, int):
        raise ParamError(f"parameter {name} must be an integer, got {value!r}")
    num: float | int = value if isinstance(spec.default, int) else float(value)
    if not math.isfinite(num):
        raise ParamError(f"parameter {name} must be finite, got {value!r}")
    lo_bad = spec.lo is not None and (num <= spec.lo if spec.lo_open else num < spec.lo)
    hi_bad = spec.hi is not None and num > spec.hi
    if lo_bad or hi_bad:
        raise ParamError(f"parameter {name}={value!r} outside {'(' if spec.lo_open else '['}{spec.lo}, {spec.hi}]")
    return num


def parse_start_pose(value: object) -> tuple[float, float, float] | None:
    """None (unset) or a list of 2-3 finite numbers -> (x, y, theta)."""
    if value is None:
        return None
    if isinstance(value, list | tuple) and len(value) in (2, 3) and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
    ):
        return (float(value[0]), float(value[1]), float(value[2]) if len(value) == 3 else 0.0)
    raise ParamError(f"parameter start_pose must be [x, y, theta] (finite numbers, map frame), got {value!r}")


def validate(values: Mapping[str, object], start_pose: object = None) -> NodeConfig:
    """A NodeConfig from these values (missing ones take their defaults), or ParamError."""
    unknown = sorted(set(values) - set(SPECS))
    if unknown:
        raise ParamError(f"unknown parameter(s) {', '.join(unknown)}")
    v = {name: _check(name, spec, values.get(name, spec.default)) for name, spec in SPECS.items()}
    if float(v["plan_margin"]) >= float(v["sensing_radius"]):
        raise ParamError(f"parameter plan_margin={v['plan_margin']} must be below sensing_radius={v['sensing_radius']}")
    mission_fields = set(MissionConfig.__dataclass_fields__)
    kw: dict[str, Any] = {k: val for k, val in v.items() if k in mission_fields}
    kw["cover_method"] = CoverMethod(v["cover_method"])
    return NodeConfig(MissionConfig(**kw), parse_start_pose(start_pose), float(v["tick_rate_hz"]),
                      float(v["coverage_period_s"]), str(v["map_frame"]), str(v["state_file"]))
