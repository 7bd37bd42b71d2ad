"""The paper's Table II experiment: per trial a fresh trial-and-error run (`no_ig`), acquisition of
its series, then the series used without (`ig`) and with (`ig_reduced`) completed-task reduction.

Beyond the paper: the series may come from the rearrangement planner instead (`series_source`
"planned": the planner's plan from the trial's start, backtracked by the same eqs. 1-6), and two
more conditions are the planner's own plan (`planned`, the anytime search under an evaluation
budget) and the exact search (`optimal`, only where the set is small enough). Both are
deterministic and every trial starts from the scenario's start, so they are planned once, in the
parent process, and the same outcome counts for every trial.

Each trial draws from its own `SeedSequence([seed, trial])`, so results do not depend on how
trials are spread over worker processes.
"""
from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from subgoal_common.geometry import FloatArray
from subgoal_common.scenario import Scenario, scenario_from_mapping
from subgoal_common.world import PlannerConfig, World

from .acquire import Series, acquire
from .distributed import ClusterConfig, run_units
from .execute import follow_series, follow_series_planned
from .planner import Mode, Plan, PlannerSettings, plan_rearrangement
from .trial import random_search

CONDITIONS = ("no_ig", "ig", "ig_reduced", "ig_planned")  # the default set (the paper's, and ig_planned)
ALL_CONDITIONS = (*CONDITIONS, "planned", "optimal", "graph")
SERIES_SOURCES = ("random", "planned")
SERIES_CONDITIONS = ("ig", "ig_reduced", "ig_planned")  # the conditions that use a series


@dataclass(frozen=True)
class RunOutcome:
    """One condition of one trial."""

    success: bool
    distance: float  # m, robot travel (empty and loaded)
    steps: int  # actions selected
    transfers: int  # actions that moved an object
    failure: str = ""  # why it failed (empty on success): step_cap, no_series, no_plan:<reason>, budget


@dataclass(frozen=True)
class TrialResult:
    """All conditions of one trial; `series_length` = number of acquired intermediate goals."""

    trial: int
    runs: dict[str, RunOutcome]
    series_length: int
    groups: int


@dataclass(frozen=True)
class ConditionStats:
    """Table II row of one condition. Distances are over successful runs."""

    mean_distance_m: float
    std_distance_m: float
    min_distance_m: float
    max_distance_m: float
    success_rate: float
    mean_steps: float
    mean_transfers: float


@dataclass(frozen=True)
class ExperimentConfig:
    """What to run."""

    trials: int
    seed: int
    max_steps: int = 20_000
    workers: int = 0  # 0: one per core
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    series_source: str = "random"  # where the series of ig, ig_reduced, ig_planned come from
    conditions: tuple[str, ...] = CONDITIONS
    # the `planned` condition and planner-made series: the anytime search under an evaluation budget
    # (machine-independent, so the same seed gives the same JSON on any machine)
    rearrange: PlannerSettings = field(default_factory=lambda: PlannerSettings(
        mode=Mode.ANYTIME, time_budget=3600.0, max_evaluations=20_000))
    # the `optimal` condition: the exact search, for sets of at most `exact_max_objects`
    exact: PlannerSettings = field(default_factory=lambda: PlannerSettings(
        mode=Mode.EXACT, time_budget=3600.0, max_evaluations=400_000))

    cluster: ClusterConfig | None = None  # where the trials run (default: a local cluster of `workers`)

    def where(self) -> ClusterConfig:
        return self.cluster or ClusterConfig(workers=self.workers)


@dataclass(frozen=True)
class PlannedSource:
    """What the planner gives every trial (planned once, from the scenario's start)."""

    planned: RunOutcome | None  # the `planned` condition (None: not run)
    optimal: RunOutcome | None  # the `optimal` condition (None: not run)
    series_states: list[list[list[float]]] | None  # the plan's time series, for planner-made series
    failure: str = ""  # why there is no planner-made series


def _plan_outcome(plan: Plan) -> RunOutcome:
    if plan.ok:
        return RunOutcome(True, plan.cost, len(plan), len(plan))
    return RunOutcome(False, 0.0, 0, 0, "budget" if plan.reason.value == "budget" else f"no_plan:{plan.reason.value}")


def exact_allowed(cfg: ExperimentConfig, n_objects: int) -> str:
    """Empty when the `optimal` condition can run on n_objects, else the reason why not."""
    if n_objects > cfg.exact.exact_max_objects:
        return (f"optimal: not run, {n_objects} objects is more than the exact search's limit of "
                f"{cfg.exact.exact_max_objects}")
    return ""


def planned_source(scen: Scenario, world: World, cfg: ExperimentConfig) -> tuple[PlannedSource, dict[str, Plan]]:
    """The planner's plans from the scenario's start that the configured conditions need."""
    start, robot, goal = scen.start_state(), np.array(scen.robot_start), scen.goal_state()
    plans: dict[str, Plan] = {}
    need_planned = "planned" in cfg.conditions or (
        cfg.series_source == "planned" and any(c in cfg.conditions for c in SERIES_CONDITIONS))
    if need_planned:
        plans["planned"] = plan_rearrangement(world, start, robot, goal, cfg.rearrange)
    if "optimal" in cfg.conditions and not exact_allowed(cfg, world.n_objects):
        plans["optimal"] = plan_rearrangement(world, start, robot, goal, cfg.exact)
    p = plans.get("planned")
    series = p.states().tolist() if p is not None and p.ok else None
    failure = "" if p is None or p.ok else _plan_outcome(p).failure
    return PlannedSource(
        planned=_plan_outcome(p) if p is not None and "planned" in cfg.conditions else None,
        optimal=_plan_outcome(plans["optimal"]) if "optimal" in plans else None,
        series_states=series, failure=failure), plans


@lru_cache(maxsize=4)
def _world(scenario_key: str, scenario_json: str, planner: PlannerConfig) -> tuple[Scenario, World]:
    """One World per scenario and process (building it precomputes the static C-spaces)."""
    del scenario_key
    scen = scenario_from_mapping(json.loads(scenario_json), source="<experiment>")
    return scen, World.from_scenario(scen, planner)


def trial_rngs(seed: int, trial: int, n: int = 3) -> list[np.random.Generator]:
    """Independent generators for the conditions of one trial."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence([seed, trial]).spawn(n)]


def run_trial(scen: Scenario, world: World, seed: int, trial: int, max_steps: int,
              conditions: Sequence[str] = CONDITIONS, source: PlannedSource | None = None,
              series_source: str = "random") -> tuple[TrialResult, Series | None]:
    """The conditions of one trial: no_ig (a random run from the start), acquisition of a series (from
    that run, or from the planner's plan with `series_source` "planned"), ig, ig_reduced, ig_planned
    on it; planned and optimal from `source`. Conditions not asked for are absent."""
    rng_t, rng_ig, rng_red, rng_plan = trial_rngs(seed, trial, 4)
    start = scen.start_state()
    robot = np.array(scen.robot_start)
    goal = scen.goal_state()
    runs: dict[str, RunOutcome] = {}
    uses_series = [c for c in SERIES_CONDITIONS if c in conditions]
    series: Series | None = None
    failure = ""
    if "no_ig" in conditions or (uses_series and series_source == "random"):
        base = random_search(world, start, robot, goal, rng_t, max_steps=max_steps, record=True)
        if "no_ig" in conditions:
            runs["no_ig"] = RunOutcome(base.reached, base.distance, base.steps, base.transfers,
                                       "" if base.reached else "step_cap")
        if series_source == "random":
            if base.reached:
                assert base.states is not None
                series = acquire(base.states, goal)
            else:
                failure = "no_series"
    if uses_series and series_source == "planned":
        if source is not None and source.series_states is not None:
            series = acquire(np.array(source.series_states, dtype=np.float64), goal)
        else:
            failure = "no_series" if source is None or not source.failure else f"no_series:{source.failure}"
    if series is None:
        for name in uses_series:
            runs[name] = RunOutcome(False, 0.0, 0, 0, failure or "no_series")
    else:
        for name, rng, reduce in (("ig", rng_ig, False), ("ig_reduced", rng_red, True)):
            if name in conditions:
                ex = follow_series(world, start, robot, series, rng, reduce=reduce, max_steps=max_steps)
                ok = ex.status.value == "reached"
                runs[name] = RunOutcome(ok, ex.distance, ex.steps, ex.transfers, "" if ok else "step_cap")
        if "ig_planned" in conditions:
            ex = follow_series_planned(world, start, robot, series, rng_plan, max_steps=max_steps)
            ok = ex.status.value == "reached"
            runs["ig_planned"] = RunOutcome(ok, ex.distance, ex.steps, ex.transfers, "" if ok else "step_cap")
    if "graph" in conditions:
        from .graph import graph_condition

        merged = [series.states] if series is not None else []
        if source is not None and source.series_states is not None and series_source != "planned":
            merged.append(acquire(np.array(source.series_states, dtype=np.float64), goal).states)
        # a fifth child of the trial's SeedSequence: the other conditions' draws are unchanged
        ex, _ = graph_condition(world, start, robot, goal, merged, trial_rngs(seed, trial, 5)[4], max_steps)
        ok = ex.status.value == "reached"
        runs["graph"] = RunOutcome(ok, ex.distance, ex.steps, ex.transfers, "" if ok else "step_cap")
    if source is not None:
        if source.planned is not None and "planned" in conditions:
            runs["planned"] = source.planned
        if source.optimal is not None and "optimal" in conditions:
            runs["optimal"] = source.optimal
    n_series = len(series) if series is not None else 0
    return TrialResult(trial, runs, n_series, len(series.groups) if series is not None else 0), series


_ChunkArgs = tuple[str, PlannerConfig, int, Sequence[int], int, tuple[str, ...], PlannedSource | None, str]


def _run_chunk(args: _ChunkArgs) -> list[TrialResult]:
    scenario_json, planner, seed, trials, max_steps, conditions, source, series_source = args
    scen, world = _world(str(hash(scenario_json)), scenario_json, planner)
    return [run_trial(scen, world, seed, t, max_steps, conditions, source, series_source)[0] for t in trials]


def run_experiment(
    scen: Scenario,
    cfg: ExperimentConfig,
    progress: Callable[[int], None] | None = None,
) -> list[TrialResult]:
    """Run cfg.trials trials, in parallel over worker processes; results ordered by trial."""
    scenario_json = json.dumps(scen.to_dict(), sort_keys=True)
    source: PlannedSource | None = None
    if any(c in cfg.conditions for c in ("planned", "optimal")) or cfg.series_source == "planned":
        _, world = _world(str(hash(scenario_json)), scenario_json, cfg.planner)
        source, _ = planned_source(scen, world, cfg)
    tasks: list[_ChunkArgs] = [(scenario_json, cfg.planner, cfg.seed, [t], cfg.max_steps, tuple(cfg.conditions),
                                source, cfg.series_source) for t in range(cfg.trials)]
    return _run_ordered(_run_chunk, tasks, cfg, progress, "trial")


def _run_ordered(fn: Callable[[Any], list[TrialResult]], tasks: Sequence[Any], cfg: ExperimentConfig,
                 progress: Callable[[int], None] | None, name: str) -> list[TrialResult]:
    """Every task as a unit (core.distributed), results ordered by trial whatever the finish order."""
    def done(index: int, chunk: list[TrialResult]) -> None:
        if progress:
            progress(len(chunk))

    out = run_units(fn, list(enumerate(tasks)), cfg.where(), done, name=name)
    return sorted((r for chunk in out.values() for r in chunk), key=lambda r: r.trial)


LIBRARY_CONDITIONS = ("library_no_ig", "library_reduced", "library")


@lru_cache(maxsize=2)
def _worker_library(path: str, mtime: float, scenario_json: str) -> Any:
    from pathlib import Path

    from .library import load_library

    del mtime
    scen = scenario_from_mapping(json.loads(scenario_json), source="<experiment>")
    return load_library(Path(path), scen)


def run_library_case(scen: Scenario, world: World, lib: Any, seed: int, k: int, state: FloatArray,
                     robot: FloatArray, max_steps: int) -> TrialResult:
    """no_ig, and the library used with and without planning, from one fresh initial state."""
    from .library import run_from_library

    rng_t, rng_red, rng_plan = trial_rngs(seed + 1_000_003, k, 3)
    base = random_search(world, state, robot, scen.goal_state(), rng_t, max_steps=max_steps)
    runs = {"library_no_ig": RunOutcome(base.reached, base.distance, base.steps, base.transfers)}
    sel, ex = run_from_library(world, lib, state, robot, rng_red, planned=False, max_steps=max_steps)
    runs["library_reduced"] = RunOutcome(ex.status.value == "reached", ex.distance, ex.steps, ex.transfers)
    sel, ex = run_from_library(world, lib, state, robot, rng_plan, planned=True, max_steps=max_steps)
    runs["library"] = RunOutcome(ex.status.value == "reached", ex.distance, ex.steps, ex.transfers)
    return TrialResult(k, runs, len(sel.remaining), 0)


def _run_library_chunk(args: tuple[str, str, float, PlannerConfig, int, int, list[float], list[float], int]) -> list[
        TrialResult]:
    scenario_json, path, mtime, planner, seed, k, state, robot, max_steps = args
    scen, world = _world(str(hash(scenario_json)), scenario_json, planner)
    lib = _worker_library(path, mtime, scenario_json)
    return [run_library_case(scen, world, lib, seed, k, np.array(state), np.array(robot), max_steps)]


def run_library_experiment(scen: Scenario, library_path: str, cfg: ExperimentConfig, states: int,
                           progress: Callable[[int], None] | None = None) -> list[TrialResult]:
    """The `library` conditions from `states` fresh random initial states (not in the library)."""
    from pathlib import Path

    from .library import fresh_initial_states, load_library

    scenario_json = json.dumps(scen.to_dict(), sort_keys=True)
    lib = load_library(Path(library_path), scen)
    world = World.from_scenario(scen, cfg.planner)
    fresh = fresh_initial_states(world, scen, lib, cfg.seed, states)
    mtime = Path(library_path).stat().st_mtime
    tasks = [(scenario_json, library_path, mtime, cfg.planner, cfg.seed, k, st.tolist(), rb.tolist(), cfg.max_steps)
             for k, (st, rb) in enumerate(fresh)]
    return _run_ordered(_run_library_chunk, tasks, cfg, progress, "library-state")


def condition_stats(results: Sequence[TrialResult], name: str) -> ConditionStats:
    """Aggregate one condition over trials."""
    runs = [r.runs[name] for r in results if name in r.runs]
    ok = [x for x in runs if x.success]
    d = np.array([x.distance for x in ok]) if ok else np.array([math.nan])
    return ConditionStats(
        mean_distance_m=float(d.mean()),
        std_distance_m=float(d.std()),
        min_distance_m=float(d.min()),
        max_distance_m=float(d.max()),
        success_rate=len(ok) / max(1, len(runs)),
        mean_steps=float(np.mean([x.steps for x in runs])) if runs else math.nan,
        mean_transfers=float(np.mean([x.transfers for x in runs])) if runs else math.nan,
    )


def failure_counts(results: Sequence[TrialResult], name: str) -> dict[str, int]:
    """Failed runs of one condition, counted by reason."""
    out: dict[str, int] = {}
    for r in results:
        run = r.runs.get(name)
        if run is not None and not run.success:
            key = run.failure or "unknown"
            out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items()))


def summary(scen: Scenario, cfg: ExperimentConfig, results: Sequence[TrialResult],
            conditions: Sequence[str] | None = None) -> dict[str, Any]:
    """The JSON document written by `subgoal-experiment --json` (only the conditions that ran)."""
    conditions = cfg.conditions if conditions is None else conditions
    ran = [c for c in conditions if any(c in r.runs for r in results)]
    stats = {name: asdict(condition_stats(results, name)) for name in ran}
    out: dict[str, Any] = {
        "scenario": scen.name,
        "scenario_hash": scen.content_hash(),
        "trials": cfg.trials,
        "seed": cfg.seed,
        "series_source": cfg.series_source,
        "conditions": stats,
        "failures": {name: failure_counts(results, name) for name in ran},
        "mean_series_length": float(np.mean([r.series_length for r in results if r.series_length]))
        if any(r.series_length for r in results) else math.nan,
    }
    no_ig = stats.get("no_ig", {}).get("mean_distance_m", math.nan)
    red = stats.get("ig_reduced", {}).get("mean_distance_m", math.nan)
    ig = stats.get("ig", {}).get("mean_distance_m", math.nan)
    planned = stats.get("ig_planned", {}).get("mean_distance_m", math.nan)
    if "library" in stats:
        lib_no = stats["library_no_ig"]["mean_distance_m"]
        out["library_ratios"] = {
            "library_over_no_ig": stats["library"]["mean_distance_m"] / lib_no if lib_no else math.nan,
            "library_reduced_over_no_ig": stats["library_reduced"]["mean_distance_m"] / lib_no if lib_no else math.nan,
        }
    ratios = {"no_ig_over_ig_reduced": no_ig / red if red else math.nan,
              "ig_reduced_over_ig": red / ig if ig else math.nan,
              "no_ig_over_ig_planned": no_ig / planned if planned else math.nan}
    if "planned" in stats and "optimal" in stats:
        opt = stats["optimal"]["mean_distance_m"]
        ratios["planned_over_optimal"] = stats["planned"]["mean_distance_m"] / opt if opt else math.nan
    out["ratios"] = ratios
    return out


def iter_chunks(n: int, size: int) -> Iterator[list[int]]:
    """[0..size), [size..2*size), ... up to n."""
    for a in range(0, n, size):
        yield list(range(a, min(n, a + size)))
