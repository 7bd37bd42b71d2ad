"""Local search on a plan (a list of transfers on the candidate set), every candidate plan costed again
from the start by the shared `TransferCache` (so whatever it returns replays under `World.transfer`):
- structure: two moves of one object merged (straight to the later target at the first move, or the
  first move dropped); two neighbouring moves of different objects swapped (first improvement);
- buffers: for each temporary move, the `buffers` temporaries of that object that are cheapest on
  static geodesics (from where it stood, to its goal, and on to the next pick) are all costed and the
  best taken (best improvement in that move's neighbourhood);
- ruin and recreate (`recreate`): the moves of one to three objects taken out and put back one
  object at a time (its temporary moves dropped, or one temporary move kept), each at the cheapest
  feasible position; a temporary move added in front of a move that it makes cheaper.
Bounded by the number of plans costed and by the caller's budget (path queries or time).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from subgoal_common.geometry import FloatArray

from .geodesic import StaticFields
from .transfers import TransferCache

Step = tuple[int, int, float]  # (object, target candidate index, cost)
# the room a transfer needs, as disks: centres (P, 2) and radii (P,) (the robot along its paths, sample
# points of the carried object)
Corridor = tuple[FloatArray, FloatArray]


def plan_cost(steps: Sequence[Step]) -> float:
    return float(sum(c for *_, c in steps))


class LocalSearch:
    """The moves of the module docstring over plans of one `TransferCache`."""

    def __init__(self, cache: TransferCache, out_of_budget: Callable[[], bool], fields: StaticFields,
                 buffers: int = 25) -> None:
        self.cache = cache
        self.cands = cache.cands
        self.n = len(self.cands.poses)
        self.out_of_budget = out_of_budget
        self.fields = fields
        self.buffers = buffers
        gi = self.cands.goal_index
        self.goal_hold = np.array([self.cands.holds[i][gi[i]] for i in range(self.n)]).reshape(-1, 2)
        self.trials = 0

    @staticmethod
    def config_before(steps: Sequence[Step], t: int, i: int) -> int:
        """Object i's candidate index before step t."""
        for j in range(t - 1, -1, -1):
            if steps[j][0] == i:
                return steps[j][1]
        return 0

    def recost(self, steps: Sequence[Step]) -> list[Step] | None:
        """The steps costed again from the start (memoised); None if one is infeasible, moves an object
        to where it stands, or they do not end at the goal."""
        idx, last = tuple(0 for _ in range(self.n)), -1
        out: list[Step] = []
        for i, to, _ in steps:
            if to == idx[i]:
                return None
            c = self.cache.cost(idx, last, i, to)
            if c is None:
                return None
            out.append((i, to, c))
            idx, last = (*idx[:i], to, *idx[i + 1:]), i
        return out if idx == tuple(self.cands.goal_index) else None

    def compact(self, steps: list[Step]) -> list[Step]:
        """Consecutive moves of one object merged into one (or dropped when the object ends where it
        was) wherever the shorter plan is feasible and cheaper."""
        changed = True
        while changed:
            changed = False
            for t in range(len(steps) - 1):
                i = steps[t][0]
                if steps[t + 1][0] != i:
                    continue
                before = self.config_before(steps, t, i)
                final = steps[t + 1][1]
                trial = steps[:t] + ([] if final == before else [(i, final, 0.0)]) + steps[t + 2:]
                got = self.recost(trial)
                if got is not None and plan_cost(got) < plan_cost(steps) - 1e-12:
                    steps, changed = got, True
                    break
        return steps

    def _structural(self, plan: list[Step]) -> list[list[Step]]:
        out: list[list[Step]] = []
        T = len(plan)
        for s1 in range(T):
            k = plan[s1][0]
            nxt = next((u for u in range(s1 + 1, T) if plan[u][0] == k), None)
            if nxt is not None:
                out.append([*plan[:s1], (k, plan[nxt][1], 0.0), *plan[s1 + 1:nxt], *plan[nxt + 1:]])
                if s1 > 0:
                    out.append(plan[:s1] + plan[s1 + 1:])
        for s1 in range(T - 1):
            if plan[s1][0] != plan[s1 + 1][0]:
                out.append([*plan[:s1], plan[s1 + 1], plan[s1], *plan[s1 + 2:]])
        return out

    def buffer_options(self, plan: Sequence[Step], s1: int, limit: int) -> list[int]:
        """The `limit` candidates of step s1's object (its goal among them: the temporary move then goes
        straight there) cheapest on static geodesics: from where it stands to the buffer, from the
        buffer to its goal, and from the buffer to the next pick."""
        k, to1, _ = plan[s1]
        holds = self.cands.holds[k]
        before = self.config_before(plan, s1, k)
        ts = np.array([t for t in range(len(holds)) if t not in (to1, before)], dtype=np.int64)
        if not len(ts):
            return []
        score = (self.fields.dists(holds[before], holds[ts]) + self.fields.dists(self.goal_hold[k], holds[ts]))
        if s1 + 1 < len(plan):
            j = plan[s1 + 1][0]
            cur_j = self.config_before(plan, s1 + 1, j)
            score = score + self.fields.dists(self.cands.holds[j][cur_j], holds[ts])
        return [int(t) for t in ts[np.argsort(score, kind="stable")[:limit]]]

    def _try(self, cand: list[Step], max_trials: int) -> list[Step] | None:
        if self.trials >= max_trials or self.out_of_budget():
            return None
        self.trials += 1
        return self.recost(cand)

    def improve(self, steps: list[Step], max_trials: int) -> list[Step]:
        """Descend with the narrow neighbourhood first (structural moves and the 3 best buffers per
        temporary move, first improvement: cheap steps while much is to gain), then with the wide one
        (every move's `buffers` best buffers costed, the best kept), until neither helps or
        `max_trials` plans were costed."""
        best = list(steps)
        self.trials = 0
        for wide in (False, True):
            best = self._descend(best, max_trials, wide)
        return best

    def _descend(self, best: list[Step], max_trials: int, wide: bool) -> list[Step]:
        improved = True
        while improved and self.trials < max_trials and not self.out_of_budget():
            improved = False
            cands = list(self._structural(best))
            if not wide:
                for s1 in range(len(best)):
                    k, to1, _ = best[s1]
                    if to1 != self.cands.goal_index[k]:
                        cands += [[*best[:s1], (k, t, 0.0), *best[s1 + 1:]] for t in self.buffer_options(best, s1, 3)]
            for cand in cands:
                got = self._try(cand, max_trials)
                if got is not None and plan_cost(got) < plan_cost(best) - 1e-9:
                    best, improved = got, True
                    break
            if improved or not wide:
                continue
            for s1 in range(len(best)):
                k, to1, _ = best[s1]
                if to1 == self.cands.goal_index[k]:
                    continue
                top: list[Step] | None = None
                for t in self.buffer_options(best, s1, self.buffers):
                    got = self._try([*best[:s1], (k, t, 0.0), *best[s1 + 1:]], max_trials)
                    if got is not None and plan_cost(got) < plan_cost(top if top is not None else best) - 1e-9:
                        top = got
                if top is not None:
                    best, improved = top, True
                    break
        return best

    # --- ruin and recreate ----------------------------------------------------------------------------
    def reinsert(self, plan: list[Step], k: int, moves: list[int]) -> list[Step] | None:
        """Object k's moves `moves` (candidate indices, the last its goal) put into `plan` (which has
        none of k's moves) one after the other, each at the cheapest position after the previous one
        where the whole plan is feasible."""
        cur = list(plan)
        lo = 0
        for m, to in enumerate(moves):
            last = m == len(moves) - 1
            best: tuple[float, int, list[Step]] | None = None
            for pos in range(lo, len(cur) + 1):
                cand = [*cur[:pos], (k, to, 0.0), *cur[pos:]]
                # before k's last move only the prefix is costed: the rest still misses k's later moves
                got = self._try(cand, 1 << 60) if last else self._prefix(cand, pos + 1)
                if got is None:
                    continue
                c = plan_cost(got)
                if best is None or c < best[0] - 1e-9:
                    best = (c, pos, cand if not last else got)
                if self.out_of_budget():
                    break
            if best is None:
                return None
            cur, lo = best[2], best[1] + 1
        return self.recost(cur)

    def _prefix(self, steps: Sequence[Step], upto: int) -> list[Step] | None:
        """The first `upto` steps costed (None if one is infeasible)."""
        idx, last = tuple(0 for _ in range(self.n)), -1
        out: list[Step] = []
        for i, to, _ in steps[:upto]:
            if to == idx[i]:
                return None
            c = self.cache.cost(idx, last, i, to)
            if c is None:
                return None
            out.append((i, to, c))
            idx, last = (*idx[:i], to, *idx[i + 1:]), i
        return out

    def recreate(self, steps: list[Step], rng: np.random.Generator, rounds: int, max_trials: int) -> list[Step]:
        """Ruin and recreate: `rounds` times, take out the moves of 1-3 random objects (those with a
        temporary move more likely) and put them back (`reinsert`): straight to the goal, or with one
        temporary move (its old buffer, or the cheapest by geodesics); keep the result when cheaper,
        then polish it with `improve`."""
        best = list(steps)
        gi = self.cands.goal_index
        for _ in range(rounds):
            if self.out_of_budget():
                break
            movers = sorted({i for i, _, _ in best})
            if not movers:
                break
            temp = [i for i in movers if sum(1 for j, _, _ in best if j == i) > 1]
            weights = np.array([3.0 if i in temp else 1.0 for i in movers])
            size = min(len(movers), 1 + int(rng.integers(3)))
            ruin = [int(x) for x in rng.choice(movers, size=size, replace=False, p=weights / weights.sum())]
            cur: list[Step] | None = [s for s in best if s[0] not in ruin]
            for k in ruin:
                if cur is None:
                    break
                own = [to for i, to, _ in best if i == k and to != gi[k]]
                options = [[gi[k]]] + [[t, gi[k]] for t in own[:1]]
                got_best: list[Step] | None = None
                for moves in options:
                    got = self.reinsert(cur, k, moves)
                    if got is not None and (got_best is None or plan_cost(got) < plan_cost(got_best)):
                        got_best = got
                cur = got_best
            if cur is not None and plan_cost(cur) < plan_cost(best) - 1e-9:
                best = self.improve(cur, max_trials)
        return best
