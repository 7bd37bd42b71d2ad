"""The whole graph where it used to get stuck (`subgoal-demo`, every node its own process, at most
4x real time): one case of each kind.

- `swapring4`, an object not recognized yet on a goal: D stands on A's goal, far from the robot's
  default start; a carry of A started before D is recognized ends blocked. Once a 20-minute
  livelock (38 failed tasks in 10 minutes, the explorer waiting on the busy executive). Asserted:
  SUCCESS, and no move failed more than twice with the same objects known (a blocked carry is
  not retried unchanged).
- `corridor4`, a dead end: only the object at the corridor's mouth can be seen; exploration ends
  with the rest not sensed from any reachable position. Once "no feasible move" about 1,000 times
  until the timeout. Asserted: SUCCESS, with the watchdog's `move_aside` decision in the timeline.

Each run uses a library of one series planned for the full set from the scenario's start (the
sets recognized on the way are planned online by the executive, as `subgoal-demo` does beyond four
objects); `benchmarks/bench_graph.py` measures success rates over seeds.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from demo_support import Runner
from subgoal_common.scenario import load_scenario
from subgoal_common.world import World
from subgoal_planner.core.library import empty_library
from subgoal_planner.executive.planning import plan_series

pytestmark = [pytest.mark.graph, pytest.mark.topic, pytest.mark.slow]

RUN_TIMEOUT_S = 900
TEST_TIMEOUT_S = 1200
REAL_TIME_FACTOR = 4.0
# the full set's series: the anytime planner bounded by transfer evaluations, so the library is the same at
# any load (a 15 s wall budget found no plan for swapring4 on a busy machine); the wall time only caps it
PLAN_EVALUATIONS = 12_000
PLAN_CAP_S = 300.0


def planned_library(name: str, path: Path) -> Path:
    scen = load_scenario(name)
    goal = np.array([o.goal for o in scen.objects], dtype=np.float64)
    online = plan_series(World.from_scenario(scen), scen.start_state(), np.asarray(scen.robot_start), goal,
                         PLAN_CAP_S, 1, max_evaluations=PLAN_EVALUATIONS)
    assert online.record is not None, online.plan.summary()
    lib = empty_library(scen, note="full set planned from the start (test)")
    lib.add_series(tuple(scen.object_ids), online.record)
    lib.save(path)
    return path


def run(name: str, tmp_path: Path) -> dict[str, object]:
    lib = planned_library(name, tmp_path / f"{name}.npz")
    runner = Runner("--scenario", name, "--out", str(tmp_path / "run"), "--timeout-s", str(RUN_TIMEOUT_S),
                    "--no-progress", "--no-bag", "--real-time-factor", str(REAL_TIME_FACTOR), "--library", str(lib))
    rc = runner.wait(RUN_TIMEOUT_S + 120)
    summary: dict[str, object] = json.loads((tmp_path / "run" / "summary.json").read_text())
    timeline = summary["timeline"]
    assert isinstance(timeline, list)
    decisions = [e for e in timeline if e["type"] in ("watchdog", "look", "gave_up")]
    print(f"\n[{name}] {summary['reason']}; {summary['moving_distance_m']} m, sim {summary['sim_time_s']} s, wall "
          f"{summary['wall_time_s']} s; decisions: {[(d.get('decision', d['type']), d.get('id')) for d in decisions]}")
    assert rc == 0, f"{summary['reason']}\n" + "\n".join(runner.err[-15:])
    assert runner.out[-1].startswith("subgoal-demo: SUCCESS"), runner.out
    # a move fails at most twice with the same objects known (a new object changes what blocked it)
    discovered = sorted(e["t"] for e in timeline if e["type"] == "discovered")
    failed = Counter((e["id"], tuple(round(v, 3) for v in e["to"]), sum(1 for t in discovered if t <= e["t"]))
                     for e in timeline if e["type"] == "task_done" and not e["ok"])
    assert all(n <= 2 for n in failed.values()), failed
    return summary


@pytest.mark.timeout(TEST_TIMEOUT_S)
def test_an_unrecognized_object_on_a_goal_does_not_make_a_livelock(tmp_path: Path) -> None:
    run("swapring4", tmp_path)


@pytest.mark.timeout(TEST_TIMEOUT_S)
def test_a_dead_end_corridor_is_opened_by_moving_the_object_at_its_mouth_aside(tmp_path: Path) -> None:
    summary = run("corridor4", tmp_path)
    timeline = summary["timeline"]
    assert isinstance(timeline, list)
    assert any(e["type"] == "watchdog" and e["decision"] == "move_aside" for e in timeline), timeline
