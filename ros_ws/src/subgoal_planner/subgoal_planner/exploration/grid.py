"""The static map as the exploration sees it: occupancy, cell size, origin, and the disk robot's C-space."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from subgoal_common.geometry import BoolArray
from subgoal_common.occupancy import MapGrid
from subgoal_common.world import World

IntArray = NDArray[np.int64]

# 8-connected components: the planner moves to all 8 neighbours
EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class KnownObject:
    """A recognized object: pose (x, y, theta) of its centre in map and its extents (along x, along y)."""

    object_id: str
    pose: tuple[float, float, float]
    size: tuple[float, float]


class DiskSpace:
    """Where the disk robot can stand (cell centres with the planner's clearance) and what it can reach.

    Uses the lead's planner (`core.world.World`) so that a pose called standable here is one the
    driver's planner accepts: a pose whose containing cell is free keeps at least
    clearance - cell * sqrt(2) / 2 > 0 from every obstacle.
    """

    def __init__(self, grid: MapGrid, robot_radius: float) -> None:
        if not (math.isfinite(robot_radius) and robot_radius > 0):
            raise ValueError(f"robot radius must be positive, got {robot_radius}")
        self.grid = grid
        self.robot_radius = robot_radius
        self.world = World(grid.spec(), grid.occupied, robot_radius, [], np.zeros((0, 2)), np.zeros((0, 3)))
        self.static_free = self.free_mask(())

    def free_mask(self, objects: Sequence[KnownObject]) -> BoolArray:
        """(ny, nx) cells where the robot's centre may be, among the static map and these objects."""
        if objects:
            poses = np.array([[o.pose[0] - self.grid.origin[0], o.pose[1] - self.grid.origin[1], o.pose[2]]
                              for o in objects], dtype=np.float64)
            sizes = np.array([o.size for o in objects], dtype=np.float64)
        else:
            poses, sizes = np.zeros((0, 3)), np.zeros((0, 2))
        free, _ = self.world.disk.masks(poses, sizes)
        return np.ascontiguousarray(free[0])

    def reachable(self, free: BoolArray, x: float, y: float, max_cells: int = 3) -> BoolArray:
        """The 8-connected component of `free` the robot at (x, y) is in, through the free cell
        nearest to it within max_cells (all False if there is none)."""
        seed = self.nearest_free(free, x, y, max_cells)
        out = np.zeros_like(free)
        if seed is None:
            return out
        labels, _ = ndimage.label(free, structure=EIGHT)
        return np.asarray(labels == labels[seed])

    def nearest_free(self, free: BoolArray, x: float, y: float, max_cells: int = 3) -> tuple[int, int] | None:
        """The free cell nearest to (x, y) within max_cells cells (the cell containing it first)."""
        g = self.grid
        c = g.cell_of(x, y)
        qf = (x - g.origin[0]) / g.cell - 0.5
        rf = (y - g.origin[1]) / g.cell - 0.5
        if c is not None and free[c]:
            return c
        r0, q0 = round(rf), round(qf)
        best: tuple[float, int, int] | None = None
        for r in range(r0 - max_cells, r0 + max_cells + 1):
            for q in range(q0 - max_cells, q0 + max_cells + 1):
                if 0 <= r < g.shape[0] and 0 <= q < g.shape[1] and free[r, q]:
                    d = math.hypot(r - rf, q - qf)
                    if best is None or d < best[0]:
                        best = (d, r, q)
        return None if best is None else (best[1], best[2])

    def standable(self, free: BoolArray, x: float, y: float) -> bool:
        """Whether the exact point (x, y) is collision free for the disk (its containing cell is free)."""
        c = self.grid.cell_of(x, y)
        return c is not None and bool(free[c])
