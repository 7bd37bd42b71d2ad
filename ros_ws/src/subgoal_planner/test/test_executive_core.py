"""Unit tests of the executive core (`subgoal_planner.executive`) against an in-process driver and
perception double: no ROS, simulated time. The behaviours the node tests covered, and more."""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from executive_fake import CARRY_S, FakeRobot
from subgoal_common.cspace import GridSpec
from subgoal_common.geometry import compose, inverse, point_rect_distance, rect_corners, rects_overlap
from subgoal_common.objects import RecognizedObject
from subgoal_common.scenario import load_scenario
from subgoal_common.world import CSpacePool, occupancy_from_scenario
from subgoal_planner.core.library import LibraryError, SeriesRecord, build_library, load_library
from subgoal_planner.executive import (
    DEFAULTS,
    PARAM_DOCS,
    DriverLinks,
    Executive,
    InputError,
    LiftKind,
    Log,
    Phase,
    RequestLift,
    SendGoal,
    goal_key,
    params_from,
)
from subgoal_planner.executive.beliefs import Beliefs
from subgoal_planner.executive.placement import (
    free_placement,
    near_strips,
    reachable_temporary,
    unknown_reach,
    unrecognized_strips,
)


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("lib") / "field3.npz"
    build_library(load_scenario("field3"), initial_states=4, seed=3, workers=1).save(path)
    return path


def finish_keeping_placements(fake: FakeRobot) -> None:
    """The core finishes every object, never taking an object it placed for moved, every task done."""
    fake.run_until(lambda: fake.all_at_goal("ABC"), 600, "all objects at their goals")
    assert "not where it was put" not in fake.log()
    done = fake.rec.of("task_done")
    assert len(done) >= 3 and all(e["ok"] for e in done)


def test_params_accept_an_int_for_a_float_and_name_a_bad_value() -> None:
    assert params_from({"goal_timeout_s": 60}).goal_timeout_s == 60.0
    assert isinstance(params_from({"goal_timeout_s": 60}).goal_timeout_s, float)
    with pytest.raises(InputError, match=r"parameter goal_timeout_s = -1: must be"):
        params_from({"goal_timeout_s": -1})
    with pytest.raises(InputError, match="parameter lift_retries"):
        params_from({"lift_retries": 1.5})
    with pytest.raises(InputError, match=r"parameter library = '/nonexistent\.npz': no such file"):
        params_from({"library": "/nonexistent.npz"})
    with pytest.raises(InputError, match=r"unknown parameter\(s\) nope"):
        params_from({"nope": 1})
    assert set(DEFAULTS) == set(PARAM_DOCS)


def test_goal_keys_are_the_drivers_stamp_keys() -> None:
    assert goal_key(12_000_000_345) == "12.000000345"
    assert goal_key(0) == "0.000000000"


def test_start_up_lowers_the_lift_first_and_waits_for_the_answer(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library)
    cmds = fake.core.tick(0.25, DriverLinks())
    assert [c for c in cmds if isinstance(c, RequestLift)] == [RequestLift(False, 1, LiftKind.STARTUP)]
    assert fake.core.phase is Phase.STARTUP
    # no answer: the core goes on after STARTUP_S, without lowering twice
    later = fake.core.tick(5.0, DriverLinks()) + fake.core.tick(10.5, DriverLinks())
    assert not [c for c in later if isinstance(c, RequestLift)]
    assert fake.core.phase is Phase.IDLE  # type: ignore[comparison-overlap]  # tick() changed it


def test_one_object_then_reselection_for_three(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library)
    fake.run_until(lambda: fake.at_goal("A") and fake.state().get("state") == "idle", 300, "A carried to its goal")
    sel = fake.rec.of("selected")
    assert sel and sel[0]["kind"] == "direct" and sel[0]["goal_set"] == ["A"]
    fake.recognize("B")
    fake.recognize("C")
    fake.run_until(lambda: fake.all_at_goal("ABC"), 600, "all objects at their goals")
    assert fake.rec.kinds().count("discovered") == 3
    lib_sel = [e for e in fake.rec.of("selected") if e["kind"] == "library"]
    assert lib_sel and lib_sel[-1]["goal_set"] == ["A", "B", "C"] and lib_sel[-1]["series"] is not None
    done = fake.rec.of("task_done")
    assert done and all(e["ok"] for e in done)
    assert "finished" in fake.rec.kinds() and fake.rec.markers > 0
    # the latched state is published on changes only
    assert all(a != b for a, b in zip(fake.rec.states, fake.rec.states[1:], strict=False))


def test_a_stale_estimate_of_a_placed_object_does_not_override_where_it_was_put(library: Path) -> None:
    finish_keeping_placements(FakeRobot("field3", ["A", "B", "C"], library, lagging=True))


def test_a_mid_carry_estimate_handled_after_the_set_down_is_not_a_moved_object(library: Path) -> None:
    fake = FakeRobot("field3", ["A", "B", "C"], library, late=True)
    finish_keeping_placements(fake)
    assert "finished" in fake.rec.kinds()


def test_a_target_reached_off_by_7_cm_is_driven_to_again_before_lowering(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library, overshoot=0.07)
    fake.run_until(lambda: fake.at_goal("A") and fake.carrying is None and fake.state().get("state") == "idle",
                   300, "A at its goal")
    assert fake.rec.lift_calls == [False, True, False]  # start-up lower, lifted once, lowered once
    assert "from it: sending the goal again (1 of 2)" in fake.log()


def test_objects_perceived_near_their_goals_count_as_there(library: Path) -> None:
    fake = FakeRobot("field3", [], library, late=True)
    for o in fake.scen.objects:
        fake.poses[o.id] = np.array(o.goal)
    for oid in "ABC":
        fake.known.append(oid)
    fake.publish_objects()
    fake.run_until(lambda: "finished" in fake.rec.kinds(), 120, "the executive to finish")
    fake.run_for(5.0)
    assert fake.state().get("all_at_goal")
    assert True not in fake.rec.lift_calls and not fake.rec.of("task_started")


def test_restart_lowers_what_is_on_the_lift_then_finishes(library: Path) -> None:
    fake = FakeRobot("field3", ["A", "B", "C"], library)
    fake.run_until(lambda: fake.carrying is not None, 300, "an object lifted")
    carried = fake.carrying
    n_lifts = len(fake.rec.lift_calls)
    fake.pending_status = None  # the old process's goal dies with it
    fake.start_core()  # a new process: everything from the latched topics
    fake.run_until(lambda: len(fake.rec.lift_calls) > n_lifts, 60, "the restarted executive to use the lift")
    assert fake.rec.lift_calls[n_lifts] is False and carried is not None
    assert any(e["reason"] == "restart: lowered the object on the lift" for e in fake.rec.of("interrupted"))
    fake.run_until(lambda: fake.all_at_goal("ABC"), 600, "all objects at their goals after restart")


def test_a_reflector_seen_while_carrying_is_read_after_the_transfer(library: Path) -> None:
    fake = FakeRobot("field3", ["B"], library)
    fake.run_until(lambda: fake.carrying == "B", 300, "B lifted")
    fake.candidates = [(1.75, 1.2, math.pi, None),  # B's near face where it stood: on its trace
                       (1.65, 2.3, 0.0, "C")]  # C's +x face
    fake.run_until(lambda: "C" in fake.known, 300, "the executive to go and read C's code")
    fake.run_until(lambda: fake.all_at_goal("BC"), 600, "B and C at their goals")
    assert not fake.rec.of("interrupted")  # B was not set down on the way
    first_done = next(e for e in fake.rec.of("task_done") if e["id"] == "B")
    assert first_done["ok"] and first_done["purpose"] == "goal"
    disc = next(e for e in fake.rec.of("discovered") if e["id"] == "C")
    assert disc["t"] >= first_done["t"]
    assert any(e["t"] >= disc["t"] and "C" in e["goal_set"] for e in fake.rec.of("selected"))
    front = [p for p in fake.approaches if math.hypot(p[0] - 1.65, p[1] - 2.3) <= 0.8]
    assert front and abs(math.remainder(float(front[0][2]) - math.pi, 2 * math.pi)) < 0.6
    assert "(1.75, 1.20)" not in fake.log()


def test_a_reflector_seen_while_carrying_interrupts_an_unfinished_rearrangement_after_the_transfer(
        library: Path) -> None:
    fake = FakeRobot("field3", ["A", "B"], library)
    fake.run_until(lambda: fake.carrying is not None, 300, "a first object lifted")
    fake.candidates = [(1.65, 2.3, 0.0, "C")]
    fake.run_until(lambda: "C" in fake.known, 300, "the executive to go and read C's code")
    fake.run_until(lambda: fake.all_at_goal("ABC"), 900, "A, B and C at their goals")
    first_done = fake.rec.of("task_done")[0]
    interrupted = fake.rec.of("interrupted")
    assert len(interrupted) == 1, interrupted
    it = interrupted[0]
    assert it["reason"] == "unrecognized reflector while carrying: read after the transfer"
    assert it["id"] == first_done["id"] and it["dropped_at"] == pytest.approx(list(first_done["to"]), abs=1e-6)
    disc = next(e for e in fake.rec.of("discovered") if e["id"] == "C")
    assert disc["t"] >= it["t"] >= first_done["t"]
    assert not [e for e in fake.rec.of("task_started") if first_done["t"] < e["t"] < disc["t"]]
    assert any(e["t"] >= disc["t"] and e["goal_set"] == ["A", "B", "C"] for e in fake.rec.of("selected"))


def test_an_unrecognized_object_at_the_carrys_target_sends_the_load_back_and_is_read_first(
        library: Path) -> None:
    # ring4, whole graph: D carried to its goal, where an object not recognized yet stood; the carry
    # ended blocked against it, twice. Here a reflector shows up at B's goal while B is on its way
    fake = FakeRobot("field3", ["B"], library, slow_carry=True)
    fake.run_until(lambda: fake.carrying == "B", 300, "B lifted")
    source = fake.poses["B"].copy()
    fake.candidates = [(1.75, 3.175, math.pi, "C")]  # the -x face of something standing at B's goal
    fake.run_until(lambda: "C" in fake.known, 300, "the executive to carry B back and read the code")
    interrupted = fake.rec.of("interrupted")
    assert [e["reason"] for e in interrupted] == ["unrecognized object at the target: carried back"], interrupted
    back = fake.rec.of("task_done")[0]
    assert back["id"] == "B" and back["to"][:2] == pytest.approx(list(source[:2]), abs=1e-6)  # where lifted
    assert fake.poses["B"][:2] == pytest.approx(source[:2], abs=1e-6)  # never reached the occupied target
    assert abs(math.remainder(float(fake.poses["B"][2] - source[2]), 2 * math.pi)) < 1e-6
    disc = next(e for e in fake.rec.of("discovered") if e["id"] == "C")
    assert not [e for e in fake.rec.of("task_started") if back["t"] < e["t"] < disc["t"]]
    fake.run_until(lambda: fake.all_at_goal("BC"), 600, "B and C at their goals")


def test_a_reflector_away_from_the_target_does_not_send_the_load_back(library: Path) -> None:
    fake = FakeRobot("field3", ["B"], library, slow_carry=True)
    fake.run_until(lambda: fake.carrying == "B", 300, "B lifted")
    fake.candidates = [(1.65, 2.3, 0.0, "C")]  # C's +x face, 0.75 m from B's target
    fake.run_until(lambda: "C" in fake.known, 300, "the executive to read C's code")
    assert not fake.rec.of("interrupted")
    first = fake.rec.of("task_done")[0]
    assert first["id"] == "B" and first["purpose"] == "goal" and first["to"] == pytest.approx([1.95, 3.175, 0.0])


def test_a_new_object_while_carrying_interrupts_and_reselects(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library)
    fake.run_until(lambda: fake.carrying == "A", 300, "A lifted")
    fake.recognize("B")
    fake.run_until(lambda: fake.all_at_goal("AB"), 600, "A and B at their goals")
    found = next(e for e in fake.rec.of("discovered") if e["id"] == "B")
    interrupted = fake.rec.of("interrupted")
    assert len(interrupted) == 1, interrupted
    assert interrupted[0]["id"] == "A" and interrupted[0]["reason"] == "new object while carrying"
    assert interrupted[0]["dropped_at"] is not None and interrupted[0]["t"] >= found["t"]
    assert any(e["kind"] == "library" and e["goal_set"] == ["A", "B"] and e["t"] >= interrupted[0]["t"]
               for e in fake.rec.of("selected"))
    done = fake.rec.of("task_done")
    assert done[0]["id"] == "A" and done[0]["to"] == pytest.approx(list(interrupted[0]["dropped_at"]), abs=1e-3)


def test_an_unanswered_goal_is_sent_again_with_the_same_key(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library, ack=False)
    fake.run_until(lambda: len(fake.rec.goals) >= 2, 30, "the goal sent again")
    first, again = fake.rec.goals[0], fake.rec.goals[1]
    assert again.stamp_ns == first.stamp_ns and np.allclose(again.pose, first.pose)
    assert fake.t >= 2.0  # not before ACK_S without a status


def test_a_goal_the_driver_never_reaches_fails_after_the_timeout(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library, goal_timeout_s=5.0)
    fake.run_until(lambda: bool(fake.rec.goals), 30, "a first goal")
    fake.ack = True
    fake.pending_status = None
    # an acknowledged goal that is never reached: the core counts its age and gives it up
    key = goal_key(fake.rec.goals[-1].stamp_ns)
    fake.apply(fake.core.on_status(key, "active", "", fake.t))
    fake.run_until(lambda: bool(fake.rec.of("task_done")), 30, "the task given up")
    failed = fake.rec.of("task_done")[0]
    assert not failed["ok"] and failed["message"] == "the driver did not reach the goal in time"


def test_a_blocked_carry_is_carried_back_where_it_was_lifted(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library)
    fake.run_until(lambda: fake.carrying == "A", 300, "A lifted")
    source = fake.rec.of("task_started")[-1]["from"]
    fake.block_next_goal = True
    fake.pending_status = None
    fake.apply(fake.core.on_status(goal_key(fake.rec.goals[-1].stamp_ns), "blocked", "blocked: no progress", fake.t))
    failed = fake.rec.of("task_done")[-1]
    assert not failed["ok"] and failed["message"].startswith("driver blocked")
    # the undo: the next goal is the holding pose of where A was lifted, and A is set down there
    fake.run_until(lambda: fake.carrying is None, 60, "A set down")
    assert np.allclose(fake.poses["A"], source, atol=1e-6)
    fake.run_until(lambda: fake.all_at_goal("A"), 300, "A at its goal in the end")


def test_a_load_blocked_twice_is_not_set_down_against_an_unrecognized_reflector(library: Path) -> None:
    # noise benchmark field3 seed 3: B's carry and its undo both ended blocked with B at (1.01, 2.23),
    # where B was set down ("free": C was not recognized yet), touching C; C's holding pose was then
    # under B, B's start overlapped C, and A, B, C and the wall closed the robot's pocket: every
    # selection found no feasible move until the run timed out
    fake = FakeRobot("field3", ["B"], library, slow_carry=True)
    fake.run_until(lambda: fake.carrying == "B", 300, "B lifted")
    # C (at (1.45, 2.3)): its +y face, and its -y face seen on the way (its code never read from there)
    fake.candidates = [(1.45, 2.45, math.pi / 2, "C"), (1.45, 2.15, -math.pi / 2, None)]
    holding = np.array(fake.scen.objects[fake.scen.index("B")].holding)
    stop = np.array([0.722, 2.577, -0.876])  # where the robot stood both times, B 0.33 m from the strip
    for _ in range(2):  # the carry, then the undo (back to where B was lifted): blocked where it stands
        fake.run_for(0.3)
        fake.robot, fake.poses["B"] = stop.copy(), compose(stop, inverse(holding))
        fake.pending_status = fake.carry_to = None
        fake.apply(fake.core.on_status(goal_key(fake.rec.goals[-1].stamp_ns), "blocked", "blocked: no progress",
                                       fake.t))
    fake.run_until(lambda: fake.carrying is None, 120, "B set down")
    down = fake.rec.of("task_done")[-1]
    assert down["ok"] and down["id"] == "B"
    size = fake.scen.objects[fake.scen.index("B")].size
    c_corners = rect_corners(np.array(fake.scen.objects[fake.scen.index("C")].start), np.array((0.4, 0.3)))
    b_corners = rect_corners(np.array(down["to"]), np.array(size))
    assert not rects_overlap(b_corners[None], c_corners[None]).any(), down["to"]
    assert float(point_rect_distance(np.array([1.45, 2.45]), b_corners)) > 0.4, down["to"]
    fake.run_until(lambda: fake.all_at_goal("BC"), 900, "B and C at their goals")
    assert "no feasible move" not in fake.log()


def b_alone_on_field3() -> tuple[Any, RecognizedObject, Beliefs, Any]:
    """field3 with only B recognized (at its start), and the planning world of B alone."""
    scen = load_scenario("field3")
    b = RecognizedObject("B", np.array([1.95, 1.2, math.pi]), (0.4, 0.3), np.array([1.95, 3.175, 0.0]),
                         np.array([-0.45, 0.0, 0.0]))
    beliefs = Beliefs(0.03, 4.0, 0.3)
    beliefs.known["B"], beliefs.belief["B"] = b, b.pose
    world = CSpacePool(GridSpec(scen.width, scen.height, scen.cell), occupancy_from_scenario(scen),
                       0.2).world(("B",), np.array([[0.4, 0.3]]), np.array([[-0.45, 0.0, 0.0]]))
    return scen, b, beliefs, world


def test_strips_facing_the_load_count_and_the_loads_own_do_not() -> None:
    # B on the lift where it stood in that run, C not recognized: C's -x face strip touches B's
    # footprint (it faces B), B's own +x strip lies on it facing out, C's +y strip is 0.33 m off
    scen, b, beliefs, world = b_alone_on_field3()
    here = np.array([1.01, 2.2316, -0.8763])
    own = compose(here, np.array([0.2, 0.0, 0.0]))  # the centre of B's +x face, its normal the heading
    cands = np.array([[1.25, 2.3, math.pi], own, [1.45, 2.45, math.pi / 2]])
    strips = unrecognized_strips(cands, beliefs, "B", here, 0.3)
    assert strips.tolist() == [[1.25, 2.3], [1.45, 2.45]]
    reach = unknown_reach(scen.sizes())
    assert reach == pytest.approx(math.hypot(0.15, 0.4))
    robot = compose(here, b.holding)
    assert free_placement(world, ("B",), beliefs, 0.2, "B", here, robot, np.zeros((0, 2)), reach)
    assert not free_placement(world, ("B",), beliefs, 0.2, "B", here, robot, strips[1:], reach)  # C's +y strip
    farther = strips[1:] + np.array([0.2, 0.0])  # 0.48 m off
    assert free_placement(world, ("B",), beliefs, 0.2, "B", here, robot, farther, reach)


class NoCarry:
    """A world in which no carry is feasible (the robot boxed in), its random temporaries the real one's."""

    def __init__(self, world: Any) -> None:
        self.world = world

    def random_temporary(self, i: int, rng: np.random.Generator) -> Any:
        return self.world.random_temporary(i, rng)

    def plan_carry(self, *_args: Any, **_kw: Any) -> Any:
        return SimpleNamespace(ok=False)


def test_with_no_reachable_place_the_fallback_still_keeps_away_from_unknown_strips() -> None:
    scen, b, beliefs, world = b_alone_on_field3()
    reach = unknown_reach(scen.sizes())
    # strips everywhere but the field's lower left, so most random places are next to one
    strips = np.array([[x, y] for x in np.arange(0.25, scen.width, 0.5) for y in np.arange(0.25, scen.height, 0.5)
                       if x > 1.2 or y > 1.2])
    for seed in range(5):
        conf = reachable_temporary(NoCarry(world), ("B",), beliefs, "B", np.array([0.5, 0.5, 0.0]),  # type: ignore[arg-type]
                                   np.random.default_rng(seed), strips, reach, tries=200)
        assert not near_strips(rect_corners(conf, np.array(b.size)), strips, reach), (seed, conf)


def test_an_object_recognized_on_the_way_to_a_reflector_is_not_taken_for_its_code(library: Path) -> None:
    # field3 seed 3 logged "read the code: A" for C's strip at (1.45, 2.45), A 1.2 m from it
    fake = FakeRobot("field3", ["B"], library)
    fake.candidates = [(1.45, 2.45, math.pi / 2, None)]  # its code is not read from in front of it
    fake.run_until(lambda: fake.core.phase is Phase.IDENTIFY, 60, "the approach to the reflector")
    fake.recognize("A")
    fake.run_until(lambda: fake.core.phase is not Phase.IDENTIFY, 5, "the approach ended")
    assert "recognized A on the way, not the object of the reflector at (1.45, 2.45): reselecting" in fake.log()
    assert "read the code: A" not in fake.log()


def test_a_refused_lift_is_approached_again_then_given_up(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library, lift_retries=1)
    fake.refuse_lifts = 2
    fake.run_until(lambda: bool(fake.rec.of("task_done")), 120, "the task given up")
    failed = fake.rec.of("task_done")[0]
    assert not failed["ok"] and failed["message"].startswith("lift refused")
    assert fake.rec.lift_calls[:3] == [False, True, True]  # start-up lower, then the lift and one retry
    assert "approaching again" in fake.log()
    fake.run_until(lambda: fake.all_at_goal("A"), 300, "A at its goal on a later try")


def test_the_carry_takes_its_time_and_the_state_says_busy(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library)
    fake.run_until(lambda: fake.carrying == "A", 300, "A lifted")
    lifted_at = fake.t
    assert fake.state()["state"] == "busy" and fake.state()["task"]["id"] == "A"
    fake.run_until(lambda: fake.carrying is None, 60, "A set down")
    assert fake.t - lifted_at >= CARRY_S
    fake.run_until(lambda: fake.state().get("state") == "idle", 30, "idle again")


def test_goals_are_sent_only_while_the_driver_is_there(library: Path) -> None:
    fake = FakeRobot("field3", ["A"], library)
    fake.run_for(1.0)  # start-up done
    n = len(fake.rec.goals)
    texts = []
    for k in range(20):
        cmds = fake.core.tick(fake.t + 0.25 * (k + 1), DriverLinks(goal_subscribed=False))
        assert not [c for c in cmds if isinstance(c, SendGoal)]
        texts += [c.text for c in cmds if isinstance(c, Log)]
    assert len(fake.rec.goals) == n
    # one warning while waiting, throttled: 5 s of ticks give it once
    assert sum("waiting for the driver" in t for t in texts) == 1


def _without_full_set(library: Path, out: Path) -> Path:
    """The library without its series for the whole set {A, B, C}."""
    lib = load_library(library)
    k = list(lib.sets).index("A+B+C")
    del lib.sets["A+B+C"]
    del lib.header["sets"][k]
    lib.save(out)
    return out


def test_a_set_the_library_lacks_is_planned_online_added_and_followed(library: Path, tmp_path: Path) -> None:
    path = _without_full_set(library, tmp_path / "partial.npz")
    # a budget for a loaded test machine: what is tested is the use of the plan, not its speed
    # (benchmarks/bench_online.py measures that)
    fake = FakeRobot("field3", ["A", "B", "C"], path, plan_budget_s=30.0)
    fake.run_until(lambda: fake.all_at_goal("ABC"), 600, "all objects at their goals")
    planned = fake.rec.of("planned")
    assert len(planned) == 1 and planned[0]["goal_set"] == ["A", "B", "C"] and planned[0]["transfers"] >= 3
    assert planned[0]["status"] in ("optimal", "feasible")
    assert fake.rec.saves  # the node writes the grown library
    assert "A+B+C" in fake.core.library.sets if fake.core.library else False
    lib_sel = [e for e in fake.rec.of("selected") if e["kind"] == "library" and e["goal_set"] == ["A", "B", "C"]]
    assert lib_sel and lib_sel[0]["series"] == planned[0]["series"]
    assert all(e["ok"] for e in fake.rec.of("task_done"))


def test_without_online_planning_a_missing_set_goes_straight(library: Path, tmp_path: Path) -> None:
    path = _without_full_set(library, tmp_path / "partial.npz")
    fake = FakeRobot("field3", ["A", "B", "C"], path, plan_online=False)
    fake.run_until(lambda: fake.all_at_goal("ABC"), 600, "all objects at their goals")
    assert not fake.rec.of("planned") and not fake.rec.saves


def test_a_series_added_to_a_library_survives_save_and_load(library: Path, tmp_path: Path) -> None:
    lib = load_library(library)
    before = lib.sets["A+B"].n_series
    scen = load_scenario("field3")
    goal = np.array([o.goal for o in scen.objects if o.id in "AB"])
    start = goal + np.array([0.5, 0.0, 0.0])
    rec = SeriesRecord(initial=start, states=np.stack([start, goal]), allowed=np.ones((2, 2), bool),
                       task=np.array([0, 1]), steps=2, ok=True)
    sid = lib.add_series(("A", "B"), rec)
    assert sid == before
    lib.save(tmp_path / "grown.npz")
    again = load_library(tmp_path / "grown.npz", scen)
    assert again.sets["A+B"].n_series == before + 1
    sel = again.select(("A", "B"), start)
    assert sel.series_id == sid and sel.distance == pytest.approx(0.0)
    assert again.header["sets"][list(again.sets).index("A+B")]["planned"] == 1
    with pytest.raises(LibraryError, match="not in the library's order"):
        lib.add_series(("B", "A"), rec)


def test_a_code_target_that_is_the_goal_rounded_is_the_scenario_goal() -> None:
    """A QR code stores its target with 4-5 decimals: -pi/2 comes back 3.7e-6 rad off. The executive
    takes the scenario's goal for it (a library series ends exactly there; a ring4 graph run followed
    a series whose end differed by that rounding for ever), but follows a code that really differs."""
    scen = load_scenario("ring4")
    core = Executive(params_from({"scenario": "ring4"}), scen, None)
    objs = []
    for k, o in enumerate(scen.objects):
        g = o.goal
        off = np.array([0.02, 0.0, 0.0]) if k == 0 else np.zeros(3)  # the first code really differs
        target = np.array([round(g[0], 4), round(g[1], 4), round(g[2], 5)]) + off
        objs.append(RecognizedObject(o.id, np.array(o.start, dtype=np.float64), (o.size[0], o.size[1]), target,
                                     np.array(o.holding, dtype=np.float64)))
    assert any(not np.array_equal(objs[k].target, scen.objects[k].goal) for k in range(1, len(objs)))
    core.on_objects(objs, 0.0)
    first = scen.objects[0]
    assert np.allclose(core.known[first.id].target, np.array(first.goal) + np.array([0.02, 0.0, 0.0]))
    for o in scen.objects[1:]:
        assert np.array_equal(core.known[o.id].target, np.array(o.goal))
