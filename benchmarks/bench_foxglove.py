"""What watching a run live costs: `subgoal-demo` with and without `--foxglove`, same scenario and seed.

With the bridge, a Foxglove WebSocket client (subgoal_bringup.foxglove_client, on 127.0.0.1, in this
process) subscribes to every channel the bridge advertises for the whole run, camera included: the
worst case of a user with every panel open. `--no-client`: the bridge serves and nobody connects.
Runs alternate (without, with, without, ...) so that load from other jobs on the machine falls on
both sides alike. Prints one line per run, the mean wall
times and the overhead, and writes the runs as JSON.

    .venv/bin/python benchmarks/bench_foxglove.py --lock /tmp/heavy.lock --scenario field3 --seed 1 --pairs 2
        [--real-time-factor 4] [--bag] [--no-client] [--json out.json]
    .venv/bin/python benchmarks/bench_foxglove.py --summarize out.json      # the summary of runs again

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
sys.path.insert(0, str(ROOT / "ros_ws" / "src" / "subgoal_bringup"))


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
    client: threading.Thread | None = None
    if bridge and not args.no_client:
        def watch_all() -> None:
            with contextlib.suppress(Exception):  # the bridge goes away with the run
                asyncio.run(watch(f"ws://127.0.0.1:{port}", args.timeout_s + 60, None, connect_timeout_s=60,
                                  observed=obs))
        client = threading.Thread(target=watch_all, daemon=True)
        client.start()
    _stdout, stderr = proc.communicate(timeout=args.timeout_s + 400)
    if client is not None:
        client.join(5)
    path = out / "summary.json"
    if not path.is_file():
        return {"bridge": bridge, "success": False, "reason": f"no summary (exit {proc.returncode}): {stderr[-300:]}"}
    s = json.loads(path.read_text())
    row = {"bridge": bridge, "success": bool(s["success"]), "wall_time_s": s.get("wall_time_s"),
           "sim_time_s": s.get("sim_time_s"), "moving_distance_m": s.get("moving_distance_m"),
           "reason": s.get("reason", "")}
    if (out / "bag").is_dir():  # the run's /tf against the ground truth (subgoal-bag check-tf)
        check = subprocess.run([str(ROOT / ".venv" / "bin" / "subgoal-bag"), "check-tf", str(out / "bag"), "--json"],
                               capture_output=True, text=True, check=False)
        row["tf_check"] = json.loads(check.stdout) if check.stdout.strip().startswith("{") else check.stderr.strip()
        row["bag_mb"] = round(sum(f.stat().st_size for f in (out / "bag").rglob("*") if f.is_file()) / 1e6, 1)
    if client is not None:
        row["client_messages"] = sum(obs.counts.values())
        row["client_mb"] = round(sum(obs.bytes.values()) / 1e6, 1)
        row["client_topics"] = len(obs.counts)
    return row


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
    p.add_argument("--lock", type=Path, help="flock this file around each run (e.g. /tmp/heavy.lock)")
    p.add_argument("--summarize", type=Path, metavar="JSON", help="print the summary of runs written by --json")
    args = p.parse_args(argv)
    if args.summarize:
        summarize(json.loads(args.summarize.read_text()))
        return 0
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
                      + (f", client got {row.get('client_messages')} messages on {row.get('client_topics')} "
                         f"topics, {row.get('client_mb')} MB" if "client_messages" in row else "")
                      + (f", bag {row['bag_mb']} MB, /tf p95 {row['tf_check']}" if "tf_check" in row else "")
                      + ("" if row["success"] else f" ({row.get('reason')})"), flush=True)
    summarize(rows)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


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
