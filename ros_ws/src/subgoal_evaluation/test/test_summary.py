"""subgoal_evaluation.summary: moving distance, per-object errors, the verdict, the timeline and snapshots (pure)."""
from __future__ import annotations

import math

import pytest
from run_records import GOALS, SCEN, STARTS, finished_run, square
from subgoal_common.geometry import wrap_angle
from subgoal_evaluation.summary import (
    AT_GOAL_ANGLE_DEG,
    AT_GOAL_POSITION_M,
    RETURN_TOLERANCE_M,
    JsonRecord,
    ObjectsRecord,
    OutlineRecord,
    PoseRecord,
    RunRecords,
    build_summary,
    discoveries,
    exploration_milestones,
    object_errors,
    path_length,
    pose_at,
    snapshot_at,
    timeline,
)


def test_path_length_orders_samples_and_ignores_repeated_stamps() -> None:
    path = square()
    assert path_length(path) == pytest.approx(4.0)
    shuffled = path[::2] + path[1::2]
    assert path_length(shuffled) == pytest.approx(4.0)
    repeated = [*path, PoseRecord(path[5].t, (9.0, 9.0, 0.0))]  # same stamp: the first one counts
    assert path_length(repeated) == pytest.approx(4.0)
    assert path_length([]) == 0.0
    assert path_length(path[:1]) == 0.0


def test_wrap_angle_and_pose_interpolation() -> None:
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-0.1) == pytest.approx(-0.1)
    poses = [PoseRecord(0.0, (0.0, 0.0, math.radians(170))), PoseRecord(1.0, (1.0, 2.0, math.radians(-170)))]
    x, y, th = pose_at(poses, 0.5) or (0, 0, 0)
    assert (x, y) == pytest.approx((0.5, 1.0))
    assert abs(math.degrees(th)) == pytest.approx(180.0)  # the short way round, not through 0
    assert pose_at(poses, -5.0) == poses[0].pose
    assert pose_at(poses, 5.0) == poses[1].pose
    assert pose_at([], 1.0) is None


def test_object_errors_thresholds_and_wrapping() -> None:
    goal = (1.0, 1.0, math.radians(179.0))
    final = {"A": (1.0 + AT_GOAL_POSITION_M - 1e-4, 1.0, math.radians(-178.0)),  # 3 deg the short way
             "B": (1.0 + AT_GOAL_POSITION_M + 1e-3, 1.0, goal[2]),
             "C": (1.0, 1.0, goal[2] + math.radians(AT_GOAL_ANGLE_DEG + 0.1))}
    errs = object_errors(final, {"A": goal, "B": goal, "C": goal, "D": goal})
    assert errs["A"]["at_goal"] and errs["A"]["angle_error_deg"] == pytest.approx(3.0, abs=1e-3)
    assert not errs["B"]["at_goal"] and errs["B"]["position_error_m"] > AT_GOAL_POSITION_M
    assert not errs["C"]["at_goal"] and errs["C"]["angle_error_deg"] == pytest.approx(AT_GOAL_ANGLE_DEG + 0.1)
    assert errs["D"] == {"final_pose": None, "goal": [1.0, 1.0, round(goal[2], 4)], "position_error_m": None,
                         "angle_error_deg": None, "at_goal": False}


def test_summary_of_a_successful_run() -> None:
    s = build_summary(finished_run(), SCEN, wall_time_s=12.345)
    assert s["success"], s["reason"]
    assert s["reason"].startswith("all 3 objects within 5 cm / 5 deg")
    assert s["moving_distance_m"] == pytest.approx(4.0)
    assert s["robot_start"] == [0.4, 0.4, 0.0] and s["robot_final"] == [0.4, 0.4, 0.0]
    assert s["coverage"] == 1.0 and s["wall_time_s"] == 12.35 and s["scenario"] == "field3"
    assert s["sim_time_s"] == pytest.approx(square()[-1].t)
    assert all(o["at_goal"] and o["position_error_m"] == 0.0 for o in s["objects"].values())
    kinds = [e["type"] for e in s["timeline"]]
    assert kinds == ["exploration_started", "discovered", "recognized", "task_started", "discovered", "recognized",
                     "interrupted", "selected", "task_done", "returning", "returned"]
    # executive events keep their own t and fields; perception's first sightings are added once
    assert s["timeline"][1] == {"t": 3.0, "type": "discovered", "id": "A", "pose": list(STARTS["A"]),
                                "recognized": ["A"]}
    assert s["timeline"][-1]["robot"] == [0.4, 0.4, 0.0]
    assert discoveries(s["timeline"]) == {"A": 3.0, "B": 6.0}


def test_the_start_is_the_scenarios_not_the_first_pose_received() -> None:
    """A watcher that subscribes late first hears the robot after it has moved: the run that came back
    to the scenario's start still succeeds, and one that stopped where it was first heard does not."""
    rec = finished_run()
    late = [r for r in rec.robot if r.t >= 5.0]
    assert late[0].pose != tuple(SCEN.robot_start)
    rec.robot[:] = late
    s = build_summary(rec, SCEN)
    assert s["success"], s["reason"]
    assert s["robot_start"] == [0.4, 0.4, 0.0]
    rec.robot.append(PoseRecord(rec.robot[-1].t + 1.0, late[0].pose))
    s = build_summary(rec, SCEN)
    assert not s["success"] and "from its start" in s["reason"], s["reason"]


@pytest.mark.parametrize(("change", "expect"), [
    ("object_off", "object B 0.100 m / 0.0 deg from its goal"),
    ("robot_away", f"robot 0.50 m from its start (tolerance {RETURN_TOLERANCE_M:g} m)"),
    ("no_ground_truth", "no ground truth of the objects (/sim/objects) was received"),
    ("no_robot", "no robot pose was received"),
    ("missing_object", "object C not in the final object poses"),
])
def test_failure_reasons(change: str, expect: str) -> None:
    rec = finished_run()
    if change == "object_off":
        b = GOALS["B"]
        rec.sim_objects.append(ObjectsRecord(99.0, {**GOALS, "B": (b[0] + 0.1, b[1], b[2])}))
    elif change == "robot_away":
        rec.robot.append(PoseRecord(99.0, (0.9, 0.4, 0.0)))
    elif change == "no_ground_truth":
        rec.sim_objects.clear()
        rec.recognized.append(ObjectsRecord(99.0, dict(GOALS)))
    elif change == "no_robot":
        rec.robot.clear()
    else:
        rec.sim_objects.append(ObjectsRecord(99.0, {k: v for k, v in GOALS.items() if k != "C"}))
    s = build_summary(rec, SCEN)
    assert not s["success"]
    assert expect in s["reason"]
    if change == "no_ground_truth":
        assert s["objects_source"] == "recognized" and all(o["at_goal"] for o in s["objects"].values())


def test_interrupted_or_stopped_runs_say_so_first() -> None:
    s = build_summary(finished_run(), SCEN, interrupted=True, stopped_by="interrupted by SIGINT")
    assert not s["success"] and s["interrupted"]
    assert s["reason"].startswith("interrupted (interrupted by SIGINT)")
    rec = finished_run()
    rec.robot.append(PoseRecord(99.0, (2.0, 2.0, 0.0)))
    s = build_summary(rec, SCEN, stopped_by="timeout after 300 s wall")
    assert s["reason"].startswith("timeout after 300 s wall; robot ")
    assert build_summary(rec, SCEN, stopped_by="finished")["reason"].startswith("robot ")
    # the ground truth is right, but the run did not end as a finished one
    s = build_summary(finished_run(), SCEN, stopped_by="sim exited with code -9")
    assert not s["success"] and s["reason"] == "sim exited with code -9"
    assert build_summary(finished_run(), SCEN, stopped_by="finished")["success"]
    rec = finished_run()
    rec.exploration.append(JsonRecord(99.0, {"state": "approaching", "coverage": 1.0}))
    assert build_summary(rec, SCEN)["reason"] == "the explorer did not finish (last state approaching)"
    rec.exploration.append(JsonRecord(99.5, {"state": "done", "coverage": 1.0}))
    rec.executive.append(JsonRecord(99.5, {"state": "busy"}))
    assert build_summary(rec, SCEN)["reason"] == "the executive did not finish (last state busy)"
    rec.executive.append(JsonRecord(99.6, {"state": "idle", "recognized": ["A"]}))  # may retry
    assert build_summary(rec, SCEN)["reason"] == "the executive did not finish (last state idle)"
    rec.executive.append(JsonRecord(99.7, {"state": "done", "recognized": ["A"]}))
    assert build_summary(rec, SCEN)["success"]


def test_exploration_milestones_are_transitions() -> None:
    states = [JsonRecord(t, {"state": s, "coverage": c}) for t, s, c in [
        (0.0, "waiting", 0.0), (1.0, "exploring", 0.0), (2.0, "exploring", 0.2), (3.0, "waiting", 0.2),
        (4.0, "exploring", 0.3), (5.0, "returning", 1.0), (5.5, "waiting", 1.0), (6.0, "returning", 1.0),
        (7.0, "done", 1.0), (8.0, "approaching", 1.0), (9.0, "done", 1.0)]]
    out = exploration_milestones(states)
    assert [(e["t"], e["type"]) for e in out] == [(1.0, "exploration_started"), (5.0, "returning"), (7.0, "returned"),
                                                  (9.0, "returned")]
    # a state with its own "t" is placed there, not at its receive time
    stamped = [JsonRecord(3.0, {"state": "exploring", "t": 2.5}), JsonRecord(4.0, {"state": "done", "t": 3.75})]
    assert [(e["t"], e["type"]) for e in exploration_milestones(stamped)] == [(2.5, "exploration_started"),
                                                                              (3.75, "returned")]
    # a missed short state does not change the milestones (the first non-waiting state starts it)
    assert [e["type"] for e in exploration_milestones([states[0], *states[2:]])] == [e["type"] for e in out]
    assert "robot" not in out[-1]  # no poses known


def test_exploration_milestones_come_from_the_explorers_events_when_there_are_any() -> None:
    # the state list missed the first states (a slow subscriber of the depth-1 latched topic);
    # the events, with their own t, are what counts; other types are not milestones
    states = [JsonRecord(50.0, {"state": "exploring", "t": 49.0}), JsonRecord(80.0, {"state": "done", "t": 79.0})]
    events = [JsonRecord(t_recv, data) for t_recv, data in [
        (12.0, {"t": 10.0, "type": "exploration_started", "coverage": 0.13}),
        (70.0, {"t": 60.5, "type": "returning", "coverage": 1.0}),
        (71.0, {"t": 61.0, "type": "something_else"}),
        (80.0, {"t": 79.0, "type": "returned", "coverage": 1.0})]]
    robot = [PoseRecord(78.0, (0.4, 0.41, 0.0)), PoseRecord(79.5, (0.4, 0.4, 0.0))]
    out = exploration_milestones(states, robot, events)
    assert [(e["t"], e["type"], e["coverage"]) for e in out] == [
        (10.0, "exploration_started", 0.13), (60.5, "returning", 1.0), (79.0, "returned", 1.0)]
    assert out[-1]["robot"] == pytest.approx([0.4, 0.41 - 0.01 / 1.5, 0.0], abs=1e-4)  # ground truth at t = 79.0
    assert "robot" not in out[0]
    # without events: from the states, as before
    assert [(e["t"], e["type"]) for e in exploration_milestones(states, robot)] == [(49.0, "exploration_started"),
                                                                                   (79.0, "returned")]


def test_timeline_sorts_by_time_and_skips_untyped_events() -> None:
    rec = RunRecords(events=[JsonRecord(5.0, {"t": 4.0, "type": "finished", "all_at_goal": True}),
                             JsonRecord(1.0, {"type": "selected"}),  # no t: its receive time
                             JsonRecord(2.0, {"t": 2.0, "no": "type"}),
                             JsonRecord(3.0, {"t": float("nan"), "type": "task_done"})])
    assert [(e["t"], e["type"]) for e in timeline(rec)] == [(1.0, "selected"), (3.0, "task_done"), (4.0, "finished")]


def test_snapshot_prefers_ground_truth_and_markers() -> None:
    rec = finished_run()
    sizes = {o.id: o.size for o in SCEN.objects}
    snap = snapshot_at(rec, 5.0, sizes)
    assert snap.objects_source == "ground truth" and snap.objects == STARTS
    assert set(snap.recognized) == {"A"}
    assert snap.robot == pytest.approx(pose_at(rec.robot, 5.0))
    assert len(snap.path) == sum(1 for p in rec.robot if p.t <= 5.0)
    # no markers: the running task's target (A to its goal) is the intermediate goal
    assert snap.intermediate_source == "events"
    label, pts = snap.intermediate[0]
    assert label == "A (goal)" and len(pts) == 4
    cx = sum(p[0] for p in pts) / 4
    assert cx == pytest.approx(GOALS["A"][0])
    assert snap.exploration is not None and snap.exploration["state"] == "approaching"
    assert snap.selection is None
    assert snapshot_at(rec, 7.0, sizes).selection == rec.events[4].data
    # after the interruption no task runs
    assert snapshot_at(rec, 7.0, sizes).intermediate == ()
    # markers, when there are any, win
    square_outline = (("B", ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))),)
    rec.intermediate.append(OutlineRecord(4.0, square_outline))
    snap = snapshot_at(rec, 5.0, sizes)
    assert snap.intermediate == square_outline and snap.intermediate_source == "markers"
    # before anything was received
    empty = snapshot_at(RunRecords(), 1.0, sizes)
    assert empty.robot is None and empty.objects == {} and empty.objects_source is None
