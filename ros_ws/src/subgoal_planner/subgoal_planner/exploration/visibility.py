"""Which cells a sensor at a cell centre sees: within a radius, on a straight line not crossing a wall.

The laser cannot see through walls, so a cell counts as sensed from a standing cell when its
centre is within the radius and the segment between the two centres crosses no occupied cell
(a segment grazing a cell corner within 2 % of a cell counts as crossing it). The cells a
segment crosses depend only on the offset between the two cells, so they are computed once per
radius (`SensorTemplate`) and every query is a few vectorised array lookups.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from subgoal_common.geometry import BoolArray

IntArray = NDArray[np.int64]

_GRAZE = 0.02  # cells: a segment this close to a cell corner is taken to cross both neighbours
_CHUNK_ELEMENTS = 2_000_000  # gathered elements per batch (bounds the memory of one query)


@dataclass(frozen=True)
class SensorTemplate:
    """Cell offsets within a radius of a cell centre and, per offset, the cells its segment crosses."""

    radius_cells: float
    offsets: IntArray  # (M, 2) (dr, dq)
    between: IntArray  # (M, L, 2) crossed cells, excluding both ends, padded with (0, 0) (the source)

    @property
    def reach(self) -> int:
        return int(np.abs(self.offsets).max()) if len(self.offsets) else 0


def build_template(radius: float, cell: float) -> SensorTemplate:
    """The template of a sensor of this radius (m) on cells of this size (m)."""
    if not (radius > 0 and cell > 0):
        raise ValueError(f"radius and cell must be positive, got {radius}, {cell}")
    R = radius / cell
    n = math.floor(R + 1e-9)
    rng = np.arange(-n, n + 1)
    dq, dr = np.meshgrid(rng, rng)
    keep = dq * dq + dr * dr <= R * R + 1e-9
    offsets = np.stack([dr[keep], dq[keep]], axis=1).astype(np.int64)
    M = len(offsets)
    # sample every segment (10 samples per cell of length), each sample shifted to the 4 diagonals
    ts = np.linspace(0.0, 1.0, max(2, math.ceil(R * 10)) + 1)
    shift = np.array([[a, b] for a in (-_GRAZE, _GRAZE) for b in (-_GRAZE, _GRAZE)])
    pts = ts[None, :, None, None] * offsets[:, None, None, :] + shift[None, None, :, :]  # (M, S, 4, 2)
    cells = np.floor(pts + 0.5).astype(np.int64).reshape(M, -1, 2)
    side = 2 * n + 1
    code = (cells[..., 0] + n) * side + (cells[..., 1] + n)  # (M, S * 4) in the window
    hit = np.zeros((M, side * side), dtype=bool)
    hit[np.repeat(np.arange(M), code.shape[1]), code.ravel()] = True
    hit[:, n * side + n] = False  # the source
    hit[np.arange(M), (offsets[:, 0] + n) * side + (offsets[:, 1] + n)] = False  # the target
    counts = hit.sum(axis=1)
    L = max(1, int(counts.max()))
    between = np.zeros((M, L, 2), dtype=np.int64)
    i, c = np.nonzero(hit)
    slot = np.arange(len(i)) - np.repeat(np.cumsum(counts) - counts, counts)
    between[i, slot, 0] = c // side - n
    between[i, slot, 1] = c % side - n
    return SensorTemplate(R, offsets, between)


def visibility(blocked: BoolArray, sources: IntArray, tmpl: SensorTemplate) -> sparse.csr_matrix:
    """(len(sources), ny * nx) boolean CSR matrix: row i holds the free cells (flat index r * nx + q)
    sensed from source cell sources[i] = (r, q). A source in an occupied cell senses nothing."""
    H, W = blocked.shape
    src = np.asarray(sources, dtype=np.int64).reshape(-1, 2)
    P = tmpl.reach + 1
    Wp = W + 2 * P
    padded = np.ones((H + 2 * P, Wp), dtype=bool)  # outside the grid is wall
    padded[P : P + H, P : P + W] = blocked
    flat = padded.ravel()
    s_flat = (src[:, 0] + P) * Wp + (src[:, 1] + P)
    t_delta = tmpl.offsets[:, 0] * Wp + tmpl.offsets[:, 1]
    b_delta = tmpl.between[:, :, 0] * Wp + tmpl.between[:, :, 1]
    M, L = b_delta.shape
    chunk = max(1, _CHUNK_ELEMENTS // max(1, M * L))
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    for a in range(0, len(src), chunk):
        s = s_flat[a : a + chunk]
        tgt = s[:, None] + t_delta[None, :]
        ok = ~flat[tgt]
        ok &= ~flat[s[:, None, None] + b_delta[None, :, :]].any(axis=2)
        ok &= ~flat[s][:, None]
        i, j = np.nonzero(ok)
        t = tgt[i, j]
        tr, tq = t // Wp - P, t % Wp - P
        rows.append(i + a)
        cols.append(tr * W + tq)
    r_all = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    c_all = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
    data = np.ones(len(r_all), dtype=bool)
    return sparse.csr_matrix((data, (r_all, c_all)), shape=(len(src), H * W), dtype=bool)


def visible_from(blocked: BoolArray, r: int, q: int, tmpl: SensorTemplate) -> IntArray:
    """Flat indices of the free cells sensed from cell (r, q)."""
    m = visibility(blocked, np.array([[r, q]]), tmpl)
    return np.asarray(m.indices, dtype=np.int64)
