"""What watching a run live costs: `subgoal-demo` with and without `--foxglove`, same scenario and seed.

With the bridge, a Foxglove WebSocket client (subgoal_bringup.foxglove_client, on 127.0.0.1, in this
process) subscribes for the whole run to every channel the bridge advertises (`--client-topics all`,
the default), raw camera and its JPEG channel included: the worst case of a user with every panel
open; or to the channels the shipped layout's panels show (`--client-topics layout`: its 3D view's
visible topics, the camera panel's image, the state and events panels' topics, /tf and /tf_static).
`--no-client`: the bridge serves and nobody connects. The bridge runs with its default rate limits
(`subgoal-demo --foxglove` passes none). Runs alternate (without, with, without, ...) so that load
from other jobs on the machine falls on both sides alike. Prints one line per run (with the client's
messages, MB and MB per wall second per topic), the mean wall times and the overhead, and writes the
runs as JSON.

    .venv/bin/python benchmarks/bench_foxglove.py --lock /tmp/heavy.lock --scenario field3 --seed 1 --pairs 2
        [--real-time-factor 4] [--bag] [--no-client | --client-topics layout] [--json out.json]
    .venv/bin/python benchmarks/bench_foxglove.py --summarize out.json      # the summary of runs again
    .venv/bin/python benchmarks/bench_foxglove.py --wire    # no ROS: CPU of WebSocket forwarding alone

`--wire` measures, with no ROS and no simulator, what forwarding costs this process (foxglove-sdk's
server and the benchmark's client in it, over 127.0.0.1) for the camera as the bridge used to send
it (20 raw 640x480 rgb8 frames a second: the simulator's 5 Hz at 4x real time), at the new default
raw rate (2 Hz), and as JPEG at 5 Hz (plus the time to make one JPEG frame); CPU seconds per wall
second (getrusage: every thread of the process) over `--wire-seconds`.

`--lock FILE` takes an exclusive flock on FILE around each run and releases it in between (one
whole-graph run per hold on a shared machine); without it, run the script under `flock` yourself.

Every run claims its own ROS_DOMAIN_ID over loopback only; the bridge listens on 127.0.0.1.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import fcntl
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / ".venv" / "bin" / "subgoal-demo"
for _package in ("subgoal_bringup", "subgoal_bag", "subgoal_common"):  # the sources, as the tests see them
    sys.path.insert(0, str(ROOT / "ros_ws" / "src" / _package))
LAYOUT = ROOT / "ros_ws" / "src" / "subgoal_bringup" / "config" / "foxglove_layout.json"


def layout_topics(path: Path = LAYOUT) -> list[str]:
    """The topics the layout's panels subscribe to: the 3D view's visible topics, the image panel's
    topic, the topics of message paths (`/executive/state.data` -> `/executive/state`), /tf, /tf_static."""
    topics = {"/tf", "/tf_static"}

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if key == "topics" and isinstance(value, dict):
                    topics.update(t for t, v in value.items() if isinstance(v, dict) and v.get("visible", True))
                elif key == "imageTopic" and isinstance(value, str):
                    topics.add(value)
                elif key in ("value", "topicPath") and isinstance(value, str) and value.startswith("/"):
                    topics.add(value.split(".", 1)[0])
                else:
                    walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk(json.loads(path.read_text()))
    return sorted(topics)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def held(lock: Path | None) -> Iterator[None]:
    """An exclusive flock on `lock` (as `flock FILE` takes it) for one run; nothing when None."""
    if lock is None:
        yield
        return
    with lock.open("a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def process_cpu(root: int) -> dict[int, tuple[str, float]]:
    """CPU seconds (user + system) so far of each process under `root`: pid -> (executable name, s)."""
    tick = os.sysconf("SC_CLK_TCK")
    table: dict[int, tuple[int, str, float]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            args = [Path(a.decode(errors="replace")).name for a in (d / "cmdline").read_bytes().split(b"\0") if a]
        except (OSError, IndexError):
            continue
        names = [a for a in args if not a.startswith("python") and not a.startswith("-")]
        if "-c" in args:  # multiprocessing's workers: python -c "from multiprocessing.spawn import ..."
            names = ["(worker)"]
        table[int(d.name)] = (int(fields[1]), names[0] if names else "?", (int(fields[11]) + int(fields[12])) / tick)
    out: dict[int, tuple[str, float]] = {}
    todo = [root]
    while todo:
        pid = todo.pop()
        for child, (ppid, name, cpu) in table.items():
            if ppid == pid and child not in out:
                if name == "(worker)":
                    name = f"{out[pid][0] if pid in out else '?'} worker"
                out[child] = (name, cpu)
                todo.append(child)
    return out


def run_once(args: argparse.Namespace, out: Path, bridge: bool) -> dict[str, Any]:
    """One run; with `bridge`, a client watches every channel until the run ends."""
    from subgoal_bringup.foxglove_client import Observed, watch

    cmd = [str(DEMO), "--scenario", args.scenario, "--seed", str(args.seed), "--out", str(out), "--no-progress",
           "--timeout-s", str(args.timeout_s), "--real-time-factor", str(args.real_time_factor)]
    if not args.bag:
        cmd.append("--no-bag")
    port = free_port()
    if bridge:
        cmd += ["--foxglove", str(port)]
    obs = Observed()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    cpu: dict[int, tuple[str, float]] = {}  # the newest CPU time seen of each of the run's processes
    done = threading.Event()

    def sample_cpu() -> None:
        while not done.wait(1.0):
            for pid, (name, seconds) in process_cpu(proc.pid).items():
                if name.startswith("?") and pid in cpu:  # an exited process (zombie): no cmdline any more
                    name = cpu[pid][0]
                cpu[pid] = (name, seconds)

    sampler = threading.Thread(target=sample_cpu, daemon=True)
    sampler.start()
    client_cpu: list[float] = []
    client: threading.Thread | None = None
    topics = layout_topics() if args.client_topics == "layout" else None
    if bridge and not args.no_client:
        def watch_all() -> None:
            try:
                with contextlib.suppress(Exception):  # the bridge goes away with the run
                    asyncio.run(watch(f"ws://127.0.0.1:{port}", args.timeout_s + 60, topics, connect_timeout_s=60,
                                      observed=obs))
            finally:
                client_cpu.append(time.thread_time())  # this thread's CPU: the client's
        client = threading.Thread(target=watch_all, daemon=True)
        client.start()
    _stdout, stderr = proc.communicate(timeout=args.timeout_s + 400)
    done.set()
    sampler.join(5)
    if client is not None:
        client.join(5)
    by_name: dict[str, float] = {}
    for name, seconds in cpu.values():
        by_name[name] = round(by_name.get(name, 0.0) + seconds, 1)
    path = out / "summary.json"
    if not path.is_file():
        return {"bridge": bridge, "success": False, "reason": f"no summary (exit {proc.returncode}): {stderr[-300:]}"}
    s = json.loads(path.read_text())
    row = {"bridge": bridge, "success": bool(s["success"]), "wall_time_s": s.get("wall_time_s"),
           "sim_time_s": s.get("sim_time_s"), "moving_distance_m": s.get("moving_distance_m"),
           "reason": s.get("reason", ""),
           "cpu_s": dict(sorted(by_name.items(), key=lambda kv: -kv[1])),  # sampled each second: a lower bound
           "load_1min_after": round(os.getloadavg()[0], 2)}
    if (out / "bag").is_dir():  # the run's /tf against the ground truth (subgoal-bag check-tf)
        check = subprocess.run([str(ROOT / ".venv" / "bin" / "subgoal-bag"), "check-tf", str(out / "bag"), "--json"],
                               capture_output=True, text=True, check=False)
        row["tf_check"] = json.loads(check.stdout) if check.stdout.strip().startswith("{") else check.stderr.strip()
        row["bag_mb"] = round(sum(f.stat().st_size for f in (out / "bag").rglob("*") if f.is_file()) / 1e6, 1)
    if client is not None:
        row["client_topics_asked"] = args.client_topics
        row["client_messages"] = sum(obs.counts.values())
        row["client_mb"] = round(sum(obs.bytes.values()) / 1e6, 1)
        row["client_topics"] = len(obs.counts)
        row["client_cpu_s"] = round(client_cpu[0], 1) if client_cpu else None
        wall = float(s.get("wall_time_s") or 0) or None
        row["client_per_topic"] = {t: {"messages": n, "mb": round(obs.bytes.get(t, 0) / 1e6, 2),
                                       "mb_per_wall_s": round(obs.bytes.get(t, 0) / 1e6 / wall, 3) if wall else None,
                                       "per_wall_s": round(n / wall, 1) if wall else None}
                                   for t, n in sorted(obs.counts.items())}
    return row


def wire_cost(size: int, hz: float, seconds: float) -> dict[str, Any]:
    """CPU s per wall s of this process while foxglove-sdk's server sends `hz` messages of `size` bytes a
    second to the benchmark's client over 127.0.0.1 (no ROS)."""
    import resource

    import foxglove
    from subgoal_bringup.foxglove_client import watch

    ctx = foxglove.Context()
    port = free_port()
    server = foxglove.start_server(name="bench_foxglove", host="127.0.0.1", port=port, context=ctx)
    channel = foxglove.Channel("/frames", schema=foxglove.Schema(name="sensor_msgs/msg/Image", encoding="ros2msg",
                                                                 data=b"uint8[] data"),
                               message_encoding="cdr", context=ctx)
    payload = bytes(size)
    stop = threading.Event()

    def send() -> None:
        period, due = 1.0 / hz, time.monotonic()
        while not stop.is_set():
            channel.log(payload)
            due += period
            stop.wait(max(0.0, due - time.monotonic()))

    sender = threading.Thread(target=send, daemon=True)

    async def client() -> Any:
        return await watch(f"ws://127.0.0.1:{port}", seconds, ["/frames"], connect_timeout_s=10)

    def cpu() -> float:
        ru = resource.getrusage(resource.RUSAGE_SELF)
        return ru.ru_utime + ru.ru_stime

    try:
        sender.start()
        t0, c0 = time.monotonic(), cpu()
        obs = asyncio.run(client())
        wall, used = time.monotonic() - t0, cpu() - c0
    finally:
        stop.set()
        sender.join(2)
        server.stop()
    got = obs.bytes.get("/frames", 0)
    return {"size": size, "hz": hz, "cpu_per_wall_s": round(used / wall, 3), "mb_per_s": round(got / 1e6 / wall, 2),
            "messages": obs.counts.get("/frames", 0)}


def jpeg_ms(runs: int = 20) -> tuple[float, int]:
    """Wall ms and bytes to make one CompressedImage (JPEG, the bridge's quality) of a 640x480 rgb8 Image CDR."""
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
    from subgoal_bag.images import ImageCompressor, ImageFormat
    from subgoal_bringup.foxglove_bridge import JPEG_QUALITY

    store = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(1)
    y, x = np.mgrid[0:480, 0:640]  # smooth shading with a little noise, as a rendered view
    pixels = np.stack([x * 255 // 640, y * 255 // 480, (x + y) * 255 // 1120], axis=-1)
    pixels = np.clip(pixels + rng.integers(-8, 9, pixels.shape), 0, 255).astype(np.uint8)
    t = store.types
    msg = t["sensor_msgs/msg/Image"](header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
        sec=0, nanosec=0), frame_id="camera"), height=480, width=640, encoding="rgb8", is_bigendian=0, step=1920,
        data=pixels.reshape(-1))
    data = bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    compress = ImageCompressor(ImageFormat.JPEG, jpeg_quality=JPEG_QUALITY)
    compress(data)
    t0 = time.monotonic()
    for _ in range(runs):
        out = compress(data)
    ms = 1000 * (time.monotonic() - t0) / runs
    print(f"JPEG of a 640x480 rgb8 frame (synthetic: shading and noise): {ms:.1f} ms, {len(out) / 1000:.1f} KB",
          flush=True)
    return ms, len(out)


def subscriber_cost(hz: float, seconds: float, sampled: bool) -> dict[str, Any]:
    """CPU s per wall s of the thread that receives `hz` small raw messages a second in rclpy: a callback
    per message on a SingleThreadedExecutor (as the bridge did for every topic, and rclpy's TimeSource
    does for /clock), or the newest sample taken every 50 ms from a subscription no executor spins (the
    bridge's sampled topics). The publisher runs in another thread; its CPU is not counted."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    from subgoal_bringup.foxglove_bridge import Bridge

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    pub_node = rclpy.create_node("bench_pub", context=ctx)
    sub_node = rclpy.create_node("bench_sub", context=ctx)
    qos = QoSProfile(depth=1 if sampled else 10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = pub_node.create_publisher(String, "/bench", qos)
    got = [0]

    def on_message(_data: bytes) -> None:
        got[0] += 1

    sub = sub_node.create_subscription(String, "/bench", on_message, qos, raw=True)
    stop = threading.Event()

    def publish() -> None:
        msg, period, due = String(data="x" * 300), 1.0 / hz, time.monotonic()
        while not stop.is_set():
            pub.publish(msg)
            due += period
            stop.wait(max(0.0, due - time.monotonic()))

    deadline = time.monotonic() + 10
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    sender = threading.Thread(target=publish, daemon=True)
    sender.start()
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(sub_node)
    try:
        t0, c0 = time.monotonic(), time.thread_time()
        while time.monotonic() - t0 < seconds:
            if sampled:
                if Bridge._take(sub) is not None:
                    got[0] += 1
                time.sleep(0.05)
            else:
                executor.spin_once(timeout_sec=0.1)
        wall, used = time.monotonic() - t0, time.thread_time() - c0
    finally:
        stop.set()
        sender.join(2)
        executor.shutdown()
        sub_node.destroy_node()
        pub_node.destroy_node()
        ctx.try_shutdown()
    return {"hz": hz, "sampled": sampled, "received_per_s": round(got[0] / wall, 1),
            "cpu_per_wall_s": round(used / wall, 3)}


def wire(seconds: float) -> int:
    """`--wire`: the forwarding cost of the camera as it was and as it is now, no ROS; with a ROS domain
    (ROS_DOMAIN_ID set, as tools/with_domain.py sets it) also what receiving costs the bridge in rclpy."""
    frame = 640 * 480 * 3 + 60  # rgb8 pixels and the CDR header
    ms, jpeg = jpeg_ms()
    for label, size, hz in (("raw camera as before (20 Hz)", frame, 20.0),
                            ("raw camera, new default (2 Hz)", frame, 2.0),
                            ("JPEG camera, new default (5 Hz)", jpeg, 5.0)):
        r = wire_cost(size, hz, seconds)
        extra = f" + JPEG encoding {ms * hz / 1000:.3f}" if "JPEG" in label else ""
        print(f"{label}: {r['messages']} messages, {r['mb_per_s']} MB/s, CPU {r['cpu_per_wall_s']} s per wall s"
              f"{extra}", flush=True)
    if "ROS_DOMAIN_ID" not in os.environ:
        print("(no ROS_DOMAIN_ID: run under tools/with_domain.py for the rclpy receiving cost)", flush=True)
        return 0
    for hz in (400.0, 1000.0):
        for sampled in (False, True):
            r = subscriber_cost(hz, seconds, sampled)
            print(f"rclpy, {hz:g} messages/s published, {'sampled every 50 ms' if sampled else 'a callback each'}: "
                  f"{r['received_per_s']} received/s, CPU {r['cpu_per_wall_s']} s per wall s", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--scenario", default="field3")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--pairs", type=int, default=1, help="(without, with) pairs of runs")
    p.add_argument("--real-time-factor", type=float, default=4.0)
    p.add_argument("--timeout-s", type=float, default=900.0)
    p.add_argument("--bag", action="store_true", help="record the bag as `make demo` does (default: no bag)")
    p.add_argument("--json", type=Path)
    p.add_argument("--no-client", action="store_true", help="the bridge serves, but no client connects")
    p.add_argument("--client-topics", choices=("all", "layout"), default="all",
                   help="what the client subscribes to: every channel, or the shipped layout's (default all)")
    p.add_argument("--wire", action="store_true", help="no ROS: the CPU cost of forwarding camera frames alone")
    p.add_argument("--wire-seconds", type=float, default=8.0)
    p.add_argument("--lock", type=Path, help="flock this file around each run (e.g. /tmp/heavy.lock)")
    p.add_argument("--summarize", type=Path, metavar="JSON", help="print the summary of runs written by --json")
    args = p.parse_args(argv)
    if args.summarize:
        summarize(json.loads(args.summarize.read_text()))
        return 0
    if args.wire:
        return wire(args.wire_seconds)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="bench_foxglove_") as tmp:
        for i in range(args.pairs):
            for bridge in (False, True):
                with held(args.lock):
                    t0 = time.monotonic()
                    row = run_once(args, Path(tmp) / f"run{i}-{'with' if bridge else 'without'}", bridge)
                rows.append(row)
                if args.json:  # after every run, so an interrupted benchmark keeps what it measured
                    args.json.write_text(json.dumps(rows, indent=2) + "\n")
                print(f"pair {i + 1} {'with   ' if bridge else 'without'} bridge: "
                      f"{'SUCCESS' if row['success'] else 'FAILED'} wall {row.get('wall_time_s')} s "
                      f"(runner {time.monotonic() - t0:.0f} s), sim {row.get('sim_time_s')} s, distance "
                      f"{row.get('moving_distance_m')} m"
                      + (f", client ({args.client_topics}) got {row.get('client_messages')} messages on "
                         f"{row.get('client_topics')} topics, {row.get('client_mb')} MB" if "client_messages" in row
                         else "")
                      + (f", bag {row['bag_mb']} MB, /tf p95 {row['tf_check']}" if "tf_check" in row else "")
                      + f", CPU s: {cpu_line(row)}"
                      + ("" if row["success"] else f" ({row.get('reason')})"), flush=True)
    summarize(rows)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


def cpu_line(row: dict[str, Any]) -> str:
    """The run's processes' CPU seconds, biggest first (and the client's, in this process)."""
    parts = [f"{name} {sec}" for name, sec in list(row.get("cpu_s", {}).items())[:8]]
    if row.get("client_cpu_s") is not None:
        parts.append(f"client {row['client_cpu_s']}")
    return ", ".join(parts)


def summarize(rows: list[dict[str, Any]]) -> None:
    """Mean wall time with and without the bridge, and the wall time per simulated second: runs of
    one seed can still end at different sim times (a run that fails or takes another way), so the
    second ratio is the cost on equal work."""
    runs = {b: [r for r in rows if r["bridge"] == b and r.get("wall_time_s") and r.get("sim_time_s")]
            for b in (False, True)}
    if not (runs[False] and runs[True]):
        return
    wall = {b: sum(r["wall_time_s"] for r in runs[b]) / len(runs[b]) for b in runs}
    per_sim = {b: sum(r["wall_time_s"] / r["sim_time_s"] for r in runs[b]) / len(runs[b]) for b in runs}
    print(f"mean wall: without {wall[False]:.1f} s, with {wall[True]:.1f} s: overhead "
          f"{100 * (wall[True] / wall[False] - 1):+.1f} %")
    print(f"mean wall per sim s: without {per_sim[False]:.4f}, with {per_sim[True]:.4f}: overhead "
          f"{100 * (per_sim[True] / per_sim[False] - 1):+.1f} %")


if __name__ == "__main__":
    sys.exit(main())
