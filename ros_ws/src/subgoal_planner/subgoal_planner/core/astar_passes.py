"""The A* passes of the planner: lazy weighted A* over nodes (candidate indices, object moved last)
with partial expansion, pruned by the best plan so far (`planner`'s docstring states the search)."""
from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from subgoal_common.geometry import FloatArray

from .candidates import static_to_goal
from .plan_types import PlannerSettings
from .transfers import TransferCache

Node = tuple[tuple[int, ...], int]


@dataclass
class _Pass:
    """Outcome of one A* pass."""

    path: list[tuple[int, int, float]] | None  # (object, target index, cost) per step
    cost: float
    lower_bound: float  # min g + h over what is left unexplored (valid for weight 1 pruning), or the cost
    exhausted: bool  # the queue ran empty
    expansions: int
    stopped: bool  # budget ran out


@dataclass
class _Siblings:
    """The children of one (node, object), sorted by their lower-bound f: queued one at a time
    (partial expansion), the next one when the previous one is popped."""

    parent: Node
    obj: int
    to: np.ndarray  # candidate indices, ascending f
    g_lb: FloatArray
    h: FloatArray
    pos: int = 0


class _Search:
    """Lazy weighted A* over nodes (configuration indices, object moved last)."""

    def __init__(self, cache: TransferCache, settings: PlannerSettings,
                 out_of_budget: Callable[[], bool]) -> None:
        self.cache = cache
        self.cands = cache.cands
        self.n = len(self.cands.poses)
        self.settings = settings
        self.out_of_budget = out_of_budget
        goal_holds = [h[g] for h, g in zip(self.cands.holds, self.cands.goal_index, strict=True)]
        # straight-line loaded distance from every candidate of object i to its goal
        self.to_goal = [np.hypot(*(h - gh[None]).T) for h, gh in zip(self.cands.holds, goal_holds, strict=True)]
        if settings.static_heuristic:
            static = static_to_goal(cache.world, self.cands, out_of_budget)
            self.to_goal = [np.maximum(d, s) for d, s in zip(self.to_goal, static, strict=True)]
        rng = np.random.default_rng(settings.seed)
        # a fixed random tie-break per (object, candidate): deterministic for a seed
        self.jitter = [rng.random(len(p)) for p in self.cands.poses]

    def robot_xy(self, idx: tuple[int, ...], last: int) -> FloatArray:
        return np.asarray(self.cache.robot_at(idx, last)[:2], dtype=np.float64)

    def h(self, idx: tuple[int, ...], last: int) -> float:
        """Consistent lower bound of the cost to the goal (module docstring)."""
        loaded = 0.0
        misplaced = False
        for i, k in enumerate(idx):
            if k != self.cands.goal_index[i]:
                misplaced = True
                loaded += float(self.to_goal[i][k])
        if not misplaced:
            return 0.0
        r = self.robot_xy(idx, last)
        others = [j for j in range(self.n) if j != last]
        empty = min(float(math.hypot(*(self.cands.holds[j][idx[j]] - r))) for j in others) if others else 0.0
        return loaded + empty

    def _siblings(self, node: Node, g: float, bound: float,
                  allowed: Sequence[np.ndarray] | None) -> tuple[list[_Siblings], float]:
        """Per movable object the sorted children of `node`; and the least f pruned by `bound`."""
        idx, last = node
        r = self.robot_xy(idx, last)
        gi_all = self.cands.goal_index
        loaded_rest = sum(float(self.to_goal[j][idx[j]]) for j in range(self.n) if idx[j] != gi_all[j])
        out: list[_Siblings] = []
        pruned = math.inf
        for i in range(self.n):
            if i == last:
                continue
            cur_k = idx[i]
            holds = self.cands.holds[i]
            pick = float(math.hypot(*(holds[cur_k] - r)))
            # loaded leg: at least the straight line, and (triangle inequality on the loaded path lengths
            # with no other object, which no other object shortens) the difference of the distances to the goal
            tg = self.to_goal[i]
            gap = np.abs(tg - tg[cur_k]) if math.isfinite(float(tg[cur_k])) else np.zeros(len(tg))
            gap[~np.isfinite(gap)] = 0.0
            lb_edge = pick + np.maximum(np.hypot(*(holds - holds[cur_k][None]).T), gap)
            base = loaded_rest - (float(self.to_goal[i][cur_k]) if cur_k != gi_all[i] else 0.0)
            others = [j for j in range(self.n) if j != i]
            if others:
                oh = np.array([self.cands.holds[j][idx[j]] for j in others])
                empty = np.min(np.hypot(holds[:, None, 0] - oh[None, :, 0], holds[:, None, 1] - oh[None, :, 1]),
                               axis=1)
            else:
                empty = np.zeros(len(holds))
            child_h = base + self.to_goal[i] + empty
            if all(idx[j] == gi_all[j] for j in others):
                child_h[gi_all[i]] = 0.0  # that child is the goal
            g_lb = g + lb_edge
            f = g_lb + child_h
            f[cur_k] = math.inf
            if allowed is not None:
                f[~allowed[i]] = math.inf
            keep = f < bound - 1e-9
            dropped = f[~keep & np.isfinite(f)]
            if len(dropped):
                pruned = min(pruned, float(dropped.min()))
            ks = np.nonzero(keep)[0]
            if not len(ks):
                continue
            order = ks[np.lexsort((self.jitter[i][ks], f[ks]))]
            out.append(_Siblings(node, i, order, g_lb, child_h))
        return out, pruned

    def run(self, weight: float, bound: float, allowed: Sequence[np.ndarray] | None = None) -> _Pass:
        """One pass: A* with f = g + weight * h, nodes with g + h >= bound pruned; with `allowed`
        (per object a mask over its candidates) only those candidates are targets."""
        start_idx = tuple(0 for _ in range(self.n))
        goal_idx = tuple(self.cands.goal_index)
        root: Node = (start_idx, -1)
        h0 = self.h(*root)
        counter = 0
        # entries: (key, tie, g, h, node, siblings or None (an evaluated node))
        heap: list[tuple[float, int, float, float, Node, _Siblings | None]] = [(weight * h0, 0, 0.0, h0, root, None)]
        best_g: dict[Node, float] = {root: 0.0}
        parent: dict[Node, tuple[Node, int, int, float]] = {}
        closed: set[Node] = set()
        expansions = 0
        lb_open = math.inf  # least g + h of what was pruned by the bound

        def push_sib(sib: _Siblings) -> None:
            nonlocal counter
            if sib.pos >= len(sib.to):
                return
            k = int(sib.to[sib.pos])
            idx, _ = sib.parent
            child: Node = ((*idx[:sib.obj], k, *idx[sib.obj + 1:]), sib.obj)
            counter += 1
            hv = float(sib.h[k])
            g_lb = float(sib.g_lb[k])
            heapq.heappush(heap, (g_lb + weight * hv, counter, g_lb, hv, child, sib))

        while heap:
            if self.out_of_budget():
                lb = min([e[2] + e[3] for e in heap] + [lb_open])
                return _Pass(None, math.inf, lb, False, expansions, True)
            _, _, g, hv, node, sib = heapq.heappop(heap)
            if sib is not None:
                sib.pos += 1
                push_sib(sib)  # the next sibling takes this one's place in the queue
                if node in closed:
                    continue
                k = node[0][sib.obj]
                c = self.cache.cost(sib.parent[0], sib.parent[1], sib.obj, k)
                if c is None:
                    continue
                g_real = best_g[sib.parent] + c
                if g_real >= best_g.get(node, math.inf) - 1e-12:
                    continue
                if g_real + hv >= bound - 1e-9:
                    lb_open = min(lb_open, g_real + hv)
                    continue
                best_g[node] = g_real
                parent[node] = (sib.parent, sib.obj, k, c)
                counter += 1
                heapq.heappush(heap, (g_real + weight * hv, counter, g_real, hv, node, None))
                continue
            if node in closed or g > best_g.get(node, math.inf) + 1e-12:
                continue
            closed.add(node)
            if node[0] == goal_idx:
                path: list[tuple[int, int, float]] = []
                cur = node
                while cur in parent:
                    p, i, to, c = parent[cur]
                    path.append((i, to, c))
                    cur = p
                path.reverse()
                rest = [e[2] + e[3] for e in heap] + [lb_open, g]
                return _Pass(path, g, g if weight == 1.0 else min(rest), False, expansions, False)
            expansions += 1
            sibs, pruned = self._siblings(node, g, bound, allowed)
            lb_open = min(lb_open, pruned)
            for s in sibs:
                push_sib(s)
        return _Pass(None, math.inf, lb_open, not math.isfinite(lb_open), expansions, False)
