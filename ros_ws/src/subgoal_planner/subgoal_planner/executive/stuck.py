"""What the executive does when it is not getting anywhere: the watchdog's decisions.

In order, each only when the one before has nothing to do:
1. a carry blocked by something the driver does not know: look at the reflector strips near where
   it was blocked (every one, new or not), so that the blocker is recognized and the selection is
   for the grown set; the blocked move itself stays banned until an object is recognized;
2. no feasible move, or the watchdog sees a loop (failures or repeated states without progress):
   yield the robot to exploration (the state says "idle" with `waiting`), until an object is
   recognized or exploration has ended without one;
3. exploration ended without anything new near a blocked move: the look changed what is known
   (nothing there), so a blocked move may be tried once more (a second block bans it until an
   object is recognized);
4. exploration ended and the field is not covered: move aside the recognized object whose removal
   opens the most free space to the robot (`aside.aside_move`), and wait for exploration again;
5. nothing left to look at and no object to move aside: end the mission, the state "failed" with
   the reason, the event `gave_up`.
Each decision is an `/executive/events` record (`watchdog`, `look`, `gave_up`)."""
from __future__ import annotations

from ..core.rearrange import Move, Purpose
from .aside import aside_move
from .carrying import Carrying
from .watchdog import Verdict

EXPLORING_STATES = ("exploring", "approaching")  # /exploration/state names of an explorer at work
LOOK_OVER_STATES = ("done", "returning")  # ... of one that has ended its tour
MIN_WAIT_S = 20.0  # s (ROS time) to wait for exploration to start looking before escalating
MAX_WAIT_S = 600.0  # s (ROS time) to wait for exploration at most
COVERED = 0.99  # coverage above which the field counts as covered: nothing hidden to move aside for
MAX_DECISIONS = 6  # watchdog decisions without a new object before the mission is given up


class Stuck(Carrying):
    """The watchdog's decisions (see the module docstring)."""

    def _look_at_blocker(self) -> bool:
        """Step 1: a strip near where a carry was blocked, not looked at yet: go read it; none (left)
        after a blocked carry to a goal: exploration first."""
        if not self.blocked_at:
            return False
        for cand in self._unread_candidates(near=self.blocked_at):
            if self._look_at(cand, "a carry was blocked by something not recognized"):
                return True
        if self.block_pending:
            self.block_pending = False
            self._wait_for_knowledge("a carry was blocked by something not recognized", select_after=True)
            return True
        return False

    def _exploration_over(self, since: float, seen_active: bool) -> bool:
        state, _ = self.exploration
        waited = self._now - since
        if waited > MAX_WAIT_S:
            return True
        if state in LOOK_OVER_STATES or state == "":  # "": no explorer heard of (a unit test, a node left out)
            return seen_active or waited > MIN_WAIT_S
        return False

    def _keep_waiting(self) -> bool:
        """While waiting for knowledge: True to stay idle this tick; escalates when exploration ended
        without anything new."""
        w = self.waiting
        if w is None:
            return False
        if self.exploration[0] in EXPLORING_STATES:
            w.seen_active = True
        if not self._exploration_over(w.since, w.seen_active):
            return True
        self.waiting = None
        if w.select_after and not self._retry_blocked(w.reason):
            # after a blocked carry: other moves (another series, another buffer) may do; the selection
            # says "no feasible move" when none does, and that wait escalates
            self.event("watchdog", decision="select_again", reason=w.reason)
            return False
        if not w.select_after:
            self._escalate(w.reason)
        return True

    def _escalate(self, reason: str) -> None:
        """Exploration ended without a new object: an unread strip, an object aside, or give up."""
        for cand in self._unread_candidates():
            if self._look_at(cand, f"{reason}; exploration found nothing new"):
                return
        if self._retry_blocked(reason):
            return
        _, cov = self.exploration
        if (cov is None or cov < COVERED) and self.world is not None and self.robot is not None:
            move = aside_move(self.world, self.order, self.beliefs, self.robot_radius, self.robot, self.rng,
                              self._unrecognized_strips(), self.unknown_reach, self.aside_done | {
                                  self.carrying or ""})
            if move is not None:
                oid = self.order[move.obj]
                self.watchdog.decisions += 1
                self.event("watchdog", decision="move_aside", id=oid, to=move.target, opens_cells=move.gain,
                           reason=reason, coverage=cov)
                self.info(f"{reason}: moving {oid} aside to {[round(float(v), 3) for v in move.target]} so that "
                          f"exploration can look behind it ({move.gain} cells open to the robot)")
                self._start_task(Move(move.obj, move.target, Purpose.TEMPORARY), aside=True)
                return
        covered = "field not covered" if cov is not None and cov < COVERED else "field covered"
        self._give_up(f"{reason}; exploration found nothing new ({covered}"
                      + (f", {cov:.1%}" if cov is not None else "") + "), no reflector left to read and no "
                      "recognized object whose move opens the field")

    def _retry_blocked(self, reason: str) -> bool:
        """Blocked moves not tried again yet: the look found nothing there, so once more (False: none)."""
        again = [k for k in self.blocked if k not in self.retried_blocked]
        if not again:
            return False
        for k in again:
            del self.blocked[k]
            self.retried_blocked.add(k)
        ids = sorted({k[0] for k in again})
        self.event("watchdog", decision="retry_after_look", reason=reason, ids=ids)
        self.info(f"{reason}; nothing found where {', '.join(ids)} was blocked: trying once more")
        return True

    def _watchdog_decides(self, verdict: Verdict) -> None:
        """The watchdog sees a loop: stop trying, yield to exploration (or give up after MAX_DECISIONS)."""
        if self.watchdog.decisions >= MAX_DECISIONS:
            self._give_up(f"{verdict.reason}, after {self.watchdog.decisions} decisions without a new object")
            return
        self.watchdog.decided(self._now)
        # exploration first, then the selection again (a long plan may be one): the count of decisions
        # without a new object bounds it
        self._wait_for_knowledge(f"watchdog: {verdict.reason}", select_after=True)

    def _give_up(self, reason: str) -> None:
        self.gave_up = reason
        self.event("gave_up", reason=reason, recognized=sorted(self.known), at_goal=self._at_goal_count())
        self.warning(f"giving up the mission: {reason}")
