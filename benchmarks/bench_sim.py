"""Simulator speed: simulated seconds per wall second with the laser at 10 Hz and the camera at 5 Hz.

Two measurements:
- world: `SimWorld` alone (no ROS), the robot wandering through field3 on a seeded random
  drive (forward / sideways / turning, bumping into things), physics at 10 ms, a scan every
  0.1 s and a camera frame every 0.2 s of sim time; reports sim s per wall s and per CPU s and
  the cost of each part;
- node: the real `sim` process, unthrottled, with a probe subscribed to /scan and
  /camera/image_raw (so it renders) and driving it over /cmd_vel; reports the /clock advance
  per wall second (also without an image subscriber, when the camera is not rendered).

    .venv/bin/python benchmarks/bench_sim.py [--seconds 60] [--renderer columns|tinyrenderer|both] [--skip-node]

The machine is shared (2 cores): run it when nothing else runs, or read the CPU-time figure.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for _p in ("subgoal_planner", "omni_robot_sim", "qr_perception"):
    sys.path.insert(0, str(ROOT / "ros_ws" / "src" / _p))
sys.path.insert(0, str(ROOT / "tests" / "support"))
sys.path.insert(0, str(ROOT / "tools"))

import numpy as np  # noqa: E402
from omni_robot_sim.config import SimConfig  # noqa: E402
from omni_robot_sim.world import SimWorld  # noqa: E402
from subgoal_common.scenario import load_scenario  # noqa: E402


def wander(rng: np.random.Generator) -> tuple[float, float, float, float]:
    """A random drive segment: (vx, vy, wz, seconds)."""
    kind = rng.integers(3)
    if kind == 0:
        return (0.4, 0.0, float(rng.uniform(-0.3, 0.3)), float(rng.uniform(1.0, 3.0)))
    if kind == 1:
        return (0.0, float(rng.choice([-0.3, 0.3])), 0.0, float(rng.uniform(0.5, 1.5)))
    return (0.0, 0.0, float(rng.choice([-1.0, 1.0])), float(rng.uniform(0.5, 2.0)))


def bench_world(seconds: float, cfg: SimConfig) -> None:
    world = SimWorld(load_scenario("field3"), cfg)
    rng = np.random.default_rng(0)
    spent = {"physics": 0.0, "scan": 0.0, "camera": 0.0}
    frames = renders = 0
    steps_per_scan = round(1.0 / cfg.scan_rate / cfg.physics_dt)
    steps_per_frame = round(1.0 / cfg.camera_rate / cfg.physics_dt)
    n_steps = round(seconds / cfg.physics_dt)
    seg_left = 0
    cmd = (0.0, 0.0, 0.0)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    last_image = None
    for k in range(n_steps):
        if seg_left <= 0:
            vx, vy, wz, dur = wander(rng)
            cmd, seg_left = (vx, vy, wz), round(dur / cfg.physics_dt)
        seg_left -= 1
        t = time.perf_counter()
        world.set_command(*cmd)
        world.step()
        spent["physics"] += time.perf_counter() - t
        if k % steps_per_scan == 0:
            t = time.perf_counter()
            world.scan()
            spent["scan"] += time.perf_counter() - t
        if k % steps_per_frame == 0:
            t = time.perf_counter()
            image = world.camera()
            spent["camera"] += time.perf_counter() - t
            frames += 1
            renders += image is not last_image
            last_image = image
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    print(f"world ({cfg.camera_renderer}): {seconds:.0f} s sim in {wall:.2f} s wall, {cpu:.2f} s CPU -> "
          f"{seconds / wall:.1f}x real time (wall), {seconds / cpu:.1f}x per CPU second")
    print(f"  per sim second: physics {spent['physics'] / seconds * 1e3:.1f} ms ({n_steps / seconds:.0f} steps), "
          f"scan {spent['scan'] / seconds * 1e3:.1f} ms ({cfg.scan_rate:g} Hz), camera "
          f"{spent['camera'] / seconds * 1e3:.1f} ms ({cfg.camera_rate:g} Hz; {renders}/{frames} frames rendered, "
          f"{spent['camera'] / max(renders, 1) * 1e3:.1f} ms per render)")
    world.close()


def process_cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


def bench_node(seconds: float, renderer: str, with_camera: bool) -> None:
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import qos_profile_sensor_data
    from ros_domain import claim_domain
    from rosgraph_msgs.msg import Clock
    from rosnodes import NodeProcess, TopicProbe
    from sensor_msgs.msg import Image, LaserScan

    domain, lock = claim_domain()
    logdir = Path("/tmp") / f"bench_sim_{domain}"
    logdir.mkdir(exist_ok=True)
    proc = NodeProcess("omni_robot_sim", "sim", domain, logdir, params={"camera_renderer": renderer})
    probe = TopicProbe(domain, name="bench_probe")
    try:
        probe.subscribe("/clock", Clock, qos_profile_sensor_data)
        probe.subscribe("/scan", LaserScan, qos_profile_sensor_data)
        if with_camera:
            probe.subscribe("/camera/image_raw", Image, qos_profile_sensor_data)
        pub = probe.node.create_publisher(TwistStamped, "/cmd_vel", 10)
        probe.wait_for(lambda: probe.count("/clock") > 0, 60.0, "/clock")
        time.sleep(2.0)

        def sim_now() -> float:
            c = probe.latest("/clock").clock
            now: float = float(c.sec) + 1e-9 * c.nanosec
            return now

        rng = np.random.default_rng(1)
        t0, s0, c0 = time.monotonic(), sim_now(), process_cpu_seconds(proc.proc.pid)
        n_img0, n_scan0 = probe.count("/camera/image_raw"), probe.count("/scan")
        seg_end, cmd = -1.0, (0.0, 0.0, 0.0)
        while time.monotonic() - t0 < seconds:
            now = sim_now()
            if now > seg_end:
                vx, vy, wz, dur = wander(rng)
                cmd, seg_end = (vx, vy, wz), now + dur
            msg = TwistStamped()
            msg.header.frame_id = "base_link"
            msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z = cmd
            pub.publish(msg)
            time.sleep(0.01)
        wall, sim = time.monotonic() - t0, sim_now() - s0
        cpu = process_cpu_seconds(proc.proc.pid) - c0
        images = probe.count("/camera/image_raw") - n_img0
        scans = probe.count("/scan") - n_scan0
        label = "with an image subscriber" if with_camera else "no image subscriber (camera not rendered)"
        print(f"node ({renderer}, {label}): {sim:.1f} s sim in {wall:.1f} s wall -> {sim / wall:.1f}x real time, "
              f"{sim / cpu:.1f}x per CPU second of the sim process; the probe received {images / sim:.2f} images "
              f"and {scans / sim:.2f} scans per sim second")
    finally:
        probe.close()
        proc.stop()
        lock.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds for the world benchmark")
    parser.add_argument("--node-seconds", type=float, default=20.0, help="wall seconds for the node benchmark")
    parser.add_argument("--renderer", choices=("columns", "tinyrenderer", "both"), default="both")
    parser.add_argument("--skip-node", action="store_true")
    ns = parser.parse_args()
    renderers = ("columns", "tinyrenderer") if ns.renderer == "both" else (ns.renderer,)
    for r in renderers:
        bench_world(ns.seconds, replace(SimConfig(), camera_renderer=r))
    if not ns.skip_node:
        for r in renderers:
            bench_node(ns.node_seconds, r, with_camera=True)
        bench_node(ns.node_seconds, renderers[0], with_camera=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())

