"""`subgoal-library`: build, inspect and query a library of series of intermediate goals."""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from subgoal_common.scenario import ScenarioError, load_scenario
from subgoal_common.world import World

from ..core.distributed import ClusterError, ShardError, open_cluster
from ..core.graph import GraphError, graphs_from_library, load_graphs, route, save_graphs
from ..core.library import (
    DEFAULT_PLAN_EVALUATIONS,
    SERIES_SOURCES,
    LibraryError,
    build_library,
    goal_sets,
    load_library,
    set_key,
)
from .cluster import add_cluster_args, cluster_from_args
from .common import CliError, OneLineParser, non_negative_int, output_dir, output_file, positive_int, run_cli, seed


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="subgoal-library", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build a library for a scenario")
    b.add_argument("--scenario", required=True, help="built-in scenario name or YAML path")
    b.add_argument("--initial-states", type=positive_int, default=2000, help="random initial states per goal set")
    b.add_argument("--seed", type=seed, default=1)
    b.add_argument("--out", type=output_file, required=True, help="library file to write (.npz)")
    b.add_argument("--max-steps", type=positive_int, default=20_000, help="step cap per trial-and-error run")
    b.add_argument("--series-source", choices=SERIES_SOURCES, default="random",
                   help="random: one trial-and-error run per initial state (the paper); planned: the "
                        "rearrangement planner's plan; both: one of each per initial state")
    b.add_argument("--plan-evaluations", type=positive_int, default=DEFAULT_PLAN_EVALUATIONS,
                   help=f"planner budget per initial state, in transfer evaluations (default "
                        f"{DEFAULT_PLAN_EVALUATIONS}; no wall-clock budget: same seed, same library)")
    b.add_argument("--no-progress", action="store_true")
    b.add_argument("--chunk", type=positive_int, default=25, help="series per task (and per shard)")
    b.add_argument("--shards", type=output_dir, help="where finished chunks are written as they arrive "
                   "(default: OUT.shards/, deleted once OUT is written)")
    b.add_argument("--resume", action="store_true", help="continue an interrupted build from its shards")
    b.add_argument("--keep-shards", action="store_true", help="keep the shards after OUT is written")
    add_cluster_args(b)
    i = sub.add_parser("info", help="print a library's header and per-goal-set counts")
    i.add_argument("library", type=Path)
    q = sub.add_parser("query", help="select the nearest intermediate goal for recognized objects")
    q.add_argument("--library", type=Path, required=True)
    q.add_argument("--objects", required=True, help="'A=x,y,theta;B=x,y,theta' (metres, radians, map frame)")
    q.add_argument("--scenario", help="check the library against this scenario")
    g = sub.add_parser("graph", help="merge a library's series into one subgoal graph per goal set")
    g.add_argument("--library", type=Path, required=True)
    g.add_argument("--scenario", required=True, help="the library's scenario (built-in name or YAML path)")
    g.add_argument("--out", type=output_file, required=True, help="graph file to write (.npz)")
    g.add_argument("--max-series", type=positive_int, default=50,
                   help="successful series per goal set merged (default 50; each edge is a planned transition)")
    g.add_argument("--lookahead", type=positive_int, default=2, help="edges skip up to this many goals of a series")
    g.add_argument("--neighbours", type=non_negative_int, default=2,
                   help="edges to this many nearest nodes of other series (default 2)")
    g.add_argument("--no-progress", action="store_true")
    gq = sub.add_parser("graph-query", help="the graph's cheapest route from recognized objects to their goal")
    gq.add_argument("--graph", type=Path, required=True)
    gq.add_argument("--scenario", required=True, help="the graph's scenario (transitions are planned on it)")
    gq.add_argument("--objects", required=True, help="'A=x,y,theta;B=x,y,theta' (metres, radians, map frame)")
    gq.add_argument("--robot", help="robot pose 'x,y,theta' (default: the scenario's start)")
    return p


def parse_objects(text: str) -> tuple[list[str], np.ndarray]:
    """'A=x,y,th;B=x,y,th' -> ids and (n, 3) configurations; CliError on bad input."""
    ids: list[str] = []
    rows: list[list[float]] = []
    for part in [p for p in text.split(";") if p.strip()]:
        if "=" not in part:
            raise CliError(f"--objects: {part.strip()!r} is not ID=x,y,theta")
        oid, vals = part.split("=", 1)
        oid = oid.strip()
        try:
            nums = [float(v) for v in vals.split(",")]
        except ValueError:
            raise CliError(f"--objects: {part.strip()!r}: x,y,theta must be numbers") from None
        if len(nums) != 3 or not all(math.isfinite(v) for v in nums):
            raise CliError(f"--objects: {part.strip()!r}: need three finite numbers x,y,theta")
        if oid in ids:
            raise CliError(f"--objects: object {oid!r} given twice")
        ids.append(oid)
        rows.append(nums)
    if not ids:
        raise CliError("--objects: no objects given")
    return ids, np.array(rows)


def main(args: list[str] | None = None) -> int:
    return run_cli(_main, args, "subgoal-library")


def _main(argv: list[str] | None) -> int:
    ns = build_parser().parse_args(argv)
    try:
        if ns.command == "build":
            return _build(ns)
        if ns.command == "info":
            return _info(ns)
        if ns.command == "graph":
            return _graph(ns)
        if ns.command == "graph-query":
            return _graph_query(ns)
        return _query(ns)
    except (ScenarioError, LibraryError, GraphError, ShardError, ClusterError) as exc:
        raise CliError(str(exc)) from None


def _build(ns: argparse.Namespace) -> int:
    from tqdm import tqdm

    scen = load_scenario(ns.scenario)
    World.from_scenario(scen)
    sets = goal_sets(scen)
    if not sets:
        raise CliError(f"scenario {scen.name} has fewer than two objects: nothing to build")
    total = len(sets) * ns.initial_states
    cluster = cluster_from_args(ns)
    shards = ns.shards or ns.out.with_name(ns.out.name + ".shards")
    t0 = time.perf_counter()
    with open_cluster(cluster, announce=lambda line: print(line, file=sys.stderr, flush=True)), \
            tqdm(total=total, desc=f"{scen.name}: {len(sets)} goal sets x {ns.initial_states} ({ns.series_source})",
                 unit="state", disable=ns.no_progress, file=sys.stderr) as bar:
        try:
            lib = build_library(scen, ns.initial_states, ns.seed, max_steps=ns.max_steps, progress=bar.update,
                                chunk=ns.chunk, cluster=cluster, shards=shards, resume=ns.resume,
                                series_source=ns.series_source, plan_evaluations=ns.plan_evaluations)
        except KeyboardInterrupt:
            bar.close()
            print(f"interrupted: the finished chunks are in {shards}; continue with the same command and --resume",
                  file=sys.stderr)
            raise
    try:
        size = lib.save(ns.out)
    except OSError as exc:
        raise CliError(f"--out {ns.out}: cannot write: {exc.strerror or exc}") from None
    elapsed = time.perf_counter() - t0
    done, resumed = lib.header["chunks"], lib.header["resumed_chunks"]
    if ns.resume:
        print(f"resumed {resumed} of {done} chunks from {shards}, computed {done - resumed}")
    if not ns.keep_shards:
        from ..core.distributed import ShardStore

        ShardStore(shards, {}).remove()
    print(f"wrote {ns.out}: {lib.header['series']} series ({lib.header['failed']} failed runs) for "
          f"{len(sets)} goal sets in {elapsed:.1f} s, {size / 1e6:.2f} MB")
    print(f"  {'goal set':<12} {'random':>7} {'failed':>7} {'planned':>8} {'failed':>7} {'goals':>9}")
    for info in lib.header["sets"]:
        print(f"  {'+'.join(info['ids']):<12} {info['series_random']:>7} {info['failed_random']:>7} "
              f"{info['series_planned']:>8} {info['failed_planned']:>7} {info['intermediate_goals']:>9}")
    failed_random = sum(i["failed_random"] for i in lib.header["sets"])
    failed_planned = sum(i["failed_planned"] for i in lib.header["sets"])
    if failed_random:
        print(f"warning: {failed_random} trial-and-error runs hit the step cap ({ns.max_steps}); "
              "their series are empty and never selected", file=sys.stderr)
    if failed_planned:
        print(f"warning: the planner found no plan for {failed_planned} initial states within "
              f"{ns.plan_evaluations} transfer evaluations; their series are empty and never selected", file=sys.stderr)
    return 0


def _info(ns: argparse.Namespace) -> int:
    lib = load_library(ns.library)
    h = lib.header
    print(f"{ns.library}: subgoal library schema {h['schema']}")
    for key in ("scenario", "scenario_hash", "objects", "seed", "initial_states", "series_source", "max_steps", "rho",
                "series", "failed", "build_time_s", "built_at", "data_sha256"):
        print(f"  {key:<15} {h.get(key)}")
    print(f"  {'goal set':<12} {'series':>7} {'failed':>7} {'goals':>8} {'mean/series':>12} {'steps/run':>10}")
    for info in h["sets"]:
        gs = lib.sets[info["key"]]
        ok = gs.ok
        mean_len = float(np.diff(gs.offsets)[ok].mean()) if ok.any() else 0.0
        mean_steps = float(gs.steps[ok].mean()) if ok.any() else 0.0
        print(f"  {info['key']:<12} {info['series']:>7} {info['failed']:>7} {info['intermediate_goals']:>8} "
              f"{mean_len:>12.1f} {mean_steps:>10.0f}")
    return 0


def _query(ns: argparse.Namespace) -> int:
    ids, state = parse_objects(ns.objects)
    scen = load_scenario(ns.scenario) if ns.scenario else None
    lib = load_library(ns.library, scen)
    t0 = time.perf_counter()
    sel = lib.select(ids, state)
    dt = (time.perf_counter() - t0) * 1e3
    print(f"goal set {'+'.join(sel.goal_set)}: series {sel.series_id}, intermediate goal {sel.index} "
          f"(distance {sel.distance:.3f}), {len(sel.remaining)} goals to the goal state ({dt:.2f} ms)")
    for k, goal in enumerate(sel.remaining):
        cells = "  ".join(f"{oid}=({x:.3f}, {y:.3f}, {th:+.3f})" for oid, (x, y, th) in zip(sel.goal_set, goal,
                                                                                             strict=True))
        tag = "selected" if k == 0 else ("goal" if k == len(sel.remaining) - 1 else "")
        print(f"  [{sel.index + k:>3}] {cells}  {tag}")
    return 0


def _graph(ns: argparse.Namespace) -> int:
    from tqdm import tqdm

    scen = load_scenario(ns.scenario)
    lib = load_library(ns.library, scen)
    t0 = time.perf_counter()
    total = sum(min(ns.max_series, int(gs.ok.sum())) for gs in lib.sets.values())
    with tqdm(total=total, desc=f"{scen.name}: graph of {len(lib.sets)} goal sets", unit="series",
              disable=ns.no_progress, file=sys.stderr) as bar:
        graphs = graphs_from_library(lib, scen, ns.max_series, progress=bar.update, lookahead=ns.lookahead,
                                     neighbours=ns.neighbours)
    elapsed = time.perf_counter() - t0
    header = {"scenario": scen.name, "scenario_hash": scen.content_hash(), "library": str(ns.library),
              "library_sha256": lib.header.get("data_sha256"), "max_series": ns.max_series,
              "lookahead": ns.lookahead, "neighbours": ns.neighbours, "build_time_s": round(elapsed, 2)}
    try:
        size = save_graphs(ns.out, graphs, header)
    except OSError as exc:
        raise CliError(f"--out {ns.out}: cannot write: {exc.strerror or exc}") from None
    print(f"wrote {ns.out}: {len(graphs)} goal sets in {elapsed:.1f} s, {size / 1e6:.2f} MB")
    for key, g in graphs.items():
        reach = int(np.isfinite(g.to_goal()[0]).sum())
        print(f"  {key:<12} nodes {g.n_nodes:>6}  edges {g.n_edges:>7}  reaching the goal {reach:>6}")
    return 0


def _graph_query(ns: argparse.Namespace) -> int:
    ids, state = parse_objects(ns.objects)
    robot: np.ndarray | None = None
    if ns.robot:
        try:
            vals = [float(v) for v in ns.robot.split(",")]
        except ValueError:
            vals = []
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
            raise CliError(f"--robot {ns.robot!r}: need three finite numbers x,y,theta")
        robot = np.array(vals)
    scen = load_scenario(ns.scenario)
    robot = np.array(scen.robot_start, dtype=np.float64) if robot is None else robot
    _, graphs = load_graphs(ns.graph, scen.content_hash())
    unknown = [i for i in ids if i not in scen.object_ids]
    if unknown:
        raise CliError(f"--objects: unknown object ids {unknown} "
                       f"(scenario {scen.name}: {', '.join(scen.object_ids)})")
    canon = [i for i in scen.object_ids if i in ids]
    state = state[[ids.index(i) for i in canon]]
    key = set_key(canon)
    if key not in graphs:
        raise CliError(f"--objects: no goal set {key} in the graph (sets: {', '.join(graphs)})")
    world = World.from_scenario(scen).subset([scen.index(i) for i in canon])
    t0 = time.perf_counter()
    r = route(graphs[key], world, state, robot, rng=np.random.default_rng(0))  # temporary moves: seed 0
    dt = time.perf_counter() - t0
    if r is None:
        print(f"goal set {key}: no graph node is reachable from this state by a planned transition, even after "
              f"one temporary move ({dt:.2f} s)")
        return 1
    entry = f"entry {r.entry.distance:.2f} m ({len(r.entry.order)} transfers)" if r.entry else "already at a node"
    print(f"goal set {key}: route of {len(r.nodes)} nodes, {entry}, estimated travel {r.cost:.2f} m ({dt:.2f} s)")
    g = graphs[key]
    for k, v in enumerate(r.nodes):
        cells = "  ".join(f"{oid}=({x:.3f}, {y:.3f}, {th:+.3f})" for oid, (x, y, th) in zip(canon, g.nodes[v],
                                                                                            strict=True))
        print(f"  [{k:>3}] node {v:>6}  {cells}{'  goal' if v == g.goal else ''}")
    return 0
