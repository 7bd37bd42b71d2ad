"""The executive's task machine, without ROS: rearranges the objects recognized so far.

On every change of the recognized set it reselects: one object -> carry it to its goal; two or
more -> the nearest reachable intermediate goal of the library's series for that set, followed
one transfer at a time (`core.rearrange`). Each transfer is driver commands: go to the object's
holding pose, lift, go to the target configuration, lower (only once a robot pose newer than the
driver's "reached" confirms the robot stands there; else the goal is sent again). A new object
interrupts between transfers, or while carrying if the object can be set down where it is (free,
liftable again). So does a reflector candidate of an unrecognized object: before lifting, the robot
goes to read its code at once and reselects for the grown set; while carrying, after the transfer.
A mission that is not getting anywhere is the watchdog's (`stuck.py`): it looks at what blocked a
carry, yields to exploration, moves an object aside so that exploration can look, or gives up with
a named reason.

The machine is fed by `on_*` calls (inputs, answers to its requests) and `tick(now, links)`; each
returns the commands it produced (goals, lift and cancel requests, events, log lines, markers, the
state). One time base: `now` is the ROS time the node runs on (sim time under use_sim_time). Its
layers, one module each, are listed in `base.py`.

Restart: a new machine rebuilds everything from what the node hands it (the transient-local
`/objects` and `/map`, the current robot pose); if the robot may be carrying an object it first
lowers it in place.
"""
from __future__ import annotations

import json
import math
from dataclasses import replace
from typing import Any

import numpy as np
from subgoal_common.cspace import GridSpec
from subgoal_common.geometry import FloatArray
from subgoal_common.objects import RecognizedObject
from subgoal_common.world import CSpacePool, same_configs

from ..core.rearrange import Decision, DecisionKind, Rearranger, canonical_order
from .commands import Command, LiftKind, Markers, Outline, PublishState, SaveLibrary
from .planning import coverage, plan_series
from .stuck import Stuck
from .task import FAILED_STATES, STARTUP_S, TARGET_ROUNDING, DriverLinks, Phase

__all__ = ["DriverLinks", "Executive", "Phase"]


def _plain(x: object) -> object:
    if isinstance(x, np.ndarray):
        return [float(v) for v in x.ravel()]
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x).__name__)


class Executive(Stuck):
    """Turns recognized objects into driver commands, following the subgoal library."""

    def state_doc(self) -> dict[str, Any]:
        """The /executive/state document."""
        # a candidate to read next is work: no idle tick in which the explorer would take the robot
        busy = self.phase is not Phase.IDLE or self.task is not None or self.pending_identify is not None
        sel = self.rearranger.selection if self.rearranger is not None else None
        task = None
        if self.task is not None:
            task = {"id": self.task.oid, "to": self.task.move.target, "purpose": self.task.purpose.value,
                    "phase": self.phase.value}
        return {
            "state": "failed" if self.gave_up is not None else "busy" if busy else "idle",
            "recognized": sorted(self.known),
            "all_at_goal": self.beliefs.all_at_goal(),
            "goal_set": list(sel.goal_set) if sel is not None else None,
            "series": sel.series_id if sel is not None else None,
            "index": self.last_decision.series_index if self.last_decision is not None else None,
            "task": task,
            "carrying": self.carrying,
            "waiting": self.waiting.reason if self.waiting is not None and not busy else None,
            "reason": self.gave_up,
        }

    def _publish_state(self) -> None:
        doc = self.state_doc()
        key = json.dumps(doc, default=_plain)
        if key != self._last_state:  # latched: changes only
            self._last_state = key
            self._out.append(PublishState(doc))

    # --- inputs ---------------------------------------------------------------------------------
    def on_map(self, grid: GridSpec, occupied: np.ndarray, now: float) -> list[Command]:
        self._now = now
        self.grid = grid
        self.cspaces = CSpacePool(grid, occupied, self.robot_radius)  # a new map: C-spaces anew
        self.beliefs.reset_trace(grid)
        self._rebuild_world()
        return self._drain()

    def on_exploration(self, state: str, coverage: float | None, now: float) -> list[Command]:
        """The explorer's state name and coverage (0..1, None if unknown): more of the field sensed is
        progress, and the watchdog's waits end when exploration has ended."""
        self._now = now
        _, before = self.exploration
        if coverage is not None:
            self.watchdog.coverage(coverage, now)
        best = coverage if before is None or (coverage is not None and coverage > before) else before
        self.exploration = (state, best)
        return self._drain()

    def on_candidates(self, candidates: FloatArray) -> None:
        self.candidates = candidates

    def on_pose(self, pose: FloatArray, stamp: float, now: float) -> list[Command]:
        self._now = now
        self.robot, self.robot_stamp = pose, stamp
        if self.carrying is not None and self.task is not None:
            here = self._carried_pose()
            if here is not None:
                self.beliefs.add_trace(self.carrying, here)
        return self._drain()

    def on_objects(self, objects: list[RecognizedObject], now: float) -> list[Command]:
        self._now = now
        b = self.beliefs
        objects = [self._scenario_goal(o) for o in objects]
        new = [o for o in objects if o.id not in b.known]
        self.object_updates += 1
        for obj in objects:
            b.known[obj.id] = obj
            b.add_trace(obj.id, obj.pose)
            if obj.id == self.carrying:
                continue
            if obj.id not in b.placed:
                if obj.id not in b.belief:
                    b.belief[obj.id] = b.perceived(obj)
                # otherwise refreshed from perception between tasks (Beliefs.refresh)
            elif b.estimate_changed_since_placement(obj) and (
                    np.hypot(*(obj.pose[:2] - b.belief[obj.id][:2])) > self.params.moved_tolerance_m):
                self.warn("moved", f"object {obj.id} is not where it was put: using the perceived pose")
                b.belief[obj.id] = b.perceived(obj)
                b.placed.discard(obj.id)
                self.reselect = True
        for obj in new:
            self.discovered_at[obj.id] = now
            self._check_target(obj)
            self.event("discovered", id=obj.id, pose=obj.pose, recognized=sorted(b.known))
            self.info(f"discovered object {obj.id} at {np.round(obj.pose, 3).tolist()}; recognized {sorted(b.known)}")
        if new:
            self.reselect = True
            self.failures.clear()  # what blocked a move may be what was just recognized: plan again
            self.blocked.clear()
            self.block_pending = False
            self.retried_blocked.clear()
            self.blocked_at.clear()
            self.aside_done.clear()
            if self.waiting is not None:
                self.info(f"new knowledge ({', '.join(o.id for o in new)}): no longer waiting ({self.waiting.reason})")
                self.waiting = None
            self.watchdog.progress(now)
            self.watchdog.decisions = 0
            self.pending_interrupt = self.task is not None
            self._rebuild_world()
        return self._drain()

    def _scenario_goal(self, obj: RecognizedObject) -> RecognizedObject:
        """The object with its scenario goal as target when its code's target is that goal rounded (the
        code stores 4-5 decimals; the library's series end exactly at the scenario's goals, and a series
        whose end differs from the targets by a rounding error is followed for ever)."""
        if obj.id not in self.scenario.object_ids:
            return obj
        goal = np.array(self.scenario.objects[self.scenario.index(obj.id)].goal, dtype=np.float64)
        if same_configs(goal, obj.target, tol=TARGET_ROUNDING) and not np.array_equal(goal, obj.target):
            return replace(obj, target=goal)
        return obj

    def _check_target(self, obj: RecognizedObject) -> None:
        if obj.id not in self.scenario.object_ids:
            self.warn("unknown", f"object {obj.id} is not in scenario {self.scenario.name}: no series for it")
            return
        goal = np.array(self.scenario.objects[self.scenario.index(obj.id)].goal)
        if not same_configs(goal, obj.target, tol=0.01):
            self.warn("target", f"object {obj.id}: its code's target {np.round(obj.target, 3).tolist()} differs "
                                f"from the scenario's goal {goal.tolist()}; following the code")

    def on_status(self, goal: str, state: str, message: str, now: float) -> list[Command]:
        """A driver status: the goal key it is about, its state and message."""
        self._now = now
        ident = self.identify
        if ident is not None and goal == ident.goal.key:
            ident.goal.acked = True
            if state == "reached" and ident.reached_at is None:
                ident.reached_at = now
            elif state in FAILED_STATES:
                self._identify_next(f"driver {state}: {message}")
            return self._drain()
        task = self.task
        if task is None or goal != task.goal.key:
            return self._drain()
        task.goal.acked = True
        if state == "reached":
            if self.phase is Phase.GO_HOLD:
                self.phase = Phase.CHECKING
                task.arrived_at = now
                task.seen_at_arrival = self.object_updates
            elif self.phase is Phase.GO_TARGET:
                self.phase = Phase.VERIFYING
                task.reached_at = now
        elif state in FAILED_STATES and self.phase in (Phase.GO_HOLD, Phase.GO_TARGET):
            if (self.phase is Phase.GO_HOLD and task.oid in self.beliefs.placed and state == "refused"
                    and f"object {task.oid}" in message):
                # the driver plans with perception's estimate of the object and finds the holding pose
                # of the pose we put it at too close to it: the two disagree, take perception's
                self.warn("approach", f"object {task.oid}: the driver refused its holding pose ({message}); "
                                      "using the perceived pose")
                self.beliefs.take_perceived(task.oid)
            self._task_failed(f"driver {state}: {message}", blocked=state == "blocked")
        return self._drain()

    def on_lift_result(self, request_id: int, success: bool | None, message: str, now: float) -> list[Command]:
        """The answer to a lift request (success None: no answer)."""
        self._now = now
        kind, up = self._requests.pop(request_id, (None, False))
        if kind is LiftKind.STARTUP:
            self._startup_lowered(success, message)
        elif kind is LiftKind.TASK:
            self._lift_done(up, success, message)
        return self._drain()

    def on_cancel_done(self, request_id: int, now: float) -> list[Command]:
        self._now = now
        if request_id in self._lower_after_cancel:
            self._lower_after_cancel.discard(request_id)
            self._lift(False)
        return self._drain()

    # --- world ----------------------------------------------------------------------------------
    def _rebuild_world(self) -> None:
        if self.cspaces is None or not self.known:
            return
        ids = canonical_order(self.library, list(self.known)) if self.library is not None else tuple(sorted(self.known))
        objs = [self.known[i] for i in ids]
        self.world = self.cspaces.world(ids, np.array([o.size for o in objs]), np.array([o.holding for o in objs]))
        self.order = ids
        goals = np.array([o.target for o in objs])
        self.rearranger = Rearranger(self.world, goals, self.library, self.rng)

    # --- the decision loop ------------------------------------------------------------------------
    def tick(self, now: float, links: DriverLinks) -> list[Command]:
        """One decision period."""
        self._now, self.links = now, links
        self._step()
        self._publish_state()
        return self._drain()

    def _step(self) -> None:
        if self.phase is Phase.STARTUP:
            self._startup()
            return
        if self.robot is None or self.world is None or self.rearranger is None:
            return
        if not self.links.goal_subscribed or not self.links.lift_ready:
            self.warn("driver", "waiting for the driver (/goal_pose subscriber, /driver/lift service)")
            return
        if self.task is not None:
            self._watch_task()
            return
        if self.phase is Phase.IDENTIFY:
            self._watch_identify()
            return
        if self.pending_identify is not None:
            self._start_identify()
            if self.phase is Phase.IDENTIFY:  # type: ignore[comparison-overlap]  # _start_identify() sets it
                return
            # nothing to read any more: decide in this tick (an idle tick would let the explorer drive)
        newest = max(self.discovered_at.values(), default=-math.inf)
        if self._now - newest < self.params.object_settle_s:
            return  # a new object's first estimate is the roughest: let perception see it again
        if self.gave_up is not None:
            return
        if self.reselect:
            self._rebuild_world()
            self.reselect = False
        self.beliefs.refresh(self.carrying)
        if self._keep_waiting() or self._look_at_blocker():
            return
        self._plan_if_uncovered()
        assert self.rearranger is not None and self.robot is not None
        decision = self.rearranger.decide(self._state(), self.robot, banned=self._banned())
        if decision.move is None:
            if decision.kind is DecisionKind.STUCK:
                self.warning(f"no feasible move: {decision.reason}")
                self._wait_for_knowledge(f"no feasible move: {decision.reason}")
            elif self.last_decision is None or self.last_decision.kind is not DecisionKind.DONE:
                self.event("finished", all_at_goal=True, recognized=sorted(self.known))
            self.last_decision = decision
            return
        verdict = self.watchdog.verdict(self._now)
        if verdict is not None:
            self._watchdog_decides(verdict)
            return
        sel = decision.selection if decision.kind is not DecisionKind.DIRECT else None
        key = (decision.kind is DecisionKind.DIRECT, self.order, sel.series_id if sel else None,
               sel.index if sel else None)
        if key != self._selected_key or decision.reselected:
            self._selected_key = key
            self.event("selected", goal_set=list(sel.goal_set) if sel else list(self.order),
                       kind="library" if sel else "direct", series=sel.series_id if sel else None,
                       index=sel.index if sel else None, distance=round(sel.distance, 4) if sel else None,
                       remaining=len(sel.remaining) if sel else None)
            self.info(f"selected for {list(self.order)}: " + (
                f"series {sel.series_id}, intermediate goal {sel.index} (distance {sel.distance:.3f}, "
                f"{len(sel.remaining)} to go)" if sel else "straight to the goals"))
        self._markers(decision)
        self.last_decision = decision
        self._start_task(decision.move)

    def _plan_if_uncovered(self) -> None:
        """With a library that has no series for the recognized set (or none near enough), plan one
        from here, add it to the library and follow it as a library series."""
        lib, world = self.library, self.world
        if (lib is None or world is None or self.robot is None or not self.params.plan_online or len(self.order) < 2
                or any(i not in lib.header["objects"] for i in self.order)):
            return
        state = self._state()
        key = (self.order, np.round(state, 3).tobytes())
        if key in self._planned_for or self.beliefs.all_at_goal():
            return
        cov = coverage(lib, self.order, state)
        if cov.has_set and not (self.params.plan_distance_m > 0 and cov.distance > self.params.plan_distance_m):
            return
        self._planned_for.add(key)
        goals = np.array([self.known[i].target for i in self.order])
        why = "no series for this set" if not cov.has_set else f"nearest intermediate goal {cov.distance:.2f} away"
        online = plan_series(world, state, self.robot, goals, self.params.plan_budget_s, self.params.seed)
        plan = online.plan
        if online.record is None:
            self.warn("plan", f"online planning for {list(self.order)} ({why}) found no series: {plan.summary()}")
            self.event("plan_failed", goal_set=list(self.order), status=plan.status.value, reason=plan.reason.value,
                       detail=plan.detail, time_s=round(plan.time_s, 3))
            return
        sid = lib.add_series(self.order, online.record)
        self.info(f"planned a series for {list(self.order)} ({why}): {plan.summary()}; library series {sid}")
        self.event("planned", goal_set=list(self.order), series=sid, status=plan.status.value,
                   transfers=len(plan.steps), cost=round(plan.cost, 3), lower_bound=round(plan.lower_bound, 3),
                   time_s=round(plan.time_s, 3), intermediate_goals=len(online.record.states))
        self._out.append(SaveLibrary(int(lib.header["series"])))
        self.rearranger = Rearranger(world, goals, lib, self.rng)

    def _markers(self, decision: Decision) -> None:
        """The selected series' current intermediate goal and the rest of the series."""
        outlines: list[Outline] = []
        sel, idx = decision.selection, decision.series_index
        if sel is not None and idx is not None:
            n = len(self.order)
            for k, m in enumerate(range(idx, len(sel.series))):
                for i, oid in enumerate(self.order):
                    outlines.append(Outline("intermediate_goal" if k == 0 else "series", k * n + i,
                                            sel.series.states[m][i], self.known[oid].size, k == 0))
        text = f"{decision.kind.value}: {decision.reason}"
        self._out.append(Markers(outlines, text, (0.1, self.grid.height - 0.1 if self.grid else 0.0)))

    def _banned(self) -> set[tuple[int, bytes]]:
        """Moves that failed twice from the current state, and moves blocked by something not
        recognized yet: the rearranger looks for another."""
        out = set()
        for (oid, target_bytes), count in self.failures.items():
            if count >= 2 and oid in self.order:
                out.add((self.order.index(oid), target_bytes))
        for oid, target_bytes in self.blocked:
            if oid in self.order:
                out.add((self.order.index(oid), target_bytes))
        return out

    def _startup(self) -> None:
        """After a (re)start the lift may still hold an object: lower it where it is, once. Without an
        answer in STARTUP_S the machine goes on (the driver answers a later lift request then)."""
        if self._startup_sent is not None:
            if self._now - self._startup_sent > STARTUP_S:
                self.warn("startup", "no answer to the start-up lower request: going on")
                self.phase = Phase.IDLE
            return
        if not self.links.lift_ready:
            return
        self._startup_sent = self._now
        self._request_lift(False, LiftKind.STARTUP)

    def _startup_lowered(self, success: bool | None, message: str) -> None:
        if self.phase is not Phase.STARTUP:
            return
        if success:
            self.info(f"startup: the lift held an object, lowered it ({message})")
            self.event("interrupted", id=None, reason="restart: lowered the object on the lift", dropped_at=None)
            self.reselect = True
        self.phase = Phase.IDLE

