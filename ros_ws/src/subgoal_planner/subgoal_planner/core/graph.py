"""The subgoal graph (the paper's future work 2): the intermediate goals of many series for one goal
set merged into one directed graph, used by shortest path.

Nodes are goal states (an (n, 3) configuration of the set's objects); states equal within 1e-6 m
/ rad are one node, so series that pass the same intermediate goal share it. An edge u -> v is one
planned transition (`execute.plan_transition`: every object that differs carried once straight to
its configuration in v, the cheapest order); its weight is the robot's travel for it, empty and
loaded, as `World.transfer` measures it. Candidate edges: each series' consecutive goals, skips of
up to `lookahead` goals along a series, and each node's `neighbours` nearest nodes of other series
(the library's selection metric), where at most `max_moves` objects differ.

A transition's travel depends on where the robot stands. A node keeps one robot pose: where the
first planned transition into it (along its series) left the robot (at a series' first goal: the
given robot pose, or, where no transition out is feasible from there, the holding pose of the
first object carried out of it); the weights of the edges out of it are measured from there.
Following a route re-plans every transition from the real pose.

Use: from the current state, planned transitions into the `entries` nodes nearest to it; the route
is the entry minimising transition + shortest path to the goal (scipy.sparse.csgraph.dijkstra on
the reversed graph, once per graph, from the goal node).
"""
from __future__ import annotations

import hashlib
import io
import itertools
import json
import os
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree
from subgoal_common.geometry import FloatArray, wrap_angle
from subgoal_common.world import TransferStatus, World, same_configs

from .execute import Execution, plan_transition, plan_with_detour
from .trial import SearchStatus, random_search

GRAPH_SCHEMA = 1
IntArray = NDArray[np.int64]


class GraphError(ValueError):
    """A graph file is missing, corrupt, of another version or another scenario; or a query is bad."""


@dataclass(frozen=True)
class Transition:
    """One planned transition: the objects in carrying order, robot travel, the robot pose after."""

    order: list[int]
    distance: float
    robot: FloatArray
    state: FloatArray


def planned_transition(world: World, state: FloatArray, robot: FloatArray, target: FloatArray,
                       first: bool = False) -> Transition | None:
    """The cheapest (with `first`: the first feasible) direct transition to `target`, measured."""
    every = np.arange(len(state))
    order = plan_transition(world, state, robot, target, every, first=first)
    if order is None:
        return None
    s, r, dist = state, robot, 0.0
    for i in order:
        res = world.transfer(s, r, i, target[i])
        if res.status is not TransferStatus.DONE:  # cannot happen: the order was planned on the same world
            return None
        s, r, dist = res.state, res.robot, dist + res.distance
    return Transition(order, dist, r, s)


def _key(state: FloatArray) -> bytes:
    s = np.array(state, dtype=np.float64)
    s[:, 2] = wrap_angle(s[:, 2])
    return np.round(s, 6).tobytes()


def _embed(states: FloatArray, rho: float) -> FloatArray:
    th = states[..., 2]
    feat = np.stack([states[..., 0], states[..., 1], rho * np.cos(th), rho * np.sin(th)], axis=-1)
    return feat.reshape(*states.shape[:-2], -1)


@dataclass
class SubgoalGraph:
    """One goal set's graph: nodes (V, n, 3) with robot poses (V, 3), edges src -> dst with weights."""

    ids: tuple[str, ...]
    nodes: FloatArray
    robots: FloatArray
    src: IntArray
    dst: IntArray
    weight: FloatArray
    goal: int = 0
    rho: float = 0.25
    _to_goal: tuple[FloatArray, IntArray] | None = field(default=None, repr=False)
    _tree: cKDTree | None = field(default=None, repr=False)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_edges(self) -> int:
        return len(self.src)

    def to_goal(self) -> tuple[FloatArray, IntArray]:
        """Shortest travel from every node to the goal node (inf: no path), and each node's successor
        on that path (-9999 for the goal and unreachable nodes)."""
        if self._to_goal is None:
            v = self.n_nodes
            # reversed edges: a shortest path tree from the goal gives distances *to* it. Parallel
            # edges keep the cheapest (csr_matrix would sum duplicates)
            best: dict[tuple[int, int], float] = {}
            for a, b, w in zip(self.src.tolist(), self.dst.tolist(), self.weight.tolist(), strict=True):
                if (b, a) not in best or w < best[(b, a)]:
                    best[(b, a)] = w
            rows = np.array([k[0] for k in best], dtype=np.int64)
            cols = np.array([k[1] for k in best], dtype=np.int64)
            # a zero-length edge would vanish from a sparse matrix: 1e-9 m keeps it
            data = np.maximum(np.array(list(best.values()), dtype=np.float64), 1e-9)
            rev = csr_matrix((data, (rows, cols)), shape=(v, v))
            dist, pred = dijkstra(rev, directed=True, indices=self.goal, return_predecessors=True)
            self._to_goal = (np.asarray(dist, dtype=np.float64), np.asarray(pred, dtype=np.int64))
        return self._to_goal

    def path_from(self, node: int) -> list[int]:
        """Nodes from `node` to the goal along the shortest path ([] when the goal is not reachable)."""
        dist, succ = self.to_goal()
        if not np.isfinite(dist[node]):
            return []
        out = [node]
        while out[-1] != self.goal:
            out.append(int(succ[out[-1]]))
        return out

    def nearest(self, state: FloatArray, k: int) -> list[int]:
        """The k nodes nearest to `state` (the library's metric) from which the goal is reachable."""
        dist, _ = self.to_goal()
        ok = np.nonzero(np.isfinite(dist))[0]
        if self._tree is None:
            self._tree = cKDTree(_embed(self.nodes[ok], self.rho))
        k = min(k, len(ok))
        _, rows = self._tree.query(_embed(np.asarray(state)[None], self.rho)[0], k=k)
        return [int(ok[int(r)]) for r in np.atleast_1d(rows)]


@dataclass(frozen=True)
class Route:
    """A route from the current state: the entry transition, then graph nodes to the goal."""

    entry: Transition | None  # None when the state is a node itself
    nodes: list[int]
    cost: float  # entry travel + graph shortest path (the graph's weights)


def build_graph(
    world: World,
    goal: FloatArray,
    series: Sequence[FloatArray],
    robot: FloatArray,
    ids: Sequence[str] | None = None,
    lookahead: int = 3,
    neighbours: int = 4,
    max_moves: int = 3,
    rho: float = 0.25,
    progress: Callable[[int], None] | None = None,
) -> SubgoalGraph:
    """Merge series (each (M, n, 3), ending at `goal`) into one graph; `robot` is where the robot is
    assumed to stand at each series' first goal."""
    goal = np.asarray(goal, dtype=np.float64)
    index: dict[bytes, int] = {_key(goal): 0}
    nodes: list[FloatArray] = [goal]
    robots: list[FloatArray | None] = [None]
    chains: list[list[int]] = []

    def node(state: FloatArray) -> int:
        k = _key(state)
        if k not in index:
            index[k] = len(nodes)
            nodes.append(np.array(state, dtype=np.float64))
            robots.append(None)
        return index[k]

    for states in series:
        if len(states) == 0 or not same_configs(states[-1], goal).all():
            continue
        chain: list[int] = []
        for s in states:
            v = node(s)
            if not chain or chain[-1] != v:
                chain.append(v)
        chains.append(chain)
    edges: dict[tuple[int, int], float] = {}
    assumed: set[int] = set()  # nodes whose robot pose is `robot`, assumed, not where a transition left it

    def plan(u: int, v: int, first: bool) -> None:
        if (u, v) in edges or u == v:
            return
        r = robots[u]
        assert r is not None
        t = planned_transition(world, nodes[u], r, nodes[v], first=first)
        if t is None and u in assumed:
            # the assumed pose may be inside an object of this state (a temporary placed over the
            # robot's start: bay8 and bay10 lost every edge of the planner's series so): stand where
            # the first object to carry is lifted instead
            for i in np.nonzero(~same_configs(nodes[u], nodes[v]))[0].tolist():
                stand = world.holding_pose(i, nodes[u][i])
                t = planned_transition(world, nodes[u], stand, nodes[v], first=first)
                if t is not None:
                    robots[u] = stand
                    assumed.discard(u)
                    break
        if t is None:
            return
        edges[(u, v)] = t.distance
        if robots[v] is None:
            robots[v] = t.robot

    # along each series first: this fixes the robot pose of each node where a series first reaches it
    for chain in chains:
        if robots[chain[0]] is None:
            robots[chain[0]] = np.asarray(robot, dtype=np.float64)
            assumed.add(chain[0])
        for a, b in itertools.pairwise(chain):
            if robots[a] is None:
                robots[a] = np.asarray(robot, dtype=np.float64)
                assumed.add(a)
            n_diff = int((~same_configs(nodes[a], nodes[b])).sum())
            plan(a, b, first=n_diff > max_moves)
        if progress:
            progress(1)
    assumed.clear()  # the poses are fixed now: the edges below are measured from them, never move them
    if robots[0] is None:
        robots[0] = np.asarray(robot, dtype=np.float64)
    rob = np.array([r if r is not None else robot for r in robots], dtype=np.float64)
    robots = list(rob)  # every node has its pose now: the edges below are measured from these
    arr = np.stack(nodes)

    def differ(u: int, v: int) -> int:
        return int((~same_configs(arr[u], arr[v])).sum())

    for chain in chains:  # skips along a series
        for a in range(len(chain)):
            for b in range(a + 2, min(len(chain), a + lookahead + 1)):
                if differ(chain[a], chain[b]) <= max_moves:
                    plan(chain[a], chain[b], first=False)
    if neighbours > 0 and len(arr) > 1:  # across series
        tree = cKDTree(_embed(arr, rho))
        _, near = tree.query(_embed(arr, rho), k=min(len(arr), neighbours + 1))
        for u in range(len(arr)):
            for v in np.atleast_1d(near[u]).tolist():
                if v != u and differ(u, int(v)) <= max_moves:
                    plan(u, int(v), first=False)
    src = np.array([e[0] for e in edges], dtype=np.int64)
    dst = np.array([e[1] for e in edges], dtype=np.int64)
    weight = np.array(list(edges.values()), dtype=np.float64)
    ids = tuple(ids) if ids is not None else tuple(world.ids)
    return SubgoalGraph(ids, arr, rob, src, dst, weight, 0, rho)


def route(graph: SubgoalGraph, world: World, state: FloatArray, robot: FloatArray, entries: int = 8,
          rng: np.random.Generator | None = None) -> Route | None:
    """The cheapest route to the goal: a planned transition into one of the `entries` nearest nodes
    (or none, when the state is a node), then the graph's shortest path. When no entry is reachable
    directly and `rng` is given, one temporary move first (`plan_with_detour`) into the nearest
    entries. None: no entry reachable."""
    dist, _ = graph.to_goal()
    here = [v for v in graph.nearest(state, 1) if same_configs(graph.nodes[v], state).all()]
    if here:
        return Route(None, graph.path_from(here[0]), float(dist[here[0]]))
    best: Route | None = None
    for v in graph.nearest(state, entries):
        t = planned_transition(world, state, robot, graph.nodes[v])
        if t is None:
            continue
        cost = t.distance + float(dist[v])
        if best is None or cost < best.cost:
            best = Route(t, graph.path_from(v), cost)
    if best is None and rng is not None:
        for v in graph.nearest(state, entries):
            moves = plan_with_detour(world, state, robot, graph.nodes[v], rng)
            if moves is None:
                continue
            s, r, d = state, robot, 0.0
            for i, conf in moves:
                res = world.transfer(s, r, i, conf)
                s, r, d = res.state, res.robot, d + res.distance
            return Route(Transition([i for i, _ in moves], d, r, s), graph.path_from(v), d + float(dist[v]))
    return best


def follow_graph(world: World, graph: SubgoalGraph, state: FloatArray, robot: FloatArray, rng: np.random.Generator,
                 entries: int = 8, max_steps: int = 20_000) -> Execution:
    """Reach the goal along the graph's cheapest route, re-planning each transition from the robot's
    real pose. Where a transition is not feasible from there (or no entry is reachable directly), a
    temporary move first (`plan_with_detour`), else the paper's random search (every task, escape)
    reaches the next node."""
    distance, steps, transfers, reached = 0.0, 0, 0, 0
    state = np.asarray(state, dtype=np.float64)
    robot = np.asarray(robot, dtype=np.float64)
    r = route(graph, world, state, robot, entries, rng)
    if r is None:
        near = graph.nearest(state, 1)
        if not near:
            return Execution(SearchStatus.STEP_CAP, state, robot, 0.0, 0, 0, 0)
        targets = graph.path_from(near[0])
    else:
        targets = r.nodes
    for v in targets:
        target = graph.nodes[v]
        if same_configs(state, target).all():
            reached += 1
            continue
        t = planned_transition(world, state, robot, target)
        if t is not None:
            state, robot = t.state, t.robot
            distance += t.distance
            steps += len(t.order)
            transfers += len(t.order)
            reached += 1
            continue
        moves = plan_with_detour(world, state, robot, target, rng)
        if moves is not None:
            for i, conf in moves:
                res = world.transfer(state, robot, i, conf)
                state, robot, distance = res.state, res.robot, distance + res.distance
            steps += len(moves)
            transfers += len(moves)
            reached += 1
            continue
        sr = random_search(world, state, robot, target, rng, max_steps=max_steps - steps, escape=True)
        distance += sr.distance
        steps += sr.steps
        transfers += sr.transfers
        state, robot = sr.state, sr.robot
        if not sr.reached:
            return Execution(SearchStatus.STEP_CAP, state, robot, distance, steps, transfers, reached)
        reached += 1
    return Execution(SearchStatus.REACHED, state, robot, distance, steps, transfers, reached)


# --- storage: one .npz, no pickles, a JSON header with a checksum of the arrays -------------------------
def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        h.update(name.encode())
        h.update(np.ascontiguousarray(arrays[name]).tobytes())
    return h.hexdigest()


def save_graphs(path: Path | str, graphs: dict[str, SubgoalGraph], header: dict[str, Any]) -> int:
    """Write the graphs of several goal sets (keyed 'A+B') to one .npz; returns its size in bytes."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    sets = []
    for k, (key, g) in enumerate(graphs.items()):
        p = f"g{k}_"
        arrays |= {p + "nodes": g.nodes, p + "robots": g.robots, p + "src": g.src, p + "dst": g.dst,
                   p + "weight": g.weight}
        sets.append({"key": key, "ids": list(g.ids), "goal": g.goal, "rho": g.rho, "nodes": g.n_nodes,
                     "edges": g.n_edges})
    head = {**header, "format": "subgoal-graph", "schema": GRAPH_SCHEMA, "sets": sets, "data_sha256": _digest(arrays)}
    arrays["header"] = np.frombuffer(json.dumps(head, sort_keys=True).encode("utf-8"), dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, path)
    return path.stat().st_size


def load_graphs(path: Path | str,
                scenario_hash: str | None = None) -> tuple[dict[str, Any], dict[str, SubgoalGraph]]:
    """Read and verify a graph file (allow_pickle=False, checksum); with `scenario_hash`, it must match."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise GraphError(f"{where}: no such graph file")
    try:
        with np.load(io.BytesIO(path.read_bytes()), allow_pickle=False) as npz:
            if "header" not in npz.files:
                raise GraphError(f"{where}: not a subgoal graph (no header)")
            header = json.loads(npz["header"].tobytes().decode("utf-8"))
            arrays = {n: npz[n] for n in npz.files if n != "header"}
    except GraphError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, EOFError, UnicodeDecodeError) as exc:
        raise GraphError(f"{where}: corrupt or truncated graph file ({type(exc).__name__}: {exc})") from None
    if not isinstance(header, dict) or header.get("format") != "subgoal-graph":
        raise GraphError(f"{where}: not a subgoal graph (header format)")
    if header.get("schema") != GRAPH_SCHEMA:
        raise GraphError(f"{where}: graph schema {header.get('schema')!r}, this program reads {GRAPH_SCHEMA}")
    if _digest(arrays) != header.get("data_sha256"):
        raise GraphError(f"{where}: corrupt graph file (data checksum mismatch)")
    if scenario_hash is not None and header.get("scenario_hash") != scenario_hash:
        raise GraphError(f"{where}: built for scenario {header.get('scenario')!r} with another content hash; "
                         "rebuild it with `subgoal-library graph`")
    graphs: dict[str, SubgoalGraph] = {}
    try:
        for k, info in enumerate(header["sets"]):
            p = f"g{k}_"
            graphs[info["key"]] = SubgoalGraph(
                tuple(info["ids"]), arrays[p + "nodes"].astype(np.float64), arrays[p + "robots"].astype(np.float64),
                arrays[p + "src"].astype(np.int64), arrays[p + "dst"].astype(np.int64),
                arrays[p + "weight"].astype(np.float64), int(info["goal"]), float(info["rho"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise GraphError(f"{where}: inconsistent graph file ({type(exc).__name__}: {exc})") from None
    for key, g in graphs.items():
        v = g.n_nodes
        if (g.nodes.ndim != 3 or g.nodes.shape[1:] != (len(g.ids), 3) or g.robots.shape != (v, 3)
                or not (g.src.shape == g.dst.shape == g.weight.shape) or not 0 <= g.goal < max(v, 1)
                or (g.n_edges and (min(g.src.min(), g.dst.min()) < 0 or max(g.src.max(), g.dst.max()) >= v))
                or not np.isfinite(g.weight).all() or (g.weight < 0).any()):
            raise GraphError(f"{where}: inconsistent graph file (goal set {key}: shapes, indices or weights)")
    return header, graphs


def graphs_from_library(lib: Any, scen: Any, max_series: int = 200, world: World | None = None,
                        progress: Callable[[int], None] | None = None, **kwargs: Any) -> dict[str, SubgoalGraph]:
    """The graph of every goal set of a library (`core.library.Library` of scenario `scen`), from the
    first `max_series` successful series of each; the robot assumed at the scenario's start pose at
    each series' first goal."""
    full = world if world is not None else World.from_scenario(scen)
    out: dict[str, SubgoalGraph] = {}
    for key, gs in lib.sets.items():
        sub = full.subset([scen.index(i) for i in gs.ids])
        goal = np.array([scen.objects[scen.index(i)].goal for i in gs.ids], dtype=np.float64)
        ok = np.nonzero(gs.ok)[0][:max_series]
        series = [gs.states[int(gs.offsets[s]) : int(gs.offsets[s + 1])] for s in ok]
        out[key] = build_graph(sub, goal, series, np.array(scen.robot_start, dtype=np.float64), gs.ids,
                               progress=progress, **kwargs)
    return out


GRAPH_EXTRA_RUNS = 2  # trial-and-error runs whose series join the trial's own in the `graph` condition


def graph_condition(world: World, start: FloatArray, robot: FloatArray, goal: FloatArray,
                    series: Sequence[FloatArray], rng: np.random.Generator, max_steps: int = 20_000,
                    extra_runs: int = GRAPH_EXTRA_RUNS) -> tuple[Execution, SubgoalGraph | None]:
    """The experiment's `graph` condition: the trial's series (e.g. its random run's, the planner's)
    and those of `extra_runs` more trial-and-error runs from the start, merged into one graph (the
    runs' own travel is not counted: the graph is built beforehand, as a library is), then followed
    from the start. No series at all: a failed execution and no graph."""
    merged = [np.asarray(s, dtype=np.float64) for s in series if len(s)]
    for _ in range(extra_runs):
        run = random_search(world, start, robot, goal, rng, max_steps=max_steps, record=True)
        if run.reached and run.states is not None:
            from .acquire import acquire

            merged.append(acquire(run.states, goal).states)
    if not merged:
        return Execution(SearchStatus.STEP_CAP, np.asarray(start), np.asarray(robot), 0.0, 0, 0, 0), None
    g = build_graph(world, goal, merged, robot, lookahead=2, neighbours=2)
    return follow_graph(world, g, start, robot, rng, max_steps=max_steps), g
