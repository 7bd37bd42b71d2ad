"""The built-in scenario suite: every file loads, says what it is for, and is usable by the planner's
World (holding poses reachable, robot start clear); the suite's shapes are what their texts claim."""
from __future__ import annotations

import math

import numpy as np
import pytest
from subgoal_common.geometry import rect_corners, rects_overlap
from subgoal_common.scenario import Scenario, ScenarioError, builtin_names, load_scenario, parse_scenario
from subgoal_common.world import World, same_configs

SUITE = ("alcove3", "swap2", "ring3", "ring4", "swapring4", "corridor4", "bay2", "bay4", "bay6", "bay8", "bay10",
         "bay12", "dense8")


def test_the_suite_has_its_members_and_more_than_ten_besides_the_paper_scenarios() -> None:
    names = builtin_names()
    assert set(SUITE) | {"paper3", "field3"} <= set(names)
    assert len(set(names) - {"paper3", "field3"}) >= 10


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_scenario_states_its_purpose_and_is_usable(name: str) -> None:
    scen = load_scenario(name)
    assert scen.name == name
    # a purpose, in sentences: not a placeholder
    assert len(scen.description) >= 80 and scen.description.endswith("."), scen.description
    assert len(scen.description.split()) >= 15
    # the planner's own checks (holding poses reachable loaded and empty, robot start with clearance)
    World.from_scenario(scen, check=True)
    # the robot does not stand on an object at the start
    r = scen.robot_radius
    corners = rect_corners(scen.start_state(), scen.sizes())
    p = np.array(scen.robot_start[:2])
    from subgoal_common.geometry import point_rect_distance

    assert (point_rect_distance(p[None], corners) >= r).all()


@pytest.mark.parametrize("n", [2, 4, 6, 8, 10, 12])
def test_bays_have_n_objects_whose_goals_lie_one_behind_the_other(n: int) -> None:
    scen = load_scenario(f"bay{n}")
    assert scen.n_objects == n
    goals = scen.goal_state()
    # one row, A deepest: x decreasing along the ids, same y; the bay open to the left only
    assert np.allclose(goals[:, 1], goals[0, 1])
    assert (np.diff(goals[:, 0]) < 0).all()
    # each start stands on the holding pose of the previous object (the order restriction)
    from subgoal_common.geometry import compose

    starts = scen.start_state()
    for i in range(n - 1):
        hold = compose(starts[i], np.array(scen.objects[i].holding))
        assert np.hypot(*(hold[:2] - starts[i + 1, :2])) < 0.01


@pytest.mark.parametrize(("name", "n"), [("swap2", 2), ("ring3", 3), ("ring4", 4)])
def test_rings_are_permutations_each_goal_another_start_turned(name: str, n: int) -> None:
    scen = load_scenario(name)
    assert scen.n_objects == n
    starts, goals = scen.start_state(), scen.goal_state()
    # every goal is exactly some other object's start position: no object can go straight to its goal
    for i in range(n):
        hits = [j for j in range(n) if j != i and np.allclose(goals[i, :2], starts[j, :2], atol=1e-6)]
        assert len(hits) == 1
    if name != "swap2":
        # the goal state is the start state turned by 2 pi / n about the central block
        box = scen.obstacles[0]
        c = np.array([box.x + box.width / 2, box.y + box.height / 2])
        a = 2 * math.pi / n
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        turned = np.column_stack([(starts[:, :2] - c) @ rot.T + c, starts[:, 2] + a])
        assert same_configs(turned, goals, tol=1e-5).all()


def test_the_alcove_reverses_three_squares_in_a_corridor_barely_wider_than_the_robot() -> None:
    scen = load_scenario("alcove3")
    assert scen.n_objects == 3 and all(o.size == (0.3, 0.3) for o in scen.objects)
    starts, goals = scen.start_state(), scen.goal_state()
    assert np.allclose(goals[:, :2], starts[::-1, :2])
    wall = scen.obstacles[0]
    corridor = scen.height - (wall.y + wall.height)
    assert 2 * scen.robot_radius < corridor < 2 * scen.robot_radius + 0.3


def test_dense8_has_obstacles_and_packed_blocks() -> None:
    scen = load_scenario("dense8")
    assert scen.n_objects == 8 and len(scen.obstacles) >= 2
    corners = rect_corners(scen.start_state(), scen.sizes())
    gaps = [float(np.min(np.abs(corners[i][:, None, :] - corners[j][None, :, :]).sum(-1)))
            for i in range(8) for j in range(i)]
    assert min(gaps) < 0.2 and not any(rects_overlap(corners[i], corners[j]) for i in range(8) for j in range(i))


BASE = """
name: t
field: {width: 3.0, height: 2.0}
cell: 0.05
robot: {radius: 0.2}
objects:
  - {id: A, size: [0.4, 0.3], start: [1.0, 1.0, 0.0], goal: [2.0, 1.0, 0.0], holding: [-0.45, 0.0, 0.0]}
"""


def test_description_is_optional_validated_and_not_part_of_the_content_hash() -> None:
    plain = parse_scenario(BASE)
    assert plain.description == ""
    told = parse_scenario(BASE + "description: >-\n  What this is\n  for.\n")
    assert told.description == "What this is for."
    assert told.content_hash() == plain.content_hash()
    assert parse_scenario(f"description: {told.description!r}\n" + BASE).to_dict()["description"] == "What this is for."
    with pytest.raises(ScenarioError, match=r"description = 12: must be a string"):
        parse_scenario(BASE + "description: 12\n")
    with pytest.raises(ScenarioError, match=r"description = .*longer than 2000"):
        parse_scenario(BASE + "description: " + "x" * 2001 + "\n")


def test_the_default_robot_start_passes_the_planner_clearance_check() -> None:
    """Issue 16: without robot.start the default (0.225, 0.225) had 0.225 m to the walls, less than
    radius + clearance (0.238 m), and World.check_scenario rejected the loader's own choice."""
    scen = parse_scenario(BASE)
    assert scen.robot_start[0] < 0.5 and scen.robot_start[1] < 0.5
    world = World.from_scenario(scen, check=True)
    assert min(scen.robot_start[:2]) >= scen.robot_radius + world.clearance
    # and with an obstacle in the corner the next free place is found, also clear
    boxed = parse_scenario(BASE.replace("objects:", "obstacles:\n  - {x: 0.0, y: 0.0, width: 0.6, height: 0.6}\n"
                                                   "objects:"))
    World.from_scenario(boxed, check=True)
    assert boxed.robot_start != scen.robot_start


# A known solution per scenario: objects put aside (in this order), then placed at their goals (in
# this order). The temporary places are drawn at random, the one farthest from every goal, goal
# holding pose and current holding pose among feasible draws; a few seeds are tried.
PLANS: dict[str, tuple[list[int], list[int]]] = {
    "alcove3": ([2, 1, 0], [2, 1, 0]),
    "swap2": ([0], [1, 0]),
    "ring3": ([0], [2, 1, 0]),
    "ring4": ([0], [3, 2, 1, 0]),
    "swapring4": ([0, 1], [3, 0, 2, 1]),
    "corridor4": ([3, 2, 1, 0], [3, 2, 1, 0]),
    "dense8": ([0, 1, 2, 3], [4, 5, 6, 7, 0, 1, 2, 3]),
    "paper3": ([2, 1], [0, 1, 2]),
    **{f"bay{n}": (list(range(n - 1, 0, -1)), list(range(n))) for n in (2, 4, 6, 8, 10, 12)},
}


def _try_plan(world: World, scen: Scenario, aside: list[int], place: list[int], rng: np.random.Generator) -> bool:
    from subgoal_common.geometry import compose
    from subgoal_common.world import Transfer, TransferStatus

    state, robot = scen.start_state(), np.array(scen.robot_start)
    goal, sizes = scen.goal_state(), scen.sizes()
    goal_corners = rect_corners(goal, sizes)
    holdings = scen.holdings()
    goal_holds = np.array([compose(goal[i], holdings[i])[:2] for i in range(len(goal))])
    for i in aside:
        best: tuple[float, Transfer] | None = None
        for _ in range(80):
            temp = world.random_temporary(i, rng)
            if rects_overlap(rect_corners(temp[None], sizes[i : i + 1]), goal_corners).any():
                continue
            now = np.array([compose(state[j], holdings[j])[:2] for j in range(len(state)) if j != i])
            score = float(np.min(np.hypot(*(np.vstack([goal_holds, now, goal[:, :2]]) - temp[:2]).T)))
            if best is not None and score <= best[0]:
                continue
            res = world.transfer(state, robot, i, temp)
            if res.status is TransferStatus.DONE:
                best = (score, res)
        if best is None:
            return False
        state, robot = best[1].state, best[1].robot
    for i in place:
        res = world.transfer(state, robot, i, goal[i])
        if res.status is not TransferStatus.DONE:
            return False
        state, robot = res.state, res.robot
    return bool(same_configs(state, goal).all())


@pytest.mark.parametrize("name", sorted(PLANS))
def test_every_suite_scenario_can_be_solved(name: str) -> None:
    """The goal is reachable from the start with the robot and objects as given (feasibility only:
    the exact connectivity floods, no path lengths)."""
    from subgoal_common.world import PlannerConfig

    scen = load_scenario(name)
    world = World.from_scenario(scen, PlannerConfig(paths=False))
    aside, place = PLANS[name]
    assert any(_try_plan(world, scen, aside, place, np.random.default_rng(seed)) for seed in range(4))
    # and the goal really needs the temporary moves: the plan's placing order alone fails
    assert not _try_plan(world, scen, [], place, np.random.default_rng(0))
