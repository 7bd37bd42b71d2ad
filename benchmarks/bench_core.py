"""Benchmarks of the planning core (issues 2 and 3); numbers go to the README, never into tests.

    .venv/bin/python benchmarks/bench_core.py experiment   # paper3, 100 trials: wall time, steps/s, queries/s
    .venv/bin/python benchmarks/bench_core.py library      # field3, 2000 x 4 series: build time, size, query latency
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

from subgoal_planner.core.experiment import ExperimentConfig, run_experiment, run_trial, summary  # noqa: E402
from subgoal_planner.core.library import build_library, load_library  # noqa: E402
from subgoal_planner.core.scenario import load_scenario  # noqa: E402
from subgoal_planner.core.world import World  # noqa: E402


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


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["experiment", "library", "all"])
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
    print(f"load average: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
