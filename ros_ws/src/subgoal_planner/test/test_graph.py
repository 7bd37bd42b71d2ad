"""The subgoal graph: series merged at equal states, edges that are planned transitions weighted by
the robot's travel, shortest paths no longer than any merged series, storage without pickles."""
from __future__ import annotations

import itertools
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from subgoal_common.scenario import load_scenario
from subgoal_common.world import PlannerConfig, World, same_configs
from subgoal_planner.core.acquire import acquire
from subgoal_planner.core.graph import (
    GraphError,
    build_graph,
    follow_graph,
    load_graphs,
    planned_transition,
    route,
    save_graphs,
)
from subgoal_planner.core.trial import random_search


@lru_cache(maxsize=1)
def _setup() -> tuple[World, np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    scen = load_scenario("swap2")
    world = World.from_scenario(scen)
    feas = World.from_scenario(scen, PlannerConfig(paths=False))
    start, robot, goal = scen.start_state(), np.array(scen.robot_start), scen.goal_state()
    series = []
    for seed in range(4):
        run = random_search(feas, start, robot, goal, np.random.default_rng(seed), record=True)
        assert run.reached and run.states is not None
        series.append(acquire(run.states, goal).states)
    return world, start, robot, goal, series


def test_series_merge_at_equal_states_and_edges_are_measured_planned_transitions() -> None:
    world, _, robot, goal, series = _setup()
    doubled = [*series, series[0].copy()]  # the same series twice adds no node and no edge
    g = build_graph(world, goal, doubled, robot)
    distinct = {np.round(s, 6).tobytes() for ser in series for s in ser}
    assert g.n_nodes == len(distinct)
    assert same_configs(g.nodes[g.goal], goal).all()
    assert g.n_edges > 0 and len(set(zip(g.src.tolist(), g.dst.tolist(), strict=True))) == g.n_edges
    for u, v, w in list(zip(g.src, g.dst, g.weight, strict=True))[:6]:
        t = planned_transition(world, g.nodes[u], g.robots[u], g.nodes[v])
        assert t is not None and t.distance == pytest.approx(w)
        assert same_configs(t.state, g.nodes[v]).all()


def test_shortest_path_is_no_longer_than_following_a_merged_series() -> None:
    world, _, robot, goal, series = _setup()
    g = build_graph(world, goal, series, robot)
    dist, _ = g.to_goal()
    weights = {(int(a), int(b)): float(w) for a, b, w in zip(g.src, g.dst, g.weight, strict=True)}
    index = {np.round(s, 6).tobytes(): k for k, s in enumerate(g.nodes)}
    for ser in series:
        chain = [index[np.round(s, 6).tobytes()] for s in ser]
        chain = [v for k, v in enumerate(chain) if k == 0 or chain[k - 1] != v]
        if all((a, b) in weights for a, b in itertools.pairwise(chain)):
            along = sum(weights[(a, b)] for a, b in itertools.pairwise(chain))
            assert dist[chain[0]] <= along + 1e-9
        path = g.path_from(chain[0])
        assert path[0] == chain[0] and path[-1] == g.goal
        assert sum(weights[(a, b)] for a, b in itertools.pairwise(path)) == pytest.approx(dist[chain[0]])


def test_following_the_graph_reaches_the_goal_from_the_start() -> None:
    world, start, robot, goal, series = _setup()
    g = build_graph(world, goal, series, robot)
    r = route(g, world, start, robot, rng=np.random.default_rng(0))
    assert r is not None and r.nodes[-1] == g.goal
    ex = follow_graph(world, g, start, robot, np.random.default_rng(0))
    assert ex.status.value == "reached" and same_configs(ex.state, goal).all()
    assert 0 < ex.distance < 100 and ex.transfers >= 3  # a swap needs a temporary move


def test_graph_files_round_trip_and_reject_tampering(tmp_path: Path) -> None:
    world, _, robot, goal, series = _setup()
    g = build_graph(world, goal, series, robot)
    path = tmp_path / "g.npz"
    save_graphs(path, {"A+B": g}, {"scenario": "swap2", "scenario_hash": "h"})
    _, graphs = load_graphs(path, "h")
    back = graphs["A+B"]
    assert np.array_equal(back.nodes, g.nodes) and np.array_equal(back.weight, g.weight)
    assert np.array_equal(back.to_goal()[0], g.to_goal()[0])
    with pytest.raises(GraphError, match="another content hash"):
        load_graphs(path, "other")
    raw = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(GraphError, match="corrupt or truncated"):
        load_graphs(tmp_path / "cut.npz")
    # a pickled object array is refused, not unpickled
    np.savez(tmp_path / "evil.npz", header=np.array([{"format": "subgoal-graph"}], dtype=object))
    with pytest.raises(GraphError, match="corrupt or truncated"):
        load_graphs(tmp_path / "evil.npz")


@pytest.mark.slow
def test_subgoal_library_builds_and_queries_a_graph(tmp_path: Path) -> None:
    exe = Path(sys.executable).parent
    lib, graph = tmp_path / "l.npz", tmp_path / "g.npz"
    run = [str(exe / "subgoal-library")]
    subprocess.run([*run, "build", "--scenario", "swap2", "--initial-states", "4", "--out", str(lib),
                    "--workers", "1", "--no-progress"], check=True, capture_output=True, timeout=300)
    out = subprocess.run([*run, "graph", "--library", str(lib), "--scenario", "swap2", "--out", str(graph),
                          "--no-progress"], check=True, capture_output=True, text=True, timeout=300).stdout
    assert "A+B" in out and "nodes" in out
    q = subprocess.run([*run, "graph-query", "--graph", str(graph), "--scenario", "swap2", "--objects",
                        "A=1.0,1.0,0;B=2.1,1.0,0"], capture_output=True, text=True, timeout=300)
    assert q.returncode == 0, q.stderr
    assert "route of" in q.stdout and q.stdout.strip().endswith("goal")


def test_the_graph_condition_of_the_experiment_runs_only_when_asked_and_changes_no_other_draw() -> None:
    from subgoal_planner.core.experiment import ExperimentConfig, run_experiment, summary

    scen = load_scenario("swap2")
    base = ExperimentConfig(trials=2, seed=3, workers=1, max_steps=5000, conditions=("no_ig", "ig_planned"))
    with_graph = ExperimentConfig(trials=2, seed=3, workers=1, max_steps=5000,
                                  conditions=("no_ig", "ig_planned", "graph"))
    a = run_experiment(scen, base)
    b = run_experiment(scen, with_graph)
    assert all("graph" not in r.runs for r in a)
    for ra, rb in zip(a, b, strict=True):
        assert ra.runs["no_ig"] == rb.runs["no_ig"] and ra.runs["ig_planned"] == rb.runs["ig_planned"]
        g = rb.runs["graph"]
        assert g.success and 0 < g.distance < 100 and g.transfers >= 3
    doc = summary(scen, with_graph, b)
    assert "graph" in doc["conditions"] and doc["conditions"]["graph"]["success_rate"] == 1.0


def test_a_series_whose_first_goal_covers_the_robots_start_still_gives_edges() -> None:
    # bay8 and bay10 (bench_scale): the planner's series parks a temporary over the robot's start, so
    # from the start pose no transition out of that first goal was feasible and the graph lost every
    # edge of the series (3 edges for 15 nodes; following it failed)
    world, _, robot, goal, _ = _setup()
    first = goal.copy()
    first[0] = (0.5, 0.45, np.pi)  # A over the robot's start (0.4, 0.4); lifted from (0.95, 0.45)
    assert planned_transition(world, first, robot, goal) is None  # the robot stands inside A
    g = build_graph(world, goal, [np.stack([first, goal])], robot)
    u = 1 - g.goal
    edges = {(int(a), int(b)): float(w) for a, b, w in zip(g.src, g.dst, g.weight, strict=True)}
    assert g.n_nodes == 2 and (u, g.goal) in edges
    assert g.robots[u][:2] == pytest.approx([0.95, 0.45])
    t = planned_transition(world, g.nodes[u], g.robots[u], goal)
    assert t is not None and t.distance == pytest.approx(edges[(u, g.goal)])
    assert g.path_from(u) == [u, g.goal]
