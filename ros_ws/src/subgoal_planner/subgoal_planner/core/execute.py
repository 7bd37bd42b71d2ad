"""Use of a series of intermediate goals (Fig. 3): reach them one by one by random search, with or
without completed-task reduction (eq. 7)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.world import World

from .acquire import IntArray, Series
from .trial import SearchStatus, random_search


@dataclass(frozen=True)
class Execution:
    """Outcome of following a series."""

    status: SearchStatus
    state: FloatArray
    robot: FloatArray
    distance: float
    steps: int
    transfers: int
    reached: int  # intermediate goals reached (of len(series) - start)


def follow_series(
    world: World,
    state: FloatArray,
    robot: FloatArray,
    series: Series,
    rng: np.random.Generator,
    reduce: bool = True,
    start: int = 0,
    max_steps: int = 20_000,
) -> Execution:
    """Reach series.states[start], [start+1], ..., [-1] in turn from `state`.

    Between two intermediate goals the agent selects a task at random among the tasks not
    reduced (all tasks when `reduce` is False) and one of its actions at random.
    """
    distance = 0.0
    steps = 0
    transfers = 0
    reached = 0
    all_tasks = np.arange(len(state))
    for m in range(start, len(series)):
        allowed = series.allowed_tasks(m) if reduce else all_tasks
        res = random_search(world, state, robot, series.states[m], rng, allowed, max_steps - steps, escape=reduce)
        distance += res.distance
        steps += res.steps
        transfers += res.transfers
        state, robot = res.state, res.robot
        if not res.reached:
            return Execution(SearchStatus.STEP_CAP, state, robot, distance, steps, transfers, reached)
        reached += 1
    return Execution(SearchStatus.REACHED, state, robot, distance, steps, transfers, reached)


def plan_transition(
    world: World,
    state: FloatArray,
    robot: FloatArray,
    target: FloatArray,
    movable: np.ndarray,
    first: bool = False,
) -> list[int] | None:
    """Cheapest order in which to carry the objects that differ from `target` straight to their
    target configurations, each once (each transfer planned on the grid); with `first`, the first
    feasible order found. None when no order works without temporary moves.

    A depth-first search over orders: orders sharing a prefix share its planning, and a transfer
    that fails cuts every order that starts with it."""
    from subgoal_common.world import TransferStatus, same_configs

    diff = [int(i) for i in np.nonzero(~same_configs(state, target))[0]]
    allowed = set(np.asarray(movable).tolist())
    if any(i not in allowed for i in diff):
        return None
    if not diff:
        return []
    best: list[tuple[float, list[int]]] = []

    def dfs(s: FloatArray, r: FloatArray, total: float, done: list[int], left: list[int]) -> bool:
        if not left:
            if not best or total < best[0][0]:
                best[:] = [(total, list(done))]
            return first
        for i in left:
            if best and total >= best[0][0]:
                return False
            res = world.transfer(s, r, i, target[i])
            if res.status is not TransferStatus.DONE:
                continue
            if dfs(res.state, res.robot, total + res.distance, [*done, i], [j for j in left if j != i]):
                return True
        return False

    dfs(state, robot, 0.0, [], diff)
    return best[0][1] if best else None


def farthest_transition(
    world: World,
    state: FloatArray,
    robot: FloatArray,
    states: FloatArray,
    start: int,
    last: int | None = None,
) -> tuple[int, list[int]] | None:
    """The farthest goal `states[b]`, start <= b <= last (default: the end), that one planned
    transition reaches from `state`, with the cheapest order for it; None when none does.

    Scanned from the far end: a goal that no single transition reaches can lie between two that
    one does (a temporary move made and undone later), so stopping at the first unreachable goal
    would follow such detours for nothing."""
    every = np.arange(len(state))
    last = len(states) - 1 if last is None else min(last, len(states) - 1)
    for b in range(last, start - 1, -1):
        if plan_transition(world, state, robot, states[b], every, first=True) is not None:
            order = plan_transition(world, state, robot, states[b], every)
            assert order is not None
            return b, order
    return None


def plan_with_detour(
    world: World,
    state: FloatArray,
    robot: FloatArray,
    target: FloatArray,
    rng: np.random.Generator,
    temporaries: int = 8,
    movers: IntArray | None = None,
) -> list[tuple[int, FloatArray]] | None:
    """Moves [(object, configuration), ...] reaching `target` with one temporary move first: an
    object that differs (or one of `movers`) goes to one of `temporaries` random free
    configurations, then the others (and it) go straight to the target (`plan_transition`). None
    when no such plan is found."""
    from subgoal_common.world import TransferStatus, same_configs

    every = np.arange(len(state))
    for j in np.nonzero(~same_configs(state, target))[0] if movers is None else movers:
        for _ in range(temporaries):
            temp = world.random_temporary(int(j), rng)
            res = world.transfer(state, robot, int(j), temp)
            if res.status is not TransferStatus.DONE:
                continue
            order = plan_transition(world, res.state, res.robot, target, every)
            if order is not None:
                return [(int(j), temp)] + [(i, target[i]) for i in order]
    return None


def follow_series_planned(
    world: World,
    state: FloatArray,
    robot: FloatArray,
    series: Series,
    rng: np.random.Generator,
    start: int = 0,
    max_steps: int = 20_000,
) -> Execution:
    """Beyond the paper (its future work 1: plan the actions between intermediate goals).

    From the current state, carry the objects that differ straight to the farthest intermediate
    goal that a single planned transition reaches (every object moved at most once, the cheapest
    feasible order), skipping the goals in between; the series supplies what planning alone lacks,
    the temporary configurations that resolve the order restrictions. Where no direct transition
    reaches even the next goal, the paper's random search with reduction reaches it.
    """
    all_tasks = np.arange(len(state))
    distance = 0.0
    steps = 0
    transfers = 0
    reached = 0
    m = start
    while m < len(series):
        found = farthest_transition(world, state, robot, series.states, m)
        if found is None:
            # from an arbitrary state (the first goal) every task may be needed; between goals, eq. 7
            allowed = all_tasks if m == start else series.allowed_tasks(m)
            sr = random_search(world, state, robot, series.states[m], rng, allowed, max_steps - steps, escape=True)
            distance += sr.distance
            steps += sr.steps
            transfers += sr.transfers
            state, robot = sr.state, sr.robot
            if not sr.reached:
                return Execution(SearchStatus.STEP_CAP, state, robot, distance, steps, transfers, reached)
            reached += 1
            m += 1
            continue
        b, order = found
        for i in order:
            res = world.transfer(state, robot, i, series.states[b][i])
            state, robot = res.state, res.robot
            distance += res.distance
            steps += 1
            transfers += 1
        reached += b - m + 1
        m = b + 1
    return Execution(SearchStatus.REACHED, state, robot, distance, steps, transfers, reached)
