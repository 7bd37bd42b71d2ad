"""The rearrangement world: static map, objects, shortest paths and the transfer action.

A state is an (N, 3) array of object configurations (x, y, theta) in the map frame; the
robot's pose is kept beside it. `World.transfer` is the one action of the paper's Table I:
go (empty) to the object's holding pose, lift, carry it to the target configuration, lower.
Its cost is the robot's travelled path length, empty and loaded.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from .cspace import CSpace, Footprint, GridSpec, footprint_hits_any
from .geometry import BoolArray, FloatArray, compose, inverse, rect_corners, wrap_angle
from .gridsearch import astar, connected, shortcut
from .scenario import Scenario, ScenarioError, default_clearance

POSE_TOL = 1e-6


def same_config(a: FloatArray, b: FloatArray, tol: float = POSE_TOL) -> bool:
    """Whether two configurations (x, y, theta) are equal (angles compared modulo 2*pi)."""
    return bool(abs(a[0] - b[0]) <= tol and abs(a[1] - b[1]) <= tol and abs(float(wrap_angle(a[2] - b[2]))) <= tol)


def same_configs(a: FloatArray, b: FloatArray, tol: float = POSE_TOL) -> BoolArray:
    """Element-wise `same_config` over (..., 3) arrays."""
    d = np.abs(a - b)
    ang = np.abs(wrap_angle(a[..., 2] - b[..., 2]))
    return np.asarray((d[..., 0] <= tol) & (d[..., 1] <= tol) & (ang <= tol))


OFF_GRID = -1.0e4  # where an object that is no obstacle (e.g. on the lift) is put for masks


@dataclass(frozen=True, eq=False)
class Obstacles:
    """Rectangles that block paths besides the movable objects (e.g. what a laser sees that no map
    or object explains): poses (E, 3) and sizes (E, 2), in the World's grid frame."""

    poses: FloatArray
    sizes: FloatArray


class PlanStatus(Enum):
    """Outcome of a path query."""

    OK = "ok"
    START_BLOCKED = "start_blocked"
    GOAL_BLOCKED = "goal_blocked"
    NO_PATH = "no_path"


@dataclass(frozen=True)
class PathPlan:
    """A collision-free path: poses (M, 3) from the exact start to the exact goal, length in m."""

    status: PlanStatus
    poses: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    length: float = 0.0
    layers: np.ndarray | None = field(default=None, repr=False)  # heading layer per pose, until smoothed

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.OK


class TransferStatus(Enum):
    """Outcome of transferring one object (the paper's actions)."""

    DONE = "done"
    NOOP = "noop"  # the object already is at the target
    UNREACHABLE = "unreachable"  # no empty path to the object's holding pose
    BLOCKED = "blocked"  # no loaded path to the target, or the target is not free


@dataclass(frozen=True)
class Transfer:
    """Result of `World.transfer`: new state and robot pose (unchanged unless DONE) and cost."""

    status: TransferStatus
    state: FloatArray
    robot: FloatArray
    distance: float = 0.0
    empty: PathPlan | None = None
    loaded: PathPlan | None = None


@dataclass(frozen=True)
class PlannerConfig:
    """Cell decomposition parameters."""

    n_layers: int = 8  # heading layers for the loaded robot (multiple of 4: temporary headings lie on layers)
    clearance: float | None = None  # None: cell * (sqrt(2)/2 + 1/20): grid moves and shortcuts exact
    sweep_step: float = 0.01  # m, largest footprint displacement between sampled sweep headings
    rot_cost: float = 1e-3  # tie-breaking cost of one heading-layer rotation (not travel)
    smooth: bool = True  # shorten grid paths by line-of-sight shortcuts within a heading layer
    tie_break: float = 1e-3  # A* heuristic weight 1 + tie_break: paths within 0.1 % of the shortest grid path
    paths: bool = True  # False: feasibility only (exact, by the connectivity floods), no path, length 0

    def resolved_clearance(self, cell: float) -> float:
        return default_clearance(cell) if self.clearance is None else self.clearance


def occupancy_from_scenario(scen: Scenario) -> BoolArray:
    """Cells (H, W) whose square overlaps a static box with positive area."""
    grid = GridSpec(scen.width, scen.height, scen.cell)
    occ = np.zeros((grid.ny, grid.nx), dtype=bool)
    c = scen.cell
    for box in scen.obstacles:
        q0 = max(0, math.floor(box.x / c + 1e-9))
        q1 = min(grid.nx, math.ceil((box.x + box.width) / c - 1e-9))
        r0 = max(0, math.floor(box.y / c + 1e-9))
        r1 = min(grid.ny, math.ceil((box.y + box.height) / c - 1e-9))
        occ[r0:r1, q0:q1] = True
    # cells straddling the field's border are partly wall
    if grid.nx * c > scen.width + 1e-9:
        occ[:, -1] = True
    if grid.ny * c > scen.height + 1e-9:
        occ[-1, :] = True
    return occ


class World:
    """Static map + robot + the movable objects' shapes; answers path and transfer queries."""

    def __init__(
        self,
        grid: GridSpec,
        occupied: BoolArray,
        robot_radius: float,
        ids: Sequence[str],
        sizes: FloatArray,
        holdings: FloatArray,
        config: PlannerConfig | None = None,
        _shared: tuple[CSpace, list[CSpace]] | None = None,
    ) -> None:
        self.config = config or PlannerConfig()
        self.grid = grid
        self.occupied = occupied
        self.robot_radius = robot_radius
        self.ids = tuple(ids)
        self.sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
        self.holdings = np.asarray(holdings, dtype=np.float64).reshape(-1, 3)
        self.clearance = self.config.resolved_clearance(grid.cell)
        if _shared is None:
            pool = CSpacePool(grid, occupied, robot_radius, self.config)
            _shared = (pool.disk, [pool.carry(s, h) for s, h in zip(self.sizes, self.holdings, strict=True)])
        self.disk, self.carry = _shared
        self._mask_cache: OrderedDict[tuple[int, bytes], tuple[BoolArray, BoolArray]] = OrderedDict()
        self._placeable: dict[tuple[float, float, int], FloatArray] = {}
        self.queries = 0
        self.mask_cache_size = 16  # states whose masks are kept (a search over many states may raise it)

    @classmethod
    def from_scenario(cls, scen: Scenario, config: PlannerConfig | None = None, check: bool = True) -> World:
        """World of a scenario; with `check`, prove every holding pose and the robot start usable."""
        world = cls(GridSpec(scen.width, scen.height, scen.cell), occupancy_from_scenario(scen), scen.robot_radius,
                    scen.object_ids, scen.sizes(), scen.holdings(), config)
        if check:
            world.check_scenario(scen)
        return world

    def subset(self, indices: Sequence[int]) -> World:
        """The same world with only these objects (sharing the precomputed C-spaces)."""
        idx = list(indices)
        return World(self.grid, self.occupied, self.robot_radius, [self.ids[i] for i in idx], self.sizes[idx],
                     self.holdings[idx], self.config, _shared=(self.disk, [self.carry[i] for i in idx]))

    def feasibility_view(self) -> World:
        """The same world answering feasibility only (`PlannerConfig.paths` off: the connectivity
        floods, no path, length 0), sharing the C-spaces and the mask cache: a cheap, exact yes or no
        for a transfer (a planner's blocker tests)."""
        view = World(self.grid, self.occupied, self.robot_radius, self.ids, self.sizes, self.holdings,
                     replace(self.config, paths=False), _shared=(self.disk, self.carry))
        view._mask_cache = self._mask_cache  # masks do not depend on `paths`
        view._placeable = self._placeable
        view.mask_cache_size = self.mask_cache_size
        return view

    @property
    def n_objects(self) -> int:
        return len(self.ids)

    def check_scenario(self, scen: Scenario) -> None:
        """Raise ScenarioError when a holding pose can never be reached or the robot start is stuck."""
        empty = np.zeros((0, 3))
        for i, obj in enumerate(scen.objects):
            for which, pose in (("start", np.array(obj.start)), ("goal", np.array(obj.goal))):
                hold = self.holding_pose(i, pose)
                free, rot = self.disk.masks(pose[None], self.sizes[i : i + 1])
                if self._connect(self.disk, free, rot, hold) is None:
                    raise ScenarioError(scen.source, f"objects[{i}].holding", list(obj.holding),
                                        f"holding pose of {obj.id} at its {which} is not reachable by the robot "
                                        f"(needs {self.clearance:.3f} m clearance from walls, obstacles "
                                        "and the object)")
                free, rot = self.carry[i].masks(empty, np.zeros((0, 2)))
                if self._connect(self.carry[i], free, rot, hold) is None:
                    raise ScenarioError(scen.source, f"objects[{i}].{which}", list(pose),
                                        f"robot carrying {obj.id} cannot stand at its holding pose at its {which} "
                                        f"(needs {self.clearance:.3f} m clearance from walls and obstacles)")
        free, rot = self.disk.masks(scen.start_state(), self.sizes)
        if self._connect(self.disk, free, rot, np.array(scen.robot_start)) is None:
            raise ScenarioError(scen.source, "robot.start", list(scen.robot_start),
                                f"the robot start has less than {self.clearance:.3f} m clearance")

    # --- poses ---------------------------------------------------------------------------------
    def holding_pose(self, i: int, obj_pose: FloatArray) -> FloatArray:
        """Robot pose that lifts object i standing at obj_pose."""
        return compose(obj_pose, self.holdings[i])

    def cuts_free_space(self, state: FloatArray, i: int, pose: FloatArray, robot: FloatArray,
                        tolerance_cells: int = 10) -> bool:
        """Whether setting object i (now on the lift) down at `pose` cuts off free space: more than
        `tolerance_cells` cells that stay free for the empty robot, and that it reaches from `robot`
        now, would no longer be reachable from the holding pose it stands at after the set-down."""
        from scipy import ndimage

        away = np.array(state, dtype=np.float64)
        away[i] = (OFF_GRID, OFF_GRID, 0.0)  # carried: not an obstacle of the empty robot
        placed = away.copy()
        placed[i] = pose
        eight = np.ones((3, 3), dtype=bool)  # the planner's moves: the 8 neighbours
        free0 = self.disk.masks(away, self.sizes)[0][0]
        free1 = self.disk.masks(placed, self.sizes)[0][0]
        c0 = self._nearest_free_cell(free0, robot)
        c1 = self._nearest_free_cell(free1, self.holding_pose(i, np.asarray(pose, dtype=np.float64)))
        if c0 is None:
            return False  # the robot is off the grid's free space now: nothing to compare with
        if c1 is None:
            return True
        lab0, _ = ndimage.label(free0, structure=eight)
        lab1, _ = ndimage.label(free1, structure=eight)
        lost = (lab0 == lab0[c0]) & free1 & (lab1 != lab1[c1])
        return int(lost.sum()) > tolerance_cells

    def _nearest_free_cell(self, free: BoolArray, pose: FloatArray, reach: int = 3) -> tuple[int, int] | None:
        """(row, col) of the free cell nearest to a pose, within `reach` cells; None if none."""
        c = self.grid.cell
        r, q = int(math.floor(pose[1] / c)), int(math.floor(pose[0] / c))
        best: tuple[float, tuple[int, int]] | None = None
        for rr in range(max(r - reach, 0), min(r + reach + 1, free.shape[0])):
            for qq in range(max(q - reach, 0), min(q + reach + 1, free.shape[1])):
                if free[rr, qq]:
                    d = ((qq + 0.5) * c - pose[0]) ** 2 + ((rr + 0.5) * c - pose[1]) ** 2
                    if best is None or d < best[0]:
                        best = (d, (rr, qq))
        return None if best is None else best[1]

    # --- masks -----------------------------------------------------------------------------------
    def _masks(self, which: int, state: FloatArray, extra: Obstacles | None = None) -> tuple[BoolArray, BoolArray]:
        """Masks for the disk (which = -1) or for carrying object `which`, among the other objects
        (and the `extra` rectangles)."""
        key = (which, state.tobytes() + (b"" if extra is None else extra.poses.tobytes() + extra.sizes.tobytes()))
        hit = self._mask_cache.get(key)
        if hit is not None:
            self._mask_cache.move_to_end(key)
            return hit
        keep = np.arange(len(state)) != which
        poses, sizes = state[keep], self.sizes[keep]
        if extra is not None and len(extra.poses):
            poses = np.concatenate([poses, extra.poses])
            sizes = np.concatenate([sizes, extra.sizes])
        masks = self.disk.masks(poses, sizes) if which < 0 else self.carry[which].masks(poses, sizes)
        self._mask_cache[key] = masks
        if len(self._mask_cache) > self.mask_cache_size:
            self._mask_cache.popitem(last=False)
        return masks

    # --- path queries ------------------------------------------------------------------------------
    def plan_empty(self, start: FloatArray, goal: FloatArray, state: FloatArray, smooth: bool = True,
                   extra: Obstacles | None = None) -> PathPlan:
        """Shortest path of the empty robot among all objects of `state` (and the `extra` rectangles)."""
        free, rot = self._masks(-1, state, extra)
        return self._plan(self.disk, free, rot, start, goal, smooth, lambda: self._corners(state, extra=extra))

    def plan_carry(self, i: int, start: FloatArray, goal: FloatArray, state: FloatArray,
                   smooth: bool = True, extra: Obstacles | None = None) -> PathPlan:
        """Shortest path of the robot carrying object i among the other objects of `state` (and `extra`)."""
        free, rot = self._masks(i, state, extra)
        return self._plan(self.carry[i], free, rot, start, goal, smooth,
                          lambda: self._corners(state, exclude=i, extra=extra))

    def _smoothed(self, which: int, plan: PathPlan, state: FloatArray, extra: Obstacles | None = None) -> PathPlan:
        """`plan` shortened by line-of-sight shortcuts (done only for transfers that happen)."""
        if not self.config.smooth or plan.layers is None or len(plan.poses) <= 2:
            return plan
        free, _ = self._masks(which, state, extra)
        keep = shortcut(free, np.ascontiguousarray(plan.poses[:, :2]), plan.layers, self.grid.cell,
                        self.clearance - 0.05 * self.grid.cell)
        poses = plan.poses[keep]
        return PathPlan(PlanStatus.OK, poses, _polyline_length(poses))

    def _connect(self, cs: CSpace, free: BoolArray, rot: BoolArray, pose: FloatArray,
                 obstacles: Callable[[], FloatArray] | None = None) -> tuple[int, int, int] | None:
        """Grid configuration adjacent to an exact pose from which the hop to it is collision free.

        A heading between two layers is connected to the nearer layer when the small rotation at
        the exact position is free, checked exactly against `obstacles` (the movable objects'
        corners, computed only when needed) and the occupied cells nearby; otherwise (no obstacle
        list) the whole sweep between the two layers must be free in `rot`.
        """
        c = self.grid.cell
        x, y = float(pose[0]), float(pose[1])
        q0, r0 = math.floor(x / c - 0.5), math.floor(y / c - 0.5)
        cands: list[tuple[float, int, int]] = []
        far: list[tuple[float, int, int]] = []
        for r in (r0, r0 + 1):
            for q in (q0, q0 + 1):
                if 0 <= r < self.grid.ny and 0 <= q < self.grid.nx:
                    d = math.hypot((q + 0.5) * c - x, (r + 0.5) * c - y)
                    (cands if d <= self.clearance + 1e-9 else far).append((d, r, q))
        cands.sort()
        far.sort()
        if cands and cands[0][0] < 1e-9:
            far = []  # the pose is a grid centre: its mask entries are the whole truth
        K = cs.n_layers
        if K == 1:
            for _, r, q in cands:
                if free[0, r, q]:
                    return (0, r, q)
            return self._connect_far(cs, free, pose, 0, far, obstacles, turn_ok=True)
        t = (float(pose[2]) % (2 * math.pi)) / (2 * math.pi / K)
        k0 = math.floor(t) % K
        frac = t - math.floor(t)
        near = k0 if frac < 0.5 else (k0 + 1) % K
        on_layer = frac < 1e-7 or frac > 1 - 1e-7
        small_turn_ok: bool | None = None
        for _, r, q in cands:
            if on_layer:
                if free[near, r, q]:
                    return (near, r, q)
            elif rot[k0, r, q]:
                return (near, r, q)
            elif obstacles is not None and free[near, r, q]:
                if small_turn_ok is None:
                    small_turn_ok = self._small_turn_free(cs, pose, cs.headings[near], obstacles())
                if small_turn_ok:
                    return (near, r, q)
        if not far or obstacles is None:
            return None
        if not on_layer and small_turn_ok is None:
            small_turn_ok = self._small_turn_free(cs, pose, cs.headings[near], obstacles())
        return self._connect_far(cs, free, pose, near, far, obstacles, turn_ok=on_layer or bool(small_turn_ok))

    def _connect_far(self, cs: CSpace, free: BoolArray, pose: FloatArray, layer: int,
                     far: list[tuple[float, int, int]], obstacles: Callable[[], FloatArray] | None,
                     turn_ok: bool) -> tuple[int, int, int] | None:
        """The surrounding centres farther than the clearance (up to a cell diagonal): when the exact
        pose keeps the clearance, a free one whose straight hop from the exact position (at the
        layer's heading, after the small turn) is checked exactly. Needed when the pose sits close to
        an obstacle, e.g. a holding pose at a slightly rotated object, where the one centre within
        the clearance is not free."""
        if not far or obstacles is None or not turn_ok:
            return None
        c = self.grid.cell
        heading = float(pose[2]) if cs.n_layers == 1 else float(cs.headings[layer])
        step = self.config.sweep_step / 2.0
        near: FloatArray | None = None
        for d, r, q in far:
            if not free[layer, r, q]:
                continue
            if near is None:
                near = self._nearby_rects(cs, pose, obstacles())
                # the exact pose itself keeps the clearance (what a free grid configuration keeps)
                if footprint_hits_any(np.asarray(pose[:2], dtype=np.float64), cs.footprint,
                                      np.array([float(pose[2])]), near, self.clearance):
                    return None
            centre = np.array([(q + 0.5) * c, (r + 0.5) * c])
            n = max(2, math.ceil(d / step) + 1)
            points = np.asarray(pose[:2], dtype=np.float64)[None] + np.linspace(0.0, 1.0, n)[:, None] * (
                centre - np.asarray(pose[:2], dtype=np.float64))[None]
            # samples `step` apart: between two of them the footprint is within step/2 of one
            if not any(footprint_hits_any(pt, cs.footprint, np.array([heading]), near, step / 2.0 + 1e-6)
                       for pt in points):
                return (layer, r, q)
        return None

    def _nearby_rects(self, cs: CSpace, pose: FloatArray, obstacles: FloatArray) -> FloatArray:
        """Rectangles (S, 4, 2) within reach of the footprint at `pose`: occupied cells (and the
        field's outside) nearby, and the movable objects `obstacles`."""
        c = self.grid.cell
        reach = cs.footprint.reach + self.clearance + 2 * c
        occ = np.pad(self.occupied, 1, constant_values=True)  # outside the field is wall
        ra = max(math.floor((pose[1] - reach) / c) + 1, 0)
        rb = max(math.ceil((pose[1] + reach) / c) + 1, 0)
        qa = max(math.floor((pose[0] - reach) / c) + 1, 0)
        qb = max(math.ceil((pose[0] + reach) / c) + 1, 0)
        rr, qq = np.nonzero(occ[ra:rb, qa:qb])
        rr = rr + ra - 1
        qq = qq + qa - 1
        squares = rect_corners(np.column_stack([(qq + 0.5) * c, (rr + 0.5) * c, np.zeros(len(rr))]),
                               np.array([c, c])).reshape(-1, 4, 2)
        return np.concatenate([squares, obstacles.reshape(-1, 4, 2)])

    def _small_turn_free(self, cs: CSpace, pose: FloatArray, heading: float, obstacles: FloatArray) -> bool:
        """Whether the footprint at the exact position turning from pose's heading to `heading` keeps
        the clearance from the objects `obstacles` (S, 4, 2) and from the occupied cells nearby."""
        delta = float(wrap_angle(heading - pose[2]))
        n = max(2, math.ceil(abs(delta) * cs.footprint.reach / self.config.sweep_step) + 1)
        headings = pose[2] + np.linspace(0.0, delta, n)
        return not footprint_hits_any(np.asarray(pose[:2], dtype=np.float64), cs.footprint, headings,
                                      self._nearby_rects(cs, pose, obstacles), self.clearance)

    def _corners(self, state: FloatArray, exclude: int = -1, extra: Obstacles | None = None) -> FloatArray:
        """Corners (S, 4, 2) of the objects of `state` that are obstacles (all but `exclude`), and of `extra`."""
        keep = np.arange(len(state)) != exclude
        corners = rect_corners(state[keep], self.sizes[keep]).reshape(-1, 4, 2)
        if extra is not None and len(extra.poses):
            corners = np.concatenate([corners, rect_corners(extra.poses, extra.sizes).reshape(-1, 4, 2)])
        return corners

    def _plan(self, cs: CSpace, free: BoolArray, rot: BoolArray, start: FloatArray, goal: FloatArray,
              smooth: bool, obstacles: Callable[[], FloatArray] | None = None) -> PathPlan:
        self.queries += 1
        start = np.asarray(start, dtype=np.float64)
        goal = np.asarray(goal, dtype=np.float64)
        s = self._connect(cs, free, rot, start, obstacles)
        if s is None:
            return PathPlan(PlanStatus.START_BLOCKED)
        g = self._connect(cs, free, rot, goal, obstacles)
        if g is None:
            return PathPlan(PlanStatus.GOAL_BLOCKED)
        s_arr = np.array(s, dtype=np.int64)
        g_arr = np.array(g, dtype=np.int64)
        if s == g:
            return PathPlan(PlanStatus.OK, np.stack([start, goal]), float(math.hypot(*(goal[:2] - start[:2]))))
        # two floods in lockstep prove a goal in a small pocket unreachable for the price of the pocket,
        # where A* alone would exhaust the (large) start component
        if not connected(free, rot, s_arr, g_arr):
            return PathPlan(PlanStatus.NO_PATH)
        if not self.config.paths:
            return PathPlan(PlanStatus.OK, np.stack([start, goal]), 0.0)
        ws = cs.workspace
        cost, cells = astar(free, rot, s_arr, g_arr, self.grid.cell, self.config.rot_cost, ws.g, ws.parent, ws.stamp,
                            ws.next_query(), self.config.tie_break, 0)
        if not math.isfinite(cost):
            return PathPlan(PlanStatus.NO_PATH)
        c = self.grid.cell
        xy = (cells[:, [2, 1]].astype(np.float64) + 0.5) * c
        if cs.n_layers == 1:
            th = np.full(len(cells), float(start[2]))
        else:
            th = wrap_angle(cells[:, 0] * (2 * math.pi / cs.n_layers))
        mid = np.column_stack([xy, th])
        poses = np.vstack([start[None], mid, goal[None]])
        layers = np.concatenate([[cells[0, 0]], cells[:, 0], [cells[-1, 0]]]).astype(np.int64)
        if smooth and self.config.smooth:
            poses = poses[shortcut(free, np.ascontiguousarray(poses[:, :2]), layers, c, self.clearance - 0.05 * c)]
            return PathPlan(PlanStatus.OK, poses, _polyline_length(poses))
        return PathPlan(PlanStatus.OK, poses, _polyline_length(poses), layers)

    # --- the action ------------------------------------------------------------------------------
    def transfer(self, state: FloatArray, robot: FloatArray, i: int, target: FloatArray,
                 extra: Obstacles | None = None) -> Transfer:
        """Carry object i to target: empty path to its holding pose, loaded path to the target.

        `extra`: rectangles that block both paths and the target besides the objects of `state`, e.g.
        what the robot's sensors show of objects not recognized yet (issue 17: on a ring of objects the
        transfers planned without them ran into them; a target where one stands is BLOCKED)."""
        if same_config(state[i], target):
            return Transfer(TransferStatus.NOOP, state, robot)
        hold = self.holding_pose(i, state[i])
        dest = self.holding_pose(i, target)
        free, rot = self._masks(i, state, extra)
        if self._connect(self.carry[i], free, rot, dest, lambda: self._corners(state, exclude=i, extra=extra)) is None:
            return Transfer(TransferStatus.BLOCKED, state, robot, loaded=PathPlan(PlanStatus.GOAL_BLOCKED))
        empty = self.plan_empty(robot, hold, state, smooth=False, extra=extra)
        if not empty.ok:
            return Transfer(TransferStatus.UNREACHABLE, state, robot, empty=empty)
        loaded = self.plan_carry(i, hold, dest, state, smooth=False, extra=extra)
        if not loaded.ok:
            return Transfer(TransferStatus.BLOCKED, state, robot, empty=empty, loaded=loaded)
        empty = self._smoothed(-1, empty, state, extra)
        loaded = self._smoothed(i, loaded, state, extra)
        new_state = state.copy()
        new_state[i] = target
        return Transfer(TransferStatus.DONE, new_state, dest, empty.length + loaded.length, empty, loaded)

    def placeable(self, i: int, heading_index: int) -> FloatArray:
        """Cell centres (M, 2) where object i at heading heading_index * pi/2 lies inside the field
        clear of static obstacles: the free space random temporary configurations are drawn from."""
        key = (round(float(self.sizes[i][0]), 9), round(float(self.sizes[i][1]), 9), heading_index % 4)
        hit = self._placeable.get(key)  # objects of one size share it
        if hit is None:
            xs, ys = self.grid.centres()
            gx, gy = np.meshgrid(xs, ys)
            pts = np.column_stack([gx.ravel(), gy.ravel()])
            poses = np.column_stack([pts, np.full(len(pts), heading_index * math.pi / 2)])
            corners = rect_corners(poses, self.sizes[i])
            W, H = self.grid.width, self.grid.height
            inside = ((corners[..., 0] >= -1e-9) & (corners[..., 0] <= W + 1e-9)
                      & (corners[..., 1] >= -1e-9) & (corners[..., 1] <= H + 1e-9)).all(axis=1)
            c = self.grid.cell
            # no occupied cell under the object: count them with a summed-area table
            lo = np.clip(np.floor((corners.min(axis=1) + 1e-9) / c).astype(np.int64), 0, None)
            hi = np.ceil((corners.max(axis=1) - 1e-9) / c).astype(np.int64)
            hi[:, 0] = np.minimum(hi[:, 0], self.grid.nx)
            hi[:, 1] = np.minimum(hi[:, 1], self.grid.ny)
            sat = np.zeros((self.grid.ny + 1, self.grid.nx + 1), dtype=np.int64)
            sat[1:, 1:] = self.occupied.cumsum(0).cumsum(1)
            r0, r1, q0, q1 = lo[:, 1], hi[:, 1], lo[:, 0], hi[:, 0]
            count = sat[r1, q1] - sat[r0, q1] - sat[r1, q0] + sat[r0, q0]
            ok = inside & (count == 0)
            hit = pts[ok]
            self._placeable[key] = hit
        return hit

    def liftable(self, i: int, obj_pose: FloatArray) -> bool:
        """Whether the robot (carrying object i) can stand at i's holding pose, walls and static
        obstacles only: an object placed where this fails could never be lifted again."""
        free, rot = self.carry[i].masks(np.zeros((0, 3)), np.zeros((0, 2)))
        hold = self.holding_pose(i, obj_pose)
        return self._connect(self.carry[i], free, rot, hold, lambda: np.zeros((0, 4, 2))) is not None

    def random_temporary(self, i: int, rng: np.random.Generator) -> FloatArray:
        """A random temporary configuration of object i: a free cell centre, heading in {0, pi/2, pi, 3pi/2}."""
        k = int(rng.integers(4))
        cands = self.placeable(i, k)
        if len(cands) == 0:
            raise ValueError(f"object {self.ids[i]} fits nowhere in the field at heading {k * 90} deg")
        xy = cands[int(rng.integers(len(cands)))]
        return np.array([xy[0], xy[1], float(wrap_angle(k * math.pi / 2))])


class CSpacePool:
    """The C-spaces of one map and robot, kept across Worlds with changing object sets: the
    executive builds a new World on every change of the recognized set, and the C-spaces of the
    objects it already knew (with their cached templates) carry over."""

    def __init__(self, grid: GridSpec, occupied: BoolArray, robot_radius: float,
                 config: PlannerConfig | None = None) -> None:
        self.grid = grid
        self.occupied = occupied
        self.robot_radius = robot_radius
        self.config = config or PlannerConfig()
        clearance = self.config.resolved_clearance(grid.cell)
        self._clearance = clearance
        self.disk = CSpace(grid, occupied, Footprint(robot_radius), 1, clearance, self.config.sweep_step)
        self._carry: dict[tuple[float, ...], CSpace] = {}

    def carry(self, size: FloatArray, holding: FloatArray) -> CSpace:
        """The C-space of the robot carrying an object of this size, held at this pose."""
        key = tuple(round(float(v), 9) for v in (*np.ravel(size), *np.ravel(holding)))
        cs = self._carry.get(key)
        if cs is None:
            cs = CSpace(self.grid, self.occupied,
                        Footprint(self.robot_radius, _tuple3(inverse(np.asarray(holding, dtype=np.float64))),
                                  (float(size[0]), float(size[1]))),
                        self.config.n_layers, self._clearance, self.config.sweep_step)
            self._carry[key] = cs
        return cs

    def world(self, ids: Sequence[str], sizes: FloatArray, holdings: FloatArray) -> World:
        """A World of these objects on the pool's map, sharing its C-spaces."""
        sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
        holdings = np.asarray(holdings, dtype=np.float64).reshape(-1, 3)
        carry = [self.carry(s, h) for s, h in zip(sizes, holdings, strict=True)]
        return World(self.grid, self.occupied, self.robot_radius, ids, sizes, holdings, self.config,
                     _shared=(self.disk, carry))


def _polyline_length(poses: FloatArray) -> float:
    d = np.diff(poses[:, :2], axis=0)
    return float(np.sqrt((d * d).sum(axis=1)).sum())


def _tuple3(a: FloatArray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))
