"""The executive's decisions (core.rearrange) on field3: one object, the library, reselection."""
from __future__ import annotations

import numpy as np
import pytest
from subgoal_common.scenario import load_scenario, parse_scenario
from subgoal_common.world import TransferStatus, World, same_configs
from subgoal_planner.core.library import Library, build_library, fresh_initial_states
from subgoal_planner.core.rearrange import Decision, DecisionKind, Purpose, Rearranger


@pytest.fixture(scope="module")
def lib() -> Library:
    return build_library(load_scenario("field3"), initial_states=6, seed=2, workers=1)


def run(rearranger: Rearranger, world: World, state: np.ndarray, robot: np.ndarray,
        limit: int = 40) -> tuple[list[Decision], np.ndarray]:
    decisions = []
    for _ in range(limit):
        d = rearranger.decide(state, robot)
        decisions.append(d)
        if d.move is None:
            break
        res = world.transfer(state, robot, d.move.obj, d.move.target)
        assert res.status is TransferStatus.DONE, (d, res.status)
        state, robot = res.state, res.robot
    return decisions, state


def test_one_object_goes_straight_to_its_goal(lib: Library) -> None:
    scen = load_scenario("field3")
    world = World.from_scenario(scen).subset([0])
    r = Rearranger(world, scen.goal_state()[:1], lib, np.random.default_rng(0))
    decisions, state = run(r, world, scen.start_state()[:1], np.array(scen.robot_start))
    assert [d.kind for d in decisions] == [DecisionKind.DIRECT, DecisionKind.DONE]
    assert decisions[0].move is not None and decisions[0].move.purpose is Purpose.GOAL
    assert same_configs(state, scen.goal_state()[:1]).all()


def test_library_series_is_selected_once_and_followed_to_the_goal(lib: Library) -> None:
    scen = load_scenario("field3")
    world = World.from_scenario(scen)
    for state, robot in fresh_initial_states(world, scen, lib, seed=9, count=3):
        r = Rearranger(world, scen.goal_state(), lib, np.random.default_rng(1))
        decisions, final = run(r, world, state, robot)
        assert decisions[-1].kind is DecisionKind.DONE
        assert same_configs(final, scen.goal_state()).all()
        moves = [d for d in decisions if d.move is not None]
        assert moves[0].kind is DecisionKind.LIBRARY and moves[0].reselected
        assert sum(d.reselected for d in moves) == 1  # no reselection while the state follows the plan
        assert len({d.selection.series_id for d in moves if d.selection is not None}) == 1


def test_objects_must_be_in_library_order(lib: Library) -> None:
    scen = load_scenario("field3")
    world = World.from_scenario(scen).subset([1, 0])  # B, A
    with pytest.raises(ValueError, match="library's order"):
        Rearranger(world, scen.goal_state()[[1, 0]], lib, np.random.default_rng(0))


def test_external_change_leads_to_reselection(lib: Library) -> None:
    scen = load_scenario("field3")
    world = World.from_scenario(scen)
    state, robot = fresh_initial_states(world, scen, lib, seed=4, count=1)[0]
    r = Rearranger(world, scen.goal_state(), lib, np.random.default_rng(1))
    first = r.decide(state, robot)
    assert first.reselected and first.move is not None
    res = world.transfer(state, robot, first.move.obj, first.move.target)
    moved = res.state.copy()
    # someone displaces another object: the plan under way no longer applies
    other = (first.move.obj + 1) % 3
    moved[other] = world.random_temporary(other, np.random.default_rng(5))
    nxt = r.decide(moved, res.robot)
    assert nxt.reselected and nxt.kind in (DecisionKind.LIBRARY, DecisionKind.DETOUR)


def test_a_banned_move_of_the_only_object_is_stuck_not_a_random_walk(lib: Library) -> None:
    """The one object's move failed in reality twice (an object not recognized yet in the way): no
    random temporary move of that same object; STUCK lets exploration look around."""
    from subgoal_planner.core.rearrange import move_key

    scen = load_scenario("field3")
    world = World.from_scenario(scen).subset([1])
    r = Rearranger(world, scen.goal_state()[1:2], lib, np.random.default_rng(0))
    state, robot = scen.start_state()[1:2], np.array(scen.robot_start)
    first = r.decide(state, robot)
    assert first.kind is DecisionKind.DIRECT and first.move is not None
    again = r.decide(state, robot, banned={move_key(first.move)})
    assert again.kind is DecisionKind.STUCK and again.move is None


def test_a_planned_detour_is_carried_out_not_replanned(lib: Library, monkeypatch: pytest.MonkeyPatch) -> None:
    """No direct transition reaches the next goal, so a temporary move clears the way: the rest of
    that plan follows, towards the same goal, with no reselection. (Off the series after the
    temporary move, a fresh selection could head elsewhere and move the same object again and again.)"""
    import subgoal_planner.core.rearrange as rearrange
    from subgoal_planner.core.execute import farthest_transition as real  # what rearrange calls

    scen = load_scenario("field3")
    world = World.from_scenario(scen)
    state, robot = fresh_initial_states(world, scen, lib, seed=4, count=1)[0]
    monkeypatch.setattr(rearrange, "farthest_transition", lambda *args, **kwargs: None)  # the way is blocked
    r = Rearranger(world, scen.goal_state(), lib, np.random.default_rng(1))
    first = r.decide(state, robot)
    monkeypatch.setattr(rearrange, "farthest_transition", real)
    assert first.kind is DecisionKind.DETOUR and first.move is not None and first.selection is not None
    assert first.move.purpose is Purpose.TEMPORARY and first.series_index is not None
    assert first.reason == "a temporary move clears the way"
    aim = first.selection.series.states[first.series_index]
    res = world.transfer(state, robot, first.move.obj, first.move.target)
    assert res.status is TransferStatus.DONE
    decisions, final = run(r, world, res.state, res.robot)
    moves = [d for d in decisions if d.move is not None]
    assert moves[0].kind is DecisionKind.LIBRARY and moves[0].series_index == first.series_index
    assert moves[0].move is not None and same_configs(moves[0].move.target, aim[moves[0].move.obj])
    assert not any(d.reselected for d in decisions)
    assert {d.selection.series_id for d in decisions if d.selection is not None} == {first.selection.series_id}
    assert decisions[-1].kind is DecisionKind.DONE and same_configs(final, scen.goal_state()).all()


BOXED = """\
name: boxed
field: {width: 3.0, height: 2.0}
cell: 0.05
robot: {radius: 0.2, start: [0.4, 0.4, 0.0]}
objects:
  - {id: A, size: [0.3, 0.3], start: [1.0, 1.6, 0.0], goal: [2.05, 1.0, 0.0], holding: [-0.4, 0.0, 0.0]}
  - {id: B, size: [0.4, 0.3], start: [2.5, 1.0, 0.0], goal: [1.0, 1.0, 0.0], holding: [-0.45, 0.0, 0.0]}
"""


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_object_at_its_goal_that_blocks_another_goes_aside(seed: int) -> None:
    """A stands at its goal, on B's holding pose: B cannot be lifted, and only moving A (which is
    where it should be) frees it. The rearranger moves A aside, B to its goal, A back; it used to
    consider only objects away from their targets and was STUCK for good."""
    scen = parse_scenario(BOXED, "boxed.yaml")
    world = World.from_scenario(scen)
    state = scen.start_state().copy()
    state[0] = scen.goal_state()[0]
    robot = np.array(scen.robot_start)
    assert world.transfer(state, robot, 1, scen.goal_state()[1]).status is not TransferStatus.DONE
    r = Rearranger(world, scen.goal_state(), None, np.random.default_rng(seed))
    decisions, final = run(r, world, state, robot)
    first = decisions[0]
    assert first.kind is DecisionKind.DETOUR and first.move is not None
    assert first.move.obj == 0 and first.move.purpose is Purpose.TEMPORARY
    assert decisions[-1].kind is DecisionKind.DONE and same_configs(final, scen.goal_state()).all()
    assert all(d.kind is not DecisionKind.STUCK for d in decisions)
    # A aside (once, or twice when no planned detour came up), B to its goal, A back, done
    assert len(decisions) <= 5 and [d.move.obj for d in decisions[-3:-1] if d.move is not None] == [1, 0]
