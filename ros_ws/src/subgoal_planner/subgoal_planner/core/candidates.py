"""The candidate set of the planner (stated in `planner`'s docstring): per object its start, its goal
and lattice temporaries; the rectangle overlap tests; the subsets of the first anytime passes and the
static loaded distances of the heuristic."""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from subgoal_common.geometry import FloatArray, rect_corners, wrap_angle
from subgoal_common.world import World, same_config


@dataclass(frozen=True)
class CandidateSet:
    """Per object its configurations: index 0 = start, `goal_index[i]` = goal, then temporaries."""

    poses: tuple[FloatArray, ...]  # per object (K_i, 3)
    holds: tuple[FloatArray, ...]  # per object (K_i, 2) holding-pose positions
    goal_index: tuple[int, ...]

    @property
    def temporaries(self) -> float:
        """Mean number of temporary configurations per object."""
        return float(np.mean([len(p) - 2 + (g == 0) for p, g in zip(self.poses, self.goal_index, strict=True)]))


def lattice_temporaries(world: World, i: int, spacing: float, avoid: FloatArray | None = None,
                        avoid_sizes: FloatArray | None = None,
                        memo: dict[tuple[float, ...], bool] | None = None) -> FloatArray:
    """Temporary configurations (K, 3) of object i: lattice points `spacing` apart (snapped to cell
    centres) x 4 headings where the object lies clear of static obstacles and can be lifted; none
    overlapping the rectangles `avoid` (poses (E, 3), sizes (E, 2))."""
    c = world.grid.cell
    xs = np.unique((np.floor(np.arange(spacing / 2, world.grid.width, spacing) / c) + 0.5) * c)
    ys = np.unique((np.floor(np.arange(spacing / 2, world.grid.height, spacing) / c) + 0.5) * c)
    out: list[FloatArray] = []
    for k in range(4):
        free = world.placeable(i, k)
        if not len(free):
            continue
        heading = float(wrap_angle(k * math.pi / 2))
        # lattice points whose cell key (rounded x / c, y / c, as Python's round does) is a free cell's
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        span = 1 << 20
        free_keys = np.round(free[:, 0] / c).astype(np.int64) * span + np.round(free[:, 1] / c).astype(np.int64)
        keys = np.round(pts[:, 0] / c).astype(np.int64) * span + np.round(pts[:, 1] / c).astype(np.int64)
        pts = pts[np.isin(keys, free_keys)]
        grid = np.column_stack([pts, np.full(len(pts), heading)])
        if avoid is not None and avoid_sizes is not None and len(avoid):
            grid = grid[~_overlaps_many(grid, world.sizes[i], avoid, avoid_sizes)]
        for pose in grid:
            key = (*_shape_key(world, i), float(pose[0]), float(pose[1]), float(k))
            ok = memo.get(key) if memo is not None else None
            if ok is None:
                ok = world.liftable(i, pose)
                if memo is not None:
                    memo[key] = ok
            if ok:
                out.append(pose)
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def _shape_key(world: World, i: int) -> tuple[float, ...]:
    """Objects of the same size and holding offset share their liftable temporaries."""
    return tuple(round(float(v), 9) for v in (*world.sizes[i], *world.holdings[i]))


def _overlaps_any(pose: FloatArray, size: FloatArray, poses: FloatArray, sizes: FloatArray) -> bool:
    """Whether rectangle (pose, size) overlaps any of the rectangles (separating axis test)."""
    return bool(_overlaps_many(np.asarray(pose, dtype=np.float64)[None], size, poses, sizes)[0])


def _overlaps_many(poses: FloatArray, size: FloatArray, rects: FloatArray, sizes: FloatArray,
                   eps: float = 1e-9) -> np.ndarray:
    """Per rectangle (poses (M, 3), one size) whether it overlaps any of `rects` (E, 3) with `sizes`
    (E, 2): the separating axis test of `_sat_overlap`, vectorised (the candidate set tests a few
    hundred poses against every goal)."""
    m = len(poses)
    if not m or not len(rects):
        return np.zeros(m, dtype=bool)
    a = rect_corners(np.asarray(poses, dtype=np.float64), np.asarray(size, dtype=np.float64)).reshape(m, 4, 2)
    b = rect_corners(np.asarray(rects, dtype=np.float64), np.asarray(sizes, dtype=np.float64)).reshape(-1, 4, 2)

    def normals(c: FloatArray) -> FloatArray:
        e = np.roll(c, -1, axis=-2) - c
        return np.stack([-e[..., 1], e[..., 0]], axis=-1)

    na, nb = normals(a), normals(b)
    # axes of a: projections of a (M, 4 axes, 4 corners) and of b (M, E, 4, 4)
    pa = np.einsum("mad,mcd->mac", na, a)
    pb = np.einsum("mad,ecd->meac", na, b)
    sep = ((pa.max(-1)[:, None] <= pb.min(-1) + eps) | (pb.max(-1) <= pa.min(-1)[:, None] + eps)).any(-1)
    # axes of b
    qb = np.einsum("ead,ecd->eac", nb, b)
    qa = np.einsum("ead,mcd->meac", nb, a)
    sep |= ((qa.max(-1) <= qb.min(-1)[None] + eps) | (qb.max(-1)[None] <= qa.min(-1) + eps)).any(-1)
    return np.asarray((~sep).any(axis=1))


def _sat_overlap(a: FloatArray, b: FloatArray, eps: float = 1e-9) -> bool:
    for poly in (a, b):
        for k in range(4):
            e = poly[(k + 1) % 4] - poly[k]
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() <= pb.min() + eps or pb.max() <= pa.min() + eps:
                return False
    return True


def candidate_set(world: World, start: FloatArray, goal: FloatArray, spacing: float,
                  avoid_goals: bool = True) -> CandidateSet:
    """The stated candidate set (module docstring) for these start and goal states."""
    poses: list[FloatArray] = []
    holds: list[FloatArray] = []
    gidx: list[int] = []
    n = len(start)
    memo: dict[tuple[float, ...], bool] = {}
    for i in range(n):
        others = [j for j in range(n) if j != i]
        temps = lattice_temporaries(world, i, spacing, goal[others] if avoid_goals else None,
                                    world.sizes[others] if avoid_goals else None, memo)
        keep = [t for t in temps if not same_config(t, start[i]) and not same_config(t, goal[i])]
        same = same_config(start[i], goal[i])
        rows = [start[i]] + ([] if same else [goal[i]]) + keep
        arr = np.array(rows, dtype=np.float64).reshape(-1, 3)
        poses.append(arr)
        hold = np.array([world.holding_pose(i, p)[:2] for p in arr]).reshape(-1, 2)
        holds.append(hold)
        gidx.append(0 if same else 1)
    return CandidateSet(tuple(poses), tuple(holds), tuple(gidx))


def parking_subsets(world: World, cands: CandidateSet, start: FloatArray, goal: FloatArray,
                    k: int) -> list[np.ndarray]:
    """Per object a mask over its candidates: start, goal and the `k` temporaries that interfere
    least (clear of every other object's start and goal footprint grown by the robot's diameter,
    then by the smallest detour start -> temporary -> goal). Used by the first anytime passes:
    a small set finds a first plan fast, the full set improves it."""
    n = len(cands.poses)
    margin = 2.0 * world.robot_radius
    out: list[np.ndarray] = []
    for i in range(n):
        poses = cands.poses[i]
        holds = cands.holds[i]
        mask = np.zeros(len(poses), dtype=bool)
        mask[0] = True
        mask[cands.goal_index[i]] = True
        temps = np.array([t for t in range(len(poses)) if not mask[t]], dtype=np.int64)
        if not len(temps):
            out.append(mask)
            continue
        others = [j for j in range(n) if j != i]
        rects = np.concatenate([start[others], goal[others]]) if others else np.zeros((0, 3))
        sizes = np.concatenate([world.sizes[others], world.sizes[others]]) + margin if others else np.zeros((0, 2))
        clear = ~_overlaps_many(poses[temps], world.sizes[i], rects, sizes)
        gh = holds[cands.goal_index[i]]
        detour = np.hypot(*(holds[temps] - holds[0][None]).T) + np.hypot(*(holds[temps] - gh[None]).T)
        order = temps[np.lexsort((detour, ~clear))]
        mask[order[:k]] = True
        out.append(mask)
    return out


def static_to_goal(world: World, cands: CandidateSet,
                   out_of_time: Callable[[], bool] | None = None) -> list[FloatArray]:
    """Per object and candidate the loaded path length to its goal with no other object in the
    field (inf where even that is impossible: such a candidate is useless). More obstacles only
    lengthen shortest paths, so this is a lower bound of the loaded travel (up to the grid
    planner's own 0.1 % tie-break tolerance). Past `out_of_time` the rest is 0 (the straight line
    then stands alone in the heuristic)."""
    out: list[FloatArray] = []
    for i in range(len(cands.poses)):
        solo = world.subset([i])
        goal_hold = world.holding_pose(i, cands.poses[i][cands.goal_index[i]])
        d = np.zeros(len(cands.poses[i]))
        for k, pose in enumerate(cands.poses[i]):
            if k == cands.goal_index[i] or (out_of_time is not None and out_of_time()):
                continue
            plan = solo.plan_carry(0, world.holding_pose(i, pose), goal_hold, pose[None])
            d[k] = plan.length / (1.0 + world.config.tie_break) if plan.ok else math.inf
        out.append(d)
    return out
