"""Reading the code of a reflector candidate: the executive's part of identification.

A candidate no recognized object accounts for interrupts a transfer (`carrying.Carrying`): the robot
goes in front of its face and waits for perception to read the code; a candidate that stays unread
from every approach pose is given up. A carry blocked by something the driver does not know makes
the executive look at the strips near where it was blocked, new or not (perception keeps strips of
objects that moved on, so the ones on an object's trace are otherwise not new: the strip of an
object standing where another one stood before is one of them)."""
from __future__ import annotations

import math

import numpy as np
from subgoal_common.geometry import FloatArray, point_rect_distance, rect_corners

from .base import MachineBase
from .identify import IDENTIFY_LOOK_S, Identify, approach_poses, new_candidates
from .placement import unrecognized_candidates
from .task import Phase, counted_age


class Reading(MachineBase):
    """Candidates: which are new, reading one, looking at the blocker of a carry."""

    def _new_candidates(self) -> list[FloatArray]:
        """Every new candidate, nearest first."""
        if self.robot is None:
            return []
        carried = self._carried_pose() if self.carrying is not None else None
        return new_candidates(self.candidates, self.robot, self.beliefs, self.carrying, carried, self.given_up,
                              self.params.candidate_margin_m)

    def _new_candidate(self) -> FloatArray | None:
        found = self._new_candidates()
        return found[0] if found else None

    def _approach_poses(self, cand: FloatArray) -> list[FloatArray]:
        assert self.world is not None and self.robot is not None
        return approach_poses(self.world, self.robot, self._state(), cand)

    def _unread_candidates(self, near: list[FloatArray] | None = None) -> list[FloatArray]:
        """Candidates no recognized object accounts for and not given up, traces counting (a strip on an
        object's trace may be another object's); with `near`, only those within the reach of an unknown
        object (plus the candidate margin) of one of these points. Nearest to the robot first."""
        carried = self._carried_pose() if self.carrying is not None else None
        rows = unrecognized_candidates(self.candidates, self.beliefs, self.carrying, carried,
                                       self.params.candidate_margin_m)
        margin = self.params.candidate_margin_m
        out = []
        for c in rows:
            if any(math.hypot(c[0] - g[0], c[1] - g[1]) <= margin for g in self.given_up):
                continue
            if near is not None and not any(math.hypot(c[0] - p[0], c[1] - p[1]) <= self.unknown_reach + margin
                                            for p in near):
                continue
            out.append(np.asarray(c, dtype=np.float64).copy())
        robot = self.robot if self.robot is not None else np.zeros(3)
        return sorted(out, key=lambda c: math.hypot(c[0] - robot[0], c[1] - robot[1]))

    def _look_at(self, cand: FloatArray, why: str) -> bool:
        """Go read the code of this candidate (False: no pose in front of it is reachable; given up)."""
        if self.world is None or self.robot is None:
            return False
        self.event("look", at=[float(cand[0]), float(cand[1])], reason=why)
        self.info(f"{why}: looking at the reflector at ({cand[0]:.2f}, {cand[1]:.2f})")
        self.identify = Identify(cand, self._approach_poses(cand), frozenset(self.known))
        self._identify_next("")
        return self.phase is Phase.IDENTIFY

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
        self.watchdog.progress(self._now)  # looked: what it showed is known now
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
