"""A publication rate on message stamps (no ROS): which of a faster stream's messages to pass on.

The driver localises every odometry message (50 Hz sim) but publishes `/robot_pose` at
`pose_rate`: each subscriber (perception, explorer, executive, the recorder) pays an executor
wake-up per message, and none of them needs more than the control rate.
"""

from __future__ import annotations


class StampRate:
    """Due at the first stamp, then at stamp slots one period apart (a message at or after its
    slot passes, and the next slot is one period later; missed slots are skipped, never made up),
    so on average at most `rate_hz`. Rate 0 passes every message. A stamp going back (a restarted
    clock) starts the slots again."""

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = 0 if rate_hz <= 0.0 else max(1, round(1e9 / rate_hz))
        self._next_ns: int | None = None

    def due(self, stamp_ns: int) -> bool:
        """True if the message stamped `stamp_ns` is to be passed on."""
        if self.period_ns == 0:
            return True
        nxt = self._next_ns
        if nxt is not None and nxt - self.period_ns <= stamp_ns < nxt:
            return False  # inside the current slot (a stamp before it: the clock went back)
        nxt = stamp_ns + self.period_ns if nxt is None or stamp_ns < nxt - self.period_ns else nxt + self.period_ns
        if nxt <= stamp_ns:
            nxt = stamp_ns + self.period_ns
        self._next_ns = nxt
        return True
