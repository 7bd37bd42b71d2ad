"""Benchmarks of the planning core (issues 2 and 3); numbers go to the README, never into tests.

    .venv/bin/python benchmarks/bench_core.py experiment   # paper3, 100 trials: wall time, steps/s, queries/s
    .venv/bin/python benchmarks/bench_core.py library      # field3, 2000 x 4 series: build time, size, query latency
    .venv/bin/python benchmarks/bench_core.py bound        # how far random actions between goals can go at best
    .venv/bin/python benchmarks/bench_core.py all

Run on an otherwise idle machine: wall times depend on both cores being free.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ros_ws" / "src" / "subgoal_planner"))

from subgoal_common.scenario import load_scenario  # noqa: E402
from subgoal_common.world import World  # noqa: E402
from subgoal_planner.core.experiment import ExperimentConfig, run_experiment, run_trial, summary  # noqa: E402
from subgoal_planner.core.library import build_library, load_library  # noqa: E402


def bench_experiment(trials: int, seed: int) -> dict[str, object]:
    scen = load_scenario("paper3")
    world = World.from_scenario(scen)
    run_trial(scen, world, seed, 0, 20_000)  # compile / warm the caches
    # single-process rates on the first trials
    q0 = world.queries
    t0 = time.perf_counter()
    steps = 0
    for t in range(1, 11):
        res, _ = run_trial(scen, world, seed, t, 20_000)
        steps += sum(r.steps for r in res.runs.values())
    dt = time.perf_counter() - t0
    rates = {"steps_per_s": steps / dt, "path_queries_per_s": (world.queries - q0) / dt}
    t0 = time.perf_counter()
    results = run_experiment(scen, ExperimentConfig(trials=trials, seed=seed))
    wall = time.perf_counter() - t0
    doc = summary(scen, ExperimentConfig(trials=trials, seed=seed), results)
    return {"scenario": "paper3", "trials": trials, "workers": os.cpu_count(), "wall_s": round(wall, 1),
            **{k: round(v, 1) for k, v in rates.items()}, "ratios": doc["ratios"],
            "means_m": {k: round(v["mean_distance_m"], 1) for k, v in doc["conditions"].items()}}


def bench_library(states: int, seed: int) -> dict[str, object]:
    scen = load_scenario("field3")
    t0 = time.perf_counter()
    lib = build_library(scen, states, seed)
    build = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "field3.npz"
        size = lib.save(path)
        t0 = time.perf_counter()
        loaded = load_library(path, scen)
        load_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    lat = []
    for key, gs in loaded.sets.items():
        ids = list(gs.ids)
        gs.tree()  # built once per goal set at first use
        for _ in range(1000):
            q = np.column_stack([rng.uniform(0, scen.width, len(ids)), rng.uniform(0, scen.height, len(ids)),
                                 rng.uniform(-np.pi, np.pi, len(ids))])
            t = time.perf_counter()
            loaded.select(ids, q)
            lat.append(time.perf_counter() - t)
        del key
    lat_ms = np.array(lat) * 1e3
    return {"scenario": "field3", "initial_states": states, "series": lib.header["series"],
            "failed": lib.header["failed"], "intermediate_goals": sum(s["intermediate_goals"]
                                                                       for s in lib.header["sets"]),
            "build_s": round(build, 1), "file_mb": round(size / 1e6, 2), "load_s": round(load_s, 3),
            "query_p50_ms": round(float(np.percentile(lat_ms, 50)), 3),
            "query_p99_ms": round(float(np.percentile(lat_ms, 99)), 3), "workers": os.cpu_count()}


def bench_bound(name: str, trials: int, seed: int) -> dict[str, object]:
    """The most a use with random actions between intermediate goals can save, per trial's series.

    An idealised use that selects, between two intermediate goals, only among the objects that
    differ from the next goal (it never disturbs one that is already right: stronger than any
    reduction rule) and then, as the paper, one of its two actions at random; the trap escape as
    in the product. Its distance bounds from below what eq. 7 with random actions can reach,
    because every object that must move costs on average one temporary transfer per transfer to
    its goal. Compared with `no_ig` and the product's `ig_reduced` on the same trials."""
    from subgoal_common.world import same_configs
    from subgoal_planner.core.acquire import acquire
    from subgoal_planner.core.execute import follow_series
    from subgoal_planner.core.experiment import trial_rngs
    from subgoal_planner.core.trial import random_search

    scen = load_scenario(name)
    world = World.from_scenario(scen)
    start, robot0, goal = scen.start_state(), np.array(scen.robot_start), scen.goal_state()
    dist: dict[str, list[float]] = {"no_ig": [], "ig_reduced": [], "differing_only": []}
    transfers: dict[str, list[int]] = {k: [] for k in dist}
    goals = []
    failed = 0
    for t in range(trials):
        rng_t, _, rng_red, _ = trial_rngs(seed, t, 4)
        base = random_search(world, start, robot0, goal, rng_t, max_steps=20_000, record=True)
        if not base.reached or base.states is None:
            failed += 1
            continue
        series = acquire(base.states, goal)
        red = follow_series(world, start, robot0, series, rng_red, reduce=True)
        rng = np.random.default_rng([seed, t, 99])
        state, robot, d, n, ok = start, robot0, 0.0, 0, True
        for m in range(len(series)):
            differ = np.nonzero(~same_configs(state, series.states[m]))[0]
            if len(differ) == 0:
                continue
            r = random_search(world, state, robot, series.states[m], rng, differ, 20_000, escape=True)
            state, robot, d, n = r.state, r.robot, d + r.distance, n + r.transfers
            if not r.reached:
                ok = False
                break
        if not (red.status.value == "reached" and ok):
            failed += 1
            continue
        goals.append(len(series))
        for k, dd, nn in (("no_ig", base.distance, base.transfers), ("ig_reduced", red.distance, red.transfers),
                          ("differing_only", d, n)):
            dist[k].append(dd)
            transfers[k].append(nn)
    mean = {k: float(np.mean(v)) for k, v in dist.items()}
    return {"scenario": name, "trials": trials, "seed": seed, "left_out": failed,
            "mean_series_length": round(float(np.mean(goals)), 1),
            "mean_distance_m": {k: round(v, 1) for k, v in mean.items()},
            "mean_transfers": {k: round(float(np.mean(v)), 1) for k, v in transfers.items()},
            "no_ig_over_ig_reduced": round(mean["no_ig"] / mean["ig_reduced"], 2),
            "no_ig_over_differing_only": round(mean["no_ig"] / mean["differing_only"], 2)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["experiment", "library", "bound", "all"])
    p.add_argument("--scenario", action="append", help="for bound (repeatable; default paper3, field3)")
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--initial-states", type=int, default=2000)
    p.add_argument("--seed", type=int, default=1)
    ns = p.parse_args()
    out = {}
    if ns.what in ("experiment", "all"):
        out["experiment"] = bench_experiment(ns.trials, ns.seed)
        print(json.dumps(out["experiment"], indent=2), flush=True)
    if ns.what in ("library", "all"):
        out["library"] = bench_library(ns.initial_states, ns.seed)
        print(json.dumps(out["library"], indent=2), flush=True)
    if ns.what in ("bound", "all"):
        for name in ns.scenario or ["paper3", "field3"]:
            out[f"bound {name}"] = bench_bound(name, ns.trials, ns.seed)
            print(json.dumps(out[f"bound {name}"], indent=2), flush=True)
    print(f"load average: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
