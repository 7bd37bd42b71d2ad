"""subgoal_evaluation.messages (ROS messages -> records) and subgoal_evaluation.plotting (the PNGs)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from geometry_msgs.msg import Point
from run_records import cube, pose_msg
from std_msgs.msg import String
from subgoal_common.scenario import load_scenario
from subgoal_evaluation.messages import (
    WATCHED,
    add_message,
    json_record,
    objects_record,
    outline_record,
    pose_record,
)
from subgoal_evaluation.plotting import plot_snapshot, plot_trajectory
from subgoal_evaluation.summary import RunRecords, build_summary, snapshot_at
from visualization_msgs.msg import Marker, MarkerArray

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_pose_record_uses_the_stamp_or_the_receive_time() -> None:
    r = pose_record(pose_msg(12.5, 1.0, 2.0, math.radians(-120)), received=99.0)
    assert r.t == pytest.approx(12.5)
    assert r.pose == pytest.approx((1.0, 2.0, math.radians(-120)))
    assert pose_record(pose_msg(0.0, 1.0, 2.0, 0.0), received=99.0).t == 99.0


def test_objects_record_reads_cubes_of_one_namespace() -> None:
    arr = MarkerArray()
    info = Marker()
    info.ns, info.id, info.type, info.text = "objects_info", 0, Marker.TEXT_VIEW_FACING, json.dumps({"id": "A"})
    arr.markers = [cube("objects", 0, "A", 1.0, 2.0, 0.5, t=7), info, cube("sim_objects", 1, "B", 3.0, 1.0, 0.0),
                   cube("objects", 2, "C", 0.5, 0.5, -1.0, t=8)]
    rec = objects_record(arr, received=9.0, ns="objects")
    assert set(rec.poses) == {"A", "C"} and rec.t == 8.0
    assert rec.poses["A"] == pytest.approx((1.0, 2.0, 0.5)) and rec.sizes["C"] == pytest.approx((0.4, 0.3))
    assert objects_record(MarkerArray(), received=9.0, ns="objects").t == 9.0  # empty: receive time


def test_outline_record_cubes_strips_and_deleteall() -> None:
    strip = Marker()
    strip.ns, strip.id, strip.type = "intermediate_goal", 1, Marker.LINE_STRIP  # no text, as the executive's
    strip.pose.orientation.w = 1.0
    strip.points = [Point(x=0.0, y=0.0), Point(x=1.0, y=0.0), Point(x=1.0, y=1.0)]
    clear = Marker()
    clear.action = Marker.DELETEALL
    other = cube("series", 3, "C", 0.0, 0.0, 0.0)
    arr = MarkerArray(markers=[cube("intermediate_goal", 0, "X", 9.0, 9.0, 0.0), clear,
                               cube("intermediate_goal", 0, "A", 1.0, 1.0, math.pi / 2), strip, other])
    rec = outline_record(arr, received=3.0)
    assert [label for label, _ in rec.outlines] == ["A", ""]
    a = rec.outlines[0][1]
    xs, ys = [p[0] for p in a], [p[1] for p in a]
    assert (max(xs) - min(xs), max(ys) - min(ys)) == pytest.approx((0.3, 0.4))  # turned by 90 deg
    assert rec.outlines[1][1] == ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0))


def test_json_records_and_add_message() -> None:
    assert json_record(String(data='{"state": "idle"}'), 1.0).data == {"state": "idle"}  # type: ignore[union-attr]
    assert json_record(String(data="not json"), 1.0) is None
    assert json_record(String(data="[1, 2]"), 1.0) is None
    rec = RunRecords()
    assert add_message(rec, "events", String(data='{"t": 1.5, "type": "finished"}'), 2.0)
    assert not add_message(rec, "executive", String(data="{"), 2.0)
    assert add_message(rec, "robot", pose_msg(1.0, 0.1, 0.2, 0.0), 1.0)
    assert len(rec.events) == 1 and not rec.executive and len(rec.robot) == 1
    assert {w.field for w in WATCHED} == {"robot", "localized", "sim_objects", "recognized", "events", "executive",
                                          "exploration", "exploration_events", "intermediate", "odometer"}


def test_the_odometer_gives_the_moving_distance_whatever_poses_were_missed() -> None:
    """The run's distance is the simulator's odometer when present (a subscriber that missed pose
    samples would measure chords), else the polyline through the poses."""
    from std_msgs.msg import Float64
    from subgoal_evaluation.summary import moving_distance

    rec = RunRecords()
    for t, (x, y) in enumerate([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]):  # a sample at (1, 0) is kept...
        assert add_message(rec, "robot", pose_msg(float(t + 1), x, y, 0.0), float(t + 1))
    assert moving_distance(rec) == pytest.approx(2.0)
    del rec.robot[1]  # ... or missed: the chord
    assert moving_distance(rec) == pytest.approx(math.sqrt(2.0))
    assert add_message(rec, "odometer", Float64(data=1.5), 2.0)
    assert add_message(rec, "odometer", Float64(data=2.0), 3.0)
    assert not add_message(rec, "odometer", Float64(data=float("nan")), 3.5)
    assert moving_distance(rec) == pytest.approx(2.0)


def test_pictures_are_written(tmp_path: Path) -> None:
    from run_records import finished_run

    scen = load_scenario("field3")
    rec = finished_run()
    summary = build_summary(rec, scen)
    plot_trajectory(scen, rec, summary, tmp_path / "trajectory.png")
    plot_snapshot(scen, snapshot_at(rec, 5.0, {o.id: o.size for o in scen.objects}), tmp_path / "snap.png")
    plot_trajectory(scen, RunRecords(), build_summary(RunRecords(), scen), tmp_path / "empty.png")
    for name in ("trajectory.png", "snap.png", "empty.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 5000
