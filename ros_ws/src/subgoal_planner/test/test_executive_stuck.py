"""Unit tests of the executive core when it is not getting anywhere (no ROS, the in-process fake
with `physical=True`: a goal into an object not recognized yet is answered "blocked"): a blocked
carry is never retried unchanged, a carry blocked on the way is carried back and its blocker read,
an object is moved aside so that exploration can look, and the watchdog turns a loop into a
decision or a named reason."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from executive_fake import FakeRobot
from subgoal_planner.executive.watchdog import MAX_FAILURES, MAX_REPEATS, Watchdog, state_key


def goal_carries(fake: FakeRobot, oid: str) -> list[dict[str, Any]]:
    """The task_done records of `oid`'s carries to its goal."""
    goal = list(fake.scen.objects[fake.scen.index(oid)].goal)
    return [e for e in fake.rec.of("task_done") if e["id"] == oid and np.allclose(e["to"], goal, atol=1e-6)]


def test_a_blocked_carry_is_not_retried_unchanged_and_a_mission_that_cannot_progress_ends_with_a_reason() -> None:
    # swapring4 with only A recognized: D, never recognized, stands on A's goal. The carry ends
    # blocked; before it is tried again something changes (a wait for exploration, a look), it is
    # tried once more at most, and then the mission ends with a named reason instead of a loop
    fake = FakeRobot("swapring4", ["A"], None, physical=True)
    fake.run_until(lambda: fake.state().get("state") == "failed", 900, "the executive to give up")
    failed = [e for e in goal_carries(fake, "A") if not e["ok"]]
    assert 1 <= len(failed) <= 2, failed
    watchdog = fake.rec.of("watchdog")
    assert watchdog and watchdog[0]["decision"] == "wait_for_exploration", watchdog
    if len(failed) == 2:  # the second try only after a decision that changed something
        assert any(failed[0]["t"] < w["t"] < failed[1]["t"] for w in watchdog), (failed, watchdog)
    # while it waits for knowledge the explorer may drive: the state says idle, and why
    assert any(s["state"] == "idle" and s.get("waiting") for s in fake.rec.states)
    gave_up = fake.rec.of("gave_up")
    assert len(gave_up) == 1 and "exploration found nothing new" in gave_up[0]["reason"], gave_up
    assert fake.state()["reason"] == gave_up[0]["reason"]
    assert fake.carrying is None  # never left on the lift
    n_tasks = len(fake.rec.of("task_started"))
    fake.run_for(60)
    assert len(fake.rec.of("task_started")) == n_tasks  # nothing more after giving up


def test_a_carry_blocked_on_the_way_is_carried_back_and_its_blocker_read_then_everything_placed() -> None:
    # the laser shows D's strip only once the robot is near it (here: after the block)
    fake = FakeRobot("swapring4", ["A"], None, physical=True)
    fake.run_until(lambda: any(not e["ok"] for e in goal_carries(fake, "A")), 300, "A's carry blocked")
    source = fake.rec.of("task_started")[-1]["from"]
    fake.candidates = [(2.65, 1.65, -math.pi / 2, "D")]  # D's -y face
    fake.run_until(lambda: "D" in fake.known, 300, "D's code read")
    back = next(e for e in fake.rec.of("task_done") if e["ok"])
    assert back["id"] == "A" and np.allclose(back["to"], source, atol=1e-6)  # carried back where lifted
    disc = next(e for e in fake.rec.of("discovered") if e["id"] == "D")
    assert disc["t"] > back["t"]
    fake.run_until(lambda: fake.all_at_goal("AD"), 900, "A and D at their goals")
    assert any(e["type"] == "selected" and "D" in e["goal_set"] and e["t"] >= disc["t"] for e in fake.rec.events)
    assert not fake.rec.of("gave_up")


def test_a_strip_on_an_objects_trace_near_a_blocked_carry_is_looked_at() -> None:
    # a strip where a recognized object once stood is not new (perception keeps strips of objects that
    # moved on); near a blocked carry it is looked at all the same: here D stands where B's trace runs
    fake = FakeRobot("swapring4", ["A", "B"], None, physical=True)
    fake.core.beliefs.add_trace("B", np.array([2.65, 1.8, math.pi]))
    fake.candidates = [(2.65, 1.65, -math.pi / 2, "D")]
    fake.run_until(lambda: "D" in fake.known, 600, "D's code read")
    looks = fake.rec.of("look")
    assert looks and looks[0]["at"] == [2.65, 1.65], looks
    assert any(not e["ok"] for e in fake.rec.of("task_done") if e["t"] < looks[0]["t"])  # after a blocked carry


def test_an_object_hiding_the_field_is_moved_aside_so_that_exploration_can_look() -> None:
    # corridor4: only D, at the mouth, is recognized; its goal is deep inside, behind the others.
    # Exploration ended with the corridor not covered: the executive moves D out of the way
    fake = FakeRobot("corridor4", ["D"], None, physical=True)
    fake.apply(fake.core.on_exploration("done", 0.9, fake.t))
    fake.run_until(lambda: bool([w for w in fake.rec.of("watchdog") if w["decision"] == "move_aside"]), 600,
                   "D moved aside")
    aside = next(w for w in fake.rec.of("watchdog") if w["decision"] == "move_aside")
    assert aside["id"] == "D" and aside["opens_cells"] > 0
    fake.run_until(lambda: fake.carrying is None and fake.state().get("waiting") is not None, 300, "D set down")
    down = fake.rec.of("task_done")[-1]
    assert down["ok"] and down["id"] == "D" and down["to"][1] < 1.85  # out of the corridor
    # the explorer looks: it recognizes C, then (C moved aside in turn, or read from further in) the rest
    fake.apply(fake.core.on_exploration("exploring", 0.92, fake.t))
    fake.recognize("C")
    assert fake.core.waiting is None  # new knowledge ends the wait
    fake.recognize("B")
    fake.recognize("A")
    fake.run_until(lambda: fake.all_at_goal("ABCD"), 1800, "every object at its goal")
    assert not fake.rec.of("gave_up")


def test_the_watchdog_names_a_loop_of_failures_repeated_states_or_endless_transfers() -> None:
    dog = Watchdog(stall_s=100.0)
    a = state_key(np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0]]), ("A", "B"))
    b = state_key(np.array([[1.0, 1.5, 0.0], [2.0, 2.0, 0.0]]), ("A", "B"))
    dog.transfer_done(a, 0, 2, 1.0)
    dog.transfer_done(b, 0, 2, 2.0)
    assert dog.verdict(3.0) is None
    for k in range(MAX_REPEATS):  # back and forth between two states: no progress
        dog.transfer_done(a if k % 2 else b, 0, 2, 3.0 + k)
    verdict = dog.verdict(10.0)
    assert verdict is not None and "visited before" in verdict.reason
    dog.transfer_done(a, 1, 2, 10.5)  # an object more at its goal than ever: progress
    assert dog.verdict(11.0) is None
    for _ in range(MAX_FAILURES):
        dog.transfer_failed()
    verdict = dog.verdict(12.0)
    assert verdict is not None and "failed transfers" in verdict.reason
    dog.progress(13.0)
    for k in range(3 * 2 + 7):  # new states every time (random temporary places), none at its goal
        dog.transfer_done(state_key(np.array([[0.5 + 0.2 * k, 1.0, 0.0], [2.0, 2.0, 0.0]]), ("A", "B")), 1, 2, 14.0)
    verdict = dog.verdict(15.0)
    assert verdict is not None and "without an object more at its goal" in verdict.reason
    dog.progress(16.0)
    assert dog.verdict(116.5) is not None  # nothing new for longer than stall_s
    assert state_key(np.array([[1.0, 1.0, 0.0]]), ("A",)) == state_key(np.array([[1.01, 0.99, 2 * math.pi]]), ("A",))


def test_a_decision_clears_the_endless_transfers_count_and_small_coverage_steps_add_up() -> None:
    dog = Watchdog(stall_s=100.0)
    for k in range(3 * 2 + 7):  # new states, none at its goal: "without an object more at its goal"
        dog.transfer_done(state_key(np.array([[0.5 + 0.2 * k, 1.0, 0.0], [2.0, 2.0, 0.0]]), ("A", "B")), 0, 2, 1.0)
    assert dog.verdict(2.0) is not None
    dog.decided(2.0)  # the executive waited for exploration: the selection gets its transfers again
    assert dog.verdict(3.0) is None
    # the explorer reports coverage in small steps (every change, 10 Hz): 0.4 % each; every 1 % of the
    # field more than at the last progress is progress, however small the steps
    dog.decided(10.0)
    for k in range(1, 11):
        dog.coverage(0.2 + 0.004 * k, 10.0 + k)
    # 0.204 (the first: progress), then 0.216, 0.228, 0.240: each 1 % or more above the last mark
    assert dog.last_progress == 20.0
    assert abs(dog.coverage_mark - 0.240) < 1e-9
    dog.coverage(0.2496, 50.0)  # 0.96 % more: not yet
    assert dog.last_progress == 20.0
    dog.coverage(0.251, 60.0)
    assert dog.last_progress == 60.0 and dog.verdict(159.0) is None and dog.verdict(161.0) is not None


def test_the_watchdog_stops_a_livelock_between_states_and_yields_to_exploration() -> None:
    # the core fed a loop: every transfer succeeds but returns to a state visited before
    fake = FakeRobot("swapring4", ["A", "B", "C"], None)
    fake.run_until(lambda: bool(fake.rec.of("task_done")), 300, "a first transfer")
    dog = fake.core.watchdog
    dog.repeats = MAX_REPEATS
    fake.run_until(lambda: bool(fake.rec.of("watchdog")), 120, "a watchdog decision")
    w = fake.rec.of("watchdog")[0]
    assert w["decision"] == "wait_for_exploration" and "visited before" in w["reason"], w
    assert fake.state()["state"] == "idle" and fake.state()["waiting"].startswith("watchdog")
