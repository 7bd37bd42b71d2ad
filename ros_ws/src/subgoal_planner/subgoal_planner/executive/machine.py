"""The executive's task machine, without ROS: rearranges the objects recognized so far.

On every change of the recognized set it reselects: one object -> carry it to its goal; two or
more -> the nearest reachable intermediate goal of the library's series for that set, followed
one transfer at a time (`core.rearrange`). Each transfer is driver commands: go to the object's
holding pose, lift, go to the target configuration, lower (only once a robot pose newer than the
driver's "reached" confirms the robot stands there; else the goal is sent again). A new object
interrupts between transfers, or while carrying if the object can be set down where it is (free,
liftable again). So does a reflector candidate of an unrecognized object: before lifting, the robot
goes to read its code at once and reselects for the grown set; while carrying, after the transfer.

The machine is fed by `on_*` calls (inputs, answers to its requests) and `tick(now, links)`; each
returns the commands it produced (goals, lift and cancel requests, events, log lines, markers, the
state). One time base: `now` is the ROS time the node runs on (sim time under use_sim_time).

Restart: a new machine rebuilds everything from what the node hands it (the transient-local
`/objects` and `/map`, the current robot pose); if the robot may be carrying an object it first
lowers it in place.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

import numpy as np
from subgoal_common.cspace import GridSpec
from subgoal_common.geometry import FloatArray, compose, inverse, point_rect_distance, rect_corners, wrap_angle
from subgoal_common.objects import RecognizedObject
from subgoal_common.scenario import Scenario
from subgoal_common.world import CSpacePool, World, same_configs

from ..core.library import Library
from ..core.rearrange import Decision, DecisionKind, Move, Purpose, Rearranger, canonical_order
from .beliefs import Beliefs
from .commands import (
    Command,
    Event,
    LiftKind,
    Log,
    LogLevel,
    Markers,
    Outline,
    PublishState,
    RequestCancel,
    RequestLift,
    SaveLibrary,
    SendGoal,
    goal_key,
)
from .identify import IDENTIFY_LOOK_S, GoalLink, Identify, approach_poses, new_candidate
from .params import ExecutiveParams
from .placement import free_placement, reachable_temporary, unknown_reach, unrecognized_strips
from .planning import coverage, plan_series

WARN_PERIOD_S = 5.0
MAX_TICK_S = 2.0  # s between two decision ticks beyond which the gap is a clock jump, not age
VERIFY_FRESH_S = 0.2  # s: a robot pose at least this much newer than "reached" confirms it
VERIFY_TIMEOUT_S = 3.0  # s to wait for such a pose before lowering anyway
MAX_TARGET_RESENDS = 2
ACK_S = 2.0  # s without a driver status for a goal before it is sent again (the driver may not have
# been matched when it was sent)
STARTUP_S = 10.0  # s to wait for the answer to the start-up lower request
CHECK_WAIT_S = 1.0  # s at the holding pose waiting for a fresh estimate of the object
REFINE_M, REFINE_RAD = 0.015, 0.026  # a close look this far off the estimate used: approach again
MAX_REFINEMENTS = 2
FAILED_STATES = ("blocked", "refused", "aborted")
TARGET_ROUNDING = 1e-4  # m and rad: a code's target this close to the scenario's goal is that goal


def counted_age(age: float, last_tick: float, now: float) -> float:
    """`age` plus the time since the last tick, unless that gap is a clock jump (the node's clock
    lags while it decides and then jumps: a jump is not time the driver had)."""
    gap = now - last_tick
    return age + gap if 0.0 <= gap <= MAX_TICK_S else age


class Phase(Enum):
    """Where the current transfer is."""

    IDLE = "idle"
    STARTUP = "startup"  # lowering whatever may still be on the lift after a restart
    GO_HOLD = "go_hold"
    CHECKING = "checking"  # at the holding pose: a close look before lifting
    LIFTING = "lifting"
    GO_TARGET = "go_target"
    VERIFYING = "verifying"  # the driver said reached: a fresh robot pose must confirm it before lowering
    LOWERING = "lowering"
    LOWER_RETRY = "lower_retry"  # the lower request was refused: asked again at the next tick
    IDENTIFY = "identify"  # going to read the code of a reflector candidate (no object on the lift)


@dataclass(frozen=True)
class DriverLinks:
    """Which of the driver's endpoints the node can reach now."""

    goal_subscribed: bool = True
    lift_ready: bool = True
    cancel_ready: bool = True


@dataclass
class Task:
    """One transfer under way."""

    move: Move
    oid: str
    source: FloatArray
    purpose: Purpose
    goal: GoalLink = field(default_factory=GoalLink)
    goal_age: float = 0.0  # s the driver has had the current goal (acknowledged)
    last_tick: float = math.inf
    lift_attempts: int = 0
    refinements: int = 0
    arrived_at: float = 0.0
    seen_at_arrival: int = 0
    reached_at: float | None = None  # s the driver reported the target pose reached
    target_resends: int = 0  # target goals sent again because the robot was not where "reached" said
    failed: bool = False  # the move failed while carrying: the object is carried back or set down where free
    set_down_here: bool = False  # set down where the robot stopped (after a cancel), not at a planned target


def _plain(x: object) -> object:
    if isinstance(x, np.ndarray):
        return [float(v) for v in x.ravel()]
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x).__name__)


class Executive:
    """Turns recognized objects into driver commands, following the subgoal library."""

    def __init__(self, params: ExecutiveParams, scenario: Scenario, library: Library | None) -> None:
        self.params = params
        self.scenario = scenario
        self.robot_radius = params.robot_radius or scenario.robot_radius
        self.library = library
        self.rng = np.random.default_rng(params.seed)
        self.beliefs = Beliefs(params.at_goal_tolerance_m, params.at_goal_tolerance_deg, params.candidate_margin_m)
        self.grid: GridSpec | None = None
        self.robot: FloatArray | None = None
        self.robot_stamp = -math.inf  # s of the latest robot pose
        self.cspaces: CSpacePool | None = None  # C-spaces of the map, kept across recognized sets
        self.world: World | None = None
        self.rearranger: Rearranger | None = None
        self.order: tuple[str, ...] = ()
        self.phase = Phase.STARTUP
        self.task: Task | None = None
        self.carrying: str | None = None
        self.reselect = False
        self.pending_interrupt = False
        self.last_decision: Decision | None = None
        self.failures: dict[tuple[str, bytes], int] = {}
        self.object_updates = 0
        self.lower_refusals = 0
        self.discovered_at: dict[str, float] = {}
        self.candidates: FloatArray = np.zeros((0, 3))  # perception's latest reflector candidates
        # m an object not recognized yet may extend from its strip: a set-down keeps this clear of it
        self.unknown_reach = unknown_reach(scenario.sizes())
        self.given_up: list[FloatArray] = []  # candidates whose code could not be read (x, y)
        self.pending_identify: FloatArray | None = None
        self.identify_now = False  # the pending candidate interrupts the transfer (else: read after it)
        self.identify_after_carry = False  # the pending candidate was seen while carrying
        self.identify: Identify | None = None
        self.links = DriverLinks()
        self._now = 0.0
        self._out: list[Command] = []
        self._warned: dict[str, float] = {}
        self._last_state = ""
        self._selected_key: tuple[Any, ...] | None = None
        self._carry_failures = 0
        self._startup_sent: float | None = None
        self._last_done: tuple[str, list[float]] | None = None  # the current task's set-down: id, where
        self._last_stamp_ns = -1
        self._next_request = 0
        self._requests: dict[int, tuple[LiftKind, bool]] = {}  # lift requests awaiting an answer
        self._lower_after_cancel: set[int] = set()
        self._planned_for: set[tuple[tuple[str, ...], bytes]] = set()  # (set, state) planned online once

    # --- output ---------------------------------------------------------------------------------
    def _drain(self) -> list[Command]:
        out, self._out = self._out, []
        return out

    def info(self, text: str) -> None:
        self._out.append(Log(LogLevel.INFO, text))

    def warning(self, text: str) -> None:
        self._out.append(Log(LogLevel.WARNING, text))

    def warn(self, kind: str, text: str) -> None:
        """A warning at most every WARN_PERIOD_S per kind."""
        t = self._now
        if t - self._warned.get(kind, -math.inf) >= WARN_PERIOD_S or self._warned.get(kind, 0.0) > t:
            self._warned[kind] = t
            self.warning(text)

    def event(self, etype: str, **data: Any) -> None:
        self._out.append(Event(etype, {"t": round(self._now, 3), "type": etype, **data}))

    def _send(self, link: GoalLink, pose: FloatArray) -> None:
        stamp_ns = max(int(round(self._now * 1e9)), self._last_stamp_ns + 1)  # every goal its own key
        self._last_stamp_ns = stamp_ns
        link.key, link.pose, link.stamp_ns = goal_key(stamp_ns), np.asarray(pose, dtype=np.float64), stamp_ns
        link.acked, link.sent_at = False, self._now
        self._out.append(SendGoal(link.pose, stamp_ns))

    def _resend_unacked(self, link: GoalLink) -> None:
        """The same goal again after ACK_S without a status for it."""
        if not link.acked and link.pose is not None and self._now - link.sent_at > ACK_S:
            link.sent_at = self._now
            self._out.append(SendGoal(link.pose, link.stamp_ns))

    def _request_lift(self, up: bool, kind: LiftKind) -> None:
        self._next_request += 1
        self._requests[self._next_request] = (kind, up)
        self._out.append(RequestLift(up, self._next_request, kind))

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
            "state": "busy" if busy else "idle",
            "recognized": sorted(self.known),
            "all_at_goal": self.beliefs.all_at_goal(),
            "goal_set": list(sel.goal_set) if sel is not None else None,
            "series": sel.series_id if sel is not None else None,
            "index": self.last_decision.series_index if self.last_decision is not None else None,
            "task": task,
            "carrying": self.carrying,
        }

    def _publish_state(self) -> None:
        doc = self.state_doc()
        key = json.dumps(doc, default=_plain)
        if key != self._last_state:  # latched: changes only
            self._last_state = key
            self._out.append(PublishState(doc))

    @property
    def known(self) -> dict[str, RecognizedObject]:
        return self.beliefs.known

    @property
    def belief(self) -> dict[str, FloatArray]:
        return self.beliefs.belief

    # --- inputs ---------------------------------------------------------------------------------
    def on_map(self, grid: GridSpec, occupied: np.ndarray, now: float) -> list[Command]:
        self._now = now
        self.grid = grid
        self.cspaces = CSpacePool(grid, occupied, self.robot_radius)  # a new map: C-spaces anew
        self.beliefs.reset_trace(grid)
        self._rebuild_world()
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
            self._task_failed(f"driver {state}: {message}")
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

    def _state(self) -> FloatArray:
        return np.array([self.belief[i] for i in self.order])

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
        if self.reselect:
            self._rebuild_world()
            self.reselect = False
        self.beliefs.refresh(self.carrying)
        self._plan_if_uncovered()
        assert self.rearranger is not None
        decision = self.rearranger.decide(self._state(), self.robot, banned=self._banned())
        if decision.move is None:
            if decision.kind is DecisionKind.STUCK:
                self.warn("stuck", f"no feasible move: {decision.reason}")
            elif self.last_decision is None or self.last_decision.kind is not DecisionKind.DONE:
                self.event("finished", all_at_goal=True, recognized=sorted(self.known))
            self.last_decision = decision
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
        """Moves that failed twice from the current state: the rearranger looks for another."""
        out = set()
        for (oid, target_bytes), count in self.failures.items():
            if count >= 2 and oid in self.order:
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

    def _start_task(self, move: Move) -> None:
        oid = self.order[move.obj]
        self._last_done = None
        self.task = Task(move=move, oid=oid, source=self.belief[oid].copy(), purpose=move.purpose)
        self.event("task_started", id=oid, **{"from": self.task.source}, to=move.target, purpose=move.purpose.value)
        self.info(f"task: carry {oid} to {np.round(move.target, 3).tolist()} ({move.purpose.value})")
        self._go(self._holding(oid, self.belief[oid]), Phase.GO_HOLD)

    def _holding(self, oid: str, obj_pose: FloatArray) -> FloatArray:
        return compose(obj_pose, self.known[oid].holding)

    def _go(self, pose: FloatArray, phase: Phase) -> None:
        assert self.task is not None
        self.task.goal_age, self.task.last_tick = 0.0, math.inf
        self.phase = phase
        self._send(self.task.goal, pose)

    def _verify_target(self, task: Task) -> None:
        """Lower only where the target says: with a robot pose stamped after the driver's "reached",
        the robot must stand within the at-goal tolerance of the target's holding pose; else the goal
        is sent again (at most MAX_TARGET_RESENDS times). A driver that stalled under load judged
        "reached" on a stale pose once, and an object was set down 7 cm off its goal."""
        assert task.reached_at is not None
        fresh = self.robot is not None and self.robot_stamp >= task.reached_at + VERIFY_FRESH_S
        if not fresh and self._now - task.reached_at < VERIFY_TIMEOUT_S:
            return
        goal = self._holding(task.oid, task.move.target)
        if not fresh or self.robot is None:
            self.warn("verify", f"no fresh robot pose {VERIFY_TIMEOUT_S:g} s after reaching {task.oid}'s target: "
                                "lowering")
            self._lift(False)
            return
        off_m = math.hypot(float(self.robot[0] - goal[0]), float(self.robot[1] - goal[1]))
        off_deg = math.degrees(abs(float(wrap_angle(float(self.robot[2] - goal[2])))))
        if (off_m <= self.params.at_goal_tolerance_m and off_deg <= self.params.at_goal_tolerance_deg) \
                or task.target_resends >= MAX_TARGET_RESENDS:
            self._lift(False)
            return
        task.target_resends += 1
        self.warning(f"the driver reached {task.oid}'s target, but the robot stands {off_m:.3f} m / {off_deg:.1f} deg "
                     f"from it: sending the goal again ({task.target_resends} of {MAX_TARGET_RESENDS})")
        self._go(goal, Phase.GO_TARGET)

    def _watch_task(self) -> None:
        task = self.task
        assert task is not None
        if self.phase is Phase.LOWER_RETRY:
            self._lift(False)
            return
        if self.phase is Phase.VERIFYING:
            self._verify_target(task)
            return
        if (self.params.interrupt_on_candidates and self.pending_identify is None and not self.pending_interrupt
                and self.phase in (Phase.GO_HOLD, Phase.CHECKING, Phase.GO_TARGET)):
            cand = self._new_candidate()
            if cand is not None:
                self.pending_identify = cand
                # before lifting, if the robot can stand in front of it; a load is not set down for it:
                # where it would stand, with objects not recognized yet around, is unknown (set down
                # mid-way, it broke every library series in two demo runs), so it is read after the
                # transfer, unless the object stands at the transfer's target
                blocks = self.phase is Phase.GO_TARGET and not task.failed and self._at_target(cand, task)
                self.identify_now = self.phase is not Phase.GO_TARGET and bool(self._approach_poses(cand))
                self.identify_after_carry = self.phase is Phase.GO_TARGET and not blocks
                where = f"a reflector of an unrecognized object at ({cand[0]:.2f}, {cand[1]:.2f})"
                if blocks:
                    self._carry_back(task, where)
                    return
                self.info(f"{where}: interrupting to read its code" if self.identify_now else
                          f"{where}: reading its code after this transfer")
        identify = self.pending_identify is not None and self.identify_now
        if (self.pending_interrupt or identify) and self.phase is Phase.CHECKING:
            self.phase = Phase.GO_HOLD  # not lifted yet: the interrupt below applies
        if self.phase is Phase.CHECKING:
            self._check_before_lifting(task)
            return
        moving = self.phase in (Phase.GO_HOLD, Phase.GO_TARGET)
        if moving:
            self._resend_unacked(task.goal)
        if moving and task.goal.acked:
            # the goal's age counted tick by tick: the node's clock lags while it decides (no /clock
            # is handled then) and then jumps; a jump is not time the driver had
            task.goal_age, task.last_tick = counted_age(task.goal_age, task.last_tick, self._now), self._now
        if moving and task.goal_age > self.params.goal_timeout_s:
            self._task_failed("the driver did not reach the goal in time")
            return
        if self.pending_interrupt and self.phase is Phase.GO_HOLD:
            self.pending_interrupt = False
            self._cancel("a new object was recognized: reselecting")
            self.event("interrupted", id=task.oid, reason="new object before lifting", dropped_at=None)
            self.task = None
            self.phase = Phase.IDLE
        elif self.pending_interrupt and self.phase is Phase.GO_TARGET and self.params.interrupt_while_carrying:
            self.pending_interrupt = False
            here = self._carried_pose()
            if here is not None and self._free_placement(task.oid, here):
                task.move = Move(task.move.obj, here, Purpose.TEMPORARY)
                task.set_down_here = True
                self.event("interrupted", id=task.oid, reason="new object while carrying", dropped_at=here)
                # the driver refuses to lower while its goal is active: lower once the cancel is answered
                self._cancel("a new object was recognized: setting the carried object down to reselect",
                             then_lower=True)
            else:
                self.info("new object while carrying: no free place here, going on to the target")
        elif identify and self.phase is Phase.GO_HOLD:
            # no cancel: the approach goal sent at the next tick pre-empts this one (a cancel answered
            # after that goal would drop it)
            self.info("an unrecognized reflector: reading its code before lifting")
            self.event("interrupted", id=task.oid, reason="unrecognized reflector before lifting", dropped_at=None)
            self.task = None
            self.phase = Phase.IDLE

    def _at_target(self, cand: FloatArray, task: Task) -> bool:
        """The candidate's strip lies within the margin of the carried object's footprint at the target."""
        corners = rect_corners(np.array([task.move.target]), np.array([self.known[task.oid].size]))
        return bool((point_rect_distance(cand[None, :2], corners) <= self.params.candidate_margin_m).any())

    def _carry_back(self, task: Task, where: str) -> None:
        """An object not recognized yet stands at the carry's target (on ring4 every goal is another
        object's start), so the carry would end blocked against it (a ring4 run tried it twice and
        failed twice). The object goes back where it was lifted (free, and the way is the way it
        came), and the code is read once it is down; the selection after that is for the grown set."""
        self.info(f"{where}, at {task.oid}'s target: carrying {task.oid} back to read its code first")
        self.event("interrupted", id=task.oid, reason="unrecognized object at the target: carried back",
                   dropped_at=[float(v) for v in task.source])
        task.failed = True  # the set-down does not clear earlier failures: the state is the one before
        task.move = Move(task.move.obj, task.source.copy(), Purpose.TEMPORARY)
        self._go(self._holding(task.oid, task.move.target), Phase.GO_TARGET)

    def _check_before_lifting(self, task: Task) -> None:
        """At the holding pose the camera sees the object from close by: when that estimate differs
        from the pose the approach was planned for (more than 1.5 cm or 1.5 deg), approach again.

        The lift takes the object as it really stands, so this is what keeps placement errors small.
        An object the executive put down whose estimate has not changed since is not seen yet
        (perception still has where it was before the carry, e.g. when the same object is carried
        again at once): it is lifted where it was put."""
        b = self.beliefs
        stale = task.oid in b.placed and not b.estimate_changed_since_placement(self.known[task.oid])
        fresh = self.object_updates > task.seen_at_arrival and not stale
        if not fresh and self._now - task.arrived_at < CHECK_WAIT_S:
            return
        if stale:
            self.info(f"{task.oid} not seen since it was put down: lifting it where it was put")
            self._lift(True)
            return
        seen = self.known[task.oid].pose
        used = self.belief[task.oid]
        dth = abs(float(wrap_angle(seen[2] - used[2])))
        if (np.hypot(*(seen[:2] - used[:2])) > REFINE_M or dth > REFINE_RAD) and task.refinements < MAX_REFINEMENTS:
            task.refinements += 1
            self.belief[task.oid] = seen.copy()
            self.info(f"{task.oid} seen from close by at {np.round(seen, 3).tolist()}: approaching again")
            self._go(self._holding(task.oid, seen), Phase.GO_HOLD)
            return
        self._lift(True)

    # --- reading a candidate's code ----------------------------------------------------------------
    def _new_candidate(self) -> FloatArray | None:
        if self.robot is None:
            return None
        carried = self._carried_pose() if self.carrying is not None else None
        return new_candidate(self.candidates, self.robot, self.beliefs, self.carrying, carried, self.given_up,
                             self.params.candidate_margin_m)

    def _approach_poses(self, cand: FloatArray) -> list[FloatArray]:
        assert self.world is not None and self.robot is not None
        return approach_poses(self.world, self.robot, self._state(), cand)

    def _start_identify(self) -> None:
        self.pending_identify = None
        cand = self._new_candidate()  # still unrecognized? (the interrupt may have been for a recognition)
        if cand is None or self.world is None or self.robot is None:
            return
        if self.identify_after_carry and self._last_done is not None and not self.beliefs.all_at_goal():
            # seen while carrying, read now that the load is down (the next safe point): the rest of the
            # rearrangement waits for the code, and the selection after it is for the grown set
            oid, where = self._last_done
            self.event("interrupted", id=oid, reason="unrecognized reflector while carrying: read after the transfer",
                       dropped_at=where)
            self.info(f"the rearrangement interrupted after {oid}'s transfer: reading the code of the "
                      f"reflector at ({cand[0]:.2f}, {cand[1]:.2f})")
        self.identify = Identify(cand, self._approach_poses(cand), frozenset(self.known))
        self._identify_next("")

    def _identify_go(self) -> None:
        ident = self.identify
        assert ident is not None
        ident.reached_at = None
        self.phase = Phase.IDENTIFY
        self.info(f"reading the code of the reflector at ({ident.cand[0]:.2f}, {ident.cand[1]:.2f}) from "
                  f"{np.round(ident.poses[0], 3).tolist()}")
        self._send(ident.goal, ident.poses[0])

    def _identify_next(self, why: str) -> None:
        """The next approach pose (the first one when `why` is empty), or give the candidate up."""
        ident = self.identify
        assert ident is not None
        if why and ident.poses:
            ident.poses.pop(0)
        if ident.poses:
            self._identify_go()
            return
        self._end_identify(f"candidate ({ident.cand[0]:.2f}, {ident.cand[1]:.2f}) given up"
                           + (f": {why}" if why else ": no reachable pose in front of it"))

    def _end_identify(self, outcome: str, read: bool = False) -> None:
        ident = self.identify
        assert ident is not None
        if read:
            self.info(outcome)
        else:
            self.given_up.append(ident.cand[:2].copy())
            self.warning(outcome)  # the next goal pre-empts the approach (no cancel to race it)
        self.identify = None
        self.phase = Phase.IDLE

    def _watch_identify(self) -> None:
        ident = self.identify
        assert ident is not None
        new = sorted(set(self.known) - ident.known_before)
        if new:
            # a new object ends the approach either way (the selection is for the grown set); one seen on
            # the way, farther from the strip than the candidate margin, is not the strip's object: the
            # candidate stays new and is read next (field3 seed 3 logged "read the code: A" for C's strip)
            corners = rect_corners(np.array([self.known[i].pose for i in new]),
                                   np.array([self.known[i].size for i in new]))
            at_strip = (point_rect_distance(ident.cand[None, :2], corners) <= self.params.candidate_margin_m).any()
            self._end_identify(f"read the code: {', '.join(new)}" if at_strip else
                               f"recognized {', '.join(new)} on the way, not the object of the reflector at "
                               f"({ident.cand[0]:.2f}, {ident.cand[1]:.2f}): reselecting", read=True)
            return
        now = self._now
        ident.age, ident.last_tick = counted_age(ident.age, ident.last_tick, now), now
        if ident.age > self.params.identify_timeout_s:
            self._end_identify(f"candidate ({ident.cand[0]:.2f}, {ident.cand[1]:.2f}) given up: no code read in "
                               f"{self.params.identify_timeout_s:g} s")
            return
        self._resend_unacked(ident.goal)
        if ident.reached_at is not None and now - ident.reached_at > IDENTIFY_LOOK_S:
            self._identify_next("no code read from there")

    # --- carrying ---------------------------------------------------------------------------------
    def _carried_pose(self) -> FloatArray | None:
        if self.robot is None or self.task is None:
            return None
        return compose(self.robot, inverse(self.known[self.task.oid].holding))

    def _unrecognized_strips(self) -> FloatArray:
        """The candidates no recognized object accounts for: a load is not set down next to them."""
        carried = self._carried_pose() if self.carrying is not None else None
        return unrecognized_strips(self.candidates, self.beliefs, self.carrying, carried,
                                   self.params.candidate_margin_m)

    def _free_placement(self, oid: str, pose: FloatArray) -> bool:
        assert self.world is not None
        return free_placement(self.world, self.order, self.beliefs, self.robot_radius, oid, pose, self.robot,
                              self._unrecognized_strips(), self.unknown_reach)

    def _cancel(self, why: str, then_lower: bool = False) -> None:
        self.info(why)
        if then_lower:
            self.phase = Phase.LOWERING
        if not self.links.cancel_ready:
            if then_lower:
                self._lift(False)
            return
        self._next_request += 1
        if then_lower:
            self._lower_after_cancel.add(self._next_request)
        self._out.append(RequestCancel(self._next_request))

    def _lift(self, up: bool) -> None:
        self.phase = Phase.LIFTING if up else Phase.LOWERING
        self._request_lift(up, LiftKind.TASK)

    def _lift_done(self, up: bool, success: bool | None, message: str) -> None:
        task = self.task
        if task is None:
            return
        if up and success is False and message.strip().endswith(f"already carrying object {task.oid}"):
            # an earlier lift of this object was answered too late (the driver had given up waiting):
            # it is on the lift, so this lift has happened
            self.info(f"the lift already holds {task.oid}: carrying it")
            success, message = True, task.oid
        if not success:
            msg = "no answer" if success is None else message
            if up and task.lift_attempts < self.params.lift_retries:
                task.lift_attempts += 1
                self.info(f"lift refused ({msg}); approaching again")
                latest = self.known[task.oid].pose if task.oid not in self.beliefs.placed else self.belief[task.oid]
                self.belief[task.oid] = latest
                self._go(self._holding(task.oid, latest), Phase.GO_HOLD)
                return
            if not up:
                # the lift still holds the object (the driver may still be busy): try again next tick
                self.lower_refusals += 1
                self.warn("lower", f"lower refused ({msg}); retrying")
                if self.lower_refusals % 5 == 0:
                    self._cancel("cancelling the driver's goal before lowering again")
                self.phase = Phase.LOWER_RETRY
                return
            self._task_failed(f"lift refused: {msg}")
            return
        if up:
            self.carrying = task.oid
            self._go(self._holding(task.oid, task.move.target), Phase.GO_TARGET)
            return
        # lowered: the object is where the target says (the driver brought the robot there), or, set down
        # after a cancel, where the robot came to a stop (it goes on a little after the cancel)
        if task.set_down_here:
            stopped = self._carried_pose()
            if stopped is not None:
                task.move = Move(task.move.obj, stopped, Purpose.TEMPORARY)
        self.carrying = None
        self._carry_failures = 0
        self.lower_refusals = 0
        self.beliefs.put(task.oid, task.move.target, self._now)
        if not task.failed:
            # the state changed: earlier failures say nothing about it. A set-down after a failure
            # does not count: the same move would fail again (e.g. an object not recognized yet in
            # the way), so its count goes on and the move is banned after two failures
            self.failures.clear()
        self.event("task_done", id=task.oid, to=task.move.target, ok=True, purpose=task.purpose.value, message="")
        self._last_done = (task.oid, [float(v) for v in task.move.target])
        self.task = None
        self.phase = Phase.IDLE

    def _task_failed(self, why: str) -> None:
        task = self.task
        assert task is not None
        key = (task.oid, np.round(np.asarray(task.move.target, dtype=np.float64), 6).tobytes())
        self.failures[key] = self.failures.get(key, 0) + 1
        self.warning(f"task {task.oid} -> {np.round(task.move.target, 3).tolist()} failed: {why}")
        self.event("task_done", id=task.oid, to=task.move.target, ok=False, purpose=task.purpose.value, message=why)
        if self.carrying is not None:
            task.failed = True
            self._carry_failures += 1
            if self._carry_failures == 1 and not same_configs(task.move.target, task.source, tol=0.01):
                # undo, as a failed action in the paper leaves the state unchanged: carry the object back
                # to where it was lifted (it stood there, and the way back is the way it came). Setting
                # it down on the way may box in objects that are not recognized yet
                task.move = Move(task.move.obj, task.source.copy(), Purpose.TEMPORARY)
                self._go(self._holding(task.oid, task.move.target), Phase.GO_TARGET)
                return
            # never leave an object on the lift, never drop it where it is not free: set it down here if
            # that is a free placement, else carry it to another free place the planner can reach
            here = self._carried_pose()
            if here is not None and self._free_placement(task.oid, here):
                task.move = Move(task.move.obj, here, Purpose.TEMPORARY)
                self._lift(False)
                return
            if self._carry_failures > 1 and self.world is not None and self.robot is not None:
                target = reachable_temporary(self.world, self.order, self.beliefs, task.oid, self.robot, self.rng,
                                             self._unrecognized_strips(), self.unknown_reach)
                task.move = Move(task.move.obj, target, Purpose.TEMPORARY)
            self._go(self._holding(task.oid, task.move.target), Phase.GO_TARGET)
            return
        self.task = None
        self.phase = Phase.IDLE
        self.reselect = True
