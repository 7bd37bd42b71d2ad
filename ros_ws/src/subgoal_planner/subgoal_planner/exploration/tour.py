"""Short tours through grid points: shortest-path distances on the disk C-space, nearest neighbour, 2-opt."""
from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.sparse.csgraph import dijkstra
from subgoal_common.geometry import BoolArray, FloatArray

IntArray = NDArray[np.int64]


def grid_graph(free: BoolArray, cell: float) -> sparse.csr_matrix:
    """Undirected graph over the cells (flat index r * nx + q): the planner's 8 moves between free
    cells, weighted cell or cell * sqrt(2)."""
    H, W = free.shape
    idx = np.arange(H * W).reshape(H, W)
    rows, cols, wts = [], [], []
    for dr, dq, w in ((0, 1, cell), (1, 0, cell), (1, 1, cell * math.sqrt(2)), (1, -1, cell * math.sqrt(2))):
        r0, r1 = 0, H - dr
        q0, q1 = max(0, -dq), W - max(0, dq)
        a = free[r0:r1, q0:q1] & free[r0 + dr : r1 + dr, q0 + dq : q1 + dq]
        ia = idx[r0:r1, q0:q1][a]
        ib = idx[r0 + dr : r1 + dr, q0 + dq : q1 + dq][a]
        rows += [ia, ib]
        cols += [ib, ia]
        wts += [np.full(len(ia), w), np.full(len(ia), w)]
    return sparse.csr_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(H * W, H * W))


def distance_matrix(free: BoolArray, cells: IntArray, cell: float) -> FloatArray:
    """(k, k) shortest grid-path lengths (m) between cells (k, 2) = (r, q) over `free`; inf if apart."""
    _H, W = free.shape
    flat = cells[:, 0] * W + cells[:, 1]
    dist = dijkstra(grid_graph(free, cell), directed=False, indices=flat)
    return np.asarray(dist[:, flat], dtype=np.float64)


def tour_length(order: Sequence[int], dist: FloatArray, closed: bool = True) -> float:
    """Length of visiting `order` (order[0] is the start), back to order[0] if closed."""
    seq = list(order) + ([order[0]] if closed and len(order) > 1 else [])
    return float(sum(dist[a, b] for a, b in itertools.pairwise(seq)))


def nearest_neighbour(dist: FloatArray, start: int = 0) -> list[int]:
    """Greedy order from `start`: always the nearest unvisited node (unreachable ones left out)."""
    n = len(dist)
    order = [start]
    left = set(range(n)) - {start}
    while left:
        cur = order[-1]
        nxt = min(left, key=lambda j: (dist[cur, j], j))
        if not math.isfinite(dist[cur, nxt]):
            break
        order.append(nxt)
        left.remove(nxt)
    return order


def two_opt(order: Sequence[int], dist: FloatArray, closed: bool = True, max_rounds: int = 100) -> list[int]:
    """2-opt improvement keeping order[0] first: reverse segments while that shortens the tour
    (closed: back to the start; open: ending anywhere)."""
    tour = list(order)
    n = len(tour)
    if n < 3:
        return tour
    for _ in range(max_rounds):
        improved = False
        for i in range(1, n - 1):
            a, b = tour[i - 1], tour[i]
            for j in range(i + 1, n):
                c = tour[j]
                if j + 1 < n or closed:
                    d = tour[(j + 1) % n]
                    delta = dist[a, c] + dist[b, d] - dist[a, b] - dist[c, d]
                else:  # open tour, segment to the end: only the edge into it changes
                    delta = dist[a, c] - dist[a, b]
                if delta < -1e-9:
                    tour[i : j + 1] = reversed(tour[i : j + 1])
                    improved = True
                    a, b = tour[i - 1], tour[i]
        if not improved:
            break
    return tour


def short_tour(dist: FloatArray, closed: bool = True) -> tuple[list[int], list[int]]:
    """(nearest-neighbour order, its 2-opt improvement) from node 0."""
    nn = nearest_neighbour(dist, 0)
    return nn, two_opt(nn, dist, closed)
