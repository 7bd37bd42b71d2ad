"""Moving a recognized object aside so that exploration can look behind it.

Where recognized objects hide part of the field (a corridor closed at one end, the object at its
mouth, the others behind it), exploration ends with cells that no reachable position senses, and
every carry into the hidden part ends blocked against what stands there unseen. The move that gains
knowledge is then to take the object that closes the way out of it: the one whose removal adds the
most free space the empty robot can reach, set down where it keeps that space open (and blocks
nothing else: `free_placement`). Its own goal is reached later by the normal selection, once the
objects behind it are recognized."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from subgoal_common.geometry import FloatArray, compose
from subgoal_common.world import OFF_GRID, World

from .beliefs import Beliefs
from .placement import free_placement

MIN_GAIN_CELLS = 4  # free cells an object's removal must open to the empty robot to be worth a move
KEEP_OPEN = 0.8  # share of the opened cells the set-down place must leave reachable
EIGHT = np.ones((3, 3), dtype=bool)  # the path planner's moves: the 8 neighbours


@dataclass(frozen=True)
class AsideMove:
    """Object `obj` (index in the planning order) to `target`, opening `gain` cells to the robot."""

    obj: int
    target: FloatArray
    gain: int


def reachable(world: World, state: FloatArray, start: FloatArray) -> np.ndarray:
    """The free cells (H, W) the empty robot reaches from `start` with the objects at `state`
    (objects placed off the grid are no obstacles)."""
    free = world.disk.masks(state, world.sizes)[0][0]
    c = world.grid.cell
    r, q = int(math.floor(start[1] / c)), int(math.floor(start[0] / c))
    labels, _ = ndimage.label(free, structure=EIGHT)
    best: tuple[float, int] | None = None
    for rr in range(max(r - 3, 0), min(r + 4, free.shape[0])):
        for qq in range(max(q - 3, 0), min(q + 4, free.shape[1])):
            if free[rr, qq]:
                d = ((qq + 0.5) * c - start[0]) ** 2 + ((rr + 0.5) * c - start[1]) ** 2
                if best is None or d < best[0]:
                    best = (d, int(labels[rr, qq]))
    if best is None:
        return np.zeros_like(free)
    return np.asarray(labels == best[1])


def opened_cells(world: World, state: FloatArray, robot: FloatArray, i: int) -> np.ndarray:
    """The cells the empty robot would reach with object i gone that it does not reach now."""
    now = reachable(world, state, robot)
    away = np.array(state, dtype=np.float64)
    away[i] = (OFF_GRID, OFF_GRID, 0.0)
    return np.asarray(reachable(world, away, robot) & ~now)


def aside_move(world: World, order: tuple[str, ...], beliefs: Beliefs, robot_radius: float, robot: FloatArray,
               rng: np.random.Generator, strips: FloatArray, reach: float, exclude: set[str],
               tries: int = 150) -> AsideMove | None:
    """The object (not in `exclude`) whose removal opens the most free space to the empty robot, and
    a free place for it that the robot can carry it to and that keeps most of that space reachable;
    the nearest such place of `tries` random ones. None when no object opens MIN_GAIN_CELLS or none
    has such a place."""
    state = np.array([beliefs.belief[j] for j in order])
    gains: list[tuple[int, int, np.ndarray]] = []
    now = reachable(world, state, robot)
    for i, oid in enumerate(order):
        if oid in exclude:
            continue
        if not (reachable(world, state, world.holding_pose(i, state[i])) & now).any():
            continue  # the robot cannot get to it now
        opened = opened_cells(world, state, robot, i)
        if int(opened.sum()) >= MIN_GAIN_CELLS:
            gains.append((int(opened.sum()), i, opened))
    for gain, i, opened in sorted(gains, key=lambda g: -g[0]):
        oid = order[i]
        hold = world.holding_pose(i, state[i])
        best: tuple[float, FloatArray] | None = None
        found = 0
        for _ in range(tries):
            conf = world.random_temporary(i, rng)
            if not free_placement(world, order, beliefs, robot_radius, oid, conf, hold, strips, reach):
                continue
            placed = state.copy()
            placed[i] = conf
            after = reachable(world, placed, compose(conf, beliefs.known[oid].holding))
            if int((after & opened).sum()) < KEEP_OPEN * gain:
                continue
            target_hold = compose(conf, beliefs.known[oid].holding)
            if not world.plan_carry(i, hold, target_hold, state, smooth=False).ok:
                continue
            d = math.hypot(float(conf[0] - state[i][0]), float(conf[1] - state[i][1]))
            if best is None or d < best[0]:
                best = (d, conf)
            found += 1
            if found >= 6:
                break
        if best is not None:
            return AsideMove(i, best[1], gain)
    return None

