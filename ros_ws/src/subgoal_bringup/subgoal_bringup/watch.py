"""The runner's own view of the run: a node in a private rclpy Context, spun in a thread.

It subscribes to the topics of `messages.WATCHED` (on sim time, so receive times are on the
sim clock like the recorder's stamps), turns every message into a `summary` record, keeps the
latest JSON states for the progress line and the end condition, and publishes the run's
description on the latched `/demo/run` (so the bag says which scenario it was).
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import threading
from collections.abc import Callable, Mapping
from typing import Any

from subgoal_evaluation.messages import RUN_INFO_TOPIC, WATCHED, add_message, json_record
from subgoal_evaluation.summary import RunRecords

POSE_DEPTH = 100
LATCHED_DEPTH = 10  # keeps a burst of state changes while the callback thread is busy


class Watcher:
    """Collects the run's records; `snapshot()` copies them, `latest(field)` gives the newest data."""

    def __init__(self, domain: int, run_info: Mapping[str, Any], name: str = "subgoal_demo") -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.parameter import Parameter
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import String
        from subgoal_bag.msgtypes import import_message_type
        from subgoal_ros.qos import EVENTS, LATCHED

        self._lock = threading.Lock()
        self._records = RunRecords()
        self._latest: dict[str, Mapping[str, Any]] = {}
        self._counts: dict[str, int] = {}
        self._bad: dict[str, int] = {}
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context,
                                      parameter_overrides=[Parameter("use_sim_time", value=True)])
        self._info_pub = self.node.create_publisher(String, RUN_INFO_TOPIC, LATCHED)
        self._info_pub.publish(String(data=json.dumps(run_info, separators=(",", ":"))))
        profiles = {
            "latched": QoSProfile(depth=LATCHED_DEPTH, history=HistoryPolicy.KEEP_LAST,
                                  reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL),
            "reliable": QoSProfile(depth=POSE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE),
            "latched_events": EVENTS,
        }
        for w in WATCHED:
            self.node.create_subscription(import_message_type(w.msgtype), w.topic, self._callback(w.field),
                                          profiles[w.qos])
        # rclpy's C++ events executor: several times the callback rate of the SingleThreadedExecutor,
        # so the 50 Hz (sim) ground-truth poses and /clock keep up at 10x real time
        self._executor = EventsExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name="subgoal-demo-watch", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:
                if not self._running or not self.context.ok():
                    return
                raise

    def _callback(self, field: str) -> Callable[[Any], None]:
        return lambda msg: self._on(field, msg)

    def now(self) -> float:
        """The node's clock (sim time once /clock arrives; 0 before)."""
        return float(self.node.get_clock().now().nanoseconds) * 1e-9

    def _on(self, field: str, msg: Any) -> None:
        received = self.now()
        with self._lock:
            ok = add_message(self._records, field, msg, received)
            self._counts[field] = self._counts.get(field, 0) + 1
            if not ok:
                self._bad[field] = self._bad.get(field, 0) + 1
            elif field in ("executive", "exploration", "events"):
                rec = json_record(msg, received)
                if rec is not None:
                    self._latest[field] = rec.data

    def subscribers(self, topic: str) -> set[str]:
        """Names of the nodes subscribed to `topic` (from the ROS graph)."""
        try:
            return {info.node_name for info in self.node.get_subscriptions_info_by_topic(topic)}
        except Exception:  # the context is shutting down
            return set()

    def latest(self, field: str) -> Mapping[str, Any] | None:
        """The newest JSON of `executive`, `exploration` or `events`, or None."""
        with self._lock:
            return self._latest.get(field)

    def count(self, field: str) -> int:
        with self._lock:
            return self._counts.get(field, 0)

    def bad_messages(self) -> dict[str, int]:
        """Messages that could not be used (e.g. not JSON), per RunRecords field."""
        with self._lock:
            return dict(self._bad)

    def sim_time(self) -> float | None:
        """The newest ground-truth (else localized) pose stamp, in sim seconds."""
        with self._lock:
            poses = self._records.robot or self._records.localized
            return poses[-1].t if poses else None

    def recognized_ids(self) -> list[str]:
        with self._lock:
            rec = self._records.recognized
            return sorted(rec[-1].poses) if rec else []

    def snapshot(self) -> RunRecords:
        """A copy of everything received so far."""
        with self._lock:
            r = self._records
            return RunRecords(**{f.name: list(getattr(r, f.name)) for f in dataclasses.fields(RunRecords)})

    def close(self) -> None:
        self._running = False
        self._thread.join(2.0)
        with contextlib.suppress(Exception):  # best effort at shutdown
            self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()
