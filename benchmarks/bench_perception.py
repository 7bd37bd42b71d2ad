"""Latency of the perception node per 640x480 camera frame, with a QR code in view and without.

Measures the node's own image callback (PerceptionNode.on_image: message -> grayscale, QR
detection/decoding with enlarged crops where the scan has strips, payload validation, pose
estimate, fusion with the scan, tracker) on pre-rendered synthetic frames, in this process on a
private ROS context (loopback DDS, a free domain id); then the bare decoders on the same frames
(no scan: zxing enlarges the whole frame) for comparison. The machine's load is printed: the
numbers are only comparable at a similar load.

    .venv/bin/python benchmarks/bench_perception.py [--frames 200] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "ros_ws" / "src" / "qr_perception"))


def percentiles(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {
        "p50": round(float(np.percentile(a, 50)), 2),
        "p99": round(float(np.percentile(a, 99)), 2),
        "max": round(float(a.max()), 2),
        "n": len(ms),
    }


def render_frames(n: int, seed: int) -> tuple[list[Any], list[Any]]:
    """(with a code, without) lists of (robot pose, image msg, scan msg), stamps 0.1 s apart."""
    from qr_perception.geometry import Pose2D
    from qr_perception.scenes import Scene, look_at_face
    from qr_perception.synth import SynthObject
    from subgoal_common.payload import Payload

    rng = np.random.default_rng(seed)
    obj = SynthObject(Payload("A", 0, (0.4, 0.3), (2.0, 3.0, 1.0), (-0.45, 0.0, 0.0)), Pose2D(1.3, 1.7, 0.4))
    blank = SynthObject(obj.payload, obj.pose, codes={f: "" for f in range(4)})
    scene = Scene([obj], seed=seed)
    empty_scene = Scene([blank], seed=seed)
    with_code, without = [], []
    t = 10.0
    for k in range(n):
        robot = look_at_face(obj, k % 4, float(rng.uniform(0.35, 0.95)), float(rng.uniform(-40, 40)))
        t += 0.1
        with_code.append((robot, t, scene.image(robot, t), scene.scan(robot, t)))
    for k in range(n):
        if k % 2:  # the box without codes in view
            robot = look_at_face(blank, k % 4, float(rng.uniform(0.35, 0.95)), float(rng.uniform(-40, 40)))
        else:  # looking at the walls and floor
            robot = Pose2D(float(rng.uniform(0.3, 2.4)), float(rng.uniform(0.3, 3.2)), float(rng.uniform(-3, 3)))
        t += 0.1
        without.append((robot, t, empty_scene.image(robot, t), empty_scene.scan(robot, t)))
    return with_code, without


def bench_node(frames: list[Any], warmup: int = 5) -> tuple[dict[str, float], dict[str, Any]]:
    import rclpy
    from qr_perception import conversions as conv
    from qr_perception.perception_node import PerceptionNode
    from ros_domain import claim_domain, loopback_env

    domain, lock = claim_domain()
    os.environ.update(loopback_env(domain))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = PerceptionNode(context=ctx)
    try:
        from qr_perception.scenes import Scene

        s = Scene([])
        node.on_map(s.map())
        node.on_camera_info(s.camera_info(0.0))
        ms: list[float] = []
        for i, (robot, t, img, scan) in enumerate(frames):
            node.on_pose(conv.pose_to_msg(robot, conv.sec_to_stamp(t)))
            node.on_scan(scan)
            t0 = time.perf_counter()
            node.on_image(img)
            dt = 1000.0 * (time.perf_counter() - t0)
            if i >= warmup:
                ms.append(dt)
        return percentiles(ms), json.loads(node.stats.to_json())
    finally:
        node.destroy_node()
        ctx.try_shutdown()
        lock.close()


def bench_decoders(frames: list[Any]) -> dict[str, dict[str, Any]]:
    from qr_perception import conversions as conv
    from qr_perception.qr import QrReader

    grays = [conv.image_to_gray(img) for _r, _t, img, _s in frames]
    out: dict[str, dict[str, Any]] = {}
    for name, reader in (
        ("zxing + whole frame 2x", QrReader("zxing", 2.0)),
        ("zxing 1-pass", QrReader("zxing", 1.0)),
        ("opencv_aruco", QrReader("opencv_aruco")),
        ("opencv", QrReader("opencv")),
    ):
        ms, ok = [], 0
        for g in grays:
            t0 = time.perf_counter()
            det = reader.read(g)  # regions=None: as the node without a scan
            ms.append(1000.0 * (time.perf_counter() - t0))
            ok += bool(det.codes)
        out[name] = {**percentiles(ms), "decoded": round(ok / len(grays), 3)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200, help="frames per case (default 200)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--json", type=Path, help="write the numbers here")
    ns = ap.parse_args(argv)
    if ns.frames < 10:
        print("bench_perception: error: --frames must be at least 10", file=sys.stderr)
        return 2
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    t0 = time.perf_counter()
    with_code, without = render_frames(ns.frames, ns.seed)
    print(f"rendered {2 * ns.frames} frames (640x480 rgb8) in {time.perf_counter() - t0:.1f} s")
    results: dict[str, Any] = {}
    for name, frames in (("code in view", with_code), ("no code", without)):
        lat, stats = bench_node(frames)
        results[name] = {
            "node_on_image_ms": lat,
            "decoded": stats.get("decoded", 0),
            "decoders": bench_decoders(frames),
        }
        print(
            f"\n{name}: node image callback p50 {lat['p50']:.2f} ms, p99 {lat['p99']:.2f} ms, "
            f"max {lat['max']:.2f} ms over {lat['n']} frames (decoded {stats.get('decoded', 0)})"
        )
        for dname, d in results[name]["decoders"].items():
            print(
                f"  {dname:24s} p50 {d['p50']:6.2f} ms  p99 {d['p99']:6.2f} ms  frames with a code read "
                f"{d['decoded'] * 100:5.1f}%"
            )
    worst = max(r["node_on_image_ms"]["p99"] for r in results.values())
    verdict = "meets" if worst <= 30.0 else "MISSES"
    print(f"\nworst p99 {worst:.2f} ms: {verdict} the 30 ms target")
    if ns.json:
        ns.json.write_text(json.dumps(results, indent=2))
    return 0 if math.isfinite(worst) else 1


if __name__ == "__main__":
    sys.exit(main())
