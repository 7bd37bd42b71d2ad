"""The whole graph (sim, driver, perception, explorer, executive, recorder) under `subgoal-demo` on
field3, and the issue-7 round trip on its bag: the analysis gives the live moving distance within
1 % and the same timeline.

The rearrangement's success is not asserted here (that is issue 6's integration test of the nodes);
the run is cut by `--timeout-s` if it does not finish, which the round trip does not depend on.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from demo_support import Runner, analyse, assert_same_timeline, pids_gone
from rosnodes import ROOT

pytestmark = [pytest.mark.topic, pytest.mark.slow]


def test_whole_graph_run_and_its_bag_agree(tmp_path: Path) -> None:
    if not list((ROOT / "libraries").glob("field3-*.npz")):
        pytest.skip("the field3 library is not built yet (the first `make demo` builds it, ~2 min)")
    out = tmp_path / "run"
    runner = Runner("--scenario", "field3", "--out", str(out), "--timeout-s", "180", "--no-progress")
    rc = runner.wait(900)
    live = json.loads((out / "summary.json").read_text())
    assert rc in (0, 1), runner.err[-20:]
    assert runner.out[-1].startswith("subgoal-demo: SUCCESS" if rc == 0 else "subgoal-demo: FAILED"), runner.out
    assert set(live["processes"]) == {"recorder", "sim", "driver", "perception", "explorer", "executive"}
    # every node stopped on SIGINT within the grace period (none needed SIGKILL); whether a node's own
    # shutdown is clean (exit 0, no traceback) is that node's test
    assert not any(p["end"].startswith("killed") for p in live["processes"].values()), live["processes"]
    assert live["processes"]["recorder"]["end"] == "exit 0"
    assert pids_gone(live)
    assert live["moving_distance_m"] > 1.0, "the robot hardly moved"
    discovered = [e for e in live["timeline"] if e["type"] == "discovered"]
    assert discovered, f"nothing discovered in the run: {live['reason']}"

    offline = analyse(out / "bag", "--at", "60")
    assert offline["moving_distance_m"] == pytest.approx(live["moving_distance_m"], rel=0.01)
    assert offline["objects"] == live["objects"]
    assert offline["robot_final"] == pytest.approx(live["robot_final"], abs=0.01)
    # executive events and perception's recognitions carry their own stamps: identical. The exploration
    # milestones have receive times only (/exploration/state has no stamp), and the runner's and the
    # recorder's deliveries differ: measured up to 17.5 s of sim time (~3.5 s wall at ~5x) with the
    # machine at load 10 on 2 cores
    assert_same_timeline(live["timeline"], offline["timeline"], tol_s=25.0)
