"""The whole graph watched live: a Foxglove WebSocket client during `subgoal-demo --foxglove` is advertised
/scan, /map, /tf and /objects and receives messages on each within 60 s of the start; the run's bag
carries /tf whose map->base_link matches the ground truth /sim/robot_pose within 5 cm (p95).

A short field3 run (at most 75 s wall, the executive left out so no library is needed): it ends by its
timeout, or earlier when the explorer has covered the field and is back at its start (on a quiet
machine 4x real time gets there in about 60 s), either way with exit 1 (no object moved) and never by
a node dying. Every wait is bounded, so a broken bridge or graph fails the test instead of hanging it: the
client gives up connecting after 55 s and listening 60 s after it connected, the run ends by its own
timeout, and a run not ended 300 s after the client is stopped (SIGINT, then SIGKILL) with the
runner's last lines in the failure. Run it under the machine's heavy lock, as every whole-graph job.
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

pytestmark = [pytest.mark.graph, pytest.mark.topic, pytest.mark.slow, pytest.mark.timeout(600)]

TOPICS = ["/scan", "/map", "/tf", "/objects"]
RUN_TIMEOUT_S = 75  # the run's own --timeout-s
RUN_END_S = 300  # how long after the client is done the run may take to end and write its bag


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_foxglove_client_sees_the_run_and_the_bag_places_the_robot(tmp_path: Path) -> None:
    port = free_port()
    out = tmp_path / "run"
    started = time.monotonic()
    runner = Runner("--scenario", "field3", "--out", str(out), "--real-time-factor", "4", "--timeout-s",
                    str(RUN_TIMEOUT_S), "--no-progress", "--external", "executive", "--foxglove", str(port))
    obs = Observed(started=started)
    error: BaseException | None = None
    try:
        asyncio.run(watch(f"ws://127.0.0.1:{port}", 60.0, TOPICS, connect_timeout_s=55.0, observed=obs,
                          until_all=TOPICS))
    except Exception as exc:  # no connection, or the bridge went away: said below with what the run printed
        error = exc
    finally:
        rc = runner.wait(RUN_END_S)  # a run that does not end is stopped (SIGINT, then SIGKILL): the test fails
    assert error is None, (f"the client failed: {error!r}", runner.err[-20:])
    assert set(TOPICS) <= set(obs.advertised), (sorted(obs.advertised), runner.err[-20:])
    late = {t: obs.first_message_s.get(t) for t in TOPICS if obs.first_message_s.get(t, 1e9) > 60.0}
    assert not late, (late, obs.first_message_s, obs.counts)
    assert obs.advertised["/tf"] == "tf2_msgs/msg/TFMessage" and obs.advertised["/map"] == "nav_msgs/msg/OccupancyGrid"
    print(f"connected after {obs.connected_s:.1f} s; first messages (s after start): {obs.first_message_s}")
    assert rc == 1, runner.err[-20:]  # no executive: no object at its goal
    summary = json.loads((out / "summary.json").read_text())
    stopped_by = summary["stopped_by"]  # a node that died is named here
    assert stopped_by == "finished" or stopped_by.startswith("timeout"), (stopped_by, runner.err[-20:])
    result = check_bag_tf(out / "bag")
    print(f"bag /tf vs /sim/robot_pose: {result}")
    assert result.samples > 500 and result.p95_m <= 0.05, result
