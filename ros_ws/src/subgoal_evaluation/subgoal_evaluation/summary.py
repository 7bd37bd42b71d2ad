"""Evaluate a run from its recorded messages, without ROS: `summary.json` and the state at a time.

The live runner (`subgoal-demo`) and the bag analysis (`subgoal-bag analyse`) both turn what
they received into a `RunRecords` (lists of plain records, see `subgoal_evaluation.messages`) and call
`build_summary` / `snapshot_at` here, so a run and its bag are evaluated by one implementation.

Times are seconds of simulated time. A record's `t` is the message's header stamp where it has
one (poses, markers) and its receive time (on the sim clock) otherwise; executive events carry
their own `t`, which is used. Success is judged on ground truth (`/sim/robot_pose`,
`/sim/objects`): every object of the scenario within `AT_GOAL_POSITION_M` and
`AT_GOAL_ANGLE_DEG` of its goal, and the robot within `RETURN_TOLERANCE_M` of where it started (the
scenario's `robot.start`, where the simulator puts it);
and the run must have ended as a finished one (the explorer `done`, the executive `done`; not
stopped by a timeout, a dead node or a signal).
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, TypeVar

from subgoal_common.geometry import rect_corners, wrap_angle
from subgoal_common.protocol import Milestone, MilestoneTracker
from subgoal_common.scenario import Scenario

AT_GOAL_POSITION_M = 0.05
AT_GOAL_ANGLE_DEG = 5.0
RETURN_TOLERANCE_M = 0.15
EXECUTIVE_EVENT_TYPES = ("discovered", "selected", "task_started", "task_done", "interrupted", "finished")

Pose = tuple[float, float, float]
Point = tuple[float, float]
Outline = tuple[str, tuple[Point, ...]]
"""A labelled closed polygon (map frame), e.g. one object of the current intermediate goal."""


@dataclass(frozen=True)
class PoseRecord:
    """A robot pose (map frame) at time t."""

    t: float
    pose: Pose


@dataclass(frozen=True)
class ObjectsRecord:
    """Every object's pose at time t (one MarkerArray of /sim/objects or /objects)."""

    t: float
    poses: Mapping[str, Pose]
    sizes: Mapping[str, Point] = field(default_factory=dict)


@dataclass(frozen=True)
class JsonRecord:
    """One JSON message (/executive/state, /executive/events, /exploration/state,
    /exploration/events) received at t."""

    t: float
    data: Mapping[str, Any]


@dataclass(frozen=True)
class OutlineRecord:
    """The executive's current intermediate goal as drawn on /executive/markers at t."""

    t: float
    outlines: tuple[Outline, ...]


@dataclass(frozen=True)
class DistanceRecord:
    """The simulator's odometer (/sim/odometer): metres the base had travelled at t."""

    t: float
    metres: float


@dataclass
class RunRecords:
    """Everything the evaluation reads, one list per topic."""

    robot: list[PoseRecord] = field(default_factory=list)  # /sim/robot_pose (ground truth)
    localized: list[PoseRecord] = field(default_factory=list)  # /robot_pose (driver)
    sim_objects: list[ObjectsRecord] = field(default_factory=list)  # /sim/objects (ground truth)
    recognized: list[ObjectsRecord] = field(default_factory=list)  # /objects (perception)
    events: list[JsonRecord] = field(default_factory=list)  # /executive/events
    executive: list[JsonRecord] = field(default_factory=list)  # /executive/state
    exploration: list[JsonRecord] = field(default_factory=list)  # /exploration/state
    exploration_events: list[JsonRecord] = field(default_factory=list)  # /exploration/events
    intermediate: list[OutlineRecord] = field(default_factory=list)  # /executive/markers
    odometer: list[DistanceRecord] = field(default_factory=list)  # /sim/odometer (ground truth)

    def sorted(self) -> RunRecords:
        """A copy with every list in time order (stable: equal times keep their arrival order)."""
        key: Callable[[Any], float] = lambda r: r.t  # noqa: E731
        return replace(self, **{name: sorted(getattr(self, name), key=key) for name in _LISTS})

    def end_time(self) -> float | None:
        """The latest time of any record, or None when there is none."""
        times = [getattr(self, name)[-1].t for name in _LISTS if getattr(self, name)]
        times += [event_time(e) for e in (*self.events, *self.exploration_events)]
        return max(times) if times else None


_LISTS = ("robot", "localized", "sim_objects", "recognized", "events", "executive", "exploration",
          "exploration_events", "intermediate", "odometer")
_R = TypeVar("_R", PoseRecord, ObjectsRecord, JsonRecord, OutlineRecord, DistanceRecord)


# -- small pieces ----------------------------------------------------------------------------------


def path_length(poses: Sequence[PoseRecord]) -> float:
    """Length (m) of the polyline through the poses in time order (samples of one time kept once)."""
    ordered = sorted(poses, key=lambda p: p.t)
    total = 0.0
    prev: PoseRecord | None = None
    for p in ordered:
        if prev is not None and p.t != prev.t:
            total += math.hypot(p.pose[0] - prev.pose[0], p.pose[1] - prev.pose[1])
        if prev is None or p.t != prev.t:
            prev = p
    return total


def moving_distance(rec: RunRecords) -> float:
    """The run's moving distance: the simulator's odometer (exact, summed every physics step, so a
    subscriber that missed samples gets the same number), else the polyline through the robot poses
    (ground truth, else localized; a missed sample makes a chord)."""
    if rec.odometer:
        return max(r.metres for r in rec.odometer)
    return path_length(rec.robot or rec.localized)


def event_time(rec: JsonRecord) -> float:
    """A JSON message's own `t` (sim s) if it has a valid one (executive events do), else its
    receive time."""
    t = rec.data.get("t")
    if isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t):
        return float(t)
    return rec.t


def latest(records: Sequence[_R], t: float) -> _R | None:
    """The last record at or before t (records in time order)."""
    k = bisect.bisect_right([r.t for r in records], t)
    return records[k - 1] if k else None


def pose_at(poses: Sequence[PoseRecord], t: float) -> Pose | None:
    """The pose at t, interpolated between the samples around it (held beyond the ends)."""
    if not poses:
        return None
    times = [p.t for p in poses]
    k = bisect.bisect_left(times, t)
    if k == 0:
        return poses[0].pose
    if k >= len(poses):
        return poses[-1].pose
    a, b = poses[k - 1], poses[k]
    if b.t <= a.t:
        return b.pose
    s = (t - a.t) / (b.t - a.t)
    th = a.pose[2] + s * wrap_angle(b.pose[2] - a.pose[2])
    return (a.pose[0] + s * (b.pose[0] - a.pose[0]), a.pose[1] + s * (b.pose[1] - a.pose[1]), wrap_angle(th))


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


def _pose_list(p: Sequence[float] | None) -> list[float] | None:
    return None if p is None else [_r(p[0]), _r(p[1]), _r(p[2])]


def object_errors(final: Mapping[str, Pose], goals: Mapping[str, Pose]) -> dict[str, dict[str, Any]]:
    """Per goal object: final pose, goal, position error (m), angle error (deg), at_goal."""
    out: dict[str, dict[str, Any]] = {}
    for oid, goal in goals.items():
        pose = final.get(oid)
        if pose is None:
            out[oid] = {"final_pose": None, "goal": _pose_list(goal), "position_error_m": None,
                        "angle_error_deg": None, "at_goal": False}
            continue
        dist = math.hypot(pose[0] - goal[0], pose[1] - goal[1])
        ang = abs(math.degrees(wrap_angle(pose[2] - goal[2])))
        out[oid] = {
            "final_pose": _pose_list(pose),
            "goal": _pose_list(goal),
            "position_error_m": _r(dist),
            "angle_error_deg": _r(ang, 3),
            "at_goal": dist <= AT_GOAL_POSITION_M and ang <= AT_GOAL_ANGLE_DEG,
        }
    return out


# -- the timeline ----------------------------------------------------------------------------------


def _state_of(rec: JsonRecord) -> str | None:
    s = rec.data.get("state")
    return s if isinstance(s, str) else None


def _coverage(rec: JsonRecord) -> float | None:
    c = rec.data.get("coverage")
    return _r(c) if isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c) else None


def exploration_milestones(states: Sequence[JsonRecord], robot: Sequence[PoseRecord] = (),
                           events: Sequence[JsonRecord] = ()) -> list[dict[str, Any]]:
    """Timeline entries of the explorer's milestones (`subgoal_common.protocol.Milestone`):
    `exploration_started`, `returning` (the tour is done), `returned` (field covered and back at
    the start; with the ground-truth robot pose when known).

    From /exploration/events when there are any (each with its own `t`: a run and its bag give the
    same entries); else, for a bag of an older explorer, by the same rules from the
    /exploration/state changes (records in time order), where a slow subscriber of that depth-1
    latched topic may have skipped a state.
    """
    out: list[dict[str, Any]] = []
    kinds = {m.value for m in Milestone}
    if events:
        for rec in events:
            kind = rec.data.get("type")
            if kind in kinds:
                out.append({"t": _r(event_time(rec), 3), "type": kind, "coverage": _coverage(rec)})
    else:
        tracker = MilestoneTracker()
        for rec in states:
            state = _state_of(rec)
            if state is not None:
                out += [{"t": _r(event_time(rec), 3), "type": m.value, "coverage": _coverage(rec)}
                        for m in tracker.update(state)]
    for entry in out:
        pose = pose_at(robot, entry["t"]) if entry["type"] == Milestone.RETURNED.value else None
        if pose is not None:
            entry["robot"] = _pose_list(pose)
    return out


def first_recognitions(recognized: Sequence[ObjectsRecord]) -> list[dict[str, Any]]:
    """`recognized` timeline entries: the first /objects message naming each object."""
    out: list[dict[str, Any]] = []
    seen: set[str] = set()
    for rec in recognized:
        for oid, pose in sorted(rec.poses.items()):
            if oid not in seen:
                seen.add(oid)
                out.append({"t": _r(rec.t, 3), "type": "recognized", "id": oid, "pose": _pose_list(pose)})
    return out


def timeline(records: RunRecords) -> list[dict[str, Any]]:
    """Every executive event (as published, `t` its own), perception's first recognition of each
    object and the exploration milestones, in time order."""
    rec = records.sorted()
    items: list[dict[str, Any]] = []
    for e in rec.events:
        if not isinstance(e.data.get("type"), str):
            continue
        entry = dict(e.data)
        entry["t"] = _r(event_time(e), 3)
        items.append(entry)
    items += first_recognitions(rec.recognized)
    items += exploration_milestones(rec.exploration, rec.robot, rec.exploration_events)
    items.sort(key=lambda d: d["t"])
    return items


# -- the summary -----------------------------------------------------------------------------------


def final_objects(records: RunRecords) -> tuple[dict[str, Pose], str | None]:
    """The objects' last poses and where they come from ("ground truth" or "recognized")."""
    rec = records.sorted()
    if rec.sim_objects:
        return dict(rec.sim_objects[-1].poses), "ground truth"
    if rec.recognized:
        return dict(rec.recognized[-1].poses), "recognized"
    return {}, None


def executive_finished(state: Mapping[str, Any] | None) -> bool:
    """An /executive/state that says the executive has nothing left to do: `done` (the contract),
    `idle` with `"all_at_goal": true` (what the executive also publishes), or `idle` with nothing
    recognized; no executive at all counts as finished too. An `idle` executive with objects not
    all at their goals may still act (a retry after a failure): not finished."""
    if state is None:
        return True
    if state.get("state") == "done":
        return True
    return state.get("state") == "idle" and (state.get("all_at_goal") is True or not state.get("recognized"))


def unfinished(records: RunRecords) -> str | None:
    """Why the recorded run did not end as a finished run does (the explorer `done`, the executive
    finished: `executive_finished`), or None. A run without any
    /exploration/state is not judged on this."""
    rec = records.sorted()
    if not rec.exploration:
        return None
    xp = _state_of(rec.exploration[-1])
    ex = _state_of(rec.executive[-1]) if rec.executive else None
    if xp != "done":
        return f"the explorer did not finish (last state {xp})"
    if rec.executive and not executive_finished(rec.executive[-1].data):
        return f"the executive did not finish (last state {ex})"
    return None


def verdict(objects: Mapping[str, Mapping[str, Any]], robot_start: Pose | None, robot_final: Pose | None,
            ground_truth: bool, interrupted: bool = False, stopped_by: str | None = None,
            not_finished: str | None = None) -> tuple[bool, str]:
    """(success, one-line reason) from the per-object errors, the robot's return and how the run
    ended: `stopped_by` other than "finished" (a timeout, a dead node) or `not_finished` fail it."""
    problems: list[str] = []
    if interrupted:
        problems.append(f"interrupted ({stopped_by or 'signal'})")
    elif stopped_by not in (None, "finished"):
        problems.append(str(stopped_by))
    elif not_finished:
        problems.append(not_finished)
    if not ground_truth:
        problems.append("no ground truth of the objects (/sim/objects) was received")
    for oid, o in objects.items():
        if o["final_pose"] is None:
            problems.append(f"object {oid} not in the final object poses")
        elif not o["at_goal"]:
            problems.append(f"object {oid} {o['position_error_m']:.3f} m / {o['angle_error_deg']:.1f} deg "
                            f"from its goal")
    back = None
    if robot_final is None or robot_start is None:
        problems.append("no robot pose was received")
    else:
        back = math.hypot(robot_final[0] - robot_start[0], robot_final[1] - robot_start[1])
        if back > RETURN_TOLERANCE_M:
            problems.append(f"robot {back:.2f} m from its start (tolerance {RETURN_TOLERANCE_M:g} m)")
    if problems:
        return False, "; ".join(problems)
    return True, (f"all {len(objects)} objects within {AT_GOAL_POSITION_M * 100:g} cm / {AT_GOAL_ANGLE_DEG:g} deg "
                  f"of their goals, robot back at its start ({back:.2f} m)")


def build_summary(records: RunRecords, scen: Scenario, wall_time_s: float | None = None,
                  interrupted: bool = False, stopped_by: str | None = None) -> dict[str, Any]:
    """The `summary.json` mapping of a run (see the module docstring for the success rule)."""
    rec = records.sorted()
    robot = rec.robot or rec.localized
    # the start is the scenario's, where the simulator puts the robot: the first pose a watcher
    # receives may come after the robot has moved (a late subscription on a loaded machine made
    # a run that returned to within 3 mm of its start read "robot 0.22 m from its start")
    sx, sy, sth = scen.robot_start
    start: Pose | None = (float(sx), float(sy), float(sth)) if robot else None
    final = robot[-1].pose if robot else None
    poses, source = final_objects(rec)
    objects = object_errors(poses, {o.id: o.goal for o in scen.objects})
    success, reason = verdict(objects, start, final, source == "ground truth", interrupted, stopped_by,
                              unfinished(rec))
    coverage = next((c for c in (_coverage(r) for r in reversed(rec.exploration)) if c is not None), None)
    end = rec.end_time()
    return {
        "scenario": scen.name,
        "success": success,
        "reason": reason,
        "interrupted": interrupted,
        "stopped_by": stopped_by,
        "objects": objects,
        "objects_source": source,
        "moving_distance_m": _r(moving_distance(rec), 3),
        "distance_source": ("odometer" if rec.odometer else "ground-truth poses" if rec.robot
                            else "localized poses" if rec.localized else None),
        "pose_source": "ground truth" if rec.robot else ("localized" if rec.localized else None),
        "sim_time_s": None if end is None else _r(end, 3),
        "wall_time_s": None if wall_time_s is None else _r(wall_time_s, 2),
        "timeline": timeline(rec),
        "robot_start": _pose_list(start),
        "robot_final": _pose_list(final),
        "coverage": coverage,
        "counts": {name: len(getattr(rec, name)) for name in _LISTS},
    }


def discoveries(summary_timeline: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Object id -> time it was discovered: the executive's `discovered` event, else perception's
    first recognition."""
    out: dict[str, float] = {}
    for kind in ("discovered", "recognized"):
        for e in summary_timeline:
            oid = e.get("id")
            if e.get("type") == kind and isinstance(oid, str) and oid not in out:
                out[oid] = float(e["t"])
    return out


# -- the state at one time -------------------------------------------------------------------------


@dataclass(frozen=True)
class Snapshot:
    """What the field looked like at time t (for one panel like the paper's Fig. 8)."""

    t: float
    robot: Pose | None
    path: tuple[Pose, ...]
    objects: Mapping[str, Pose]
    objects_source: str | None
    recognized: Mapping[str, Pose]
    intermediate: tuple[Outline, ...]
    intermediate_source: str | None
    executive: Mapping[str, Any] | None
    exploration: Mapping[str, Any] | None
    selection: Mapping[str, Any] | None = None
    """The last `selected` event at or before t."""


def _outline(oid: str, pose: Sequence[float], size: Point) -> Outline:
    corners = rect_corners((float(pose[0]), float(pose[1]), float(pose[2])), size)
    return (oid, tuple((float(x), float(y)) for x, y in corners))


def _task_goal(events: Sequence[JsonRecord], t: float, sizes: Mapping[str, Point]) -> tuple[Outline, ...]:
    """The target of the last task started at or before t (and not done by then), as an outline."""
    current: Mapping[str, Any] | None = None
    for e in events:
        if event_time(e) > t:
            break
        kind = e.data.get("type")
        if kind == "task_started":
            current = e.data
        elif kind in ("task_done", "interrupted", "finished"):
            current = None
    if current is None:
        return ()
    oid, to = current.get("id"), current.get("to")
    if not isinstance(oid, str) or oid not in sizes or not isinstance(to, list | tuple) or len(to) < 3:
        return ()
    label = f"{oid} ({current.get('purpose', 'task')})"
    return (_outline(label, to, sizes[oid]),)


def snapshot_at(records: RunRecords, t: float, sizes: Mapping[str, Point]) -> Snapshot:
    """The robot, the objects (ground truth, else recognized) and the executive's current
    intermediate goal (/executive/markers, else the target of the running task) at time t."""
    rec = records.sorted()
    robot = rec.robot or rec.localized
    gt = latest(rec.sim_objects, t)
    seen = latest(rec.recognized, t)
    if gt is not None:
        objects, source = dict(gt.poses), "ground truth"
    elif seen is not None:
        objects, source = dict(seen.poses), "recognized"
    else:
        objects, source = {}, None
    marks = latest(rec.intermediate, t)
    inter_source: str | None
    if marks is not None and marks.outlines:
        inter, inter_source = marks.outlines, "markers"
    else:
        events = sorted(rec.events, key=event_time)
        inter = _task_goal(events, t, sizes)
        inter_source = "events" if inter else None
    ex = latest(rec.executive, t)
    xp = latest(rec.exploration, t)
    selected = [e for e in rec.events if e.data.get("type") == "selected" and event_time(e) <= t]
    return Snapshot(
        t=t,
        robot=pose_at(robot, t) if robot and robot[0].t <= t else None,
        path=tuple(p.pose for p in robot if p.t <= t),
        objects=objects,
        objects_source=source,
        recognized=dict(seen.poses) if seen is not None else {},
        intermediate=inter,
        intermediate_source=inter_source,
        executive=ex.data if ex is not None else None,
        exploration=xp.data if xp is not None else None,
        selection=max(selected, key=event_time).data if selected else None,
    )
