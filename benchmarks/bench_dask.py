"""The library build on Dask (issue 19): numbers for docs/results.md, section "Dask"; never in tests.

    flock /tmp/heavy.lock .venv/bin/python benchmarks/bench_dask.py all --today b5f7114
    flock /tmp/heavy.lock .venv/bin/python benchmarks/bench_dask.py local      # the default build only
    flock /tmp/heavy.lock .venv/bin/python benchmarks/bench_dask.py scaling overhead profile --states 250

What it measures (field3, --states series per goal set, 4 goal sets: 8,000 series by default):
  local     `build_library` as `subgoal-library build` runs it: a local cluster sized to the machine,
            its start-up included; the data digest, and the digest without the `source` arrays
  today     the same build by the code of git revision --today (before Dask: a process pool), run
            from `git archive` in a subprocess; its series digest (it has no `source` arrays, the
            rest is the same set of arrays) must equal the Dask build's
  scaling   the same build on a running local cluster of 1 and of 2 workers (start-up excluded)
  overhead  no-op tasks shaped like a chunk's (same arguments) on 2 workers: scheduling cost per
            task, and per series at the default chunk size
  jit       a fresh process building one series, twice on an empty numba cache directory
            (NUMBA_CACHE_DIR): the first compiles the kernels and writes the cache, the second loads
            them; what every worker of a fresh machine pays once, and every later one not
  profile   --profile-series series in this process: wall and CPU ms per series (CPU time does not
            depend on what else runs on the machine), the CPU ms per series of --today's code, then
            under cProfile: the top functions

Run it alone on the machine (the heavy lock): the wall times need both cores.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("subgoal_common", "subgoal_evaluation", "subgoal_planner"):
    sys.path.insert(0, str(ROOT / "ros_ws" / "src" / pkg))

from subgoal_common.scenario import load_scenario  # noqa: E402
from subgoal_common.world import PlannerConfig  # noqa: E402
from subgoal_planner.core.distributed import ClusterConfig, open_cluster, run_units  # noqa: E402
from subgoal_planner.core.library import Library, _build_chunk, build_library, data_digest, goal_sets  # noqa: E402

CHUNK = 25
TODAY = """
import json, sys, time
from subgoal_common.scenario import load_scenario
from subgoal_planner.core.library import build_library, data_digest
t0 = time.perf_counter()
lib = build_library(load_scenario("field3"), {states}, {seed})
arrays = {{k: v for k, v in lib.arrays().items() if not k.endswith("_source")}}
print(json.dumps({{"wall_s": time.perf_counter() - t0, "data_sha256": lib.header["data_sha256"],
                  "series_sha256": data_digest(arrays)}}))
"""


CPU_PER_SERIES = """
import json, time
from subgoal_common.scenario import load_scenario
from subgoal_common.world import PlannerConfig
from subgoal_planner.core.library import _build_chunk, goal_sets
scen = load_scenario("field3")
sj = json.dumps(scen.to_dict(), sort_keys=True)
sets = goal_sets(scen)
pc = PlannerConfig(paths=False)
_build_chunk((sj, pc, {seed}, 3, sets[3], [0], 20_000))
c0 = time.process_time()
for si, ids in enumerate(sets):
    _build_chunk((sj, pc, {seed}, si, ids, list(range({per_set})), 20_000))
print(json.dumps({{"cpu_ms_per_series": 1e3 * (time.process_time() - c0) / ({per_set} * len(sets))}}))
"""


def _run_old(rev: str, code: str) -> dict[str, Any]:
    """Run `code` on the code base of git revision `rev` (git archive into a temporary directory)."""
    with tempfile.TemporaryDirectory() as tmp:
        blob = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "ros_ws/src"], capture_output=True,
                              check=True).stdout
        with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
            tar.extractall(tmp, filter="data")
        src = Path(tmp) / "ros_ws" / "src"
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(str(p) for p in sorted(src.iterdir()) if p.is_dir())}
        out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp, capture_output=True, text=True,
                             check=True)
    doc: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return doc


def series_digest(lib: Library) -> str:
    """data_sha256 without the `source` arrays (added after --today's revision, all "random" here):
    the digest both revisions can compute over the same arrays."""
    return data_digest({k: v for k, v in lib.arrays().items() if not k.endswith("_source")})


FIRST_SERIES = """
import json, sys, time
t0 = time.perf_counter()
sys.path[:0] = {paths!r}
from subgoal_common.scenario import load_scenario
from subgoal_common.world import PlannerConfig
from subgoal_planner.core.library import _build_chunk, goal_sets
t1 = time.perf_counter()
scen = load_scenario("field3")
sj = json.dumps(scen.to_dict(), sort_keys=True)
_build_chunk((sj, PlannerConfig(paths=False), 1, 3, goal_sets(scen)[3], [0], 20_000))
t2 = time.perf_counter()
print(json.dumps({{"import_s": t1 - t0, "first_series_s": t2 - t1}}))
"""


def bench_jit() -> dict[str, Any]:
    paths = [str(ROOT / "ros_ws" / "src" / p) for p in ("subgoal_common", "subgoal_planner")]
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as cache:
        for run in ("cold_cache", "warm_cache"):
            doc = subprocess.run([sys.executable, "-c", FIRST_SERIES.format(paths=paths)], capture_output=True,
                                 text=True, check=True, env={**os.environ, "NUMBA_CACHE_DIR": cache}).stdout
            res = json.loads(doc.strip().splitlines()[-1])
            out[run] = {k: round(v, 2) for k, v in res.items()}
    return out


def bench_local(states: int, seed: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    lib = build_library(load_scenario("field3"), states, seed, cluster=ClusterConfig())
    wall = time.perf_counter() - t0
    return {"workers": ClusterConfig().local_workers(), "wall_s": round(wall, 1), "series": lib.header["series"],
            "data_sha256": lib.header["data_sha256"], "series_sha256": series_digest(lib)}


def bench_today(rev: str, states: int, seed: int) -> dict[str, Any]:
    doc = _run_old(rev, TODAY.format(states=states, seed=seed))
    return {"rev": rev, "wall_s": round(doc["wall_s"], 1), "data_sha256": doc["data_sha256"],
            "series_sha256": doc["series_sha256"]}


def bench_scaling(states: int, seed: int) -> dict[str, Any]:
    from distributed import LocalCluster

    out: dict[str, Any] = {}
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as lc:
            cfg = ClusterConfig(scheduler=lc.scheduler_address)
            with open_cluster(cfg):
                run_units(_noop, [(i, i) for i in range(2 * n)], cfg)  # workers up and importing done
                t0 = time.perf_counter()
                lib = build_library(load_scenario("field3"), states, seed, cluster=cfg)
                out[f"workers_{n}_s"] = round(time.perf_counter() - t0, 1)
                out[f"workers_{n}_sha256"] = lib.header["data_sha256"]
    out["ratio_1_over_2"] = round(out["workers_1_s"] / out["workers_2_s"], 2)
    out["same_data"] = out.pop("workers_1_sha256") == out.pop("workers_2_sha256")
    return out


def _noop(arg: Any) -> int:
    return 0


def bench_overhead(tasks: int) -> dict[str, Any]:
    scen = load_scenario("field3")
    sj = json.dumps(scen.to_dict(), sort_keys=True)
    args = [(i, (sj, PlannerConfig(paths=False), 1, 0, ("A", "B"), list(range(CHUNK)), 20_000)) for i in range(tasks)]
    cfg = ClusterConfig(workers=2)
    with open_cluster(cfg):
        run_units(_noop, args[:20], cfg)
        t0 = time.perf_counter()
        run_units(_noop, args, cfg)
        dt = time.perf_counter() - t0
    return {"tasks": tasks, "ms_per_task": round(1e3 * dt / tasks, 2),
            "ms_per_series_at_chunk_25": round(1e3 * dt / tasks / CHUNK, 3)}


def bench_profile(series: int, seed: int, rev: str) -> dict[str, Any]:
    scen = load_scenario("field3")
    sj = json.dumps(scen.to_dict(), sort_keys=True)
    sets = goal_sets(scen)
    pc = PlannerConfig(paths=False)
    _build_chunk((sj, pc, seed, 3, sets[3], [0], 20_000))  # World, numba and template caches
    per_set = max(1, series // len(sets))
    t0, c0 = time.perf_counter(), time.process_time()
    for si, ids in enumerate(sets):
        _build_chunk((sj, pc, seed, si, ids, list(range(per_set)), 20_000))
    plain = (time.perf_counter() - t0) / (per_set * len(sets))
    cpu = (time.process_time() - c0) / (per_set * len(sets))
    prof = cProfile.Profile()
    prof.enable()
    for si, ids in enumerate(sets):
        _build_chunk((sj, pc, seed, si, ids, list(range(per_set)), 20_000))
    prof.disable()
    text = io.StringIO()
    pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(12)
    old = _run_old(rev, CPU_PER_SERIES.format(seed=seed, per_set=per_set))
    return {"series": per_set * len(sets), "ms_per_series_one_process": round(1e3 * plain, 2),
            "cpu_ms_per_series": round(1e3 * cpu, 2), f"cpu_ms_per_series_{rev}": round(old["cpu_ms_per_series"], 2),
            "top_tottime": [line.strip() for line in text.getvalue().splitlines() if "(" in line][:12]}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", nargs="+", choices=["local", "today", "scaling", "overhead", "jit", "profile", "all"])
    p.add_argument("--states", type=int, default=2000, help="initial states per goal set (4 goal sets)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--today", default="b5f7114", help="git revision of the build before Dask")
    p.add_argument("--tasks", type=int, default=2000, help="no-op tasks for the overhead")
    p.add_argument("--profile-series", type=int, default=200)
    ns = p.parse_args()
    out: dict[str, Any] = {"cpus": ClusterConfig().local_workers(), "series": 4 * ns.states, "seed": ns.seed,
                           "load_average_at_start": os.getloadavg()[0]}
    steps = ["local", "today", "scaling", "overhead", "jit", "profile"] if "all" in ns.what else ns.what
    for step in steps:
        if step == "local":
            out["local"] = bench_local(ns.states, ns.seed)
        elif step == "today":
            out["today"] = bench_today(ns.today, ns.states, ns.seed)
        elif step == "scaling":
            out["scaling"] = bench_scaling(ns.states, ns.seed)
        elif step == "overhead":
            out["overhead"] = bench_overhead(ns.tasks)
        elif step == "jit":
            out["jit"] = bench_jit()
        else:
            out["profile"] = bench_profile(ns.profile_series, ns.seed, ns.today)
        print(json.dumps({step: out[step]}, indent=2), flush=True)
    out["load_average_at_end"] = os.getloadavg()[0]
    print(f"load average: {out['load_average_at_start']:.1f} at the start, {out['load_average_at_end']:.1f} at the end")
    if "local" in out and "today" in out:
        out["same_series_as_today"] = out["local"]["series_sha256"] == out["today"]["series_sha256"]
        print(f"same series arrays as {ns.today}: {out['same_series_as_today']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
