"""`subgoal-bag play` as a process, into a probe: counts, order, filtering, rate, /clock, loop, offset,
QoS, SQLite3 bags as `ros2 bag record` writes them, and a record -> play round trip."""
from __future__ import annotations

import itertools
import shutil
import signal
import statistics
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String
from subgoal_bag.qos import qos_from_rclpy, qos_to_dicts
from subgoal_bag.writer import BagWriter

pytestmark = [pytest.mark.node, pytest.mark.topic]

T0 = 1_000 * 10**9  # bag start: 1000 s
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Discovery between the test process and a new node can take a few seconds here: wait for it.
WAIT = ("--wait-for-subscribers", "20", "--delay", "0")


def make_bag(path: Path, a_count: int = 20, a_period_ns: int = 100_000_000) -> Path:
    """/a String every 100 ms, /b every 200 ms (both reliable), /scan best effort, /latched once at T0."""
    w = BagWriter(path)
    a = w.add_topic("/a", "std_msgs/msg/String", [qos_from_rclpy(RELIABLE)])
    b = w.add_topic("/b", "std_msgs/msg/String", [qos_from_rclpy(RELIABLE)])
    s = w.add_topic("/scan", "sensor_msgs/msg/LaserScan", [qos_from_rclpy(qos_profile_sensor_data)])
    lat = w.add_topic("/latched", "std_msgs/msg/String", [qos_from_rclpy(LATCHED)])
    w.write(lat, T0, serialize_message(String(data="map")))
    for i in range(a_count):
        t = T0 + i * a_period_ns
        w.write(a, t, serialize_message(String(data=f"a{i}")))
        if i % 2 == 0:
            w.write(b, t + 1, serialize_message(String(data=f"b{i // 2}")))
            m = LaserScan()
            m.ranges = [float(i)] * 541
            w.write(s, t + 2, serialize_message(m))
    w.close()
    return path


class Arrivals:
    """Subscriptions on the probe node that keep (wall arrival time, message) per topic."""

    def __init__(self, probe: Any) -> None:
        self.probe = probe
        self.lock = threading.Lock()
        self.got: dict[str, list[tuple[float, Any]]] = {}

    def add(self, topic: str, msg_type: Any, qos: Any) -> None:
        def cb(msg: Any) -> None:
            with self.lock:
                self.got.setdefault(topic, []).append((time.monotonic(), msg))

        self.probe.node.create_subscription(msg_type, topic, cb, qos)

    def count(self, topic: str) -> int:
        with self.lock:
            return len(self.got.get(topic, []))

    def times(self, topic: str) -> list[float]:
        with self.lock:
            return [t for t, _ in self.got.get(topic, [])]

    def data(self, topic: str) -> list[Any]:
        with self.lock:
            return [m for _, m in self.got.get(topic, [])]


def play(launch: Any, *args: str) -> Any:
    return launch("subgoal_bag", "subgoal-bag", args=["play", *args])


def finish(proc: Any, timeout: float = 30.0) -> str:
    proc.proc.wait(timeout)
    assert proc.proc.returncode == 0, proc.log()
    return str(proc.log())


def test_counts_order_rate_qos(launch: Any, probe: Any, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / "bag")
    arr = Arrivals(probe)
    arr.add("/a", String, RELIABLE)
    arr.add("/b", String, RELIABLE)
    arr.add("/latched", String, LATCHED)
    arr.add("/scan", LaserScan, qos_profile_sensor_data)
    proc = play(launch, str(bag), "--rate", "2", *WAIT)
    finish(proc)
    probe.wait_for(lambda: arr.count("/a") == 20 and arr.count("/b") == 10, 5, "all messages")
    assert [m.data for m in arr.data("/a")] == [f"a{i}" for i in range(20)]
    assert [m.data for m in arr.data("/b")] == [f"b{i}" for i in range(10)]
    assert [m.data for m in arr.data("/latched")] == ["map"]
    assert [m.ranges[0] for m in arr.data("/scan")] == [float(i) for i in range(0, 20, 2)]
    times = arr.times("/a")
    gaps = [b - a for a, b in itertools.pairwise(times)]
    # 1.9 s of bag at rate 2: 0.95 s of arrivals (rate 1 would be 1.9 s, no pacing ~0). The median gap
    # is the robust measure; the span only separates the rates (a loaded machine delivers late bursts)
    assert statistics.median(gaps) == pytest.approx(0.05, abs=0.01)
    assert 0.6 < times[-1] - times[0] < 1.4


def test_publishers_offer_the_recorded_qos(launch: Any, probe: Any, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / "bag", a_count=40)  # 4 s
    proc = play(launch, str(bag), "--delay", "0")
    probe.wait_for(lambda: bool(probe.node.get_publishers_info_by_topic("/latched"))
                   and bool(probe.node.get_publishers_info_by_topic("/scan")), 10, "the player's publishers")
    [lat] = probe.node.get_publishers_info_by_topic("/latched")
    [scan] = probe.node.get_publishers_info_by_topic("/scan")
    [a] = probe.node.get_publishers_info_by_topic("/a")
    assert (lat.qos_profile.reliability, lat.qos_profile.durability) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    assert scan.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert (a.qos_profile.reliability, a.qos_profile.durability) == (
        ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    assert proc.stop(signal.SIGINT) == 0  # Ctrl-C mid-play: clean exit


def test_topic_filter_and_clock(launch: Any, probe: Any, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / "bag")
    arr = Arrivals(probe)
    arr.add("/a", String, RELIABLE)
    arr.add("/b", String, RELIABLE)
    arr.add("/clock", Clock, RELIABLE)
    proc = play(launch, str(bag), "--topics", "/a", "--clock", "50", *WAIT)
    log = finish(proc)
    probe.wait_for(lambda: arr.count("/a") == 20, 5, "/a")
    assert arr.count("/b") == 0
    clocks = [m.clock.sec * 10**9 + m.clock.nanosec for m in arr.data("/clock")]
    assert clocks == sorted(clocks)
    assert clocks[0] == T0 and T0 <= clocks[-1] <= T0 + 2 * 10**9
    assert 0.7 * 1.9 * 50 <= len(clocks) <= 1.3 * 1.9 * 50 + 5, len(clocks)
    # the /clock time seen when /a{i} arrives is close to its bag stamp T0 + i * 100 ms
    with arr.lock:
        events = sorted([(t, "clock", m) for t, m in arr.got["/clock"]] + [(t, "a", m) for t, m in arr.got["/a"]],
                        key=lambda e: e[0])
    last_clock = None
    for _, kind, msg in events:
        if kind == "clock":
            last_clock = msg.clock.sec * 10**9 + msg.clock.nanosec
        elif last_clock is not None:
            stamp = T0 + int(msg.data[1:]) * 100_000_000
            assert abs(last_clock - stamp) <= 60_000_000, (msg.data, last_clock - stamp)
    assert "/clock at 50 Hz" in log


def test_loop_and_start_offset(launch: Any, probe: Any, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / "bag", a_count=5)  # 0.4 s
    arr = Arrivals(probe)
    arr.add("/a", String, RELIABLE)
    proc = play(launch, str(bag), "--loop", "--topics", "/a", *WAIT)
    probe.wait_for(lambda: arr.count("/a") >= 15, 10, "three loops")
    assert proc.stop(signal.SIGINT) == 0
    assert [m.data for m in arr.data("/a")][:15] == [f"a{i % 5}" for i in range(15)]

    arr2 = Arrivals(probe)
    arr2.add("/a", String, RELIABLE)
    arr2.add("/late_latched", String, LATCHED)
    bag2 = make_bag(tmp_path / "bag2")
    # rename /latched so this test's subscription does not see the previous subscriber's messages
    proc = play(launch, str(bag2), "--start-offset", "1.0", "--topics", "/a", "/latched", *WAIT,
                "--ros-args", "-r", "/latched:=/late_latched")
    finish(proc)
    probe.wait_for(lambda: arr2.count("/a") == 10, 5, "the second half")
    assert [m.data for m in arr2.data("/a")] == [f"a{i}" for i in range(10, 20)]
    assert [m.data for m in arr2.data("/late_latched")] == ["map"]  # latched, from before the offset


def ros2_sqlite_bag(path: Path) -> dict[str, int]:
    """A SQLite3 bag as `ros2 bag record -s sqlite3` writes it on Jazzy: ``<name>_0.db3`` plus a
    yaml-cpp style version-9 metadata.yaml (offered_qos_profiles as a list, ros_distro jazzy)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    tmp = path.with_name(path.name + "_tmp")
    rel, sensor = qos_from_rclpy(RELIABLE), qos_from_rclpy(qos_profile_sensor_data)
    counts = {"/chatter": 20, "/scan": 10}
    with Writer(tmp, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        c1 = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store, offered_qos_profiles=[rel])
        c2 = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=store,
                              offered_qos_profiles=[sensor])
        for i in range(20):
            w.write(c1, T0 + i * 50_000_000, serialize_message(String(data=f"c{i}")))
            if i % 2 == 0:
                w.write(c2, T0 + i * 50_000_000 + 1, serialize_message(LaserScan()))
    path.mkdir()
    (tmp / f"{tmp.name}.db3").rename(path / f"{path.name}_0.db3")
    shutil.rmtree(tmp)

    def qos_lines(q: Any, ind: str) -> list[str]:
        d = qos_to_dicts([q])[0]
        out = [f"{ind}- history: {d['history']}", f"{ind}  depth: {d['depth']}",
               f"{ind}  reliability: {d['reliability']}", f"{ind}  durability: {d['durability']}"]
        for key in ("deadline", "lifespan"):
            out += [f"{ind}  {key}:", f"{ind}    sec: {d[key]['sec']}", f"{ind}    nsec: {d[key]['nsec']}"]
        lease = d["liveliness_lease_duration"]
        return [*out, f"{ind}  liveliness: {d['liveliness']}", f"{ind}  liveliness_lease_duration:",
                f"{ind}    sec: {lease['sec']}", f"{ind}    nsec: {lease['nsec']}",
                f"{ind}  avoid_ros_namespace_conventions: false"]

    duration, total = 19 * 50_000_000 + 1, sum(counts.values())
    lines = ["rosbag2_bagfile_information:", "  version: 9", "  storage_identifier: sqlite3",
             "  duration:", f"    nanoseconds: {duration}", "  starting_time:",
             f"    nanoseconds_since_epoch: {T0}", f"  message_count: {total}", "  topics_with_message_count:"]
    for name, typ, q in (("/chatter", "std_msgs/msg/String", rel), ("/scan", "sensor_msgs/msg/LaserScan", sensor)):
        lines += ["    - topic_metadata:", f"        name: {name}", f"        type: {typ}",
                  "        serialization_format: cdr", "        offered_qos_profiles:", *qos_lines(q, " " * 10),
                  f"        type_description_hash: {store.hash_rihs01(typ)}", f"      message_count: {counts[name]}"]
    lines += ['  compression_format: ""', '  compression_mode: ""', "  relative_file_paths:",
              f"    - {path.name}_0.db3", "  files:", f"    - path: {path.name}_0.db3", "      starting_time:",
              f"        nanoseconds_since_epoch: {T0}", "      duration:", f"        nanoseconds: {duration}",
              f"      message_count: {total}", "  custom_data: ~", "  ros_distro: jazzy", ""]
    (path / "metadata.yaml").write_text("\n".join(lines))
    return counts


@pytest.mark.parametrize("target", ["dir", "db3"])
def test_plays_ros2_sqlite3_bag(launch: Any, probe: Any, tmp_path: Path, target: str) -> None:
    bag = tmp_path / "rec"
    ros2_sqlite_bag(bag)
    arr = Arrivals(probe)
    arr.add("/chatter", String, RELIABLE)
    arr.add("/scan", LaserScan, qos_profile_sensor_data)
    proc = play(launch, str(bag if target == "dir" else bag / "rec_0.db3"), "--rate", "2", *WAIT)
    finish(proc)
    probe.wait_for(lambda: arr.count("/chatter") == 20 and arr.count("/scan") == 10, 5, "all messages")
    assert [m.data for m in arr.data("/chatter")] == [f"c{i}" for i in range(20)]


def test_record_then_play_round_trip(launch: Any, probe: Any, tmp_path: Path) -> None:
    """A bag recorded by `subgoal-bag record` plays back the same messages, in order."""
    bag = tmp_path / "rt"
    rec = launch("subgoal_bag", "subgoal-bag", args=["record", "-o", str(bag), "--topics", "/rt/scan",
                                                          "/rt/status"])
    scans = probe.node.create_publisher(LaserScan, "/rt/scan", qos_profile_sensor_data)
    status = probe.node.create_publisher(String, "/rt/status", RELIABLE)
    probe.wait_for(lambda: scans.get_subscription_count() > 0 and status.get_subscription_count() > 0, 20,
                   "the recorder")
    time.sleep(0.5)
    for i in range(30):
        m = LaserScan()
        m.header.stamp.sec = i
        m.ranges = [float(i)] * 541
        scans.publish(m)
        status.publish(String(data=f"s{i}"))
        time.sleep(0.03)
    time.sleep(0.5)
    assert rec.stop() == 0, rec.log()
    probe.node.destroy_publisher(scans)
    probe.node.destroy_publisher(status)

    arr = Arrivals(probe)
    arr.add("/rt/scan", LaserScan, qos_profile_sensor_data)
    arr.add("/rt/status", String, RELIABLE)
    proc = play(launch, str(bag), *WAIT)
    finish(proc)
    probe.wait_for(lambda: arr.count("/rt/status") == 30 and arr.count("/rt/scan") == 30, 5, "the replay")
    assert [m.data for m in arr.data("/rt/status")] == [f"s{i}" for i in range(30)]
    assert [m.header.stamp.sec for m in arr.data("/rt/scan")] == list(range(30))
    times = arr.times("/rt/status")
    assert times[-1] - times[0] == pytest.approx(29 * 0.03, abs=0.25)  # original timing
