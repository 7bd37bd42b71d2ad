"""Path planning for the driver: the lead's cell decomposition (`subgoal_common.world.World`)
on the map from /map plus the objects the driver knows, with checks and clear refusals.

- `build_world` makes the World of a map and an object set (50-400 ms: the node runs it in a
  worker thread and swaps the result in), and warms the compiled search up.
- `DriverPlanner.plan` checks the goal exactly (inside the map; the robot's footprint, empty or
  carrying, clear of walls, static obstacles and objects), then asks the World for a path
  (`plan_empty`, or `plan_carry` with the carried object's index). A start or goal that the
  cell grid cannot connect (the planner needs `clearance` around the robot, ~3.8 cm on a 5 cm
  grid; a holding pose leaves 5 cm) is moved by at most `rescue_radius` to the nearest pose the
  grid connects whose straight hop is collision free, and the hop is added to the path.
- `plan(..., laser=points)`: laser returns that neither the map nor a known object explains (the
  driver's unknown-obstacle layer, see core) block paths too, each as a LASER_SQUARE square.
- `ObjectBook` is what the driver believes about the objects: perception's latest /objects, the
  carried object moving with the robot, and an object just set down at the pose the driver put
  it (until perception reports a fresh estimate of it).
All poses here are (x, y, theta) in `map`. No rclpy here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray
from subgoal_common.cspace import GridSpec
from subgoal_common.geometry import compose, inverse, point_rect_distance, rect_corners, rect_rect_distance, wrap_angle
from subgoal_common.occupancy import MapGrid
from subgoal_common.statefile import StateError, finite_floats
from subgoal_common.world import Obstacles, PlanStatus, World

FloatArray = NDArray[np.float64]
FAR = -1.0e4  # where an object of the World that is not known any more is parked (off the grid)
HOP_STEP = 0.01  # m between sampled poses of a straight hop
MIN_CLEARANCE = 0.002  # m, the least gap to anything a goal or a hop may have
START_RESCUE_FACTOR = 2.5  # x rescue_radius: how far a start inside a perceived object may look for a way out
PLACED_GRACE_NS = 1_000_000_000  # perception updates this soon after a lowering may predate it
LASER_SQUARE = 0.02  # m, side of the square obstacle a laser point of the unknown-obstacle layer stands for
LASER_NAME = "an obstacle the laser sees (on no map, no known object)"


@dataclass(frozen=True, eq=False)
class KnownObject:
    """An object as the driver knows it: pose in map, size (x, y), holding pose (robot in object frame)."""

    id: str
    pose: FloatArray
    size: FloatArray
    holding: FloatArray

    def with_pose(self, pose: FloatArray) -> KnownObject:
        return KnownObject(self.id, np.asarray(pose, dtype=np.float64), self.size, self.holding)

    def holding_pose(self) -> FloatArray:
        """Where the robot stands to lift this object."""
        return compose(self.pose, self.holding)


def world_key(objects: Sequence[KnownObject]) -> tuple[tuple[str, tuple[float, ...], tuple[float, ...]], ...]:
    """What a World depends on besides the map: ids, sizes and holding poses (not poses)."""
    return tuple(sorted((o.id, tuple(np.round(o.size, 6)), tuple(np.round(o.holding, 6))) for o in objects))


def build_world(grid: MapGrid, robot_radius: float, objects: Sequence[KnownObject]) -> World:
    """The planner's World for a map and an object set (sorted by id), with the search warmed up."""
    objs = sorted(objects, key=lambda o: o.id)
    world = World(
        GridSpec(grid.width, grid.height, grid.cell),
        np.ascontiguousarray(grid.occupied, dtype=bool),
        robot_radius,
        [o.id for o in objs],
        np.array([o.size for o in objs], dtype=np.float64).reshape(-1, 2),
        np.array([o.holding for o in objs], dtype=np.float64).reshape(-1, 3),
    )
    free = np.argwhere(~world.disk.static_blocked[0, 0])
    if len(free) >= 2:  # one query loads the compiled search (numba) here, not in the node's thread
        (r0, q0), (r1, q1) = free[0], free[-1]
        c = grid.cell
        a = np.array([(q0 + 0.5) * c, (r0 + 0.5) * c, 0.0])
        b = np.array([(q1 + 0.5) * c, (r1 + 0.5) * c, 0.0])
        world.plan_empty(a, b, np.full((len(objs), 3), FAR))
    return world


class PlanOutcome(Enum):
    """Why a plan was made or refused."""

    OK = "ok"
    OUTSIDE_MAP = "outside_map"
    GOAL_IN_OBSTACLE = "goal_in_obstacle"
    GOAL_IN_OBJECT = "goal_in_object"
    START_BLOCKED = "start_blocked"
    NO_PATH = "no_path"
    UNKNOWN_LOAD = "unknown_load"


@dataclass(frozen=True)
class DriverPlan:
    """A plan (poses (M, 3) in map from the exact start to the exact goal) or why there is none."""

    outcome: PlanOutcome
    poses: FloatArray
    length: float
    message: str
    carrying: str | None = None

    @property
    def ok(self) -> bool:
        return self.outcome is PlanOutcome.OK


def _length(poses: FloatArray) -> float:
    d = np.diff(poses[:, :2], axis=0)
    return float(np.sqrt((d * d).sum(axis=1)).sum())


def _fmt(p: FloatArray) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f}, {math.degrees(float(p[2])):.1f} deg)"


class Footprint:
    """The robot's outline: a disk, plus the carried object's rectangle rigidly attached."""

    def __init__(self, radius: float, load: KnownObject | None = None) -> None:
        self.radius = radius
        self.load_rel = None if load is None else inverse(load.holding)  # object pose in the robot frame
        self.load_size = None if load is None else load.size
        self.reach = radius
        if load is not None and self.load_rel is not None:
            corners = rect_corners(self.load_rel, load.size)
            self.reach = max(radius, float(np.linalg.norm(corners, axis=-1).max()))

    def clearance(self, pose: FloatArray, obstacles: FloatArray) -> tuple[float, int]:
        """Least distance from the footprint at `pose` to obstacles (K, 4, 2), and which one (-1: none)."""
        if len(obstacles) == 0:
            return math.inf, -1
        d = point_rect_distance(np.asarray(pose[:2], dtype=np.float64)[None, :], obstacles) - self.radius
        if self.load_rel is not None and self.load_size is not None:
            rect = rect_corners(compose(pose, self.load_rel), self.load_size)
            d = np.minimum(d, rect_rect_distance(rect[None], obstacles))
        k = int(np.argmin(d))
        return float(d[k]), k


class DriverPlanner:
    """Plans on one World (one map, one object set) for the poses the objects have now."""

    def __init__(self, grid: MapGrid, robot_radius: float, world: World, rescue_radius: float = 0.06) -> None:
        self.grid = grid
        self.radius = robot_radius
        self.world = world
        self.rescue_radius = rescue_radius
        self.index = {oid: i for i, oid in enumerate(world.ids)}

    # ------------------------------------------------------------------ checks
    def obstacles_near(self, pose: FloatArray, reach: float, objects: Mapping[str, KnownObject],
                       skip: str | None, laser: FloatArray | None = None) -> tuple[FloatArray, list[str]]:
        """Corners (K, 4, 2) of static cells / outside walls near a pose, then objects, then laser
        points (E, 2) within reach; names of each."""
        static = self.grid.occupied_squares_near(float(pose[0]), float(pose[1]), reach)
        names = ["wall or static obstacle"] * len(static)
        objs = [o for o in objects.values() if o.id != skip]
        if objs:
            oc = rect_corners(np.array([o.pose for o in objs]), np.array([o.size for o in objs]))
            static = np.concatenate([static, oc]) if len(static) else oc
            names += [f"object {o.id}" for o in objs]
        if laser is not None and len(laser):
            near = laser[np.hypot(laser[:, 0] - pose[0], laser[:, 1] - pose[1]) <= reach + LASER_SQUARE]
            if len(near):
                lc = rect_corners(np.column_stack([near, np.zeros(len(near))]), np.array([LASER_SQUARE] * 2))
                static = np.concatenate([static, lc.reshape(-1, 4, 2)]) if len(static) else lc.reshape(-1, 4, 2)
                names += [LASER_NAME] * len(near)
        return static, names

    def pose_clearance(self, fp: Footprint, pose: FloatArray, objects: Mapping[str, KnownObject],
                       skip: str | None, laser: FloatArray | None = None) -> tuple[float, str]:
        """Clearance of the footprint at a pose, and what is closest."""
        obs, names = self.obstacles_near(pose, fp.reach + 0.2, objects, skip, laser)
        d, k = fp.clearance(pose, obs)
        return d, (names[k] if k >= 0 else "nothing")

    def hop_clearance(self, fp: Footprint, a: FloatArray, b: FloatArray, objects: Mapping[str, KnownObject],
                      skip: str | None, laser: FloatArray | None = None) -> float:
        """Least clearance along the straight move a -> b (heading of b kept, sampled every cm)."""
        n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / HOP_STEP))
        mid = 0.5 * (np.asarray(a[:2]) + np.asarray(b[:2]))
        obs, _ = self.obstacles_near(np.array([mid[0], mid[1], 0.0]),
                                     fp.reach + 0.5 * math.hypot(b[0] - a[0], b[1] - a[1]) + 0.2, objects, skip,
                                     laser)
        least = math.inf
        for k in range(n + 1):
            f = k / n
            p = np.array([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), b[2]])
            least = min(least, fp.clearance(p, obs)[0])
        return least

    # ------------------------------------------------------------------ planning
    def plan(self, start: FloatArray, goal: FloatArray, objects: Mapping[str, KnownObject],
             carried: str | None = None, laser: FloatArray | None = None) -> DriverPlan:
        """A collision-free path from start to goal among `objects` (the carried one moves with the
        robot) and the `laser` points (E, 2)."""
        laser = np.zeros((0, 2)) if laser is None else np.asarray(laser, dtype=np.float64).reshape(-1, 2)
        start = np.asarray(start, dtype=np.float64)
        goal = np.asarray(goal, dtype=np.float64)
        empty = np.zeros((0, 3))
        if carried is not None and (carried not in self.index or carried not in objects):
            return DriverPlan(PlanOutcome.UNKNOWN_LOAD, empty, 0.0,
                              f"carrying object {carried}, which the driver does not know (no /objects entry): "
                              "its footprint is unknown, lower it first")
        if not self.grid.inside(float(goal[0]), float(goal[1])):
            m = self.grid
            return DriverPlan(PlanOutcome.OUTSIDE_MAP, empty, 0.0,
                              f"goal {_fmt(goal)} is outside the map [{m.origin[0]:g}, {m.origin[0] + m.width:g}] x "
                              f"[{m.origin[1]:g}, {m.origin[1] + m.height:g}]")
        fp = Footprint(self.radius, objects[carried] if carried is not None else None)
        gap, what = self.pose_clearance(fp, goal, objects, carried, laser)
        if gap < MIN_CLEARANCE:
            who = "the robot" if carried is None else f"the robot carrying object {carried}"
            if what.startswith("object"):
                return DriverPlan(PlanOutcome.GOAL_IN_OBJECT, empty, 0.0,
                                  f"goal {_fmt(goal)}: {who} would " + (f"overlap {what} by {-gap:.3f} m" if gap < 0
                                                                       else f"be only {gap:.3f} m from {what}"))
            if what == LASER_NAME:
                return DriverPlan(PlanOutcome.GOAL_IN_OBSTACLE, empty, 0.0,
                                  f"goal {_fmt(goal)}: {who} would " + (f"overlap {what} by {-gap:.3f} m" if gap < 0
                                                                       else f"be only {gap:.3f} m from {what}"))
            inside = self.grid.cell_of(float(goal[0]), float(goal[1]))
            where = "inside" if inside is None or self.grid.occupied[inside] else "too close to"
            return DriverPlan(PlanOutcome.GOAL_IN_OBSTACLE, empty, 0.0,
                              f"goal {_fmt(goal)} is {where} a wall or static obstacle: {who} (radius "
                              f"{self.radius:g} m) would " + (f"overlap it by {-gap:.3f} m" if gap < 0 else
                                                             f"be only {gap:.3f} m from it"))
        state = np.full((len(self.world.ids), 3), FAR)
        for oid, i in self.index.items():
            if oid in objects:
                state[i] = objects[oid].pose
        state = self.grid.to_grid(state)
        which = -1 if carried is None else self.index[carried]
        extra = None
        if len(laser):
            extra = Obstacles(self.grid.to_grid(np.column_stack([laser, np.zeros(len(laser))])),
                              np.full((len(laser), 2), LASER_SQUARE))

        def query(a: FloatArray, b: FloatArray) -> PlanStatus:
            return self._query(which, a, b, state, extra)[0]

        s, g = start, goal
        head: list[FloatArray] = []
        tail: list[FloatArray] = []
        for _ in range(3):
            status, poses = self._query(which, s, g, state, extra)
            if status is PlanStatus.OK:
                break
            if status is PlanStatus.START_BLOCKED and not head:
                moved = self._rescue(fp, s, objects, carried, query, laser=laser)
                radius = self.rescue_radius
                nearest = self.pose_clearance(fp, s, objects, carried, laser)[1]
                far = START_RESCUE_FACTOR * self.rescue_radius
                near_laser = bool(len(laser)) and bool(
                    (np.hypot(laser[:, 0] - s[0], laser[:, 1] - s[1]) <= fp.reach + far).any())
                if moved is None and (nearest.startswith("object") or near_laser):
                    # the robot stands where perception puts an object (the estimate is off: the robot
                    # is really here), or it stalled against something only the laser sees: look farther
                    # for a way out that gets no closer to anything
                    radius = START_RESCUE_FACTOR * self.rescue_radius
                    moved = self._rescue(fp, s, objects, carried, query, radius, laser)
                if moved is None:
                    return DriverPlan(PlanOutcome.START_BLOCKED, empty, 0.0,
                                      f"the robot at {_fmt(start)} is too close to an obstacle for the planner and no "
                                      f"free pose within {radius:g} m is reachable")
                head, s = [start], moved
            elif status is PlanStatus.GOAL_BLOCKED and not tail:
                moved = self._rescue(fp, g, objects, carried, query, laser=laser)
                if moved is None:
                    return DriverPlan(PlanOutcome.NO_PATH, empty, 0.0,
                                      f"goal {_fmt(goal)} is too tight for the planner's cell grid (it needs "
                                      f"{self.world.clearance:.3f} m clearance) and no pose within "
                                      f"{self.rescue_radius:g} m of it connects")
                tail, g = [goal], moved
            else:
                return DriverPlan(PlanOutcome.NO_PATH, empty, 0.0, f"no collision-free path to goal {_fmt(goal)}"
                                  + (f" carrying object {carried}" if carried else "")
                                  + (f" (planned around {len(laser)} laser points of unknown obstacles)"
                                     if len(laser) else ""))
        else:
            return DriverPlan(PlanOutcome.NO_PATH, empty, 0.0, f"no collision-free path to goal {_fmt(goal)}")
        poses = np.vstack([*head, poses, *tail]) if head or tail else poses
        poses = self._simplify_ends(fp, poses, objects, carried, laser)
        return DriverPlan(PlanOutcome.OK, poses, _length(poses), "ok", carried)

    def _query(self, which: int, a: FloatArray, b: FloatArray, state: FloatArray,
               extra: Obstacles | None = None) -> tuple[PlanStatus, FloatArray]:
        ga = self.grid.to_grid(a)
        gb = self.grid.to_grid(b)
        p = (self.world.plan_empty(ga, gb, state, extra=extra) if which < 0
             else self.world.plan_carry(which, ga, gb, state, extra=extra))
        return p.status, (self.grid.from_grid(p.poses) if p.ok else np.zeros((0, 3)))

    def _rescue(self, fp: Footprint, pose: FloatArray, objects: Mapping[str, KnownObject], carried: str | None,
                query: Callable[[FloatArray, FloatArray], PlanStatus],
                radius: float | None = None, laser: FloatArray | None = None) -> FloatArray | None:
        """The nearest pose (same heading, within `radius`, default rescue_radius) that the grid connects,
        reached by a hop that keeps MIN_CLEARANCE (or, from a pose already closer than that, gets no closer)."""
        step = 0.01
        rings = math.floor((self.rescue_radius if radius is None else radius) / step + 1e-9)
        # the hop may start in contact (a robot stopped against something) but must not get closer
        need = min(MIN_CLEARANCE, self.pose_clearance(fp, pose, objects, carried, laser)[0] - 1e-4)
        for k in range(1, rings + 1):
            r = k * step
            n = max(8, math.ceil(2.0 * math.pi * r / 0.006))
            for j in range(n):
                a = 2.0 * math.pi * j / n
                cand = np.array([pose[0] + r * math.cos(a), pose[1] + r * math.sin(a), pose[2]])
                if not self.grid.inside(float(cand[0]), float(cand[1])):
                    continue
                if query(cand, cand) is not PlanStatus.OK:
                    continue
                if self.hop_clearance(fp, pose, cand, objects, carried, laser) >= need:
                    return cand
        return None

    def _simplify_ends(self, fp: Footprint, poses: FloatArray, objects: Mapping[str, KnownObject],
                       carried: str | None, laser: FloatArray | None = None) -> FloatArray:
        """Drop hops to cell centres next to the start (goal) while going straight is as safe as
        standing at the start (goal) is, up to the planner's clearance."""
        limit = self.world.clearance
        for end in (0, 1):
            for _ in range(3):
                if len(poses) < 3:
                    break
                a, mid, b = (poses[0], poses[1], poses[2]) if end == 0 else (poses[-1], poses[-2], poses[-3])
                if carried is not None and not (abs(a[2] - mid[2]) < 1e-9 and abs(mid[2] - b[2]) < 1e-9):
                    break  # a carried hop that turns: keep the planner's geometry
                here = self.pose_clearance(fp, a, objects, carried, laser)[0]
                need = min(limit, here) - 0.001
                if self.hop_clearance(fp, a, np.array([b[0], b[1], a[2]]), objects, carried, laser) < need:
                    break
                poses = np.delete(poses, 1 if end == 0 else len(poses) - 2, axis=0)
        return poses


class ObjectBook:
    """The objects the driver knows: perception's latest estimates, the carried object moving with the
    robot, and an object the driver set down, at the pose it set it down (until perception reports a
    new estimate of it, received at least PLACED_GRACE_NS after the lowering)."""

    def __init__(self) -> None:
        self.perceived: dict[str, KnownObject] = {}
        self.carried: str | None = None
        self._placed: dict[str, tuple[FloatArray, FloatArray | None, int]] = {}  # id -> (pose, perceived, t)

    def set_perceived(self, objects: Sequence[KnownObject], now_ns: int) -> None:
        """Perception's full set (one /objects message)."""
        new = {o.id: o for o in objects}
        for oid, (_pose, seen, t) in list(self._placed.items()):
            cur = new.get(oid)
            if cur is None or now_ns - t < PLACED_GRACE_NS:
                continue
            if seen is None or not np.allclose(cur.pose, seen, atol=1e-6):
                del self._placed[oid]  # a fresh estimate after the lowering: trust perception again
        self.perceived = new

    def placed_state(self) -> dict[str, Any]:
        """The objects this driver set down (id -> pose, perception's pose then, time): restart state."""
        return {oid: {"pose": [float(v) for v in pose], "seen": None if seen is None else [float(v) for v in seen],
                      "t": int(t)} for oid, (pose, seen, t) in self._placed.items()}

    def restore_placed(self, state: Mapping[str, Any]) -> None:
        """`placed_state` back; StateError naming the first unusable entry."""
        placed: dict[str, tuple[FloatArray, FloatArray | None, int]] = {}
        for oid, e in state.items():
            if not isinstance(e, dict) or not isinstance(e.get("t"), int):
                raise StateError(f"driver state placed[{oid!r}]: {e!r} is not a placed object")
            pose = np.array(finite_floats(e.get("pose"), 3, f"driver state placed[{oid!r}].pose"))
            seen = None if e.get("seen") is None else np.array(
                finite_floats(e.get("seen"), 3, f"driver state placed[{oid!r}].seen"))
            placed[str(oid)] = (pose, seen, int(e["t"]))
        self._placed = placed

    def lifted(self, object_id: str) -> None:
        self.carried = object_id
        self._placed.pop(object_id, None)

    def lowered(self, robot_pose: FloatArray, now_ns: int) -> FloatArray | None:
        """The carried object was set down with the robot at `robot_pose`: remember where (returned)."""
        oid, self.carried = self.carried, None
        if oid is None or oid not in self.perceived:
            return None
        obj = self.perceived[oid]
        pose = compose(robot_pose, inverse(obj.holding))
        self._placed[oid] = (pose, obj.pose.copy(), now_ns)
        return pose

    def current(self, robot_pose: FloatArray | None) -> dict[str, KnownObject]:
        """Every known object at its best pose now (the carried one at the robot's holding offset)."""
        out: dict[str, KnownObject] = {}
        for oid, obj in self.perceived.items():
            if oid == self.carried and robot_pose is not None:
                out[oid] = obj.with_pose(compose(robot_pose, inverse(obj.holding)))
            elif oid in self._placed:
                out[oid] = obj.with_pose(self._placed[oid][0])
            else:
                out[oid] = obj
        return out


def moved_objects(before: Mapping[str, KnownObject], after: Mapping[str, KnownObject], dist: float,
                  skip: str | None = None) -> list[str]:
    """Ids that appeared, disappeared or moved more than `dist` m (or 0.05 rad) between two sets."""
    out = sorted(set(before) ^ set(after))
    for oid in set(before) & set(after):
        if oid == skip:
            continue
        a, b = before[oid].pose, after[oid].pose
        turn = abs(wrap_angle(float(a[2] - b[2])))
        if math.hypot(a[0] - b[0], a[1] - b[1]) > dist or turn > 0.05:
            out.append(oid)
    return sorted(out)
