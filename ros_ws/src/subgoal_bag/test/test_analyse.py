"""`subgoal-bag analyse` in-process: a synthetic bag of a run gives the summary of the same records,
pictures, and one error line + exit 2 for bad input."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from run_records import cube, finished_run, pose_msg
from std_msgs.msg import String
from subgoal_bag.analyse import parse_at
from subgoal_bag.cli import main
from subgoal_bag.errors import BagError
from subgoal_bag.qos import qos_from_rclpy
from subgoal_bag.writer import BagWriter
from subgoal_common.scenario import load_scenario
from subgoal_evaluation.summary import build_summary
from visualization_msgs.msg import MarkerArray

SCEN = load_scenario("field3")
LATCHED = qos_from_rclpy(QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
RELIABLE = qos_from_rclpy(QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
NS = 1_000_000_000


def write_run_bag(path: Path, sim_stamps: bool = True, run_info: bool = True) -> Any:
    """The records of `finished_run()` as the messages a recorder would have stored."""
    rec = finished_run()
    w = BagWriter(path, custom_data={"timestamps": "receive time, ROS time from /clock" if sim_stamps
                                     else "receive time, system clock"})
    conns = {
        "/sim/robot_pose": w.add_topic("/sim/robot_pose", "geometry_msgs/msg/PoseStamped", [RELIABLE]),
        "/sim/objects": w.add_topic("/sim/objects", "visualization_msgs/msg/MarkerArray", [LATCHED]),
        "/objects": w.add_topic("/objects", "visualization_msgs/msg/MarkerArray", [LATCHED]),
        "/executive/events": w.add_topic("/executive/events", "std_msgs/msg/String", [RELIABLE]),
        "/exploration/state": w.add_topic("/exploration/state", "std_msgs/msg/String", [LATCHED]),
        "/demo/run": w.add_topic("/demo/run", "std_msgs/msg/String", [LATCHED]),
        "/clock": w.add_topic("/clock", "rosgraph_msgs/msg/Clock", [RELIABLE]),
    }
    offset = 0 if sim_stamps else 1_700_000_000 * NS  # system stamps: wall clock, sim time via /clock
    items: list[tuple[float, str, Any]] = []
    for p in rec.robot:
        items.append((p.t, "/sim/robot_pose", pose_msg(p.t, *p.pose)))
    for o in rec.sim_objects:
        items.append((o.t, "/sim/objects", MarkerArray(markers=[
            cube("sim_objects", k, oid, *pose, t=o.t) for k, (oid, pose) in enumerate(o.poses.items())])))
    for o in rec.recognized:
        items.append((o.t, "/objects", MarkerArray(markers=[
            cube("objects", k, oid, *pose, t=0) for k, (oid, pose) in enumerate(o.poses.items())])))
    for e in rec.events:
        items.append((e.t, "/executive/events", String(data=json.dumps(e.data))))
    for s in rec.exploration:
        items.append((s.t, "/exploration/state", String(data=json.dumps(s.data))))
    if run_info:
        items.append((0.0, "/demo/run", String(data=json.dumps({"scenario": SCEN.to_dict()}))))
    for k in range(0, 200):
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(k * 100_000_000, NS)
        items.append((k * 0.1, "/clock", c))
    for t, topic, msg in sorted(items, key=lambda i: i[0]):
        w.write(conns[topic], offset + round(t * NS), serialize_message(msg))
    w.close()
    return rec


@pytest.mark.parametrize("sim_stamps", [True, False])
def test_analysis_equals_the_summary_of_the_same_records(tmp_path: Path, sim_stamps: bool,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_run_bag(tmp_path / "bag", sim_stamps=sim_stamps)
    assert main(["analyse", str(tmp_path / "bag"), "--at", "5", "--at", "@9.5"]) == 0
    out = tmp_path / "analysis"
    got = json.loads((out / "summary.json").read_text())
    want = build_summary(rec, SCEN)
    for key in ("success", "reason", "objects", "moving_distance_m", "robot_start", "robot_final", "coverage",
                "scenario"):
        assert got[key] == want[key], key
    assert [(e["type"], e.get("id")) for e in got["timeline"]] == [(e["type"], e.get("id")) for e in want["timeline"]]
    for a, b in zip(got["timeline"], want["timeline"], strict=True):
        assert a["t"] == pytest.approx(b["t"], abs=0.101)  # system stamps: the /clock at 10 Hz in between
    assert got["wall_time_s"] is None and got["analysed_from_bag"]
    assert ("bag_timestamps" in got) != sim_stamps
    assert {p.name for p in out.iterdir()} == {"summary.json", "trajectory.png", "snapshot_5.0.png",
                                               "snapshot_9.5.png"}
    printed = capsys.readouterr().out
    assert "field3, success" in printed and "moving distance 4.0 m" in printed


def test_scenario_from_builtins_or_the_option(tmp_path: Path) -> None:
    write_run_bag(tmp_path / "bag", run_info=False)  # no /demo/run: field3 matched by its start poses
    assert main(["analyse", str(tmp_path / "bag"), "-o", str(tmp_path / "a")]) == 0
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["scenario"] == "field3"
    assert main(["analyse", str(tmp_path / "bag"), "-o", str(tmp_path / "b"), "--scenario", "paper3"]) == 2


def test_parse_at() -> None:
    assert parse_at("12.5") == (12.5, False)
    assert parse_at("@12.5") == (12.5, True)
    assert parse_at("3s") == (3.0, False)
    for bad in ("x", "-1", "nan", "@", ""):
        with pytest.raises(BagError):
            parse_at(bad)


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("subgoal-bag: error: ")
    return err[0]


def test_bad_input_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyse", str(tmp_path / "nothing")]) == 2
    assert "no such bag" in one_error_line(capsys)
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap at all")
    assert main(["analyse", str(tmp_path / "junk.mcap")]) == 2
    assert "junk.mcap" in one_error_line(capsys)
    w = BagWriter(tmp_path / "chatter")
    c = w.add_topic("/chatter", "std_msgs/msg/String", [RELIABLE])
    w.write(c, NS, serialize_message(String(data="hi")))
    w.close()
    assert main(["analyse", str(tmp_path / "chatter")]) == 2
    assert "not a bag of an experiment run" in one_error_line(capsys)
    write_run_bag(tmp_path / "bag")
    assert main(["analyse", str(tmp_path / "bag"), "--at", "1000"]) == 2
    assert "--at 1000: outside the bag" in one_error_line(capsys)
    assert main(["analyse", str(tmp_path / "bag"), "--at", "soon"]) == 2
    assert "not a time" in one_error_line(capsys)
    assert main(["analyse", str(tmp_path / "bag"), "--scenario", "nope"]) == 2
    assert "--scenario" in one_error_line(capsys)
