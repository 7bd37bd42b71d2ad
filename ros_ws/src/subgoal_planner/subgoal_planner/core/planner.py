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

import math
import time
from collections.abc import Callable

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.world import World, same_configs

from .astar_passes import _Search
from .bounds import min_feedback_vertex_set, root_lower_bound
from .candidates import (
    CandidateSet,
    _overlaps_many,
    candidate_set,
    lattice_temporaries,
    parking_subsets,
    static_to_goal,
)
from .certificates import quick_no_plan
from .first_plan import _FirstPlan
from .plan_types import Mode, NoPlanReason, Plan, PlannerSettings, PlanStatus, PlanStep
from .transfers import TransferCache

__all__ = [
    "CandidateSet",
    "Mode",
    "NoPlanReason",
    "Plan",
    "PlanStatus",
    "PlanStep",
    "PlannerSettings",
    "TransferCache",
    "_FirstPlan",
    "_overlaps_many",
    "candidate_set",
    "lattice_temporaries",
    "parking_subsets",
    "plan_rearrangement",
    "static_to_goal",
]


def _quick_no_plan(world: World, start: FloatArray, robot: FloatArray, goal: FloatArray,
                   cands: CandidateSet) -> tuple[NoPlanReason, str] | None:
    """Certificates of infeasibility that take a few path queries (`certificates.quick_no_plan`)."""
    del robot, cands
    return quick_no_plan(world, start, goal)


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
    root_bound = root_lower_bound(world, start, robot, goal)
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
        forced = -1
        if settings.first_plan:
            first = _FirstPlan(cache, out_of_budget)
            fvs = min_feedback_vertex_set(first.proven, max_size=6)
            forced = -1 if fvs is None else len(fvs)
            best = first.run()
            if best is not None:
                best_cost = sum(c for *_, c in best)
                first_s = clock() - t0
                passes.append((0.0, best_cost))
                best = first.improve(best, settings.improve_trials)
                best_cost = sum(c for *_, c in best)
                passes.append((0.0, best_cost))
                if settings.recreate_rounds:
                    rng = np.random.default_rng(settings.seed)
                    best = first.search.recreate(best, rng, settings.recreate_rounds, settings.improve_trials)
                    best_cost = sum(c for *_, c in best)
                    passes.append((0.0, best_cost))
        search = _Search(cache, settings, out_of_budget)
        lower = max(search.h(tuple(0 for _ in range(n)), -1), root_bound)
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
                expansions, tuple(passes), elapsed, int(cands.temporaries), world.holdings, first_s, forced)
