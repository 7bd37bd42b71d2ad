"""The executive's online planning (issue 17): how long a series for a recognized set takes to plan
within the executive's budget, from the scenario's start and from fresh random start states.

    flock /tmp/heavy.lock .venv/bin/python benchmarks/bench_online.py --scenarios field3,ring4,bay6 --states 5

Per scenario: how many of the starts got a series within `--budget` s (the executive's default
plan_budget_s), the planning time (wall, this machine) and the plan's cost. `--json` writes them.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from subgoal_common.scenario import load_scenario  # noqa: E402
from subgoal_common.world import World  # noqa: E402
from subgoal_planner.core.library import fresh_initial_states  # noqa: E402
from subgoal_planner.executive.planning import plan_series  # noqa: E402


def bench(name: str, states: int, budget: float, seed: int) -> dict[str, Any]:
    scen = load_scenario(name)
    world = World.from_scenario(scen)
    goal = scen.goal_state()
    starts = [(np.array([o.start for o in scen.objects]), np.asarray(scen.robot_start, dtype=np.float64))]
    starts += [(s, r) for s, r in fresh_initial_states(world, scen, None, seed, states)]
    rows = []
    for state, robot in starts:
        t0 = time.perf_counter()
        online = plan_series(world, state, robot, goal, budget, seed)
        rows.append({"ok": online.record is not None, "time_s": round(time.perf_counter() - t0, 3),
                     "status": online.plan.status.value, "cost_m": round(online.plan.cost, 3)
                     if online.record is not None else None, "transfers": len(online.plan.steps)})
    ok = [r for r in rows if r["ok"]]
    out = {"scenario": name, "objects": len(scen.objects), "budget_s": budget, "starts": len(rows),
           "planned": len(ok), "time_s_mean": round(float(np.mean([r["time_s"] for r in rows])), 3),
           "time_s_max": round(float(np.max([r["time_s"] for r in rows])), 3), "rows": rows}
    print(f"{name:8s} {len(scen.objects):2d} objects: {len(ok)}/{len(rows)} planned within {budget:g} s, "
          f"time mean {out['time_s_mean']:.2f} s max {out['time_s_max']:.2f} s", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="field3,ring4,bay6")
    ap.add_argument("--states", type=int, default=5, help="random start states besides the scenario's start")
    ap.add_argument("--budget", type=float, default=2.0, help="s, the executive's plan_budget_s")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    if a.states < 0 or not a.budget > 0:
        print("bench_online: error: --states must be >= 0 and --budget > 0", file=sys.stderr)
        return 2
    results = [bench(n, a.states, a.budget, a.seed) for n in a.scenarios.split(",")]
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
