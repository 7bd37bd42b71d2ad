"""The executive without ROS: parameters, beliefs, identification of unread reflectors, placement and
the task machine (`Executive`: `on_*` inputs and `tick(now, links)` returning commands)."""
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
           SendGoal,
           goal_key,
)
from .machine import DriverLinks, Executive, Phase
from .params import DEFAULTS, PARAM_DOCS, RANGES, ExecutiveError, ExecutiveParams, params_from

__all__ = [
           "DEFAULTS",
           "PARAM_DOCS",
           "RANGES",
           "Command",
           "DriverLinks",
           "Event",
           "Executive",
           "ExecutiveError",
           "ExecutiveParams",
           "LiftKind",
           "Log",
           "LogLevel",
           "Markers",
           "Outline",
           "Phase",
           "PublishState",
           "RequestCancel",
           "RequestLift",
           "SendGoal",
           "goal_key",
           "params_from",
]
