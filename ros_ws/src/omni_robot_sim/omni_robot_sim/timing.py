"""The simulator's loop timing (no ROS): when the loop timer wakes, how many physics steps a call
may run, and the sim-time schedules of the published streams."""

from __future__ import annotations

from .config import SimConfig

LOOP_PERIOD = 0.001  # s wall; the timer is always due when the sim runs unthrottled
# throttled: about this many physics steps per loop call (a call with nothing to do costs an
# executor wake-up: at 4x real time a 1 ms timer woke 1000 times a second for 400 steps)
STEPS_PER_THROTTLED_CALL = 2
MAX_STEPS_PER_CALL = 5  # physics steps per loop call: bounds the sim-time latency of commands (50 ms)
MAX_CALL_WALL = 0.004  # s; an unthrottled call returns after this much wall time anyway
MAX_BACKLOG_WALL = 0.1  # s; a throttled sim further behind than this re-anchors instead of bursting


class Every:
    """A sim-time schedule: due at t0, t0 + period, ... (skipping missed slots, never bursting)."""

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = max(1, round(1e9 / rate_hz))
        self.next_ns = 0

    def due(self, now_ns: int) -> bool:
        if now_ns < self.next_ns:
            return False
        self.next_ns += self.period_ns
        if self.next_ns <= now_ns:
            self.next_ns = now_ns + self.period_ns
        return True


def loop_period(cfg: SimConfig) -> float:
    """Wall seconds between loop calls: LOOP_PERIOD unthrottled; throttled, the wall time of
    STEPS_PER_THROTTLED_CALL physics steps (never below LOOP_PERIOD)."""
    if cfg.real_time_factor <= 0.0:
        return LOOP_PERIOD
    return max(LOOP_PERIOD, STEPS_PER_THROTTLED_CALL * cfg.physics_dt / cfg.real_time_factor)
