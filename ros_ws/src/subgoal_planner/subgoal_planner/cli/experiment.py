"""`subgoal-experiment`: the paper's Table II on a scenario (and the library condition)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

from subgoal_common.scenario import Scenario, ScenarioError, load_scenario
from subgoal_common.world import World

from ..core.distributed import ClusterConfig, ClusterError, open_cluster
from ..core.experiment import (
    ALL_CONDITIONS,
    CONDITIONS,
    LIBRARY_CONDITIONS,
    SERIES_SOURCES,
    ExperimentConfig,
    condition_stats,
    exact_allowed,
    run_experiment,
    run_library_experiment,
    run_trial,
    summary,
)
from ..core.library import LibraryError
from .cluster import add_cluster_args, cluster_from_args
from .common import CliError, OneLineParser, input_file, output_file, positive_int, run_cli, seed

DESCRIPTIONS = {
    "no_ig": "trial and error, no intermediate goals",
    "ig": "series used, no reduction",
    "ig_reduced": "series used, completed tasks reduced",
    "ig_planned": "series used, planned transitions (beyond)",
    "planned": "the planner's own plan from the start (beyond)",
    "optimal": "exact search on the candidate set (beyond)",
    "graph": "subgoal graph of the trial's series + 2 runs (beyond)",
    "library_no_ig": "fresh initial states: trial and error",
    "library_reduced": "fresh states: library, reduced (paper)",
    "library": "fresh states: library, planned transitions",
}


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="subgoal-experiment", description=__doc__)
    p.add_argument("--scenario", required=True, help="built-in scenario name or path to a YAML file")
    p.add_argument("--trials", type=positive_int, default=100)
    p.add_argument("--seed", type=seed, default=1)
    p.add_argument("--max-steps", type=positive_int, default=20_000, help="step cap per run")
    p.add_argument("--json", type=output_file, help="write the results as JSON here")
    p.add_argument("--plot", type=output_file, help="draw the series of trial 0 as a PNG, like Fig. 4")
    p.add_argument("--library", type=input_file, help="also run the library conditions with this library file")
    p.add_argument("--library-states", type=positive_int, default=100,
                   help="fresh random initial states for the library conditions")
    p.add_argument("--series-source", type=series_source, default="random",
                   help="where the series of ig, ig_reduced, ig_planned come from: random (each trial's own "
                        "trial-and-error run, the paper) or planned (the rearrangement planner's plan)")
    p.add_argument("--conditions", type=condition_list, default=CONDITIONS,
                   help=f"comma-separated conditions to run, of {','.join(ALL_CONDITIONS)} "
                        f"(default {','.join(CONDITIONS)}); a condition not run is absent from the JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_cluster_args(p)
    return p


def series_source(text: str) -> str:
    if text not in SERIES_SOURCES:
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(SERIES_SOURCES)}, got {text!r}")
    return text


def condition_list(text: str) -> tuple[str, ...]:
    names = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not n for n in names):
        raise argparse.ArgumentTypeError(f"a comma-separated list of conditions, got {text!r}")
    bad = [n for n in names if n not in ALL_CONDITIONS]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown condition {bad[0]!r} (known: {', '.join(ALL_CONDITIONS)})")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"a condition is named twice in {text!r}")
    return tuple(n for n in ALL_CONDITIONS if n in names)


def format_table(doc: dict[str, object], conditions: tuple[str, ...]) -> str:
    """Table II-like text: one row per condition."""
    stats = doc["conditions"]
    assert isinstance(stats, dict)
    width = max(len("condition"), *(len(n) for n in conditions))
    failures = doc.get("failures", {})
    assert isinstance(failures, dict)
    head = (f"{'condition':<{width}} {'mean m':>9} {'std m':>9} {'min m':>8} {'max m':>9} {'success':>8} "
            f"{'steps':>8}  {'failures':<16} meaning")
    lines = [head, "-" * len(head)]
    for name in conditions:
        if name not in stats:
            continue
        s = stats[name]
        fails = ",".join(f"{k}:{v}" for k, v in failures.get(name, {}).items()) or "-"
        lines.append(f"{name:<{width}} {s['mean_distance_m']:9.1f} {s['std_distance_m']:9.1f} "
                     f"{s['min_distance_m']:8.1f} {s['max_distance_m']:9.1f} {100 * s['success_rate']:7.0f}% "
                     f"{s['mean_steps']:8.0f}  {fails:<16} "
                     f"{DESCRIPTIONS.get(name, '')}")
    return "\n".join(lines)


def main(args: list[str] | None = None) -> int:
    return run_cli(_main, args, "subgoal-experiment")


def _main(argv: list[str] | None) -> int:
    ns = build_parser().parse_args(argv)
    cluster = cluster_from_args(ns)
    try:
        scen = load_scenario(ns.scenario)
        World.from_scenario(scen)  # fails early with a clear line on unusable holding poses
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    if ns.library:
        from ..core.library import load_library

        try:  # before the trials: a library of another scenario must not cost their time first
            load_library(ns.library, scen)
        except LibraryError as exc:
            raise CliError(str(exc)) from None
    try:
        with open_cluster(cluster, announce=lambda line: print(line, file=sys.stderr, flush=True)):
            return _run(ns, scen, cluster)
    except ClusterError as exc:
        raise CliError(str(exc)) from None


def _run(ns: argparse.Namespace, scen: Scenario, cluster: ClusterConfig) -> int:
    conditions: tuple[str, ...] = ns.conditions
    cfg = ExperimentConfig(trials=ns.trials, seed=ns.seed, max_steps=ns.max_steps, workers=ns.workers, cluster=cluster,
                           series_source=ns.series_source)
    if "optimal" in conditions:
        why = exact_allowed(cfg, len(scen.objects))
        if why:
            print(why)
            conditions = tuple(c for c in conditions if c != "optimal")
    cfg = replace(cfg, conditions=conditions)
    t0 = time.perf_counter()
    from tqdm import tqdm

    with tqdm(total=cfg.trials, desc=f"{scen.name} trials", unit="trial", disable=ns.no_progress,
              file=sys.stderr) as bar:
        results = run_experiment(scen, cfg, progress=bar.update)
    elapsed = time.perf_counter() - t0
    if ns.library:
        with tqdm(total=ns.library_states, desc=f"{scen.name} library", unit="state", disable=ns.no_progress,
                  file=sys.stderr) as bar:
            try:
                results += run_library_experiment(scen, str(ns.library), cfg, ns.library_states, progress=bar.update)
            except LibraryError as exc:
                raise CliError(str(exc)) from None
        conditions = conditions + LIBRARY_CONDITIONS
    doc = summary(scen, cfg, results, conditions)
    doc["wall_time_s"] = round(time.perf_counter() - t0, 2)
    if ns.library:
        doc["library"] = {"file": str(ns.library), "fresh_states": ns.library_states}
    print(f"{scen.name}: {cfg.trials} trials, seed {cfg.seed}, series from {cfg.series_source} runs, {elapsed:.1f} s "
          f"(mean series length {doc['mean_series_length']:.1f} intermediate goals)")
    print(format_table(doc, conditions))
    r = doc["ratios"]
    print(f"no_ig / ig_reduced = {r['no_ig_over_ig_reduced']:.2f} (paper: 15)   "
          f"ig_reduced / ig = {r['ig_reduced_over_ig']:.2f} (paper: 0.67)   "
          f"no_ig / ig_planned = {r['no_ig_over_ig_planned']:.2f}")
    if "planned_over_optimal" in r:
        print(f"planned / optimal = {r['planned_over_optimal']:.3f}")
    if ns.library:
        lr = doc["library_ratios"]
        print(f"library / no_ig on the same fresh states = {lr['library_over_no_ig']:.3f} (bar: <= 0.2); "
              f"library_reduced / no_ig = {lr['library_reduced_over_no_ig']:.3f}")
    if ns.json:
        try:
            ns.json.parent.mkdir(parents=True, exist_ok=True)
            ns.json.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        except OSError as exc:
            raise CliError(f"--json {ns.json}: cannot write: {exc.strerror or exc}") from None
    if ns.plot:
        from ..core.plotting import plot_series

        world = World.from_scenario(scen)
        source = None
        if cfg.series_source == "planned":
            from ..core.experiment import planned_source

            source, _ = planned_source(scen, world, replace(cfg, conditions=("ig",)))
        _, series = run_trial(scen, world, cfg.seed, 0, cfg.max_steps, ("ig",), source, cfg.series_source)
        if series is not None:
            plot_series(scen, scen.start_state(), series, ns.plot)
    failed = [c for c in conditions if any(c in r.runs for r in results)
              and condition_stats(results, c).success_rate < 1.0]
    if failed:
        print(f"warning: not every run succeeded in: {', '.join(failed)}", file=sys.stderr)
    return 0
