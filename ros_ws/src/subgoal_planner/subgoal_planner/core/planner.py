"""A rearrangement planner: a plan of transfers (object, target configuration) from a state and a
robot pose to a goal state, costed exactly as `World.transfer` measures them (empty and loaded
robot travel). Beyond the paper (its future work 1): the planner's plan is a time series of states
that `acquire` (eqs. 1-6) backtracks unchanged into a series of intermediate goals.

The search space ("the candidate set", stated): every object stands at its configuration in the
start state, at its goal configuration, or at a temporary configuration on a square lattice of
`spacing` metres over the field's free space, at the 4 headings 0, pi/2, pi, 3pi/2 (lattice points
snapped to cell centres, where the object lies inside the field clear of static obstacles and its
holding pose is usable: `World.placeable`, `World.liftable`). With `avoid_goals`, temporaries that
overlap another object's goal footprint are left out. An object is never moved twice in a row (one
move would do). A node is (the objects' configurations, the object moved last): the robot stands at
that object's holding pose.

Search: A* with lazy edge evaluation (each successor is queued with a straight-line lower bound of
its transfer cost, the real `World.transfer` is run only when it is popped; memoised), heuristic =
sum over misplaced objects of the straight-line loaded distance between holding poses, plus the
straight-line empty travel to the nearest object the robot may lift next. The heuristic is
consistent, so with weight 1 the first goal popped is optimal on the candidate set (`EXACT`);
the smallest f left in the queue is a lower bound of the optimum when the search stops early.
Passes: weighted A* on small subsets of the temporaries first (a first plan fast: weight 3 with the
4 least interfering temporaries per object, then 2 with 8, 1.5 with 16), then weight 1 on the whole
set; every pass is pruned by the best plan so far and reuses the memoised transfers. `EXACT` runs
the passes to the end (evaluation cap only): optimal on the candidate set. `ANYTIME` stops at the
time budget with the best plan so far and a lower bound. Hand-written (no library we know does
rearrangement with these costs); the heap is `heapq`.
"""
from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from subgoal_common.geometry import FloatArray, rect_corners, wrap_angle
from subgoal_common.world import TransferStatus, World, same_config, same_configs

__all__ = [
    "CandidateSet",
    "Mode",
    "NoPlanReason",
    "Plan",
    "PlanStatus",
    "PlanStep",
    "PlannerSettings",
    "TransferCache",
    "candidate_set",
    "plan_rearrangement",
]


class PlanStatus(Enum):
    """How planning ended."""

    OPTIMAL = "optimal"  # a plan, optimal on the candidate set (an exact pass finished)
    FEASIBLE = "feasible"  # a plan, optimality not proven within the budget
    NO_PLAN = "no_plan"  # proven: no plan exists on the candidate set (see `reason`)
    BUDGET = "budget"  # the budget ran out before any plan was found (not a proof)


class NoPlanReason(Enum):
    """Why there is no plan (with PlanStatus.NO_PLAN, or BUDGET)."""

    NONE = "none"
    BAD_INPUT = "bad_input"  # shapes or values of the inputs are wrong
    GOAL_OVERLAP = "goal_overlap"  # two goal configurations overlap
    GOAL_UNUSABLE = "goal_unusable"  # a goal configuration is off the free space or cannot be held
    OBJECT_ALONE = "object_alone"  # even with every other object removed, an object cannot reach its goal
    NO_FIRST_MOVE = "no_first_move"  # no object can be moved anywhere from the start
    EXHAUSTED = "exhausted"  # every node reachable on the candidate set was searched
    BUDGET = "budget"  # time or evaluation budget spent


class Mode(Enum):
    """Which search to run."""

    EXACT = "exact"  # A* with weight 1 only
    ANYTIME = "anytime"  # a first plan fast, then better ones until the budget or optimality
    AUTO = "auto"  # EXACT when the set is small (`PlannerSettings.exact_max_objects`), else ANYTIME


@dataclass(frozen=True)
class PlannerSettings:
    """Parameters of the planner (defaults: the values the benchmarks report)."""

    spacing: float = 0.5  # m, lattice of temporary positions
    avoid_goals: bool = True  # no temporary overlapping another object's goal footprint
    mode: Mode = Mode.AUTO
    exact_max_objects: int = 3  # AUTO: exact search up to this many objects
    time_budget: float = 10.0  # s of wall time (anytime passes and the exact search alike)
    max_evaluations: int = 200_000  # World.transfer calls at most (a machine-independent budget)
    # the passes before the last one: (weight, temporaries per object; 0 = all), each pruned by the best
    # plan so far; the last pass is always (1.0, all): it proves optimality when it ends
    passes: tuple[tuple[float, int], ...] = ((3.0, 4), (2.0, 8), (1.5, 16))
    mask_cache: int = 4096  # states whose C-space masks the World keeps while planning
    seed: int = 0  # tie-breaking among equal keys (a deterministic function of it)
    # loaded part of the heuristic from paths among the static obstacles only (object alone): one path
    # query per candidate, far tighter than straight lines around walls
    static_heuristic: bool = True

    def problems(self) -> list[str]:
        """What is wrong with these settings (empty when usable)."""
        out = []
        if not (math.isfinite(self.spacing) and self.spacing > 0):
            out.append(f"spacing must be > 0 m, got {self.spacing}")
        if not (self.time_budget > 0):
            out.append(f"time_budget must be > 0 s, got {self.time_budget}")
        if self.max_evaluations <= 0:
            out.append(f"max_evaluations must be > 0, got {self.max_evaluations}")
        if any(not (w >= 1.0) or k < 0 for w, k in self.passes):
            out.append(f"passes must be (weight >= 1, temporaries >= 0), got {self.passes}")
        return out


@dataclass(frozen=True)
class PlanStep:
    """One transfer of the plan: carry object `obj` to `target`, at `cost` metres of robot travel."""

    obj: int
    target: FloatArray
    cost: float
    temporary: bool  # the target is not the object's goal


@dataclass(frozen=True)
class Plan:
    """The planner's answer. `steps` is empty unless a plan was found (status OPTIMAL or FEASIBLE)."""

    status: PlanStatus
    start: FloatArray  # (N, 3)
    robot: FloatArray  # (3,)
    goal: FloatArray  # (N, 3)
    steps: tuple[PlanStep, ...] = ()
    cost: float = math.inf  # m, sum of the steps' costs
    lower_bound: float = 0.0  # m, no plan on the candidate set costs less
    reason: NoPlanReason = NoPlanReason.NONE
    detail: str = ""  # one line for people
    evaluations: int = 0  # World.transfer calls made (memo misses)
    expansions: int = 0
    passes: tuple[tuple[float, float], ...] = ()  # (weight, cost of the best plan after the pass)
    time_s: float = 0.0
    candidates: int = 0  # temporary configurations per object (mean)
    holding: FloatArray | None = field(default=None, repr=False)  # (N, 3) holding offsets, for robots()

    @property
    def ok(self) -> bool:
        return self.status in (PlanStatus.OPTIMAL, PlanStatus.FEASIBLE)

    def __len__(self) -> int:
        return len(self.steps)

    def states(self) -> FloatArray:
        """The time series f(0..T) of the plan (T = number of transfers): what `acquire` takes."""
        out = [np.array(self.start, dtype=np.float64)]
        for st in self.steps:
            nxt = out[-1].copy()
            nxt[st.obj] = st.target
            out.append(nxt)
        return np.stack(out)

    def robots(self) -> FloatArray:
        """Robot poses f(0..T): the start pose, then the holding pose after every set-down."""
        from subgoal_common.geometry import compose

        out = [np.array(self.robot, dtype=np.float64)]
        for st in self.steps:
            assert self.holding is not None
            out.append(compose(np.asarray(st.target, dtype=np.float64), self.holding[st.obj]))
        return np.stack(out)

    def summary(self) -> str:
        """One line for people."""
        if self.ok:
            temps = sum(s.temporary for s in self.steps)
            return (f"{self.status.value}: {len(self.steps)} transfers ({temps} temporary), {self.cost:.2f} m "
                    f"(lower bound {self.lower_bound:.2f} m), {self.evaluations} transfers evaluated, "
                    f"{self.time_s:.2f} s")
        return f"{self.status.value} ({self.reason.value}): {self.detail}"


# --- candidate set ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class CandidateSet:
    """Per object its configurations: index 0 = start, `goal_index[i]` = goal, then temporaries."""

    poses: tuple[FloatArray, ...]  # per object (K_i, 3)
    holds: tuple[FloatArray, ...]  # per object (K_i, 2) holding-pose positions
    goal_index: tuple[int, ...]

    @property
    def temporaries(self) -> float:
        """Mean number of temporary configurations per object."""
        return float(np.mean([len(p) - 2 + (g == 0) for p, g in zip(self.poses, self.goal_index, strict=True)]))


def lattice_temporaries(world: World, i: int, spacing: float, avoid: FloatArray | None = None,
                        avoid_sizes: FloatArray | None = None,
                        memo: dict[tuple[float, ...], bool] | None = None) -> FloatArray:
    """Temporary configurations (K, 3) of object i: lattice points `spacing` apart (snapped to cell
    centres) x 4 headings where the object lies clear of static obstacles and can be lifted; none
    overlapping the rectangles `avoid` (poses (E, 3), sizes (E, 2))."""
    c = world.grid.cell
    xs = np.unique((np.floor(np.arange(spacing / 2, world.grid.width, spacing) / c) + 0.5) * c)
    ys = np.unique((np.floor(np.arange(spacing / 2, world.grid.height, spacing) / c) + 0.5) * c)
    out: list[FloatArray] = []
    for k in range(4):
        free = world.placeable(i, k)
        if not len(free):
            continue
        keys = {(round(float(x) / c), round(float(y) / c)) for x, y in free}
        heading = float(wrap_angle(k * math.pi / 2))
        for y in ys:
            for x in xs:
                if (round(float(x) / c), round(float(y) / c)) not in keys:
                    continue
                pose = np.array([x, y, heading])
                if avoid is not None and avoid_sizes is not None and len(avoid) and _overlaps_any(
                        pose, world.sizes[i], avoid, avoid_sizes):
                    continue
                key = (*_shape_key(world, i), float(x), float(y), float(k))
                ok = memo.get(key) if memo is not None else None
                if ok is None:
                    ok = world.liftable(i, pose)
                    if memo is not None:
                        memo[key] = ok
                if ok:
                    out.append(pose)
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def _shape_key(world: World, i: int) -> tuple[float, ...]:
    """Objects of the same size and holding offset share their liftable temporaries."""
    return tuple(round(float(v), 9) for v in (*world.sizes[i], *world.holdings[i]))


def _overlaps_any(pose: FloatArray, size: FloatArray, poses: FloatArray, sizes: FloatArray) -> bool:
    """Whether rectangle (pose, size) overlaps any of the rectangles (separating axis test)."""
    a = rect_corners(pose[None], size).reshape(4, 2)
    for p, s in zip(poses, sizes, strict=True):
        b = rect_corners(p[None], s).reshape(4, 2)
        if _sat_overlap(a, b):
            return True
    return False


def _sat_overlap(a: FloatArray, b: FloatArray, eps: float = 1e-9) -> bool:
    for poly in (a, b):
        for k in range(4):
            e = poly[(k + 1) % 4] - poly[k]
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() <= pb.min() + eps or pb.max() <= pa.min() + eps:
                return False
    return True


def candidate_set(world: World, start: FloatArray, goal: FloatArray, spacing: float,
                  avoid_goals: bool = True) -> CandidateSet:
    """The stated candidate set (module docstring) for these start and goal states."""
    poses: list[FloatArray] = []
    holds: list[FloatArray] = []
    gidx: list[int] = []
    n = len(start)
    memo: dict[tuple[float, ...], bool] = {}
    for i in range(n):
        others = [j for j in range(n) if j != i]
        temps = lattice_temporaries(world, i, spacing, goal[others] if avoid_goals else None,
                                    world.sizes[others] if avoid_goals else None, memo)
        keep = [t for t in temps if not same_config(t, start[i]) and not same_config(t, goal[i])]
        same = same_config(start[i], goal[i])
        rows = [start[i]] + ([] if same else [goal[i]]) + keep
        arr = np.array(rows, dtype=np.float64).reshape(-1, 3)
        poses.append(arr)
        hold = np.array([world.holding_pose(i, p)[:2] for p in arr]).reshape(-1, 2)
        holds.append(hold)
        gidx.append(0 if same else 1)
    return CandidateSet(tuple(poses), tuple(holds), tuple(gidx))


def parking_subsets(world: World, cands: CandidateSet, start: FloatArray, goal: FloatArray,
                    k: int) -> list[np.ndarray]:
    """Per object a mask over its candidates: start, goal and the `k` temporaries that interfere
    least (clear of every other object's start and goal footprint grown by the robot's diameter,
    then by the smallest detour start -> temporary -> goal). Used by the first anytime passes:
    a small set finds a first plan fast, the full set improves it."""
    n = len(cands.poses)
    margin = 2.0 * world.robot_radius
    out: list[np.ndarray] = []
    for i in range(n):
        poses = cands.poses[i]
        holds = cands.holds[i]
        mask = np.zeros(len(poses), dtype=bool)
        mask[0] = True
        mask[cands.goal_index[i]] = True
        temps = np.array([t for t in range(len(poses)) if not mask[t]], dtype=np.int64)
        if not len(temps):
            out.append(mask)
            continue
        others = [j for j in range(n) if j != i]
        rects = np.concatenate([start[others], goal[others]]) if others else np.zeros((0, 3))
        sizes = np.concatenate([world.sizes[others], world.sizes[others]]) + margin if others else np.zeros((0, 2))
        clear = np.array([not _overlaps_any(poses[t], world.sizes[i], rects, sizes) for t in temps], dtype=bool)
        gh = holds[cands.goal_index[i]]
        detour = np.hypot(*(holds[temps] - holds[0][None]).T) + np.hypot(*(holds[temps] - gh[None]).T)
        order = temps[np.lexsort((detour, ~clear))]
        mask[order[:k]] = True
        out.append(mask)
    return out


def static_to_goal(world: World, cands: CandidateSet,
                   out_of_time: Callable[[], bool] | None = None) -> list[FloatArray]:
    """Per object and candidate the loaded path length to its goal with no other object in the
    field (inf where even that is impossible: such a candidate is useless). More obstacles only
    lengthen shortest paths, so this is a lower bound of the loaded travel (up to the grid
    planner's own 0.1 % tie-break tolerance). Past `out_of_time` the rest is 0 (the straight line
    then stands alone in the heuristic)."""
    out: list[FloatArray] = []
    for i in range(len(cands.poses)):
        solo = world.subset([i])
        goal_hold = world.holding_pose(i, cands.poses[i][cands.goal_index[i]])
        d = np.zeros(len(cands.poses[i]))
        for k, pose in enumerate(cands.poses[i]):
            if k == cands.goal_index[i] or (out_of_time is not None and out_of_time()):
                continue
            plan = solo.plan_carry(0, world.holding_pose(i, pose), goal_hold, pose[None])
            d[k] = plan.length / (1.0 + world.config.tie_break) if plan.ok else math.inf
        out.append(d)
    return out


# --- memoised transfers -----------------------------------------------------------------------------


class TransferCache:
    """Memoised transfer costs on the candidate set, one per planning problem (shared by the passes
    of an anytime search).

    `World.transfer` is the sum of two legs that depend on less than the whole node: the empty leg
    on (every object's configuration, robot pose, object), the loaded leg on (the other objects'
    configurations, object, from, to). Each leg is planned once, by the same `World.plan_empty` /
    `World.plan_carry` calls (with the same smoothing) that `World.transfer` makes, so the sum is
    the distance `World.transfer` returns and infeasible exactly when it is (checked in the tests).
    """

    def __init__(self, world: World, cands: CandidateSet, robot: FloatArray) -> None:
        self.world = world
        self.cands = cands
        self.robot = np.asarray(robot, dtype=np.float64)
        self.empty: dict[tuple[tuple[int, ...], int, int], float | None] = {}
        self.loaded: dict[tuple[tuple[int, ...], int, int, int], float | None] = {}
        self.evaluations = 0  # path queries made (memo misses)

    def state(self, idx: tuple[int, ...]) -> FloatArray:
        return np.array([self.cands.poses[i][k] for i, k in enumerate(idx)], dtype=np.float64)

    def robot_at(self, idx: tuple[int, ...], last: int) -> FloatArray:
        if last < 0:
            return self.robot
        return self.world.holding_pose(last, self.cands.poses[last][idx[last]])

    def cost(self, idx: tuple[int, ...], last: int, i: int, to: int) -> float | None:
        """Cost of carrying object i to its candidate `to` from node (idx, last); None: infeasible."""
        lkey = ((*idx[:i], -1, *idx[i + 1:]), i, idx[i], to)
        loaded = self.loaded.get(lkey, -1.0)
        if loaded is None:
            return None
        ekey = (idx, last, i)
        empty = self.empty.get(ekey, -1.0)
        if empty is None:
            return None
        state: FloatArray | None = None
        if loaded is not None and loaded < 0:
            state = self.state(idx)
            self.evaluations += 1
            plan = self.world.plan_carry(i, self.world.holding_pose(i, state[i]),
                                         self.world.holding_pose(i, self.cands.poses[i][to]), state)
            loaded = plan.length if plan.ok else None
            self.loaded[lkey] = loaded
            if loaded is None:
                return None
        if empty is not None and empty < 0:
            state = self.state(idx) if state is None else state
            self.evaluations += 1
            plan = self.world.plan_empty(self.robot_at(idx, last), self.world.holding_pose(i, state[i]), state)
            empty = plan.length if plan.ok else None
            self.empty[ekey] = empty
            if empty is None:
                return None
        assert loaded is not None and empty is not None
        return empty + loaded


# --- the search -------------------------------------------------------------------------------------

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


def _quick_no_plan(world: World, start: FloatArray, robot: FloatArray, goal: FloatArray,
                   cands: CandidateSet) -> tuple[NoPlanReason, str] | None:
    """Certificates of infeasibility that take a few path queries."""
    n = len(start)
    for i in range(n):
        for j in range(i + 1, n):
            if _overlaps_any(goal[i], world.sizes[i], goal[j][None], world.sizes[j][None]):
                return NoPlanReason.GOAL_OVERLAP, f"the goals of {world.ids[i]} and {world.ids[j]} overlap"
    alone_state = np.zeros((0, 3))
    del alone_state
    for i in range(n):
        if same_config(start[i], goal[i]):
            continue
        if not world.liftable(i, goal[i]):
            return NoPlanReason.GOAL_UNUSABLE, f"{world.ids[i]} could not be set down at its goal {goal[i].tolist()}"
        solo = world.subset([i])
        hold = world.holding_pose(i, start[i])
        res = solo.transfer(start[i][None], hold, 0, goal[i])
        if res.status is not TransferStatus.DONE:
            return NoPlanReason.OBJECT_ALONE, (f"{world.ids[i]} cannot be carried from {start[i].tolist()} to its goal "
                                               f"even with every other object removed")
    return None


def plan_rearrangement(world: World, start: FloatArray, robot: FloatArray, goal: FloatArray,
                       settings: PlannerSettings | None = None,
                       clock: Callable[[], float] = time.perf_counter) -> Plan:
    """A plan of transfers from `start` (robot at `robot`) to `goal`, objects in the world's order."""
    settings = settings or PlannerSettings()
    t0 = clock()
    start = np.asarray(start, dtype=np.float64)
    robot = np.asarray(robot, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    n = world.n_objects

    def fail(status: PlanStatus, reason: NoPlanReason, detail: str, **kw: object) -> Plan:
        return Plan(status, start, robot, goal, reason=reason, detail=detail, time_s=clock() - t0,
                    holding=world.holdings, **kw)  # type: ignore[arg-type]

    if start.shape != (n, 3) or goal.shape != (n, 3) or robot.shape != (3,):
        return fail(PlanStatus.NO_PLAN, NoPlanReason.BAD_INPUT,
                    f"shapes start {start.shape}, goal {goal.shape}, robot {robot.shape}; expected ({n}, 3), (3,)")
    if not (np.isfinite(start).all() and np.isfinite(goal).all() and np.isfinite(robot).all()):
        return fail(PlanStatus.NO_PLAN, NoPlanReason.BAD_INPUT, "non-finite values in start, goal or robot")
    bad = settings.problems()
    if bad:
        return fail(PlanStatus.NO_PLAN, NoPlanReason.BAD_INPUT, "; ".join(bad))
    if same_configs(start, goal).all():
        return Plan(PlanStatus.OPTIMAL, start, robot, goal, (), 0.0, 0.0, time_s=clock() - t0,
                    holding=world.holdings)
    cands = candidate_set(world, start, goal, settings.spacing, settings.avoid_goals)
    quick = _quick_no_plan(world, start, robot, goal, cands)
    if quick is not None:
        return fail(PlanStatus.NO_PLAN, quick[0], quick[1], candidates=int(cands.temporaries))
    cache = TransferCache(world, cands, robot)
    old_cache_size = world.mask_cache_size
    world.mask_cache_size = max(old_cache_size, settings.mask_cache)
    mode = settings.mode
    if mode is Mode.AUTO:
        mode = Mode.EXACT if n <= settings.exact_max_objects else Mode.ANYTIME
    deadline = math.inf if mode is Mode.EXACT else t0 + settings.time_budget

    def out_of_budget() -> bool:
        return cache.evaluations >= settings.max_evaluations or clock() > deadline

    try:
        search = _Search(cache, settings, out_of_budget)
        best: list[tuple[int, int, float]] | None = None
        best_cost = math.inf
        lower = search.h(tuple(0 for _ in range(n)), -1)
        passes: list[tuple[float, float]] = []
        expansions = 0
        optimal = False
        exhausted = False
        schedule = [*settings.passes, (1.0, 0)]
        for w, k in schedule:
            allowed = parking_subsets(world, cands, start, goal, k) if k > 0 else None
            res = search.run(w, best_cost, allowed)
            expansions += res.expansions
            if res.path is not None:
                best, best_cost = res.path, res.cost
            passes.append((w, best_cost))
            if allowed is None and w == 1.0:
                lower = max(lower, min(res.lower_bound, best_cost))
            if res.stopped:
                break
            if allowed is None and w == 1.0:
                optimal = best is not None
                exhausted = best is None and res.exhausted
                break
    finally:
        world.mask_cache_size = old_cache_size
    elapsed = clock() - t0
    if best is None:
        root = tuple(0 for _ in range(n))
        if exhausted:
            if all(cache.empty.get((root, -1, i), -1.0) is None for i in range(n)):
                return fail(PlanStatus.NO_PLAN, NoPlanReason.NO_FIRST_MOVE,
                            "no object can be moved anywhere on the candidate set from the start",
                            evaluations=cache.evaluations, expansions=expansions, candidates=int(cands.temporaries))
            return fail(PlanStatus.NO_PLAN, NoPlanReason.EXHAUSTED,
                        f"every state reachable on the candidate set ({cands.temporaries:.0f} temporaries per object, "
                        f"spacing {settings.spacing} m) was searched: none is the goal",
                        evaluations=cache.evaluations, expansions=expansions, candidates=int(cands.temporaries))
        return fail(PlanStatus.BUDGET, NoPlanReason.BUDGET,
                    f"no plan within {settings.time_budget} s / {settings.max_evaluations} transfer evaluations",
                    lower_bound=lower, evaluations=cache.evaluations, expansions=expansions,
                    candidates=int(cands.temporaries))
    steps = tuple(PlanStep(i, cands.poses[i][to].copy(), c, to != cands.goal_index[i]) for i, to, c in best)
    return Plan(PlanStatus.OPTIMAL if optimal else PlanStatus.FEASIBLE, start, robot, goal, steps, best_cost,
                best_cost if optimal else min(lower, best_cost), NoPlanReason.NONE, "", cache.evaluations,
                expansions, tuple(passes), elapsed, int(cands.temporaries), world.holdings)
