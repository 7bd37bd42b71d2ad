"""Issue 6's integration bar: the whole node graph (sim, driver, perception, explorer, executive,
each its own process, under `subgoal-demo`) rearranges every object: on field3 and on the fixtures
tests/fixtures/scenarios/field2.yaml (2 objects) and field4.yaml (4 objects whose goals in a bay
force the order A, B, C, D), so nothing is tied to one layout.

Asserted from the run's summary.json (ground truth from /sim/objects and /sim/robot_pose) and the
executive's events: every object ends within 5 cm and 5 deg of its goal; each was discovered once,
by perception (the executive subscribes to perception's /objects only; the discovered poses are
perception's estimates, near but not equal to the true starts); every change of the recognized
set was followed by a (re)selection for it, and a series was selected from the library; the robot
ended back at its start. On field3 the run is also recorded, and
the issue-7 round trip is checked on its bag: the offline analysis gives the live moving distance
within 1 % and the same timeline.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from demo_support import Runner, analyse, assert_same_timeline, pids_gone
from rosnodes import ROOT
from subgoal_planner.core.library import build_library
from subgoal_planner.core.scenario import load_scenario

pytestmark = [pytest.mark.topic, pytest.mark.slow]

FIXTURES = ROOT / "tests" / "fixtures" / "scenarios"
# scenario -> initial states per goal set of the test's library (None: the repository's library,
# built by the runner on first use with 2000, as `make demo` does)
CASES = {"field3": None, "field2": 500, "field4": 100}


def _scenario(name: str) -> str:
    return name if name == "field3" else str(FIXTURES / f"{name}.yaml")


@pytest.mark.parametrize("name", list(CASES))
def test_the_whole_graph_rearranges_every_object(tmp_path: Path, name: str) -> None:
    scen = load_scenario(_scenario(name))
    record = name == "field3"
    args = ["--scenario", _scenario(name), "--out", str(tmp_path / "run"), "--timeout-s", "1200", "--no-progress"]
    if not record:
        args.append("--no-bag")
    states = CASES[name]
    if states is not None:
        lib = tmp_path / f"{name}.npz"
        build_library(scen, initial_states=states, seed=1).save(lib)
        args += ["--library", str(lib)]
    runner = Runner(*args)
    rc = runner.wait(2400)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert rc == 0, f"{summary['reason']}\n" + "\n".join(runner.err[-15:])
    assert runner.out[-1].startswith("subgoal-demo: SUCCESS"), runner.out
    assert pids_gone(summary)
    expected = {"sim", "driver", "perception", "explorer", "executive"} | ({"recorder"} if record else set())
    assert set(summary["processes"]) == expected
    # every node stopped on SIGINT within the grace period (none needed SIGKILL)
    assert not any(p["end"].startswith("killed") for p in summary["processes"].values()), summary["processes"]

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
        assert err <= 0.05, (e, start)  # perception's estimate of where it stood
        assert list(e["pose"]) != list(start)  # ... an estimate, not the scenario's numbers

    kinds = [e["type"] for e in timeline]
    assert "finished" in kinds
    assert any(e["type"] == "selected" and e["kind"] == "library" for e in timeline), timeline
    # every change of the recognized set is followed by a selection for a set that contains the new
    # object. Whether a discovery falls inside a transfer (and interrupts it) depends on timing: in
    # runs of this test on field3 both happened (interrupted twice; the first transfer finished
    # before the next object was found), so the interruption itself is counted, not asserted
    for e in discovered:
        assert any(s["type"] == "selected" and s["t"] >= e["t"] and e["id"] in s["goal_set"] for s in timeline), e
    print(f"\n[{name}] {kinds.count('interrupted')} interruption(s), {kinds.count('selected')} selection(s), "
          f"{summary['moving_distance_m']} m ({summary['distance_source']}), wall {summary['wall_time_s']} s")
    assert summary["distance_source"] == "odometer"

    start, final = summary["robot_start"], summary["robot_final"]
    assert math.hypot(final[0] - start[0], final[1] - start[1]) <= 0.15, (start, final)

    if record:
        assert summary["processes"]["recorder"]["end"] == "exit 0"
        offline = analyse(tmp_path / "run" / "bag", "--at", "300")
        assert offline["moving_distance_m"] == pytest.approx(summary["moving_distance_m"], rel=0.01)
        assert offline["objects"] == summary["objects"]
        assert offline["robot_final"] == pytest.approx(summary["robot_final"], abs=0.01)
        # executive events and perception's recognitions carry their own stamps: identical; the
        # exploration milestones have receive times only (measured up to 17.5 s of sim time apart
        # on a machine at load 10)
        assert_same_timeline(summary["timeline"], offline["timeline"], tol_s=25.0)
