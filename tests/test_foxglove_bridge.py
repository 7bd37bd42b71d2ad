"""`subgoal-foxglove` as a process: channels in the topics' ROS types, ROS subscriptions only while a
client subscribes, latched topics for late clients, /tf made from /odom and /robot_pose, the camera as
JPEG on `/camera/image_raw/compressed`, rate-limited topics sampled by the bridge's second node, log
times from /clock with --use-sim-time, loopback only."""
from __future__ import annotations

import asyncio
import socket
import time
from typing import Any

import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, LaserScan
from subgoal_bag.images import decode_compressed
from subgoal_bringup.foxglove_bridge import SAMPLER_NODE_NAME
from subgoal_bringup.foxglove_bridge import main as bridge_main
from subgoal_bringup.foxglove_client import watch

pytestmark = [pytest.mark.node, pytest.mark.topic]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
STORE = get_typestore(Stores.ROS2_JAZZY)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_serves_topics_latched_map_and_tf_to_clients(launch: Any, probe: Any) -> None:
    node = probe.node
    grid = node.create_publisher(OccupancyGrid, "/map", LATCHED)
    m = OccupancyGrid()
    m.header.frame_id = "map"
    m.info.width = m.info.height = 4
    m.info.resolution = 0.5
    m.data = [0] * 16
    grid.publish(m)
    scan = node.create_publisher(LaserScan, "/scan", qos_profile_sensor_data)
    odom = node.create_publisher(Odometry, "/odom", qos_profile_sensor_data)
    pose = node.create_publisher(PoseStamped, "/robot_pose", 10)
    camera = node.create_publisher(Image, "/camera/image_raw", qos_profile_sensor_data)
    clock = node.create_publisher(Clock, "/clock", 10)
    frame = Image()
    frame.header.frame_id, frame.width, frame.height, frame.encoding, frame.step = "camera", 32, 24, "rgb8", 96
    frame.data = bytes((3 * i) % 256 for i in range(32 * 24 * 3))
    port = free_port()
    bridge = launch("subgoal_bringup", "subgoal-foxglove",
                    args=["--port", str(port), "--rescan-s", "0.2", "--use-sim-time"])
    url = f"ws://127.0.0.1:{port}"
    probe.wait_for(lambda: "serving ws://127.0.0.1" in bridge.log(), 30, "the bridge to listen")
    time.sleep(1.0)  # a graph scan
    # nobody watches: the bridge subscribes to nothing
    assert not any(i.node_name == "foxglove_bridge" for i in node.get_subscriptions_info_by_topic("/scan"))

    async def client() -> Any:
        async def publish() -> None:
            for i in range(1, 400):
                s = LaserScan()
                s.header.frame_id = "laser"
                s.ranges = [1.0] * 10
                scan.publish(s)
                o = Odometry()
                o.header.frame_id, o.child_frame_id = "odom", "base_link"
                o.header.stamp.sec = i
                o.pose.pose.orientation.w = 1.0
                odom.publish(o)
                await asyncio.sleep(0.01)
                p = PoseStamped()
                p.header.frame_id, p.header.stamp.sec = "map", i
                p.pose.position.x = 1.0
                p.pose.orientation.w = 1.0
                pose.publish(p)
                camera.publish(frame)
                c = Clock()
                c.clock.sec = 1000  # the sim time the bridge stamps with
                clock.publish(c)
                await asyncio.sleep(0.02)

        # the rate-limited topics (/scan, the camera, /odom and /robot_pose for /tf) are sampled by the
        # bridge's second node, not drained by its first: seen while the client is connected
        sampled: dict[str, list[str]] = {}

        def bridge_subscribers(_obs: Any) -> bool:
            for t in ("/scan", "/camera/image_raw", "/odom", "/robot_pose"):
                sampled[t] = sorted(i.node_name for i in node.get_subscriptions_info_by_topic(t)
                                    if i.node_name.startswith("foxglove_bridge"))
            return all(sampled.values())

        task = asyncio.create_task(publish())
        wanted = ["/map", "/scan", "/tf", "/tf_static", "/camera/image_raw/compressed"]
        obs = await watch(url, 12.0, wanted, connect_timeout_s=10, until_all=wanted, until=bridge_subscribers)
        task.cancel()
        return obs, sampled

    obs, sampled = asyncio.run(client())
    assert obs.advertised["/scan"] == "sensor_msgs/msg/LaserScan"
    assert obs.advertised["/tf"] == "tf2_msgs/msg/TFMessage"
    assert obs.advertised["/camera/image_raw/compressed"] == "sensor_msgs/msg/CompressedImage"
    assert {"/map", "/scan", "/tf", "/tf_static", "/odom", "/robot_pose", "/camera/image_raw"} <= set(obs.advertised)
    for topic in ("/map", "/scan", "/tf", "/tf_static", "/camera/image_raw/compressed"):
        assert obs.counts.get(topic, 0) >= 1, (topic, obs.counts, bridge.log())
    assert all(names == [SAMPLER_NODE_NAME] for names in sampled.values()), sampled
    jpeg: Any = STORE.deserialize_cdr(obs.last["/camera/image_raw/compressed"], "sensor_msgs/msg/CompressedImage")
    assert jpeg.format == "rgb8; jpeg compressed bgr8" and jpeg.header.frame_id == "camera"
    assert decode_compressed(jpeg.format, jpeg.data).shape == (24, 32, 3)
    assert obs.last_log_time["/scan"] == 1000 * 10**9, obs.last_log_time  # /clock's time, not the wall's
    # a second client, later: still gets the latched map and the static transforms
    late = asyncio.run(watch(url, 5.0, ["/map", "/tf_static"], until_all=["/map", "/tf_static"]))
    assert late.counts.get("/map") == 1 and late.counts.get("/tf_static") == 1, late.counts
    assert bridge.stop() == 0, bridge.log()


def test_bad_port_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert bridge_main(["--port", "70000"]) == 2
    assert capsys.readouterr().err.strip() == "subgoal-foxglove: error: --port 70000: not a TCP port"
    assert bridge_main(["--exclude", "("]) == 2


def test_tf_broadcaster_publishes_where_tf2_msgs_imports(launch: Any, probe: Any) -> None:
    """Live /tf from /odom and /robot_pose, latched /tf_static: on a ROS 2 install (the image) and in the
    PyPI-wheel venv alike, where `make setup` builds tf2_msgs from its definition (ros_ws/fallback)."""
    import tf2_msgs.msg as tf2
    probe.subscribe("/tf", tf2.TFMessage, 100)
    probe.subscribe("/tf_static", tf2.TFMessage, LATCHED)
    odom = probe.node.create_publisher(Odometry, "/odom", qos_profile_sensor_data)
    pose = probe.node.create_publisher(PoseStamped, "/robot_pose", 10)
    launch("subgoal_bringup", "tf_broadcaster")
    probe.wait_for(lambda: odom.get_subscription_count() > 0 and pose.get_subscription_count() > 0, 20,
                   "the broadcaster to subscribe")
    time.sleep(0.5)
    for i in range(1, 11):
        o = Odometry()
        o.header.frame_id, o.child_frame_id, o.header.stamp.sec = "odom", "base_link", i
        o.pose.pose.orientation.w = 1.0
        odom.publish(o)
        time.sleep(0.02)
        p = PoseStamped()
        p.header.frame_id, p.header.stamp.sec = "map", i
        p.pose.position.x, p.pose.orientation.w = 0.5, 1.0
        pose.publish(p)
        time.sleep(0.02)
    probe.wait_for(lambda: probe.count("/tf") >= 15 and probe.count("/tf_static") == 1, 10, "/tf and /tf_static")
    children = {t.child_frame_id for m in probe.messages["/tf"] for t in m.transforms}
    assert children == {"base_link", "odom"}
