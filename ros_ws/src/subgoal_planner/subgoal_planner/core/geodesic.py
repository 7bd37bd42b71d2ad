"""Static geodesic distances of the empty robot (walls and static obstacles only): one Dijkstra field
per source point, kept and reused. The planner scores buffers with them (a straight line through a
wall is no estimate of a way round it). Distances are on the 8-connected grid of the disk's free
cells (`scipy.sparse.csgraph.dijkstra`), from the cell nearest to the source to the cell nearest to
the target; a target off the free cells gets the straight line.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from subgoal_common.geometry import FloatArray
from subgoal_common.world import World


class StaticFields:
    """Geodesic distance fields over the empty robot's static free space, one per source cell."""

    def __init__(self, world: World, max_fields: int = 4096) -> None:
        free = world.disk.masks(np.zeros((0, 3)), np.zeros((0, 2)))[0]
        free = np.asarray(free).reshape(free.shape[-2], free.shape[-1])
        self.ny, self.nx = free.shape
        self.cell = world.grid.cell
        self.free = free
        yy, xx = np.nonzero(free)
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        wts: list[np.ndarray] = []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            y2, x2 = yy + dy, xx + dx
            ok = (y2 < self.ny) & (x2 >= 0) & (x2 < self.nx)
            y1, x1, y2, x2 = yy[ok], xx[ok], y2[ok], x2[ok]
            both = free[y2, x2]
            if dy and dx:  # a diagonal step only where both side cells are free (no corner cutting)
                both &= free[y1, x2] & free[y2, x1]
            rows.append(y1[both] * self.nx + x1[both])
            cols.append(y2[both] * self.nx + x2[both])
            wts.append(np.full(int(both.sum()), self.cell * (math.sqrt(2.0) if dy and dx else 1.0)))
        r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
        n = self.ny * self.nx
        self.graph = csr_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))),
                                shape=(n, n))
        self.fields: dict[int, FloatArray] = {}
        self.max_fields = max_fields
        self.computed = 0

    def _cell(self, xy: FloatArray) -> int:
        q = min(max(int(math.floor(float(xy[0]) / self.cell)), 0), self.nx - 1)
        r = min(max(int(math.floor(float(xy[1]) / self.cell)), 0), self.ny - 1)
        if not self.free[r, q]:  # the nearest free cell within 3 cells
            best: tuple[float, int] | None = None
            for rr in range(max(r - 3, 0), min(r + 4, self.ny)):
                for qq in range(max(q - 3, 0), min(q + 4, self.nx)):
                    if self.free[rr, qq]:
                        d = (rr - r) ** 2 + (qq - q) ** 2
                        if best is None or d < best[0]:
                            best = (d, rr * self.nx + qq)
            if best is not None:
                return best[1]
        return r * self.nx + q

    def field(self, xy: FloatArray) -> FloatArray:
        """Distances (ny * nx) from the free cell nearest to xy (inf where not reachable)."""
        key = self._cell(xy)
        hit = self.fields.get(key)
        if hit is None:
            hit = np.asarray(dijkstra(self.graph, indices=key), dtype=np.float64)
            self.computed += 1
            if len(self.fields) >= self.max_fields:
                self.fields.pop(next(iter(self.fields)))
            self.fields[key] = hit
        return hit

    def dists(self, a: FloatArray, bs: FloatArray) -> FloatArray:
        """Geodesic distances from point a (2,) to points bs (M, 2); the straight line where the
        grid has none (a point off the free cells)."""
        bs = np.asarray(bs, dtype=np.float64).reshape(-1, 2)
        f = self.field(a)
        cells = np.array([self._cell(b) for b in bs], dtype=np.int64)
        d = f[cells] if len(cells) else np.zeros(0)
        straight = np.hypot(bs[:, 0] - float(a[0]), bs[:, 1] - float(a[1]))
        return np.asarray(np.where(np.isfinite(d), np.maximum(d, straight), straight))
