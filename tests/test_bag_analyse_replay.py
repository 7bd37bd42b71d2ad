"""Issue 7 bar: a bag of a run, replayed into a fresh perception node (the sim absent), recognizes the
same objects as the live run.

The run: `subgoal-demo` on field3 with the real sim, driver, perception and recorder; a test double
in place of the explorer (it sends the driver to three viewpoints facing objects A, C and B, then
home, then says "done"); no executive. Then `subgoal-bag play BAG --topics /scan
/camera/image_raw/compressed /camera/camera_info /robot_pose /map --clock` feeds a new
`perception` process on another domain, and its final /objects must name the same objects as the
bag's last /objects, at the same poses.
"""
from __future__ import annotations

import json
import math
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from demo_support import BAG_CLI, Runner, analyse
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosnodes import node_env
from visualization_msgs.msg import MarkerArray

pytestmark = [pytest.mark.subgraph, pytest.mark.topic, pytest.mark.slow]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# robot poses (map) looking at a face of A, C and B from ~0.5 m (field3), then the start
VIEWPOINTS = [(0.55, 0.85, math.pi / 2), (1.45, 1.65, math.pi / 2), (1.95, 0.6, math.pi / 2), (0.4, 0.4, 0.0)]
DWELL_S = 3.0  # sim seconds at each viewpoint
# the demo records camera frames as PNG CompressedImage (/camera/image_raw/compressed); perception
# takes those as it takes /camera/image_raw
REPLAYED = ["/scan", "/camera/image_raw/compressed", "/camera/camera_info", "/robot_pose", "/map"]


class FakeExplorer:
    """Test double: drives the real driver through VIEWPOINTS via /goal_pose, then reports done."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from std_msgs.msg import String

        self._Pose, self._String = PoseStamped, String
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("fake_explorer", context=self.context,
                                      parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.pub_goal = self.node.create_publisher(PoseStamped, "/goal_pose", 10)
        self.pub_state = self.node.create_publisher(String, "/exploration/state", LATCHED)
        self.node.create_subscription(String, "/driver/status", self._on_status, LATCHED)
        self.status: dict[str, Any] = {}
        self.outcomes: list[str] = []
        self.index = -1
        self.sent_stamp = ""
        self.sent_wall = 0.0
        self.dwell_until: float | None = None
        self.done = False
        self.node.create_timer(0.1, self._tick, clock=self._steady())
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
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:
                if self._running:
                    raise
                return

    def _on_status(self, msg: Any) -> None:
        self.status = json.loads(msg.data)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _state(self, state: str) -> None:
        self.pub_state.publish(self._String(data=json.dumps(
            {"state": state, "coverage": max(self.index, 0) / len(VIEWPOINTS), "next": self.index,
             "of": len(VIEWPOINTS), "candidate": None})))

    def _send(self) -> None:
        x, y, th = VIEWPOINTS[self.index]
        goal = self._Pose()
        goal.header.frame_id = "map"
        goal.header.stamp = self.node.get_clock().now().to_msg()
        goal.pose.position.x, goal.pose.position.y = x, y
        goal.pose.orientation.z, goal.pose.orientation.w = math.sin(th / 2), math.cos(th / 2)
        self.sent_stamp = f"{goal.header.stamp.sec}.{goal.header.stamp.nanosec:09d}"
        self.sent_wall = time.monotonic()
        self.pub_goal.publish(goal)

    def _tick(self) -> None:
        if self.done or self.now() <= 1.0 or self.pub_goal.get_subscription_count() == 0:
            return
        if self.index < 0:
            self.index = 0
            self._state("exploring")
            self._send()
            return
        if self.dwell_until is not None:
            if self.now() >= self.dwell_until:
                self.dwell_until = None
                self.index += 1
                if self.index >= len(VIEWPOINTS):
                    self.done = True
                    self._state("done")
                    return
                self._state("returning" if self.index == len(VIEWPOINTS) - 1 else "exploring")
                self._send()
            return
        st = self.status
        if st.get("goal") == self.sent_stamp and st.get("state") in ("reached", "blocked", "aborted", "refused"):
            self.outcomes.append(f"{self.index}:{st.get('state')}:{st.get('message', '')}")
            self.dwell_until = self.now() + DWELL_S
        elif st.get("goal") != self.sent_stamp and time.monotonic() - self.sent_wall > 5.0:
            self._send()  # no status for our goal yet: the driver may have missed it

    def close(self) -> None:
        self._running = False
        self._thread.join(2)
        self.node.destroy_node()
        self.context.try_shutdown()


def last_objects(bag: Path) -> dict[str, tuple[float, float, float]]:
    """The bag's last /objects (perception's recognized set at the end of the live run)."""
    from rclpy.serialization import deserialize_message
    from subgoal_bag.reader import BagReader
    from subgoal_evaluation.messages import OBJECTS_NS, objects_record

    msg = None
    with BagReader(bag) as reader:
        for m in reader.messages(["/objects"]):
            msg = deserialize_message(m.data, MarkerArray)
    assert msg is not None, "no /objects in the bag"
    return dict(objects_record(msg, 0.0, OBJECTS_NS).poses)


def test_replay_into_a_fresh_perception_recognizes_the_same_objects(tmp_path: Path, launch: Any, probe: Any,
                                                                   ros_domain: int) -> None:
    out = tmp_path / "run"
    runner = Runner("--scenario", "field3", "--out", str(out), "--real-time-factor", "3", "--timeout-s", "400",
                    "--no-progress", "--external", "explorer", "executive")
    fake = FakeExplorer(runner.domain())
    try:
        runner.wait(600)
    finally:
        fake.close()
    assert fake.done, (fake.outcomes, runner.err[-5:])
    bag = out / "bag"
    live = last_objects(bag)
    assert len(live) >= 2, f"the live run recognized only {sorted(live)} (driver outcomes {fake.outcomes})"

    # replay the sensor topics into a new perception process on a fresh domain (no sim there)
    perception = launch("qr_perception", "perception", params={"use_sim_time": True})
    probe.subscribe("/objects", MarkerArray, LATCHED)
    probe.wait_for(lambda: probe.count("/objects") > 0, 60, "the fresh perception's first /objects")
    play = subprocess.run([str(BAG_CLI), "play", str(bag), "--topics", *REPLAYED, "--clock",
                           "--wait-for-subscribers", "60"],
                          env=node_env(ros_domain), capture_output=True, text=True, timeout=900, check=False)
    assert play.returncode == 0, play.stderr[-2000:]
    time.sleep(2.0)  # the last frames are processed
    from subgoal_evaluation.messages import OBJECTS_NS, objects_record

    replayed = dict(objects_record(probe.latest("/objects"), 0.0, OBJECTS_NS).poses)
    assert perception.alive(), perception.log()[-2000:]
    assert set(replayed) == set(live), (sorted(replayed), sorted(live))
    for oid, (x, y, th) in live.items():
        rx, ry, rth = replayed[oid]
        assert math.hypot(rx - x, ry - y) < 0.03, (oid, replayed[oid], live[oid])
        assert abs(math.remainder(rth - th, 2 * math.pi)) < math.radians(3.0), (oid, replayed[oid], live[oid])

    # and the analysis of the same bag knows when each was first recognized
    offline = analyse(bag)
    assert {e["id"] for e in offline["timeline"] if e["type"] == "recognized"} == set(live)
