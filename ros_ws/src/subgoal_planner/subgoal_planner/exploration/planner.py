"""Grid points whose sensing circles cover the free field, in a short tour from the robot's start.

1. Standing positions: one cell per `candidate_spacing` block where the disk robot can stand
   (the lead planner's C-space), reachable from the start.
2. Target: the free cells sensed (line of sight, `sensing_radius - margin`) from some standing
   position; other free cells (behind walls, in slots) cannot be covered and are left out.
3. Points: a square lattice of spacing r * sqrt(2) (a tile's square fits in one sensing circle),
   each lattice point moved to the standing position in its tile that senses the most still
   uncovered target cells (none: dropped); then greedy set cover adds positions for what is
   left; then points whose cells are all sensed by the start or the others are pruned.
4. Order: nearest neighbour from the start, then 2-opt, on shortest grid-path distances of the
   disk robot (Dijkstra over the free cells, the planner's 8 moves); the legs are planned with
   `World.plan_empty` for their real length and the heading of arrival.
"""
from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from subgoal_common.geometry import BoolArray, FloatArray
from subgoal_common.occupancy import MapGrid

from .grid import DiskSpace, KnownObject
from .tour import distance_matrix, nearest_neighbour, tour_length, two_opt
from .visibility import SensorTemplate, build_template, visibility

IntArray = NDArray[np.int64]

LATTICE_TILE_SHARE = 0.98  # a lattice point moves as little as possible while sensing this share of its tile


class CoverMethod(Enum):
    """How cover points are chosen."""

    LATTICE = "lattice"  # square lattice, shifted/pruned, plus greedy points for the rest
    GREEDY = "greedy"  # greedy set cover only


@dataclass(frozen=True)
class TourPoint:
    """One stop of the tour: the pose to drive to (map frame) and the target cells it was chosen to sense."""

    pose: tuple[float, float, float]
    cell: tuple[int, int]
    cells: IntArray = field(repr=False)  # flat indices r * nx + q


@dataclass(frozen=True)
class ExplorationPlan:
    """The tour: points in driving order (the start itself is not one), lengths and bookkeeping."""

    start: tuple[float, float, float]
    points: tuple[TourPoint, ...]
    target: BoolArray = field(repr=False)  # cells the tour must sense
    closed: bool  # the tour returns to the start
    n_free: int  # free cells of the static map
    grid_length_nn: float  # m, grid-path length of the nearest-neighbour order
    grid_length: float  # m, grid-path length after 2-opt
    length: float  # m, length of the planned (smoothed) legs, the return included when closed
    legs: tuple[FloatArray, ...] = field(repr=False)  # planned poses (M, 3) per leg, map frame
    seconds: float = 0.0  # planning wall time

    @property
    def n_target(self) -> int:
        return int(self.target.sum())

    def waypoints(self) -> FloatArray:
        """(n + 1 [+ 1], 3): start, the points, and the start again when closed."""
        poses = [self.start, *[p.pose for p in self.points]]
        if self.closed:
            poses.append(self.start)
        return np.array(poses, dtype=np.float64)


class ExplorationPlanner:
    """Everything that depends only on the static map, computed once; `plan` per tour."""

    def __init__(self, grid: MapGrid, robot_radius: float, sensing_radius: float, margin: float = 0.05,
                 candidate_spacing: float = 0.1) -> None:
        if not 0 <= margin < sensing_radius:
            raise ValueError(f"margin {margin} must be in [0, sensing radius {sensing_radius})")
        self.grid = grid
        self.space = DiskSpace(grid, robot_radius)
        self.sensing_radius = sensing_radius
        self.plan_radius = sensing_radius - margin
        self.template: SensorTemplate = build_template(self.plan_radius, grid.cell)
        self.candidates = _block_representatives(self.space.static_free, max(1, round(candidate_spacing / grid.cell)))
        V = visibility(grid.occupied, self.candidates, self.template)
        self.vis: sparse.csr_matrix = V
        self._vis_f: sparse.csr_matrix = V.astype(np.float32)

    # ------------------------------------------------------------------ queries
    def free_mask(self, objects: Sequence[KnownObject] = ()) -> BoolArray:
        return self.space.free_mask(objects)

    def coverable(self, start: Sequence[float], objects: Sequence[KnownObject] = ()) -> BoolArray:
        """Free cells sensed from some standing position reachable from `start`."""
        free = self.free_mask(objects)
        usable = self._usable(free, start)
        return self._union(usable)

    def relocate(self, point: TourPoint, robot: Sequence[float], objects: Sequence[KnownObject],
                 wanted: BoolArray, max_shift: float = 0.75) -> TourPoint | None:
        """`point` if the robot can still stand there (among `objects`) and get there from `robot`;
        else the standing position within max_shift of it that senses most of its `wanted` cells
        (flat mask), with only those cells; None if no position senses any."""
        free = self.free_mask(objects)
        g = self.grid
        # a robot pressed against an object (its pose is not free) still gets out through the free
        # cell nearest to it; with none within 0.4 m, standing room is all that is asked
        reach = self.space.reachable(free, float(robot[0]), float(robot[1]), max(3, math.ceil(0.4 / g.cell)))
        if not reach.any():
            reach = free
        here = g.cell_of(point.pose[0], point.pose[1])
        if here is not None and reach[here]:
            return point
        usable = np.flatnonzero(reach[self.candidates[:, 0], self.candidates[:, 1]])
        pos = g.centre(self.candidates[usable, 0], self.candidates[usable, 1]).reshape(-1, 2)
        d = np.hypot(pos[:, 0] - point.pose[0], pos[:, 1] - point.pose[1])
        near = np.flatnonzero(d <= max_shift)
        if not len(near):
            return None
        mine = np.zeros(g.shape[0] * g.shape[1], dtype=np.float32)
        mine[point.cells[wanted[point.cells]]] = 1.0
        gains = self._vis_f[usable[near]] @ mine
        if gains.max() <= 0:
            return None
        best = near[np.lexsort((d[near], -gains))[0]]
        j = int(usable[best])
        row = _row(self.vis, j)
        cells = np.intersect1d(row, point.cells[wanted[point.cells]])
        x, y = pos[best]
        return TourPoint((float(x), float(y), point.pose[2]), (int(self.candidates[j, 0]), int(self.candidates[j, 1])),
                         cells)

    def plan(self, start: Sequence[float], *, objects: Sequence[KnownObject] = (), target: BoolArray | None = None,
             covered: BoolArray | None = None, closed: bool = True,
             method: CoverMethod = CoverMethod.LATTICE, plan_legs: bool = True,
             prune_along_path: bool = False) -> ExplorationPlan:
        """A tour from `start` (x, y, theta, map frame) sensing every cell of `target` (default: all
        coverable cells) not already in `covered`; standing positions avoid the known objects.

        With `prune_along_path`, points are also dropped while the planned legs of the others
        sense every target cell (shorter, but it relies on the driver following those legs)."""
        t0 = time.perf_counter()
        start3 = (float(start[0]), float(start[1]), float(start[2]) if len(start) > 2 else 0.0)
        free = self.free_mask(objects)
        usable = self._usable(free, start3)
        coverable = self._union(usable)
        tgt = coverable if target is None else np.asarray(target & coverable)
        uncovered = tgt.copy()
        start_cell = self.space.nearest_free(free, start3[0], start3[1])
        if start_cell is not None:
            uncovered.reshape(-1)[visibility(self.grid.occupied, np.array([start_cell]),
                                             self.template).indices] = False
        if covered is not None:
            uncovered &= ~covered
        chosen = self._select(usable, uncovered, method)
        rows = self.candidates[chosen]
        if start_cell is None or not len(chosen):
            return ExplorationPlan(start3, (), tgt, closed, int(self.grid.free.sum()), 0.0, 0.0, 0.0, (),
                                   time.perf_counter() - t0)
        cells = np.vstack([np.array([start_cell]), rows])
        reach = self.space.reachable(free, start3[0], start3[1])
        dist = distance_matrix(reach, cells, self.grid.cell)
        nn = nearest_neighbour(dist, 0)
        order = two_opt(nn, dist, closed)
        len_nn, len_2opt = tour_length(nn, dist, closed), tour_length(order, dist, closed)
        point_ids = [chosen[k - 1] for k in order[1:]]
        # the robot senses all along its legs: drop points whose cells other legs sense anyway
        legs = _Legs(self, start3, plan_legs)
        pre = (~uncovered & tgt).reshape(-1)
        if prune_along_path:
            point_ids = legs.prune(point_ids, tgt.reshape(-1), pre, closed)
        poses, headings, length = legs.assemble(point_ids, closed)
        flat_target = tgt.reshape(-1)
        points = tuple(
            TourPoint((float(xy[0]), float(xy[1]), h), (int(self.candidates[j, 0]), int(self.candidates[j, 1])),
                      _row(self.vis, j)[flat_target[_row(self.vis, j)]])
            for j, xy, h in zip(point_ids, self.grid.centre(self.candidates[point_ids, 0],
                                                            self.candidates[point_ids, 1]).reshape(-1, 2),
                                headings, strict=True)
        )
        return ExplorationPlan(start3, points, tgt, closed, int(self.grid.free.sum()), len_nn, len_2opt, length,
                               poses, time.perf_counter() - t0)

    # ------------------------------------------------------------------ internals
    def _usable(self, free: BoolArray, start: Sequence[float]) -> IntArray:
        """Indices of the candidate positions free now and reachable from start."""
        reach = self.space.reachable(free, float(start[0]), float(start[1]))
        ok = reach[self.candidates[:, 0], self.candidates[:, 1]]
        return np.flatnonzero(ok)

    def _union(self, rows: IntArray) -> BoolArray:
        out = np.zeros(self.grid.shape, dtype=bool)
        if len(rows):
            out.reshape(-1)[np.unique(self.vis[rows].indices)] = True
        return out

    def _select(self, usable: IntArray, uncovered: BoolArray, method: CoverMethod) -> list[int]:
        """Candidate indices covering `uncovered` (lattice/greedy, then pruned)."""
        left = uncovered.reshape(-1).astype(np.float32)
        if not left.any() or not len(usable):
            return []
        Vu = self._vis_f[usable]
        chosen: list[int] = []

        def take(k: int) -> None:
            chosen.append(int(usable[k]))
            left[_row(self.vis, int(usable[k]))] = 0.0

        if method is CoverMethod.LATTICE:
            s = self.plan_radius * math.sqrt(2.0)
            g = self.grid
            nxl, nyl = max(1, math.ceil(g.width / s - 1e-9)), max(1, math.ceil(g.height / s - 1e-9))
            sx, sy = g.width / nxl, g.height / nyl
            pos = g.centre(self.candidates[usable, 0], self.candidates[usable, 1]) - np.asarray(g.origin)
            cy, cx = np.indices(g.shape)
            cell_x = ((cx + 0.5) * g.cell).reshape(-1)
            cell_y = ((cy + 0.5) * g.cell).reshape(-1)
            for j in range(nyl):
                cols = range(nxl) if j % 2 == 0 else range(nxl - 1, -1, -1)  # boustrophedon
                for i in cols:
                    lx, ly = (i + 0.5) * sx, (j + 0.5) * sy
                    near = np.flatnonzero((np.abs(pos[:, 0] - lx) <= 0.5 * sx) & (np.abs(pos[:, 1] - ly) <= 0.5 * sy))
                    if not len(near):
                        continue
                    tile = left * ((np.abs(cell_x - lx) <= 0.5 * sx) & (np.abs(cell_y - ly) <= 0.5 * sy))
                    gains = Vu[near] @ tile
                    if gains.max() <= 0:
                        continue
                    # the position nearest the lattice point among those sensing (nearly) all of
                    # the tile that any position in it senses
                    d = np.hypot(pos[near, 0] - lx, pos[near, 1] - ly)
                    good = gains >= LATTICE_TILE_SHARE * gains.max()
                    take(int(near[good][np.argmin(d[good])]))
        while True:
            gains = Vu @ left
            k = int(np.argmax(gains))
            if gains[k] <= 0:
                break
            take(k)
        return self._prune(chosen, uncovered)

    def _prune(self, chosen: list[int], uncovered: BoolArray) -> list[int]:
        """Drop points all of whose uncovered cells other points sense too (least useful first)."""
        need = uncovered.reshape(-1)
        keep = list(chosen)
        counts = np.zeros(need.shape, dtype=np.int64)
        for j in keep:
            counts[_row(self.vis, j)] += 1
        changed = True
        while changed:
            changed = False
            uniq = [(int(((counts[_row(self.vis, j)] == 1) & need[_row(self.vis, j)]).sum()), n, j)
                    for n, j in enumerate(keep)]
            for u, _, j in sorted(uniq):
                if u == 0:
                    keep.remove(j)
                    counts[_row(self.vis, j)] -= 1
                    changed = True
                    break
        return keep

    def _sensed_along(self, poses: FloatArray) -> IntArray:
        """Flat indices of the cells sensed (plan radius) from a polyline sampled every half cell."""
        pts = [poses[0, :2]]
        for a, b in zip(poses[:-1, :2], poses[1:, :2], strict=True):
            n = max(1, math.ceil(float(np.hypot(*(b - a))) / (0.5 * self.grid.cell)))
            pts.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
        g = self.grid
        xy = np.asarray(pts) - np.asarray(g.origin)
        cells = np.unique(np.floor(xy[:, ::-1] / g.cell).astype(np.int64), axis=0)
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < g.shape[0]) & (cells[:, 1] >= 0) & (cells[:, 1] < g.shape[1])
        return np.asarray(visibility(g.occupied, cells[inside], self.template).indices, dtype=np.int64)


class _Legs:
    """Planned legs between tour stops (cached) and the cells sensed along each."""

    START = -1

    def __init__(self, planner: ExplorationPlanner, start: tuple[float, float, float], plan_legs: bool) -> None:
        self.p = planner
        self.start = np.array(start, dtype=np.float64)
        self.plan_legs = plan_legs
        self._cache: dict[tuple[int, int], tuple[FloatArray, IntArray]] = {}

    def _xy(self, node: int) -> FloatArray:
        if node == self.START:
            return self.start
        xy = self.p.grid.centre(self.p.candidates[node, 0], self.p.candidates[node, 1])
        return np.array([xy[0], xy[1], 0.0])

    def leg(self, a: int, b: int) -> tuple[FloatArray, IntArray]:
        """(poses (M, 3) map frame, sensed flat cells) of the leg from node a to node b."""
        key = (a, b)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        pa, pb = self._xy(a), self._xy(b)
        poses = np.array([pa, pb])
        if self.plan_legs:
            origin = np.array([*self.p.grid.origin, 0.0])
            plan = self.p.space.world.plan_empty(pa - origin, pb - origin, np.zeros((0, 3)))
            if plan.ok and len(plan.poses) >= 2:
                poses = plan.poses + origin
        hit = (poses, self.p._sensed_along(poses))
        self._cache[key] = hit
        return hit

    def _seq(self, points: list[int], closed: bool) -> list[int]:
        return [self.START, *points, *([self.START] if closed else [])]

    def prune(self, points: list[int], target: BoolArray, pre: BoolArray, closed: bool) -> list[int]:
        """Remove points, one at a time, while the legs of the rest still sense every target cell
        (each removal shortens the tour by the triangle inequality of shortest paths)."""
        seq = self._seq(points, closed)
        n_cells = target.shape[0]
        counts = np.zeros(n_cells, dtype=np.int64)
        for a, b in itertools.pairwise(seq):
            counts[self.leg(a, b)[1]] += 1
        need = target & ~pre
        changed = True
        while changed:
            changed = False
            for k in range(1, len(seq) - (1 if closed else 0)):
                trial = counts.copy()
                trial[self.leg(seq[k - 1], seq[k])[1]] -= 1
                if k + 1 < len(seq):
                    trial[self.leg(seq[k], seq[k + 1])[1]] -= 1
                    trial[self.leg(seq[k - 1], seq[k + 1])[1]] += 1
                if (trial[need] > 0).all():
                    counts = trial
                    del seq[k]
                    changed = True
                    break
        return [j for j in seq if j != self.START]

    def assemble(self, points: list[int], closed: bool) -> tuple[tuple[FloatArray, ...], list[float], float]:
        """Legs (poses, map frame, arrival heading written into each point), headings, total length."""
        seq = self._seq(points, closed)
        legs: list[FloatArray] = []
        headings: list[float] = []
        total = 0.0
        for n, (a, b) in enumerate(itertools.pairwise(seq)):
            poses = self.leg(a, b)[0].copy()
            if n > 0:
                poses[0, 2] = headings[-1]
            if n < len(points):
                seg = poses[-1, :2] - poses[-2, :2]
                prev = poses[0, 2]
                heading = math.atan2(seg[1], seg[0]) if np.hypot(*seg) > 1e-9 else float(prev)
                poses[-1, 2] = heading
                headings.append(heading)
            total += float(np.sqrt((np.diff(poses[:, :2], axis=0) ** 2).sum(axis=1)).sum())
            legs.append(poses)
        return tuple(legs), headings, total


def _row(m: sparse.csr_matrix, i: int) -> IntArray:
    return np.asarray(m.indices[m.indptr[i] : m.indptr[i + 1]], dtype=np.int64)


def _block_representatives(free: BoolArray, block: int) -> IntArray:
    """(m, 2) one free cell per block x block tile: the one nearest the tile's centre."""
    _H, W = free.shape
    rr, qq = np.nonzero(free)
    if block <= 1:
        return np.stack([rr, qq], axis=1).astype(np.int64)
    br, bq = rr // block, qq // block
    centre = (block - 1) / 2.0
    d = (rr - br * block - centre) ** 2 + (qq - bq * block - centre) ** 2
    key = br * (W // block + 1) + bq
    order = np.lexsort((d, key))
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    pick = order[first]
    return np.stack([rr[pick], qq[pick]], axis=1).astype(np.int64)
