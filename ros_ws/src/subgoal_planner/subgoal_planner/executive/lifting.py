"""Goals, lift requests and their answers, and what happens when a transfer fails.

A failed transfer never leaves an object on the lift, and is never retried unchanged: a carry
blocked by something the driver does not know is banned until an object is recognized (the
undo, a set-down elsewhere, changes nothing about what blocked it), and the place where it was
blocked is remembered so that the strips near it are looked at first (`stuck.Stuck`). Other
failures ban the move after two from the same state (`failures`)."""
from __future__ import annotations

import math

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.world import same_configs

from ..core.rearrange import Move, Purpose
from .commands import LiftKind, RequestCancel
from .placement import free_placement, reachable_temporary, unrecognized_strips
from .reading import Reading
from .task import Phase
from .watchdog import state_key


def move_key(oid: str, target: FloatArray) -> tuple[str, bytes]:
    """A move's key in `failures` and `blocked`: the object and its target rounded to 1e-6."""
    return oid, np.round(np.asarray(target, dtype=np.float64), 6).tobytes()


class Lifting(Reading):
    """Sending goals and lift requests, their answers, failures."""

    def _go(self, pose: FloatArray, phase: Phase) -> None:
        assert self.task is not None
        self.task.goal_age, self.task.last_tick = 0.0, math.inf
        self.phase = phase
        self._send(self.task.goal, pose)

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
        self.watchdog.transfer_done(state_key(self._state(), self.order), self._at_goal_count(), len(self.order),
                                    self._now)
        self.task = None
        self.phase = Phase.IDLE
        if task.aside:
            self.aside_done.add(task.oid)
            self._wait_for_knowledge(f"{task.oid} moved aside: exploration looks behind it")

    def _task_failed(self, why: str, blocked: bool = False) -> None:
        """The transfer failed (`blocked`: the driver was blocked by something it does not know)."""
        task = self.task
        assert task is not None
        key = move_key(task.oid, task.move.target)
        self.failures[key] = self.failures.get(key, 0) + 1
        self.watchdog.transfer_failed()
        if blocked and not task.failed:  # the move itself, not its undo
            self.blocked[key] = why
            # a temporary place has others (a different buffer, chosen at once); a blocked way to a goal
            # or an intermediate goal is explored first
            self.block_pending = task.purpose is not Purpose.TEMPORARY
            where = self._carried_pose() if self.carrying is not None else self.robot
            if where is not None:
                self.blocked_at.append(np.asarray(where[:2], dtype=np.float64).copy())
            self.blocked_at.append(np.asarray(task.move.target[:2], dtype=np.float64).copy())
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
