"""Watching a transfer under way: the approach, the close look before lifting, the carry, the check
that the robot stands at the target before lowering, and what interrupts it (a new object, a
reflector candidate of an object not recognized yet).

Every new candidate counts, not only the nearest: one standing at the carry's target sends the load
back (a nearer one elsewhere must not hide it), and the others are read one after the other once the
load is down."""
from __future__ import annotations

import math

import numpy as np
from subgoal_common.geometry import FloatArray, point_rect_distance, rect_corners, wrap_angle

from ..core.rearrange import Move, Purpose
from .lifting import Lifting
from .task import (
    CHECK_WAIT_S,
    MAX_REFINEMENTS,
    MAX_TARGET_RESENDS,
    REFINE_M,
    REFINE_RAD,
    VERIFY_FRESH_S,
    VERIFY_TIMEOUT_S,
    Phase,
    Task,
    counted_age,
)


class Carrying(Lifting):
    """One transfer from its start to its set-down."""

    def _start_task(self, move: Move, aside: bool = False) -> None:
        oid = self.order[move.obj]
        self._last_done = None
        self.task = Task(move=move, oid=oid, source=self.belief[oid].copy(), purpose=move.purpose, aside=aside)
        self.event("task_started", id=oid, **{"from": self.task.source}, to=move.target, purpose=move.purpose.value)
        self.info(f"task: carry {oid} to {np.round(move.target, 3).tolist()} ({move.purpose.value})")
        self._go(self._holding(oid, self.belief[oid]), Phase.GO_HOLD)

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

    def _watch_candidates(self, task: Task) -> bool:
        """A new candidate during the transfer: read it (before lifting: at once; carrying: after the
        transfer), or carry the load back when one stands at the target. True: the task was redirected."""
        found = self._new_candidates()
        if not found:
            return False
        # a load is not set down for a candidate: where the robot would stand, with objects not
        # recognized yet around, is unknown (set down mid-way, it broke every library series in two
        # demo runs), so it is read after the transfer, unless an object stands at the target
        blocking = [c for c in found if self._at_target(c, task)] if (
            self.phase is Phase.GO_TARGET and not task.failed) else []
        cand = blocking[0] if blocking else found[0]
        self.pending_identify = cand
        self.identify_now = self.phase is not Phase.GO_TARGET and bool(self._approach_poses(cand))
        self.identify_after_carry = self.phase is Phase.GO_TARGET and not blocking
        where = f"a reflector of an unrecognized object at ({cand[0]:.2f}, {cand[1]:.2f})"
        if blocking:
            self._carry_back(task, where)
            return True
        self.info(f"{where}: interrupting to read its code" if self.identify_now else
                  f"{where}: reading its code after this transfer")
        return False

    def _watch_task(self) -> None:
        task = self.task
        assert task is not None
        if self.phase is Phase.LOWER_RETRY:
            self._lift(False)
            return
        if self.phase is Phase.VERIFYING:
            self._verify_target(task)
            return
        watch = (self.params.interrupt_on_candidates and self.pending_identify is None and not self.pending_interrupt
                 and self.phase in (Phase.GO_HOLD, Phase.CHECKING, Phase.GO_TARGET))
        if watch and self._watch_candidates(task):
            return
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
