"""Random trial and error (the paper's Section II): random task, random action, until the goal.

The same random search runs between intermediate goals when a series is used: then the goal
is the next intermediate goal and only the tasks that are not reduced may be selected.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum, IntEnum

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.world import TransferStatus, World, same_configs


class Action(IntEnum):
    """The two actions of every task (Table I)."""

    TO_GOAL = 0  # to the object's configuration in the current goal (final or intermediate)
    TO_TEMPORARY = 1  # to a random temporary configuration in free space


class SearchStatus(Enum):
    """How a random search ended."""

    REACHED = "reached"
    STEP_CAP = "step_cap"  # gave up after the step cap: a clear failure, not a silent one


_TRANSFER_CODES = {s: k for k, s in enumerate(TransferStatus)}
TRANSFER_BY_CODE = list(TransferStatus)


@dataclass(frozen=True)
class SearchResult:
    """Outcome of a random search; with recording, the whole time series of states."""

    status: SearchStatus
    state: FloatArray  # final state (N, 3)
    robot: FloatArray  # final robot pose (3,)
    distance: float  # robot travel, m
    steps: int  # actions taken (infeasible and no-op ones included)
    transfers: int  # actions that moved an object
    escapes: int  # tasks drawn outside the allowed set because the robot was trapped
    states: FloatArray | None = None  # (steps + 1, N, 3): f(0) .. f(T)
    robots: FloatArray | None = None  # (steps + 1, 3)
    tasks: np.ndarray | None = None  # (steps,) selected task per step
    actions: np.ndarray | None = None  # (steps,) Action per step
    outcomes: np.ndarray | None = None  # (steps,) TransferStatus code per step
    step_distances: FloatArray | None = None  # (steps,)

    @property
    def reached(self) -> bool:
        return self.status is SearchStatus.REACHED


def random_search(
    world: World,
    state: FloatArray,
    robot: FloatArray,
    goal: FloatArray,
    rng: np.random.Generator,
    allowed: Sequence[int] | np.ndarray | None = None,
    max_steps: int = 20_000,
    record: bool = False,
    escape: bool = False,
) -> SearchResult:
    """Select a task at random among `allowed`, one of its actions at random, execute; repeat until
    every object is at its configuration in `goal` or `max_steps` actions were taken.

    With `escape`, when the robot cannot reach the holding pose of any allowed object (it is
    enclosed by objects whose tasks are reduced), the next task is drawn among all tasks: the
    intermediate goals say nothing about the robot's own position, so reduction alone can trap it.
    """
    state = np.array(state, dtype=np.float64)
    robot = np.array(robot, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    tasks_allowed = np.arange(len(state)) if allowed is None else np.asarray(list(allowed), dtype=np.int64)
    rec_states: list[FloatArray] = [state] if record else []
    rec_robots: list[FloatArray] = [robot] if record else []
    rec_tasks: list[int] = []
    rec_actions: list[int] = []
    rec_out: list[int] = []
    rec_dist: list[float] = []
    distance = 0.0
    steps = 0
    transfers = 0
    all_tasks = np.arange(len(state))
    at_goal = same_configs(state, goal)
    trapped = False
    escapes = 0
    while not at_goal.all():
        if steps >= max_steps or len(tasks_allowed) == 0:
            break
        if trapped:
            pool = all_tasks
            escapes += 1
        elif escapes:
            # an object moved while escaping is no longer at its goal: it may be brought back
            pool = np.union1d(tasks_allowed, all_tasks[~at_goal])
        else:
            pool = tasks_allowed
        i = int(pool[rng.integers(len(pool))])
        action = Action(int(rng.integers(2)))
        target = goal[i] if action is Action.TO_GOAL else world.random_temporary(i, rng)
        result = world.transfer(state, robot, i, target)
        steps += 1
        if result.status is TransferStatus.DONE:
            state, robot = result.state, result.robot
            distance += result.distance
            transfers += 1
            at_goal[i] = same_configs(state[i], goal[i])
        trapped = escape and result.status is TransferStatus.UNREACHABLE and not _any_reachable(
            world, state, robot, tasks_allowed)
        if record:
            rec_states.append(state)
            rec_robots.append(robot)
            rec_tasks.append(i)
            rec_actions.append(int(action))
            rec_out.append(_TRANSFER_CODES[result.status])
            rec_dist.append(result.distance)
    status = SearchStatus.REACHED if at_goal.all() else SearchStatus.STEP_CAP
    if not record:
        return SearchResult(status, state, robot, distance, steps, transfers, escapes)
    return SearchResult(
        status, state, robot, distance, steps, transfers, escapes,
        states=np.stack(rec_states), robots=np.stack(rec_robots),
        tasks=np.array(rec_tasks, dtype=np.int64), actions=np.array(rec_actions, dtype=np.int8),
        outcomes=np.array(rec_out, dtype=np.int8), step_distances=np.array(rec_dist, dtype=np.float64),
    )


def _any_reachable(world: World, state: FloatArray, robot: FloatArray, tasks: np.ndarray) -> bool:
    """Whether the empty robot can reach the holding pose of at least one of these objects."""
    return any(world.plan_empty(robot, world.holding_pose(int(i), state[int(i)]), state).ok for i in tasks)
