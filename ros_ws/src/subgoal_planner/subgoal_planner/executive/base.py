"""What every part of the executive's task machine shares: its state (one `__init__`), its output
(log lines, events, goals, lift requests: collected and drained by every `on_*` call and `tick`),
and the few poses everything needs (the believed state, holding poses, where the load is).

The machine is a stack of layers, each a class using only itself and the layers below it:
`MachineBase` -> `reading.Reading` (reflector candidates) -> `lifting.Lifting` (goals, lift requests
and their answers, failed transfers) -> `carrying.Carrying` (watching a transfer under way) ->
`stuck.Stuck` (the watchdog's decisions: looking at a blocker, waiting for exploration, moving an
object aside, giving up) -> `machine.Executive` (inputs, selection, the tick)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from subgoal_common.cspace import GridSpec
from subgoal_common.geometry import FloatArray, compose, inverse
from subgoal_common.objects import RecognizedObject
from subgoal_common.scenario import Scenario
from subgoal_common.world import CSpacePool, World, same_configs

from ..core.library import Library
from ..core.rearrange import Decision, Rearranger
from .beliefs import Beliefs
from .commands import Command, Event, LiftKind, Log, LogLevel, RequestLift, SendGoal, goal_key
from .identify import GoalLink, Identify
from .params import ExecutiveParams
from .placement import unknown_reach
from .task import ACK_S, WARN_PERIOD_S, DriverLinks, Phase, Task
from .watchdog import Watchdog


@dataclass
class Waiting:
    """The executive yields the robot to exploration until something new is known (or exploration
    has ended without it): why, since when, and whether exploration was seen at work meanwhile."""

    reason: str
    since: float
    seen_active: bool = False
    select_after: bool = False  # exploration ended without news: select again (other moves may do)


class MachineBase:
    """The executive's state and output; the layers above add behaviour."""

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
        # moves that ended blocked by something the driver does not know: banned until an object is
        # recognized (a set-down elsewhere does not make them feasible: retried, they fail again)
        self.blocked: dict[tuple[str, bytes], str] = {}
        self.block_pending = False  # a carry to a goal was blocked: look or explore before selecting again
        self.retried_blocked: set[tuple[str, bytes]] = set()  # blocked moves tried again after a look
        self.blocked_at: list[FloatArray] = []  # (x, y) where carries were blocked: strips near them are looked at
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
        self.watchdog = Watchdog()
        self.waiting: Waiting | None = None
        self.exploration: tuple[str, float | None] = ("", None)  # the explorer's state and coverage
        self.aside_done: set[str] = set()  # objects moved aside since an object was last recognized
        self.gave_up: str | None = None  # the mission cannot progress: why (the state says "failed")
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

    # --- poses ----------------------------------------------------------------------------------
    @property
    def known(self) -> dict[str, RecognizedObject]:
        return self.beliefs.known

    @property
    def belief(self) -> dict[str, FloatArray]:
        return self.beliefs.belief

    def _state(self) -> FloatArray:
        return np.array([self.belief[i] for i in self.order])

    def _holding(self, oid: str, obj_pose: FloatArray) -> FloatArray:
        return compose(obj_pose, self.known[oid].holding)

    def _carried_pose(self) -> FloatArray | None:
        if self.robot is None or self.task is None:
            return None
        return compose(self.robot, inverse(self.known[self.task.oid].holding))

    def _wait_for_knowledge(self, reason: str, select_after: bool = False) -> None:
        """Yield the robot to exploration (the state says "idle", waiting for knowledge) until an
        object is recognized or exploration has ended without one (`stuck.Stuck`)."""
        self.waiting = Waiting(reason, self._now, select_after=select_after)
        self.watchdog.decisions += 1
        self.event("watchdog", decision="wait_for_exploration", reason=reason, recognized=sorted(self.known))
        self.info(f"waiting for knowledge ({reason}): the explorer drives")

    def _at_goal_count(self) -> int:
        """Objects believed at their targets."""
        return sum(1 for i in self.known if bool(same_configs(self.belief[i], self.known[i].target)))
