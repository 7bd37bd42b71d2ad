"""The executive's decisions, as pure logic: which object to carry where next, for the objects
recognized so far (Section IV of the paper).

One recognized object: carry it to its goal. Two or more: select, among the library's series
whose goal state is the recognized set, the nearest intermediate goal that a direct planned
transition reaches, and follow that series, carrying objects straight to the farthest goal of
the series a single transition reaches. A change of the recognized set reselects. The caller
executes one move at a time and asks again, so a new object can interrupt between any two moves.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.world import TransferStatus, World, same_configs

from .execute import farthest_transition, plan_transition, plan_with_detour
from .library import Library, LibraryError, Selection, set_key


def canonical_order(library: Library, ids: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """`ids` sorted in the library's object order (unknown ids last, in their given order)."""
    order = list(library.header["objects"])
    return tuple(sorted(ids, key=lambda i: order.index(i) if i in order else len(order)))


class Purpose(Enum):
    """Why an object is moved."""

    GOAL = "goal"
    INTERMEDIATE = "intermediate"
    TEMPORARY = "temporary"


@dataclass(frozen=True)
class Move:
    """Carry object `obj` (index into the rearranger's objects) to `target`."""

    obj: int
    target: FloatArray
    purpose: Purpose


def move_key(move: Move) -> tuple[int, bytes]:
    """Identity of a move for failure bookkeeping."""
    return move.obj, np.round(np.asarray(move.target, dtype=np.float64), 6).tobytes()


class DecisionKind(Enum):
    """What the rearranger decided."""

    DONE = "done"  # every object is at its goal
    DIRECT = "direct"  # straight to the goals (one object, or no series for this set)
    LIBRARY = "library"  # following a selected series
    DETOUR = "detour"  # a temporary move first, then straight on
    STUCK = "stuck"  # no feasible move found this time


@dataclass(frozen=True)
class Decision:
    """The next move (None when done or stuck) and how it was found."""

    kind: DecisionKind
    move: Move | None
    selection: Selection | None = None
    reselected: bool = False
    series_index: int | None = None  # the intermediate goal the move heads for
    reason: str = ""


class Rearranger:
    """Decides moves for a fixed recognized set; build a new one when the set changes.

    With a library, the world's objects must be in the library's object order (`canonical_order`).
    """

    def __init__(self, world: World, goals: FloatArray, library: Library | None, rng: np.random.Generator,
                 candidates: int = 32, lookahead: int | None = None) -> None:
        self.world = world
        self.ids = world.ids
        self.goals = np.asarray(goals, dtype=np.float64).reshape(-1, 3)
        self.library = library if library is not None and len(self.ids) >= 2 else None
        if self.library is not None:
            if tuple(self.ids) != canonical_order(self.library, self.ids):
                raise ValueError(f"objects {self.ids} are not in the library's order {self.library.header['objects']}")
            if set_key(self.ids) not in self.library.sets:
                self.library = None
        self.rng = rng
        self.candidates = candidates
        # how many goals past the next one a transition may reach at most (None: to the series' end).
        # Each further goal costs a planned transition; long series of many objects make that slow
        self.lookahead = lookahead
        self.selection: Selection | None = None
        # the transition under way: goal index, objects still to carry, the state expected now
        self._pending: tuple[int, list[int], FloatArray] | None = None

    def _purpose(self, i: int, target: FloatArray) -> Purpose:
        return Purpose.GOAL if same_configs(target, self.goals[i]) else Purpose.INTERMEDIATE

    def decide(self, state: FloatArray, robot: FloatArray,
               banned: set[tuple[int, bytes]] | None = None) -> Decision:
        """The next move from the believed object configurations `state` and robot pose.

        `banned` holds moves (object, target rounded to 1e-6 as bytes: `move_key`) that failed in
        reality: a decision that would repeat one becomes a temporary move of another kind."""
        decision = self._decide(np.asarray(state, dtype=np.float64), robot)
        if banned and decision.move is not None and move_key(decision.move) in banned:
            self._pending = None
            alt = self._detour_or_stuck(np.asarray(state, dtype=np.float64), robot, self.goals, None,
                                        avoid=decision.move.obj)
            return alt
        return decision

    def _decide(self, state: FloatArray, robot: FloatArray) -> Decision:
        if same_configs(state, self.goals).all():
            return Decision(DecisionKind.DONE, None, self.selection, reason="every object is at its goal")
        if self.library is not None:
            decision = self._follow(state, robot)
            if decision is not None:
                return decision
        every = np.arange(len(state))
        order = plan_transition(self.world, state, robot, self.goals, every)
        if order is not None:
            i = order[0]
            return Decision(DecisionKind.DIRECT, Move(i, self.goals[i], Purpose.GOAL), self.selection,
                            reason="straight to the goals")
        return self._detour_or_stuck(state, robot, self.goals, None)

    def _continue(self, state: FloatArray, robot: FloatArray) -> Decision | None:
        """The next object of the transition under way, if the state is as expected and it is feasible."""
        if self._pending is None or self.selection is None:
            return None
        b, order, expected = self._pending
        self._pending = None
        if not order or not same_configs(state, expected).all():
            return None
        i = order[0]
        target = self.selection.series.states[b][i]
        res = self.world.transfer(state, robot, i, target)
        if res.status is not TransferStatus.DONE:
            return None
        self._pending = (b, order[1:], res.state)
        return Decision(DecisionKind.LIBRARY, Move(i, target, self._purpose(i, target)), self.selection, False, b,
                        reason=f"series {self.selection.series_id}: towards intermediate goal {b} "
                               f"of {len(self.selection.series) - 1}")

    def _follow(self, state: FloatArray, robot: FloatArray) -> Decision | None:
        assert self.library is not None
        cont = self._continue(state, robot)
        if cont is not None:
            return cont
        reselected = False
        if self.selection is None or self._position(state) is None:
            self.selection = self._select(state, robot)
            reselected = True
        sel = self.selection
        if sel is None:
            return None
        series = sel.series
        at = self._position(state)
        if at is None and not reselected:
            self.selection = sel = self._select(state, robot)
            reselected = True
            if sel is None:
                return None
            series = sel.series
        start = sel.index if at is None else at + 1
        if start >= len(series):
            return None  # at the series' goal: nothing left to follow
        last = None if self.lookahead is None else start + self.lookahead
        found = farthest_transition(self.world, state, robot, series.states, start, last)
        if found is None:
            return self._detour_or_stuck(state, robot, series.states[start], start, reselected)
        b, order = found
        i = order[0]
        target = series.states[b][i]
        expected = state.copy()
        expected[i] = target
        self._pending = (b, order[1:], expected)
        return Decision(DecisionKind.LIBRARY, Move(i, target, self._purpose(i, target)), sel, reselected, b,
                        reason=f"series {sel.series_id}: towards intermediate goal {b} of {len(series) - 1}")

    def _position(self, state: FloatArray) -> int | None:
        """Index of the last goal of the selected series that the state equals (None: off the series)."""
        if self.selection is None:
            return None
        hits = np.nonzero(same_configs(self.selection.series.states, state[None]).all(axis=1))[0]
        return int(hits[-1]) if len(hits) else None

    def _select(self, state: FloatArray, robot: FloatArray) -> Selection | None:
        """The nearest intermediate goal reachable by a direct transition (else the nearest)."""
        assert self.library is not None
        try:
            cands = self.library.candidates(self.ids, state, self.candidates)
        except LibraryError:
            return None
        every = np.arange(len(state))
        for cand in cands:
            if plan_transition(self.world, state, robot, cand.series.states[cand.index], every, first=True) is not None:
                return cand
        return cands[0] if cands else None

    def _detour_or_stuck(self, state: FloatArray, robot: FloatArray, target: FloatArray, index: int | None,
                         reselected: bool = False, avoid: int | None = None) -> Decision:
        moves = plan_with_detour(self.world, state, robot, target, self.rng) if avoid is None else None
        if moves is None and avoid is None:
            # an object already where it should be may be what blocks the others (it stands on a
            # holding pose or in the only way): it goes aside and comes back
            at_target = np.nonzero(same_configs(state, target))[0]
            if 0 < len(at_target) < len(state):
                moves = plan_with_detour(self.world, state, robot, target, self.rng, movers=at_target)
        if moves is not None:
            i, conf = moves[0]
            if index is not None and self.selection is not None:
                # the rest of the detour's plan is what made it feasible: carry it out next. Off the
                # series after the temporary move, a fresh selection would plan another detour, towards
                # another goal, and the robot could shuffle one object from one temporary place to the next
                expected = state.copy()
                expected[i] = conf
                self._pending = (index, [k for k, _ in moves[1:]], expected)
            return Decision(DecisionKind.DETOUR, Move(i, conf, Purpose.TEMPORARY), self.selection, reselected, index,
                            reason="a temporary move clears the way")
        # the paper's fallback: a random feasible action of a task that is not at its target
        todo = np.nonzero(~same_configs(state, target))[0]
        if avoid is not None:  # a move of this object failed in reality: move another one out of its way
            todo = np.array([i for i in range(len(state)) if i != avoid], dtype=np.int64)
            if not len(todo):
                return Decision(DecisionKind.STUCK, None, self.selection, reselected, index,
                                reason="the only object's move failed (something not recognized may be in the way)")
        # then, as the paper's trial and error does, any task: an object at its target may block the rest
        others = np.setdiff1d(np.arange(len(state)), np.append(todo, [] if avoid is None else [avoid]))
        for tasks in (todo, others):
            for _ in range(64 if len(tasks) else 0):
                i = int(tasks[self.rng.integers(len(tasks))])
                conf = self.world.random_temporary(i, self.rng)
                if self.world.transfer(state, robot, i, conf).status is TransferStatus.DONE:
                    return Decision(DecisionKind.DETOUR, Move(i, conf, Purpose.TEMPORARY), self.selection,
                                    reselected, index, reason="a random temporary move (no planned transition found)")
        return Decision(DecisionKind.STUCK, None, self.selection, reselected, index,
                        reason="no feasible move found")
