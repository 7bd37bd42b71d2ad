"""Cost per message of making /tf from /odom and /robot_pose: our CDR codec (subgoal_bag.tf) against
rosbags' and rclpy's generic (de)serializers, which it replaces in the recorder's callback thread.

    flock /tmp/heavy.lock .venv/bin/python benchmarks/bench_tf.py [--n 5000]

Prints microseconds per message for: reading an Odometry (ours, rosbags, rclpy), writing a TFMessage
(ours, rosbags), and the whole feed step (read + TfBuilder + write) per /odom message.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(p) for p in sorted((ROOT / "ros_ws" / "src").iterdir()) if (p / "package.xml").is_file()]


def per_call_us(fn: Callable[[], object], n: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--n", type=int, default=5000)
    n = p.parse_args(argv).n
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from rosbags.typesys import Stores, get_typestore
    from subgoal_bag.tf import TF_TYPE, TfFeed, read_pose, tf_message
    from subgoal_common.frames import Transform

    store = get_typestore(Stores.ROS2_JAZZY)
    o = Odometry()
    o.header.frame_id, o.child_frame_id = "odom", "base_link"
    o.pose.pose.position.x, o.pose.pose.orientation.z, o.pose.pose.orientation.w = 1.0, math.sin(0.2), math.cos(0.2)
    data = serialize_message(o)
    tfs = [Transform.planar("odom", "base_link", 123, (1.0, 2.0, 0.4))]
    msg = store.deserialize_cdr(tf_message(tfs), TF_TYPE)
    feed = TfFeed.create()
    stamp = [0]

    def step() -> object:
        stamp[0] += 20_000_000
        b = bytearray(data)
        b[4:12] = int(stamp[0] // 10**9).to_bytes(4, "little") + int(stamp[0] % 10**9).to_bytes(4, "little")
        return feed.feed("/odom", bytes(b))

    rows = [
        ("read Odometry: subgoal_bag.tf.read_pose", per_call_us(lambda: read_pose(data, True), n)),
        ("read Odometry: rosbags deserialize_cdr",
         per_call_us(lambda: store.deserialize_cdr(data, "nav_msgs/msg/Odometry"), max(200, n // 10))),
        ("read Odometry: rclpy deserialize_message", per_call_us(lambda: deserialize_message(data, Odometry),
                                                                 max(200, n // 10))),
        ("write TFMessage: subgoal_bag.tf.tf_message", per_call_us(lambda: tf_message(tfs), n)),
        ("write TFMessage: rosbags serialize_cdr", per_call_us(lambda: store.serialize_cdr(msg, TF_TYPE),
                                                               max(200, n // 10))),
        ("feed step per /odom message (read + TfBuilder + write)", per_call_us(step, n)),
    ]
    for name, us in rows:
        print(f"{us:9.1f} us  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
