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
from subgoal_common.geometry import FloatArray, compose, inverse, rect_corners, wrap_angle
from subgoal_common.world import OFF_GRID, TransferStatus, World, same_config, same_configs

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
    # a greedy first plan (`_FirstPlan`: goal dependency order, blockers to buffers) before the A* passes;
    # its cost prunes them. Off: the passes alone (as before issue 16's first-plan work)
    first_plan: bool = True
    improve_trials: int = 2000  # local search on the first plan: candidate plans costed at most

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
    # (weight, cost of the best plan after the pass); weight 0: the greedy first plan
    passes: tuple[tuple[float, float], ...] = ()
    time_s: float = 0.0
    candidates: int = 0  # temporary configurations per object (mean)
    holding: FloatArray | None = field(default=None, repr=False)  # (N, 3) holding offsets, for robots()
    first_s: float = math.nan  # s from the call to the first plan found (nan: none)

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
        heading = float(wrap_angle(k * math.pi / 2))
        # lattice points whose cell key (rounded x / c, y / c, as Python's round does) is a free cell's
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        span = 1 << 20
        free_keys = np.round(free[:, 0] / c).astype(np.int64) * span + np.round(free[:, 1] / c).astype(np.int64)
        keys = np.round(pts[:, 0] / c).astype(np.int64) * span + np.round(pts[:, 1] / c).astype(np.int64)
        pts = pts[np.isin(keys, free_keys)]
        grid = np.column_stack([pts, np.full(len(pts), heading)])
        if avoid is not None and avoid_sizes is not None and len(avoid):
            grid = grid[~_overlaps_many(grid, world.sizes[i], avoid, avoid_sizes)]
        for pose in grid:
            key = (*_shape_key(world, i), float(pose[0]), float(pose[1]), float(k))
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
    return bool(_overlaps_many(np.asarray(pose, dtype=np.float64)[None], size, poses, sizes)[0])


def _overlaps_many(poses: FloatArray, size: FloatArray, rects: FloatArray, sizes: FloatArray,
                   eps: float = 1e-9) -> np.ndarray:
    """Per rectangle (poses (M, 3), one size) whether it overlaps any of `rects` (E, 3) with `sizes`
    (E, 2): the separating axis test of `_sat_overlap`, vectorised (the candidate set tests a few
    hundred poses against every goal)."""
    m = len(poses)
    if not m or not len(rects):
        return np.zeros(m, dtype=bool)
    a = rect_corners(np.asarray(poses, dtype=np.float64), np.asarray(size, dtype=np.float64)).reshape(m, 4, 2)
    b = rect_corners(np.asarray(rects, dtype=np.float64), np.asarray(sizes, dtype=np.float64)).reshape(-1, 4, 2)

    def normals(c: FloatArray) -> FloatArray:
        e = np.roll(c, -1, axis=-2) - c
        return np.stack([-e[..., 1], e[..., 0]], axis=-1)

    na, nb = normals(a), normals(b)
    # axes of a: projections of a (M, 4 axes, 4 corners) and of b (M, E, 4, 4)
    pa = np.einsum("mad,mcd->mac", na, a)
    pb = np.einsum("mad,ecd->meac", na, b)
    sep = ((pa.max(-1)[:, None] <= pb.min(-1) + eps) | (pb.max(-1) <= pa.min(-1)[:, None] + eps)).any(-1)
    # axes of b
    qb = np.einsum("ead,ecd->eac", nb, b)
    qa = np.einsum("ead,mcd->meac", nb, a)
    sep |= ((qa.max(-1) <= qb.min(-1)[None] + eps) | (qb.max(-1)[None] <= qa.min(-1) + eps)).any(-1)
    return np.asarray((~sep).any(axis=1))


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
        clear = ~_overlaps_many(poses[temps], world.sizes[i], rects, sizes)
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


# --- the first plan ---------------------------------------------------------------------------------

Step = tuple[int, int, float]  # (object, target candidate index, cost)
# the room a transfer needs, as disks: centres (P, 2) and radii (P,) (the robot along its paths, sample
# points of the carried object)
Corridor = tuple[FloatArray, FloatArray]


class _FirstPlan:
    """A first feasible plan, built greedily (after TRLB-style tabletop rearrangement planners): the
    objects go to their goals in the order of the goal dependency graph (i before j when j at its
    goal blocks i's way to its own); a transfer that is infeasible is made feasible by moving its
    blockers (the fewest objects whose removal makes it feasible, found by feasibility-only path
    queries) to buffers from the candidate set (cheap, off the pending transfer's path, off the
    others' holding poses), recursively when a blocker is itself blocked. Every transfer is costed
    and checked by the shared `TransferCache`, so the plan replays exactly under `World.transfer`.
    Not complete: when it gets stuck it returns None and the A* passes remain."""

    def __init__(self, cache: TransferCache, out_of_budget: Callable[[], bool], max_depth: int | None = None,
                 buffer_tries: int = 4) -> None:
        self.cache = cache
        self.world = cache.world
        self.feas = cache.world.feasibility_view()
        self.cands = cache.cands
        self.n = len(self.cands.poses)
        self.out_of_budget = out_of_budget
        self.max_depth = self.n + 1 if max_depth is None else max_depth
        self.buffer_tries = buffer_tries
        self.idx = [0] * self.n
        self.last = -1
        self.steps: list[Step] = []
        gi = self.cands.goal_index
        self.goal_pose = np.array([self.cands.poses[i][gi[i]] for i in range(self.n)]).reshape(-1, 3)
        self.goal_hold = np.array([self.cands.holds[i][gi[i]] for i in range(self.n)]).reshape(-1, 2)
        self.half_diag = np.hypot(self.world.sizes[:, 0], self.world.sizes[:, 1]) / 2.0
        self.margin = self.world.clearance + self.world.grid.cell
        self.blocks = self._goal_dependencies()

    # state ------------------------------------------------------------------------------------------
    def state(self) -> FloatArray:
        return self.cache.state(tuple(self.idx))

    def robot(self) -> FloatArray:
        return np.asarray(self.cache.robot_at(tuple(self.idx), self.last), dtype=np.float64)

    def placed(self, i: int) -> bool:
        return self.idx[i] == self.cands.goal_index[i]

    def do(self, i: int, to: int) -> bool:
        """Carry i to its candidate `to` if that transfer is feasible now (costed by the cache)."""
        c = self.cache.cost(tuple(self.idx), self.last, i, to)
        if c is None:
            return False
        self.steps.append((i, to, c))
        self.idx[i] = to
        self.last = i
        return True

    def feasible(self, state: FloatArray, robot: FloatArray, i: int, target: FloatArray) -> bool:
        self.cache.evaluations += 1
        return self.feas.transfer(state, robot, i, target).status is TransferStatus.DONE

    # the goal dependency graph --------------------------------------------------------------------
    def _goal_dependencies(self) -> list[set[int]]:
        """blocks[i]: the objects j whose loaded way to their goal is cut when i stands at its goal
        (every other object removed): j goes to its goal before i. j's way starts at its start, or,
        where that overlaps i's goal or is j's goal already, at j's temporary nearest to its start
        that does not overlap i's goal (a reference in the open)."""
        n = self.n
        out: list[set[int]] = [set() for _ in range(n)]
        sizes = self.world.sizes
        for j in range(n):
            poses = self.cands.poses[j]
            dest_j = self.world.holding_pose(j, self.goal_pose[j])
            temps = np.arange(len(poses))
            temps = temps[(temps != 0) & (temps != self.cands.goal_index[j])]
            near_first = temps[np.argsort(np.hypot(*(poses[temps, :2] - poses[0, :2][None]).T), kind="stable")]
            for i in range(n):
                if i == j:
                    continue
                ref: int | None = 0 if not self.placed(j) else None
                if ref is not None and _overlaps_any(self.goal_pose[i], sizes[i], poses[0][None], sizes[j][None]):
                    ref = None
                if ref is None:
                    clear = ~_overlaps_many(poses[near_first], sizes[j], self.goal_pose[i][None], sizes[i][None])
                    if not clear.any():
                        continue
                    ref = int(near_first[int(np.argmax(clear))])
                state = np.full((n, 3), OFF_GRID)
                state[:, 2] = 0.0
                state[i] = self.goal_pose[i]
                state[j] = poses[ref]
                self.cache.evaluations += 1
                if not self.feas.plan_carry(j, self.world.holding_pose(j, poses[ref]), dest_j, state).ok:
                    out[i].add(j)
        return out

    def agenda(self) -> list[int]:
        """Misplaced objects, those whose goal blocks no misplaced object first (then by how many
        misplaced objects their goal blocks, then by index)."""
        mis = [i for i in range(self.n) if not self.placed(i)]
        return sorted(mis, key=lambda i: (sum(not self.placed(j) for j in self.blocks[i]), i))

    # the construction -----------------------------------------------------------------------------
    def run(self) -> list[Step] | None:
        guard = 0
        while not all(self.placed(i) for i in range(self.n)):
            guard += 1
            if guard > 4 * self.n + 8 or self.out_of_budget():
                return None
            agenda = self.agenda()
            for i in agenda:
                if self.achieve(i, self.cands.goal_index[i], 0, frozenset(), []):
                    break
                # its blockers may need i itself out of the way (objects one behind the other in a
                # dead end): park i, then try again
                if i == agenda[0] and self.park(i, 1, frozenset(), []) and self.achieve(
                        i, self.cands.goal_index[i], 0, frozenset(), []):
                    break
            else:
                return None
        return self.compact()

    def achieve(self, i: int, to: int, depth: int, protect: frozenset[int],
                corridors: list[Corridor]) -> bool:
        """Carry i to candidate `to`, first moving aside what blocks it (not the `protect`ed objects)."""
        for _ in range(3):
            if self.do(i, to):
                return True
            if depth >= self.max_depth or self.out_of_budget():
                return False
            found = self.blockers(i, to, protect | {i})
            if found is None:
                return False
            blockers, mine = found
            for k in blockers:
                if not self.park(k, depth + 1, protect | {i}, [*corridors, *mine]):
                    return False
        return self.do(i, to)

    def _near(self, poses: FloatArray, k: int, corridors: Sequence[Corridor]) -> np.ndarray:
        """Per pose (M, 3) whether object k there stands in any corridor: within the clearance of one
        of its disks (the robot along the paths, sample points of the carried object)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(poses), dtype=bool)
        half = self.world.sizes[k] / 2.0
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        for pts, radius in corridors:
            if not len(pts):
                continue
            d = pts[None, :, :] - poses[:, None, :2]  # (M, P, 2)
            u = np.abs(d[..., 0] * c[:, None] + d[..., 1] * s[:, None]) - half[0]
            v = np.abs(-d[..., 0] * s[:, None] + d[..., 1] * c[:, None]) - half[1]
            dist = np.hypot(np.maximum(u, 0.0), np.maximum(v, 0.0))
            out |= (dist < radius[None] + self.margin).any(axis=1)
        return out

    def _corridor(self, i: int, empty: FloatArray | None, loaded: FloatArray | None) -> Corridor:
        """The disks of a transfer of i along these (unsmoothed, cell by cell) paths, every second
        point: the robot's, and on the loaded path 9 sample points of the carried object (corners,
        edge midpoints, centre) with half their spacing as radius. Of the empty path only the last
        half metre counts: after a blocker is parked the robot starts from somewhere else, but it still
        has to come to i's holding pose."""
        r = self.world.robot_radius
        centres: list[FloatArray] = []
        radii: list[FloatArray] = []
        if empty is not None:
            empty = empty[-max(2, int(round(0.5 / self.world.grid.cell))):]
        for path in (empty, loaded):
            if path is not None and len(path):
                pts = np.asarray(path, dtype=np.float64)[::2, :2]
                centres.append(pts)
                radii.append(np.full(len(pts), r))
        if loaded is not None and len(loaded):
            hx, hy = self.world.sizes[i] / 2.0
            local = np.array([[a, b, 0.0] for a in (-hx, 0.0, hx) for b in (-hy, 0.0, hy)])
            objs = compose(np.asarray(loaded, dtype=np.float64)[::2], inverse(self.world.holdings[i]))
            pts = compose(np.repeat(objs, len(local), axis=0), np.tile(local, (len(objs), 1)))[:, :2]
            centres.append(pts)
            radii.append(np.full(len(pts), max(hx, hy) / 2.0))
        if not centres:
            return np.zeros((0, 2)), np.zeros(0)
        return np.concatenate(centres), np.concatenate(radii)

    def blockers(self, i: int, to: int, protect: frozenset[int]
                 ) -> tuple[list[int], list[Corridor]] | None:
        """The fewest objects (not protected) whose removal makes carrying i to `to` feasible, and the
        paths of that transfer without them (corridors to keep clear); None if removing all fails."""
        state, robot = self.state(), self.robot()
        target = self.cands.poses[i][to]
        movable = [k for k in range(self.n) if k not in protect]
        tiers = [[k for k in movable if not self.placed(k)], movable]
        for tier in tiers if tiers[0] != tiers[1] else tiers[:1]:
            if not tier:
                continue
            removed = state.copy()
            removed[tier] = (OFF_GRID, OFF_GRID, 0.0)
            if not self.feasible(removed, robot, i, target):
                continue
            self.cache.evaluations += 2
            hold = self.world.holding_pose(i, state[i])
            empty = self.world.plan_empty(robot, hold, removed, smooth=False)
            loaded = self.world.plan_carry(i, hold, self.world.holding_pose(i, target), removed, smooth=False)
            mine = [self._corridor(i, empty.poses if empty.ok else None, loaded.poses if loaded.ok else None)]
            out = list(tier)
            near = [k for k in tier if self._near(state[k], k, mine)[0]]
            far = [k for k in tier if k not in near]
            if far:  # those off the paths most likely block nothing: back all at once
                trial = removed.copy()
                trial[far] = state[far]
                if self.feasible(trial, robot, i, target):
                    removed = trial
                    out = near
            # then one at a time, the farthest from the robot first (the nearest are moved first anyway)
            for k in sorted(out, key=lambda k: -float(np.hypot(*(state[k][:2] - robot[:2])))):
                if len(out) == 1:
                    break
                trial = removed.copy()
                trial[k] = state[k]
                if self.feasible(trial, robot, i, target):
                    removed = trial
                    out = [x for x in out if x != k]
            # the nearest to the robot moved first
            out.sort(key=lambda k: float(np.hypot(*(state[k][:2] - robot[:2]))))
            return out, mine
        return None

    def park(self, k: int, depth: int, protect: frozenset[int], corridors: list[Corridor]) -> bool:
        """Move blocker k to a buffer: its goal when that blocks no misplaced object, else the
        cheapest temporaries off the corridors, off the other objects, their holding poses and goals."""
        state, robot = self.state(), self.robot()
        poses, holds = self.cands.poses[k], self.cands.holds[k]
        cur = self.idx[k]
        others = [j for j in range(self.n) if j != k]
        size = self.world.sizes[k]
        ts = np.array([t for t in range(len(poses)) if t != cur], dtype=np.int64)
        if not len(ts):
            return False
        # straight-line travel: to k, to the buffer, and later from the buffer to k's goal
        cost = (float(np.hypot(*(holds[cur] - robot[:2]))) + np.hypot(*(holds[ts] - holds[cur][None]).T)
                + np.hypot(*(holds[ts] - self.goal_hold[k][None]).T))
        ok = ~_overlaps_many(poses[ts], size, state[others], self.world.sizes[others])
        # other objects' holding poses (now and at their goals) under the buffer: heavy penalty
        pts = np.concatenate([np.array([self.world.holding_pose(j, state[j])[:2] for j in others]).reshape(-1, 2),
                              self.goal_hold[[j for j in others if not self.placed(j)]].reshape(-1, 2)])
        grow = size + 2.0 * (self.world.robot_radius + self.margin)
        penalty = np.zeros(len(ts))
        if len(pts):
            dots = np.column_stack([pts, np.zeros(len(pts))])
            penalty += 10.0 * _overlaps_many(poses[ts], grow, dots, np.full((len(dots), 2), 1e-3))
        # another object's goal footprint (only when avoid_goals is off can a temporary overlap one), or
        # the buffer's own holding pose next to one (k could not be lifted there once that object is placed)
        mis = [j for j in others if not self.placed(j)]
        if mis:
            penalty += 10.0 * _overlaps_many(poses[ts], size, self.goal_pose[mis], self.world.sizes[mis])
            reach = 2.0 * (self.world.robot_radius + self.margin)
            dots = np.column_stack([holds[ts], np.zeros(len(ts))])
            penalty += 10.0 * _overlaps_many(dots, np.array([reach, reach]), self.goal_pose[mis],
                                             self.world.sizes[mis])
        gi = self.cands.goal_index[k]
        goal_ok = all(self.placed(j) for j in self.blocks[k])
        score = cost + penalty - np.where((ts == gi) & goal_ok, 1e3, 0.0)
        score[(ts == gi) & ~goal_ok] += 1e3
        # in a corridor of a pending transfer (it would block it again): tried after all others
        score += 1e4 * self._near(poses[ts], k, corridors)
        tries = 0
        for m in np.argsort(score, kind="stable"):
            if not ok[m]:
                continue
            if self.achieve(k, int(ts[m]), depth, protect, corridors):
                return True
            tries += 1
            # at most `buffer_tries` buffers per parking
            if tries >= self.buffer_tries or self.out_of_budget():
                return False
        return False

    def compact(self) -> list[Step]:
        """The plan with consecutive moves of one object merged into one (or dropped when the object
        ends where it was) wherever the shorter plan is feasible and cheaper."""
        steps = list(self.steps)
        changed = True
        while changed:
            changed = False
            for t in range(len(steps) - 1):
                i = steps[t][0]
                if steps[t + 1][0] != i:
                    continue
                before = self._config_before(steps, t, i)
                final = steps[t + 1][1]
                trial = steps[:t] + ([] if final == before else [(i, final, 0.0)]) + steps[t + 2:]
                got = self.recost(trial)
                if got is not None and sum(c for *_, c in got) < sum(c for *_, c in steps) - 1e-12:
                    steps, changed = got, True
                    break
        return steps

    def improve(self, steps: list[Step], max_trials: int) -> list[Step]:
        """Local search on a plan (first improvement, every candidate plan costed again by `recost`):
        for two moves of one object, go straight to the later target at the first move, or skip the
        first move; another buffer for a temporary move (the few cheapest by straight lines, goal leg
        included); two neighbouring moves of different objects swapped. Until no move helps, the
        budget runs out or `max_trials` plans were costed."""
        best = list(steps)
        best_cost = sum(c for *_, c in best)
        trials = 0

        def neighbours(plan: list[Step]) -> list[list[Step]]:
            out: list[list[Step]] = []
            T = len(plan)
            for s1 in range(T):
                k, to1, _ = plan[s1]
                nxt = next((u for u in range(s1 + 1, T) if plan[u][0] == k), None)
                if nxt is not None:
                    to2 = plan[nxt][1]
                    out.append([*plan[:s1], (k, to2, 0.0), *plan[s1 + 1:nxt], *plan[nxt + 1:]])
                    if s1 > 0:
                        out.append(plan[:s1] + plan[s1 + 1:])
            for s1 in range(T):
                k, to1, _ = plan[s1]
                if to1 == self.cands.goal_index[k]:
                    continue
                holds = self.cands.holds[k]
                before = self._config_before(plan, s1, k)
                ts = np.array([t for t in range(len(holds)) if t not in (to1, before)], dtype=np.int64)
                if not len(ts):
                    continue
                score = (np.hypot(*(holds[ts] - holds[before][None]).T)
                         + np.hypot(*(holds[ts] - self.goal_hold[k][None]).T))
                for t in ts[np.argsort(score, kind="stable")[:3]]:
                    out.append([*plan[:s1], (k, int(t), 0.0), *plan[s1 + 1:]])
            for s1 in range(T - 1):
                if plan[s1][0] != plan[s1 + 1][0]:
                    out.append([*plan[:s1], plan[s1 + 1], plan[s1], *plan[s1 + 2:]])
            return out

        improved = True
        while improved:
            improved = False
            for cand in neighbours(best):
                if trials >= max_trials or self.out_of_budget():
                    return best
                trials += 1
                got = self.recost(cand)
                if got is None:
                    continue
                c = sum(x for *_, x in got)
                if c < best_cost - 1e-9:
                    best, best_cost, improved = got, c, True
                    break
        return best

    @staticmethod
    def _config_before(steps: Sequence[Step], t: int, i: int) -> int:
        """Object i's candidate index before step t."""
        for j in range(t - 1, -1, -1):
            if steps[j][0] == i:
                return steps[j][1]
        return 0

    def recost(self, steps: Sequence[Step]) -> list[Step] | None:
        """The steps costed again from the start (memoised); None if one is infeasible or they do not
        end at the goal."""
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
        best: list[tuple[int, int, float]] | None = None
        best_cost = math.inf
        passes: list[tuple[float, float]] = []
        first_s = math.nan
        if settings.first_plan:
            first = _FirstPlan(cache, out_of_budget)
            best = first.run()
            if best is not None:
                best_cost = sum(c for *_, c in best)
                first_s = clock() - t0
                passes.append((0.0, best_cost))
                best = first.improve(best, settings.improve_trials)
                best_cost = sum(c for *_, c in best)
                passes.append((0.0, best_cost))
        search = _Search(cache, settings, out_of_budget)
        lower = search.h(tuple(0 for _ in range(n)), -1)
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
                if math.isnan(first_s):
                    first_s = clock() - t0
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
                expansions, tuple(passes), elapsed, int(cands.temporaries), world.holdings, first_s)
