"""The static map as the driver uses it: an occupancy grid whose outside is wall.

`/map` covers exactly the walled field (the simulator's walls lie just outside the grid), so
everything outside the grid counts as occupied, as in the planner's C-space. The grid may sit
anywhere in `map` (its `origin`); the planner works in grid coordinates (lower-left corner at
the origin, as `subgoal_common.cspace.GridSpec` expects), hence `to_grid`/`from_grid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class MapGrid:
    """Occupied cells (ny, nx), row = y, of square `cell` m; lower-left corner at `origin` in map."""

    occupied: BoolArray
    cell: float
    origin: tuple[float, float] = (0.0, 0.0)

    @property
    def ny(self) -> int:
        return int(self.occupied.shape[0])

    @property
    def nx(self) -> int:
        return int(self.occupied.shape[1])

    @property
    def width(self) -> float:
        return self.nx * self.cell

    @property
    def height(self) -> float:
        return self.ny * self.cell

    def to_grid(self, poses: FloatArray) -> FloatArray:
        """Map-frame poses (..., 3) to grid coordinates (translation only)."""
        out = np.array(poses, dtype=np.float64, copy=True)
        out[..., 0] -= self.origin[0]
        out[..., 1] -= self.origin[1]
        return out

    def from_grid(self, poses: FloatArray) -> FloatArray:
        """Grid coordinates (..., 3) back to map-frame poses."""
        out = np.array(poses, dtype=np.float64, copy=True)
        out[..., 0] += self.origin[0]
        out[..., 1] += self.origin[1]
        return out

    def inside(self, x: float, y: float) -> bool:
        """Whether a map-frame point lies on the grid."""
        gx, gy = x - self.origin[0], y - self.origin[1]
        return 0.0 <= gx <= self.width and 0.0 <= gy <= self.height

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(row, col) of the cell holding a map-frame point, or None outside the grid."""
        q = math.floor((x - self.origin[0]) / self.cell)
        r = math.floor((y - self.origin[1]) / self.cell)
        if 0 <= r < self.ny and 0 <= q < self.nx:
            return r, q
        return None

    def occupied_squares_near(self, x: float, y: float, reach: float) -> FloatArray:
        """Corners (K, 4, 2), map frame, of the occupied cells within `reach` of a point, plus the
        four half-planes outside the grid (as large boxes) that come within `reach`."""
        c = self.cell
        ox, oy = self.origin
        q0 = max(0, math.floor((x - ox - reach) / c))
        q1 = min(self.nx, math.ceil((x - ox + reach) / c))
        r0 = max(0, math.floor((y - oy - reach) / c))
        r1 = min(self.ny, math.ceil((y - oy + reach) / c))
        boxes: list[tuple[float, float, float, float]] = []
        if q0 < q1 and r0 < r1:
            rows, cols = np.nonzero(self.occupied[r0:r1, q0:q1])
            for r, q in zip(rows + r0, cols + q0, strict=True):
                boxes.append((ox + q * c, oy + r * c, ox + (q + 1) * c, oy + (r + 1) * c))
        big = reach + self.width + self.height + 1.0
        w, h = ox + self.width, oy + self.height
        if x - reach < ox:
            boxes.append((ox - big, oy - big, ox, h + big))
        if x + reach > w:
            boxes.append((w, oy - big, w + big, h + big))
        if y - reach < oy:
            boxes.append((ox - big, oy - big, w + big, oy))
        if y + reach > h:
            boxes.append((ox - big, h, w + big, h + big))
        if not boxes:
            return np.zeros((0, 4, 2))
        b = np.array(boxes, dtype=np.float64)
        return np.stack(
            [np.stack([b[:, 0], b[:, 1]], -1), np.stack([b[:, 2], b[:, 1]], -1),
             np.stack([b[:, 2], b[:, 3]], -1), np.stack([b[:, 0], b[:, 3]], -1)], axis=1)
