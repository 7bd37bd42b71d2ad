"""The whole graph watched live: a Foxglove WebSocket client during `subgoal-demo --foxglove` is advertised
/scan, /map, /tf and /objects and receives messages on each within 60 s of the start; the run's bag
carries /tf whose map->base_link matches the ground truth /sim/robot_pose within 5 cm (p95).

A short field3 run (75 s wall, the executive left out so no library is built; it ends by the
timeout, exit 1). Run it under the machine's heavy lock, as every whole-graph job.
"""
from __future__ import annotations

import asyncio
import json
import socket
import time
from pathlib import Path

import pytest
from demo_support import Runner
from subgoal_bag.tfcheck import check_bag_tf
from subgoal_bringup.foxglove_client import Observed, watch

pytestmark = [pytest.mark.graph, pytest.mark.topic, pytest.mark.slow]

TOPICS = ["/scan", "/map", "/tf", "/objects"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_foxglove_client_sees_the_run_and_the_bag_places_the_robot(tmp_path: Path) -> None:
    port = free_port()
    out = tmp_path / "run"
    started = time.monotonic()
    runner = Runner("--scenario", "field3", "--out", str(out), "--real-time-factor", "4", "--timeout-s", "75",
                    "--no-progress", "--external", "executive", "--foxglove", str(port))
    try:
        obs = asyncio.run(watch(f"ws://127.0.0.1:{port}", 60.0, TOPICS, connect_timeout_s=55.0,
                                observed=Observed(started=started), until_all=TOPICS))
    finally:
        rc = runner.wait(400)
    assert rc == 1, runner.err[-20:]  # the timeout: no executive
    assert set(TOPICS) <= set(obs.advertised), (obs.advertised, runner.err[-20:])
    late = {t: obs.first_message_s.get(t) for t in TOPICS if obs.first_message_s.get(t, 1e9) > 60.0}
    assert not late, (late, obs.first_message_s, obs.counts)
    assert obs.advertised["/tf"] == "tf2_msgs/msg/TFMessage" and obs.advertised["/map"] == "nav_msgs/msg/OccupancyGrid"
    print(f"first messages (s after start): {obs.first_message_s}")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped_by"].startswith("timeout"), (summary["stopped_by"], runner.err[-20:])
    result = check_bag_tf(out / "bag")
    print(f"bag /tf vs /sim/robot_pose: {result}")
    assert result.samples > 500 and result.p95_m <= 0.05, result
