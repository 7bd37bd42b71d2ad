"""`subgoal-foxglove`: the ROS graph over the Foxglove WebSocket protocol (foxglove-sdk), no ROS install needed.

    subgoal-foxglove [--port 8765] [--host 127.0.0.1] [--use-sim-time] [--exclude REGEX]

Every topic with a publisher (map, scan, robot poses, objects, the executive's markers, the
exploration coverage, the camera, ...) is advertised as a channel in the topic's own ROS 2 type
(`cdr` messages, `ros2msg` schema from rosbags' Jazzy type store), so the Foxglove app decodes
them as it decodes a rosbag2 MCAP file. A topic is subscribed in ROS only while a client subscribes
to its channel, raw (the CDR bytes are forwarded as they arrive, never decoded): a bridge nobody
watches costs the graph nothing but the graph scans. Latched (transient local) topics are cached and
sent to each client when it subscribes. /tf and /tf_static are made here from /odom and /robot_pose
(`subgoal_bag.tf`, the same transforms the bag recorder writes; tf2_msgs is not in the PyPI wheels),
so the 3D panel places everything in `map`.

Listens on 127.0.0.1 unless `--host` says otherwise (the network rule: nothing served beyond the
machine by default). Runs until SIGINT/SIGTERM.
"""
from __future__ import annotations

import argparse
import queue
import re
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from foxglove.websocket import ServerListener

PROG = "subgoal-foxglove"
DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
NODE_NAME = "foxglove_bridge"
DEFAULT_EXCLUDE = r"^/(rosout|parameter_events)$"


class UsageError(Exception):
    """Bad command line: one line, exit 2."""


@dataclass
class _Topic:
    topic: str
    msgtype: str
    channel: Any
    latched: bool = False
    clients: set[int] = field(default_factory=set)
    subscription: Any = None
    last: bytes | None = None  # latched topics: the newest message, for clients that come later


class Bridge:
    """Channels for the graph's topics; ROS subscriptions follow the clients' subscriptions.

    Everything touching rclpy runs on the executor thread (`tick`); the server's callbacks only queue."""

    def __init__(self, node: Any, context: Any, exclude: str | None = DEFAULT_EXCLUDE) -> None:
        from subgoal_bag.msgtypes import MessageDefinitions
        from subgoal_bag.tf import TfFeed

        self.node = node
        self.context = context
        self.exclude = re.compile(exclude) if exclude else None
        self.defs = MessageDefinitions()
        self.topics: dict[str, _Topic] = {}
        self.requests: queue.SimpleQueue[tuple[str, str, int]] = queue.SimpleQueue()
        self.feed = TfFeed.create()
        self.lock = threading.Lock()
        self.forwarded = 0
        self._tf: _Topic | None = None
        self._tf_static: _Topic | None = None
        self._add_tf_channels()

    # -- channels ------------------------------------------------------------------------------

    def _channel(self, topic: str, msgtype: str) -> Any:
        import foxglove

        msgdef, _ = self.defs.definition(msgtype)
        schema = foxglove.Schema(name=msgtype, encoding="ros2msg", data=msgdef.encode())
        return foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self.context)

    def _add_tf_channels(self) -> None:
        from subgoal_bag.tf import TF_STATIC_TOPIC, TF_TOPIC, TF_TYPE, TfFeed

        self._tf = self.topics[TF_TOPIC] = _Topic(TF_TOPIC, TF_TYPE, self._channel(TF_TOPIC, TF_TYPE))
        self._tf_static = self.topics[TF_STATIC_TOPIC] = _Topic(
            TF_STATIC_TOPIC, TF_TYPE, self._channel(TF_STATIC_TOPIC, TF_TYPE), latched=True,
            last=TfFeed.static_message())

    def scan_graph(self) -> None:
        """Advertise every new topic of the graph (not hidden, not excluded, not /tf*) as soon as its type
        is known, from a publisher or a subscriber: a channel that exists before a client connects avoids
        foxglove-sdk 0.30.3's race where a channel advertised while the server is busy answers an
        immediate subscribe with "Unknown channel ID"."""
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
            self.topics[topic] = _Topic(topic, msgtype, self._channel(topic, msgtype))
        self._reconcile()  # topics a client wants whose first publisher has appeared

    # -- client subscriptions (server thread: queue only) ----------------------------------------

    def on_subscribe(self, client_id: int, topic: str) -> None:
        self.requests.put(("sub", topic, client_id))

    def on_unsubscribe(self, client_id: int, topic: str) -> None:
        self.requests.put(("unsub", topic, client_id))

    # -- executor thread -----------------------------------------------------------------------

    def tick(self) -> None:
        """Apply the queued client (un)subscriptions to the ROS subscriptions."""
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

    def _wanted(self) -> set[str]:
        wanted = {t for t, e in self.topics.items() if e.clients and e is not self._tf and e is not self._tf_static}
        if self._tf is not None and self._tf.clients:
            wanted.update(self.feed.sources)
        return wanted

    def _reconcile(self) -> None:
        wanted = self._wanted()
        for topic, entry in self.topics.items():
            if entry.subscription is not None and topic not in wanted:
                self.node.destroy_subscription(entry.subscription)
                entry.subscription = None
            elif entry.subscription is None and topic in wanted and self.node.get_publishers_info_by_topic(topic):
                entry.subscription = self._subscribe(entry)  # with the QoS its publishers offer

    def _subscribe(self, entry: _Topic) -> Any:
        from subgoal_bag.msgtypes import import_message_type
        from subgoal_bag.qos import is_latched, qos_from_rclpy, subscription_qos

        offers = [qos_from_rclpy(i.qos_profile) for i in self.node.get_publishers_info_by_topic(entry.topic)]
        qos = subscription_qos(offers, 10)
        entry.latched = is_latched(offers)
        tf_source = entry.topic in self.feed.sources
        channel = entry.channel
        tf_channel = self._tf.channel if self._tf is not None else None

        def on_message(data: bytes) -> None:
            now = self._now()
            if entry.clients:
                channel.log(data, log_time=now)
                self.forwarded += 1
            if entry.latched:
                entry.last = data
            if tf_source and tf_channel is not None and self._tf is not None and self._tf.clients:
                try:
                    out = self.feed.feed(entry.topic, data)
                except Exception as exc:  # TfCodecError: a malformed source message, keep going
                    self.node.get_logger().warning(f"{entry.topic}: not usable for /tf: {exc}",
                                                   throttle_duration_sec=10.0)
                    return
                if out is not None:
                    tf_channel.log(out, log_time=now)

        return self.node.create_subscription(import_message_type(entry.msgtype), entry.topic, on_message, qos,
                                             raw=True)

    def _now(self) -> int:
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
    p.add_argument("--use-sim-time", action="store_true", help="message log times on the /clock time")
    p.add_argument("--exclude", default=DEFAULT_EXCLUDE, metavar="REGEX",
                   help=f"topics not to advertise (default {DEFAULT_EXCLUDE!r})")
    p.add_argument("--rescan-s", type=float, default=1.0, help="graph scan period, wall s (default 1)")
    return p


def serve(ns: argparse.Namespace, stop: threading.Event) -> int:
    """Run the bridge until `stop` is set; returns the exit code."""
    import foxglove
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    ros_context = rclpy.Context()
    rclpy.init(args=[PROG], context=ros_context, signal_handler_options=SignalHandlerOptions.NO)
    overrides = [Parameter("use_sim_time", value=True)] if ns.use_sim_time else None
    node = rclpy.create_node(NODE_NAME, context=ros_context, parameter_overrides=overrides)
    fox_context = foxglove.Context()
    bridge = Bridge(node, fox_context, ns.exclude)
    try:
        server = foxglove.start_server(name=PROG, host=ns.host, port=ns.port, context=fox_context,
                                       server_listener=_Listener(bridge))
    except Exception as exc:  # the address is taken or not ours
        node.destroy_node()
        ros_context.try_shutdown()
        raise UsageError(f"cannot listen on {ns.host}:{ns.port}: {exc}") from None
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    node.create_timer(ns.rescan_s, bridge.scan_graph, clock=steady)
    node.create_timer(0.05, bridge.tick, clock=steady)
    bridge.scan_graph()
    print(f"{PROG}: serving ws://{ns.host}:{server.port} (Foxglove: open connection, Foxglove WebSocket)",
          file=sys.stderr, flush=True)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        server.stop()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ros_context.try_shutdown()
    print(f"{PROG}: stopped ({bridge.forwarded} messages forwarded)", file=sys.stderr, flush=True)
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """Run `subgoal-foxglove`; 2 with one line for bad input."""
    from subgoal_bag.runtime import stop_on_signals

    argv = list(sys.argv[1:] if args is None else args)
    try:
        ns = build_parser().parse_args(argv)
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
        with stop_on_signals(stop):
            return serve(ns, stop)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
