"""How well a bag's /tf places the robot: `map -> base_link` from /tf against the ground truth /sim/robot_pose.

Read with rosbags' AnyReader (any rosbag2 reader would see the same). For every ground-truth
sample (its header stamp t), `map -> base_link(t) = map -> odom(t) * odom -> base_link(t)`, each
interpolated between its neighbouring /tf samples as a tf2 buffer lookup does; samples outside
either transform's time range are not counted. `subgoal-bag check-tf BAG` prints the result.
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from subgoal_common.cliargs import positive_float
from subgoal_common.frames import BASE_FRAME, MAP_FRAME, ODOM_FRAME, Pose2D, StampedPoses, compose
from subgoal_common.geometry import wrap_angle

from .errors import BagError
from .tf import TF_TOPIC

GROUND_TRUTH_TOPIC = "/sim/robot_pose"


@dataclass(frozen=True)
class TfCheck:
    """Position error (m) of `map -> base_link` from /tf against /sim/robot_pose."""

    samples: int
    p50_m: float
    p95_m: float
    max_m: float
    yaw_p95_deg: float
    tf_messages: int
    odom_base: int
    map_odom: int


def _yaw(q: object) -> float:
    qx, qy, qz, qw = (float(getattr(q, a)) for a in ("x", "y", "z", "w"))
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _stamp(header: object) -> int:
    st = header.stamp  # type: ignore[attr-defined]
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def check_bag_tf(bag: Path) -> TfCheck:
    """Compare; BagError if the bag cannot be read or has no /tf or no ground truth."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    odom_base: list[tuple[int, Pose2D]] = []
    map_odom: list[tuple[int, Pose2D]] = []
    truth: list[tuple[int, Pose2D]] = []
    tf_messages = 0
    try:
        with AnyReader([Path(bag)]) as reader:
            conns = [c for c in reader.connections if c.topic in (TF_TOPIC, GROUND_TRUTH_TOPIC)]
            for conn, _t, raw in reader.messages(connections=conns):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                if conn.topic == GROUND_TRUTH_TOPIC:
                    p = msg.pose
                    truth.append((_stamp(msg.header), (p.position.x, p.position.y, _yaw(p.orientation))))
                    continue
                tf_messages += 1
                for ts in msg.transforms:
                    tr = ts.transform
                    pose = (float(tr.translation.x), float(tr.translation.y), _yaw(tr.rotation))
                    pair = (ts.header.frame_id, ts.child_frame_id)
                    if pair == (ODOM_FRAME, BASE_FRAME):
                        odom_base.append((_stamp(ts.header), pose))
                    elif pair == (MAP_FRAME, ODOM_FRAME):
                        map_odom.append((_stamp(ts.header), pose))
    except (AnyReaderError, OSError) as exc:
        raise BagError(f"{bag}: cannot read: {exc}") from None
    if not odom_base or not map_odom:
        raise BagError(f"{bag}: no {TF_TOPIC} with {ODOM_FRAME}->{BASE_FRAME} and {MAP_FRAME}->{ODOM_FRAME}")
    if not truth:
        raise BagError(f"{bag}: no {GROUND_TRUTH_TOPIC}")
    buffers = []
    for series in (map_odom, odom_base):
        buf = StampedPoses(capacity=len(series) + 1)
        for stamp, pose in sorted(series, key=lambda s: s[0]):
            buf.add(stamp, pose)
        buffers.append(buf)
    errors, yaw_errors = [], []
    for stamp, true_pose in truth:
        mo, ob = buffers[0].at(stamp), buffers[1].at(stamp)
        if mo is None or ob is None:
            continue
        est = compose(mo, ob)
        errors.append(math.hypot(est[0] - true_pose[0], est[1] - true_pose[1]))
        yaw_errors.append(abs(math.degrees(wrap_angle(est[2] - true_pose[2]))))
    if not errors:
        raise BagError(f"{bag}: no {GROUND_TRUTH_TOPIC} sample inside the time range of {TF_TOPIC}")
    e = np.asarray(errors)
    return TfCheck(len(errors), float(np.percentile(e, 50)), float(np.percentile(e, 95)), float(e.max()),
                   float(np.percentile(np.asarray(yaw_errors), 95)), tf_messages, len(odom_base), len(map_odom))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="bag directory or .mcap file")
    p.add_argument("--max-p95-m", type=positive_float, default=0.05,
                   help="fail (exit 1) above this p95 error (default 0.05)")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def run(ns: argparse.Namespace) -> int:
    result = check_bag_tf(ns.bag)
    ok = result.p95_m <= ns.max_p95_m
    if ns.json:
        print(json.dumps({**asdict(result), "ok": ok}))
    else:
        print(f"{ns.bag}: map->base_link from {TF_TOPIC} vs {GROUND_TRUTH_TOPIC}: {result.samples} samples, "
              f"p50 {100 * result.p50_m:.2f} cm, p95 {100 * result.p95_m:.2f} cm, max {100 * result.max_m:.2f} cm, "
              f"yaw p95 {result.yaw_p95_deg:.2f} deg ({result.odom_base} odom->base_link, "
              f"{result.map_odom} map->odom) -> {'OK' if ok else 'ABOVE'} {100 * ns.max_p95_m:g} cm")
    return 0 if ok else 1
