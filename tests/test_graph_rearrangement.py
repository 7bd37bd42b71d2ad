"""Issue 6's integration bar: the whole node graph (sim, driver, perception, explorer, executive,
each its own process, under `subgoal-demo`) rearranges every object: on field3, on the 2-object
fixture tests/fixtures/scenarios/field2.yaml and on the 4-object fixture field4.yaml (goals in a
bay forcing the order A, B, C, D), so nothing is tied to one layout. The simulator runs at most
4x real time here (REAL_TIME_FACTOR below; a field3 run with the bag: 221 s simulated in 67 s of
wall time on the development machine); `benchmarks/bench_graph.py` measures the success rate over
several seeds, unthrottled.

Asserted from the run's summary.json (ground truth from /sim/objects and /sim/robot_pose) and the
executive's events: every object ends within 5 cm and 5 deg of its goal; each was discovered once,
by perception (the executive subscribes to perception's /objects only; the discovered poses are
perception's estimates, near but not equal to the true starts); every change of the recognized
set was followed by a (re)selection for it, and a series was selected from the library; the robot
ended back at its start (interruptions are counted, not asserted: see below). On field3 the run is also recorded, and
the issue-7 round trip is checked on its bag: the offline analysis gives the live moving distance
within 1 % and the same timeline.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from demo_support import Runner, analyse, assert_same_timeline, pids_gone
from rosnodes import ROOT, NodeProcess, TopicProbe
from subgoal_bringup.tf_broadcaster import tf2_available
from subgoal_common.scenario import load_scenario
from subgoal_planner.core.library import build_library
from subgoal_ros.node import TEARDOWN_HUNG

pytestmark = [pytest.mark.graph, pytest.mark.topic, pytest.mark.slow]

FIXTURES = ROOT / "tests" / "fixtures" / "scenarios"
# scenario -> initial states per goal set of the test's library (None: the repository's library,
# made by the runner on first use as `make demo` does: 2000 random runs per goal set up to 4 objects,
# the full set planned beyond). ring4 (every goal another object's start) and bay6 (6 objects, the
# full set planned before the run, the sets met on the way planned online) are from the suite.
CASES: dict[str, int | None] = {"field3": None, "field2": 500, "field4": 100, "ring4": 200, "bay6": None}
# The run gives up at RUN_TIMEOUT_S wall seconds with a summary naming why; pytest's own limit
# (TEST_TIMEOUT_S, above the default 900 s) leaves room for the library build and the shutdown, so a
# slow machine fails with that summary rather than a bare pytest-timeout.
RUN_TIMEOUT_S = 1200
TEST_TIMEOUT_S = 1500
# The simulator runs at most this many times real time here (`make demo` runs it unthrottled). In
# a fresh-clone CI run of field3 (sim at 5-12x, the bag recorder on the same 2 cores, perception
# dropping most scans for want of a robot pose near their stamps) C's first estimate came out
# 10.7 cm off and was never refined; the robot drove into C's true corner on a path planned around
# the believed C and stayed wedged there until the run's timeout. Headroom for the nodes makes such
# estimates rarer; the wedge itself is handled by the driver's unknown-obstacle layer (a stall's
# replan goes around what the laser sees that no known object explains: closed-loop test
# `test_an_object_perceived_in_the_wrong_place_is_driven_around_once_the_laser_shows_it`).
REAL_TIME_FACTOR = 4.0


def _scenario(name: str) -> str:
    return str(FIXTURES / f"{name}.yaml") if (FIXTURES / f"{name}.yaml").is_file() else name


@pytest.mark.timeout(TEST_TIMEOUT_S)
@pytest.mark.parametrize("name", list(CASES))
def test_the_whole_graph_rearranges_every_object(tmp_path: Path, name: str) -> None:
    scen = load_scenario(_scenario(name))
    record = name == "field3"
    args = ["--scenario", _scenario(name), "--out", str(tmp_path / "run"), "--timeout-s", str(RUN_TIMEOUT_S),
            "--no-progress", "--real-time-factor", str(REAL_TIME_FACTOR)]
    if not record:
        args.append("--no-bag")
    states = CASES[name]
    if states is not None:
        lib = tmp_path / f"{name}.npz"
        build_library(scen, initial_states=states, seed=1).save(lib)
        args += ["--library", str(lib)]
    runner = Runner(*args)
    rc = runner.wait(RUN_TIMEOUT_S + 120)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert rc == 0, f"{summary['reason']}\n" + "\n".join(runner.err[-15:])
    assert runner.out[-1].startswith("subgoal-demo: SUCCESS"), runner.out
    assert pids_gone(summary)
    expected = ({"sim", "driver", "perception", "explorer", "executive"} | ({"recorder"} if record else set())
                | ({"tf"} if tf2_available() else set()))  # the live /tf broadcaster where tf2_msgs imports
    assert set(summary["processes"]) == expected
    # every node stopped on SIGINT within the grace period with exit 0 (none needed SIGKILL); the one
    # exception is rclpy's rare teardown hang, which run_node bounds (exit 1, faulthandler's stacks)
    logs = {n: (tmp_path / "run" / "logs" / f"{n}.log").read_text(errors="replace") for n in summary["processes"]}
    unclean = {n: p["end"] for n, p in summary["processes"].items()
               if p["end"] != "exit 0" and not (p["end"] == "exit 1" and TEARDOWN_HUNG in logs[n])}
    # a straggler dumped its threads' stacks (SIGABRT, faulthandler) before SIGKILL: show where it hung
    assert not unclean, f"{unclean}\n" + "\n".join(f"--- {n}.log (end) ---\n{logs[n][-4000:]}" for n in unclean)
    for n, p in summary["processes"].items():
        if p["end"] == "exit 1":
            print(f"{n}: rclpy's teardown hung; ended by run_node's bound:\n{logs[n][-3000:]}")

    ids = [o.id for o in scen.objects]
    for oid in ids:
        obj = summary["objects"][oid]
        assert obj["position_error_m"] <= 0.05 and obj["angle_error_deg"] <= 5.0, (oid, obj)

    timeline = summary["timeline"]
    discovered = [e for e in timeline if e["type"] == "discovered"]
    assert sorted(e["id"] for e in discovered) == sorted(ids), discovered  # each once, all of them
    for e in discovered:
        start = scen.objects[scen.index(e["id"])].start
        err = math.hypot(e["pose"][0] - start[0], e["pose"][1] - start[1])
        # perception's estimate of where it stood: the first one, which may come from afar (16 cm off in a
        # field2 run); placements use later, closer looks (the final errors above)
        assert err <= 0.25, (e, start)
        assert list(e["pose"]) != list(start)  # ... an estimate, not the scenario's numbers

    kinds = [e["type"] for e in timeline]
    assert "finished" in kinds
    assert any(e["type"] == "selected" and e["kind"] == "library" for e in timeline), timeline
    # every change of the recognized set is followed by a selection for a set that contains the new
    # object. An interruption (a recognition during a transfer; a reflector of an object not
    # recognized yet seen before lifting, whose code the robot goes to read at once; or one seen
    # while carrying, read once the load is down with the rearrangement unfinished) happens in most
    # runs but depends on timing: when exploration recognizes every object before the first transfer
    # starts, or each only after the work for the others is done, there is none. Counted and
    # printed, not asserted (node tests assert each kind, where the test controls the timing)
    for e in discovered:
        assert any(s["type"] == "selected" and s["t"] >= e["t"] and e["id"] in s["goal_set"] for s in timeline), e
    print(f"\n[{name}] {kinds.count('interrupted')} interruption(s), {kinds.count('selected')} selection(s), "
          f"{summary['moving_distance_m']} m ({summary['distance_source']}), wall {summary['wall_time_s']} s")
    assert summary["distance_source"] == "odometer"

    start, final = summary["robot_start"], summary["robot_final"]
    assert math.hypot(final[0] - start[0], final[1] - start[1]) <= 0.15, (start, final)

    if record:
        assert summary["processes"]["recorder"]["end"] == "exit 0"
        # a snapshot half-way (a run at the tests' 4x real time takes ~220 s of sim time, unthrottled ~900 s)
        offline = analyse(tmp_path / "run" / "bag", "--at", f"{summary['sim_time_s'] / 2:.1f}")
        assert offline["moving_distance_m"] == pytest.approx(summary["moving_distance_m"], rel=0.01)
        assert offline["objects"] == summary["objects"]
        assert offline["robot_final"] == pytest.approx(summary["robot_final"], abs=0.01)
        # executive events and the explorer's milestones (/exploration/events) carry their own
        # stamps: identical; perception's first recognitions within one snapshot
        assert_same_timeline(summary["timeline"], offline["timeline"])


@pytest.mark.timeout(TEST_TIMEOUT_S)
def test_killing_the_executive_mid_run_and_starting_it_again_finishes_the_job(tmp_path: Path) -> None:
    """Issue 6's robustness bar in the whole graph: the runner starts every node but the executive
    (field2); the test starts the executive as `ros2 run` would, SIGKILLs it while an object is on
    the lift, and starts a new one. The new process knows only the latched topics (recognized objects,
    the lift, the driver): it must finish the rearrangement with no object lost."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    scen_path = _scenario("field2")
    scen = load_scenario(scen_path)
    lib = tmp_path / "field2.npz"
    initial_states = CASES["field2"]
    assert isinstance(initial_states, int)
    build_library(scen, initial_states=initial_states, seed=1).save(lib)
    runner = Runner("--scenario", scen_path, "--out", str(tmp_path / "run"), "--library", str(lib), "--timeout-s",
                    str(RUN_TIMEOUT_S), "--no-progress", "--no-bag", "--external", "executive",
                    "--real-time-factor", str(REAL_TIME_FACTOR))
    domain = runner.domain()
    params = {"use_sim_time": True, "scenario": scen_path, "seed": 1, "library": str(lib)}
    probe = TopicProbe(domain)
    second: NodeProcess | None = None
    try:
        probe.subscribe("/sim/lifted", String, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                          durability=DurabilityPolicy.TRANSIENT_LOCAL))
        (tmp_path / "first").mkdir()
        first = NodeProcess("subgoal_planner", "executive", domain, tmp_path / "first", params)

        def lifted() -> str:
            msg = probe.latest("/sim/lifted")
            return "" if msg is None else str(msg.data)

        probe.wait_for(lambda: lifted() != "", 900, "the first executive to lift an object")
        carried = lifted()
        first.kill()  # SIGKILL while carrying
        assert "Traceback" not in first.log()
        (tmp_path / "second").mkdir()
        second = NodeProcess("subgoal_planner", "executive", domain, tmp_path / "second", params)
        rc = runner.wait(RUN_TIMEOUT_S + 120)
        summary = json.loads((tmp_path / "run" / "summary.json").read_text())
        assert rc == 0, f"{summary['reason']}\n" + second.log()[-3000:]
        assert second.alive(), second.log()[-2000:]
    finally:
        if second is not None:
            second.stop()
        probe.close()
    assert "Traceback" not in second.log_path.read_text(encoding="utf-8", errors="replace")
    assert carried in {o.id for o in scen.objects}
    for o in scen.objects:  # nothing lost: every object at its goal
        obj = summary["objects"][o.id]
        assert obj["position_error_m"] <= 0.05 and obj["angle_error_deg"] <= 5.0, (o.id, obj)
    start, final = summary["robot_start"], summary["robot_final"]
    assert math.hypot(final[0] - start[0], final[1] - start[1]) <= 0.15, (start, final)
