"""Issue 17's restart bar in the whole graph (field2, 4x real time): perception, the driver or the
explorer is SIGKILLed mid-run and started again as `ros2 run` would, with the parameters the demo
runner gives it (its `state_file` among them, docs/restart.md), and the run still succeeds: every
object at its goal, the robot back at its start. The runner starts every node but the one under
test (`--external`); the test starts that one, kills it at the moment named below, and starts a
new one. What the new process took back from its state file is asserted from its log.

- perception: killed once it has recognized an object; the new one publishes it again at once
  (the executive and the driver never see it vanish) and the object is not recognized anew.
- driver: killed with an object on the lift and a goal in flight; the new one localises from the
  old map->odom correction, plans with the load's footprint and drives the same goal on.
- explorer: killed with the tour part done; the new one keeps the start pose (it was not given
  one) and does not cover the sensed cells again.
(The executive's kill/restart test is in test_graph_rearrangement.py.)

A hang fails fast: the test watches the simulator's /scan (sim time: it stops when the simulator
stops) and fails CLOCK_STALL_S wall seconds after it last came, naming the simulator's process state,
instead of waiting out the run's timeout (a CI run once hung there for 10 minutes, docs/restart.md).
"""
from __future__ import annotations

import json
import math
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from demo_support import Runner
from rosnodes import ROOT, NodeProcess, TopicProbe
from subgoal_common.scenario import load_scenario
from subgoal_planner.core.library import build_library

pytestmark = [pytest.mark.graph, pytest.mark.topic, pytest.mark.slow]

SCENARIO = ROOT / "tests" / "fixtures" / "scenarios" / "field2.yaml"
REAL_TIME_FACTOR = 4.0
RUN_TIMEOUT_S = 600
TEST_TIMEOUT_S = 900
PHASE_TIMEOUT_S = 400  # wall seconds for the moment of the kill to come
CLOCK_STALL_S = 60.0  # wall seconds without a /scan: the simulator is stuck, the test fails
PACKAGES = {"perception": "qr_perception", "driver": "omni_robot_driver", "explorer": "subgoal_planner"}


def _node_params(name: str, out: Path) -> dict[str, Any]:
    """The parameters the demo runner gives node `name` for a run writing to `out`."""
    from subgoal_bringup.run import RunOptions, node_specs

    opts = RunOptions(scenario=load_scenario(str(SCENARIO)), scenario_param=str(SCENARIO.resolve()),
                      out=out.resolve(), library=None, timeout_s=RUN_TIMEOUT_S, real_time_factor=REAL_TIME_FACTOR,
                      seed=1, bag=False)
    return dict(next(s for s in node_specs(opts) if s.name == name).params)


def _sim_state(domain: int, dump: Path) -> str:
    """The simulator processes of `domain`: pid, state and where they wait in the kernel (for a stall's
    message); with gdb on the machine, every thread's stack written to `dump`."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            env = (proc / "environ").read_bytes()
            if "omni_robot_sim/sim" not in cmd or f"ROS_DOMAIN_ID={domain}\0".encode() not in env:
                continue
            state = next(line for line in (proc / "status").read_text().splitlines() if line.startswith("State:"))
            found.append(f"pid {proc.name} {state}, wchan {(proc / 'wchan').read_text() or '-'}")
            if shutil.which("gdb"):
                with open(dump, "w", encoding="utf-8") as f:
                    subprocess.run(["gdb", "-p", proc.name, "-batch", "-ex", "thread apply all bt"], stdout=f,
                                   stderr=subprocess.STDOUT, timeout=120, check=False)
                found.append(f"stacks in {dump}")
        except (OSError, StopIteration):
            continue
    return "; ".join(found) or "no simulator process"


class _SimWatch:
    """Fails a wait once the simulator has published no /scan for CLOCK_STALL_S wall seconds."""

    def __init__(self, probe: TopicProbe, domain: int, dump: Path) -> None:
        self.probe, self.domain, self.dump = probe, domain, dump
        self.count, self.since = 0, time.monotonic()

    def check(self, what: str) -> None:
        n = self.probe.count("/scan")
        if n != self.count:
            self.count, self.since = n, time.monotonic()
        elif time.monotonic() - self.since > CLOCK_STALL_S:
            raise AssertionError(f"the simulator published no /scan for {CLOCK_STALL_S:.0f} s while waiting for "
                                 f"{what}: it is stuck ({_sim_state(self.domain, self.dump)})")

    def wait_for(self, predicate: Any, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not predicate():
            self.check(what)
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
            time.sleep(0.1)

    def wait_runner(self, runner: Runner, timeout: float) -> int:
        """The runner's exit code, once it has ended (the caller stops it if this fails)."""
        self.wait_for(lambda: runner.proc.poll() is not None, timeout, "the run to end")
        return runner.wait(60.0)


def _stop(runner: Runner) -> None:
    """A runner still going after a failed wait: SIGINT (it stops every node) and a bounded wait."""
    if runner.proc.poll() is None:
        runner.proc.send_signal(signal.SIGINT)
        try:
            runner.proc.wait(120)
        except subprocess.TimeoutExpired:
            runner.proc.kill()


def _json(msg: Any) -> dict[str, Any]:
    return {} if msg is None else dict(json.loads(msg.data))


@pytest.mark.timeout(TEST_TIMEOUT_S)
@pytest.mark.parametrize("node", list(PACKAGES))
def test_a_node_killed_mid_run_and_started_again_loses_nothing(tmp_path: Path, node: str) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String
    from subgoal_ros.qos import SENSOR
    from visualization_msgs.msg import MarkerArray

    scen = load_scenario(str(SCENARIO))
    lib = tmp_path / "field2.npz"
    build_library(scen, initial_states=500, seed=1).save(lib)
    out = tmp_path / "run"
    runner = Runner("--scenario", str(SCENARIO), "--out", str(out), "--library", str(lib), "--timeout-s",
                    str(RUN_TIMEOUT_S), "--no-progress", "--no-bag", "--external", node,
                    "--real-time-factor", str(REAL_TIME_FACTOR))
    domain = runner.domain()
    params = _node_params(node, out)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe = TopicProbe(domain)
    first: NodeProcess | None = None
    second: NodeProcess | None = None
    watch = _SimWatch(probe, domain, tmp_path / "sim_stacks.txt")
    try:
        probe.subscribe("/scan", LaserScan, SENSOR)
        probe.subscribe("/sim/lifted", String, latched)
        probe.subscribe("/driver/status", String, latched)
        probe.subscribe("/exploration/state", String, latched)
        probe.subscribe("/objects", MarkerArray, latched)
        (tmp_path / "first").mkdir()
        first = NodeProcess(PACKAGES[node], node, domain, tmp_path / "first", params)

        def recognized() -> set[str]:
            msg = probe.latest("/objects")
            return set() if msg is None else {m.text for m in msg.markers if m.ns == "objects"}

        def lifted() -> str:
            msg = probe.latest("/sim/lifted")
            return "" if msg is None else str(msg.data)

        if node == "perception":
            watch.wait_for(lambda: len(recognized()) >= 1, PHASE_TIMEOUT_S, "perception to recognize an object")
        elif node == "driver":
            watch.wait_for(lambda: lifted() != "" and _json(probe.latest("/driver/status")).get("state") == "active",
                           PHASE_TIMEOUT_S, "the driver to carry an object to a goal")
        else:
            watch.wait_for(lambda: _json(probe.latest("/exploration/state")).get("state") == "exploring"
                           and _json(probe.latest("/exploration/state")).get("coverage", 0.0) >= 0.3,
                           PHASE_TIMEOUT_S, "the explorer to cover 30 % of the field")
        before = recognized()
        carried = lifted()
        first.kill()  # SIGKILL mid-run
        assert "Traceback" not in first.log()
        (tmp_path / "second").mkdir()
        second = NodeProcess(PACKAGES[node], node, domain, tmp_path / "second", params)
        rc = watch.wait_runner(runner, RUN_TIMEOUT_S + 120)
        summary = json.loads((out / "summary.json").read_text())
        log = second.log()
        assert rc == 0, f"{summary['reason']}\n" + log[-3000:]
        assert second.alive(), log[-2000:]
    finally:
        _stop(runner)
        for proc in (first, second):
            if proc is not None:
                proc.stop()
        probe.close()
    assert "Traceback" not in log
    # what the new process took back from its state file
    if node == "perception":
        assert f"restarted: {len(before)} recognized object(s) back" in log, log[-2000:]
        assert all(oid in log.split("restarted:")[1].splitlines()[0] for oid in before)
        # not recognized anew: the executive discovered each object once in the run. Read from its log:
        # the runner's timeline can miss an event sent before its (volatile) subscription matched (a
        # run here lost "discovered B", sent 2 s after the executive started)
        found = re.findall(r"discovered object (\S+) at", (out / "logs" / "executive.log").read_text())
        assert sorted(found) == sorted(o.id for o in scen.objects), found
        timeline = [e.get("id") for e in summary["timeline"] if e["type"] == "discovered"]
        assert len(timeline) == len(set(timeline)), timeline
    elif node == "driver":
        assert carried and f"restarted carrying object {carried}" in log, log[-2000:]
        assert "in flight: driving on to it" in log
    else:
        assert "restarted: start" in log and "cells sensed before" in log, log[-2000:]
    for o in scen.objects:  # nothing lost: every object at its goal
        obj = summary["objects"][o.id]
        assert obj["position_error_m"] <= 0.05 and obj["angle_error_deg"] <= 5.0, (o.id, obj)
    start, final = summary["robot_start"], summary["robot_final"]
    assert math.hypot(final[0] - start[0], final[1] - start[1]) <= 0.15, (start, final)


@pytest.mark.timeout(TEST_TIMEOUT_S)
def test_an_explorer_killed_while_carrying_and_started_with_the_plain_command_takes_its_place(
        tmp_path: Path) -> None:
    """The operator's restart (docs/restart.md): `ros2 run subgoal_planner explorer --ros-args -p
    use_sim_time:=true` and nothing else. The first explorer runs with the demo's parameters but no
    state file; killed while an object is on the lift, the new one takes the start pose and the sensed
    cells from the executive's copies and the robot radius from the simulator's scenario, and the run
    ends with the robot at its start."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String
    from subgoal_ros.qos import SENSOR

    lib = tmp_path / "field2.npz"
    build_library(load_scenario(str(SCENARIO)), initial_states=500, seed=1).save(lib)
    out = tmp_path / "run"
    runner = Runner("--scenario", str(SCENARIO), "--out", str(out), "--library", str(lib), "--timeout-s",
                    str(RUN_TIMEOUT_S), "--no-progress", "--no-bag", "--external", "explorer",
                    "--real-time-factor", str(REAL_TIME_FACTOR))
    domain = runner.domain()
    params = {k: v for k, v in _node_params("explorer", out).items() if k != "state_file"}
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe = TopicProbe(domain)
    first = second = None
    watch = _SimWatch(probe, domain, tmp_path / "sim_stacks.txt")
    try:
        probe.subscribe("/scan", LaserScan, SENSOR)
        probe.subscribe("/sim/lifted", String, latched)
        (tmp_path / "first").mkdir()
        first = NodeProcess("subgoal_planner", "explorer", domain, tmp_path / "first", params)
        watch.wait_for(lambda: getattr(probe.latest("/sim/lifted"), "data", "") != "", PHASE_TIMEOUT_S,
                       "an object on the lift")
        first.kill()  # SIGKILL while carrying
        (tmp_path / "second").mkdir()
        second = NodeProcess("subgoal_planner", "explorer", domain, tmp_path / "second", {"use_sim_time": True})
        rc = watch.wait_runner(runner, RUN_TIMEOUT_S + 120)
        summary = json.loads((out / "summary.json").read_text())
        log = second.log()
        assert rc == 0, f"{summary['reason']}\n" + log[-3000:]
    finally:
        _stop(runner)
        for proc in (first, second):
            if proc is not None:
                proc.stop()
        probe.close()
    assert "Traceback" not in log
    first_log = (tmp_path / "first" / "explorer.log").read_text()
    start_line = next(x for x in first_log.splitlines() if "start pose = first /robot_pose" in x)
    restarted = next(x for x in log.splitlines() if "restarted: start" in x)
    # the start it went home to is the first explorer's, not the robot's pose at the restart
    assert start_line.split("(")[1].split(")")[0].split(", ")[:2] == [
        f"{float(v):.3f}" for v in restarted.split("(")[1].split(")")[0].split(", ")[:2]], (start_line, restarted)
    # its start came from the graph, not from the robot's pose at the restart. (Where the robot radius came
    # from is not asserted here: in a fresh-clone CI run under load the simulator's parameter answer did not
    # come within the 9 s the plain start looks at the graph, and field2's radius is the default, so the run
    # succeeded all the same; tests/test_restart_from_graph.py checks that learning node by node.)
    assert "start pose = first /robot_pose" not in log
    start, final = summary["robot_start"], summary["robot_final"]
    assert math.hypot(final[0] - start[0], final[1] - start[1]) <= 0.15, (start, final)
