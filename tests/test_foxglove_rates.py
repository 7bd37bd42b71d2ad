"""The Foxglove bridge's rate limits, sampled subscriptions and JPEG camera channel, without DDS: the `Bridge`
class driven by a stand-in rclpy node, a stand-in sampler node and an injected wall clock; channels record
what they would send. The JPEG frames are read back with rosbags' deserializer and OpenCV."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosbags.typesys import Stores, get_typestore
from subgoal_bag.images import decode_compressed
from subgoal_bringup.foxglove_bridge import (
    DEFAULT_MAX_RATES,
    EVERY_MESSAGE_DEPTH,
    TICK_S,
    Bridge,
    RateLimiter,
    RateRule,
    SampledSimTime,
    UsageError,
    clock_ns,
    default_rules,
    rate_for,
    run_ticks,
)
from subgoal_bringup.foxglove_bridge import main as bridge_main

pytestmark = pytest.mark.unit

STORE = get_typestore(Stores.ROS2_JAZZY)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Clock:
    """The injected wall clock."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@dataclass
class Sub:
    topic: str
    callback: Any
    qos: Any
    node: FakeNode
    msg_type: Any = None
    newest: bytes | None = None  # a sampled subscription's history (depth 1)
    pending: list[tuple[bytes, int | None]] = field(default_factory=list)  # a drained one's: (data, received ns)
    taken: int = 0

    @property
    def handle(self) -> Sub:
        return self

    def __enter__(self) -> Sub:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def take_message(self, msg_type: Any, raw: bool) -> tuple[bytes, dict[str, int]] | None:
        assert raw
        if self.pending:
            self.taken += 1
            data, received_ns = self.pending.pop(0)
            return data, ({} if received_ns is None else {"received_timestamp": received_ns})
        if self.newest is None:
            return None
        data, self.newest = self.newest, None
        self.taken += 1
        return data, {}


@dataclass
class Info:
    qos_profile: Any


@dataclass
class FakeNode:
    """What the bridge asks of its rclpy node: the graph, subscriptions, a clock and a logger."""

    graph: dict[str, tuple[str, Any]] = field(default_factory=dict)  # topic -> (ROS type, publisher QoS or None)
    subs: dict[str, Sub] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def get_topic_names_and_types(self) -> list[tuple[str, list[str]]]:
        return [(t, [ty]) for t, (ty, _) in self.graph.items()]

    def get_publishers_info_by_topic(self, topic: str) -> list[Info]:
        qos = self.graph.get(topic, ("", None))[1]
        return [] if qos is None else [Info(qos)]

    def create_subscription(self, msg_type: Any, topic: str, callback: Any, qos: Any, raw: bool = False) -> Sub:
        assert raw and topic not in self.subs
        sub = self.subs[topic] = Sub(topic, callback, qos, self, msg_type)
        return sub

    def destroy_subscription(self, sub: Sub) -> None:
        assert self.subs.pop(sub.topic) is sub

    def get_clock(self) -> Any:
        return self

    def now(self) -> Any:
        return self

    nanoseconds = 42

    def get_logger(self) -> Any:
        return self

    def warning(self, text: str, **_kw: Any) -> None:
        self.warnings.append(text)


class Recorder:
    """A channel: what it logged, and to whom."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.sent: list[tuple[bytes, int | None]] = []
        self.log_times: list[int | None] = []

    def log(self, data: bytes, log_time: int | None = None, sink_id: int | None = None) -> None:
        self.sent.append((bytes(data), sink_id))
        self.log_times.append(log_time)


class RecordingBridge(Bridge):
    def _channel(self, topic: str, msgtype: str) -> Any:
        self.defs.definition(msgtype)  # the schema exists
        return Recorder(topic)


def sent(bridge: Bridge, topic: str) -> list[bytes]:
    return [d for d, _ in bridge.topics[topic].channel.sent]


def image_cdr(stamp_sec: int, width: int = 64, height: int = 48) -> tuple[bytes, np.ndarray[Any, Any]]:
    y, x = np.mgrid[0:height, 0:width]
    pixels = np.stack([x * 4 % 256, y * 5 % 256, (x + y) * 2 % 256], axis=-1).astype(np.uint8)
    t = STORE.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=stamp_sec, nanosec=0),
                                      frame_id="camera")
    msg = t["sensor_msgs/msg/Image"](header=header, height=height, width=width, encoding="rgb8", is_bigendian=0,
                                     step=width * 3, data=pixels.reshape(-1))
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/Image")), pixels


def pose_cdr(topic: str, sec: int) -> bytes:
    t = STORE.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=0), frame_id="map")
    pose = t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=0.1 * sec, y=0.0, z=0.0),
                                       orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    if topic == "/odom":
        cov = np.zeros(36, dtype=np.float64)
        msg = t["nav_msgs/msg/Odometry"](
            header=header, child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=t["geometry_msgs/msg/Twist"](
                linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)), covariance=cov))
        return bytes(STORE.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
    msg = t["geometry_msgs/msg/PoseStamped"](header=header, pose=pose)
    return bytes(STORE.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))


def make(graph: dict[str, tuple[str, Any]], rules: list[RateRule] | None = None,
         sampled: bool = True) -> tuple[RecordingBridge, FakeNode, FakeNode, Clock]:
    node, sampler, clock = FakeNode(dict(graph)), FakeNode(), Clock()
    bridge = RecordingBridge(node, None, rules=rules, sampler=sampler if sampled else None, clock=clock,
                             wall_ns=lambda: round(clock.t * 1e9))
    bridge.scan_graph()
    return bridge, node, sampler, clock


def arrive(node: FakeNode, topic: str, data: bytes, clock: Clock | None = None) -> None:
    """A message received by a drained subscription (now on `clock`, when given)."""
    node.subs[topic].pending.append((data, None if clock is None else round(clock.t * 1e9)))


def subscribe(bridge: Bridge, client: int, *topics: str) -> None:
    for topic in topics:
        bridge.on_subscribe(client, topic)
    bridge.tick()


# -- the limiter and the rules -----------------------------------------------------------------------


def test_limiter_lets_through_its_rate_from_a_faster_jittery_source() -> None:
    clock = Clock()
    limiter = RateLimiter(5.0, clock)
    passed = []
    for i in range(400):  # 20 Hz for 20 s, each arrival up to 3 ms late
        clock.t = 100.0 + i * 0.05 + (0.003 if i % 3 else 0.0)
        if limiter.allow():
            passed.append(clock.t)
    assert len(passed) == 100  # 5 Hz, not fewer because of the jitter
    gaps = np.diff(passed)  # a late arrival is made up for by the next one due: within one arrival period
    assert gaps.min() > 0.2 - 0.05 - 1e-9 and gaps.max() < 0.2 + 0.05 + 1e-9
    clock.t += 10.0  # after a pause the first message goes at once, the next a period later
    assert limiter.allow() and not limiter.allow()
    clock.t += 0.2
    assert limiter.ready() and limiter.allow()


def test_zero_is_unlimited_and_rules_match_in_order() -> None:
    assert all(RateLimiter(0.0).allow() for _ in range(100))
    rules = [RateRule.parse("^/camera/=0"), *default_rules()]
    assert rate_for("/camera/image_raw", rules) == 0.0  # the user's rule before the default
    assert rate_for("/camera/image_raw", default_rules()) == 2.0
    assert rate_for("/camera/image_raw/compressed", default_rules()) == 5.0
    assert rate_for("/map", default_rules()) == 0.0
    assert RateRule.parse("^/a=b$=2.5").pattern.pattern == "^/a=b$"  # split at the last '='


@pytest.mark.parametrize(("arg", "problem"), [
    ("/scan", "expected TOPIC_REGEX=HZ"), ("=5", "expected TOPIC_REGEX=HZ"), ("/scan=fast", "'fast' is not a rate"),
    ("/scan=-1", "must be >= 0"), ("/scan=inf", "must be >= 0"), ("(=2", "bad regex")])
def test_bad_max_rate_is_one_line_and_exit_2(arg: str, problem: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(UsageError, match=problem.replace("(", r"\(")):
        RateRule.parse(arg)
    assert bridge_main(["--max-rate", arg]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"subgoal-foxglove: error: --max-rate {arg!r}: "), err


def test_ros_arguments_a_launch_file_appends_go_to_rclpy(capsys: pytest.CaptureFixture[str]) -> None:
    # launch_ros' Node(name=...) runs `subgoal-foxglove ARGS --ros-args -r __node:=NAME`
    assert bridge_main(["--port", "70000", "--ros-args", "-r", "__node:=foxglove_bridge"]) == 2
    assert capsys.readouterr().err == "subgoal-foxglove: error: --port 70000: not a TCP port\n"


def test_defaults_are_valid_rules() -> None:
    assert len(default_rules()) == len(DEFAULT_MAX_RATES)


# -- the bridge --------------------------------------------------------------------------------------

CAMERA = {"/camera/image_raw": ("sensor_msgs/msg/Image", qos_profile_sensor_data),
          "/camera/image_raw/compressed": ("sensor_msgs/msg/CompressedImage", None)}  # subscribed, not published


def test_camera_as_jpeg_sampled_at_its_rate_and_read_back() -> None:
    bridge, node, sampler, clock = make(CAMERA)
    assert bridge.topics["/camera/image_raw/compressed"].image_source == "/camera/image_raw"
    subscribe(bridge, 1, "/camera/image_raw/compressed")
    # sampled: the subscription is on the node no executor spins, keeping only the newest frame
    assert "/camera/image_raw" in sampler.subs and not node.subs
    sub = sampler.subs["/camera/image_raw"]
    assert sub.qos.depth == 1
    frames = []
    for i in range(40):  # 2 s of ticks; the camera has a new frame before each
        clock.t += 0.05
        sub.newest, pixels = image_cdr(i)
        frames.append(pixels)
        bridge.tick()
    out = sent(bridge, "/camera/image_raw/compressed")
    assert len(out) == 10 and sub.taken == 10  # 5 Hz: frames not due are never taken
    msg: Any = STORE.deserialize_cdr(out[-1], "sensor_msgs/msg/CompressedImage")
    assert msg.format == "rgb8; jpeg compressed bgr8" and msg.header.frame_id == "camera"
    back = decode_compressed(msg.format, msg.data)
    original = frames[msg.header.stamp.sec]
    assert back.shape == original.shape
    assert np.abs(back.astype(int) - original.astype(int)).mean() < 6  # JPEG: close, not exact
    assert not sent(bridge, "/camera/image_raw")  # nobody asked for the raw frames
    subscribe(bridge, 1)
    bridge.on_unsubscribe(1, "/camera/image_raw/compressed")
    bridge.tick()
    assert not sampler.subs and not node.subs


def test_raw_and_jpeg_together_each_at_its_own_rate() -> None:
    bridge, _node, sampler, clock = make(CAMERA)
    subscribe(bridge, 1, "/camera/image_raw", "/camera/image_raw/compressed")
    sub = sampler.subs["/camera/image_raw"]  # one subscription feeds both channels
    for i in range(40):
        clock.t += 0.05
        sub.newest, _ = image_cdr(i)
        bridge.tick()
    assert len(sent(bridge, "/camera/image_raw")) == 4  # 2 Hz
    assert len(sent(bridge, "/camera/image_raw/compressed")) == 10  # 5 Hz
    raw: Any = STORE.deserialize_cdr(sent(bridge, "/camera/image_raw")[0], "sensor_msgs/msg/Image")
    assert raw.encoding == "rgb8"  # forwarded as received


def test_a_channel_not_due_when_the_frame_was_taken_gets_it_at_its_own_due_time() -> None:
    bridge, _node, sampler, clock = make(CAMERA)
    subscribe(bridge, 1, "/camera/image_raw", "/camera/image_raw/compressed")
    sub = sampler.subs["/camera/image_raw"]
    first, _ = image_cdr(1)
    last, _ = image_cdr(2)
    sub.newest = first
    clock.t += 0.05
    bridge.tick()  # both channels due: both get the first frame
    clock.t += 0.05
    sub.newest = last  # the camera's last frame; the JPEG channel is due at +0.2 s, the raw one at +0.5 s
    for _ in range(20):
        clock.t += 0.05
        bridge.tick()
    assert sent(bridge, "/camera/image_raw") == [first, last]  # taken for the JPEG channel, kept for the raw one
    jpeg: list[Any] = [STORE.deserialize_cdr(d, "sensor_msgs/msg/CompressedImage")
                       for d in sent(bridge, "/camera/image_raw/compressed")]
    assert [m.header.stamp.sec for m in jpeg] == [1, 2]  # each frame once
    assert sub.taken == 2


def test_jittered_ticks_at_the_limit_rate_all_pass() -> None:
    # /odom limited to 20 Hz, the tick rate: each tick up to 20 ms late, the first one the latest
    bridge, _node, sampler, clock = make({"/odom": TF_GRAPH["/odom"]})
    subscribe(bridge, 1, "/odom")
    sub = sampler.subs["/odom"]
    lateness = np.random.default_rng(4).uniform(0.0, 0.02, size=60)
    lateness[0] = 0.02
    start = clock.t
    for i, late in enumerate(lateness):
        clock.t = start + 0.05 * (i + 1) + late
        sub.newest = pose_cdr("/odom", i + 1)
        bridge.tick()
    assert len(sent(bridge, "/odom")) == 60 and bridge.held_back == 0


def test_unlimited_camera_is_drained_forwarding_every_frame() -> None:
    bridge, node, sampler, clock = make(CAMERA, rules=[RateRule.parse(".*=0")])
    subscribe(bridge, 1, "/camera/image_raw", "/camera/image_raw/compressed")
    assert not sampler.subs and list(node.subs) == ["/camera/image_raw"]
    for i in range(12):
        clock.t += 0.01
        arrive(node, "/camera/image_raw", image_cdr(i)[0], clock)
        if i % 5 == 4:
            bridge.tick()
    bridge.tick()
    assert len(sent(bridge, "/camera/image_raw")) == 12 and len(sent(bridge, "/camera/image_raw/compressed")) == 12


def test_every_message_topics_are_drained_at_the_ticks_oldest_first() -> None:
    # /map, latched, limited above the tick rate: every message goes, taken at the tick, none called back
    bridge, node, sampler, _clock = make({"/map": ("nav_msgs/msg/OccupancyGrid", LATCHED)},
                                         rules=[RateRule.parse("/map=50")])
    subscribe(bridge, 1, "/map")
    sub = node.subs["/map"]
    assert sub.qos.depth == EVERY_MESSAGE_DEPTH and not sampler.subs
    sub.pending = [(f"map {i}".encode(), None) for i in range(3)]
    bridge.tick()
    assert sent(bridge, "/map") == [b"map 0", b"map 1", b"map 2"] and sub.taken == 3
    bridge.tick()  # nothing new
    assert len(sent(bridge, "/map")) == 3


class FakeStop:
    """`run_ticks`'s stop event on the injected clock: waiting advances it; set after `until`."""

    def __init__(self, clock: Clock, until: float) -> None:
        self.clock, self.until = clock, until

    def is_set(self) -> bool:
        return self.clock.t >= self.until

    def wait(self, timeout: float) -> bool:
        self.clock.t += timeout
        return self.is_set()


class CountingBridge:
    def __init__(self, clock: Clock, slow_at: int = -1) -> None:
        self.clock, self.slow_at = clock, slow_at
        self.ticks: list[float] = []
        self.scans: list[float] = []

    def tick(self) -> None:
        self.ticks.append(self.clock.t)
        if len(self.ticks) == self.slow_at:
            self.clock.t += 0.3  # a tick that took 0.3 s (a loaded machine)

    def scan_graph(self) -> None:
        self.scans.append(self.clock.t)


def test_the_loop_ticks_at_the_tick_rate_and_scans_at_its_period() -> None:
    clock = Clock()
    bridge = CountingBridge(clock)
    run_ticks(bridge, FakeStop(clock, clock.t + 1.99), rescan_s=1.0, clock=clock)  # type: ignore[arg-type]
    assert len(bridge.ticks) == 40 and len(bridge.scans) == 2
    assert np.allclose(np.diff(bridge.ticks), TICK_S)
    # a slow tick: the loop goes on a tick after it, no burst of ticks to catch up
    clock = Clock()
    slow = CountingBridge(clock, slow_at=5)
    run_ticks(slow, FakeStop(clock, clock.t + 0.99), rescan_s=1.0, clock=clock)  # type: ignore[arg-type]
    assert np.diff(slow.ticks).min() >= TICK_S - 1e-9
    assert len(slow.ticks) == 5 + 9  # 0.00-0.20, the fifth ending at 0.50; then 0.55-0.95


@pytest.mark.parametrize(("argv", "problem"), [(["--nice", "20"], "--nice 20: not in 0-19"),
                                               (["--rescan-s", "0"], "--rescan-s 0.0: must be > 0")])
def test_bad_nice_or_rescan_is_one_line_and_exit_2(argv: list[str], problem: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert bridge_main(argv) == 2
    err = capsys.readouterr().err
    assert err == f"subgoal-foxglove: error: {problem}\n", err


def test_a_published_compressed_topic_is_forwarded_instead_of_made() -> None:
    graph = dict(CAMERA)
    graph["/camera/image_raw/compressed"] = ("sensor_msgs/msg/CompressedImage", qos_profile_sensor_data)
    bridge, node, _sampler, _clock = make(graph, sampled=False)
    subscribe(bridge, 1, "/camera/image_raw/compressed")
    assert list(node.subs) == ["/camera/image_raw/compressed"]
    arrive(node, "/camera/image_raw/compressed", b"as published")
    bridge.tick()
    assert sent(bridge, "/camera/image_raw/compressed") == [b"as published"]


def test_a_latched_topic_limited_within_the_tick_rate_is_sampled_and_its_newest_state_arrives() -> None:
    bridge, node, sampler, clock = make({"/map": ("nav_msgs/msg/OccupancyGrid", LATCHED)},
                                        rules=[RateRule.parse("/map=1")])
    subscribe(bridge, 1, "/map")
    assert list(sampler.subs) == ["/map"] and not node.subs
    sub = sampler.subs["/map"]
    assert sub.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL and sub.qos.depth == 1
    for i in range(5):  # five maps within a wall second, then nothing: the last one still arrives
        sub.newest = f"map {i}".encode()
        clock.t += 0.05
        bridge.tick()
    for _ in range(30):
        clock.t += 0.05
        bridge.tick()
    assert sent(bridge, "/map") == [b"map 0", b"map 4"]
    subscribe(bridge, 2, "/map")
    assert bridge.topics["/map"].channel.sent[-1] == (b"map 4", 2)  # the newest, to the new client only


def test_a_latched_topic_above_the_tick_rate_is_not_limited_and_reaches_late_clients() -> None:
    bridge, node, sampler, _clock = make({"/map": ("nav_msgs/msg/OccupancyGrid", LATCHED)},
                                         rules=[RateRule.parse("/map=50")])
    subscribe(bridge, 1, "/map")
    assert list(node.subs) == ["/map"] and not sampler.subs
    for i in range(5):  # five maps at once: a limit could drop the newest, so every one is sent
        arrive(node, "/map", f"map {i}".encode())
    bridge.tick()
    assert sent(bridge, "/map") == [f"map {i}".encode() for i in range(5)]
    subscribe(bridge, 2, "/map")
    assert bridge.topics["/map"].channel.sent[-1] == (b"map 4", 2)


def test_unlimited_latched_topics_are_called_back() -> None:
    bridge, node, sampler, _clock = make({"/objects": ("visualization_msgs/msg/MarkerArray", LATCHED)})
    subscribe(bridge, 1, "/objects")
    assert list(node.subs) == ["/objects"] and not sampler.subs


TF_GRAPH = {"/odom": ("nav_msgs/msg/Odometry", qos_profile_sensor_data),
            "/robot_pose": ("geometry_msgs/msg/PoseStamped", QoSProfile(depth=10))}


def tf_counts(bridge: Bridge) -> tuple[dict[str, int], list[Any]]:
    children: dict[str, int] = {}
    map_odom = []
    for data in sent(bridge, "/tf"):
        message: Any = STORE.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
        for tf in message.transforms:
            children[tf.child_frame_id] = children.get(tf.child_frame_id, 0) + 1
            if tf.child_frame_id == "odom":
                map_odom.append(tf.transform.translation)
    return children, map_odom


def test_tf_above_the_tick_rate_takes_every_source_message_and_limits_each_frame_pair() -> None:
    bridge, node, sampler, clock = make(TF_GRAPH, rules=[RateRule.parse("^/tf$=30"), *default_rules()])
    subscribe(bridge, 1, "/tf", "/odom")
    # /odom's channel is limited to 20 Hz, but /tf at 30 Hz needs more than ticks: drained, not sampled
    assert set(node.subs) == {"/odom", "/robot_pose"} and not sampler.subs
    for i in range(1, 201):  # 200 Hz each for 1 s, taken at the ticks (every 50 ms: 10 each a tick)
        clock.t += 0.005
        arrive(node, "/odom", pose_cdr("/odom", i), clock)
        arrive(node, "/robot_pose", pose_cdr("/robot_pose", i), clock)
        if i % 10 == 0:
            bridge.tick()
    assert len(sent(bridge, "/odom")) == 20
    children, _ = tf_counts(bridge)
    assert children == {"base_link": 30, "odom": 30}  # 30 Hz per frame pair, limited at the reception times
    assert bridge.held_back == 180 + 2 * 170
    # the client leaves /tf: /odom alone is now sampled on the spare node, /robot_pose not subscribed
    bridge.on_unsubscribe(1, "/tf")
    bridge.tick()
    assert not node.subs and list(sampler.subs) == ["/odom"]


def test_tf_from_sampled_sources_places_the_robot() -> None:
    bridge, node, sampler, clock = make(TF_GRAPH)  # defaults: /tf 20 Hz, the poses 20 Hz
    subscribe(bridge, 1, "/tf")
    assert not node.subs and set(sampler.subs) == {"/odom", "/robot_pose"}
    for i in range(1, 401):  # the sources at 200 Hz (1 s of stamps each 1 s apart), a tick every 10th
        clock.t += 0.005
        sampler.subs["/odom"].newest = pose_cdr("/odom", i)
        sampler.subs["/robot_pose"].newest = pose_cdr("/robot_pose", i)
        if i % 10 == 0:
            bridge.tick()
    children, map_odom = tf_counts(bridge)
    assert children["base_link"] == 40 and children["odom"] >= 39  # one a tick each (the last may wait)
    # odom and map poses coincide here (both x = 0.1 s): map -> odom is the identity at every stamp
    assert all(abs(t.x) < 1e-9 and abs(t.y) < 1e-9 for t in map_odom)
    assert sampler.subs["/odom"].taken == 40


def test_clock_ns_reads_the_cdr_clock() -> None:
    t = STORE.types
    msg = t["rosgraph_msgs/msg/Clock"](clock=t["builtin_interfaces/msg/Time"](sec=12, nanosec=345))
    assert clock_ns(bytes(STORE.serialize_cdr(msg, "rosgraph_msgs/msg/Clock"))) == 12_000_000_345
    with pytest.raises(ValueError, match="12 bytes"):
        clock_ns(b"\x00\x01\x00\x00")


def test_sim_time_is_the_sampled_clock() -> None:
    sampler = FakeNode()
    sim_time = SampledSimTime(sampler)
    node = FakeNode({"/map": ("nav_msgs/msg/OccupancyGrid", LATCHED)})
    bridge = RecordingBridge(node, None, sampler=sampler, clock=Clock(), sim_time=sim_time)
    bridge.scan_graph()
    t = STORE.types
    clock_sub = sampler.subs["/clock"]
    clock_sub.newest = bytes(STORE.serialize_cdr(t["rosgraph_msgs/msg/Clock"](
        clock=t["builtin_interfaces/msg/Time"](sec=7, nanosec=0)), "rosgraph_msgs/msg/Clock"))
    subscribe(bridge, 1, "/map")
    arrive(node, "/map", b"map")
    bridge.tick()
    assert bridge.topics["/map"].channel.log_times == [7_000_000_000]
