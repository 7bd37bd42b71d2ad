"""Acquisition of a series of intermediate goals by backtracking a time series (eqs. 1-6), and
the completed-task reduction used when following it (eq. 7).

Readings taken (ALGORITHM.md): a task with no change on a prefix has t_i = 0 and gives no
intermediate goal, so a group has N' <= N members; the last member of a new group equals the
first member of the group after it and is kept once; backtracking stops when a prefix adds
no new member (only the task that ends it changed on it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from subgoal_common.geometry import FloatArray
from subgoal_common.world import same_configs

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class AcquisitionError(ValueError):
    """The time series cannot be backtracked (it does not end at the goal)."""


@dataclass(frozen=True)
class Group:
    """One group of intermediate goals (eq. 4 on one prefix)."""

    times: IntArray  # (n,) tau_1 <= ... <= tau_n
    tasks: IntArray  # (n,) the task accomplished (for the last time) at each tau_j: the target task of g(j)
    G: BoolArray  # (n, N) F(tau_j): True where task i is NOT accomplished w.r.t. this group's goal
    T: IntArray  # (N,) completion index T_i (eq. 7, 1-based); 0 for tasks that never change on the prefix
    T_snapshot: IntArray  # (N,) eq. 7 evaluated literally on the snapshots (kept for reporting)


@dataclass(frozen=True)
class Series:
    """A series of intermediate goals from near the initial state to the goal, groups earliest first."""

    states: FloatArray  # (M, N, 3) the intermediate goals in the order they are reached
    times: IntArray  # (M,) their time steps in the source time series
    group: IntArray  # (M,) group of each intermediate goal (0 = earliest)
    index: IntArray  # (M,) 1-based index j of the goal within its group
    task: IntArray  # (M,) target task of each intermediate goal
    groups: tuple[Group, ...]
    allowed: BoolArray  # (M, N) tasks that may be selected while aiming at each goal (eq. 7)

    def __len__(self) -> int:
        return len(self.states)

    @property
    def goal(self) -> FloatArray:
        goal: FloatArray = self.states[-1]
        return goal

    def allowed_tasks(self, m: int) -> IntArray:
        """Tasks that may be selected while aiming at intermediate goal m (eq. 7)."""
        return np.nonzero(self.allowed[m])[0].astype(np.int64)


def reduction_mask(T: IntArray, j: int) -> BoolArray:
    """Eq. 7: aiming at g(j) from g(j-1) within a group, the tasks completed at g(j-1) or earlier
    (T_i <= j - 1) are reduced; tasks that never change on the group's prefix (T_i = 0) are
    completed for the whole group.

    The inequality as printed (T_i < j at goal j) would leave selectable, for one more goal, the
    task completed at g(j-1) itself. By eqs. 3-4 its object never moves again within the group
    (T_i is its last arrival at the group-goal configuration, where it still is at the group's
    end), so selecting it can only undo work: it is reduced here."""
    return np.asarray((T > 0) & (j <= T))


def completion_index(tasks: IntArray, n_tasks: int) -> IntArray:
    """T_i of eq. 7: the 1-based index of the intermediate goal at which task i is accomplished for
    the last time (task i is the target task between goals T_i - 1 and T_i); 0 for tasks that never
    change on the group's prefix.

    Eq. 7 as printed takes the last drop of G_i over the snapshots g(1..n); that equals this index
    except when object i stands at its group-goal configuration at an earlier snapshot and leaves it
    between snapshots (a temporary excursion to let another object pass). Then the printed formula
    would reduce task i while the excursion is still needed and the search can get stuck, so the
    index of the task's own intermediate goal is used.
    """
    T = np.zeros(n_tasks, dtype=np.int64)
    T[tasks] = np.arange(1, len(tasks) + 1)
    return T


def snapshot_completion_index(G: BoolArray, G0: BoolArray) -> IntArray:
    """Eq. 7 exactly as printed: T_i = max{j : G_i(j) - G_i(j-1) < 0} with G(0) = G0; 0 if none."""
    prev = np.vstack([G0[None, :], G[:-1]])
    drop = prev & ~G
    T = np.zeros(G.shape[1], dtype=np.int64)
    for i in range(G.shape[1]):
        js = np.nonzero(drop[:, i])[0]
        if len(js):
            T[i] = js[-1] + 1
    return T


def _group(states: FloatArray, end: int, target: FloatArray) -> Group | None:
    """Eqs. 1-4 (or 5 with 3-4) on the prefix 0..end with `target` as the goal."""
    F = ~same_configs(states[: end + 1], target[None, :, :])  # (end+1, N), eq. 1 / eq. 5
    dF = F[1:].astype(np.int8) - F[:-1].astype(np.int8)  # eq. 2: dF[t-1] = F(t) - F(t-1)
    N = states.shape[1]
    t_last = np.zeros(N, dtype=np.int64)
    for i in range(N):
        ts = np.nonzero(dF[:, i] == -1)[0]
        if len(ts):
            t_last[i] = ts[-1] + 1  # eq. 3
    members = np.nonzero(t_last > 0)[0]
    if len(members) == 0:
        return None
    order = members[np.argsort(t_last[members], kind="stable")]
    taus = t_last[order]
    G = F[taus]  # eq. 4
    tasks = order.astype(np.int64)
    return Group(times=taus, tasks=tasks, G=G, T=completion_index(tasks, N),
                 T_snapshot=snapshot_completion_index(G, F[0]))


def acquire(states: FloatArray, goal: FloatArray) -> Series:
    """Backtrack the time series f(0..T) (which must end at `goal`) into a series (eqs. 1-6)."""
    states = np.asarray(states, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    if states.ndim != 3 or states.shape[1:] != goal.shape or goal.shape[-1] != 3:
        raise AcquisitionError(f"time series shape {states.shape} does not match goal shape {goal.shape}")
    if not same_configs(states[-1], goal).all():
        raise AcquisitionError("the time series does not end at the goal state")
    groups: list[Group] = []
    end = len(states) - 1
    target = goal
    while end > 0:
        grp = _group(states, end, target)
        if grp is None:
            break
        if groups and int(grp.times[0]) >= end:
            break  # only the task that ends the prefix changed on it: nothing earlier to acquire
        groups.insert(0, grp)
        end = int(grp.times[0])
        target = states[end]
    return _flatten(states, groups)


def _flatten(states: FloatArray, groups: list[Group]) -> Series:
    times: list[int] = []
    gidx: list[int] = []
    jidx: list[int] = []
    tasks: list[int] = []
    for g, grp in enumerate(groups):
        for j, (t, task) in enumerate(zip(grp.times, grp.tasks, strict=True), start=1):
            if times and int(t) == times[-1]:
                continue  # the first member of a group equals the last of the group before it
            times.append(int(t))
            gidx.append(g)
            jidx.append(j)
            tasks.append(int(task))
    N = states.shape[1]
    allowed = np.array([reduction_mask(groups[g].T, j) for g, j in zip(gidx, jidx, strict=True)],
                       dtype=bool).reshape(-1, N)
    return Series(
        states=states[times] if times else np.zeros((0, N, 3)),
        times=np.array(times, dtype=np.int64),
        group=np.array(gidx, dtype=np.int64),
        index=np.array(jidx, dtype=np.int64),
        task=np.array(tasks, dtype=np.int64),
        groups=tuple(groups),
        allowed=allowed,
    )
