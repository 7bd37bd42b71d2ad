"""The greedy first plan (`_FirstPlan`): goal dependency order, blockers found by feasibility-only
queries, blockers parked in buffers; its plan is improved by `local_search`."""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from subgoal_common.geometry import FloatArray, compose, inverse, point_rect_distance, rect_corners
from subgoal_common.world import OFF_GRID, TransferStatus

from .candidates import _overlaps_any, _overlaps_many
from .geodesic import StaticFields
from .local_search import Corridor, LocalSearch, Step
from .transfers import TransferCache


class _FirstPlan:
    """A first feasible plan, built greedily (after TRLB-style tabletop rearrangement planners): the
    objects go to their goals in the order of the goal dependency graph (i before j when j at its
    goal blocks i's way to its own); a transfer that is infeasible is made feasible by moving its
    blockers (the fewest objects whose removal makes it feasible, found by feasibility-only path
    queries) to buffers from the candidate set (cheap, off the pending transfer's path, off the
    others' holding poses), recursively when a blocker is itself blocked. Every transfer is costed
    and checked by the shared `TransferCache`, so the plan replays exactly under `World.transfer`.
    Not complete: when it gets stuck it returns None and the A* passes remain."""

    def __init__(self, cache: TransferCache, out_of_budget: Callable[[], bool], max_depth: int | None = None,
                 buffer_tries: int = 4, fields: StaticFields | None = None) -> None:
        self.cache = cache
        self.world = cache.world
        self.feas = cache.world.feasibility_view()
        self.cands = cache.cands
        self.n = len(self.cands.poses)
        self.out_of_budget = out_of_budget
        self.max_depth = self.n + 1 if max_depth is None else max_depth
        self.buffer_tries = buffer_tries
        self.idx = [0] * self.n
        self.last = -1
        self.steps: list[Step] = []
        gi = self.cands.goal_index
        self.goal_pose = np.array([self.cands.poses[i][gi[i]] for i in range(self.n)]).reshape(-1, 3)
        self.goal_hold = np.array([self.cands.holds[i][gi[i]] for i in range(self.n)]).reshape(-1, 2)
        self.half_diag = np.hypot(self.world.sizes[:, 0], self.world.sizes[:, 1]) / 2.0
        self.margin = self.world.clearance + self.world.grid.cell
        # the edges of `blocks` measured from j's start: j's direct move must come before i is placed
        # (a proof; edges from a temporary of j are a guess), the graph of `bounds.min_feedback_vertex_set`
        self.proven: list[set[int]] = [set() for _ in range(self.n)]
        self.blocks = self._goal_dependencies()
        self.fields = StaticFields(self.world) if fields is None else fields
        self.search = LocalSearch(cache, out_of_budget, self.fields)

    # state ------------------------------------------------------------------------------------------
    def state(self) -> FloatArray:
        return self.cache.state(tuple(self.idx))

    def robot(self) -> FloatArray:
        return np.asarray(self.cache.robot_at(tuple(self.idx), self.last), dtype=np.float64)

    def placed(self, i: int) -> bool:
        return self.idx[i] == self.cands.goal_index[i]

    def do(self, i: int, to: int) -> bool:
        """Carry i to its candidate `to` if that transfer is feasible now (costed by the cache)."""
        c = self.cache.cost(tuple(self.idx), self.last, i, to)
        if c is None:
            return False
        self.steps.append((i, to, c))
        self.idx[i] = to
        self.last = i
        return True

    def feasible(self, state: FloatArray, robot: FloatArray, i: int, target: FloatArray) -> bool:
        self.cache.evaluations += 1
        return self.feas.transfer(state, robot, i, target).status is TransferStatus.DONE

    # the goal dependency graph --------------------------------------------------------------------
    def _goal_dependencies(self) -> list[set[int]]:
        """blocks[i]: the objects j whose loaded way to their goal is cut when i stands at its goal
        (every other object removed): j goes to its goal before i. j's way starts at its start, or,
        where that overlaps i's goal or is j's goal already, at j's temporary nearest to its start
        that does not overlap i's goal (a reference in the open)."""
        n = self.n
        out: list[set[int]] = [set() for _ in range(n)]
        sizes = self.world.sizes
        for j in range(n):
            poses = self.cands.poses[j]
            dest_j = self.world.holding_pose(j, self.goal_pose[j])
            temps = np.arange(len(poses))
            temps = temps[(temps != 0) & (temps != self.cands.goal_index[j])]
            near_first = temps[np.argsort(np.hypot(*(poses[temps, :2] - poses[0, :2][None]).T), kind="stable")]
            for i in range(n):
                if i == j:
                    continue
                ref: int | None = 0 if not self.placed(j) else None
                if ref is not None and _overlaps_any(self.goal_pose[i], sizes[i], poses[0][None], sizes[j][None]):
                    ref = None
                    self.proven[i].add(j)  # i's goal on j's start: j leaves before i's last placement
                elif ref is not None and self._under(i, self.cands.holds[j][0]):
                    self.proven[i].add(j)  # i's goal on j's holding pose: j is lifted before i is placed
                if ref is None:
                    clear = ~_overlaps_many(poses[near_first], sizes[j], self.goal_pose[i][None], sizes[i][None])
                    if not clear.any():
                        continue
                    ref = int(near_first[int(np.argmax(clear))])
                state = np.full((n, 3), OFF_GRID)
                state[:, 2] = 0.0
                state[i] = self.goal_pose[i]
                state[j] = poses[ref]
                self.cache.evaluations += 1
                if not self.feas.plan_carry(j, self.world.holding_pose(j, poses[ref]), dest_j, state).ok:
                    out[i].add(j)
                    if ref == 0:
                        self.proven[i].add(j)
        return out

    def _under(self, i: int, xy: FloatArray) -> bool:
        """Whether object i at its goal lies under the robot disk at xy."""
        corners = rect_corners(self.goal_pose[i], self.world.sizes[i]).reshape(1, 4, 2)
        return bool(point_rect_distance(np.asarray(xy, dtype=np.float64)[None], corners)[0] < self.world.robot_radius)

    def agenda(self) -> list[int]:
        """Misplaced objects, those whose goal blocks no misplaced object first (then by how many
        misplaced objects their goal blocks, then by index)."""
        mis = [i for i in range(self.n) if not self.placed(i)]
        return sorted(mis, key=lambda i: (sum(not self.placed(j) for j in self.blocks[i]), i))

    # the construction -----------------------------------------------------------------------------
    def run(self) -> list[Step] | None:
        guard = 0
        while not all(self.placed(i) for i in range(self.n)):
            guard += 1
            if guard > 4 * self.n + 8 or self.out_of_budget():
                return None
            agenda = self.agenda()
            for i in agenda:
                if self.achieve(i, self.cands.goal_index[i], 0, frozenset(), []):
                    break
                # its blockers may need i itself out of the way (objects one behind the other in a
                # dead end): park i, then try again
                if i == agenda[0] and self.park(i, 1, frozenset(), []) and self.achieve(
                        i, self.cands.goal_index[i], 0, frozenset(), []):
                    break
            else:
                return None
        return self.compact()

    def achieve(self, i: int, to: int, depth: int, protect: frozenset[int],
                corridors: list[Corridor]) -> bool:
        """Carry i to candidate `to`, first moving aside what blocks it (not the `protect`ed objects)."""
        for _ in range(3):
            if self.do(i, to):
                return True
            if depth >= self.max_depth or self.out_of_budget():
                return False
            found = self.blockers(i, to, protect | {i})
            if found is None:
                return False
            blockers, mine = found
            for k in blockers:
                if not self.park(k, depth + 1, protect | {i}, [*corridors, *mine]):
                    return False
        return self.do(i, to)

    def _near(self, poses: FloatArray, k: int, corridors: Sequence[Corridor]) -> np.ndarray:
        """Per pose (M, 3) whether object k there stands in any corridor: within the clearance of one
        of its disks (the robot along the paths, sample points of the carried object)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(poses), dtype=bool)
        half = self.world.sizes[k] / 2.0
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        for pts, radius in corridors:
            if not len(pts):
                continue
            d = pts[None, :, :] - poses[:, None, :2]  # (M, P, 2)
            u = np.abs(d[..., 0] * c[:, None] + d[..., 1] * s[:, None]) - half[0]
            v = np.abs(-d[..., 0] * s[:, None] + d[..., 1] * c[:, None]) - half[1]
            dist = np.hypot(np.maximum(u, 0.0), np.maximum(v, 0.0))
            out |= (dist < radius[None] + self.margin).any(axis=1)
        return out

    def _corridor(self, i: int, empty: FloatArray | None, loaded: FloatArray | None) -> Corridor:
        """The disks of a transfer of i along these (unsmoothed, cell by cell) paths, every second
        point: the robot's, and on the loaded path 9 sample points of the carried object (corners,
        edge midpoints, centre) with half their spacing as radius. Of the empty path only the last
        half metre counts: after a blocker is parked the robot starts from somewhere else, but it still
        has to come to i's holding pose."""
        r = self.world.robot_radius
        centres: list[FloatArray] = []
        radii: list[FloatArray] = []
        if empty is not None:
            empty = empty[-max(2, int(round(0.5 / self.world.grid.cell))):]
        for path in (empty, loaded):
            if path is not None and len(path):
                pts = np.asarray(path, dtype=np.float64)[::2, :2]
                centres.append(pts)
                radii.append(np.full(len(pts), r))
        if loaded is not None and len(loaded):
            hx, hy = self.world.sizes[i] / 2.0
            local = np.array([[a, b, 0.0] for a in (-hx, 0.0, hx) for b in (-hy, 0.0, hy)])
            objs = compose(np.asarray(loaded, dtype=np.float64)[::2], inverse(self.world.holdings[i]))
            pts = compose(np.repeat(objs, len(local), axis=0), np.tile(local, (len(objs), 1)))[:, :2]
            centres.append(pts)
            radii.append(np.full(len(pts), max(hx, hy) / 2.0))
        if not centres:
            return np.zeros((0, 2)), np.zeros(0)
        return np.concatenate(centres), np.concatenate(radii)

    def blockers(self, i: int, to: int, protect: frozenset[int]
                 ) -> tuple[list[int], list[Corridor]] | None:
        """The fewest objects (not protected) whose removal makes carrying i to `to` feasible, and the
        paths of that transfer without them (corridors to keep clear); None if removing all fails."""
        state, robot = self.state(), self.robot()
        target = self.cands.poses[i][to]
        movable = [k for k in range(self.n) if k not in protect]
        tiers = [[k for k in movable if not self.placed(k)], movable]
        for tier in tiers if tiers[0] != tiers[1] else tiers[:1]:
            if not tier:
                continue
            removed = state.copy()
            removed[tier] = (OFF_GRID, OFF_GRID, 0.0)
            if not self.feasible(removed, robot, i, target):
                continue
            self.cache.evaluations += 2
            hold = self.world.holding_pose(i, state[i])
            empty = self.world.plan_empty(robot, hold, removed, smooth=False)
            loaded = self.world.plan_carry(i, hold, self.world.holding_pose(i, target), removed, smooth=False)
            mine = [self._corridor(i, empty.poses if empty.ok else None, loaded.poses if loaded.ok else None)]
            out = list(tier)
            near = [k for k in tier if self._near(state[k], k, mine)[0]]
            far = [k for k in tier if k not in near]
            if far:  # those off the paths most likely block nothing: back all at once
                trial = removed.copy()
                trial[far] = state[far]
                if self.feasible(trial, robot, i, target):
                    removed = trial
                    out = near
            # then one at a time, the farthest from the robot first (the nearest are moved first anyway)
            for k in sorted(out, key=lambda k: -float(np.hypot(*(state[k][:2] - robot[:2])))):
                if len(out) == 1:
                    break
                trial = removed.copy()
                trial[k] = state[k]
                if self.feasible(trial, robot, i, target):
                    removed = trial
                    out = [x for x in out if x != k]
            # the nearest to the robot moved first
            out.sort(key=lambda k: float(np.hypot(*(state[k][:2] - robot[:2]))))
            return out, mine
        return None

    def park(self, k: int, depth: int, protect: frozenset[int], corridors: list[Corridor]) -> bool:
        """Move blocker k to a buffer: its goal when that blocks no misplaced object, else the
        cheapest temporaries off the corridors, off the other objects, their holding poses and goals."""
        state, robot = self.state(), self.robot()
        poses, holds = self.cands.poses[k], self.cands.holds[k]
        cur = self.idx[k]
        others = [j for j in range(self.n) if j != k]
        size = self.world.sizes[k]
        ts = np.array([t for t in range(len(poses)) if t != cur], dtype=np.int64)
        if not len(ts):
            return False
        # straight-line travel: to k, to the buffer, and later from the buffer to k's goal (static geodesics
        # here made bay12's first plan worse, 226.7 m against 176.2 m: the local search scores by them instead)
        cost = (float(np.hypot(*(holds[cur] - robot[:2]))) + np.hypot(*(holds[ts] - holds[cur][None]).T)
                + np.hypot(*(holds[ts] - self.goal_hold[k][None]).T))
        ok = ~_overlaps_many(poses[ts], size, state[others], self.world.sizes[others])
        # other objects' holding poses (now and at their goals) under the buffer: heavy penalty
        pts = np.concatenate([np.array([self.world.holding_pose(j, state[j])[:2] for j in others]).reshape(-1, 2),
                              self.goal_hold[[j for j in others if not self.placed(j)]].reshape(-1, 2)])
        grow = size + 2.0 * (self.world.robot_radius + self.margin)
        penalty = np.zeros(len(ts))
        if len(pts):
            dots = np.column_stack([pts, np.zeros(len(pts))])
            penalty += 10.0 * _overlaps_many(poses[ts], grow, dots, np.full((len(dots), 2), 1e-3))
        # another object's goal footprint (only when avoid_goals is off can a temporary overlap one), or
        # the buffer's own holding pose next to one (k could not be lifted there once that object is placed)
        mis = [j for j in others if not self.placed(j)]
        if mis:
            penalty += 10.0 * _overlaps_many(poses[ts], size, self.goal_pose[mis], self.world.sizes[mis])
            reach = 2.0 * (self.world.robot_radius + self.margin)
            dots = np.column_stack([holds[ts], np.zeros(len(ts))])
            penalty += 10.0 * _overlaps_many(dots, np.array([reach, reach]), self.goal_pose[mis],
                                             self.world.sizes[mis])
        gi = self.cands.goal_index[k]
        goal_ok = all(self.placed(j) for j in self.blocks[k])
        score = cost + penalty - np.where((ts == gi) & goal_ok, 1e3, 0.0)
        score[(ts == gi) & ~goal_ok] += 1e3
        # in a corridor of a pending transfer (it would block it again): tried after all others
        score += 1e4 * self._near(poses[ts], k, corridors)
        tries = 0
        for m in np.argsort(score, kind="stable"):
            if not ok[m]:
                continue
            if self.achieve(k, int(ts[m]), depth, protect, corridors):
                return True
            tries += 1
            # at most `buffer_tries` buffers per parking
            if tries >= self.buffer_tries or self.out_of_budget():
                return False
        return False

    def compact(self) -> list[Step]:
        """The construction's plan with consecutive moves of one object merged (`LocalSearch.compact`)."""
        return self.search.compact(list(self.steps))

    def improve(self, steps: list[Step], max_trials: int) -> list[Step]:
        """The local search on a plan (`LocalSearch.improve`)."""
        return self.search.improve(steps, max_trials)

    def recost(self, steps: Sequence[Step]) -> list[Step] | None:
        """The steps costed again from the start (`LocalSearch.recost`)."""
        return self.search.recost(steps)
