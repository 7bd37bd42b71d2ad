"""A run-time parameter change reaches the driver's core: a lower maximum speed set while a path is
followed slows the robot on that path (closed loop on the simulator's world, no ROS), and the goal is
still reached."""
from __future__ import annotations

import math

import numpy as np
from driver_harness import ClosedLoop
from omni_robot_driver.goals import GoalState
from omni_robot_driver.params import SPECS, parse_params
from omni_robot_driver.retune import retune
from subgoal_common.scenario import load_scenario


def speeds(loop: ClosedLoop, since: float, window: float = 0.2) -> list[float]:
    """Ground-truth speeds (m/s) over `window` s of the run's record after `since` (s)."""
    t = np.array(loop.rec.t)
    xy = np.array([p[:2] for p in loop.rec.truth])
    keep = t > since
    t, xy = t[keep], xy[keep]
    out = []
    for i in range(len(t)):
        j = int(np.searchsorted(t, t[i] + window))
        if j < len(t):
            out.append(float(np.hypot(*(xy[j] - xy[i])) / (t[j] - t[i])))
    return out


def test_max_speed_lowered_while_following_slows_the_robot_on_that_path() -> None:
    loop = ClosedLoop(load_scenario("field3"))
    try:
        key = loop.goal(2.3, 0.5, math.pi)  # about 2 m along the bottom of the field
        while max(speeds(loop, 0.0), default=0.0) < 0.3:
            loop.run_for(0.1)
            assert loop.world.time_ns < 20e9, "the robot never got above 0.3 m/s"
        before = loop.core.active
        t_set = loop.world.time_ns * 1e-9
        cfg = retune(loop.core, parse_params({"max_speed": 0.1, "carry_max_speed": 0.1}))
        assert loop.core.cfg is cfg and cfg.control.max_speed == 0.1 and loop.core.active is before
        loop.run_for(3.0)
        slow = speeds(loop, t_set + 1.0)  # 1 s to brake from 0.4 m/s
        assert slow and max(slow) < 0.11, max(slow)
        assert loop.last_status(key) is not None and loop.last_status(key).state is GoalState.ACTIVE  # type: ignore[union-attr]
        st = loop.run_until_final(key, 60.0)
        assert st.state is GoalState.REACHED, st
    finally:
        loop.close()


def test_the_settable_parameters_are_the_ones_the_core_takes_at_run_time() -> None:
    settable = {s.name for s in SPECS if not s.read_only}
    assert {"max_speed", "carry_max_speed", "position_gain", "goal_tolerance_xy", "stall_timeout"} <= settable
    assert not settable & {"scenario", "initial_pose", "robot_radius", "control_rate", "scan_sigma", "state_file"}
