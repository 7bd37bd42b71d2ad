"""The scenario generator (`core.scenario_gen`), the certificates of infeasibility
(`core.certificates`) and `subgoal-scenario` on hand-checked cases."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from subgoal_common.geometry import point_rect_distance, rect_corners, rects_overlap
from subgoal_common.scenario import load_scenario, parse_scenario
from subgoal_common.world import TransferStatus, World
from subgoal_planner.cli import scenario as cli
from subgoal_planner.core.candidates import candidate_set
from subgoal_planner.core.certificates import find_cycle, hold_blocked_by, quick_no_plan
from subgoal_planner.core.plan_types import NoPlanReason
from subgoal_planner.core.scenario_gen import (
    GenerationError,
    GeneratorSettings,
    first_plan_found,
    random_scenario,
    scenario_yaml,
    solvability,
)

pytestmark = pytest.mark.unit

# A (heading 0, held 0.25 m behind, at x 0.75) and B (heading pi, held at x 0.85): each holding pose
# lies under the other object (A spans x 0.9-1.1, B 0.5-0.7; the robot disk has radius 0.1), so
# neither can be lifted first. Their goals are in the open.
LIFT_LOCK = """
name: lift_lock
field: {width: 3.0, height: 2.0}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 1.8, 0.0]}
objects:
  - {id: A, size: [0.2, 0.2], start: [1.0, 0.5, 0.0], goal: [2.0, 1.5, 0.0], holding: [-0.25, 0.0, 0.0]}
  - {id: B, size: [0.2, 0.2], start: [0.6, 0.5, 3.141592653589793], goal: [2.5, 0.5, 0.0],
     holding: [-0.25, 0.0, 0.0]}
"""

# the same lock at the goals: whichever is set down last, its holding pose lies under the other's goal
GOAL_LOCK = """
name: goal_lock
field: {width: 3.0, height: 2.0}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 1.8, 0.0]}
objects:
  - {id: A, size: [0.2, 0.2], start: [2.0, 1.5, 0.0], goal: [1.0, 0.5, 0.0], holding: [-0.25, 0.0, 0.0]}
  - {id: B, size: [0.2, 0.2], start: [2.5, 0.5, 0.0], goal: [0.6, 0.5, 3.141592653589793],
     holding: [-0.25, 0.0, 0.0]}
"""

# A's goal lies in a pocket whose mouth (0.1 m) no robot passes
POCKET = """
name: pocket
field: {width: 2.0, height: 1.5}
cell: 0.05
robot: {radius: 0.1, start: [0.2, 0.2, 0.0]}
obstacles:
  - {x: 1.2, y: 0.5, width: 0.8, height: 0.05}
  - {x: 1.2, y: 0.55, width: 0.05, height: 0.3}
  - {x: 1.2, y: 1.0, width: 0.05, height: 0.5}
objects:
  - {id: A, size: [0.2, 0.2], start: [0.5, 0.75, 0.0], goal: [1.7, 0.9, 0.0], holding: [-0.25, 0.0, 0.0]}
"""


def world_of(text: str) -> tuple[World, np.ndarray, np.ndarray]:
    scen = parse_scenario(text, "test")
    return World.from_scenario(scen), scen.start_state(), scen.goal_state()


# --- certificates ---------------------------------------------------------------------------------------------


def test_find_cycle_on_hand_made_graphs() -> None:
    assert find_cycle([set(), {0}, {1}]) is None  # a chain 2 -> 1 -> 0
    assert find_cycle([{1}, {2}, {0}]) == [0, 1, 2]
    cyc = find_cycle([{1}, {2}, {1}, set()])  # 1 <-> 2, entered from 0
    assert cyc is not None and sorted(cyc) == [1, 2]
    assert find_cycle([{0}]) == [0]


def test_holding_poses_under_each_other_are_found() -> None:
    w, start, goal = world_of(LIFT_LOCK)
    assert hold_blocked_by(w, start) == [{1}, {0}]
    assert hold_blocked_by(w, goal) == [set(), set()]


def test_objects_that_cannot_be_lifted_are_certified() -> None:
    w, start, goal = world_of(LIFT_LOCK)
    got = quick_no_plan(w, start, goal)
    assert got is not None and got[0] is NoPlanReason.LIFT_BLOCKED
    assert "A -> B -> A" in got[1]


def test_goal_holding_poses_under_each_other_are_certified() -> None:
    w, start, goal = world_of(GOAL_LOCK)
    got = quick_no_plan(w, start, goal)
    assert got is not None and got[0] is NoPlanReason.HOLD_UNDER_GOAL


def test_one_holding_pose_under_another_start_is_no_certificate() -> None:
    """Only A's holding pose is under B: B moves first, no cycle, no certificate."""
    w, start, goal = world_of(LIFT_LOCK.replace("start: [0.6, 0.5, 3.141592653589793]", "start: [0.6, 0.5, 0.0]"))
    assert hold_blocked_by(w, start) == [{1}, set()]
    assert quick_no_plan(w, start, goal) is None


# --- the generator --------------------------------------------------------------------------------------------


def test_same_seed_same_file_other_seed_other_file() -> None:
    a = scenario_yaml(random_scenario(GeneratorSettings(objects=4, seed=3, width=3.0, height=2.5)))
    b = scenario_yaml(random_scenario(GeneratorSettings(objects=4, seed=3, width=3.0, height=2.5)))
    c = scenario_yaml(random_scenario(GeneratorSettings(objects=4, seed=4, width=3.0, height=2.5)))
    assert a == b and a != c


@pytest.mark.parametrize(("n", "w", "h", "k", "seed"), [(3, 2.5, 2.5, 1, 0), (6, 4.0, 3.0, 2, 1), (8, 5.0, 4.0, 3, 2)])
def test_a_generated_scenario_is_valid_and_solvable(n: int, w: float, h: float, k: int, seed: int,
                                                    tmp_path: Path) -> None:
    scen = random_scenario(GeneratorSettings(objects=n, seed=seed, width=w, height=h, obstacles=k))
    path = tmp_path / "s.yaml"
    path.write_text(scenario_yaml(scen))
    again = load_scenario(path)  # the loader validates the file
    assert again.content_hash() == scen.content_hash()
    assert again.n_objects == n and len(again.obstacles) <= k and (again.width, again.height) == (w, h)
    world = World.from_scenario(again)  # every holding pose reachable, robot start free
    steps = first_plan_found(world, again, 5_000)
    assert steps is not None
    # the plan replays with World.transfer, transfer by transfer, and ends at the goal
    cands = candidate_set(world, again.start_state(), again.goal_state(), 0.5)
    state, robot = again.start_state(), np.array(again.robot_start)
    for i, to, cost in steps:
        res = world.transfer(state, robot, i, cands.poses[i][to])
        assert res.status is TransferStatus.DONE and res.distance == pytest.approx(cost, abs=1e-9)
        state, robot = res.state, res.robot
    assert np.allclose(state, again.goal_state())


def test_starts_are_drawn_onto_other_objects_goals() -> None:
    """With interlock 1 every start is drawn next to another object's goal first: over a few seeds,
    most objects' start footprint or start holding pose overlaps another object's goal (so that object
    must leave before the other is placed); with interlock 0 far fewer do."""
    def share(interlock: float) -> float:
        hits = total = 0
        for seed in range(3):
            scen = random_scenario(GeneratorSettings(objects=5, seed=seed, width=4.0, height=3.0, obstacles=0,
                                                     interlock=interlock))
            world = World.from_scenario(scen)
            start, goal = scen.start_state(), scen.goal_state()
            gc = rect_corners(goal, world.sizes).reshape(-1, 4, 2)
            sc = rect_corners(start, world.sizes).reshape(-1, 4, 2)
            for j in range(len(start)):
                hold = world.holding_pose(j, start[j])[:2]
                others = [i for i in range(len(start)) if i != j]
                under = (point_rect_distance(np.broadcast_to(hold, (len(others), 2)), gc[others]) < world.robot_radius)
                hits += bool(rects_overlap(sc[j][None], gc[others]).any() or under.any())
                total += 1
        return hits / total
    high, low = share(1.0), share(0.0)
    assert high >= 0.5 and high > low


def test_an_impossible_request_is_one_line() -> None:
    with pytest.raises(GenerationError, match="no scenario passed the checks in 3 draws"):
        random_scenario(GeneratorSettings(objects=16, seed=0, width=1.5, height=1.5, obstacles=0, attempts=3))
    with pytest.raises(GenerationError, match=r"objects must be 1\.\.16"):
        random_scenario(GeneratorSettings(objects=0))


# --- solvability and the CLI ----------------------------------------------------------------------------------


def test_solvability_names_the_reason() -> None:
    for text, reason in ((LIFT_LOCK, "lift_blocked"), (GOAL_LOCK, "hold_under_goal"), (POCKET, "object_alone")):
        scen = parse_scenario(text, "test")
        got = solvability(World.from_scenario(scen), scen, 5_000)
        assert got.solvable is False and got.reason == reason, (text, got)
    scen = load_scenario("paper3")
    got = solvability(World.from_scenario(scen), scen, 30_000)
    assert got.solvable is True and got.transfers >= 3 and math.isfinite(got.cost)


def test_cli_random_writes_the_same_file_and_check_reads_it(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    argv = ["random", "--objects", "3", "--seed", "7", "--field", "3", "2.5", "--obstacles", "1"]
    assert cli.main([*argv, "--out", str(a)]) == 0
    assert cli.main([*argv, "--out", str(b)]) == 0
    assert a.read_text() == b.read_text()
    capsys.readouterr()
    assert cli.main(["check", str(a)]) == 0
    assert "solvable: a plan of" in capsys.readouterr().out
    lock = tmp_path / "lock.yaml"
    lock.write_text(LIFT_LOCK)
    assert cli.main(["check", str(lock)]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "not solvable: lift_blocked" in out[0]
