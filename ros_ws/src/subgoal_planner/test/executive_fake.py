"""An in-process stand-in for the driver and perception around the executive core (no ROS).

Exact poses, instant motion; a goal is "reached" at the next step (carrying: after CARRY_S), lifting
succeeds only at a holding pose, a lowered object is reported where the robot put it. Time is a
simulated clock stepped by `step()`; the core is ticked every decision period."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from subgoal_common.cspace import GridSpec
from subgoal_common.geometry import FloatArray, compose, inverse, point_rect_distance, rect_corners, rects_overlap
from subgoal_common.objects import RecognizedObject
from subgoal_common.scenario import load_scenario
from subgoal_common.world import occupancy_from_scenario
from subgoal_planner.core.library import load_library
from subgoal_planner.executive import (
    Command,
    DriverLinks,
    Event,
    Executive,
    LiftKind,
    Log,
    Markers,
    PublishState,
    RequestCancel,
    RequestLift,
    SaveLibrary,
    SendGoal,
    goal_key,
    params_from,
)

AT_GOAL_ERROR = np.array([0.008, -0.006, math.radians(1.2)])  # within the executive's at-goal default
CARRY_S = 2.0  # a carry takes this long before "reached"; driving empty is instant
DT = 0.05  # s per step; the core ticks every decision period (0.25 s)


@dataclass
class Record:
    """What the core said: events, log lines, states, markers, lift calls."""

    events: list[dict[str, Any]] = field(default_factory=list)
    logs: list[str] = field(default_factory=list)
    states: list[dict[str, Any]] = field(default_factory=list)
    markers: int = 0
    lift_calls: list[bool] = field(default_factory=list)
    goals: list[SendGoal] = field(default_factory=list)
    saves: list[int] = field(default_factory=list)

    def kinds(self) -> list[str]:
        return [e["type"] for e in self.events]

    def of(self, etype: str) -> list[dict[str, Any]]:
        return [e for e in self.events if e["type"] == etype]


class FakeRobot:
    """Driver + perception double for `Executive`."""

    def __init__(self, scenario: str, known: list[str], library: Path | None, lagging: bool = False,
                 late: bool = False, overshoot: float = 0.0, ack: bool = True, slow_carry: bool = False,
                 physical: bool = False, **params: Any) -> None:
        self.scen = load_scenario(scenario)
        self.library = library
        self.params = params_from({"scenario": scenario, "library": str(library or ""), **params})
        # lagging: a carried object gets a mid-carry estimate, repeated after it is set down until the
        # robot drives off; late: estimates carry the stamp of their sighting, a mid-carry estimate
        # reaches the executive only after the set-down, objects at goals are seen AT_GOAL_ERROR off;
        # overshoot: the first carry ends this far past its goal (along x) and is reported "reached"
        self.lagging, self.late, self.overshoot, self.ack = lagging, late, overshoot, ack
        # slow_carry: carrying, the robot stays where it is until the goal is "reached" (CARRY_S later),
        # and a goal sent before then pre-empts it there (the executive sees the carry under way)
        self.slow_carry = slow_carry
        # physical: a goal that would put the carried object (or the robot) into an object the core has
        # not recognized yet is answered "blocked", the robot staying where it is (the driver plans
        # around what it knows only: the unknown object stops it)
        self.physical = physical
        self.carry_to: FloatArray | None = None
        self.t = 0.0
        self.robot = np.array(self.scen.robot_start, dtype=np.float64)
        self.poses = {o.id: np.array(o.start, dtype=np.float64) for o in self.scen.objects}
        self.known = list(known)
        self.carrying: str | None = None
        self.reported: dict[str, FloatArray] = {}
        self.stamps: dict[str, float] = {}
        self.stale: set[str] = set()
        self.late_due: tuple[str, float, FloatArray, float] | None = None
        self.late_mid: tuple[FloatArray, float] = (np.zeros(3), 0.0)
        self.pending_status: tuple[str, float] | None = None
        self.candidates: list[tuple[float, float, float, str | None]] = []
        self.approaches: list[FloatArray] = []
        self.refuse_lifts = 0  # the next this many lift-up requests are refused
        self.block_next_goal = False  # the next goal is answered "blocked"
        self.rec = Record()
        self.core = self.start_core()

    # --- the executive's side --------------------------------------------------------------------
    def start_core(self) -> Executive:
        """A new executive (first start or restart) fed what the latched topics hold."""
        lib = load_library(self.library, self.scen) if self.library else None
        core = Executive(self.params, self.scen, lib)
        self.core = core
        occ = occupancy_from_scenario(self.scen)
        grid = GridSpec(occ.shape[1] * self.scen.cell, occ.shape[0] * self.scen.cell, self.scen.cell)
        self.apply(core.on_map(grid, occ, self.t))
        self.publish_objects()
        return core

    def apply(self, commands: list[Command]) -> None:
        for c in commands:
            if isinstance(c, SendGoal):
                self.rec.goals.append(c)
                self.on_goal(c)
            elif isinstance(c, RequestLift):
                self.rec.lift_calls.append(c.up)
                ok, msg = self.on_lift(c.up, c.kind)
                self.apply(self.core.on_lift_result(c.request_id, ok, msg, self.t))
            elif isinstance(c, RequestCancel):
                self.apply(self.core.on_cancel_done(c.request_id, self.t))
            elif isinstance(c, Event):
                self.rec.events.append(c.data)
            elif isinstance(c, Log):
                self.rec.logs.append(c.text)
            elif isinstance(c, PublishState):
                self.rec.states.append(c.doc)
            elif isinstance(c, Markers):
                self.rec.markers += 1
            elif isinstance(c, SaveLibrary):
                self.rec.saves.append(c.series)

    def state(self) -> dict[str, Any]:
        return self.rec.states[-1] if self.rec.states else {}

    def log(self) -> str:
        return "\n".join(self.rec.logs)

    # --- perception ---------------------------------------------------------------------------------
    def objects(self) -> list[RecognizedObject]:
        out = []
        for oid in self.known:
            obj = self.scen.objects[self.scen.index(oid)]
            p = self.reported.get(oid, self.poses[oid])
            if self.late and oid not in self.reported and self.at_goal(oid):
                p = p + AT_GOAL_ERROR
            out.append(RecognizedObject(oid, np.array(p, dtype=np.float64), (obj.size[0], obj.size[1]),
                                        np.array(obj.goal, dtype=np.float64), np.array(obj.holding, dtype=np.float64),
                                        self.stamps.get(oid, 0.0) if self.late else None))
        return out

    def publish_objects(self) -> None:
        self.apply(self.core.on_objects(self.objects(), self.t))

    def recognize(self, oid: str) -> None:
        self.known.append(oid)
        self.publish_objects()

    def at_goal(self, oid: str) -> bool:
        g = np.array(self.scen.objects[self.scen.index(oid)].goal)
        d = self.poses[oid] - g
        return bool(np.abs(d[:2]).max() < 1e-6 and abs(math.remainder(float(d[2]), 2 * math.pi)) < 1e-6)

    def all_at_goal(self, ids: str) -> bool:
        return all(self.at_goal(o) for o in ids) and self.carrying is None and bool(self.state().get("all_at_goal"))

    # --- the driver ---------------------------------------------------------------------------------
    def on_goal(self, goal: SendGoal) -> None:
        if self.slow_carry and self.carrying is not None:
            self.carry_to = np.array(goal.pose, dtype=np.float64)
            if self.ack:
                self.pending_status = (goal_key(goal.stamp_ns), self.t + CARRY_S)
            return
        self.carry_to = None
        self.move_to(goal)

    def blocked_by_unknown(self, pose: FloatArray) -> str | None:
        """The unrecognized object the robot at `pose` (with its load) would run into, if any."""
        if not self.physical:
            return None
        shapes: list[tuple[FloatArray, tuple[float, float] | None]] = [(np.array(pose[:2]), None)]
        if self.carrying is not None:
            obj = self.scen.objects[self.scen.index(self.carrying)]
            shapes.append((compose(np.array(pose), inverse(np.array(obj.holding))), obj.size))
        for o in self.scen.objects:
            if o.id in self.known or o.id == self.carrying:
                continue
            corners = rect_corners(self.poses[o.id], np.array(o.size))
            for where, size in shapes:
                if size is None:
                    if float(np.min(point_rect_distance(where[None, :2], corners[None]))) < self.scen.robot_radius:
                        return o.id
                elif rects_overlap(rect_corners(where, np.array(size))[None], corners[None]).any():
                    return o.id
        return None

    def move_to(self, goal: SendGoal) -> None:
        pose = goal.pose
        if self.blocked_by_unknown(pose) is not None:
            self.block_next_goal = True
            if self.ack:
                self.pending_status = (goal_key(goal.stamp_ns), self.t + (CARRY_S if self.carrying else 0.0))
            self.read_codes()
            return
        drives_off = math.hypot(*(pose[:2] - self.robot[:2])) > 0.01 or abs(
            math.remainder(float(pose[2] - self.robot[2]), 2 * math.pi)) > 0.01
        self.robot = np.array(pose, dtype=np.float64)
        if self.overshoot and self.carrying is not None:
            self.robot = self.robot + np.array([self.overshoot, 0.0, 0.0])
            self.overshoot = 0.0
        refresh = bool(self.stale) and drives_off
        if drives_off:  # perception sees the placed object again; a goal where the robot stands does not
            for oid in self.stale:
                self.reported.pop(oid, None)
                self.stamps[oid] = self.t
            self.stale.clear()
        if self.carrying is not None:
            obj = self.scen.objects[self.scen.index(self.carrying)]
            before = self.poses[self.carrying]
            self.poses[self.carrying] = compose(self.robot, inverse(np.array(obj.holding)))
            mid = (before + self.poses[self.carrying]) / 2.0
            mid[2] = self.poses[self.carrying][2]
            if self.lagging:
                self.reported[self.carrying] = mid
                refresh = True
            if self.late:
                self.late_mid = (mid, self.t)
        if self.candidates:
            self.approaches.append(self.robot.copy())
        if refresh:
            self.publish_objects()
        self.read_codes()
        if self.ack:
            self.pending_status = (goal_key(goal.stamp_ns), self.t + (CARRY_S if self.carrying else 0.0))

    def read_codes(self) -> None:
        """A robot within 0.8 m of a candidate, facing its face (within 35 deg), reads its code."""
        for c in list(self.candidates):
            x, y, n, oid = c
            d = math.hypot(self.robot[0] - x, self.robot[1] - y)
            facing = abs(math.remainder(float(self.robot[2]) - (n + math.pi), 2 * math.pi)) < 0.6
            if oid is not None and d <= 0.8 and facing:
                self.candidates.remove(c)
                self.recognize(oid)

    def on_lift(self, up: bool, kind: LiftKind) -> tuple[bool, str]:
        if up:
            if self.refuse_lifts > 0:
                self.refuse_lifts -= 1
                return False, "refused: the object is not where the lift is"
            for o in self.scen.objects:
                hold = compose(self.poses[o.id], np.array(o.holding))
                if math.hypot(*(hold[:2] - self.robot[:2])) < 0.01:
                    self.carrying = o.id
                    return True, o.id
            return False, "refused: not at a holding pose"
        if self.carrying is None:
            return False, "refused: nothing is lifted"
        oid, self.carrying = self.carrying, None
        if oid in self.reported:
            self.stale.add(oid)
        if self.late:
            mid, stamp = self.late_mid
            self.late_due = (oid, self.t + 0.5, mid, stamp)
            return True, f"lowered object {oid}"
        self.publish_objects()
        return True, f"lowered object {oid}"

    # --- time ---------------------------------------------------------------------------------------
    def step(self) -> None:
        before = self.t
        self.t = round(self.t + DT, 6)
        if self.late_due is not None and self.t >= self.late_due[1]:
            oid, _, estimate, stamp = self.late_due
            self.late_due = None
            self.reported[oid], self.stamps[oid] = estimate, stamp
            self.stale.add(oid)
            self.publish_objects()
        self.apply(self.core.on_pose(self.robot.copy(), self.t, self.t))
        self.core.on_candidates(np.array([c[:3] for c in self.candidates], dtype=np.float64).reshape(-1, 3))
        if self.pending_status is not None and self.t >= self.pending_status[1]:
            key, _ = self.pending_status
            self.pending_status = None
            if self.carry_to is not None:
                self.move_to(SendGoal(self.carry_to, 0))
                self.pending_status = None
                self.carry_to = None
            state = "blocked" if self.block_next_goal else "reached"
            message = "blocked: no progress" if self.block_next_goal else ""
            self.block_next_goal = False
            self.apply(self.core.on_status(key, state, message, self.t))
        period = self.params.decision_period_s
        if math.floor(self.t / period + 1e-9) > math.floor(before / period + 1e-9):
            self.apply(self.core.tick(self.t, DriverLinks()))

    def run_until(self, cond: Any, max_s: float, what: str) -> None:
        end = self.t + max_s
        while not cond():
            if self.t > end:
                raise AssertionError(f"{what}: not within {max_s:g} s (simulated); events {self.rec.kinds()[-12:]}")
            self.step()

    def run_for(self, seconds: float) -> None:
        end = self.t + seconds
        while self.t < end:
            self.step()
