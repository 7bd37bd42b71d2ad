"""Series the executive plans at run time (beyond the paper: its selection needs a library series for
the recognized set, and libraries of random trial and error cannot be built past a few objects).

When the library has no series for the recognized set, or none whose nearest intermediate goal is
within `plan_distance_m` of the believed state, the rearrangement planner plans from the current
state within `plan_budget_s`; its time series goes through eqs. 1-6 (`acquire`) unchanged, and the
series is added to the library, which the executive then uses as the paper does."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.world import World

from ..core.acquire import AcquisitionError, acquire
from ..core.library import Library, LibraryError, SeriesRecord, set_key
from ..core.planner import Mode, Plan, PlannerSettings, plan_rearrangement


@dataclass(frozen=True)
class Coverage:
    """How well the library covers a recognized set from a state."""

    has_set: bool
    distance: float  # to the nearest intermediate goal (inf without the set)


def coverage(library: Library, ids: tuple[str, ...], state: FloatArray) -> Coverage:
    if set_key(ids) not in library.sets or library.sets[set_key(ids)].n_series == 0:
        return Coverage(False, float("inf"))
    try:
        return Coverage(True, library.select(ids, state).distance)
    except LibraryError:
        return Coverage(False, float("inf"))


@dataclass(frozen=True)
class OnlineSeries:
    """The planner's answer and, when it found a plan, the series made from it."""

    plan: Plan
    record: SeriesRecord | None


def plan_series(world: World, state: FloatArray, robot: FloatArray, goals: FloatArray, budget_s: float,
                seed: int, max_evaluations: int | None = None) -> OnlineSeries:
    """Plan from `state` to `goals` within `budget_s` (anytime: the best plan found by then) and turn the
    plan's time series into a series of intermediate goals. `max_evaluations` bounds the planner by
    transfer evaluations too (the same plan on any machine and at any load, where it ends first)."""
    # anytime whatever the set's size: the exact search ignores the budget (minutes for field3)
    settings = PlannerSettings(mode=Mode.ANYTIME, time_budget=budget_s, seed=seed)
    if max_evaluations is not None:
        settings = replace(settings, max_evaluations=max_evaluations)
    plan = plan_rearrangement(world, state, robot, goals, settings)
    if not plan.ok:
        return OnlineSeries(plan, None)
    try:
        series = acquire(plan.states(), goals)
    except AcquisitionError:
        return OnlineSeries(plan, None)
    if len(series) == 0:  # every object straight to its goal: the goal state is the only goal
        states, allowed = goals[None], np.ones((1, len(goals)), dtype=bool)
        task = np.zeros(1, dtype=np.int64)
    else:
        states, allowed, task = series.states, series.allowed, series.task
    return OnlineSeries(plan, SeriesRecord(initial=np.asarray(state, dtype=np.float64).copy(), states=states,
                                           allowed=allowed, task=task, steps=len(plan.steps), ok=True))
