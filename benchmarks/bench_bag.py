"""Recorder loss under load: /scan and /camera/image_raw at their simulated rates, sped up.

A separate publisher process publishes LaserScan (541 ranges + intensities) at 10 Hz and Image
(640x480 rgb8, 921600 bytes) at 5 Hz of simulated time, ``--speedup`` times faster than real time
(default 10x: 100 Hz and 50 Hz wall) for ``--sim-seconds`` (default 60 s: 6 s wall), and counts
what it published. ``subgoal-bag record`` records both topics; the bag is then read with rosbags'
AnyReader (an independent reader) and compared with the publisher's counts, per message (each
message carries its index in ``header.stamp``). Both QoS variants are run: sensor QoS (best
effort, what the simulator uses) and reliable.

    .venv/bin/python benchmarks/bench_bag.py [--speedup 10] [--sim-seconds 60] [--json out.json]

Runs on its own ROS_DOMAIN_ID over loopback only (tools/ros_domain.py).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
RECORDER = ROOT / ".venv" / "bin" / "subgoal-bag"
TOPICS = {"/scan": 10.0, "/camera/image_raw": 5.0}  # simulated Hz


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` (and its waited-for children)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return sum(int(x) for x in fields[11:15]) / ticks


# -- publisher process ----------------------------------------------------------------------------


def publisher(reliability: str, speedup: float, sim_seconds: float, wait_s: float) -> int:
    """Publish both topics; print {"published": {topic: n}, ...} as JSON on stdout."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image, LaserScan

    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    qos = (qos_profile_sensor_data if reliability == "best_effort"
           else QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    scan = LaserScan()
    scan.header.frame_id = "laser"
    scan.ranges = [1.0] * 541
    scan.intensities = [0.5] * 541
    image = Image()
    image.header.frame_id = "camera_optical"
    image.height, image.width, image.encoding, image.step = 480, 640, "rgb8", 640 * 3
    image.data = bytes(640 * 480 * 3)
    templates = {"/scan": bytearray(serialize_message(scan)),
                 "/camera/image_raw": bytearray(serialize_message(image))}
    types = {"/scan": LaserScan, "/camera/image_raw": Image}
    pubs = {t: node.create_publisher(types[t], t, qos) for t in TOPICS}

    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and not all(p.get_subscription_count() > 0 for p in pubs.values()):
        time.sleep(0.05)
    if not all(p.get_subscription_count() > 0 for p in pubs.values()):
        print(json.dumps({"error": "recorder never subscribed"}))
        return 1
    time.sleep(1.0)  # let the subscription settle (matching completes in both directions)

    events: list[tuple[float, str, int]] = []
    for topic, hz in TOPICS.items():
        n = round(sim_seconds * hz)
        events += [(i / hz / speedup, topic, i) for i in range(n)]
    events.sort()
    published = dict.fromkeys(TOPICS, 0)
    late = 0.0
    t0 = time.monotonic()
    for offset, topic, i in events:
        target = t0 + offset
        now = time.monotonic()
        if target > now:
            time.sleep(target - now)
        else:
            late = max(late, now - target)
        buf = templates[topic]
        sim_ns = round(i * 1e9 / TOPICS[topic])
        struct.pack_into("<iI", buf, 4, sim_ns // 10**9, sim_ns % 10**9)  # header.stamp = sim time
        pubs[topic].publish(bytes(buf))
        published[topic] += 1
    wall = time.monotonic() - t0
    print(json.dumps({"done": True}), flush=True)
    from rclpy.duration import Duration

    for p in pubs.values():
        p.wait_for_all_acked(Duration(seconds=5))
    time.sleep(1.0)  # best effort has no acks: keep the writers alive until the last samples are out
    print(json.dumps({"published": published, "wall_s": wall, "max_late_s": late}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# -- driver ---------------------------------------------------------------------------------------


def _recorded(bag: Path) -> dict[str, dict[str, Any]]:
    """Per topic: message count and distinct header stamps, read with rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, dict[str, Any]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn in reader.connections:
            out[conn.topic] = {"type": conn.msgtype, "count": 0, "stamps": set()}
        for conn, _t, raw in reader.messages():
            entry = out[conn.topic]
            entry["count"] += 1
            entry["stamps"].add(struct.unpack_from("<iI", raw, 4))
    return out


def _recovered(bag: Path) -> dict[str, dict[str, Any]]:
    """Like ``_recorded`` for a killed recording, through subgoal-bag's recovering reader."""
    sys.path.insert(0, str(ROOT / "ros_ws" / "src" / "subgoal_planner"))
    from subgoal_bag.reader import BagReader

    out: dict[str, dict[str, Any]] = {}
    with BagReader(bag) as reader:
        print(f"  recovered: {reader.summary.recovered}")
        for t in reader.summary.topics:
            out[t.name] = {"type": t.msgtype, "count": 0, "stamps": set()}
        for msg in reader.messages():
            out[msg.topic]["count"] += 1
            out[msg.topic]["stamps"].add(struct.unpack_from("<iI", msg.data, 4))
    return out


def _index(topic: str, stamp: tuple[int, int]) -> int:
    """Publication index of a message from its header stamp (simulated time)."""
    return round((stamp[0] + stamp[1] / 1e9) * TOPICS[topic])


def run_case(reliability: str, args: argparse.Namespace, env: dict[str, str], workdir: Path
             ) -> dict[str, Any]:
    """One recording under load; returns counts, loss and recorder resource use."""
    bag = workdir / f"bag_{reliability}"
    rec_log = open(workdir / f"recorder_{reliability}.log", "w")  # noqa: SIM115
    rec = subprocess.Popen([str(RECORDER), "record", "-o", str(bag), "--topics", *TOPICS],
                           env=env, stdout=rec_log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        pub = subprocess.Popen(
            [sys.executable, __file__, "--publisher", reliability, "--speedup", str(args.speedup),
             "--sim-seconds", str(args.sim_seconds)],
            env=env, stdout=subprocess.PIPE, text=True)
        assert pub.stdout is not None
        result: dict[str, Any] = {}
        cpu = 0.0
        for line in pub.stdout:
            item = json.loads(line)
            if item.get("done") and args.sigkill:
                cpu = _cpu_seconds(rec.pid)
                os.killpg(rec.pid, signal.SIGKILL)  # a hard kill right after the last publish
            result.update(item)
        pub.wait(120)
        if "published" not in result:
            raise RuntimeError(f"publisher failed: {result}")
        if args.sigkill:
            rc = rec.wait(30)
        else:
            time.sleep(1.5)  # longer than --max-cache-s: everything received is written
            cpu = _cpu_seconds(rec.pid)
            rec.send_signal(signal.SIGINT)
            rc = rec.wait(30)
    finally:
        if rec.poll() is None:
            os.killpg(rec.pid, signal.SIGKILL)
        rec_log.close()
    recorded = _recovered(bag) if args.sigkill else _recorded(bag)
    size = sum(f.stat().st_size for f in bag.iterdir())
    topics = {}
    for topic, n_pub in result["published"].items():
        got = recorded.get(topic, {"count": 0, "stamps": set()})
        topics[topic] = {
            "published": n_pub,
            "recorded": got["count"],
            "distinct": len(got["stamps"]),
            "lost": n_pub - len(got["stamps"]),
            "loss_pct": 100.0 * (n_pub - len(got["stamps"])) / n_pub if n_pub else 0.0,
            "missing": sorted(set(range(n_pub)) - {_index(topic, s) for s in got["stamps"]})[:20],
        }
    total_pub = sum(t["published"] for t in topics.values())
    total_lost = sum(t["lost"] for t in topics.values())
    return {
        "qos": reliability,
        "recorder_exit": rc,
        "publish_wall_s": result["wall_s"],
        "publisher_max_late_s": result["max_late_s"],
        "recorder_cpu_s": cpu,
        "bag_mib": size / 2**20,
        "throughput_mib_s": size / 2**20 / result["wall_s"],
        "topics": topics,
        "loss_pct": 100.0 * total_lost / total_pub if total_pub else 0.0,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--speedup", type=float, default=10.0, help="simulated / wall time (default 10)")
    parser.add_argument("--sim-seconds", type=float, default=60.0, help="simulated seconds (default 60)")
    parser.add_argument("--qos", choices=["best_effort", "reliable", "both"], default="both")
    parser.add_argument("--shm-segment-mb", type=float, metavar="MB",
                        help="run with a copy of config/fastdds_localhost.xml whose shared-memory segment is "
                             "MB (Fast DDS default 0.5 MB, smaller than one image)")
    parser.add_argument("--sigkill", action="store_true",
                        help="SIGKILL the recorder right after the last publish; report what was recovered")
    parser.add_argument("--json", type=Path, help="also write the results here")
    parser.add_argument("--keep", action="store_true", help="keep the bags (printed path)")
    parser.add_argument("--publisher", metavar="QOS", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publisher:
        return publisher(args.publisher, args.speedup, args.sim_seconds, wait_s=20.0)

    from ros_domain import claim_domain, loopback_env

    domain, lock = claim_domain()
    env = loopback_env(domain)
    env["PYTHONUNBUFFERED"] = "1"
    profile = "config/fastdds_localhost.xml (Fast DDS default SHM segment, 512 KiB)"
    cases = ["best_effort", "reliable"] if args.qos == "both" else [args.qos]
    results = []
    with tempfile.TemporaryDirectory(prefix="bench_bag_") as tmp:
        workdir = Path(tmp)
        if args.shm_segment_mb:
            xml = (ROOT / "config" / "fastdds_localhost.xml").read_text()
            size = int(args.shm_segment_mb * 2**20)
            xml = xml.replace("<type>SHM</type>",
                              f"<type>SHM</type>\n        <segment_size>{size}</segment_size>")
            custom = workdir / "fastdds_shm.xml"
            custom.write_text(xml)
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(custom)
            profile = f"config/fastdds_localhost.xml with SHM segment_size {size} bytes"
        print(f"Fast DDS profile: {profile}")
        for case in cases:
            res = run_case(case, args, env, workdir)
            res["fastdds_profile"] = profile
            results.append(res)
            print(f"\n== {case}: {args.sim_seconds:g} s sim at {args.speedup:g}x "
                  f"({res['publish_wall_s']:.2f} s wall, publisher max late "
                  f"{res['publisher_max_late_s'] * 1e3:.0f} ms)")
            for topic, t in res["topics"].items():
                print(f"  {topic:<20} published {t['published']:>5}  recorded {t['recorded']:>5}  "
                      f"distinct {t['distinct']:>5}  lost {t['lost']:>4}  ({t['loss_pct']:.2f} %)"
                      + (f"  missing #{t['missing']}" if t["missing"] else ""))
            print(f"  total loss {res['loss_pct']:.3f} %  bag {res['bag_mib']:.0f} MiB "
                  f"({res['throughput_mib_s']:.1f} MiB/s)  recorder CPU {res['recorder_cpu_s']:.1f} s "
                  f"({100 * res['recorder_cpu_s'] / res['publish_wall_s']:.0f} % of one core over the "
                  f"publish time, incl. startup)")
        if args.keep:
            keep = Path(tempfile.mkdtemp(prefix="bench_bag_kept_"))
            for p in workdir.iterdir():
                p.rename(keep / p.name)
            print(f"kept in {keep}")
    lock.close()
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0 if args.sigkill or all(r["loss_pct"] <= 0.1 for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
