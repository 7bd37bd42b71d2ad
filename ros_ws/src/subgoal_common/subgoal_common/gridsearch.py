"""Shortest paths on a layered grid (heading layers x rows x columns), compiled with numba.

A heap-based search cannot be vectorised with numpy, and a per-cell Python loop is far too
slow for thousands of path queries per second, so the two kernels here are compiled once
(and cached on disk) by numba. Moves: the 8 grid neighbours within a layer (cost = cell or
cell*sqrt(2), i.e. the robot's travel), and in-place rotation to the next/previous heading
layer (wrapping), allowed only where the swept footprint is free (`rot_free[k]` covers the
sweep from layer k to layer k+1) and costing `rot_cost` (a small tie-breaker, not distance).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

SQRT2 = math.sqrt(2.0)
# status codes of bounded_flood
FLOOD_DISCONNECTED = 0
FLOOD_REACHED = 1
FLOOD_BUDGET = 2

_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_DQ = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)


@nb.njit(cache=True, nogil=True)
def _heap_push(hp: NDArray[np.float64], hn: NDArray[np.int64], size: int, prio: float, node: int) -> int:
    i = size
    hp[i] = prio
    hn[i] = node
    while i > 0:
        parent = (i - 1) >> 1
        if hp[parent] <= hp[i]:
            break
        hp[parent], hp[i] = hp[i], hp[parent]
        hn[parent], hn[i] = hn[i], hn[parent]
        i = parent
    return size + 1


@nb.njit(cache=True, nogil=True)
def _heap_pop(hp: NDArray[np.float64], hn: NDArray[np.int64], size: int) -> int:
    size -= 1
    hp[0] = hp[size]
    hn[0] = hn[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and hp[left + 1] < hp[left]:
            child = left + 1
        if hp[i] <= hp[child]:
            break
        hp[child], hp[i] = hp[i], hp[child]
        hn[child], hn[i] = hn[i], hn[child]
        i = child
    return size


class SearchWorkspace:
    """Reusable per-grid search buffers: a stamp marks which entries belong to the current query,
    so no O(cells) initialisation is paid per query."""

    def __init__(self, n: int) -> None:
        self.g = np.empty(n, dtype=np.float64)
        self.parent = np.empty(n, dtype=np.int64)
        self.stamp = np.zeros(n, dtype=np.int64)  # == query id: g/parent valid; == -query id: closed
        self.query = 0

    def next_query(self) -> int:
        self.query += 1
        return self.query


@nb.njit(cache=True, nogil=True)
def astar(
    free: NDArray[np.bool_],
    rot_free: NDArray[np.bool_],
    start: NDArray[np.int64],
    goal: NDArray[np.int64],
    cell: float,
    rot_cost: float,
    g: NDArray[np.float64],
    parent: NDArray[np.int64],
    stamp: NDArray[np.int64],
    query: int,
    tie: float,
    max_expand: int,
) -> tuple[float, NDArray[np.int64]]:
    """A* from start (k, r, q) to goal (k, r, q); returns (cost, path (M, 3)) or (inf, empty).

    `g`, `parent`, `stamp` are workspace buffers (see SearchWorkspace) and `query` a fresh id.
    The heuristic (octile distance plus the rotation cost) is weighted by (1 + tie): ties between
    equal-cost grid paths are broken towards the goal, at a cost of at most a factor (1 + tie) over
    the shortest grid path. After `max_expand` expansions (if > 0) it stops and returns -1.
    """
    expanded = 0
    K, H, W = free.shape
    cap = 1024
    hp = np.empty(cap, dtype=np.float64)
    hn = np.empty(cap, dtype=np.int64)
    s = (start[0] * H + start[1]) * W + start[2]
    t = (goal[0] * H + goal[1]) * W + goal[2]
    gk, gr, gq = goal[0], goal[1], goal[2]
    g[s] = 0.0
    parent[s] = -1
    stamp[s] = query
    size = _heap_push(hp, hn, 0, 0.0, s)
    found = False
    while size > 0:
        node = hn[0]
        size = _heap_pop(hp, hn, size)
        if stamp[node] == -query:
            continue
        stamp[node] = -query
        if node == t:
            found = True
            break
        expanded += 1
        if max_expand > 0 and expanded > max_expand:
            return -1.0, np.empty((0, 3), dtype=np.int64)
        q = node % W
        r = (node // W) % H
        k = node // (W * H)
        base = g[node]
        # neighbours: 8 translations in the layer, then 2 rotations
        for m in range(10):
            if m < 8:
                nr = r + _DR[m]
                nq = q + _DQ[m]
                if nr < 0 or nr >= H or nq < 0 or nq >= W:
                    continue
                nk = k
                if not free[nk, nr, nq]:
                    continue
                step = cell * SQRT2 if _DR[m] != 0 and _DQ[m] != 0 else cell
            else:
                if K == 1:
                    break
                nr = r
                nq = q
                if m == 8:
                    if not rot_free[k, r, q]:
                        continue
                    nk = (k + 1) % K
                else:
                    km = (k - 1 + K) % K
                    if not rot_free[km, r, q]:
                        continue
                    nk = km
                step = rot_cost
            nb_node = (nk * H + nr) * W + nq
            st = stamp[nb_node]
            if st == -query:
                continue
            cand = base + step
            if st != query or cand < g[nb_node]:
                stamp[nb_node] = query
                g[nb_node] = cand
                parent[nb_node] = node
                dr = abs(nr - gr)
                dq = abs(nq - gq)
                dk = abs(nk - gk)
                if K - dk < dk:
                    dk = K - dk
                h = (cell * (max(dr, dq) + (SQRT2 - 1.0) * min(dr, dq)) + rot_cost * dk) * (1.0 + tie)
                if size >= cap:
                    cap *= 2
                    hp2 = np.empty(cap, dtype=np.float64)
                    hn2 = np.empty(cap, dtype=np.int64)
                    hp2[:size] = hp[:size]
                    hn2[:size] = hn[:size]
                    hp = hp2
                    hn = hn2
                size = _heap_push(hp, hn, size, cand + h, nb_node)
    if not found:
        return np.inf, np.empty((0, 3), dtype=np.int64)
    count = 0
    node = t
    while node != -1:
        count += 1
        node = parent[node]
    path = np.empty((count, 3), dtype=np.int64)
    node = t
    for i in range(count - 1, -1, -1):
        path[i, 0] = node // (W * H)
        path[i, 1] = (node // W) % H
        path[i, 2] = node % W
        node = parent[node]
    return g[t], path


@nb.njit(cache=True, nogil=True)
def bounded_flood(
    free: NDArray[np.bool_],
    rot_free: NDArray[np.bool_],
    source: NDArray[np.int64],
    target: NDArray[np.int64],
    budget: int,
) -> int:
    """Breadth-first flood from source: REACHED target, DISCONNECTED (exhausted), or BUDGET spent.

    Moves are symmetric, so flooding from the goal first proves cheaply that a goal in a small
    enclosed pocket is unreachable, before A* would exhaust the (large) start component.
    """
    K, H, W = free.shape
    n = K * H * W
    seen = np.zeros(n, dtype=np.bool_)
    queue = np.empty(min(n, budget + 16), dtype=np.int64)
    s = (source[0] * H + source[1]) * W + source[2]
    t = (target[0] * H + target[1]) * W + target[2]
    head = 0
    tail = 0
    queue[tail] = s
    tail += 1
    seen[s] = True
    while head < tail:
        node = queue[head]
        head += 1
        if node == t:
            return FLOOD_REACHED
        q = node % W
        r = (node // W) % H
        k = node // (W * H)
        for m in range(10):
            if m < 8:
                nr = r + _DR[m]
                nq = q + _DQ[m]
                if nr < 0 or nr >= H or nq < 0 or nq >= W:
                    continue
                nk = k
                if not free[nk, nr, nq]:
                    continue
            else:
                if K == 1:
                    break
                nr = r
                nq = q
                if m == 8:
                    if not rot_free[k, r, q]:
                        continue
                    nk = (k + 1) % K
                else:
                    km = (k - 1 + K) % K
                    if not rot_free[km, r, q]:
                        continue
                    nk = km
            nb_node = (nk * H + nr) * W + nq
            if seen[nb_node]:
                continue
            if tail >= budget:
                return FLOOD_BUDGET
            seen[nb_node] = True
            queue[tail] = nb_node
            tail += 1
    return FLOOD_DISCONNECTED


@nb.njit(cache=True, nogil=True)
def _point_covered(free: NDArray[np.bool_], k: int, x: float, y: float, cell: float, reach: float) -> bool:
    """Whether a free cell centre of layer k lies within `reach` of (x, y) (among the 4 nearest)."""
    H = free.shape[1]
    W = free.shape[2]
    q0 = int(math.floor(x / cell - 0.5))
    r0 = int(math.floor(y / cell - 0.5))
    for r in range(r0, r0 + 2):
        for q in range(q0, q0 + 2):
            if (0 <= r < H and 0 <= q < W and free[k, r, q]
                    and math.hypot((q + 0.5) * cell - x, (r + 0.5) * cell - y) <= reach):
                return True
    return False


@nb.njit(cache=True, nogil=True)
def _segment_clear(free: NDArray[np.bool_], k: int, x0: float, y0: float, x1: float, y1: float, cell: float,
                   reach: float) -> bool:
    """Whether every sample of the segment (at most cell/20 apart) is covered by a free cell centre."""
    length = math.hypot(x1 - x0, y1 - y0)
    n = int(math.ceil(length / (0.05 * cell))) + 1
    for s in range(n + 1):
        t = s / n
        if not _point_covered(free, k, x0 + t * (x1 - x0), y0 + t * (y1 - y0), cell, reach):
            return False
    return True


@nb.njit(cache=True, nogil=True)
def shortcut(free: NDArray[np.bool_], xy: NDArray[np.float64], layer: NDArray[np.int64], cell: float,
             reach: float) -> NDArray[np.int64]:
    """Indices of the points of a grid path kept by greedy line-of-sight shortcutting.

    Points i < j are joined directly when they and every point between lie in one heading layer
    and each sample of the segment lies within `reach` of a free cell centre (reach = clearance
    minus the sample spacing: the free centre's clearance then covers the whole segment).
    """
    m = len(xy)
    keep = np.empty(m, dtype=np.int64)
    count = 0
    i = 0
    keep[count] = 0
    count += 1
    while i < m - 1:
        j_max = i + 1
        while j_max + 1 < m and layer[j_max + 1] == layer[i] and layer[j_max] == layer[i]:
            j_max += 1
        j_best = i + 1
        for j in range(j_max, i + 1, -1):  # farthest first: in open space one check suffices
            if _segment_clear(free, layer[i], xy[i, 0], xy[i, 1], xy[j, 0], xy[j, 1], cell, reach):
                j_best = j
                break
        keep[count] = j_best
        count += 1
        i = j_best
    return keep[:count]


@nb.njit(cache=True, nogil=True)
def connected(
    free: NDArray[np.bool_],
    rot_free: NDArray[np.bool_],
    a: NDArray[np.int64],
    b: NDArray[np.int64],
) -> bool:
    """Whether configurations a and b are connected: two searches grown in lockstep, one node each
    in turn, so a goal in a small pocket is proven unreachable for about twice the pocket's size.

    Each search is a depth-first traversal that expands the neighbour nearest to the other
    search's start first (Chebyshev cells plus heading layers): in open space the two run nearly
    straight at each other and meet after a few times the distance, where breadth-first floods
    cover two discs. The answer is the same (either traversal visits its whole component before
    giving up); only the cost differs (issue 19: 9x less per call on the library build's calls).
    """
    K, H, W = free.shape
    n = K * H * W
    mark = np.zeros(n, dtype=np.int8)  # 1: reached from a, 2: from b (marked when pushed)
    stack_a = np.empty(n, dtype=np.int64)
    stack_b = np.empty(n, dtype=np.int64)
    sa = (a[0] * H + a[1]) * W + a[2]
    sb = (b[0] * H + b[1]) * W + b[2]
    if sa == sb:
        return True
    mark[sa] = 1
    mark[sb] = 2
    stack_a[0] = sa
    stack_b[0] = sb
    ta, tb = 1, 1
    cand = np.empty(10, dtype=np.int64)
    cost = np.empty(10, dtype=np.int64)
    while True:
        for side in range(2):
            if side == 0:
                ta -= 1
                node = stack_a[ta]
                me, other = 1, 2
                tk, tr, tq = b[0], b[1], b[2]
            else:
                tb -= 1
                node = stack_b[tb]
                me, other = 2, 1
                tk, tr, tq = a[0], a[1], a[2]
            q = node % W
            r = (node // W) % H
            k = node // (W * H)
            nc = 0
            for m in range(10):
                if m < 8:
                    nr = r + _DR[m]
                    nq = q + _DQ[m]
                    if nr < 0 or nr >= H or nq < 0 or nq >= W:
                        continue
                    nk = k
                    if not free[nk, nr, nq]:
                        continue
                else:
                    if K == 1:
                        break
                    nr = r
                    nq = q
                    if m == 8:
                        if not rot_free[k, r, q]:
                            continue
                        nk = (k + 1) % K
                    else:
                        km = (k - 1 + K) % K
                        if not rot_free[km, r, q]:
                            continue
                        nk = km
                nb_node = (nk * H + nr) * W + nq
                mk = mark[nb_node]
                if mk == other:
                    return True
                if mk == me:
                    continue
                mark[nb_node] = me
                dk = abs(nk - tk)
                if K - dk < dk:
                    dk = K - dk
                c = max(abs(nr - tr), abs(nq - tq)) + dk
                # insertion into cand, farthest first: the nearest is pushed last and popped next
                j = nc
                while j > 0 and cost[j - 1] < c:
                    cost[j] = cost[j - 1]
                    cand[j] = cand[j - 1]
                    j -= 1
                cost[j] = c
                cand[j] = nb_node
                nc += 1
            if side == 0:
                stack_a[ta : ta + nc] = cand[:nc]
                ta += nc
                if ta == 0:
                    return False
            else:
                stack_b[tb : tb + nc] = cand[:nc]
                tb += nc
                if tb == 0:
                    return False


@nb.njit(cache=True, nogil=True)
def stamp_runs(blocked: NDArray[np.bool_], runs: NDArray[np.int64], r0: int, q0: int) -> None:
    """blocked[l, k, r0 + r, q0 + a : q0 + b] = True for every run (l, k, r, a, b) of a template
    (cspace.template_runs), clipped to the grid: OR-ing the template in at (r0, q0)."""
    H = blocked.shape[2]
    W = blocked.shape[3]
    for i in range(runs.shape[0]):
        r = r0 + runs[i, 2]
        if r < 0 or r >= H:
            continue
        a = max(q0 + runs[i, 3], 0)
        b = min(q0 + runs[i, 4], W)
        l = runs[i, 0]
        k = runs[i, 1]
        for q in range(a, b):
            blocked[l, k, r, q] = True


@nb.njit(cache=True, nogil=True)
def inside_any_polygon(points: NDArray[np.float64], normals: NDArray[np.float64],
                       limits: NDArray[np.float64]) -> NDArray[np.bool_]:
    """(M,) whether point m satisfies normals[h, a] . p < limits[h, a] on every axis a for at least
    one h: membership in any of H convex polygons given by their half-planes (the separating-axis
    test of the C-space templates, with an early exit per point)."""
    n_pts = points.shape[0]
    n_h, n_a = limits.shape
    out = np.zeros(n_pts, dtype=np.bool_)
    for m in range(n_pts):
        px = points[m, 0]
        py = points[m, 1]
        for h in range(n_h):
            inside = True
            for a in range(n_a):
                if normals[h, a, 0] * px + normals[h, a, 1] * py >= limits[h, a]:
                    inside = False
                    break
            if inside:
                out[m] = True
                break
    return out
