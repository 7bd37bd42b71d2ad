"""Counters of what the node saw and refused, and warnings throttled per reason (no ROS)."""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable, Iterable

import numpy as np

CATEGORIES = ("rejected", "bad_scans", "bad_images", "bad_stamps", "bad_poses", "bad_inputs", "dropped")


class Stats:
    """`count(category, reason)`; `warn(category, reason, detail)` returns the line to log, or None
    while that (category, reason) was already warned about in the last `throttle_s` seconds
    (the next line then says how many were suppressed)."""

    def __init__(self, throttle_s: float = 5.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.throttle_s = throttle_s
        self._clock = clock
        self.counters: dict[str, Counter[str]] = {c: Counter() for c in CATEGORIES}
        self.totals: Counter[str] = Counter()
        self._last_warn: dict[tuple[str, str], float] = {}
        self._suppressed: Counter[tuple[str, str]] = Counter()
        self.version = 0

    def bump(self, name: str, n: int = 1) -> None:
        """A plain total (decoded, frames, scans, ...)."""
        self.totals[name] += n
        self.version += 1

    def count(self, category: str, reason: str) -> None:
        self.counters.setdefault(category, Counter())[reason] += 1
        self.version += 1

    def warn(self, category: str, reason: str, detail: str) -> str | None:
        self.count(category, reason)
        key = (category, reason)
        now = self._clock()
        last = self._last_warn.get(key)
        if last is not None and now - last < self.throttle_s:
            self._suppressed[key] += 1
            return None
        self._last_warn[key] = now
        more = self._suppressed.pop(key, 0)
        tail = f" ({more} more since the last warning)" if more else ""
        return f"{category}/{reason}: {detail}{tail}"

    def snapshot(self, **extra: object) -> dict[str, object]:
        out: dict[str, object] = dict(self.totals)
        for cat in CATEGORIES:
            out[cat] = dict(sorted(self.counters[cat].items()))
        out.update(extra)
        return out

    def to_json(self, **extra: object) -> str:
        return json.dumps(self.snapshot(**extra), sort_keys=True, separators=(",", ":"))


def frame_ms_summary(frame_ms: Iterable[float]) -> dict[str, float | int]:
    """Median and 99th percentile (ms, 2 decimals) of the frame processing times, and their number."""
    values = list(frame_ms)
    ms = np.array(values) if values else np.zeros(1)
    return {"p50": round(float(np.percentile(ms, 50)), 2), "p99": round(float(np.percentile(ms, 99)), 2),
            "n": len(values)}
