"""`subgoal-foxglove`: the ROS graph over the Foxglove WebSocket protocol (foxglove-sdk), no ROS install needed.

    subgoal-foxglove [--port 8765] [--host 127.0.0.1] [--use-sim-time] [--exclude REGEX]
                     [--max-rate TOPIC_REGEX=HZ ...] [--nice 10]

Every topic with a publisher (map, scan, robot poses, objects, the executive's markers, the
exploration coverage, the camera, ...) is advertised as a channel in the topic's own ROS 2 type
(`cdr` messages, `ros2msg` schema from rosbags' Jazzy type store), so the Foxglove app decodes
them as it decodes a rosbag2 MCAP file. A topic is subscribed in ROS only while a client subscribes
to its channel, raw (the CDR bytes are forwarded as they arrive, never decoded): a bridge nobody
watches costs the graph nothing but the graph scans. Latched (transient local) topics are cached and
sent to each client when it subscribes. /tf and /tf_static are made here from /odom and /robot_pose
(`subgoal_bag.tf`, the same transforms the bag recorder writes; tf2_msgs is not in the PyPI wheels),
so the 3D panel places everything in `map`.

What a viewer costs the run: at 4x real time the simulator's camera sends 20 raw 640x480 rgb8 frames
(0.92 MB each) a wall second, /clock 400 messages and the pose topics 200 each, and every CPU second
the bridge takes is one the simulator, on a saturated 2-core machine, does not get. So:
- No rclpy executor: nothing is called back. Every `TICK_S` a plain loop (`run_ticks`) takes what
  the subscriptions hold (rclpy's executor rebuilt its wait set in Python at every wake-up; that was
  most of the bridge's CPU).
- Every channel may have a wall-clock rate limit (`--max-rate TOPIC_REGEX=HZ`, the first rule whose
  regex matches the channel's name wins, yours before `DEFAULT_MAX_RATES`; 0 = unlimited,
  `--max-rate '.*=0'` turns them all off). A topic all of whose wanted channels are limited to at most
  `POLL_MAX_HZ` (the tick rate) is sampled: its subscription, on a second node, keeps only the newest
  sample, which a tick takes when a channel is due; each channel then gets the newest sample it has
  not had at its own due time (so a latched topic's newest state, or a camera's last frame on its
  slower raw channel, always arrives, at most a period late). Ticks come some milliseconds late, so a
  sampled channel counts as due half a tick early (`TICK_SLACK_S`). Other topics are drained: every
  message received since the last tick, each channel within its limit (a latched topic with a limit
  above the tick rate is not limited, since a message dropped could be its last).
- /odom and /robot_pose are sampled for /tf too when /tf is limited: the transforms then pair each
  sampled pose with the odometry interpolated at its stamp. With `--use-sim-time` the log times come
  from /clock sampled the same way, not from rclpy's use_sim_time (a callback per /clock message).
- The process runs at a lower CPU priority (`--nice`, default 10): when the machine is saturated, the
  view gets what the robot's nodes leave (it may lag), not the other way round.
Each `sensor_msgs/msg/Image` topic T also gets a channel `T/compressed`
(`sensor_msgs/msg/CompressedImage`, JPEG, image_transport's name and format string) made here from
T's frames, which the shipped layout shows; when a ROS topic T/compressed has a publisher (a bag
replayed with compressed images), that is forwarded instead.

Listens on 127.0.0.1 unless `--host` says otherwise (the network rule: nothing served beyond the
machine by default). Runs until SIGINT/SIGTERM.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import queue
import re
import struct
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from foxglove.websocket import ServerListener
from subgoal_bag.tf import read_pose, tf_message

PROG = "subgoal-foxglove"
DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
NODE_NAME = "foxglove_bridge"
SAMPLER_NODE_NAME = "foxglove_bridge_sampler"
DEFAULT_EXCLUDE = r"^/(rosout|parameter_events)$"
DEFAULT_NICE = 10
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
JPEG_QUALITY = 80
TICK_S = 0.05  # wall s between ticks: client (un)subscriptions applied, sampled topics taken
POLL_MAX_HZ = 1.0 / TICK_S
# The topics every message of which is sent (a limit above the tick rate, or none) are taken at each
# tick too, up to this many a tick (their subscriptions' history): 400 a wall second, /clock's rate at 4x.
EVERY_MESSAGE_DEPTH = 20
# Wall-clock limits per channel (after the user's --max-rate rules). Rates on a quiet machine at 4x
# real time: camera 20 frames/s (0.92 MB raw, ~30 KB as JPEG at quality 80), /clock 400/s, /odom,
# /robot_pose and /sim/robot_pose 200/s, /tf 400/s (one per /odom and /robot_pose message), /scan 40/s.
DEFAULT_MAX_RATES = (
    r"^/camera/image_raw$=2",  # the raw frames: a viewer wanting them gets 1.8 MB/s
    r"/compressed$=5",  # the camera as JPEG (the layout's camera panel)
    r"^/camera/camera_info$=2",
    r"^/clock$=5",
    r"^/tf$=20",  # per frame pair: map->odom and odom->base_link at 20 Hz each
    r"^/(odom|robot_pose|sim/robot_pose)$=20",
    r"^/(scan|cmd_vel|perception/candidates)$=10",
    # latched, but published at high rates: /sim/odometer every physics step (130/s wall seen at 4x),
    # /sim/objects and /perception/stats 13-17/s
    r"^/sim/odometer$=2",
    r"^/(sim/objects|perception/stats)$=5",
)


class UsageError(Exception):
    """Bad command line: one line, exit 2."""


@dataclass(frozen=True)
class RateRule:
    """`--max-rate TOPIC_REGEX=HZ`: channels whose name the regex matches (re.search) get at most HZ
    messages a wall second; 0 = unlimited."""

    pattern: re.Pattern[str]
    hz: float

    @classmethod
    def parse(cls, text: str) -> RateRule:
        """`REGEX=HZ` (split at the last `=`); UsageError naming the problem."""
        regex, sep, rate = text.rpartition("=")
        if not sep or not regex:
            raise UsageError(f"--max-rate {text!r}: expected TOPIC_REGEX=HZ")
        try:
            hz = float(rate)
        except ValueError:
            raise UsageError(f"--max-rate {text!r}: {rate!r} is not a rate in Hz") from None
        if not math.isfinite(hz) or hz < 0:
            raise UsageError(f"--max-rate {text!r}: the rate must be >= 0 Hz (0: unlimited)")
        try:
            pattern = re.compile(regex)
        except re.error as exc:
            raise UsageError(f"--max-rate {text!r}: bad regex: {exc}") from None
        return cls(pattern, hz)


def default_rules() -> list[RateRule]:
    return [RateRule.parse(r) for r in DEFAULT_MAX_RATES]


def rate_for(topic: str, rules: Sequence[RateRule]) -> float:
    """The limit of the first rule matching `topic`; 0 (unlimited) when none does."""
    for rule in rules:
        if rule.pattern.search(topic):
            return rule.hz
    return 0.0


def clock_ns(data: bytes) -> int:
    """The time in a serialized `rosgraph_msgs/msg/Clock` (CDR: 4-byte encapsulation header, int32 sec,
    uint32 nanosec); ValueError when too short."""
    if len(data) < 12:
        raise ValueError(f"a Clock message is 12 bytes, got {len(data)}")
    sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


class SampledSimTime:
    """`--use-sim-time`: the newest /clock, taken at each tick from a subscription no executor spins.
    Not rclpy's use_sim_time, whose TimeSource runs a Python callback for every /clock message (the
    simulator sends 100 a simulated second: 400 a wall second at 4x real time), watched or not; the log
    times are then at most a tick (50 ms wall) old, which a live view does not show."""

    def __init__(self, sampler: Any) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.ns = 0
        self.subscription = sampler.create_subscription(
            Clock, "/clock", lambda _m: None, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)

    def update(self) -> None:
        data = Bridge._take(self.subscription)
        if data is not None:
            with contextlib.suppress(ValueError):  # a malformed /clock: keep the last time
                self.ns = clock_ns(data)

    def __call__(self) -> int:
        return self.ns


EPSILON_S = 1e-6  # float rounding: a message at exactly its due time is due
# Sampled channels are sent at the ticks, and each tick comes some milliseconds late (the loop's
# wait overshoots, more on a loaded machine). A limit is counted from the first message's due time, so a tick less late
# than that first one would come "early" and, without slack, be dropped: at a limit equal to the tick
# rate, half the ticks could be lost. Half a tick of slack takes every tick jittered by less than that.
TICK_SLACK_S = TICK_S / 2


class RateLimiter:
    """At most `hz` messages a second on `clock` (0: every message). A message is let through when
    it is due (or at most `slack` seconds early); the next one is due a period after the previous due
    time while messages keep coming (so arrival jitter does not lower the rate), a period after now
    after a gap. In the long run at most `hz` a second; the slack lets a message through that much
    early, so two can come closer than a period."""

    def __init__(self, hz: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.hz = hz
        self.period = 1.0 / hz if hz > 0 else 0.0
        self.clock = clock
        self.due = -math.inf

    @property
    def limited(self) -> bool:
        return self.period > 0

    def ready(self, now: float | None = None, slack: float = 0.0) -> bool:
        """Whether a message now would be let through (does not count one)."""
        return self.period == 0 or (self.clock() if now is None else now) >= self.due - slack - EPSILON_S

    def allow(self, now: float | None = None, slack: float = 0.0) -> bool:
        """Count a message: True to send it, False to drop it."""
        if self.period == 0:
            return True
        t = self.clock() if now is None else now
        if t < self.due - slack - EPSILON_S:
            return False
        self.due = self.due + self.period if t - self.due < self.period else t + self.period
        return True


@dataclass
class _Topic:
    """One channel the bridge serves."""

    topic: str
    msgtype: str
    channel: Any
    limiter: RateLimiter
    latched: bool = False
    clients: set[int] = field(default_factory=set)
    last: bytes | None = None  # latched topics: the newest message, for clients that come later
    image_source: str | None = None  # a CompressedImage channel made from this Image topic's frames


Convert = Callable[[bytes], bytes]


@dataclass
class _Source:
    """One ROS subscription and the channels it feeds (`convert` None: the bytes as received)."""

    topic: str
    polled: bool
    subscription: Any = None
    latched: bool = False
    outputs: list[tuple[_Topic, Convert | None]] = field(default_factory=list)
    tf: bool = False  # feeds /tf
    # sampled: the newest sample taken, and which of it each channel has had (by channel name), so that
    # a channel not due when the sample was taken gets it at its own due time
    newest: bytes | None = None
    serial: int = 0
    delivered: dict[str, int] = field(default_factory=dict)


class Bridge:
    """Channels for the graph's topics; ROS subscriptions follow the clients' subscriptions.

    Everything touching rclpy runs on the loop's thread (`tick`, `scan_graph`); the server's callbacks
    only queue. `node` holds the drained subscriptions, `sampler` the sampled ones (None: every
    subscription is drained). Neither is spun."""

    def __init__(self, node: Any, context: Any, exclude: str | None = DEFAULT_EXCLUDE,
                 rules: Sequence[RateRule] | None = None, sampler: Any = None,
                 clock: Callable[[], float] = time.monotonic, sim_time: SampledSimTime | None = None,
                 wall_ns: Callable[[], int] = time.time_ns) -> None:
        from subgoal_bag.images import ImageCompressor, ImageFormat
        from subgoal_bag.msgtypes import MessageDefinitions
        from subgoal_bag.tf import TfFeed

        self.node = node
        self.sampler = sampler
        self.context = context
        self.exclude = re.compile(exclude) if exclude else None
        self.rules = list(default_rules() if rules is None else rules)
        self.clock = clock
        self.wall_ns = wall_ns  # the clock of DDS's reception stamps (system time, ns)
        self.sim_time = sim_time
        self.defs = MessageDefinitions()
        self.topics: dict[str, _Topic] = {}
        self.sources: dict[str, _Source] = {}
        self.requests: queue.SimpleQueue[tuple[str, str, int]] = queue.SimpleQueue()
        self.feed = TfFeed.create()
        # Why rosbags' deserializer and not a hand-written CDR reader of the Image fields: it is the
        # recorder's tested conversion (`subgoal-bag record --compress-images`), and the whole of it
        # (deserialize, RGB -> BGR, JPEG, serialize) takes about 1 ms for a 640x480 frame on this machine
        # (`bench_foxglove.py --wire`), at the 5 Hz the JPEG channel is limited to by default.
        self.compress: Convert = ImageCompressor(ImageFormat.JPEG, jpeg_quality=JPEG_QUALITY)
        self.forwarded = 0
        self.held_back = 0  # messages a rate limit did not send
        self._tf: _Topic | None = None
        self._tf_static: _Topic | None = None
        self._tf_limiters: dict[str, RateLimiter] = {}  # per child frame
        self._tf_hz = rate_for("/tf", self.rules)
        self._add_tf_channels()

    # -- channels ------------------------------------------------------------------------------

    def _channel(self, topic: str, msgtype: str) -> Any:
        import foxglove

        msgdef, _ = self.defs.definition(msgtype)
        schema = foxglove.Schema(name=msgtype, encoding="ros2msg", data=msgdef.encode())
        return foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self.context)

    def _limiter(self, topic: str) -> RateLimiter:
        return RateLimiter(rate_for(topic, self.rules), self.clock)

    def _add(self, topic: str, msgtype: str, **kw: Any) -> _Topic:
        entry = self.topics[topic] = _Topic(topic, msgtype, self._channel(topic, msgtype), self._limiter(topic), **kw)
        return entry

    def _add_tf_channels(self) -> None:
        from subgoal_bag.tf import TF_STATIC_TOPIC, TF_TOPIC, TF_TYPE, TfFeed

        self._tf = self._add(TF_TOPIC, TF_TYPE)
        self._tf_static = self._add(TF_STATIC_TOPIC, TF_TYPE, latched=True, last=TfFeed.static_message())

    def scan_graph(self) -> None:
        """Advertise every new topic of the graph (not hidden, not excluded, not /tf*) as soon as its type
        is known, from a publisher or a subscriber, and `T/compressed` for each Image topic T: a channel
        that exists before a client connects avoids foxglove-sdk 0.30.3's race where a channel
        advertised while the server is busy answers an immediate subscribe with "Unknown channel ID"."""
        from subgoal_bag.msgtypes import UnknownMessageTypeError, import_message_type, normalize_type_name

        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.topics or (self.exclude and self.exclude.search(topic)):
                continue
            if any(part.startswith("_") for part in topic.split("/") if part):
                continue
            try:
                msgtype = normalize_type_name(types[0])
                import_message_type(msgtype)
            except (ValueError, UnknownMessageTypeError):
                continue
            self._add(topic, msgtype)
        for topic, entry in list(self.topics.items()):
            if entry.msgtype == IMAGE_TYPE:
                self._add_compressed(topic)
        self._reconcile()  # topics a client wants whose first publisher has appeared

    def _add_compressed(self, image_topic: str) -> None:
        """The JPEG channel of an Image topic (the ROS topic of that name, if any, shares it)."""
        name = image_topic.rstrip("/") + "/compressed"
        if self.exclude and self.exclude.search(name):
            return
        entry = self.topics.get(name)
        if entry is None:
            entry = self._add(name, COMPRESSED_TYPE)
        if entry.msgtype == COMPRESSED_TYPE:
            entry.image_source = image_topic

    # -- client subscriptions (server thread: queue only) ----------------------------------------

    def on_subscribe(self, client_id: int, topic: str) -> None:
        self.requests.put(("sub", topic, client_id))

    def on_unsubscribe(self, client_id: int, topic: str) -> None:
        self.requests.put(("unsub", topic, client_id))

    # -- the loop's thread ---------------------------------------------------------------------

    def tick(self) -> None:
        """Apply the queued client (un)subscriptions to the ROS subscriptions; take the sampled topics
        that are due."""
        if self.sim_time is not None:
            self.sim_time.update()
        changed = False
        while True:
            try:
                op, topic, client = self.requests.get_nowait()
            except queue.Empty:
                break
            entry = self.topics.get(topic)
            if entry is None:
                continue
            changed = True
            if op == "sub":
                entry.clients.add(client)
                if entry.latched and entry.last is not None:
                    entry.channel.log(entry.last, log_time=self._now(), sink_id=client)
            else:
                entry.clients.discard(client)
        if changed:
            self._reconcile()
        now = self.clock()
        for src in list(self.sources.values()):
            if src.polled:
                self._poll(src, now)
            else:
                self._drain(src)

    def _drain(self, src: _Source) -> None:
        """Every message a source has received since the last tick, oldest first, each limited at the
        time it was received (DDS's reception stamp on this clock), not at the tick: a tick's backlog
        all at one time would let one message a tick through whatever the limit."""
        now, now_ns = self.clock(), self.wall_ns()
        for _ in range(EVERY_MESSAGE_DEPTH):
            taken = self._take_with_info(src.subscription)
            if taken is None:
                return
            data, info = taken
            received_ns = info.get("received_timestamp") if isinstance(info, dict) else None
            at = now if not received_ns else min(now, now - (now_ns - int(received_ns)) * 1e-9)
            self._dispatch(src, data, at)

    def _poll(self, src: _Source, now: float) -> None:
        """A sampled source at a tick: take its newest sample when /tf or a channel wants one now, and
        give each due channel the newest sample it has not had."""
        due = [(e, c) for e, c in src.outputs if e.clients and e.limiter.ready(now, TICK_SLACK_S)]
        if not (due or src.tf):
            return
        data = self._take(src.subscription)
        if data is not None:
            src.newest, src.serial = data, src.serial + 1
            self._received(src, data, now)
        if src.newest is None:
            return
        stamp = self._now()
        for entry, convert in due:
            if src.delivered.get(entry.topic) != src.serial and entry.limiter.allow(now, TICK_SLACK_S):
                src.delivered[entry.topic] = src.serial
                self._send(src, entry, convert, src.newest, stamp)

    @staticmethod
    def _take_with_info(subscription: Any) -> tuple[bytes, Any] | None:
        """The oldest sample a subscription holds and its message info (DDS's stamps), taken as
        rclpy's executor takes; None when it holds none."""
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, True)
        return None if taken is None else (bytes(taken[0]), taken[1])

    @staticmethod
    def _take(subscription: Any) -> bytes | None:
        """The oldest sample a subscription holds (the only one, sampled)."""
        taken = Bridge._take_with_info(subscription)
        return None if taken is None else taken[0]

    def _plan(self) -> dict[str, _Source]:
        """The ROS subscriptions the clients' channels need now, with the channels each feeds."""
        plan: dict[str, _Source] = {}
        for entry in self.topics.values():
            if not entry.clients or entry is self._tf or entry is self._tf_static:
                continue
            if entry.image_source is not None and not self._has_publishers(entry.topic):
                source, convert = entry.image_source, self.compress
            else:
                source, convert = entry.topic, None
            plan.setdefault(source, _Source(source, polled=False)).outputs.append((entry, convert))
        if self._tf is not None and self._tf.clients:
            for source in self.feed.sources:
                if source in self.topics:
                    plan.setdefault(source, _Source(source, polled=False)).tf = True
        return plan

    def _has_publishers(self, topic: str) -> bool:
        return bool(self.node.get_publishers_info_by_topic(topic))

    def _reconcile(self) -> None:
        from subgoal_bag.qos import is_latched, qos_from_rclpy

        plan = self._plan()
        for topic in [t for t in self.sources if t not in plan]:
            self._unsubscribe(self.sources.pop(topic))
        for topic, want in plan.items():
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            offers = [qos_from_rclpy(i.qos_profile) for i in infos]
            want.latched = is_latched(offers)
            # sampled: only with a spare node; a latched topic too, since its newest sample stays in the
            # subscription until taken (so the newest state always arrives, at most a period late);
            # /tf's sources only when /tf is limited too (the builder then pairs each sampled /robot_pose
            # with the /odom interpolated at its stamp between two sampled ones)
            want.polled = (self.sampler is not None
                           and (not want.tf or 0 < self._tf_hz <= POLL_MAX_HZ)
                           and all(0 < e.limiter.hz <= POLL_MAX_HZ for e, _ in want.outputs))
            have = self.sources.get(topic)
            if have is not None and have.polled == want.polled:
                have.outputs, have.tf = want.outputs, want.tf
                continue
            if have is not None:
                self._unsubscribe(have)
            self._subscribe(want, offers)
            self.sources[topic] = want
            for entry, convert in want.outputs:
                if convert is None:
                    entry.latched = want.latched

    def _unsubscribe(self, src: _Source) -> None:
        (self.sampler if src.polled else self.node).destroy_subscription(src.subscription)
        src.subscription = None

    def _subscribe(self, src: _Source, offers: list[Any]) -> None:
        from subgoal_bag.msgtypes import import_message_type
        from subgoal_bag.qos import subscription_qos

        qos = subscription_qos(offers, 1 if src.polled else EVERY_MESSAGE_DEPTH)  # sampled: only the newest
        msg_class = import_message_type(self.topics[src.topic].msgtype)
        if src.polled:
            src.subscription = self.sampler.create_subscription(msg_class, src.topic, lambda _m: None, qos, raw=True)
        else:  # drained at each tick (`_drain`); nothing spins the node, so the callback is never called
            src.subscription = self.node.create_subscription(msg_class, src.topic, lambda _m: None, qos, raw=True)

    def _dispatch(self, src: _Source, data: bytes, wall: float) -> None:
        """One drained message (received at `wall`, on `clock`) to its channels, each within its rate
        limit, and to /tf."""
        self._received(src, data, wall)
        stamp = self._now()
        for entry, convert in src.outputs:
            if not entry.clients:
                continue
            # a latched topic drained is not limited: a dropped message could be its last, newest state
            if not src.latched and not entry.limiter.allow(wall):
                self.held_back += 1
                continue
            self._send(src, entry, convert, data, stamp)

    def _send(self, src: _Source, entry: _Topic, convert: Convert | None, data: bytes, stamp: int) -> None:
        payload = data
        if convert is not None:
            try:
                payload = convert(data)
            except ValueError as exc:  # a frame that does not convert: say so, keep going
                self.node.get_logger().warning(f"{src.topic} -> {entry.topic}: {exc}", throttle_duration_sec=10.0)
                return
        entry.channel.log(payload, log_time=stamp)
        self.forwarded += 1

    def _received(self, src: _Source, data: bytes, wall: float) -> None:
        """Every message taken from a source: the latched cache, and /tf (whose builder pairs each
        /robot_pose with the /odom at its stamp, so it sees every message taken)."""
        for entry, convert in src.outputs:
            if convert is None and src.latched:
                entry.last = data
        if src.tf and self._tf is not None and self._tf.clients:
            try:  # every source message: the builder pairs each /robot_pose with the /odom at its stamp
                transforms = self._transforms(src.topic, data)
            except Exception as exc:  # TfCodecError: a malformed source message, keep going
                self.node.get_logger().warning(f"{src.topic}: not usable for /tf: {exc}", throttle_duration_sec=10.0)
                return
            slack = TICK_SLACK_S if src.polled else 0.0
            keep = [t for t in transforms if self._tf_limiter(t.child).allow(wall, slack)]
            self.held_back += len(transforms) - len(keep)
            if keep:
                self._tf.channel.log(tf_message(keep), log_time=self._now())
                self.forwarded += 1

    def _transforms(self, topic: str, data: bytes) -> list[Any]:
        """What `TfFeed.feed` makes of one source message, as transforms, so that each frame pair
        (odom -> base_link, map -> odom) has its own /tf rate limit."""
        feed = self.feed
        if topic == feed.odom_topic:
            return list(feed.builder.on_odom(*read_pose(data, odometry=True)))
        if topic == feed.localised_topic:
            return list(feed.builder.on_localised(*read_pose(data, odometry=False)))
        return []

    def _tf_limiter(self, child: str) -> RateLimiter:
        limiter = self._tf_limiters.get(child)
        if limiter is None:
            limiter = self._tf_limiters[child] = self._limiter("/tf")
        return limiter

    def _now(self) -> int:
        """The messages' log time: /clock's with --use-sim-time, else the node's (system) clock."""
        if self.sim_time is not None:
            return self.sim_time()
        return int(self.node.get_clock().now().nanoseconds)


class _Listener(ServerListener):
    """foxglove-sdk's ServerListener protocol: subscriptions go to the bridge's queue."""

    def __init__(self, bridge: Bridge) -> None:
        self.bridge = bridge

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.bridge.on_subscribe(int(client.id), str(channel.topic))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.bridge.on_unsubscribe(int(client.id), str(channel.topic))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Serve the ROS graph to Foxglove (WebSocket protocol).")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0: any free)")
    p.add_argument("--host", default=DEFAULT_HOST,
                   help=f"address to listen on (default {DEFAULT_HOST}: this machine only; e.g. 0.0.0.0 to "
                        "serve other machines)")
    p.add_argument("--use-sim-time", action="store_true",
                   help="message log times on the /clock time (sampled every 50 ms wall)")
    p.add_argument("--exclude", default=DEFAULT_EXCLUDE, metavar="REGEX",
                   help=f"topics not to advertise (default {DEFAULT_EXCLUDE!r})")
    p.add_argument("--rescan-s", type=float, default=1.0, help="graph scan period, wall s (default 1)")
    p.add_argument("--nice", type=int, default=DEFAULT_NICE, metavar="N",
                   help=f"CPU priority lowered by N (0-19, default {DEFAULT_NICE}): the robot's nodes first")
    p.add_argument("--max-rate", action="append", default=[], metavar="TOPIC_REGEX=HZ",
                   help="at most HZ messages a wall second on the channels the regex matches (0: unlimited; "
                        "repeatable, the first match wins, before the defaults: "
                        + ", ".join(DEFAULT_MAX_RATES) + "; a latched topic is limited only when sampled, at "
                        f"most {POLL_MAX_HZ:g} Hz)")
    return p


def run_ticks(bridge: Bridge, stop: threading.Event, rescan_s: float,
              clock: Callable[[], float] = time.monotonic) -> None:
    """Tick every `TICK_S` and scan the graph every `rescan_s` (wall), until `stop` is set.

    A plain loop, not rclpy's executor: every subscription is taken at the ticks, so nothing needs a
    wait set. rclpy's executor rebuilds its wait set (every subscription, its QoS event handlers, the
    timers) at each wake-up in Python; measured on a field3 demo at 4x, that loop was most of the
    bridge's main thread, about a tenth of a core, on a machine the simulator needs whole."""
    next_scan = clock()
    next_tick = clock()
    while not stop.is_set():
        now = clock()
        if now >= next_scan:
            bridge.scan_graph()
            next_scan = now + rescan_s
        if now >= next_tick:
            bridge.tick()
            next_tick += TICK_S
            after = clock()
            if next_tick <= after:  # late by a tick or more (a loaded machine): no burst to catch up
                next_tick = after + TICK_S
        stop.wait(max(0.0, min(next_tick, next_scan) - clock()))


def serve(ns: argparse.Namespace, stop: threading.Event) -> int:
    """Run the bridge until `stop` is set; returns the exit code."""
    import foxglove
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    ros_context = rclpy.Context()
    rclpy.init(args=[PROG, *(["--ros-args", *ns.ros_args] if ns.ros_args else [])], context=ros_context,
               signal_handler_options=SignalHandlerOptions.NO)
    # Neither node is spun (see `run_ticks`), so neither offers services nobody would answer.
    def no_service() -> list[Parameter]:
        return [Parameter("start_type_description_service", value=False)]

    node = rclpy.create_node(NODE_NAME, context=ros_context, start_parameter_services=False,
                             parameter_overrides=no_service())
    # the sampled topics' subscriptions; not renamed by a launch file's `__node:=` remap, meant for `node`
    sampler = rclpy.create_node(SAMPLER_NODE_NAME, context=ros_context, enable_rosout=False,
                                use_global_arguments=False, start_parameter_services=False,
                                parameter_overrides=no_service())
    fox_context = foxglove.Context()
    sim_time = SampledSimTime(sampler) if ns.use_sim_time else None
    bridge = Bridge(node, fox_context, ns.exclude, rules=ns.rules, sampler=sampler, sim_time=sim_time)
    try:
        server = foxglove.start_server(name=PROG, host=ns.host, port=ns.port, context=fox_context,
                                       server_listener=_Listener(bridge))
    except Exception as exc:  # the address is taken or not ours
        sampler.destroy_node()
        node.destroy_node()
        ros_context.try_shutdown()
        raise UsageError(f"cannot listen on {ns.host}:{ns.port}: {exc}") from None
    print(f"{PROG}: serving ws://{ns.host}:{server.port} (Foxglove: open connection, Foxglove WebSocket)",
          file=sys.stderr, flush=True)
    try:
        run_ticks(bridge, stop, ns.rescan_s)
    finally:
        server.stop()
        sampler.destroy_node()
        node.destroy_node()
        ros_context.try_shutdown()
    print(f"{PROG}: stopped ({bridge.forwarded} messages forwarded, {bridge.held_back} held back by rate limits)",
          file=sys.stderr, flush=True)
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """Run `subgoal-foxglove`; 2 with one line for bad input."""
    from subgoal_bag.runtime import split_ros_args, stop_on_signals

    # a launch file's Node action appends `--ros-args -r __node:=NAME ...`: those go to rclpy
    argv, ros_args = split_ros_args(sys.argv[1:] if args is None else args)
    try:
        ns = build_parser().parse_args(argv)
        ns.ros_args = ros_args
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    stop = threading.Event()
    try:
        if not 0 <= ns.port <= 65535:
            raise UsageError(f"--port {ns.port}: not a TCP port")
        if ns.exclude:
            try:
                re.compile(ns.exclude)
            except re.error as exc:
                raise UsageError(f"--exclude {ns.exclude!r}: {exc}") from None
        if not 0 <= ns.nice <= 19:
            raise UsageError(f"--nice {ns.nice}: not in 0-19")
        if ns.rescan_s <= 0 or not math.isfinite(ns.rescan_s):
            raise UsageError(f"--rescan-s {ns.rescan_s}: must be > 0")
        ns.rules = [RateRule.parse(r) for r in ns.max_rate] + default_rules()
        # before DDS's and the server's threads start: on Linux each thread inherits its creator's
        # niceness (an idle BLAS thread numpy started at import stays at 0)
        os.nice(ns.nice)
        with stop_on_signals(stop):
            return serve(ns, stop)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
