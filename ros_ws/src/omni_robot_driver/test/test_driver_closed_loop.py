"""The driver's logic (DriverCore: localisation, planning, following, goals, lift) closing the loop on
the simulator's world (SimWorld: physics, drifting odometry, noisy laser), in-process, no ROS."""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from driver_harness import ClosedLoop
from omni_robot_driver.goals import GoalState
from subgoal_common.geometry import compose
from subgoal_common.scenario import Scenario, load_scenario, scenario_from_mapping


@pytest.fixture
def loops() -> Iterator[list[ClosedLoop]]:
    made: list[ClosedLoop] = []
    yield made
    for loop in made:
        loop.close()


def make(loops: list[ClosedLoop], scenario: Scenario | None = None, **kw: Any) -> ClosedLoop:
    loop = ClosedLoop(scenario if scenario is not None else load_scenario("field3"), **kw)
    loops.append(loop)
    return loop


TOUR = [(2.3, 0.4, 0.0), (2.4, 2.45, math.pi / 2), (0.4, 2.5, math.pi), (0.4, 0.45, -math.pi / 2)]


@pytest.mark.parametrize("drift", ["default", "doubled"])
def test_scan_matching_keeps_the_pose_within_3_cm_over_a_10_m_drive(loops: list[ClosedLoop], drift: str) -> None:
    sim: dict[str, Any] = {}
    if drift == "doubled":
        sim = {"odom_linear_scale_error": 0.03, "odom_angular_scale_error": 0.02, "odom_heading_noise": 0.02,
               "odom_position_noise": 0.004, "seed": 3}
    loop = make(loops, sim=sim)
    k = 0
    while loop.travelled() < 10.0:
        goal = TOUR[k % len(TOUR)]
        assert loop.run_until_final(loop.goal(*goal), 60.0).state is GoalState.REACHED
        k += 1
    loc, odo = loop.rec.errors()
    print(f"\n[{drift} drift] {loop.travelled():.1f} m in {loop.world.time:.0f} s sim: localised error max "
          f"{loc.max() * 1000:.1f} mm, mean {loc.mean() * 1000:.1f} mm; raw odometry error max "
          f"{odo.max() * 1000:.0f} mm")
    assert loc.max() < 0.03
    assert odo.max() > 3 * loc.max() and odo.max() > 0.05  # the odometry alone did drift


def test_goals_are_reached_within_a_centimetre_of_the_truth(loops: list[ClosedLoop]) -> None:
    loop = make(loops)
    for goal in [(2.3, 0.5, math.pi), (0.4, 2.4, 0.5), (1.2, 1.1, -1.0)]:
        st = loop.run_until_final(loop.goal(*goal), 60.0)
        assert st.state is GoalState.REACHED, st
        d, yaw = loop.truth_to(goal)
        assert d < 0.01 and yaw < math.radians(1.0)


def test_sim_time_in_jumps_still_reaches_the_goal(loops: list[ClosedLoop]) -> None:
    """Control ticks 1 to 4 periods apart (0.05-0.2 s of sim time between commands)."""
    loop = make(loops, tick_skips=(1, 1, 2, 3, 4), seed=5)
    goal = (2.3, 2.4, math.pi / 2)
    st = loop.run_until_final(loop.goal(*goal), 90.0)
    assert st.state is GoalState.REACHED, st
    d, yaw = loop.truth_to(goal)
    assert d < 0.015 and yaw < math.radians(1.5)
    assert loop.world.watchdog_stops == 0


def test_lifting_carrying_and_lowering_moves_the_object(loops: list[ClosedLoop]) -> None:
    loop = make(loops)
    ok, msg = loop.lift(True)
    assert not ok and "not at a holding pose" in msg  # the simulator refuses away from a holding pose
    hold = (0.55, 1.15, math.pi / 2)  # A at (0.55, 1.6, pi/2), holding (-0.45, 0, 0)
    assert loop.run_until_final(loop.goal(*hold), 60.0).state is GoalState.REACHED
    assert loop.lift(True) == (True, "A")
    a0 = loop.world.object_pose("A")
    goal = (0.55, 2.15, math.pi / 2)
    stamp = loop.goal(*goal)
    ok, msg = loop.lift(False)
    assert not ok and "refused by the driver" in msg and "is active" in msg  # no lowering while driving
    st = loop.run_until_final(stamp, 60.0)
    assert st.state is GoalState.REACHED and "carrying object A" in loop.rec.statuses[-3].message + "".join(
        s.message for s in loop.rec.statuses if s.goal == stamp)
    ok, msg = loop.lift(False)
    assert ok and "lowered object A" in msg
    a1 = loop.world.object_pose("A")
    assert math.hypot(a1[0] - a0[0], a1[1] - a0[1]) == pytest.approx(1.0, abs=0.02)
    # the driver now plans with A where it set it down: a goal on it is refused
    st = loop.run_until_final(loop.goal(float(a1[0]), float(a1[1]), 0.0), 5.0)
    assert st.state is GoalState.REFUSED and "object A" in st.message


def _blocked_bay() -> Scenario:
    """field3 plus an object D closing the bay's entrance (x = 1.0 .. 1.3, 2.5 cm from either wall)."""
    data = load_scenario("field3").to_dict()
    data = copy.deepcopy(data)
    data["objects"].append({"id": "D", "size": [0.3, 0.6], "start": [1.15, 3.175, 0.0], "goal": [1.0, 0.6, 0.0],
                            "holding": [-0.4, 0.0, 0.0]})
    return scenario_from_mapping(data, source="test:blocked_bay")


def test_an_object_the_driver_does_not_know_blocks_the_goal(loops: list[ClosedLoop]) -> None:
    # the layer kept all test long: it is emptied below by D's report, not by age
    loop = make(loops, _blocked_bay(), known=("A", "B", "C"), params={"stall_timeout": 3.0,
                                                                     "unknown_obstacle_keep": 3600.0})
    st = loop.run_until_final(loop.goal(2.3, 3.175, 0.0), 120.0)
    # at the stall the laser shows D; the bay is closed around it, so the replan takes the same way
    # (the layer never closes a way: a robot stalled against the obstacle may start in its margin)
    assert st.state is GoalState.BLOCKED and "no progress" in st.message, st
    assert "around the obstacles the laser showed: no collision-free path" in st.message, st
    assert any("without the laser's unknown obstacles" in s.message for s in loop.rec.statuses)
    assert len(loop.core.unknown_points(loop.world.time_ns)) > 10
    # the robot stands against D, inside the layer's margin: the way back is still planned and driven
    back = (0.4, 2.4, -math.pi / 2)
    st = loop.run_until_final(loop.goal(*back), 90.0)
    assert st.state is GoalState.REACHED and loop.truth_to(back)[0] < 0.01, st
    assert len(loop.core.unknown_points(loop.world.time_ns)) > 10
    # told about D, the driver refuses the same goal at once, and D explains what the laser saw
    loop.set_objects(["A", "B", "C", "D"])
    loop.build_world()
    st = loop.run_until_final(loop.goal(2.3, 3.175, 0.0), 5.0)
    assert st.state is GoalState.REFUSED and "no collision-free path" in st.message
    assert len(loop.core.unknown_points(loop.world.time_ns)) == 0


def test_objects_the_driver_does_not_know_do_not_spoil_localisation(loops: list[ClosedLoop]) -> None:
    """Nothing told about A, B, C: their laser returns are outliers to the map matching."""
    loop = make(loops, known=(), params={"stall_timeout": 3.0})
    for goal in [(1.3, 0.6, 0.0), (1.3, 1.9, 0.0), (2.3, 1.9, math.pi / 2)]:
        loop.run_until_final(loop.goal(*goal), 60.0)  # may bump into objects: the pose is what counts
    loc, _ = loop.rec.errors()
    assert loc.max() < 0.03


def test_a_new_goal_preempts_and_cancel_aborts_and_stops(loops: list[ClosedLoop]) -> None:
    loop = make(loops)
    first = loop.goal(2.3, 0.4, 0.0)
    loop.run_for(2.0)
    second = loop.goal(0.4, 2.4, 0.0)
    old = loop.last_status(first)
    assert old is not None and old.state is GoalState.ABORTED and old.message == f"pre-empted by goal {second}"
    assert old.remaining_m > 0.3
    loop.run_for(2.0)
    ok, text, out = loop.core.cancel(loop.world.time_ns)
    loop._take(out)
    assert ok and text == f"cancelled goal {second}"
    st = loop.last_status(second)
    assert st is not None and st.state is GoalState.ABORTED and st.message == "cancelled"
    loop.run_for(1.0)
    assert np.abs(loop.world.velocity).max() < 1e-9  # stopped (zero commands, then the watchdog)
    assert loop.core.cancel(loop.world.time_ns)[:2] == (False, "no active goal")


def test_the_same_goal_sent_again_is_not_a_new_goal(loops: list[ClosedLoop]) -> None:
    """A commander that missed a status re-sends its goal (same stamp): nothing is pre-empted, and a
    goal that already ended is answered with its final status instead of being driven again."""
    from omni_robot_driver.goals import Goal

    loop = make(loops)
    stamp = loop.goal(2.3, 0.4, 0.0)
    loop.run_for(2.0)
    again = Goal(stamp, np.array([2.3, 0.4, 0.0]))
    loop._take(loop.core.on_goal(again, loop.world.time_ns))
    st = loop.last_status(stamp)
    assert st is not None and st.state is GoalState.ACTIVE and st.message == "repeated goal: already active"
    assert loop.run_until_final(stamp, 60.0).state is GoalState.REACHED
    assert not [s for s in loop.rec.statuses if s.goal == stamp and s.state is GoalState.ABORTED]
    where = loop.world.robot_pose.copy()
    n = len(loop.rec.statuses)
    loop._take(loop.core.on_goal(again, loop.world.time_ns))
    assert [s.state for s in loop.rec.statuses[n:]] == [GoalState.REACHED]
    loop.run_for(1.0)
    assert np.allclose(loop.world.robot_pose, where, atol=1e-3)
    # and a new goal after it is driven as usual
    assert loop.run_until_final(loop.goal(2.3, 0.9, 0.0), 60.0).state is GoalState.REACHED
    assert loop.truth_to((2.3, 0.9, 0.0))[0] < 0.02


def test_a_goal_inside_the_bay_wall_is_refused(loops: list[ClosedLoop]) -> None:
    loop = make(loops)
    st = loop.run_until_final(loop.goal(1.5, 2.8, 0.0), 5.0)
    assert st.state is GoalState.REFUSED and "inside a wall or static obstacle" in st.message


def test_a_lift_answered_after_the_driver_gave_up_is_taken_up_when_the_simulator_says_so(
        loops: list[ClosedLoop]) -> None:
    """The simulator lifted A but its answer came too late for the driver (it told the executive
    "no answer"): the next lift request is refused by the simulator as "already carrying object A",
    and from then on the driver plans with A's footprint (before, it drove as if empty)."""
    loop = make(loops)
    hold = (0.55, 1.15, math.pi / 2)
    assert loop.run_until_final(loop.goal(*hold), 60.0).state is GoalState.REACHED
    res = loop.world.lift()  # the answer the driver never saw
    assert res.ok and loop.core.book.carried is None  # the driver thinks nothing is lifted
    ok, msg = loop.lift(True)
    assert not ok and msg == "refused: already carrying object A"
    assert any("the simulator holds object A" in line for line in loop.rec.log)
    assert loop.core.book.carried == "A"
    st = loop.run_until_final(loop.goal(0.55, 2.15, math.pi / 2), 60.0)
    assert st.state is GoalState.REACHED and "carrying object A" in "".join(
        s.message for s in loop.rec.statuses if s.goal == st.goal)


def _two_passages() -> Scenario:
    """3 m x 2 m, a wall at x 1.4-1.6 from y 0.8 to 1.4: a lower and an upper passage. D (0.2 x 0.4)
    stands in the lower passage at (1.5, 0.25), leaving 0.35 m above it: too narrow for the robot."""
    return scenario_from_mapping({
        "name": "two_passages", "field": {"width": 3.0, "height": 2.0}, "cell": 0.05,
        "robot": {"radius": 0.2, "start": [0.4, 0.4, 0.0]},
        "obstacles": [{"x": 1.4, "y": 0.8, "width": 0.2, "height": 0.6}],
        "objects": [{"id": "D", "size": [0.2, 0.4], "start": [1.5, 0.25, 0.0], "goal": [0.9, 1.6, 0.0],
                     "holding": [-0.4, 0.0, 0.0]}],
    }, source="test:two_passages")


@pytest.mark.parametrize("layer", ["on", "off"])
def test_an_object_perceived_in_the_wrong_place_is_driven_around_once_the_laser_shows_it(
        loops: list[ClosedLoop], layer: str) -> None:
    """The wedge of a CI run: perception put an object 10 cm off, the path planned around the belief
    ran into the real one, and the stall's replan took the same way. Here the driver believes D 0.6 m
    to the right of where it is, so the lower passage looks open. At the stall, the laser's view of
    D (no map wall, no known object explains it) makes the replan take the upper passage."""
    params: dict[str, Any] = {"stall_timeout": 3.0}
    if layer == "off":
        params["unknown_obstacle_range"] = 0.0
    loop = make(loops, _two_passages(), params=params)
    d = loop.core.book.perceived["D"]
    loop.core.on_objects([d.with_pose(np.array([2.1, 0.25, 0.0]))], loop.world.time_ns)
    loop.build_world()
    goal = (2.6, 0.4, 0.0)
    st = loop.run_until_final(loop.goal(*goal), 120.0)
    truth = np.array(loop.rec.truth)
    if layer == "off":  # without the layer: the same way twice, then "blocked"
        assert st.state is GoalState.BLOCKED and "no progress" in st.message, st
        assert truth[:, 1].max() < 0.8
        return
    assert st.state is GoalState.REACHED, (st, loop.rec.log[-5:])
    assert any("the laser shows" in s.message and "replanned" in s.message for s in loop.rec.statuses)
    assert truth[:, 1].max() > 1.4 + 0.2  # it went by the upper passage
    assert loop.truth_to(goal)[0] < 0.01
    assert np.allclose(loop.world.object_pose("D"), [1.5, 0.25, 0.0], atol=0.01)  # D was not pushed away
    # a later goal still plans around what the laser saw (kept for unknown_obstacle_keep)
    assert len(loop.core.unknown_points(loop.world.time_ns)) > 0



def test_the_unknown_obstacle_layer_never_closes_a_way(loops: list[ClosedLoop]) -> None:
    """A bench run: a load stalled against an object not recognized yet, the undo goal started inside
    the layer's margin and was refused ("no free pose within 0.15 m"), so the load was set down where
    it boxed the others in. Points all round the robot (nothing is there): the goal is still driven,
    planned without them, and the layer forgets them after unknown_obstacle_keep."""
    loop = make(loops, params={"unknown_obstacle_keep": 20.0})
    loop.run_for(0.5)  # odometry and a pose first
    a = np.linspace(0.0, 2.0 * math.pi, 90, endpoint=False)
    ring = np.column_stack([0.4 + 0.21 * np.cos(a), 0.4 + 0.21 * np.sin(a)])
    assert loop.core.add_unknown(ring, loop.world.time_ns) == 90
    assert loop.core.add_unknown(ring, loop.world.time_ns) == 0  # the same points are not new
    jitter = np.random.default_rng(1).uniform(-0.01, 0.01, ring.shape)  # the laser's noise: the same surface
    assert loop.core.add_unknown(ring + jitter, loop.world.time_ns) == 0
    assert loop.core.add_unknown(ring + np.array([0.05, 0.0]), loop.world.time_ns) > 0  # 5 cm further: new
    goal = (2.3, 0.4, 0.0)
    stamp = loop.goal(*goal)
    assert loop.run_until_final(stamp, 60.0).state is GoalState.REACHED
    mine = [s.message for s in loop.rec.statuses if s.goal == stamp]
    assert "without the laser's unknown obstacles" in mine[0], mine
    assert loop.truth_to(goal)[0] < 0.01
    loop.run_for(20.0)
    assert len(loop.core.unknown_points(loop.world.time_ns)) == 0

def test_a_load_stalled_against_an_unknown_object_is_carried_back_the_way_it_came(loops: list[ClosedLoop]) -> None:
    """The undo of a carry blocked by an object not recognized yet: A carried towards the bay that D
    (unknown) closes, blocked with the load against D (which the load hides from the laser); the goal
    back to where A was lifted is driven."""
    loop = make(loops, _blocked_bay(), known=("A", "B", "C"), params={"stall_timeout": 3.0})
    hold = (0.55, 1.15, math.pi / 2)  # A at (0.55, 1.6, pi/2), holding (-0.45, 0, 0)
    assert loop.run_until_final(loop.goal(*hold), 60.0).state is GoalState.REACHED
    assert loop.lift(True) == (True, "A")
    st = loop.run_until_final(loop.goal(2.0, 3.175, 0.0), 180.0)  # A to its goal (2.45, 3.175, 0)
    assert st.state is GoalState.BLOCKED and "no progress" in st.message, st
    st = loop.run_until_final(loop.goal(*hold), 120.0)
    assert st.state is GoalState.REACHED, st
    assert loop.truth_to(hold)[0] < 0.01



def test_a_goal_no_plan_reaches_is_refused_for_its_own_reason_not_the_layers(loops: list[ClosedLoop]) -> None:
    """Failing with the layer (the start inside it) and without it (the bay closed by D, known): the
    refusal names the failure without the layer."""
    loop = make(loops, _blocked_bay())
    loop.run_for(0.5)
    a = np.linspace(0.0, 2.0 * math.pi, 90, endpoint=False)
    loop.core.add_unknown(np.column_stack([0.4 + 0.21 * np.cos(a), 0.4 + 0.21 * np.sin(a)]), loop.world.time_ns)
    st = loop.run_until_final(loop.goal(2.3, 3.175, 0.0), 5.0)
    assert st.state is GoalState.REFUSED and st.message.startswith("no collision-free path"), st


def test_a_driver_killed_while_carrying_goes_on_from_its_state(loops: list[ClosedLoop]) -> None:
    """Issue 17: the driver process dies with A on the lift and a goal in flight; a new core made from
    the snapshot it left (through JSON, as the state file holds it) localises where the robot is
    (the odometry ran on), plans with A's footprint and drives the same goal to its end."""
    import json

    from omni_robot_driver.core import CoreConfig, DriverCore
    from omni_robot_driver.params import parse_params
    from subgoal_common.occupancy import MapGrid

    loop = make(loops, sim={"seed": 2})
    hold = (0.55, 1.15, math.pi / 2)
    assert loop.run_until_final(loop.goal(*hold), 60.0).state is GoalState.REACHED
    assert loop.lift(True) == (True, "A")
    goal = (0.55, 2.15, math.pi / 2)
    stamp = loop.goal(*goal)
    loop.run_for(2.0)
    assert loop.last_status(stamp).state is GoalState.ACTIVE  # type: ignore[union-attr]
    state = json.loads(json.dumps(loop.core.snapshot()))
    # the kill: a fresh core, its initial pose the killed one's map->odom correction
    scen = loop.world.scenario
    core = DriverCore(CoreConfig.from_params(parse_params({}), scen.robot_radius, DriverCore.restarted_pose(state)))
    loop.core = core
    loop.run_for(0.5)  # odometry and scans arrive before the map does
    core.set_map(MapGrid(loop.world.occupancy() > 50, scen.cell))
    loop._take(core.restore(state, loop.world.time_ns))
    assert core.book.carried == "A" and core.active is not None and core.active.goal.stamp == stamp
    loop.build_world()  # a planner of the map alone, before /objects: the goal waits for A's footprint
    loop.run_for(1.0)
    assert loop.last_status(stamp).state is GoalState.ACTIVE  # type: ignore[union-attr]
    loop.set_objects([o.id for o in scen.objects])
    loop.build_world()
    assert loop.truth_error()[0] < 0.03
    st = loop.run_until_final(stamp, 120.0)
    assert st.state is GoalState.REACHED, st
    assert "carrying object A" in "".join(s.message for s in loop.rec.statuses if s.goal == stamp)
    assert loop.truth_to(goal)[0] < 0.015
    a = loop.world.object_pose("A")
    assert math.hypot(a[0] - 0.55, a[1] - 2.6) < 0.02  # A came along: 0.45 m ahead of the robot


RING4 = "ring4"  # the suite's ring of four (subgoal_common/scenarios/ring4.yaml)


def _ring_transfers() -> list[tuple[str, tuple[float, float, float]]]:
    """A plan of the core for ring4 (each goal is another object's start): A out of the way (a target
    the core's World.transfer accepts, found once), then D, C, B to their goals, then A."""
    scen = load_scenario(RING4)
    goal = {o.id: o.goal for o in scen.objects}
    return [("A", (2.625, 2.325, -math.pi / 2)), ("D", goal["D"]), ("C", goal["C"]), ("B", goal["B"]),
            ("A", goal["A"])]


def test_carries_the_core_plans_on_the_ring_are_driven_without_touching_anything(loops: list[ClosedLoop]) -> None:
    """Issue 17 item 2: on the 4-object ring every transfer the core (World.transfer) plans is driven,
    with perception's estimates 1 cm / 0.6 deg off (so the load sits off its nominal place on the lift
    too): the driver's footprint and clearance are the core's (the same World), the simulator's contact
    model the exact shapes, and the 3.8 cm clearance covers the estimates' errors. (What blocked these
    carries in the whole graph were objects not recognized yet: next test.)"""
    from subgoal_common.world import TransferStatus, World

    scen = load_scenario(RING4)
    core_world = World.from_scenario(scen)
    loop = make(loops, scen, sim={"seed": 4})
    rng = np.random.default_rng(7)
    ids = [o.id for o in scen.objects]

    def perceive() -> None:
        from omni_robot_driver.planning import KnownObject

        loop.core.on_objects([KnownObject(o.id, loop.world.object_pose(o.id) + rng.normal(0.0, 1.0, 3)
                                          * np.array([0.01, 0.01, 0.01]), np.array(o.size), np.array(o.holding))
                              for o in scen.objects], loop.world.time_ns)

    perceive()
    for oid, target in _ring_transfers():
        i = ids.index(oid)
        known = np.array([loop.core.book.perceived[o].pose for o in ids])
        plan = core_world.transfer(known, loop.world.robot_pose, i, np.array(target))
        assert plan.status is TransferStatus.DONE, (oid, target, plan.status)  # the core says: feasible
        hold, dest = core_world.holding_pose(i, known[i]), core_world.holding_pose(i, np.array(target))
        assert loop.run_until_final(loop.goal(*hold), 120.0).state is GoalState.REACHED, (oid, loop.rec.log[-3:])
        assert loop.lift(True) == (True, oid)
        st = loop.run_until_final(loop.goal(*dest), 180.0)
        assert st.state is GoalState.REACHED, (oid, st)
        assert loop.lift(False)[0]
        perceive()
    assert not loop.rec.contacts, sorted(set(loop.rec.contacts))
    for o in scen.objects:
        p = loop.world.object_pose(o.id)
        assert math.hypot(p[0] - o.goal[0], p[1] - o.goal[1]) < 0.05, (o.id, p)
    assert not [s for s in loop.rec.statuses if "no progress" in s.message]


def test_an_object_not_recognized_yet_on_the_way_is_driven_around_before_the_robot_touches_it(
        loops: list[ClosedLoop]) -> None:
    """The ring's failing case: only A recognized, the core plans the way to A's holding pose through
    D (D is in no World yet). Before, the driver ran into D, stalled, replanned after 6 s of pushing
    and gave up "blocked: no progress ... something the driver does not know blocks the way". Now a
    scan showing a surface on the rest of the path that no map or known object explains puts it into
    the unknown-obstacle layer and the path is replanned around it at once (with `unknown_ahead`, off
    by default: the driver core says why)."""
    scen = load_scenario(RING4)
    loop = make(loops, scen, known=("A",), params={"unknown_ahead": True})
    hold = compose(np.array(scen.objects[0].start), np.array(scen.objects[0].holding))
    st = loop.run_until_final(loop.goal(*hold), 120.0)
    assert st.state is GoalState.REACHED, (st, loop.rec.log[-5:])
    mine = [s.message for s in loop.rec.statuses if s.goal == st.goal]
    assert any("on the path that no map or known object explains" in m for m in mine), mine
    assert not any("no progress" in m for m in mine), mine
    assert not loop.rec.contacts, sorted(set(loop.rec.contacts))
    assert loop.truth_to(tuple(hold))[0] < 0.01
    assert loop.lift(True) == (True, "A")
