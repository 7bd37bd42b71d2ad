"""The subgoal library: thousands of series of intermediate goals, one goal state per set of
objects that may have been recognized, and nearest-state selection (the paper's Section IV).

For a scenario with objects O there is a goal state for every subset S of O with |S| >= 2 (the
objects of S at their goals, the others absent). For each, K random collision-free initial
states of the objects of S, one trial-and-error run each and the series acquired from it.

Selection metric between two configurations of the objects of S (documented in the README):

    d^2 = sum_i (x_i - x'_i)^2 + (y_i - y'_i)^2 + (2 * rho * sin((theta_i - theta'_i) / 2))^2

i.e. positions in metres and, per object, the chord of the wrapped angle difference scaled by
rho (default 0.25 m, about an object's half-diagonal: a turn by a small angle a moves its
corners by about rho * a). Each configuration is embedded as (x, y, rho cos theta, rho sin theta)
per object, where the Euclidean distance is exactly d, so a k-d tree answers nearest queries.
"""
from __future__ import annotations

import hashlib
import io
import itertools
import json
import time
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from subgoal_common.geometry import FloatArray
from subgoal_common.scenario import Scenario, scenario_from_mapping
from subgoal_common.world import PlannerConfig, TransferStatus, World

from .acquire import Series, acquire
from .distributed import ClusterConfig, ShardStore, atomic_write, run_units
from .trial import random_search

LIBRARY_SCHEMA = 2  # 2: the reduction masks reduce the task completed at the goal just reached (eq. 7)
DEFAULT_RHO = 0.25
IntArray = NDArray[np.int64]


class LibraryError(ValueError):
    """A library file is missing, corrupt, truncated, of another version or another scenario."""


def goal_sets(scen: Scenario) -> list[tuple[str, ...]]:
    """Every subset of the scenario's objects with at least two members, in scenario order."""
    ids = scen.object_ids
    out: list[tuple[str, ...]] = []
    for k in range(2, len(ids) + 1):
        out.extend(itertools.combinations(ids, k))
    return out


def set_key(ids: Sequence[str]) -> str:
    return "+".join(ids)


@dataclass(frozen=True)
class SeriesRecord:
    """One built series (or a failed run: empty states)."""

    initial: FloatArray  # (n, 3)
    states: FloatArray  # (M, n, 3)
    allowed: NDArray[np.bool_]  # (M, n) tasks selectable when aiming at each goal (eq. 7)
    task: IntArray  # (M,) target task per goal
    steps: int
    ok: bool
    source: str = "random"  # "random": a trial-and-error run; "planned": the rearrangement planner's plan


SERIES_SOURCES = ("random", "planned", "both")
SOURCE_CODES = {"random": 0, "planned": 1}
SOURCE_NAMES = {v: k for k, v in SOURCE_CODES.items()}
DEFAULT_PLAN_EVALUATIONS = 3000


def plan_settings(evaluations: int = DEFAULT_PLAN_EVALUATIONS) -> Any:
    """The planner's settings for library series: anytime, bounded by transfer evaluations only (no
    wall-clock budget), so that the same seed gives the same library on any machine and worker count."""
    import math

    from .planner import Mode, PlannerSettings

    return PlannerSettings(mode=Mode.ANYTIME, time_budget=math.inf, max_evaluations=evaluations)


def random_initial_state(world: World, scen: Scenario, goal: FloatArray, rng: np.random.Generator,
                         moves: int | None = None, tries: int = 5000) -> tuple[FloatArray, FloatArray]:
    """A random collision-free initial state from which the goal is reachable, and the robot pose.

    Uniform random placements are often deadlocked (two objects each standing on the other's
    holding pose can never be lifted), so the state is drawn by a random walk from the goal
    state instead: `moves` (default 3 per object) random feasible transfers to random temporary
    configurations. Every transfer can be undone (carry the object back along the same path), so
    the goal is reachable from every state drawn.
    """
    n = world.n_objects
    moves = 3 * n if moves is None else moves
    state = np.array(goal, dtype=np.float64)
    robot = np.array(scen.robot_start, dtype=np.float64)
    done = 0
    for _ in range(tries):
        if done >= moves:
            break
        i = int(rng.integers(n))
        res = world.transfer(state, robot, i, world.random_temporary(i, rng))
        if res.status is TransferStatus.DONE:
            state, robot = res.state, res.robot
            done += 1
    if done < moves:
        raise LibraryError(f"could not draw an initial state for {'+'.join(world.ids)}: "
                           f"only {done} of {moves} random moves were feasible in {tries} tries")
    return state, robot


def build_one(world: World, scen: Scenario, goal: FloatArray, rng: np.random.Generator, max_steps: int) -> SeriesRecord:
    """One random initial state, one trial-and-error run, the series acquired from it."""
    return build_records(world, scen, goal, rng, max_steps)[0]


def build_records(world: World, scen: Scenario, goal: FloatArray, rng: np.random.Generator, max_steps: int,
                  source: str = "random", plan_world: World | None = None,
                  plan_evaluations: int = DEFAULT_PLAN_EVALUATIONS) -> list[SeriesRecord]:
    """One random initial state and its series: from the rearrangement planner's plan ("planned",
    on `plan_world`, which plans real path lengths), from one trial-and-error run ("random"), or
    both (planned first). A source that does not reach the goal gives a failed (empty) record."""
    initial, robot = random_initial_state(world, scen, goal, rng)
    n = world.n_objects
    out: list[SeriesRecord] = []
    if source in ("planned", "both"):
        from .planner import plan_rearrangement

        plan = plan_rearrangement(plan_world if plan_world is not None else world, initial, robot, goal,
                                  plan_settings(plan_evaluations))
        if plan.ok:
            series = acquire(plan.states(), goal)
            out.append(SeriesRecord(initial, series.states, series.allowed, series.task, len(plan), True, "planned"))
        else:
            out.append(SeriesRecord(initial, np.zeros((0, n, 3)), np.zeros((0, n), bool), np.zeros(0, np.int64),
                                    0, False, "planned"))
    if source in ("random", "both"):
        out.append(_random_record(world, initial, robot, goal, rng, max_steps))
    return out


def _random_record(world: World, initial: FloatArray, robot: FloatArray, goal: FloatArray, rng: np.random.Generator,
                   max_steps: int) -> SeriesRecord:
    res = random_search(world, initial, robot, goal, rng, max_steps=max_steps, record=True)
    n = world.n_objects
    if not res.reached or res.states is None:
        return SeriesRecord(initial, np.zeros((0, n, 3)), np.zeros((0, n), bool), np.zeros(0, np.int64),
                            res.steps, False)
    series = acquire(res.states, goal)
    return SeriesRecord(initial, series.states, series.allowed, series.task, res.steps, True)


@lru_cache(maxsize=2)
def _worker_world(scenario_json: str, planner: PlannerConfig) -> tuple[Scenario, World]:
    scen = scenario_from_mapping(json.loads(scenario_json), source="<library>")
    return scen, World.from_scenario(scen, planner)


def _build_chunk(args: tuple[Any, ...]) -> list[SeriesRecord]:
    """(scenario_json, planner, seed, set_index, ids, ks, max_steps[, source, plan_evaluations])."""
    scenario_json, planner, seed, set_index, ids, ks, max_steps = args[:7]
    source, plan_evaluations = (args[7], args[8]) if len(args) > 7 else ("random", DEFAULT_PLAN_EVALUATIONS)
    scen, full = _worker_world(scenario_json, planner)
    index = [scen.index(i) for i in ids]
    world = full.subset(index)
    # the planner measures path lengths: a World with paths (the build's own plans feasibility only)
    plan_world = _worker_world(scenario_json, PlannerConfig())[1].subset(index) if source != "random" else None
    goal = np.array([scen.objects[scen.index(i)].goal for i in ids])
    out = []
    for k in ks:
        rng = np.random.default_rng(np.random.SeedSequence([seed, set_index, k]))
        out.extend(build_records(world, scen, goal, rng, max_steps, source, plan_world, plan_evaluations))
    return out


def records_to_arrays(recs: Sequence[SeriesRecord]) -> dict[str, np.ndarray]:
    """A chunk's records as plain arrays (a shard file; no pickles)."""
    n = recs[0].initial.shape[0]
    return {"initial": np.stack([r.initial for r in recs]),
            "lengths": np.array([len(r.states) for r in recs], dtype=np.int64),
            "states": np.concatenate([r.states for r in recs]).reshape(-1, n, 3),
            "allowed": np.concatenate([r.allowed for r in recs]).reshape(-1, n),
            "task": np.concatenate([r.task for r in recs]).astype(np.int64),
            "steps": np.array([r.steps for r in recs], dtype=np.int64),
            "ok": np.array([r.ok for r in recs], dtype=bool),
            "source": np.array([SOURCE_CODES[r.source] for r in recs], dtype=np.int8)}


def records_from_arrays(a: dict[str, np.ndarray]) -> list[SeriesRecord]:
    """The inverse of records_to_arrays (the same dtypes, the same values)."""
    ends = np.cumsum(a["lengths"])
    starts = ends - a["lengths"]
    return [SeriesRecord(a["initial"][s].astype(np.float64), a["states"][b:e].astype(np.float64),
                         a["allowed"][b:e].astype(bool), a["task"][b:e].astype(np.int64), int(a["steps"][s]),
                         bool(a["ok"][s]), SOURCE_NAMES[int(a["source"][s])] if "source" in a else "random")
            for s, (b, e) in enumerate(zip(starts, ends, strict=True))]


@dataclass
class GoalSetSeries:
    """All series of one goal set, concatenated: series s owns rows offsets[s]:offsets[s+1]."""

    ids: tuple[str, ...]
    initial: FloatArray  # (S, n, 3)
    offsets: IntArray  # (S + 1,)
    states: FloatArray  # (total, n, 3)
    allowed: NDArray[np.bool_]  # (total, n)
    task: IntArray  # (total,)
    steps: IntArray  # (S,)
    ok: NDArray[np.bool_]  # (S,)
    rho: float = DEFAULT_RHO
    source: NDArray[np.int8] | None = None  # (S,) SOURCE_CODES per series; None: all random (older files)
    _tree: cKDTree | None = field(default=None, repr=False)
    _row_series: IntArray | None = field(default=None, repr=False)

    @property
    def n_series(self) -> int:
        return len(self.ok)

    def series(self, s: int) -> Series:
        """Series s as a core Series (its reduction from the stored allowed sets; no group detail)."""
        a, b = int(self.offsets[s]), int(self.offsets[s + 1])
        m = b - a
        return Series(states=self.states[a:b], times=np.arange(m, dtype=np.int64), group=np.zeros(m, np.int64),
                      index=np.arange(1, m + 1, dtype=np.int64), task=self.task[a:b], groups=(),
                      allowed=self.allowed[a:b])

    def embed(self, states: FloatArray) -> FloatArray:
        """(..., n, 3) configurations -> (..., 4n) points where Euclidean distance is the metric."""
        th = states[..., 2]
        feat = np.stack([states[..., 0], states[..., 1], self.rho * np.cos(th), self.rho * np.sin(th)], axis=-1)
        return feat.reshape(*states.shape[:-2], -1)

    def tree(self) -> cKDTree:
        if self._tree is None:
            self._tree = cKDTree(self.embed(self.states)) if len(self.states) else None
            self._row_series = np.repeat(np.arange(self.n_series), np.diff(self.offsets))
        if self._tree is None:
            raise LibraryError(f"goal set {set_key(self.ids)} has no series")
        return self._tree

    def nearest(self, state: FloatArray, k: int = 1) -> list[tuple[int, int, float]]:
        """(series, index within it, distance) of the k intermediate goals nearest to `state`, nearest first."""
        tree = self.tree()
        k = min(k, tree.n)
        dist, rows = tree.query(self.embed(state[None])[0], k=k)
        assert self._row_series is not None
        out = []
        for d, row in zip(np.atleast_1d(dist), np.atleast_1d(rows), strict=True):
            s = int(self._row_series[int(row)])
            out.append((s, int(row) - int(self.offsets[s]), float(d)))
        return out


@dataclass(frozen=True)
class Selection:
    """The choice for a recognized set: series, index of the nearest goal, and what remains."""

    goal_set: tuple[str, ...]
    series_id: int
    index: int
    distance: float
    remaining: FloatArray  # (M - index, n, 3): the selected goal, then the rest up to the goal state
    series: Series


@dataclass
class Library:
    """A loaded (or freshly built) library."""

    header: dict[str, Any]
    sets: dict[str, GoalSetSeries]

    def select(self, ids: Sequence[str], state: FloatArray) -> Selection:
        """Nearest intermediate goal among the series whose goal state is the recognized set `ids`
        (in any order; `state` rows follow `ids`)."""
        return self.candidates(ids, state, 1)[0]

    def candidates(self, ids: Sequence[str], state: FloatArray, k: int) -> list[Selection]:
        """The k nearest intermediate goals for the recognized set `ids`, nearest first."""
        order = self.header["objects"]
        unknown = [i for i in ids if i not in order]
        if unknown:
            raise LibraryError(f"unknown object ids {unknown} (library objects: {', '.join(order)})")
        canon = tuple(sorted(ids, key=order.index))
        key = set_key(canon)
        if key not in self.sets:
            raise LibraryError(f"no goal set {key} in the library (sets: {', '.join(self.sets)})")
        perm = [list(ids).index(i) for i in canon]
        canon_state = np.asarray(state, dtype=np.float64)[perm]
        gs = self.sets[key]
        out = []
        for s, m, d in gs.nearest(canon_state, k):
            series = gs.series(s)
            out.append(Selection(canon, s, m, d, series.states[m:], series))
        return out

    def add_series(self, ids: Sequence[str], record: SeriesRecord, source: str = "planned") -> int:
        """Append one series for goal set `ids` (a new set if the library has none for it); returns its
        series id. The executive grows its library this way with series it planned at run time."""
        order = self.header["objects"]
        canon = tuple(sorted(ids, key=order.index))
        if canon != tuple(ids):
            raise LibraryError(f"objects {list(ids)} are not in the library's order {order}")
        key = set_key(canon)
        n = len(canon)
        gs = self.sets.get(key)
        if gs is None:
            gs = GoalSetSeries(ids=canon, initial=np.zeros((0, n, 3)), offsets=np.zeros(1, np.int64),
                               states=np.zeros((0, n, 3)), allowed=np.zeros((0, n), bool), task=np.zeros(0, np.int64),
                               steps=np.zeros(0, np.int64), ok=np.zeros(0, bool),
                               rho=float(self.header.get("rho", DEFAULT_RHO)))
            self.sets[key] = gs
            self.header["sets"].append({"ids": list(canon), "series": 0, "failed": 0, "intermediate_goals": 0})
        info = self.header["sets"][list(self.sets).index(key)]
        m = len(record.states)
        gs.initial = np.concatenate([gs.initial, record.initial[None]])
        gs.offsets = np.append(gs.offsets, gs.offsets[-1] + m).astype(np.int64)
        gs.states = np.concatenate([gs.states, record.states])
        gs.allowed = np.concatenate([gs.allowed, record.allowed])
        gs.task = np.concatenate([gs.task, record.task.astype(np.int64)])
        gs.steps = np.append(gs.steps, record.steps).astype(np.int64)
        gs.ok = np.append(gs.ok, record.ok)
        gs._tree, gs._row_series = None, None
        info["series"] = gs.n_series
        info["intermediate_goals"] = int(len(gs.states))
        info[source] = int(info.get(source, 0)) + 1
        self.header["series"] = sum(int(i["series"]) for i in self.header["sets"])
        return gs.n_series - 1

    # --- storage --------------------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """The stored arrays, by name (what `data_sha256` covers)."""
        arrays: dict[str, np.ndarray] = {}
        for k, (key, gs) in enumerate(self.sets.items()):
            p = f"set{k}_"
            arrays[p + "initial"] = gs.initial
            arrays[p + "offsets"] = gs.offsets
            arrays[p + "states"] = gs.states
            arrays[p + "allowed"] = gs.allowed
            arrays[p + "task"] = gs.task.astype(np.int8)
            arrays[p + "steps"] = gs.steps
            arrays[p + "ok"] = gs.ok
            if gs.source is not None:
                arrays[p + "source"] = gs.source
            self.header["sets"][k]["key"] = key
        return arrays

    def save(self, path: Path | str) -> int:
        """Write one .npz (no pickles) with a JSON header; returns the file size in bytes."""
        path = Path(path)
        arrays = self.arrays()
        self.header["data_sha256"] = data_digest(arrays)
        arrays["header"] = np.frombuffer(json.dumps(self.header, sort_keys=True).encode("utf-8"), dtype=np.uint8)
        atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays))  # type: ignore[arg-type]
        return path.stat().st_size


def data_digest(arrays: dict[str, np.ndarray]) -> str:
    """sha256 over the arrays' names and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(arrays[name]).tobytes())
    return digest.hexdigest()


def load_library(path: Path | str, scen: Scenario | None = None) -> Library:
    """Load and verify a library file; with `scen`, it must have been built for that scenario."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise LibraryError(f"{where}: no such library file")
    try:
        raw = path.read_bytes()
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            if "header" not in npz.files:
                raise LibraryError(f"{where}: not a subgoal library (no header)")
            header = json.loads(npz["header"].tobytes().decode("utf-8"))
            if not isinstance(header, dict) or header.get("format") != "subgoal-library":
                raise LibraryError(f"{where}: not a subgoal library (header format)")
            if header.get("schema") != LIBRARY_SCHEMA:
                raise LibraryError(f"{where}: library schema {header.get('schema')!r}, this program reads "
                                   f"schema {LIBRARY_SCHEMA}; rebuild it with `subgoal-library build`")
            arrays = {name: npz[name] for name in npz.files if name != "header"}
    except LibraryError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, EOFError, UnicodeDecodeError) as exc:
        raise LibraryError(f"{where}: corrupt or truncated library file ({type(exc).__name__}: {exc})") from None
    if data_digest(arrays) != header.get("data_sha256"):
        raise LibraryError(f"{where}: corrupt library file (data checksum mismatch)")
    if scen is not None and (header.get("scenario") != scen.name or header.get("scenario_hash") != scen.content_hash()):
        raise LibraryError(f"{where}: built for scenario {header.get('scenario')!r} "
                           f"(hash {str(header.get('scenario_hash'))[:12]}), not {scen.name!r} "
                           f"(hash {scen.content_hash()[:12]}); rebuild it with `subgoal-library build`")
    sets: dict[str, GoalSetSeries] = {}
    try:
        for k, info in enumerate(header["sets"]):
            p = f"set{k}_"
            sets[info["key"]] = GoalSetSeries(
                ids=tuple(info["ids"]), initial=arrays[p + "initial"], offsets=arrays[p + "offsets"].astype(np.int64),
                states=arrays[p + "states"].astype(np.float64), allowed=arrays[p + "allowed"].astype(bool),
                task=arrays[p + "task"].astype(np.int64),
                steps=arrays[p + "steps"].astype(np.int64), ok=arrays[p + "ok"].astype(bool),
                rho=float(header.get("rho", DEFAULT_RHO)),
                source=arrays[p + "source"].astype(np.int8) if p + "source" in arrays else None)
    except (KeyError, TypeError, ValueError) as exc:
        raise LibraryError(f"{where}: inconsistent library file ({type(exc).__name__}: {exc})") from None
    return Library(header, sets)


def empty_library(scen: Scenario, note: str = "") -> Library:
    """A library for `scen` with no series yet: what planned series are added to (`add_series`)."""
    header: dict[str, Any] = {
        "format": "subgoal-library", "schema": LIBRARY_SCHEMA, "scenario": scen.name,
        "scenario_hash": scen.content_hash(), "objects": list(scen.object_ids), "seed": None,
        "initial_states": 0, "max_steps": 0, "rho": DEFAULT_RHO, "sets": [], "series": 0, "failed": 0,
        "built_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "note": note,
    }
    return Library(header, {})


def build_library(
    scen: Scenario,
    initial_states: int,
    seed: int,
    workers: int = 0,
    max_steps: int = 20_000,
    planner: PlannerConfig | None = None,
    progress: Callable[[int], None] | None = None,
    chunk: int = 25,
    cluster: ClusterConfig | None = None,
    shards: Path | None = None,
    resume: bool = False,
    series_source: str = "random",
    plan_evaluations: int = DEFAULT_PLAN_EVALUATIONS,
) -> Library:
    """Build every goal set's series; the result depends on seed only, not on where the chunks run

    `series_source`: "random" (the paper: one trial-and-error run per initial state), "planned" (the
    rearrangement planner's plan, anytime within `plan_evaluations` transfer evaluations) or "both"
    (two series per initial state). `progress` counts initial states.

    The rest:
    (`cluster`, default a local cluster of `workers` processes: core.distributed), how many workers
    there are or the order they finish in: series k of goal set s draws from SeedSequence([seed, s, k]).

    With `shards`, each finished chunk is written there at once; with `resume`, the chunks found
    there (of the same build) are taken instead of computed again.

    The series depend only on which transfers are feasible, not on their lengths, so the build
    plans feasibility only (`PlannerConfig(paths=False)`: the exact connectivity floods, no A*)."""
    planner = planner or PlannerConfig(paths=False)
    cluster = cluster or ClusterConfig(workers=workers)
    t0 = time.time()
    scenario_json = json.dumps(scen.to_dict(), sort_keys=True)
    sets = goal_sets(scen)
    tasks = []
    for si, ids in enumerate(sets):
        for a in range(0, initial_states, chunk):
            tasks.append((scenario_json, planner, seed, si, ids, list(range(a, min(initial_states, a + chunk))),
                          max_steps, series_source, plan_evaluations))
    chunks: dict[int, list[SeriesRecord]] = {}
    store = None
    if shards is not None:
        store = ShardStore.open(shards, {
            "format": "subgoal-library-shards", "schema": LIBRARY_SCHEMA, "scenario": scen.name,
            "scenario_hash": scen.content_hash(), "seed": seed, "initial_states": initial_states,
            "max_steps": max_steps, "chunk": chunk, "planner": repr(planner), "units": len(tasks),
            "series_source": series_source, "plan_evaluations": plan_evaluations}, resume)
        chunks = {i: records_from_arrays(a) for i, a in store.load(range(len(tasks))).items()}
        if progress:
            progress(sum(len(tasks[i][5]) for i in chunks))
    resumed = len(chunks)

    def done(index: int, recs: list[SeriesRecord]) -> None:
        if store is not None:
            store.write(index, records_to_arrays(recs))
        chunks[index] = recs
        if progress:
            progress(len(tasks[index][5]))

    run_units(_build_chunk, [(i, t) for i, t in enumerate(tasks) if i not in chunks], cluster, done, name="series")
    records: dict[int, list[SeriesRecord]] = {si: [] for si in range(len(sets))}
    for i, task in enumerate(tasks):
        records[task[3]].extend(chunks[i])
    out: dict[str, GoalSetSeries] = {}
    set_info = []
    for si, ids in enumerate(sets):
        recs = records[si]
        lengths = np.array([len(r.states) for r in recs], dtype=np.int64)
        n = len(ids)
        gs = GoalSetSeries(
            ids=ids,
            initial=np.stack([r.initial for r in recs]),
            offsets=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
            states=np.concatenate([r.states for r in recs]) if lengths.sum() else np.zeros((0, n, 3)),
            allowed=np.concatenate([r.allowed for r in recs]) if lengths.sum() else np.zeros((0, n), bool),
            task=np.concatenate([r.task for r in recs]) if lengths.sum() else np.zeros(0, np.int64),
            steps=np.array([r.steps for r in recs], dtype=np.int64),
            ok=np.array([r.ok for r in recs], dtype=bool),
            source=np.array([SOURCE_CODES[r.source] for r in recs], dtype=np.int8),
        )
        out[set_key(ids)] = gs
        by_source = {name: [r for r in recs if r.source == name] for name in SOURCE_CODES}
        set_info.append({"ids": list(ids), "series": gs.n_series, "failed": int((~gs.ok).sum()),
                         "intermediate_goals": int(lengths.sum()),
                         **{f"series_{name}": sum(r.ok for r in rs) for name, rs in by_source.items()},
                         **{f"failed_{name}": sum(not r.ok for r in rs) for name, rs in by_source.items()}})
    header: dict[str, Any] = {
        "format": "subgoal-library",
        "schema": LIBRARY_SCHEMA,
        "scenario": scen.name,
        "scenario_hash": scen.content_hash(),
        "objects": list(scen.object_ids),
        "seed": seed,
        "initial_states": initial_states,
        "max_steps": max_steps,
        "series_source": series_source,
        "plan_evaluations": plan_evaluations if series_source != "random" else None,
        "rho": DEFAULT_RHO,
        "sets": set_info,
        "series": sum(s["series"] for s in set_info),
        "failed": sum(s["failed"] for s in set_info),
        "build_time_s": round(time.time() - t0, 2),
        "chunks": len(tasks),
        "resumed_chunks": resumed,
        "built_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    lib = Library(header, out)
    lib.header["data_sha256"] = data_digest(lib.arrays())
    return lib


def run_from_library(
    world: World,
    lib: Library,
    state: FloatArray,
    robot: FloatArray,
    rng: np.random.Generator,
    planned: bool = True,
    max_steps: int = 20_000,
    candidates: int = 32,
) -> tuple[Selection, Any]:
    """Adaptation (Section IV): select the intermediate goal nearest to the current state among the
    series for the world's objects, reach it, then follow that series to the goal.

    planned=True (the executive's behaviour) takes, among the `candidates` nearest intermediate
    goals, the nearest one that a direct planned transition reaches (every differing object moved
    once), then carries objects straight to the farthest reachable goal of the series each time;
    planned=False is the paper's use: random search to the nearest goal with every task allowed,
    then random search between goals with completed tasks reduced.
    """
    from .execute import Execution, follow_series, follow_series_planned, plan_transition, plan_with_detour
    from .trial import SearchStatus

    if planned:
        cands = lib.candidates(world.ids, state, candidates)
        every = np.arange(world.n_objects)
        reachable = (c for c in cands
                     if plan_transition(world, state, robot, c.series.states[c.index], every, first=True) is not None)
        direct = next(reachable, None)
        if direct is not None:
            sel = direct
            return sel, follow_series_planned(world, state, robot, sel.series, rng, start=sel.index,
                                              max_steps=max_steps)
        # no goal nearby is reachable directly: one temporary move first, for the nearest few goals
        for sel in cands[:8]:
            moves = plan_with_detour(world, state, robot, sel.series.states[sel.index], rng)
            if moves is None:
                continue
            s, r, dist = state, robot, 0.0
            for i, conf in moves:
                res = world.transfer(s, r, i, conf)
                s, r, dist = res.state, res.robot, dist + res.distance
            rest = follow_series_planned(world, s, r, sel.series, rng, start=sel.index, max_steps=max_steps)
            return sel, Execution(rest.status, rest.state, rest.robot, dist + rest.distance,
                                  rest.steps + len(moves), rest.transfers + len(moves), rest.reached)
        sel = cands[0]
        return sel, follow_series_planned(world, state, robot, sel.series, rng, start=sel.index, max_steps=max_steps)
    sel = lib.select(world.ids, state)
    first = random_search(world, state, robot, sel.series.states[sel.index], rng, max_steps=max_steps)
    if not first.reached:
        return sel, Execution(SearchStatus.STEP_CAP, first.state, first.robot, first.distance, first.steps,
                              first.transfers, 0)
    rest = follow_series(world, first.state, first.robot, sel.series, rng, reduce=True, start=sel.index + 1,
                         max_steps=max_steps - first.steps)
    return sel, Execution(rest.status, rest.state, rest.robot, first.distance + rest.distance,
                          first.steps + rest.steps, first.transfers + rest.transfers, rest.reached + 1)


def fresh_initial_states(world: World, scen: Scenario, lib: Library | None, seed: int, count: int) -> list[
        tuple[FloatArray, FloatArray]]:
    """`count` random initial states (and robot poses) drawn like the library's but from another seed
    stream, none equal to an initial state stored in the library."""
    goal = np.array([scen.objects[scen.index(i)].goal for i in world.ids])
    stored = lib.sets[set_key(world.ids)].initial if lib is not None and set_key(world.ids) in lib.sets else None
    out: list[tuple[FloatArray, FloatArray]] = []
    k = 0
    while len(out) < count:
        rng = np.random.default_rng(np.random.SeedSequence([seed, 104729, k]))
        k += 1
        state, robot = random_initial_state(world, scen, goal, rng)
        if stored is not None and (np.abs(stored - state[None]).reshape(len(stored), -1).max(axis=1) < 1e-6).any():
            continue
        out.append((state, robot))
    return out
