"""The player: publishes a bag's stored CDR bytes with their original timing, scaled by ``rate``.

- Publishers are created with the QoS the original publishers offered (``qos.playback_qos``) and
  publish the serialized bytes as they are (``Publisher.publish(bytes)``: no deserialization).
- Message ``i`` goes out at ``t0 + (stamp_i - start) / rate`` (wall clock); a late message is
  published at once, never skipped. ``start`` is the first stamp plus ``--start-offset``; latched
  (transient local) topics first get their last message from before the offset, at once.
- ``--clock HZ`` publishes rosgraph_msgs/Clock at HZ (wall) with the bag time being played
  (reliable, depth 10); the bag's own /clock is then not played.
- Everything that can fail on bad input (bag, types, topics) is checked before ROS starts.
"""
from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import BagError
from .msgtypes import UnknownMessageTypeError, import_message_type
from .qos import is_latched, playback_qos
from .reader import BagReader, BagSummary
from .runtime import ros_node, stop_on_signals


@dataclass(frozen=True)
class PlayOptions:
    """``subgoal-bag play`` options."""

    bag: Path
    rate: float = 1.0
    topics: tuple[str, ...] | None = None
    clock_hz: float | None = None
    loop: bool = False
    start_offset_s: float = 0.0
    delay_s: float = 1.0
    wait_for_subscribers_s: float | None = None
    node_name: str = "subgoal_bag_player"
    ros_args: tuple[str, ...] = ()


def warn(text: str) -> None:
    """One warning line on stderr."""
    print(f"subgoal-bag: warning: {text}", file=sys.stderr, flush=True)


def select_topics(summary: BagSummary, wanted: tuple[str, ...] | None, clock: bool) -> list[str]:
    """The bag topics to play; ``BagError`` for requested topics the bag does not have."""
    names = sorted({t.name for t in summary.topics})
    if wanted is not None:
        wanted = tuple(w if w.startswith("/") else "/" + w for w in wanted)
        missing = [w for w in wanted if w not in names]
        if missing:
            raise BagError(f"{summary.path}: topic {', '.join(missing)} not in the bag "
                           f"(it has {', '.join(names) or 'no topics'})")
        names = [n for n in names if n in wanted]
    if clock and "/clock" in names:
        warn("--clock given: the bag's own /clock is not played")
        names.remove("/clock")
    return names


def resolve_types(summary: BagSummary, topics: list[str]) -> dict[str, Any]:
    """Message class per topic; ``BagError`` naming the bag and topic if a type is not installed."""
    classes = {}
    for name in topics:
        info = summary.topic(name)
        assert info is not None
        try:
            classes[name] = import_message_type(info.msgtype)
        except UnknownMessageTypeError as exc:
            raise BagError(f"{summary.path}: topic {name}: {exc} (use --topics to play the others)") from None
    return classes


class _Playback:
    """One node's publishers and the timing loop."""

    def __init__(self, node: Any, reader: BagReader, topics: list[str], classes: dict[str, Any],
                 opts: PlayOptions, stop: threading.Event) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.reader = reader
        self.summary = reader.summary
        self.topics = topics
        self.opts = opts
        self.stop = stop
        self.counts = dict.fromkeys(topics, 0)
        self.publishers = {}
        self.latched = []
        for name in topics:
            info = self.summary.topic(name)
            assert info is not None
            self.publishers[name] = node.create_publisher(classes[name], name, playback_qos(info.qos))
            if is_latched(info.qos):
                self.latched.append(name)
        self.clock_pub = None
        self.clock_count = 0
        self._clock_cls = Clock
        if opts.clock_hz:
            self.clock_pub = node.create_publisher(
                Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._next_clock = 0.0
        self._t0 = 0.0
        self._start_ns = 0

    def _bag_time(self, wall: float) -> int:
        return self._start_ns + int((wall - self._t0) * self.opts.rate * 1e9)

    def _publish_clock(self, stamp_ns: int) -> None:
        assert self.clock_pub is not None
        msg = self._clock_cls()
        msg.clock.sec, msg.clock.nanosec = divmod(max(stamp_ns, 0), 10**9)
        self.clock_pub.publish(msg)
        self.clock_count += 1

    def _wait_until(self, target: float) -> bool:
        """Sleep until wall time ``target``, publishing /clock ticks meanwhile; False if stopped."""
        period = 1.0 / self.opts.clock_hz if self.opts.clock_hz else 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if self.clock_pub is not None and self._next_clock <= now:
                if self._next_clock < now - period:
                    self._next_clock = now  # fell behind: do not burst
                self._publish_clock(self._bag_time(self._next_clock))
                self._next_clock += period
                continue
            if now >= target:
                return True
            wake = min(target, self._next_clock) if self.clock_pub is not None else target
            self.stop.wait(max(0.0, wake - now))
        return False

    def play_once(self) -> bool:
        """Play the bag once; False if stopped."""
        summary = self.summary
        if summary.start_ns is None:
            return True
        self._start_ns = summary.start_ns + int(self.opts.start_offset_s * 1e9)
        self._t0 = self._next_clock = time.monotonic()
        if self.clock_pub is not None:
            self._publish_clock(self._start_ns)
            self._next_clock += 1.0 / float(self.opts.clock_hz or 1.0)
        if self.opts.start_offset_s > 0 and self.latched:
            last: dict[str, Any] = {}
            for msg in self.reader.messages(self.latched, stop_ns=self._start_ns):
                last[msg.topic] = msg
            for msg in last.values():
                self.publishers[msg.topic].publish(msg.data)
                self.counts[msg.topic] += 1
        rate = self.opts.rate
        for msg in self.reader.messages(self.topics, start_ns=self._start_ns):
            target = self._t0 + (msg.timestamp - self._start_ns) / 1e9 / rate
            if not self._wait_until(target):
                return False
            self.publishers[msg.topic].publish(msg.data)
            self.counts[msg.topic] += 1
        return not self.stop.is_set()

    def wait_for_subscribers(self, timeout_s: float, say: Callable[[str], None]) -> bool:
        """Wait until every played topic has a matched subscription (at most ``timeout_s``)."""
        started = time.monotonic()
        deadline = started + timeout_s
        missing = list(self.publishers)
        while not self.stop.is_set():
            missing = [t for t, p in self.publishers.items() if p.get_subscription_count() == 0]
            if not missing or time.monotonic() >= deadline:
                break
            self.stop.wait(0.02)
        if missing:
            warn(f"no subscriber after {timeout_s:g} s on {', '.join(missing)}; playing anyway")
            return False
        say(f"every topic has a subscriber (after {time.monotonic() - started:.2f} s)")
        self.stop.wait(0.3)  # the subscriptions' side of the match
        return True

    def wait_acked(self, timeout_s: float) -> None:
        """Give reliable subscribers time to receive the last messages."""
        from rclpy.duration import Duration

        for pub in [*self.publishers.values(), *([self.clock_pub] if self.clock_pub else [])]:
            pub.wait_for_all_acked(Duration(seconds=timeout_s))


def play(opts: PlayOptions, log: Callable[[str], None] | None = None) -> int:
    """Play the bag (looping if asked) until done or SIGINT/SIGTERM. Returns the exit code."""
    reader = BagReader(opts.bag)
    try:
        summary = reader.summary
        if summary.recovered:
            warn(f"{summary.path}: {summary.recovered}")
        topics = select_topics(summary, opts.topics, bool(opts.clock_hz))
        classes = resolve_types(summary, topics)
        length_ns = (summary.end_ns or 0) - (summary.start_ns or 0)
        if summary.start_ns is not None and opts.start_offset_s * 1e9 > length_ns:
            raise BagError(f"{summary.path}: --start-offset {opts.start_offset_s:g} s is beyond the end "
                           f"of the bag ({summary.duration_s:.3f} s)")
        stop = threading.Event()
        with stop_on_signals(stop), ros_node(opts.node_name, opts.ros_args) as node:
            say = log or node.get_logger().info
            playback = _Playback(node, reader, topics, classes, opts, stop)
            say(f"playing {summary.path}: {len(topics)} topics, {summary.duration_s:.3f} s at rate "
                f"{opts.rate:g}" + (f", /clock at {opts.clock_hz:g} Hz" if opts.clock_hz else ""))
            if opts.wait_for_subscribers_s is not None:
                playback.wait_for_subscribers(opts.wait_for_subscribers_s, say)
            stop.wait(opts.delay_s)  # let subscribers discover the publishers
            started = time.monotonic()
            loops = 0
            while not stop.is_set():
                finished = playback.play_once()
                loops += 1
                if not finished or not opts.loop:
                    break
            elapsed = time.monotonic() - started
            if not stop.is_set():
                playback.wait_acked(2.0)
                stop.wait(0.3)  # best effort has no acks: let the last samples leave before the publishers go
            total = sum(playback.counts.values())
            say(f"published {total} messages in {elapsed:.2f} s"
                + (f" ({loops} loops)" if opts.loop else "")
                + (f", {playback.clock_count} /clock" if opts.clock_hz else ""))
    finally:
        reader.close()
    return 0
