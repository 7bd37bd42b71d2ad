"""Acquisition (eqs. 1-6) and reduction (eq. 7) on hand-built time series, expected values by hand."""
from __future__ import annotations

import numpy as np
import pytest
from subgoal_planner.core.acquire import AcquisitionError, acquire

A, B, C = 0, 1, 2


def history(start: dict[int, float], moves: list[tuple[int, float]]) -> np.ndarray:
    """States f(0..T) of objects on a line: each move sets one object's x (y = index, theta = 0)."""
    n = len(start)
    state = np.array([[start[i], float(i), 0.0] for i in range(n)])
    out = [state.copy()]
    for obj, x in moves:
        state = state.copy()
        state[obj, 0] = x
        out.append(state)
    return np.stack(out)


START = {A: 0.0, B: 1.0, C: 2.0}
GOAL_X = {A: 10.0, B: 11.0, C: 12.0}


def goal_of(states: np.ndarray, n: int = 3) -> np.ndarray:
    g = states[0].copy()
    for i in range(n):
        g[i, 0] = GOAL_X[i]
    goal: np.ndarray = g
    return goal


def test_several_groups_with_overlap() -> None:
    # t1 C->c1, t2 C->c2, t3 B->b1, t4 A->goal, t5 C->c3, t6 B->goal, t7 C->goal
    states = history(START, [(C, 5.0), (C, 6.0), (B, 7.0), (A, 10.0), (C, 8.0), (B, 11.0), (C, 12.0)])
    s = acquire(states, goal_of(states))
    # group 1 (goal): last accomplishments A@4, B@6, C@7
    # group 2 on 0..4 with goal f(4) = (A goal, B b1, C c2): C@2, B@3, A@4
    # on 0..2 with goal f(2): only C changes (t=2 = the prefix end): backtracking stops
    assert [g.times.tolist() for g in s.groups] == [[2, 3, 4], [4, 6, 7]]
    assert [g.tasks.tolist() for g in s.groups] == [[C, B, A], [A, B, C]]
    # f(4) ends the earlier group and starts the later one: kept once
    assert s.times.tolist() == [2, 3, 4, 6, 7]
    assert s.task.tolist() == [C, B, A, B, C]
    assert s.group.tolist() == [0, 0, 0, 1, 1]
    assert s.index.tolist() == [1, 2, 3, 2, 3]
    np.testing.assert_array_equal(s.states, states[[2, 3, 4, 6, 7]])
    np.testing.assert_array_equal(s.goal, states[-1])
    # eq. 4: G(j) = F(tau_j) w.r.t. the group's goal (True = not accomplished)
    assert s.groups[1].G.tolist() == [[False, True, True], [False, False, True], [False, False, False]]
    # eq. 7: T_i per group (1-based)
    assert s.groups[0].T.tolist() == [3, 2, 1]  # A, B, C
    assert s.groups[1].T.tolist() == [1, 2, 3]
    # reduction: aiming at g(j) from g(j-1), the tasks completed at g(j-1) or before (T_i <= j - 1)
    assert s.allowed_tasks(0).tolist() == [A, B, C]  # group 0, j=1: nothing completed yet
    assert s.allowed_tasks(1).tolist() == [A, B]  # j=2: C (T=1) reduced
    assert s.allowed_tasks(2).tolist() == [A]  # j=3: C and B (T=2) reduced: A, the target, alone
    assert s.allowed_tasks(3).tolist() == [B, C]  # group 1, j=2: A (T=1) reduced
    assert s.allowed_tasks(4).tolist() == [C]  # j=3: A and B reduced


def test_goal_reached_several_times_takes_the_last() -> None:
    # t1 A->goal, t2 A->a1 (leaves its goal), t3 B->goal, t4 A->goal again; C never moves
    start = {A: 0.0, B: 1.0, C: 12.0}  # C starts at its goal
    states = history(start, [(A, 10.0), (A, 5.0), (B, 11.0), (A, 10.0)])
    s = acquire(states, goal_of(states))
    # eq. 3 takes the LAST accomplishment: t_A = 4, not 1; C (no change) gives no goal
    assert [g.times.tolist() for g in s.groups] == [[2, 3], [3, 4]]
    assert [g.tasks.tolist() for g in s.groups] == [[A, B], [B, A]]
    assert s.times.tolist() == [2, 3, 4]
    # C never changes: T_C = 0, completed for every group, never selected
    assert all(g.T[C] == 0 for g in s.groups)
    assert all(C not in s.allowed_tasks(m) for m in range(len(s)))


def test_task_that_never_changes_gives_no_goal() -> None:
    start = {A: 0.0, B: 11.0, C: 2.0}  # B starts (and stays) at its goal
    states = history(start, [(A, 10.0), (C, 12.0)])
    s = acquire(states, goal_of(states))
    assert [g.times.tolist() for g in s.groups] == [[1, 2]]
    assert s.groups[0].tasks.tolist() == [A, C]
    assert s.groups[0].T.tolist() == [1, 0, 2]
    assert len(s) == 2  # N' = 2 < N = 3


def test_excursion_between_snapshots_keeps_task_selectable() -> None:
    # C reaches its goal (t1), leaves (t3) and returns (t4) so that B can pass; then B (t5)
    states = history(START, [(C, 12.0), (A, 10.0), (C, 4.0), (C, 12.0), (B, 11.0)])
    s = acquire(states, goal_of(states))
    last = s.groups[-1]
    assert last.times.tolist() == [2, 4, 5] and last.tasks.tolist() == [A, C, B]
    # eq. 7 as printed puts T_C = 1 (C is home at snapshots 1..3); C is the target task of g(2)
    assert last.T_snapshot[C] == 1
    assert last.T[C] == 2
    m = int(np.nonzero(s.times == 4)[0][0])  # aiming at g(2) from g(1): C's return is still to come
    assert C in s.allowed_tasks(m).tolist()
    # from g(2) on, C stays home until the group's end: reduced
    m = int(np.nonzero(s.times == 5)[0][0])
    assert s.allowed_tasks(m).tolist() == [B]


def test_series_must_end_at_goal() -> None:
    states = history(START, [(A, 10.0)])
    with pytest.raises(AcquisitionError, match="does not end at the goal"):
        acquire(states, goal_of(states))


def test_angles_compared_modulo_two_pi() -> None:
    states = history(START, [(A, 10.0), (B, 11.0), (C, 12.0)])
    goal = goal_of(states)
    goal[:, 2] = 2 * np.pi  # same orientation as 0
    s = acquire(states, goal)
    assert s.times.tolist() == [1, 2, 3]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_reduced_objects_stay_put_in_the_source_run(seed: int) -> None:
    """The reason the task completed at g(j-1) may be reduced: between two goals of a group the run
    the series came from moved only tasks that are still allowed, so the reduction never forbids
    the way the run itself went. Checked on real trial-and-error runs of paper3."""
    from subgoal_common.scenario import load_scenario
    from subgoal_common.world import World, same_configs
    from subgoal_planner.core.trial import random_search

    scen = load_scenario("paper3")
    world = World.from_scenario(scen)
    goal = scen.goal_state()
    run = random_search(world, scen.start_state(), np.array(scen.robot_start), goal, np.random.default_rng(seed),
                        record=True)
    assert run.reached and run.states is not None
    s = acquire(run.states, goal)
    checked = 0
    for m in range(1, len(s)):
        if s.group[m] != s.group[m - 1]:
            continue
        reduced = np.nonzero(~s.allowed[m] & (s.groups[s.group[m]].T > 0))[0]
        window = run.states[s.times[m - 1]: s.times[m] + 1]
        for i in reduced:
            assert same_configs(window[:, i], window[0, i][None, :]).all(), (m, i)
            checked += 1
    assert checked > 0
