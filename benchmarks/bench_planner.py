"""Benchmarks of the rearrangement planner (issue 16); numbers go to docs/results.md "Planner".

    .venv/bin/python benchmarks/bench_planner.py ratio --states 100     # planned / optimal, paper3 + field3
    .venv/bin/python benchmarks/bench_planner.py table2                 # paper3 100 trials, both series sources
    .venv/bin/python benchmarks/bench_planner.py scale --scenario bay10 # planning time, one core
    .venv/bin/python benchmarks/bench_planner.py first --budgets 2,20   # every suite scenario: first plan
    .venv/bin/python benchmarks/bench_planner.py generated --objects 8,12,16 --count 20 --budget 10
    .venv/bin/python benchmarks/bench_planner.py evals --suite bay10,bay12 --evaluations 2500
                                                  # the local search bounded by path queries, not time
                                                  # subgoal-scenario suites: planned, cost / bound, time

Run under the heavy lock (`flock /tmp/heavy.lock ...`). `--json` writes the numbers, `--png` a picture.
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
for _pkg in sorted((ROOT / "ros_ws" / "src").iterdir()):  # the packages' sources, as the tests see them
    if (_pkg / _pkg.name).is_dir():
        sys.path.insert(0, str(_pkg))

from subgoal_common.scenario import builtin_names, load_scenario  # noqa: E402
from subgoal_common.world import World  # noqa: E402
from subgoal_planner.core.experiment import ALL_CONDITIONS, ExperimentConfig, run_experiment, summary  # noqa: E402
from subgoal_planner.core.library import fresh_initial_states  # noqa: E402
from subgoal_planner.core.planner import Mode, PlannerSettings, PlanStatus, plan_rearrangement  # noqa: E402


def bench_ratio(scenarios: list[str], states: int, seed: int, planned_evals: int, exact_evals: int,
                png: Path | None, stop_after_s: float = math.inf) -> dict[str, Any]:
    """planned (anytime, evaluation budget) against optimal (exact) from fresh random start states;
    past `stop_after_s` seconds per scenario no further state of it is started (the JSON says how
    many were measured)."""
    from tqdm import tqdm

    out: dict[str, Any] = {}
    for name in scenarios:
        scen = load_scenario(name)
        world = World.from_scenario(scen)
        goal = scen.goal_state()
        rows = []
        t_start = time.perf_counter()
        for state, robot in tqdm(fresh_initial_states(world, scen, None, seed, states), desc=name, file=sys.stderr):
            if time.perf_counter() - t_start > stop_after_s:
                break
            t0 = time.perf_counter()
            p = plan_rearrangement(world, state, robot, goal, PlannerSettings(
                mode=Mode.ANYTIME, time_budget=3600.0, max_evaluations=planned_evals))
            tp = time.perf_counter() - t0
            t0 = time.perf_counter()
            o = plan_rearrangement(world, state, robot, goal, PlannerSettings(
                mode=Mode.EXACT, time_budget=3600.0, max_evaluations=exact_evals))
            to = time.perf_counter() - t0
            exact = o.status is PlanStatus.OPTIMAL
            ref = o.cost if exact else max(o.lower_bound, p.lower_bound)
            rows.append({"planned_m": p.cost, "planned_status": p.status.value, "planned_s": tp,
                         "optimal_m": o.cost if exact else math.nan, "lower_bound_m": ref, "exact": exact,
                         "optimal_s": to, "ratio": p.cost / ref if ref > 0 else 1.0,
                         "transfers": len(p), "temporaries": sum(s.temporary for s in p.steps)})
        ratios = np.array([r["ratio"] for r in rows] or [math.nan])
        ex = [r for r in rows if r["exact"]]
        exr = np.array([r["ratio"] for r in ex]) if ex else np.array([math.nan])
        out[name] = {"states": len(rows), "states_asked": states, "exact_proven": len(ex),
                     "ratio_mean_exact": float(exr.mean()), "ratio_worst_exact": float(exr.max()),
                     "ratio_mean_all": float(ratios.mean()), "ratio_worst_all": float(ratios.max()),
                     "planned_mean_m": _stat(np.mean, rows, "planned_m"),
                     "planned_s_mean": _stat(np.mean, rows, "planned_s"),
                     "planned_s_max": _stat(np.max, rows, "planned_s"),
                     "optimal_s_mean": _stat(np.mean, rows, "optimal_s"),
                     "planned_failed": sum(r["planned_status"] not in ("optimal", "feasible") for r in rows),
                     "rows": rows}
    if png is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(out), figsize=(5 * len(out), 3.5), squeeze=False)
        for ax, (name, doc) in zip(axes[0], out.items(), strict=True):
            r = np.array([x["ratio"] for x in doc["rows"]])
            e = np.array([x["exact"] for x in doc["rows"]], dtype=bool)
            ax.hist([r[e], r[~e]], bins=20, stacked=True, label=["vs optimum", "vs lower bound"])
            ax.set_title(f"{name}: planned / optimal")
            ax.set_xlabel("ratio")
            ax.legend()
        fig.tight_layout()
        png.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(png, dpi=100)
    return out


def _stat(fn: Any, rows: list[dict[str, Any]], key: str) -> float:
    return float(fn([r[key] for r in rows])) if rows else math.nan


def bench_table2(trials: int, seed: int) -> dict[str, Any]:
    """paper3, all conditions, series from random runs and from the planner."""
    scen = load_scenario("paper3")
    out: dict[str, Any] = {}
    for source in ("random", "planned"):
        cfg = ExperimentConfig(trials=trials, seed=seed, series_source=source, conditions=ALL_CONDITIONS)
        t0 = time.perf_counter()
        results = run_experiment(scen, cfg)
        wall = time.perf_counter() - t0
        doc = summary(scen, cfg, results)
        out[source] = {"wall_s": round(wall, 1), "ratios": doc["ratios"], "failures": doc["failures"],
                       "mean_series_length": doc["mean_series_length"],
                       "means_m": {k: round(v["mean_distance_m"], 2) for k, v in doc["conditions"].items()},
                       "success": {k: v["success_rate"] for k, v in doc["conditions"].items()}}
    return out


def bench_scale(scenario: str, budget: float) -> dict[str, Any]:
    """Planning time on one core from the scenario's start: first plan and final plan."""
    scen = load_scenario(scenario)
    t0 = time.perf_counter()
    world = World.from_scenario(scen)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    p = plan_rearrangement(world, scen.start_state(), np.array(scen.robot_start), scen.goal_state(),
                           PlannerSettings(mode=Mode.ANYTIME, time_budget=budget, max_evaluations=10**7))
    return {"scenario": scenario, "objects": world.n_objects, "world_build_s": round(build, 2),
            "plan_s": round(time.perf_counter() - t0, 2), "status": p.status.value, "cost_m": p.cost,
            "lower_bound_m": p.lower_bound, "transfers": len(p), "temporaries": sum(s.temporary for s in p.steps),
            "evaluations": p.evaluations, "passes": p.passes, "summary": p.summary()}


def bench_first(scenarios: list[str], budgets: list[float]) -> dict[str, Any]:
    """Per scenario and budget, from its start (anytime, `budget` s on one core): when the first plan
    came, its cost, and the plan at the end of the budget (the candidate set is part of the time)."""
    out: dict[str, Any] = {}
    # untimed warm-up: the grid searches are compiled (numba) on their first use after a fresh checkout
    warm = load_scenario("swap2")
    plan_rearrangement(World.from_scenario(warm), warm.start_state(), np.array(warm.robot_start), warm.goal_state(),
                       PlannerSettings(mode=Mode.ANYTIME, time_budget=5.0))
    for name in scenarios:
        scen = load_scenario(name)
        world = World.from_scenario(scen)
        for budget in budgets:
            t0 = time.perf_counter()
            p = plan_rearrangement(world, scen.start_state(), np.array(scen.robot_start), scen.goal_state(),
                                   PlannerSettings(mode=Mode.ANYTIME, time_budget=budget, max_evaluations=10**7))
            wall = time.perf_counter() - t0
            key = f"{name}@{budget:g}s"
            out[key] = {"objects": world.n_objects, "budget_s": budget, "status": p.status.value,
                        "first_s": round(p.first_s, 2) if math.isfinite(p.first_s) else None,
                        "first_m": round(p.passes[0][1], 2) if p.passes else None,
                        "cost_m": round(p.cost, 2) if p.ok else None, "lower_bound_m": round(p.lower_bound, 2),
                        "transfers": len(p), "temporaries": sum(s.temporary for s in p.steps),
                        "plan_s": round(wall, 2), "evaluations": p.evaluations}
            print(f"{key}: {out[key]}", file=sys.stderr, flush=True)
    return out


def bench_generated(objects: list[int], count: int, budget: float, field: tuple[float, float],
                    obstacles: int) -> dict[str, Any]:
    """Per N, `count` scenarios of `subgoal-scenario random --objects N --seed 1..count` (generation not
    timed), each planned from its start (anytime, `budget` s, one core): planned or not, first plan
    time, cost, lower bound and their ratio; per N the count planned, the median and worst ratio and
    the longest planning time."""
    from subgoal_planner.core.scenario_gen import GeneratorSettings, random_scenario

    out: dict[str, Any] = {}
    for n in objects:
        rows: list[dict[str, Any]] = []
        for seed in range(1, count + 1):
            t0 = time.perf_counter()
            scen = random_scenario(GeneratorSettings(objects=n, seed=seed, width=field[0], height=field[1],
                                                     obstacles=obstacles))
            gen_s = time.perf_counter() - t0
            world = World.from_scenario(scen)
            t0 = time.perf_counter()
            p = plan_rearrangement(world, scen.start_state(), np.array(scen.robot_start), scen.goal_state(),
                                   PlannerSettings(mode=Mode.ANYTIME, time_budget=budget, max_evaluations=10**7))
            wall = time.perf_counter() - t0
            row = {"seed": seed, "status": p.status.value, "first_s": round(p.first_s, 2) if p.ok else None,
                   "cost_m": round(p.cost, 2) if p.ok else None, "lower_bound_m": round(p.lower_bound, 2),
                   "ratio": round(p.cost / p.lower_bound, 3) if p.ok and p.lower_bound > 0 else None,
                   "transfers": len(p), "forced_moves": p.forced_moves, "plan_s": round(wall, 2),
                   "generate_s": round(gen_s, 2), "evaluations": p.evaluations}
            rows.append(row)
            print(f"N={n} {row}", file=sys.stderr, flush=True)
        ratios = [float(r["ratio"]) for r in rows if r["ratio"] is not None]
        out[str(n)] = {"scenarios": len(rows), "planned": sum(r["cost_m"] is not None for r in rows),
                       "median_ratio": float(np.median(ratios)) if ratios else None,
                       "worst_ratio": max(ratios) if ratios else None,
                       "max_first_s": max((float(r["first_s"]) for r in rows if r["first_s"] is not None),
                                          default=None),
                       "max_plan_s": max(float(r["plan_s"]) for r in rows), "rows": rows}
    return out


def bench_evals(scenarios: list[str], evaluations: int) -> dict[str, Any]:
    """Per scenario, from its start: the first plan and its local search bounded by `evaluations`
    path queries (no time budget, no A* passes): costs that do not depend on the machine."""
    out: dict[str, Any] = {}
    for name in scenarios:
        scen = load_scenario(name)
        world = World.from_scenario(scen)
        t0 = time.perf_counter()
        p = plan_rearrangement(world, scen.start_state(), np.array(scen.robot_start), scen.goal_state(),
                               PlannerSettings(mode=Mode.ANYTIME, time_budget=1e9, max_evaluations=evaluations,
                                               passes=(), improve_trials=100_000))
        out[name] = {"objects": world.n_objects, "evaluations": p.evaluations, "status": p.status.value,
                     "first_m": round(p.passes[0][1], 2) if p.passes else None,
                     "cost_m": round(p.cost, 2) if p.ok else None, "lower_bound_m": round(p.lower_bound, 2),
                     "forced_moves": p.forced_moves, "transfers": len(p), "first_s": round(p.first_s, 2),
                     "plan_s": round(time.perf_counter() - t0, 2)}
        print(f"{name}: {out[name]}", file=sys.stderr, flush=True)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["ratio", "table2", "scale", "first", "generated", "evals"])
    ap.add_argument("--evaluations", type=int, default=2500, help="evals: path queries per scenario")
    ap.add_argument("--objects", default="8,12,16", help="generated: N per suite (comma-separated)")
    ap.add_argument("--count", type=int, default=20, help="generated: scenarios per N (seeds 1..count)")
    ap.add_argument("--field", type=float, nargs=2, default=(5.0, 4.0), help="generated: field W H (m)")
    ap.add_argument("--obstacles", type=int, default=2, help="generated: static boxes")
    ap.add_argument("--states", type=int, default=100)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenarios", default="paper3,field3")
    ap.add_argument("--scenario", default="bay10")
    ap.add_argument("--suite", default="all", help="first: scenarios (comma-separated, or all of the suite)")
    ap.add_argument("--budget", type=float, default=20.0, help="s, scale: the anytime budget")
    ap.add_argument("--budgets", default="2,20", help="s, first: the anytime budgets (comma-separated)")
    ap.add_argument("--planned-evals", type=int, default=20_000)
    ap.add_argument("--exact-evals", type=int, default=100_000)
    ap.add_argument("--stop-after-s", type=float, default=math.inf,
                    help="ratio: per scenario, start no state after this")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--png", type=Path)
    ns = ap.parse_args()
    if ns.what == "ratio":
        doc = bench_ratio(ns.scenarios.split(","), ns.states, ns.seed, ns.planned_evals, ns.exact_evals, ns.png,
                          ns.stop_after_s)
        show = {k: {kk: vv for kk, vv in v.items() if kk != "rows"} for k, v in doc.items()}
    elif ns.what == "first":
        names = builtin_names() if ns.suite == "all" else ns.suite.split(",")
        doc = show = bench_first(names, [float(b) for b in ns.budgets.split(",")])
    elif ns.what == "evals":
        doc = show = bench_evals(ns.suite.split(","), ns.evaluations)
    elif ns.what == "generated":
        doc = bench_generated([int(x) for x in ns.objects.split(",")], ns.count, ns.budget, tuple(ns.field),
                              ns.obstacles)
        show = {k: {kk: vv for kk, vv in v.items() if kk != "rows"} for k, v in doc.items()}
    elif ns.what == "table2":
        doc = show = bench_table2(ns.trials, ns.seed)
    else:
        doc = show = bench_scale(ns.scenario, ns.budget)
    print(json.dumps(show, indent=2, default=float))
    if ns.json:
        ns.json.parent.mkdir(parents=True, exist_ok=True)
        ns.json.write_text(json.dumps(doc, indent=2, default=float) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
