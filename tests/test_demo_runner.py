"""`subgoal-demo` as a process, with the real sim and recorder and a test double for the rest.

The double (`FakeMission`, test code only) stands in for the explorer, the executive and the
driver: it drives the simulated base along a known square through /cmd_vel (P-control on the
ground-truth pose) and publishes /exploration/state, /executive/state and /executive/events as
docs/interfaces.md describes them. The runner must end on "explorer done, executive not busy",
judge success on ground truth, write summary.json / trajectory.png / the bag, and the bag's
analysis must give the live moving distance within 1 % and the same timeline. Also: Ctrl-C
leaves a readable bag and an interrupted summary; a node that dies ends the run.
"""
from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from demo_support import Runner, analyse, assert_same_timeline, pids_gone, wait_for
from subgoal_bringup.tf_broadcaster import tf2_available
from subgoal_common.protocol import MilestoneTracker

pytestmark = [pytest.mark.subgraph, pytest.mark.topic]

START = (0.4, 0.4)
SQUARE = [(1.2, 0.4), (1.2, 1.0), (0.4, 1.0), START]  # 2.8 m, clear of the test scenario's object

# one object (no library needed), already at its goal unless the test moves its goal
SCENARIO = """\
name: demo_test_{tag}
field: {{width: 2.7, height: 3.5}}
cell: 0.05
robot: {{radius: 0.2, start: [0.4, 0.4, 0.0]}}
objects:
  - {{id: P, size: [0.4, 0.3], start: [2.1, 2.9, 0.0], goal: [{goal_x}, 2.9, 0.0], holding: [-0.45, 0.0, 0.0]}}
"""


def scenario_file(tmp_path: Path, tag: str, goal_x: float = 2.1) -> Path:
    path = tmp_path / f"scenario_{tag}.yaml"
    path.write_text(SCENARIO.format(tag=tag, goal_x=goal_x), encoding="utf-8")
    return path


class FakeMission:
    """Test double for explorer + executive + driver (see the module docstring)."""

    def __init__(self, domain: int, goal_events: bool = True, wait_for_recorder: bool = True) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        self._String, self._Twist = String, TwistStamped
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("fake_mission", context=self.context,
                                      parameter_overrides=[Parameter("use_sim_time", value=True)])
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_cmd = self.node.create_publisher(TwistStamped, "/cmd_vel", 10)
        self.pub_xp = self.node.create_publisher(String, "/exploration/state", latched)
        self.pub_ex = self.node.create_publisher(String, "/executive/state", latched)
        # as the executive publishes them (subgoal_ros.qos.EVENTS): the runner's watcher asks for transient local
        self.pub_ev = self.node.create_publisher(
            String, "/executive/events",
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        # the explorer's milestones with their own stamps, as the real explorer publishes them: a milestone
        # taken from the receive time of /exploration/state differs between the runner and the bag when
        # the state arrives before the runner's first /clock (a CI run: 0.0 live, 2.0 in the bag)
        self.pub_xe = self.node.create_publisher(
            String, "/exploration/events",
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._milestones = MilestoneTracker()
        self.pose: tuple[float, float, float] | None = None
        self.node.create_subscription(PoseStamped, "/sim/robot_pose", self._on_pose, 10)
        self.events_sent: list[dict[str, Any]] = []
        self.waypoints = list(SQUARE)
        self.goal_events = goal_events
        self.wait_for_recorder = wait_for_recorder
        self.leg = 0
        self.finished = False
        self.started = False
        self.node.create_timer(0.025, self._step, clock=self._steady())
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    @staticmethod
    def _steady() -> Any:
        from rclpy.clock import Clock, ClockType

        return Clock(clock_type=ClockType.STEADY_TIME)

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.02)
            except Exception:
                if self._running:
                    raise
                return

    def _on_pose(self, msg: Any) -> None:
        q = msg.pose.orientation
        th = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        self.pose = (msg.pose.position.x, msg.pose.position.y, th)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def state(self, pub: Any, data: dict[str, Any]) -> None:
        pub.publish(self._String(data=json.dumps(data)))

    def event(self, event_type: str, **fields: Any) -> None:
        data = {"t": round(self.now(), 3), "type": event_type, **fields}
        self.events_sent.append(data)
        self.pub_ev.publish(self._String(data=json.dumps(data)))

    def executive(self, state: str, task: dict[str, Any] | None = None) -> None:
        self.state(self.pub_ex, {"state": state, "recognized": ["P"] if self.leg >= 2 else [], "goal_set": None,
                                 "series": None, "index": None, "task": task, "carrying": None})

    def exploration(self, state: str, coverage: float) -> None:
        self.state(self.pub_xp, {"state": state, "coverage": coverage, "next": self.leg, "of": len(SQUARE),
                                 "candidate": None})
        for m in self._milestones.update(state):
            self.state(self.pub_xe, {"t": round(self.now(), 3), "type": m.value, "coverage": coverage})

    def recorded(self) -> bool:
        """The recorder subscribes to our topics and the ground truth (as it does before the real nodes
        move anything: the runner waits for it after starting the sim)."""
        topics = ("/sim/robot_pose", "/exploration/state", "/exploration/events", "/executive/state",
                  "/executive/events")
        return all("subgoal_bag_recorder" in {i.node_name for i in self.node.get_subscriptions_info_by_topic(t)}
                   for t in topics)

    def _step(self) -> None:
        if self.pose is None or self.finished or self.now() <= 0.0:
            return
        if self.wait_for_recorder and not self.started:
            if not self.recorded():
                return
            time.sleep(0.3)  # the subscriptions match on both sides
        if not self.started:
            self.started = True
            self.exploration("exploring", 0.0)
            self.executive("idle")
        x, y, th = self.pose
        tx, ty = self.waypoints[0]
        dx, dy = tx - x, ty - y
        dist = math.hypot(dx, dy)
        if dist < 0.015:
            self._reached()
            vx = vy = 0.0
        else:
            speed = min(0.3, 2.0 * dist)
            vx, vy = speed * dx / dist, speed * dy / dist
        cmd = self._Twist()
        cmd.header.stamp = self.node.get_clock().now().to_msg()
        cmd.header.frame_id = "base_link"
        cmd.twist.linear.x = math.cos(th) * vx + math.sin(th) * vy
        cmd.twist.linear.y = -math.sin(th) * vx + math.cos(th) * vy
        cmd.twist.angular.z = -2.0 * th
        self.pub_cmd.publish(cmd)

    def _reached(self) -> None:
        self.waypoints.pop(0)
        self.leg += 1
        if self.leg == 2 and self.goal_events:
            self.event("discovered", id="P", pose=[2.1, 2.9, 0.0], recognized=["P"])
            self.event("selected", goal_set=["P"], kind="direct", series=None, index=None, distance=None,
                       remaining=None)
            self.event("task_started", id="P", **{"from": [2.1, 2.9, 0.0]}, to=[2.1, 2.9, 0.0], purpose="goal")
            self.executive("busy", {"id": "P", "to": [2.1, 2.9, 0.0], "purpose": "goal"})
            self.exploration("waiting", 0.5)
        elif self.leg == 3:
            if self.goal_events:
                self.event("task_done", id="P", to=[2.1, 2.9, 0.0], ok=True, message="")
                self.event("finished", all_at_goal=True)
            self.executive("done")
            self.exploration("returning", 1.0)
        elif self.leg == 4:
            self.exploration("done", 1.0)
            self.finished = True
        else:
            self.exploration("exploring", 0.25 * self.leg)

    def close(self) -> None:
        self._running = False
        self._thread.join(2)
        self.node.destroy_node()
        self.context.try_shutdown()


EXTERNAL = ["--external", "driver", "perception", "explorer", "executive"]


def run_args(scenario: Path, out: Path, *extra: str) -> list[str]:
    return ["--scenario", str(scenario), "--out", str(out), "--real-time-factor", "2", "--no-progress",
            *EXTERNAL, *extra]


def test_successful_run_summary_and_round_trip_through_the_bag(tmp_path: Path) -> None:
    out = tmp_path / "run"
    runner = Runner(*run_args(scenario_file(tmp_path, "ok"), out, "--timeout-s", "300"))
    fake = FakeMission(runner.domain())
    try:
        rc = runner.wait(420)
    finally:
        fake.close()
    assert rc == 0, runner.out + runner.err[-20:]
    assert runner.out[-1].startswith("subgoal-demo: SUCCESS: all 1 objects within 5 cm / 5 deg"), runner.out
    live = json.loads((out / "summary.json").read_text())
    assert live["success"] and not live["interrupted"] and live["stopped_by"] == "finished"
    assert live["objects"]["P"]["at_goal"] and live["objects"]["P"]["position_error_m"] < 1e-3
    assert live["moving_distance_m"] == pytest.approx(2.8, rel=0.05)
    assert math.dist(live["robot_final"][:2], START) < 0.05
    assert live["coverage"] == 1.0 and live["wall_time_s"] > 0 and live["sim_time_s"] > 5
    # the runner's own processes (the nodes are the fake's): the live /tf broadcaster too where tf2_msgs
    # imports (the built workspace's fallback here, a ROS install elsewhere)
    own = {"sim": "exit 0", "recorder": "exit 0"} | ({"tf": "exit 0"} if tf2_available() else {})
    assert {k: v["end"] for k, v in live["processes"].items()} == own
    assert pids_gone(live)
    kinds = [e["type"] for e in live["timeline"]]
    assert kinds == ["exploration_started", "discovered", "selected", "task_started", "task_done", "finished",
                     "returning", "returned"]
    sent = {(e["type"], e["t"]) for e in fake.events_sent}
    assert {(e["type"], e["t"]) for e in live["timeline"] if e["type"] in dict(sent)} == sent
    assert (out / "trajectory.png").stat().st_size > 5000
    assert (out / "bag" / "metadata.yaml").is_file()
    assert json.loads((out / "run.json").read_text())["scenario_name"] == "demo_test_ok"

    offline = analyse(out / "bag", "--at", "5")
    assert offline["moving_distance_m"] == pytest.approx(live["moving_distance_m"], rel=0.01)
    assert offline["scenario"] == "demo_test_ok"  # from the bag's /demo/run
    assert offline["success"] and offline["objects"] == live["objects"]
    assert_same_timeline(live["timeline"], offline["timeline"], milestone_tol_s=0.5)
    assert (out / "analysis" / "trajectory.png").is_file()
    assert list((out / "analysis").glob("snapshot_*.png"))


def test_objects_off_their_goals_fail_with_the_reason(tmp_path: Path) -> None:
    out = tmp_path / "run"
    runner = Runner(*run_args(scenario_file(tmp_path, "off", goal_x=1.5), out, "--timeout-s", "300", "--no-bag"))
    fake = FakeMission(runner.domain(), goal_events=False, wait_for_recorder=False)
    try:
        rc = runner.wait(420)
    finally:
        fake.close()
    assert rc == 1
    assert runner.out[-1].startswith("subgoal-demo: FAILED: object P 0.600 m / 0.0 deg from its goal"), runner.out
    live = json.loads((out / "summary.json").read_text())
    assert not live["success"] and live["bag"] is None and not (out / "bag").exists()
    assert live["objects"]["P"]["position_error_m"] == pytest.approx(0.6, abs=1e-3)


def test_ctrl_c_stops_everything_and_leaves_a_readable_bag(tmp_path: Path) -> None:
    out = tmp_path / "run"
    runner = Runner(*run_args(scenario_file(tmp_path, "int"), out, "--timeout-s", "300"))
    fake = FakeMission(runner.domain())
    try:
        wait_for(lambda: fake.leg >= 1, 180, "the first leg of the square")
        runner.proc.send_signal(signal.SIGINT)
        rc = runner.wait(180)
    finally:
        fake.close()
    assert rc == 130
    assert runner.out[-1].startswith("subgoal-demo: INTERRUPTED: interrupted (interrupted by SIGINT)"), runner.out
    live = json.loads((out / "summary.json").read_text())
    assert live["interrupted"] and not live["success"]
    assert {v["end"] for v in live["processes"].values()} == {"exit 0"}
    assert pids_gone(live)
    assert (out / "bag" / "metadata.yaml").is_file()  # closed cleanly, not a recovered recording
    offline = analyse(out / "bag")
    assert "bag_recovered" not in offline
    assert offline["moving_distance_m"] == pytest.approx(live["moving_distance_m"], rel=0.01, abs=0.01)
    assert live["moving_distance_m"] > 0.5


def test_a_dying_node_ends_the_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    scen = scenario_file(tmp_path, "dies")
    runner = Runner(*run_args(scen, out, "--timeout-s", "300", "--no-bag"))
    runner.domain()

    def sim_pid() -> int | None:
        for proc in Path("/proc").iterdir():
            if proc.name.isdigit():
                try:
                    cmd = (proc / "cmdline").read_bytes().split(b"\0")
                except OSError:
                    continue
                if any(b"scenario:=" + str(scen).encode() == c for c in cmd) and any(c.endswith(b"/sim") for c in cmd):
                    return int(proc.name)
        return None

    wait_for(lambda: sim_pid() is not None and (out / "logs" / "sim.log").is_file()
             and "scenario demo_test_dies" in (out / "logs" / "sim.log").read_text(), 120, "the sim to be up")
    os.kill(sim_pid() or 0, signal.SIGKILL)
    rc = runner.wait(120)
    assert rc == 1
    live = json.loads((out / "summary.json").read_text())
    assert live["stopped_by"].startswith("sim exited with code -9")
    assert runner.out[-1].startswith("subgoal-demo: FAILED: sim exited with code -9"), runner.out
