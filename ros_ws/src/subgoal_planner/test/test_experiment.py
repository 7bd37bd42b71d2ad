"""Trial and error, use of a series and the experiment: invariants and determinism."""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from subgoal_common.scenario import Scenario, parse_scenario
from subgoal_common.world import World, same_configs
from subgoal_planner.core.acquire import acquire
from subgoal_planner.core.execute import follow_series, follow_series_planned
from subgoal_planner.core.experiment import ExperimentConfig, run_experiment, summary
from subgoal_planner.core.trial import SearchStatus, random_search

ROOT = Path(__file__).resolve().parents[4]

# Two objects, goals one behind the other in a bay (A must go first); B starts on A's holding pose.
BAY2 = """
name: bay2
field: {width: 2.4, height: 1.6}
cell: 0.05
robot: {radius: 0.15, start: [0.3, 1.2, 0.0]}
obstacles:
  - {x: 1.2, y: 0.95, width: 1.2, height: 0.1}
objects:
  - {id: A, size: [0.3, 0.25], start: [1.2, 0.4, 0.0], goal: [2.2, 1.3, 0.0], holding: [-0.35, 0.0, 0.0]}
  - {id: B, size: [0.3, 0.25], start: [0.85, 0.4, 0.0], goal: [1.8, 1.3, 0.0], holding: [-0.35, 0.0, 0.0]}
"""


def scen_world() -> tuple[Scenario, World]:
    scen = parse_scenario(BAY2, "bay2.yaml")
    return scen, World.from_scenario(scen)


def test_trial_and_error_time_series_invariants() -> None:
    scen, world = scen_world()
    res = random_search(world, scen.start_state(), np.array(scen.robot_start), scen.goal_state(),
                        np.random.default_rng(3), record=True)
    assert res.status is SearchStatus.REACHED
    assert res.states is not None and res.step_distances is not None
    assert len(res.states) == res.steps + 1
    np.testing.assert_array_equal(res.states[0], scen.start_state())
    assert same_configs(res.states[-1], scen.goal_state()).all()
    # one action changes at most one object; infeasible actions change nothing and cost nothing
    changed = (~same_configs(res.states[1:], res.states[:-1])).sum(axis=1)
    assert changed.max() <= 1
    assert np.all(res.step_distances[changed == 0] == 0.0)
    assert res.distance == sum(res.step_distances)
    assert res.transfers == int(changed.sum())


def test_step_cap_is_a_clear_failure() -> None:
    scen, world = scen_world()
    res = random_search(world, scen.start_state(), np.array(scen.robot_start), scen.goal_state(),
                        np.random.default_rng(0), max_steps=2)
    assert res.status is SearchStatus.STEP_CAP and res.steps == 2 and not res.reached


def test_series_use_reaches_the_goal_in_every_mode() -> None:
    scen, world = scen_world()
    robot = np.array(scen.robot_start)
    base = random_search(world, scen.start_state(), robot, scen.goal_state(), np.random.default_rng(11), record=True)
    assert base.states is not None
    series = acquire(base.states, scen.goal_state())
    for reduce in (False, True):
        ex = follow_series(world, scen.start_state(), robot, series, np.random.default_rng(5), reduce=reduce)
        assert ex.status is SearchStatus.REACHED and ex.reached == len(series)
        assert same_configs(ex.state, scen.goal_state()).all()
    ex = follow_series_planned(world, scen.start_state(), robot, series, np.random.default_rng(5))
    assert ex.status is SearchStatus.REACHED and same_configs(ex.state, scen.goal_state()).all()
    # B blocks A's holding pose and the bay's order matters: at least B-away, A, B
    assert ex.transfers >= 3


def test_same_seed_same_results_whatever_the_number_of_workers() -> None:
    scen = parse_scenario(BAY2, "bay2.yaml")
    one = run_experiment(scen, ExperimentConfig(trials=4, seed=9, workers=1))
    two = run_experiment(scen, ExperimentConfig(trials=4, seed=9, workers=2))
    assert one == two
    cfg = ExperimentConfig(trials=4, seed=9)
    assert json.dumps(summary(scen, cfg, one)) == json.dumps(summary(scen, cfg, two))
    other = run_experiment(scen, ExperimentConfig(trials=4, seed=10, workers=1))
    assert other != one


@pytest.mark.slow
def test_cli_json_and_plot(tmp_path: Path) -> None:
    scen_file = tmp_path / "bay2.yaml"
    scen_file.write_text(BAY2, encoding="utf-8")
    outs = []
    for k in range(2):
        out = tmp_path / f"r{k}.json"
        proc = subprocess.run([str(ROOT / ".venv/bin/subgoal-experiment"), "--scenario", str(scen_file),
                               "--trials", "3", "--seed", "4", "--json", str(out), "--plot", str(tmp_path / "s.png"),
                               "--no-progress"],
                              capture_output=True, text=True, check=False, timeout=600)
        assert proc.returncode == 0, proc.stderr
        assert "no_ig" in proc.stdout and "ig_reduced" in proc.stdout
        doc = json.loads(out.read_text())
        doc.pop("wall_time_s")
        outs.append(doc)
    assert outs[0] == outs[1]
    doc = outs[0]
    assert doc["scenario"] == "bay2" and doc["trials"] == 3 and doc["seed"] == 4
    for cond in ("no_ig", "ig", "ig_reduced"):
        c = doc["conditions"][cond]
        assert set(c) >= {"mean_distance_m", "std_distance_m", "success_rate", "mean_steps"}
        assert c["success_rate"] == 1.0 and c["mean_distance_m"] > 0
    png = (tmp_path / "s.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_planner_series_and_conditions_subset() -> None:
    """Series from the planner: ig, ig_reduced and ig_planned follow it; planned and optimal are the
    planner's own plans; the conditions not asked for are absent from the results and the JSON."""
    from subgoal_planner.core.experiment import planned_source

    scen = parse_scenario(BAY2, "bay2.yaml")
    cfg = ExperimentConfig(trials=3, seed=2, workers=1, series_source="planned",
                           conditions=("ig_reduced", "ig_planned", "planned", "optimal"))
    results = run_experiment(scen, cfg)
    assert all(set(r.runs) == {"ig_reduced", "ig_planned", "planned", "optimal"} for r in results)
    doc = summary(scen, cfg, results)
    assert set(doc["conditions"]) == {"ig_reduced", "ig_planned", "planned", "optimal"}
    assert "no_ig" not in doc["failures"] and doc["series_source"] == "planned"
    assert all(r.runs[c].success for r in results for c in r.runs)
    world = World.from_scenario(scen)
    source, plans = planned_source(scen, world, cfg)
    assert plans["optimal"].status.value == "optimal"
    assert plans["planned"].cost >= plans["optimal"].cost - 1e-9
    assert doc["conditions"]["optimal"]["mean_distance_m"] == plans["optimal"].cost
    # the planner's series is backtracked by eqs. 1-6: the series length is that of its acquisition
    assert source.series_states is not None
    series = acquire(np.array(source.series_states), scen.goal_state())
    assert all(r.series_length == len(series) for r in results)
    # a planned transition along the planner's own series costs what the plan costs
    assert doc["conditions"]["ig_planned"]["mean_distance_m"] <= plans["planned"].cost + 1e-6


def test_failures_are_counted_by_reason() -> None:
    scen = parse_scenario(BAY2, "bay2.yaml")
    cfg = ExperimentConfig(trials=2, seed=3, workers=1, max_steps=1, conditions=("no_ig", "ig"))
    results = run_experiment(scen, cfg)
    doc = summary(scen, cfg, results)
    assert doc["failures"] == {"no_ig": {"step_cap": 2}, "ig": {"no_series": 2}}
    assert set(doc["conditions"]) == {"no_ig", "ig"}
