"""`subgoal-bag record` as a process: QoS per publisher, independent readers, clean stops, SIGKILL."""
from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any, cast

import pytest
import yaml
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from rosnodes import executable, node_env
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String

pytestmark = [pytest.mark.node, pytest.mark.topic]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def bag_cli(domain: int, *args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """Run the installed `subgoal-bag` (what `ros2 run subgoal_bag subgoal-bag` runs)."""
    return subprocess.run([str(executable("subgoal_bag", "subgoal-bag")), *args], env=node_env(domain),
                          capture_output=True, text=True, timeout=timeout, check=False)


def wait_matched(probe: Any, publishers: list[Any], timeout: float = 20.0) -> None:
    probe.wait_for(lambda: all(p.get_subscription_count() > 0 for p in publishers), timeout,
                   "the recorder to subscribe")
    time.sleep(0.5)  # matching completes on both sides


def scan(i: int) -> LaserScan:
    m = LaserScan()
    m.header.stamp.sec = i
    m.header.frame_id = "laser"
    m.ranges = [float(i)] * 541
    return m


def any_reader(bag: Path) -> AnyReader:
    return AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY))


def test_records_topics_with_their_qos_read_by_independent_readers(launch: Any, probe: Any, tmp_path: Path
                                                                    ) -> None:
    node = probe.node
    latched = node.create_publisher(String, "/latched", LATCHED)
    latched.publish(String(data="map v1"))  # before the recorder exists: must still be recorded
    bag = tmp_path / "bag"
    rec = launch("subgoal_bag", "subgoal-bag",
                 args=["record", "-o", str(bag), "--topics", "/scan", "/status", "/latched"])
    scans = node.create_publisher(LaserScan, "/scan", qos_profile_sensor_data)
    status = node.create_publisher(String, "/status", RELIABLE)
    other = node.create_publisher(String, "/other", RELIABLE)
    wait_matched(probe, [scans, status, latched])
    for i in range(50):
        scans.publish(scan(i))
        if i < 30:
            status.publish(String(data=f"status {i}"))
        if i < 10:
            other.publish(String(data="not recorded"))
        time.sleep(0.02)
    time.sleep(0.5)
    log_text = rec.log()
    assert rec.stop(signal.SIGINT) == 0, rec.log()
    assert "recording /latched [std_msgs/msg/String] offered reliable/transient_local, " \
           "subscribed reliable/transient_local" in log_text
    assert "recording /scan [sensor_msgs/msg/LaserScan] offered best_effort/volatile, " \
           "subscribed best_effort/volatile" in log_text

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert [q["reliability"] for q in qos["/scan"]] == ["best_effort"]
    assert [(q["reliability"], q["durability"]) for q in qos["/latched"]] == [("reliable", "transient_local")]
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in meta["topics_with_message_count"]}
    assert hashes["/scan"] == str(node.get_publishers_info_by_topic("/scan")[0].topic_type_hash)

    with any_reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        msgs: dict[str, list[Any]] = {}
        for conn, _, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert types == {"/scan": "sensor_msgs/msg/LaserScan", "/status": "std_msgs/msg/String",
                     "/latched": "std_msgs/msg/String"}
    assert counts == {"/scan": 50, "/status": 30, "/latched": 1}
    assert [m.header.stamp.sec for m in msgs["/scan"]] == list(range(50))
    assert len(msgs["/scan"][7].ranges) == 541 and msgs["/scan"][7].ranges[0] == 7.0
    assert [m.data for m in msgs["/status"]] == [f"status {i}" for i in range(30)]
    assert [m.data for m in msgs["/latched"]] == ["map v1"]

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (bag / "bag.mcap").open("rb") as f:
        reader2 = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader2.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 81
        decoded = [(ch.topic, m) for _, ch, _, m in reader2.iter_decoded_messages(topics=["/status"])]
    assert [m.data for _, m in decoded] == [f"status {i}" for i in range(30)]


def test_all_topics_rescan_exclude_and_sigterm(launch: Any, probe: Any, tmp_path: Path) -> None:
    bag = tmp_path / "all"
    rec = launch("subgoal_bag", "subgoal-bag",
                 args=["record", "-o", str(bag), "--all", "--rescan-s", "0.3", "--executor", "single",
                       "--exclude", r"^/(rosout|parameter_events)$|ignored"])
    time.sleep(2.0)  # the recorder is up before these topics exist
    late = probe.node.create_publisher(String, "/late/topic", RELIABLE)
    ignored = probe.node.create_publisher(String, "/ignored_topic", RELIABLE)
    wait_matched(probe, [late])
    for i in range(10):
        late.publish(String(data=str(i)))
        ignored.publish(String(data=str(i)))
    time.sleep(0.5)
    assert rec.stop(signal.SIGTERM) == 0, rec.log()
    with any_reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {"/late/topic": 10}


def test_sigkill_keeps_all_but_the_last_max_cache_s(launch: Any, probe: Any, ros_domain: int,
                                                   tmp_path: Path) -> None:
    """Publish at 20 Hz, SIGKILL the recorder: every message published more than max_cache_s
    (+ delivery margin) before the kill is in the file and readable, and they form a prefix."""
    max_cache = 0.5
    bag = tmp_path / "killed"
    rec = launch("subgoal_bag", "subgoal-bag",
                 args=["record", "-o", str(bag), "--topics", "/status", "/scan", "--max-cache-s", str(max_cache)])
    status = probe.node.create_publisher(String, "/status", RELIABLE)
    scans = probe.node.create_publisher(LaserScan, "/scan", qos_profile_sensor_data)
    wait_matched(probe, [status, scans])
    sent: list[float] = []
    n = 85  # not a multiple of the flush period (10 messages): the kill lands between two flushes
    for i in range(n):
        status.publish(String(data=str(i)))
        scans.publish(scan(i))
        sent.append(time.monotonic())
        time.sleep(0.05)
    rec.kill()
    killed_at = time.monotonic()
    assert not (bag / "metadata.yaml").exists()

    info = bag_cli(ros_domain, "info", str(bag), "--json")
    assert info.returncode == 0, info.stderr
    summary = json.loads(info.stdout)
    assert summary["recovered"] and "not closed cleanly" in summary["recovered"]
    counts = {t["name"]: t["count"] for t in summary["topics"]}
    must_have = sum(1 for t in sent if t < killed_at - max_cache - 0.25)
    assert counts["/status"] >= must_have and counts["/scan"] >= must_have, (counts, must_have)
    assert counts["/status"] <= n
    text = bag_cli(ros_domain, "info", str(bag))
    assert text.returncode == 0 and "Recovered:" in text.stdout and "/status" in text.stdout

    # `recover` writes a complete bag that an independent reader opens
    fixed = tmp_path / "fixed"
    done = bag_cli(ros_domain, "recover", str(bag), "-o", str(fixed))
    assert done.returncode == 0, done.stderr
    with any_reader(fixed) as reader:
        decoded: list[Any] = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                              if c.topic == "/status"]
    got = [m.data for m in decoded]
    assert got == [str(i) for i in range(counts["/status"])]  # a prefix, in order, nothing corrupt
    lost_s = killed_at - sent[len(got) - 1]
    print(f"SIGKILL with --max-cache-s {max_cache}: {n - len(got)} of {n} /status messages lost, "
          f"the last {lost_s:.2f} s before the kill")

    # the player plays the killed recording as it is (with a warning)
    probe.subscribe("/status", String, RELIABLE)
    player = bag_cli(ros_domain, "play", str(bag), "--topics", "/status", "--rate", "4",
                     "--wait-for-subscribers", "20", "--delay", "0")
    assert player.returncode == 0, player.stderr
    assert "warning" in player.stderr and "not closed cleanly" in player.stderr
    probe.wait_for(lambda: probe.count("/status") >= counts["/status"], 10, "the replayed messages")
    assert [m.data for m in probe.messages["/status"]] == got


def test_sim_time_stamps(launch: Any, probe: Any, tmp_path: Path) -> None:
    """With --use-sim-time the bag stamps are /clock time; messages before the first /clock wait for it."""
    from rosgraph_msgs.msg import Clock

    bag = tmp_path / "sim"
    rec = launch("subgoal_bag", "subgoal-bag",
                 args=["record", "-o", str(bag), "--topics", "/status", "--use-sim-time"])
    status = probe.node.create_publisher(String, "/status", RELIABLE)
    clock = probe.node.create_publisher(Clock, "/clock", RELIABLE)
    wait_matched(probe, [status])
    probe.wait_for(lambda: clock.get_subscription_count() > 0, 10, "the recorder's /clock subscription")
    status.publish(String(data="before clock"))
    time.sleep(0.3)
    stop = threading.Event()

    def tick() -> None:
        t = 500.0
        while not stop.is_set():
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = int(t), int((t % 1) * 1e9)
            clock.publish(msg)
            t += 0.1
            time.sleep(0.01)  # 10x faster than real time

    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    time.sleep(0.5)
    for i in range(5):
        status.publish(String(data=str(i)))
        time.sleep(0.1)
    stop.set()
    thread.join()
    assert rec.stop() == 0, rec.log()
    with any_reader(bag) as reader:
        stamps = [t for _, t, _ in reader.messages()]
    assert len(stamps) == 6
    assert all(500e9 <= t < 600e9 for t in stamps), stamps
    assert stamps == sorted(stamps)
    assert 3.0 <= (stamps[-1] - stamps[1]) / 1e9 <= 6.0  # 0.4 s wall at 10x sim speed


def test_resubscribes_when_an_incompatible_publisher_appears(launch: Any, probe: Any, tmp_path: Path) -> None:
    """A latched topic gets a best-effort publisher later: the recorder weakens its subscription
    (no duplicates of the latched message) and records both publishers."""
    node = probe.node
    latched = node.create_publisher(String, "/mixed", LATCHED)
    latched.publish(String(data="first"))
    bag = tmp_path / "mixed"
    rec = launch("subgoal_bag", "subgoal-bag",
                 args=["record", "-o", str(bag), "--topics", "/mixed", "--rescan-s", "0.3"])
    wait_matched(probe, [latched])
    besteffort = node.create_publisher(String, "/mixed", qos_profile_sensor_data)
    wait_matched(probe, [besteffort])
    for i in range(5):
        latched.publish(String(data=f"latched {i}"))
        besteffort.publish(String(data=f"best effort {i}"))
        time.sleep(0.05)
    time.sleep(0.5)
    log_text = rec.log()
    assert rec.stop() == 0, rec.log()
    assert "re-subscribed best_effort/volatile" in log_text, log_text
    with any_reader(bag) as reader:
        got: list[Any] = [cast(Any, reader.deserialize(raw, c.msgtype)).data for c, _, raw in reader.messages()]
    assert got.count("first") == 1
    assert sorted(got) == sorted(["first", *[f"latched {i}" for i in range(5)],
                                  *[f"best effort {i}" for i in range(5)]])


def test_writes_tf_from_odometry_and_localisation(launch: Any, probe: Any, tmp_path: Path) -> None:
    """/tf (odom->base_link per /odom, map->odom per /robot_pose) and the latched /tf_static mounts."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry

    bag = tmp_path / "tf"
    rec = launch("subgoal_bag", "subgoal-bag", args=["record", "-o", str(bag), "--topics", "/odom", "/robot_pose"])
    odom = probe.node.create_publisher(Odometry, "/odom", qos_profile_sensor_data)
    pose = probe.node.create_publisher(PoseStamped, "/robot_pose", RELIABLE)
    wait_matched(probe, [odom, pose])
    for i in range(1, 21):
        o = Odometry()
        o.header.frame_id, o.child_frame_id = "odom", "base_link"
        o.header.stamp.sec = i
        o.pose.pose.position.x = 0.1 * i
        o.pose.pose.orientation.w = 1.0
        odom.publish(o)
        time.sleep(0.02)
        p = PoseStamped()
        p.header.frame_id, p.header.stamp.sec = "map", i
        p.pose.position.x, p.pose.position.y = 0.1 * i + 0.5, 0.25  # map->odom = (0.5, 0.25, 0)
        p.pose.orientation.w = 1.0
        pose.publish(p)
        time.sleep(0.02)
    time.sleep(0.5)
    assert rec.stop(signal.SIGINT) == 0, rec.log()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert [(q["reliability"], q["durability"], q["depth"]) for q in qos["/tf_static"]] == [
        ("reliable", "transient_local", 1)]
    with any_reader(bag) as reader:
        msgs: dict[str, list[Any]] = {}
        for conn, _, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert [c for c in msgs] and {c for c in msgs} == {"/odom", "/robot_pose", "/tf", "/tf_static"}
    pairs = [(t.header.frame_id, t.child_frame_id) for m in msgs["/tf"] for t in m.transforms]
    assert pairs.count(("odom", "base_link")) == 20 and pairs.count(("map", "odom")) >= 19
    map_odom = [t.transform.translation for m in msgs["/tf"] for t in m.transforms if t.child_frame_id == "odom"]
    assert all(abs(v.x - 0.5) < 1e-9 and abs(v.y - 0.25) < 1e-9 for v in map_odom)
    assert [t.child_frame_id for t in msgs["/tf_static"][0].transforms] == ["laser", "camera_optical"]
