"""Camera frames over a Fast DDS profile, and whether SIGKILLing a subscriber stalls the publisher.

    .venv/bin/python tools/with_domain.py -- .venv/bin/python benchmarks/bench_transport.py \
        [--profile config/fastdds_localhost.xml] [--seconds 15] [--kills 0]

A publisher process sends 640x480 rgb8 images (what the simulator's camera sends, best effort) at
--rate Hz wall; this process receives them. Printed: images published and received per second.
With --kills K a subscriber process is started and SIGKILLed K times at random moments (1.5-4 s
after its start) while images flow, and the publisher's longest loop iteration is printed: a
publisher blocked by the killed peer shows as a stall of seconds (docs/restart.md). Why this
exists: UDP-only loopback was considered to replace the shared-memory transport.
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
WIDTH, HEIGHT = 640, 480


def _publisher(rate: float) -> int:
    """Publish images at `rate` Hz until killed; every second print `count max_iteration_s`."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node("bench_transport_pub")
    pub = node.create_publisher(Image, "/bench/image", qos_profile_sensor_data)
    img = Image(height=HEIGHT, width=WIDTH, encoding="rgb8", step=3 * WIDTH, data=bytes(3 * WIDTH * HEIGHT))
    count, worst, report = 0, 0.0, time.monotonic() + 1.0
    while True:
        t = time.monotonic()
        pub.publish(img)
        count += 1
        worst = max(worst, time.monotonic() - t)
        if time.monotonic() >= report:
            print(f"{count} {worst:.3f}", flush=True)
            worst, report = 0.0, report + 1.0
        time.sleep(max(0.0, 1.0 / rate - (time.monotonic() - t)))


def _subscriber() -> int:
    """Receive images (with a little work per frame, as perception does) until killed."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node("bench_transport_sub")
    node.create_subscription(Image, "/bench/image", lambda _m: time.sleep(0.03), qos_profile_sensor_data)
    rclpy.spin(node)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--profile", type=Path, default=ROOT / "config" / "fastdds_localhost.xml")
    p.add_argument("--rate", type=float, default=20.0, help="images/s wall (the camera at 4x real time: 20)")
    p.add_argument("--seconds", type=float, default=15.0, help="how long images are counted")
    p.add_argument("--kills", type=int, default=0, help="subscriber processes started and SIGKILLed")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--role", choices=("main", "pub", "sub"), default="main", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if not a.profile.is_file():
        print(f"bench_transport.py: --profile {a.profile}: no such file", file=sys.stderr)
        return 2
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(a.profile)
    if a.role == "pub":
        return _publisher(a.rate)
    if a.role == "sub":
        return _subscriber()
    if "ROS_DOMAIN_ID" not in os.environ:
        print("bench_transport.py: run it under tools/with_domain.py (no ROS_DOMAIN_ID)", file=sys.stderr)
        return 2
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    me = [sys.executable, str(Path(__file__).resolve()), "--profile", str(a.profile)]
    pub = subprocess.Popen([*me, "--role", "pub", "--rate", str(a.rate)], stdout=subprocess.PIPE, text=True,
                           start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(pub.stdout.readline, "")) if pub.stdout else None,
                     daemon=True).start()
    rclpy.init()
    node = rclpy.create_node("bench_transport_probe")
    got = [0]

    def on_image(_m: Any) -> None:
        got[0] += 1

    node.create_subscription(Image, "/bench/image", on_image, qos_profile_sensor_data)
    running = [True]

    def spin() -> None:
        while running[0]:
            rclpy.spin_once(node, timeout_sec=0.1)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        time.sleep(4.0)  # discovery
        sent0, got0, t0 = int(lines[-1].split()[0]) if lines else 0, got[0], time.monotonic()
        time.sleep(a.seconds)
        dt = time.monotonic() - t0
        sent = (int(lines[-1].split()[0]) if lines else 0) - sent0
        print(f"{a.profile.name}: published {sent / dt:.1f} images/s, received {(got[0] - got0) / dt:.1f} images/s")
        rng = random.Random(a.seed)
        worst_after_kill = 0.0
        for _ in range(a.kills):
            sub = subprocess.Popen([*me, "--role", "sub"], start_new_session=True)
            time.sleep(rng.uniform(1.5, 4.0))
            os.killpg(sub.pid, signal.SIGKILL)
            sub.wait()
            seen = len(lines)
            time.sleep(5.0)
            recent = lines[seen:]
            if not recent:
                print(f"{a.profile.name}: the publisher printed nothing for 5 s after a kill: STALLED")
                return 1
            worst_after_kill = max(worst_after_kill, *(float(x.split()[1]) for x in recent))
        if a.kills:
            print(f"{a.profile.name}: {a.kills} subscribers SIGKILLed, the publisher's longest iteration "
                  f"in the 5 s after each: {worst_after_kill * 1000:.0f} ms")
    finally:
        os.killpg(pub.pid, signal.SIGKILL)
        pub.wait()
        running[0] = False
        spinner.join(2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
