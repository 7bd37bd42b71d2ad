"""The executive without ROS: parameters, beliefs, identification of unread reflectors, placement,
moving aside, the watchdog and the task machine (`Executive`: `on_*` inputs and `tick(now, links)`
returning commands; its layers are listed in `base.py`)."""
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
from .machine import Executive
from .params import DEFAULTS, PARAM_DOCS, RANGES, SPECS, ExecutiveParams, params_from
from .task import DriverLinks, Phase

__all__ = ["DEFAULTS", "PARAM_DOCS", "RANGES", "SPECS", "Command", "DriverLinks", "Event", "Executive",
           "ExecutiveParams", "InputError", "LiftKind", "Log", "LogLevel", "Markers", "Outline", "Phase",
           "PublishState", "RequestCancel", "RequestLift", "SaveLibrary", "SendGoal", "goal_key", "params_from"]
