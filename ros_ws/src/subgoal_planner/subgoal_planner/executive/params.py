"""The executive's parameters: one specification (default, meaning, allowed range) and its validation.

ROS-free: the node declares `SPECS` with the ROS adapter (`subgoal_ros.params.declare_params`),
the unit tests build `ExecutiveParams` with `params_from`."""
from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from subgoal_common.errors import InputError
from subgoal_common.params import ParamSpec, Range, validate


@dataclass(frozen=True)
class ExecutiveParams:
    """Validated parameters (see PARAM_DOCS for what each means)."""

    scenario: str = "field3"
    library: str = ""
    robot_radius: float = 0.0
    seed: int = 1
    interrupt_while_carrying: bool = True
    decision_period_s: float = 0.25
    goal_timeout_s: float = 120.0
    lift_retries: int = 2
    moved_tolerance_m: float = 0.10
    object_settle_s: float = 2.0
    interrupt_on_candidates: bool = True
    candidate_margin_m: float = 0.3
    identify_timeout_s: float = 60.0
    at_goal_tolerance_m: float = 0.03
    at_goal_tolerance_deg: float = 4.0
    plan_online: bool = True
    plan_budget_s: float = 2.0
    plan_distance_m: float = 0.0


DEFAULTS: dict[str, Any] = {f.name: f.default for f in fields(ExecutiveParams)}
# What each parameter means (docs/parameters.md is generated from this and DEFAULTS).
PARAM_DOCS: dict[str, str] = {
    "scenario": "scenario name or YAML path: the robot radius; the library must have been built for it "
                "(checked); not given: the simulator's",
    "library": "subgoal library file (.npz); empty: every object straight to its goal, no intermediate goals; "
               "not given: the one the explorer keeps (a restart)",
    "robot_radius": "m; 0: the scenario's",
    "seed": "seed of the executive's random choices (numpy Generator); not given: the simulator's",
    "interrupt_while_carrying": "a new object interrupts a transfer: the load is set down at the next free place",
    "decision_period_s": "s (ROS time: sim time under use_sim_time), period of the decision loop",
    "goal_timeout_s": "s (ROS time) the driver has a goal (after its first status) before it is given up",
    "lift_retries": "re-approaches after a refused lift before that move is given up (and banned)",
    "moved_tolerance_m": "m, perceived displacement of an object we placed that counts as moved by someone else",
    "object_settle_s": "s (ROS time) a newly recognized object's estimate settles before it is used",
    "interrupt_on_candidates": "a reflector candidate of an unrecognized object seen during a transfer: the robot "
                               "goes to read its code (before lifting: at once; while carrying: after the transfer, or "
                               "at once with the load carried back when it stands at the target)",
    "candidate_margin_m": ("m, a candidate this close to a recognized (or the carried) object belongs to it; "
                           "one this close to the carried object at its target sends the load back"),
    "identify_timeout_s": "s (ROS time) to read a candidate's code before it is given up",
    "at_goal_tolerance_m": "m, an object perceived this close to its goal (and within at_goal_tolerance_deg) counts as "
                           "there: a perceived pose is never exact, and re-placing it would cost travel, or be "
                           "impossible once the next object stands on its holding pose (default: above perception's "
                           "p95 error, below the task's 5 cm / 5 deg)",
    "at_goal_tolerance_deg": "deg, the angle part of at_goal_tolerance_m",
    "plan_online": "with a library: plan a series at run time (rearrangement planner, eqs. 1-6 on its plan) when "
                   "the library has none for the recognized set, and add it to the library file",
    "plan_budget_s": "s (wall) the planner may take for one online series (the best plan found by then)",
    "plan_distance_m": "also plan online when the library's nearest intermediate goal is farther than this from "
                       "the believed state (library metric: m, and rad x 0.1 m); 0: only when the set is missing",
}
POSITIVE = Range(0.0, None, lo_open=True)
NON_NEGATIVE = Range(0.0, None)
RANGES: dict[str, Range] = {
    **{name: POSITIVE for name in ("decision_period_s", "goal_timeout_s", "moved_tolerance_m", "object_settle_s",
                                   "candidate_margin_m", "identify_timeout_s", "at_goal_tolerance_m",
                                   "at_goal_tolerance_deg", "plan_budget_s")},
    "plan_distance_m": NON_NEGATIVE,
    "robot_radius": NON_NEGATIVE,
    "lift_retries": NON_NEGATIVE,
}
# The one specification the node declares (read-only: the executive reads them once at start).
SPECS: tuple[ParamSpec, ...] = tuple(ParamSpec(name, default, PARAM_DOCS[name], RANGES.get(name),
                                               allow_empty=name == "library")
                                     for name, default in DEFAULTS.items())


def params_from(values: dict[str, Any]) -> ExecutiveParams:
    """Validated parameters from raw values (missing ones take their default); InputError names the
    first bad one. An integer is accepted for a float."""
    v: dict[str, Any] = validate(SPECS, values, strict=True)
    if v["library"] and not Path(str(v["library"])).is_file():
        raise InputError(f"parameter library = {v['library']!r}: no such file", "parameter")
    return ExecutiveParams(**v)
