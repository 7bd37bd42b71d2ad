"""Success rate of the whole node graph: `subgoal-demo` run several times on one scenario.

Each run is the real graph (sim, driver, perception, explorer, executive, each its own process)
with a different seed (the simulator's sensor noise and odometry drift, the executive's random
choices), no bag. Prints one line per run (verdict, moving distance, wall and sim time,
interruptions, why it failed, each decision of the executive's watchdog) and the rate with the runs that
ended at a timeout without any decision before it, and writes the runs' summaries as JSON.

    .venv/bin/python benchmarks/bench_graph.py --scenario field3 --runs 3 [--library FILE]
        [--first-seed 1] [--timeout-s 900] [--real-time-factor R] [--json out.json]

Every run claims its own ROS_DOMAIN_ID over loopback only (subgoal-demo does that).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / ".venv" / "bin" / "subgoal-demo"


def run_once(scenario: str, seed: int, out: Path, library: str | None, timeout_s: float,
             real_time_factor: float | None = None) -> dict[str, Any]:
    """One `subgoal-demo` run; the fields of its summary.json this benchmark reports."""
    cmd = [str(DEMO), "--scenario", scenario, "--out", str(out), "--seed", str(seed), "--no-bag", "--no-progress",
           "--timeout-s", str(timeout_s)]
    if real_time_factor is not None:
        cmd += ["--real-time-factor", str(real_time_factor)]
    if library:
        cmd += ["--library", library]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s + 300, check=False)
    path = out / "summary.json"
    if not path.is_file():
        return {"seed": seed, "success": False, "reason": f"no summary (exit {proc.returncode}): "
                                                         + proc.stderr.strip()[-300:]}
    s = json.loads(path.read_text())
    kinds = [e["type"] for e in s.get("timeline", [])]
    # a node that did not stop on SIGINT: its log ends with its threads' stacks (SIGABRT before SIGKILL)
    killed = {n: (out / "logs" / f"{n}.log").read_text(errors="replace").splitlines()[-40:]
              for n, p in s.get("processes", {}).items() if str(p.get("end", "")).startswith("killed")}
    return {"seed": seed, "success": bool(s["success"]), "moving_distance_m": s.get("moving_distance_m"),
            "wall_time_s": s.get("wall_time_s"), "sim_time_s": s.get("sim_time_s"),
            "interruptions": kinds.count("interrupted"), "selections": kinds.count("selected"),
            "interrupt_reasons": [e.get("reason") for e in s.get("timeline", []) if e["type"] == "interrupted"],
            "reason": s.get("reason", ""), "killed": killed,
            # the watchdog's decisions (yield to exploration, look at a blocker, move aside, give up)
            "decisions": [f"{e.get('decision', e['type'])}: {e.get('reason', '')}" for e in s.get("timeline", [])
                          if e["type"] in ("watchdog", "look", "gave_up")],
            "timed_out": str(s.get("stopped_by", "")).startswith("timeout")}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="field3", help="built-in name or YAML path (default field3)")
    p.add_argument("--runs", type=int, default=3, help="number of runs (default 3)")
    p.add_argument("--first-seed", type=int, default=1, help="seed of the first run; then +1 each (default 1)")
    p.add_argument("--library", help="library file (default: subgoal-demo's, built on first use)")
    p.add_argument("--timeout-s", type=float, default=900.0, help="wall seconds per run (default 900)")
    p.add_argument("--real-time-factor", type=float, default=None,
                   help="simulator at most R x real time (default: subgoal-demo's default)")
    p.add_argument("--json", type=Path, help="write the runs here")
    a = p.parse_args(argv)
    if a.runs < 1:
        p.error(f"--runs {a.runs}: must be >= 1")
    if not DEMO.is_file():
        print(f"bench_graph: error: {DEMO} missing: run `make setup` first", file=sys.stderr)
        return 2
    results = []
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        for k in range(a.runs):
            seed = a.first_seed + k
            r = run_once(a.scenario, seed, Path(tmp) / f"run{k}", a.library, a.timeout_s, a.real_time_factor)
            results.append(r)
            verdict = "SUCCESS" if r["success"] else "FAILED"
            print(f"run {k + 1}/{a.runs} seed {seed}: {verdict}, {r.get('moving_distance_m')} m, wall "
                  f"{r.get('wall_time_s')} s, sim {r.get('sim_time_s')} s, {r.get('interruptions')} interruption(s) "
                  f"{r.get('interrupt_reasons', [])}"
                  + ("" if r["success"] else f": {r['reason'][:300]}"), flush=True)
            for d in r.get("decisions", []):
                print(f"  decision: {d[:200]}", flush=True)
            for name, tail in r.get("killed", {}).items():
                print(f"  {name} did not stop on SIGINT; the end of its log:\n    " + "\n    ".join(tail), flush=True)
    ok = [r for r in results if r["success"]]
    blind = [r["seed"] for r in results if r.get("timed_out") and not r.get("decisions")]
    print(f"{a.scenario}: {len(ok)}/{len(results)} succeeded, {len(blind)} ended at a timeout without a decision"
          + (f" (seeds {blind})" if blind else "")
          + (f"; mean moving distance {sum(r['moving_distance_m'] for r in ok) / len(ok):.1f} m, mean wall "
             f"{sum(r['wall_time_s'] for r in ok) / len(ok):.0f} s" if ok else ""))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"scenario": a.scenario, "runs": results}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
