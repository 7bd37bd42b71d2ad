"""Coverage bookkeeping: which free cells have been within sensing range of the robot's path."""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from subgoal_common.geometry import BoolArray
from subgoal_common.occupancy import MapGrid

from .visibility import SensorTemplate, build_template, visible_from

COVERED = 0
NOT_COVERED = 100
OCCUPIED = -1


class CoverageGrid:
    """Free cells sensed so far from the robot's path (line of sight through the static map).

    `target` are the cells the tour must sense (free cells the robot can see from somewhere it
    can reach); `fraction` is the covered share of them. Poses are marked at their cell, and a
    jump between two marked poses is filled in at half-cell steps, so a path sampled sparsely
    still covers what it passed.
    """

    def __init__(self, grid: MapGrid, sensing_radius: float, target: BoolArray | None = None,
                 template: SensorTemplate | None = None) -> None:
        self.grid = grid
        self.template = template or build_template(sensing_radius, grid.cell)
        self.covered = np.zeros(grid.shape, dtype=bool)
        self.target = np.asarray(grid.free if target is None else target & grid.free)
        self._last: tuple[float, float] | None = None
        self._last_cell: tuple[int, int] | None = None
        self.version = 0  # bumped whenever a cell becomes covered

    @property
    def n_target(self) -> int:
        return int(self.target.sum())

    @property
    def n_covered(self) -> int:
        return int((self.covered & self.target).sum())

    @property
    def fraction(self) -> float:
        n = self.n_target
        return 1.0 if n == 0 else self.n_covered / n

    @property
    def uncovered(self) -> BoolArray:
        return np.asarray(self.target & ~self.covered)

    def mark_cell(self, r: int, q: int) -> int:
        """Cover what is sensed from cell (r, q); returns the number of newly covered cells."""
        idx = visible_from(self.grid.occupied, r, q, self.template)
        flat = self.covered.reshape(-1)
        new = int((~flat[idx]).sum())
        if new:
            flat[idx] = True
            self.version += 1
        return new

    def mark(self, x: float, y: float) -> int:
        """Cover what is sensed from the map point (x, y) and along the straight hop from the
        previous marked point; returns the number of newly covered cells."""
        steps = [(x, y)]
        if self._last is not None:
            d = math.hypot(x - self._last[0], y - self._last[1])
            n = math.ceil(d / (0.5 * self.grid.cell))
            if 1 < n <= 200:  # a longer jump is a relocation, not a path
                steps = [(self._last[0] + (x - self._last[0]) * k / n, self._last[1] + (y - self._last[1]) * k / n)
                         for k in range(1, n + 1)]
        self._last = (x, y)
        new = 0
        for px, py in steps:
            c = self.grid.cell_of(px, py)
            if c is None or c == self._last_cell:
                continue
            self._last_cell = c
            new += self.mark_cell(*c)
        return new

    def as_occupancy(self) -> NDArray[np.int8]:
        """(ny, nx) int8: 0 covered, 100 free and not yet covered, -1 occupied."""
        out = np.full(self.grid.shape, NOT_COVERED, dtype=np.int8)
        out[self.covered] = COVERED
        out[self.grid.occupied] = OCCUPIED
        return out
