"""How the approaches scale with the number of objects (issue 16 item 7): the dead-end bays of the
scenario suite, N = 2, 4, 6, 8, 10, 12 objects (bayN.yaml; paper3's layout scaled up).

Per N, from the scenario's start state:
- `planned`: the rearrangement planner's plan (core.planner, anytime within --plan-time s), its
  travel, transfers and planning time;
- `no_ig`: trial and error, --trials runs capped at --max-steps actions each (success rate, mean
  travel over the successful runs);
- `ig_reduced` (the paper's use: random search between goals, completed tasks reduced) and
  `ig_planned` (planned transitions between goals) on the series acquired from the planner's plan;
- `graph`: the subgoal graph of the planner's series and the random runs' series, followed from
  the start;
- the series length (intermediate goals of the planner's series);
- library build time per 1,000 series of the whole goal set (random source: --library-states runs
  capped at --max-steps; planned source: the planner within --plan-evaluations transfer
  evaluations), extrapolated from those few.

    flock /tmp/heavy.lock .venv/bin/python benchmarks/bench_scale.py \\
        --json runs/bench_scale.json --png docs/img/scale.png

A table (markdown) on stdout; the PNG: distance and time against N, log scale. Sequential, one
core: numbers are wall times on whatever else the machine is doing.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("subgoal_common", "subgoal_planner"):
    sys.path.insert(0, str(ROOT / "ros_ws" / "src" / pkg))

from subgoal_common.scenario import load_scenario  # noqa: E402
from subgoal_common.world import PlannerConfig, World  # noqa: E402
from subgoal_planner.core.acquire import acquire  # noqa: E402
from subgoal_planner.core.execute import follow_series, follow_series_planned  # noqa: E402
from subgoal_planner.core.graph import build_graph, follow_graph  # noqa: E402
from subgoal_planner.core.library import build_records  # noqa: E402
from subgoal_planner.core.planner import Mode, PlannerSettings, plan_rearrangement  # noqa: E402
from subgoal_planner.core.trial import random_search  # noqa: E402

CONDITIONS = ("planned", "no_ig", "ig_reduced", "ig_planned", "graph")


def _stats(runs: list[tuple[bool, float]]) -> dict[str, Any]:
    ok = [d for s, d in runs if s]
    return {"runs": len(runs), "success": len(ok) / len(runs) if runs else math.nan,
            "distance_m": float(np.mean(ok)) if ok else math.nan}


def bench_n(n: int, args: argparse.Namespace) -> dict[str, Any]:
    scen = load_scenario(f"bay{n}")
    world = World.from_scenario(scen)
    feas = World.from_scenario(scen, PlannerConfig(paths=False))
    start, robot, goal = scen.start_state(), np.array(scen.robot_start), scen.goal_state()
    out: dict[str, Any] = {"n": n, "scenario": scen.name}
    # planned
    settings = PlannerSettings(mode=Mode.AUTO, time_budget=args.plan_time)
    t0 = time.perf_counter()
    plan = plan_rearrangement(world, start, robot, goal, settings)
    out["plan_time_s"] = time.perf_counter() - t0
    out["plan"] = plan.summary()
    out["planned"] = _stats([(plan.ok, plan.cost)])
    out["plan_transfers"] = len(plan) if plan.ok else None
    series = acquire(plan.states(), goal) if plan.ok else None
    out["series_length"] = len(series) if series is not None else None
    # no_ig
    runs, random_series = [], []
    for t in range(args.trials):
        rng = np.random.default_rng(np.random.SeedSequence([args.seed, n, t]))
        r = random_search(world, start, robot, goal, rng, max_steps=args.max_steps, record=True)
        runs.append((r.reached, r.distance))
        if r.reached and r.states is not None:
            random_series.append(acquire(r.states, goal).states)
    out["no_ig"] = _stats(runs)
    # the paper's use and planned transitions on the planner's series
    if series is not None:
        red = []
        for t in range(args.trials):
            rng = np.random.default_rng(np.random.SeedSequence([args.seed, n, t, 1]))
            ex = follow_series(world, start, robot, series, rng, reduce=True, max_steps=args.max_steps)
            red.append((ex.status.value == "reached", ex.distance))
        out["ig_reduced"] = _stats(red)
        ex = follow_series_planned(world, start, robot, series, np.random.default_rng(args.seed),
                                   max_steps=args.max_steps)
        out["ig_planned"] = _stats([(ex.status.value == "reached", ex.distance)])
    else:
        out["ig_reduced"] = out["ig_planned"] = _stats([])
    # the subgoal graph of every series at hand
    merged = ([series.states] if series is not None else []) + random_series
    if merged:
        t0 = time.perf_counter()
        g = build_graph(world, goal, merged, robot)
        out["graph_build_s"] = time.perf_counter() - t0
        out["graph_nodes"], out["graph_edges"] = g.n_nodes, g.n_edges
        ex = follow_graph(world, g, start, robot, np.random.default_rng(args.seed), max_steps=args.max_steps)
        out["graph"] = _stats([(ex.status.value == "reached", ex.distance)])
    else:
        out["graph"] = _stats([])
    # library build time per 1,000 series of the whole goal set
    for source in ("random", "planned"):
        t0 = time.perf_counter()
        recs = []
        for k in range(args.library_states):
            rng = np.random.default_rng(np.random.SeedSequence([args.seed, 99, k]))
            recs += build_records(feas, scen, goal, rng, args.max_steps, source, world, args.plan_evaluations)
        dt = time.perf_counter() - t0
        out[f"build_{source}_s_per_1000"] = dt / max(1, len(recs)) * 1000
        out[f"build_{source}_failed"] = sum(not r.ok for r in recs)
        out[f"build_{source}_series"] = len(recs)
    return out


def table(rows: list[dict[str, Any]]) -> str:
    def cell(s: dict[str, Any]) -> str:
        if not s["runs"]:
            return "-"
        d = "-" if math.isnan(s["distance_m"]) else f"{s['distance_m']:.1f}"
        return f"{d} ({100 * s['success']:.0f} %)"

    head = ("| N | planned m (success) | no_ig | ig_reduced | ig_planned | graph | planning s | series length "
            "| build s / 1,000 random (failed) | build s / 1,000 planned (failed) |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['n']} | {cell(r['planned'])} | {cell(r['no_ig'])} | {cell(r['ig_reduced'])} | "
            f"{cell(r['ig_planned'])} | {cell(r['graph'])} | {r['plan_time_s']:.1f} | "
            f"{r['series_length'] if r['series_length'] is not None else '-'} | "
            f"{r['build_random_s_per_1000']:.0f} ({r['build_random_failed']}/{r['build_random_series']}) | "
            f"{r['build_planned_s_per_1000']:.0f} ({r['build_planned_failed']}/{r['build_planned_series']}) |")
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = [r["n"] for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    for cond, marker in zip(CONDITIONS, "os^vD", strict=True):
        ys = [r[cond]["distance_m"] if r[cond]["runs"] else math.nan for r in rows]
        a.plot(ns, ys, marker=marker, label=cond)
    a.set_yscale("log")
    a.set_xlabel("objects N (dead-end bay)")
    a.set_ylabel("moving distance, m (successful runs)")
    a.set_title("distance")
    a.grid(True, which="both", alpha=0.3)
    a.legend()
    b.plot(ns, [r["plan_time_s"] for r in rows], marker="o", label="planning (planned)")
    b.plot(ns, [r["build_random_s_per_1000"] for r in rows], marker="s", label="library, random, per 1,000 series")
    b.plot(ns, [r["build_planned_s_per_1000"] for r in rows], marker="^", label="library, planned, per 1,000 series")
    b.set_yscale("log")
    b.set_xlabel("objects N (dead-end bay)")
    b.set_ylabel("wall time, s")
    b.set_title("time")
    b.grid(True, which="both", alpha=0.3)
    b.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, nargs="+", default=[2, 4, 6, 8, 10, 12])
    p.add_argument("--trials", type=int, default=3, help="random runs per condition (no_ig, ig_reduced)")
    p.add_argument("--max-steps", type=int, default=3000, help="action cap of every random run")
    p.add_argument("--plan-time", type=float, default=20.0, help="planner budget for `planned`, s")
    p.add_argument("--plan-evaluations", type=int, default=3000, help="planner budget per library series")
    p.add_argument("--library-states", type=int, default=2, help="initial states timed per source")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", type=Path)
    p.add_argument("--png", type=Path)
    args = p.parse_args()
    from tqdm import tqdm

    rows = []
    t0 = time.perf_counter()
    for n in tqdm(args.n, desc="bench_scale", unit="N", file=sys.stderr):
        row = bench_n(n, args)
        rows.append(row)
        print(f"N={n}: {row['plan']}; no_ig {row['no_ig']}; {time.perf_counter() - t0:.0f} s so far",
              file=sys.stderr, flush=True)
        if args.json:  # written as it goes: an interrupted run keeps what it measured
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({"args": {k: v for k, v in vars(args).items() if k not in ("json", "png")},
                                             "rows": rows}, indent=2, default=str) + "\n")
    print(table(rows))
    print(f"\nwall time {time.perf_counter() - t0:.0f} s")
    if args.png:
        plot(rows, args.png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
