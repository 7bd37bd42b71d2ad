"""The recorder: an rclpy node that subscribes to topics as raw CDR and hands them to the writer thread.

- Topics: an explicit list (subscribed as soon as a publisher appears) or ``--all`` (every topic
  with a publisher, minus ``--exclude`` and hidden topics); the graph is re-scanned every
  ``rescan_s``, so late topics and publishers are picked up.
- QoS: per topic, compatible with every publisher present when subscribing (reliable only if all
  are, transient local only if all are, so latched messages arrive); when a later publisher
  would be incompatible, the subscription is re-created with the weaker request.
- The bag stores each topic's type, its publishers' offered QoS profiles and the type hash.
- Stamps: the receive time on the node clock: system time, or with ``use_sim_time`` the /clock
  time (messages arriving before the first /clock are stamped with the first clock value).
- Callbacks do no work beyond stamping and enqueueing the bytes (``raw=True``: no deserialization);
  ``writer.ThreadedBagWriter`` writes and bounds what a hard kill can lose (``max_cache_s``).
- Camera frames: with ``compress_images`` png or jpeg, each ``sensor_msgs/msg/Image`` topic ``T``
  is stored as ``T/compressed`` (``sensor_msgs/msg/CompressedImage``, ``images.py``), encoded in
  the writer thread; a frame that is not a valid image is counted as rejected, not stored.
- /tf and /tf_static (``tf2_msgs/msg/TFMessage``, which the PyPI wheels cannot publish) are written
  from what is recorded (``tf.TfFeed``): ``odom -> base_link`` per /odom message, ``map -> odom`` per
  /robot_pose message, and once the static sensor mounts on /tf_static, stored with the latched
  (transient local) QoS a static broadcaster offers. Live /tf and /tf_static topics (a real install's
  broadcaster) are then not recorded a second time. ``--no-tf`` records them as any other topic.
"""
from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import BagError
from .images import COMPRESSED_TYPE, IMAGE_TYPE, ImageCompressor, ImageFormat, compressed_topic
from .msgtypes import UnknownMessageTypeError, import_message_type, normalize_type_name
from .qos import describe, is_weaker_request, qos_from_rclpy, subscription_qos
from .runtime import ros_node, stop_on_signals
from .tf import TF_QOS, TF_STATIC_QOS, TF_STATIC_TOPIC, TF_TOPIC, TF_TYPE, TfCodecError, TfFeed
from .writer import BagWriter, ThreadedBagWriter

DRAIN_QUIET_S = 0.3  # after SIGINT: no message for this long means the delivered backlog is taken
TF_KEY, TF_STATIC_KEY = -1, -2  # sink keys of the derived topics (subscribed topics count from 1)


@dataclass(frozen=True)
class TopicSelection:
    """Which topics to record."""

    topics: tuple[str, ...] = ()
    all_topics: bool = False
    exclude: str | None = None
    include_hidden: bool = False

    def wants(self, topic: str) -> bool:
        """True if ``topic`` is to be recorded."""
        if self.exclude and re.search(self.exclude, topic):
            return False
        if topic in self.topics:
            return True
        if not self.all_topics:
            return False
        return self.include_hidden or not is_hidden(topic)


def is_hidden(topic: str) -> bool:
    """Hidden topics have a name token starting with '_' (e.g. action topics ``/x/_action/status``)."""
    return any(token.startswith("_") for token in topic.split("/") if token)


def fully_qualified(topic: str) -> str:
    """``scan`` -> ``/scan``; the recorder has no namespace, so relative names are from the root."""
    topic = topic.strip()
    return topic if topic.startswith("/") else "/" + topic


@dataclass
class _Subscribed:
    key: int
    msgtype: str
    subscription: Any
    request: Any


@dataclass
class Recorder:
    """Subscriptions of one recorder node; call ``rescan()`` periodically (a node timer does)."""

    node: Any
    sink: ThreadedBagWriter
    selection: TopicSelection
    depth: int = 100
    log: Callable[[str], None] = print
    warn: Callable[[str], None] = print
    images: ImageCompressor | None = None
    """Store Image topics as CompressedImage (``T/compressed``); None: as received."""
    _subscribed: dict[str, _Subscribed] = field(default_factory=dict)
    _bag_topics: set[str] = field(default_factory=set)
    _skipped: set[str] = field(default_factory=set)
    received: int = 0  # messages handed to the sink so far
    tf: TfFeed | None = None  # derive /tf and /tf_static from the recorded /odom and /robot_pose
    tf_errors: int = 0

    _tf_started: bool = False

    def _start_tf(self) -> None:
        """Register /tf and /tf_static (with the first recorded source topic) and write the mounts."""
        if self.tf is None or self._tf_started:
            return
        self._tf_started = True
        self.sink.add_topic(TF_KEY, TF_TOPIC, TF_TYPE, [TF_QOS])
        self.sink.add_topic(TF_STATIC_KEY, TF_STATIC_TOPIC, TF_TYPE, [TF_STATIC_QOS])
        self.sink.put(TF_STATIC_KEY, self.node.get_clock().now().nanoseconds, TfFeed.static_message())
        self.log(f"writing {TF_TOPIC} (from {', '.join(self.tf.sources)}) and {TF_STATIC_TOPIC} (sensor mounts)")

    @property
    def topics(self) -> list[str]:
        """Topics subscribed so far."""
        return sorted(self._subscribed)

    def rescan(self) -> None:
        """Subscribe to newly seen wanted topics; weaken subscriptions new publishers cannot serve."""
        for topic, types in self.node.get_topic_names_and_types():
            if not self.selection.wants(topic) or topic in self._skipped:
                continue
            if self.tf is not None and topic in (TF_TOPIC, TF_STATIC_TOPIC):
                self._skipped.add(topic)
                self.log(f"not recording the live {topic}: it is written from {', '.join(self.tf.sources)}")
                continue
            if topic in self._subscribed:
                self._check_compatible(topic)
                continue
            self._subscribe(topic, types)

    def _offers(self, topic: str, msgtype: str) -> tuple[list[Any], str | None]:
        infos = [i for i in self.node.get_publishers_info_by_topic(topic)
                 if _normalized(i.topic_type) == msgtype]
        rihs01 = next((str(i.topic_type_hash) for i in infos
                       if str(i.topic_type_hash).startswith("RIHS01_")), None)
        return [qos_from_rclpy(i.qos_profile) for i in infos], rihs01

    def _subscribe(self, topic: str, types: Sequence[str]) -> None:
        names = [_normalized(t) for t in types]
        if len(set(names)) > 1:
            self.warn(f"{topic} has several types {names}; recording {names[0]} only")
        msgtype = names[0]
        offers, rihs01 = self._offers(topic, msgtype)
        if not offers:
            return  # only subscribers so far: wait for a publisher to learn its QoS
        try:
            cls = import_message_type(msgtype)
        except UnknownMessageTypeError as exc:
            self._skipped.add(topic)
            self.warn(f"not recording {topic}: {exc}")
            return
        bag_topic, bag_type, bag_hash = topic, msgtype, rihs01
        transform = None
        if self.images is not None and msgtype == IMAGE_TYPE:
            bag_topic, bag_type, bag_hash, transform = compressed_topic(topic), COMPRESSED_TYPE, None, self.images
        if bag_topic in self._bag_topics:
            self._skipped.add(topic)
            self.warn(f"not recording {topic}: the bag already has {bag_topic}")
            return
        key = len(self._subscribed) + len(self._skipped) + 1
        if self.tf is not None and topic in self.tf.sources:
            self._start_tf()
        self.sink.add_topic(key, bag_topic, bag_type, offers, bag_hash, transform)
        self._bag_topics.add(bag_topic)
        request = subscription_qos(offers, self.depth)
        sub = self._create(cls, topic, key, request)
        self._subscribed[topic] = _Subscribed(key, msgtype, sub, request)
        stored = f", stored as {bag_topic} [{bag_type}, {self.images.fmt.value}]" if self.images and transform else ""
        self.log(f"recording {topic} [{msgtype}] offered {describe(offers)}, "
                 f"subscribed {request.reliability.name.lower()}/{request.durability.name.lower()}{stored}")

    def _create(self, cls: Any, topic: str, key: int, request: Any) -> Any:
        from rclpy.event_handler import SubscriptionEventCallbacks

        clock = self.node.get_clock()
        put = self.sink.put
        feed = self.tf if self.tf is not None and topic in self.tf.sources else None

        def on_message(data: bytes) -> None:
            self.received += 1
            now = clock.now().nanoseconds
            put(key, now, data)
            if feed is not None:
                try:
                    tf = feed.feed(topic, data)
                except TfCodecError as exc:
                    self.tf_errors += 1
                    if self.tf_errors in (1, 10, 100, 1000):
                        self.warn(f"{topic}: message {self.tf_errors} not usable for {TF_TOPIC}: {exc}")
                    return
                if tf is not None:
                    put(TF_KEY, now, tf)

        def on_incompatible(event: Any) -> None:
            self.warn(f"{topic}: a publisher offers a QoS incompatible with the recorder "
                      f"(policy {event.last_policy_kind}); re-checking")

        return self.node.create_subscription(
            cls, topic, on_message, request, raw=True,
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=on_incompatible),
        )

    def _check_compatible(self, topic: str) -> None:
        entry = self._subscribed[topic]
        offers, _ = self._offers(topic, entry.msgtype)
        if not offers:
            return
        request = subscription_qos(offers, self.depth)
        if is_weaker_request(request, entry.request):
            self.node.destroy_subscription(entry.subscription)
            entry.subscription = self._create(import_message_type(entry.msgtype), topic, entry.key, request)
            entry.request = request
            self.warn(f"{topic}: publishers now offer {describe(offers)}; re-subscribed "
                      f"{request.reliability.name.lower()}/{request.durability.name.lower()}")

    def stop(self) -> None:
        """Destroy all subscriptions (no more messages reach the sink)."""
        for entry in self._subscribed.values():
            self.node.destroy_subscription(entry.subscription)
        self._subscribed.clear()


def _normalized(name: str) -> str:
    try:
        return normalize_type_name(name)
    except ValueError:
        return name


@dataclass(frozen=True)
class RecordOptions:
    """``subgoal-bag record`` options."""

    output: Path
    selection: TopicSelection
    max_cache_s: float = 1.0
    qos_depth: int = 100
    rescan_s: float = 1.0
    use_sim_time: bool = False
    max_queue_mb: float = 1024.0
    drain_s: float = 5.0  # at most this long taking already delivered messages after SIGINT
    node_name: str = "subgoal_bag_recorder"
    ros_args: tuple[str, ...] = ()
    executor: str = "events"
    compress_images: ImageFormat = ImageFormat.NONE
    jpeg_quality: int = 90
    tf: bool = True  # write /tf and /tf_static derived from /odom and /robot_pose


def _executor(kind: str, context: Any) -> Any:
    """rclpy's EventsExecutor (C++, several times the callback rate) or the SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def _drain(executor: Any, rec: Recorder, quiet_s: float, max_s: float) -> tuple[int, float]:
    """Take what DDS has already delivered before the subscriptions go. Under load the executor runs
    behind (in a whole-graph run at 10x real time, up to 16 s of wall time), and the samples still
    waiting would go with the subscriptions: one run lost the executive's last two events that way.
    Stops after `quiet_s` without a message, or after `max_s` (publishers still running).
    Returns how many messages it took and how long it took them (s)."""
    start = time.monotonic()
    end = start + max_s
    first = last = rec.received
    quiet_since = start
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        if rec.received != last:
            last, quiet_since = rec.received, now
        elif now - quiet_since >= quiet_s:
            break
    return last - first, quiet_since - start


def record(opts: RecordOptions) -> int:
    """Record until SIGINT/SIGTERM, then close the bag. Returns the exit code (0, or 1 on write errors)."""
    from rclpy.clock import Clock, ClockType

    if opts.output.exists():
        raise BagError(f"{opts.output}: output already exists, not overwriting")
    stop = threading.Event()
    with stop_on_signals(stop), ros_node(opts.node_name, opts.ros_args, opts.use_sim_time) as node:
        logger = node.get_logger()
        sim = bool(node.get_parameter("use_sim_time").value)
        writer = BagWriter(opts.output, custom_data={
            "recorder": "subgoal-bag record",
            "timestamps": "receive time, ROS time from /clock" if sim else "receive time, system clock",
        })
        sink = ThreadedBagWriter(writer, opts.max_cache_s, int(opts.max_queue_mb * 2**20),
                                 hold_zero_stamps=sim)
        images = (None if opts.compress_images is ImageFormat.NONE
                  else ImageCompressor(opts.compress_images, opts.jpeg_quality))
        rec = Recorder(node, sink, opts.selection, opts.qos_depth,
                       log=logger.info, warn=logger.warning, images=images,
                       tf=TfFeed.create() if opts.tf else None)
        executor = _executor(opts.executor, node.context)
        executor.add_node(node)
        started = time.monotonic()
        try:
            logger.info(f"recording to {opts.output} (stamps: {'sim' if sim else 'system'} time, "
                        f"flushed to disk at least every {opts.max_cache_s:g} s)")
            rec.rescan()
            # graph re-scans on the steady clock: with use_sim_time, ROS time stands still until /clock
            node.create_timer(opts.rescan_s, rec.rescan, clock=Clock(clock_type=ClockType.STEADY_TIME))
            while not stop.is_set() and sink.error is None:
                executor.spin_once(timeout_sec=0.1)
        finally:
            if sink.error is None:
                taken, took = _drain(executor, rec, DRAIN_QUIET_S, opts.drain_s)
                logger.info(f"after the stop signal: took {taken} more messages in {took:.1f} s")
            rec.stop()
            executor.shutdown(timeout_sec=1.0)
            stats = sink.close()
        elapsed = time.monotonic() - started
        if sink.error is not None:
            logger.error(f"{opts.output}: writing failed: {sink.error}")
            return 1
        total = sum(stats.written.values())
        logger.info(
            f"closed {opts.output}: {total} messages, {stats.bytes_written / 2**20:.1f} MiB "
            f"in {elapsed:.1f} s; "
            f"{stats.flushes} flushes, max {stats.max_flush_lag_s:.2f} s in memory, "
            f"max queue {stats.max_queue_bytes / 2**20:.1f} MiB"
        )
        for topic in sorted(stats.written):
            dropped = stats.dropped.get(topic, 0)
            rejected = stats.rejected.get(topic, 0)
            logger.info(f"  {topic}: {stats.written[topic]} written"
                        + (f", {dropped} DROPPED" if dropped else "")
                        + (f", {rejected} REJECTED (first: {stats.first_rejection.get(topic, '')})"
                           if rejected else ""))
    return 0
