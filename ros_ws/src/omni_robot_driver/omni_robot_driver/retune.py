"""Run-time parameter changes of the driver, applied to its core (no ROS).

`DriverNode` hands an accepted change (`subgoal_ros.params.RuntimeParams`) to `retune`: the core's
settings are rebuilt from the new values, read where they are used from then on (timeouts, stall and
replan rules, the unknown-obstacle layer), and the path being followed takes the new control settings
(speeds, accelerations, gains, tolerances) at its next step, the carrying ones when loaded.
"""
from __future__ import annotations

from .core import CoreConfig, DriverCore
from .params import DriverParams


def retune(core: DriverCore, params: DriverParams) -> CoreConfig:
    """Give `core` the settings of `params` (same robot radius and initial pose); the new settings."""
    cfg = CoreConfig.from_params(params, core.cfg.robot_radius, core.cfg.initial_pose)
    core.cfg = cfg
    act = core.active
    if act is not None and act.follower is not None:
        act.follower.retune(cfg.carry_control if core.book.carried is not None else cfg.control)
    return cfg
