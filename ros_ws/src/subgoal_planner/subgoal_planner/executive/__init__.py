"""The executive without ROS: parameters, beliefs, identification of unread reflectors, placement and
the task machine (`Executive`: `on_*` inputs and `tick(now, links)` returning commands)."""
from subgoal_common.errors import InputError

from .commands import (
    Command,
    Event,
    LiftKind,
    Log,
    LogLevel,
    Markers,
    Outline,
    PublishState,
    RequestCancel,
    RequestLift,
    SaveLibrary,
    SendGoal,
    goal_key,
)
from .machine import DriverLinks, Executive, Phase
from .params import DEFAULTS, PARAM_DOCS, RANGES, SPECS, ExecutiveParams, params_from

__all__ = ["DEFAULTS", "PARAM_DOCS", "RANGES", "SPECS", "Command", "DriverLinks", "Event", "Executive",
           "ExecutiveParams", "InputError", "LiftKind", "Log", "LogLevel", "Markers", "Outline", "Phase",
           "PublishState", "RequestCancel", "RequestLift", "SaveLibrary", "SendGoal", "goal_key", "params_from"]
