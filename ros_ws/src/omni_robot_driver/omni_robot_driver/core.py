"""The driver's behaviour without ROS: inputs in, commands and reports out.

`DriverCore` owns the localiser, the known objects, the planner and the path follower, and runs
the goal life cycle:

- a goal is planned at once (or as soon as the map and the planner's World are ready: state
  active, "waiting for the map"); a refused plan gives state "refused" with the planner's reason;
- while active, `tick` (the control timer) follows the path. It replans when the known objects
  change (an object appears or moves more than `object_move_threshold`, at most every
  `replan_interval`) or a new World was built; a failed replan gives "blocked". It watches
  progress: no progress for `stall_timeout` replans, then gives "blocked" (up to MAX_STALL_REPLANS
  replans while each stall's scan shows obstacles the layer did not have). A stall's replan
  plans around what the newest scan sees near the robot that neither the map nor a known object
  explains (the unknown-obstacle layer: an object perception has put in the wrong place, or one it
  has not reported), and later plans keep those points for `unknown_obstacle_keep`;
- "reached" when the follower is within tolerance; "aborted" on cancel or a newer goal;
- lift/lower results switch planning between the empty and the carrying footprint.

The node feeds it messages already converted (`conversions`) and publishes what it returns;
the closed-loop tests feed it a SimWorld directly, so both run this same code. Times are integer
nanoseconds of the (sim) clock.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from subgoal_common.geometry import compose, point_rect_distance, rect_corners, wrap_angle
from subgoal_common.occupancy import MapGrid
from subgoal_common.statefile import StateError, finite_floats
from subgoal_common.world import World

from .control import Command, ControlSettings, HeadingMode, PathFollower, Phase
from .goals import Goal, GoalState, ProgressMonitor, Status
from .localization import Localizer, LocalizerSettings, MatchSettings, ScanMatcher, ScanOutcome, ScanUpdate, transform
from .localization import SignedDistanceField as Sdf
from .params import DriverParams
from .planning import (
    LASER_SQUARE,
    DriverPlan,
    DriverPlanner,
    Footprint,
    KnownObject,
    ObjectBook,
    PlanOutcome,
    moved_objects,
    world_key,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
STOP_TICKS = 3  # zero commands sent after a goal ends (then silence: the sim's watchdog holds the base)
MAX_SCAN_WAIT_NS = 500_000_000  # a scan waiting this long for its odometry is dropped
UNKNOWN_SCAN_AGE_NS = 1_000_000_000  # a stall looks at the newest scan only if it is this recent
UNKNOWN_LATTICE = 0.01  # m: one unknown-obstacle point is kept per lattice cell of this size
UNKNOWN_NEW = 0.03  # m: a point this far from every point of the layer is new (the laser's noise is ~1 cm)
UNKNOWN_LIFT_MARGIN = 0.15  # m: layer points this close to an object as believed go with it when it is lifted
CLUSTER_MIN = 3  # an unknown obstacle on the path needs returns with this many others ...
CLUSTER_RADIUS = 0.05  # m ... this close, in the same scan
PATH_CHECK_STEP = 0.05  # m between the path poses checked against a new scan's unknown obstacles
RESTART_LOAD_WAIT_NS = 20_000_000_000  # a restarted driver's goal waits this long (sim) for its load's footprint
MAX_STALL_REPLANS = 3  # replans of one goal after stalls (the first always; later ones when the laser shows more)

ALREADY_CARRYING = "refused: already carrying object "  # the simulator's refusal of a second lift

@dataclass(frozen=True)
class CoreConfig:
    """Everything DriverCore needs, derived from the parameters and the scenario."""

    robot_radius: float
    initial_pose: tuple[float, float, float]
    control: ControlSettings
    carry_control: ControlSettings
    match: MatchSettings
    localizer: LocalizerSettings
    stall_timeout_ns: int
    stall_distance: float
    replan_interval_ns: int
    object_move_threshold: float
    rescue_radius: float
    unknown_range: float
    unknown_margin: float
    unknown_keep_ns: int
    unknown_ahead: bool  # replan at once on unexplained returns ahead (else only at a stall)
    unknown_path_margin: float  # m: with unknown_ahead, returns this close to the footprint ahead are in the way
    pose_timeout_ns: int
    status_period_ns: int
    stall_ticks: int  # control ticks without progress a stall needs besides the time (half the nominal)

    @classmethod
    def from_params(cls, p: DriverParams, robot_radius: float, initial_pose: Sequence[float]) -> CoreConfig:
        control = ControlSettings(
            max_speed=p.max_speed, max_angular_speed=p.max_angular_speed, max_accel=p.max_accel,
            max_angular_accel=p.max_angular_accel, position_gain=p.position_gain, heading_gain=p.heading_gain,
            cross_track_gain=p.cross_track_gain, corner_deviation=p.corner_deviation, min_speed=p.min_speed,
            goal_tolerance_xy=p.goal_tolerance_xy, goal_tolerance_yaw=p.goal_tolerance_yaw,
            period=1.0 / p.control_rate)
        return cls(
            robot_radius=robot_radius,
            initial_pose=(float(initial_pose[0]), float(initial_pose[1]), float(initial_pose[2])),
            control=control,
            carry_control=replace(control, max_speed=p.carry_max_speed,
                                  corner_deviation=min(p.corner_deviation, 0.01)),
            match=MatchSettings(sigma=p.scan_sigma, gate=p.scan_gate, min_points=p.scan_min_points,
                                effective_points=p.scan_effective_points, max_correction=p.scan_max_correction),
            localizer=LocalizerSettings(odom_noise_per_m=p.odom_noise_per_m, odom_noise_per_rad=p.odom_noise_per_rad,
                                        object_margin=p.scan_object_margin, init_search_xy=p.init_search_xy,
                                        init_search_yaw=p.init_search_yaw),
            stall_timeout_ns=round(p.stall_timeout * 1e9),
            stall_distance=p.stall_distance,
            replan_interval_ns=round(p.replan_interval * 1e9),
            object_move_threshold=p.object_move_threshold,
            rescue_radius=p.rescue_radius,
            unknown_range=p.unknown_obstacle_range,
            unknown_margin=p.unknown_obstacle_margin,
            unknown_keep_ns=round(p.unknown_obstacle_keep * 1e9),
            unknown_ahead=p.unknown_ahead,
            unknown_path_margin=p.unknown_path_margin,
            pose_timeout_ns=round(p.pose_timeout * 1e9),
            status_period_ns=round(1e9 / p.status_rate),
            stall_ticks=max(1, round(0.5 * p.stall_timeout * p.control_rate)),
        )


@dataclass(frozen=True)
class WorldRequest:
    """The World the core wants built: map, robot radius and objects; `key` identifies it."""

    key: tuple[object, ...]
    grid: MapGrid
    robot_radius: float
    objects: tuple[KnownObject, ...]


@dataclass
class Output:
    """What to publish after an input: a command (None: nothing), reports, a new path."""

    cmd: tuple[float, float, float] | None = None
    statuses: list[Status] = field(default_factory=list)
    path: FloatArray | None = None
    log: list[str] = field(default_factory=list)
    warnings: list[tuple[str, str]] = field(default_factory=list)  # (kind, text): the node throttles per kind

    def merge(self, other: Output) -> Output:
        self.cmd = other.cmd if other.cmd is not None else self.cmd
        self.statuses += other.statuses
        self.path = other.path if other.path is not None else self.path
        self.log += other.log
        self.warnings += other.warnings
        return self


def _same_goal(a: Goal, b: Goal) -> bool:
    """The same stamp and (to 1 mm / 1 mrad) the same pose: one goal sent twice."""
    return a.stamp == b.stamp and bool(np.allclose(a.pose, b.pose, atol=1e-3))


def _clustered(pts: FloatArray) -> FloatArray:
    """The returns with at least CLUSTER_MIN others within CLUSTER_RADIUS: a surface (an object's face
    gives a return every ~1 cm at 1 m), not the laser's noise past a wall's margin (single returns)."""
    if len(pts) <= CLUSTER_MIN:
        return np.zeros((0, 2))
    d = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    return np.asarray(pts[(d <= CLUSTER_RADIUS).sum(axis=1) - 1 >= CLUSTER_MIN], dtype=np.float64)


def _path_samples(poses: FloatArray, step: float) -> FloatArray:
    """Poses along a polyline at most `step` apart (heading interpolated, as the follower turns)."""
    out = [poses[:1]]
    for a, b in itertools.pairwise(poses):
        n = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step))
        f = np.arange(1, n + 1)[:, None] / n
        turn = wrap_angle(float(b[2] - a[2]))
        out.append(np.column_stack([a[0] + f[:, 0] * (b[0] - a[0]), a[1] + f[:, 0] * (b[1] - a[1]),
                                    a[2] + f[:, 0] * turn]))
    return np.vstack(out)


def _lattice_firsts(pts: FloatArray) -> NDArray[np.int64]:
    """Indices of the first point in each UNKNOWN_LATTICE cell."""
    _, first = np.unique(np.floor(pts / UNKNOWN_LATTICE).astype(np.int64), axis=0, return_index=True)
    return np.sort(first)


def _thinned(pts: FloatArray) -> FloatArray:
    """One point per UNKNOWN_LATTICE cell (the first), so a surface seen twice is not doubled."""
    return pts[_lattice_firsts(pts)] if len(pts) else pts


@dataclass
class _Active:
    """The goal being driven to."""

    goal: Goal
    plan: DriverPlan | None = None
    follower: PathFollower | None = None
    plan_objects: dict[str, KnownObject] = field(default_factory=dict)
    planned_ns: int = 0
    stall_replans: int = 0
    around_unknown: str = ""  # why the plan in use ignores the unknown-obstacle layer (empty: it does not)
    last_status_ns: int = -(10**18)
    last_cmd: Command | None = None
    stall: ProgressMonitor | None = None
    checked_scan_ns: int = -1  # the newest scan looked at for unknown obstacles on the path


class DriverCore:
    """The driver's state machine (see the module docstring)."""

    def __init__(self, cfg: CoreConfig) -> None:
        self.cfg = cfg
        self.grid: MapGrid | None = None
        self.localizer: Localizer | None = None
        self.book = ObjectBook()
        self.planner: DriverPlanner | None = None
        self._world_key: tuple[object, ...] | None = None
        self._world_fresh = False
        self.active: _Active | None = None
        self._final: tuple[Goal, Status] | None = None  # the last goal that ended, and how
        self._stop_ticks = 0
        self._pending_scan: tuple[int, FloatArray] | None = None
        self._early_odom: list[tuple[int, FloatArray]] = []
        self.last_scan: ScanUpdate | None = None
        self._scan_points: tuple[int, FloatArray, FloatArray] | None = None  # newest scan: stamp, pose, points
        self._unknown = np.zeros((0, 2))  # the unknown-obstacle layer: points (E, 2) in map ...
        self._unknown_ns = np.zeros(0, dtype=np.int64)  # ... and when each was seen
        self.now_ns = 0
        self._twist = (0.0, 0.0, 0.0)  # measured body velocity of the newest odometry
        self._load_wait_until = 0  # a restart with a load: its goal waits for /objects until then (ns)

    # ------------------------------------------------------------------ restart
    def snapshot(self) -> dict[str, Any]:
        """What a restarted driver needs and cannot learn again from the graph (docs/restart.md): the
        map->odom correction (the odometry runs on in the simulator: a driver started afresh at the
        scenario's start would be off by all the drift corrected so far), the object on the lift
        (the simulator holds it; planning without its footprint would drive it into things), the goal
        in flight (its commander waits for that goal's status) or the last one that ended, and the
        objects this driver set down (at the pose it set them down)."""
        loc = self.localizer
        map_odom = loc.map_odom if loc is not None else np.array(self.cfg.initial_pose)
        final = None
        if self._final is not None:
            goal, st = self._final
            final = {"stamp": goal.stamp, "pose": [float(v) for v in goal.pose], "state": st.state.value,
                     "remaining_m": float(st.remaining_m) if math.isfinite(st.remaining_m) else -1.0,
                     "message": st.message}
        active = None
        if self.active is not None:
            active = {"stamp": self.active.goal.stamp, "pose": [float(v) for v in self.active.goal.pose]}
        return {"map_odom": [float(v) for v in map_odom], "carried": self.book.carried, "active": active,
                "final": final, "placed": self.book.placed_state()}

    @staticmethod
    def restarted_pose(state: dict[str, Any]) -> tuple[float, float, float]:
        """The map->odom correction of a snapshot: the initial pose of the restarted driver's localiser."""
        x, y, th = finite_floats(state.get("map_odom"), 3, "driver state map_odom")
        return (x, y, th)

    def restore(self, state: dict[str, Any], now_ns: int) -> Output:
        """Take a snapshot back (a core made with `restarted_pose` as its initial pose): the load, the
        placed objects, the last finished goal, and the goal in flight, driven on (planned as soon as
        the map and the planner are there). StateError naming the first unusable field."""
        carried = state.get("carried")
        if carried is not None and not isinstance(carried, str):
            raise StateError(f"driver state carried: {carried!r} is not an object id")
        goals: dict[str, Goal | None] = {}
        for name in ("active", "final"):
            g = state.get(name)
            if g is None:
                goals[name] = None
                continue
            if not isinstance(g, dict) or not isinstance(g.get("stamp"), str):
                raise StateError(f"driver state {name}: {g!r} is not a goal")
            goals[name] = Goal(g["stamp"], np.array(finite_floats(g.get("pose"), 3, f"driver state {name}.pose")))
        final_goal = goals["final"]
        if final_goal is not None:
            f = state["final"]
            try:
                st = Status(final_goal.stamp, GoalState(f.get("state")),
                            finite_floats([f.get("remaining_m")], 1, "driver state final.remaining_m")[0],
                            str(f.get("message", "")))
            except ValueError as exc:
                raise StateError(f"driver state final: {exc}") from None
            self._final = (final_goal, st)
        self.book.restore_placed(state.get("placed") or {})
        out = Output()
        if carried is not None:
            self.book.lifted(carried)
            self._load_wait_until = now_ns + RESTART_LOAD_WAIT_NS
            out.log.append(f"restarted carrying object {carried}: planning with its footprint")
        active = goals["active"]
        if active is not None:
            out.merge(self.on_goal(active, now_ns))
            out.log.append(f"restarted with goal {active.stamp} in flight: driving on to it")
        return out

    def _awaiting_load(self, now_ns: int) -> bool:
        """After a restart with a load: its footprint comes with /objects and a World built with it; a
        goal planned before (a planner of the map alone) would be refused as carrying an unknown load."""
        carried = self.book.carried
        if carried is None or now_ns >= self._load_wait_until:
            return False
        return carried not in self.book.perceived or self.planner is None or carried not in self.planner.index

    # ------------------------------------------------------------------ map and world
    def set_map(self, grid: MapGrid) -> None:
        """A (new) static map: localise and plan on it (the map->odom correction is kept)."""
        first = self.localizer is None
        matcher = ScanMatcher(Sdf(grid), self.cfg.match)
        if first:
            self.localizer = Localizer(matcher, np.array(self.cfg.initial_pose), self.cfg.localizer)
            for stamp, pose in self._early_odom:
                self.localizer.add_odometry(stamp, pose)
            self._early_odom.clear()
        else:
            assert self.localizer is not None
            self.localizer.matcher = matcher
        self.grid = grid
        self.planner = None
        self._world_key = None

    def world_request(self) -> WorldRequest | None:
        """The World to build for the map and the known object set, if the current one is not it."""
        if self.grid is None:
            return None
        objects = tuple(sorted(self.book.perceived.values(), key=lambda o: o.id))
        key = (id(self.grid), world_key(objects))
        if key == self._world_key:
            return None
        return WorldRequest(key, self.grid, self.cfg.robot_radius, objects)

    def set_world(self, request: WorldRequest, world: World) -> Output:
        """Install a World built for `request` (ignored if the map changed since)."""
        if self.grid is None or request.grid is not self.grid:
            return Output()
        self.planner = DriverPlanner(self.grid, self.cfg.robot_radius, world, self.cfg.rescue_radius)
        self._world_key = request.key
        self._world_fresh = True
        return Output(log=[f"planner ready: {len(world.ids)} objects ({', '.join(world.ids) or 'none'})"])

    # ------------------------------------------------------------------ sensors
    def on_odom(self, stamp_ns: int, odom_pose: FloatArray, twist: Sequence[float] = (0.0, 0.0, 0.0),
                ) -> tuple[FloatArray | None, ScanUpdate | None]:
        """An odometry pose and measured body twist: returns the localised pose at its stamp (None
        before the map) and the result of a waiting scan that could now be matched."""
        self._twist = (float(twist[0]), float(twist[1]), float(twist[2]))
        if self.localizer is None:
            self._early_odom = [*self._early_odom[-199:], (stamp_ns, np.asarray(odom_pose, dtype=np.float64))]
            return None, None
        pose = self.localizer.add_odometry(stamp_ns, odom_pose)
        update = None
        if self._pending_scan is not None and self._pending_scan[0] <= stamp_ns:
            t, pts = self._pending_scan
            self._pending_scan = None
            update = self.on_scan(t, pts)
        return pose, update

    def on_scan(self, stamp_ns: int, points: FloatArray) -> ScanUpdate:
        """A scan (points (N, 2) in base_link): correct the localisation (or wait for its odometry)."""
        if self.localizer is None:
            return ScanUpdate(ScanOutcome.STALE)
        update = self.localizer.add_scan(stamp_ns, points, self._obstacle_corners())
        if update.outcome is ScanOutcome.WAIT:
            latest = self.localizer.latest
            if latest is None or stamp_ns - latest[0] < MAX_SCAN_WAIT_NS:
                self._pending_scan = (stamp_ns, points)
            else:
                update = ScanUpdate(ScanOutcome.STALE)
        else:
            self.last_scan = update
            if update.pose is not None:
                self._scan_points = (stamp_ns, update.pose, np.asarray(points, dtype=np.float64).reshape(-1, 2))
        return update

    def _obstacle_corners(self) -> FloatArray | None:
        objs = list(self.book.current(self.pose()).values())
        if not objs:
            return None
        return rect_corners(np.array([o.pose for o in objs]), np.array([o.size for o in objs]))

    def pose(self) -> FloatArray | None:
        """The newest localised pose, or None before odometry and map."""
        if self.localizer is None:
            return None
        latest = self.localizer.latest
        return None if latest is None else latest[1]

    def pose_stamp(self) -> int | None:
        if self.localizer is None or self.localizer.latest is None:
            return None
        return self.localizer.latest[0]

    def on_objects(self, objects: Sequence[KnownObject], now_ns: int) -> None:
        """Perception's full object set (one /objects message)."""
        self.book.set_perceived(objects, now_ns)

    # ------------------------------------------------------------------ unknown obstacles
    def see_unknown(self, now_ns: int) -> int:
        """Add the newest scan's returns within `unknown_range` of the robot that no wall or known
        object explains to the unknown-obstacle layer; how many are new (UNKNOWN_LATTICE cells the
        layer did not have)."""
        return self.add_unknown(self._unexplained_scan(now_ns), now_ns)

    def _unexplained_scan(self, now_ns: int) -> FloatArray:
        """The newest scan's returns (map, (E, 2)) within `unknown_range` that no wall or known object explains."""
        cfg = self.cfg
        none = np.zeros((0, 2))
        if cfg.unknown_range <= 0 or self._scan_points is None or self.localizer is None:
            return none
        stamp, pose, points = self._scan_points
        if now_ns - stamp > UNKNOWN_SCAN_AGE_NS or len(points) == 0:
            return none
        pts = transform(points, pose)
        pts = pts[np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]) <= cfg.unknown_range]
        if len(pts):
            wall, _grad, valid = self.localizer.matcher.sdf.lookup(pts)
            pts = pts[valid & (wall > cfg.unknown_margin)]
        return np.asarray(pts[~self._explained(pts)], dtype=np.float64)

    def _unknown_on_path(self, now_ns: int, pose: FloatArray) -> int:
        """Issue 17: the core plans with the recognized objects only, and an object not recognized yet
        may stand on the way (on a ring of objects, every way passes one). Rather than drive into it
        and replan only after `stall_timeout` without progress, look at every new scan: returns no wall
        or known object explains that come within `unknown_path_margin` of the footprint along the
        rest of the path go into the unknown-obstacle layer (how many are new is returned, 0: nothing
        on the way), and the caller replans around them (the layer still never closes a way).

        Off by default (`unknown_ahead`). On field3 the core's way around the lower wall passes C, not
        recognized yet, closer than the planner's clearance without touching it, and every check fired
        there, with the clearance as the margin and with 1 cm alike (12 replans in one run, also on
        returns that remained unexplained once every object was known); replanning around the part of
        C the laser had seen made the first carry slower (89 s and 76 s blocked, against 63 s without
        the check) and `benchmarks/bench_graph.py --scenario field3 --runs 4` fell from 4 of 4 runs
        (39.7 m mean) to 1 of 4 (43.5 m). With it off a return in the way is handled at a stall, as
        before. The closed-loop test of an object not recognized yet on the ring switches it on.
        """
        act = self.active
        if (not self.cfg.unknown_ahead or act is None or act.plan is None or act.follower is None
                or self.planner is None or self._scan_points is None or self._scan_points[0] <= act.checked_scan_ns):
            return 0
        act.checked_scan_ns = self._scan_points[0]
        if act.last_cmd is not None and act.last_cmd.phase is not Phase.FOLLOW:
            return 0  # turning in place or on the final approach: the plan's end, nothing to go around
        if act.around_unknown:
            return 0  # the plan in use already failed with the layer: more points cannot open a way
        pts = _clustered(self._unexplained_scan(now_ns))
        if len(pts) == 0:
            return 0
        ends = [leg.b for leg in act.follower.legs[act.follower.leg:]]  # the rest of the path, from the pose
        poses = _path_samples(np.vstack([pose[None], *ends]), PATH_CHECK_STEP)
        carried = self.book.carried
        load = self.book.current(pose).get(carried) if carried is not None else None
        fp = Footprint(self.cfg.robot_radius, load)
        # each return stands for a LASER_SQUARE square, as in the planner: within the margin of the
        # footprint (disk, and the load's rectangle) at some path pose, it is in the way
        need = self.cfg.unknown_path_margin + 0.5 * LASER_SQUARE
        d = np.hypot(pts[:, None, 0] - poses[None, :, 0], pts[:, None, 1] - poses[None, :, 1]) - fp.radius
        if fp.load_rel is not None and fp.load_size is not None:
            rects = rect_corners(np.array([compose(q, fp.load_rel) for q in poses]), fp.load_size)
            d = np.minimum(d, point_rect_distance(pts[:, None, :], rects[None, :, :, :]))
        hit = (d < need).any(axis=1)
        if not hit.any():
            return 0
        return self.add_unknown(pts[hit], now_ns)

    def add_unknown(self, points: FloatArray, now_ns: int) -> int:
        """Put map points (E, 2) into the unknown-obstacle layer, seen at `now_ns`; how many are new
        (farther than UNKNOWN_NEW from every point it had: the same surface seen again is not new)."""
        pts = _thinned(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        old = self.unknown_points(now_ns)
        if len(pts) == 0:
            return 0
        new = len(pts)
        if len(old):
            d = np.hypot(pts[:, None, 0] - old[None, :, 0], pts[:, None, 1] - old[None, :, 1]).min(axis=1)
            new = int((d > UNKNOWN_NEW).sum())
        # the new points first: they win (and refresh) the lattice cells they share with older ones
        both = np.concatenate([pts, old])
        when = np.concatenate([np.full(len(pts), now_ns, dtype=np.int64), self._unknown_ns])
        first = _lattice_firsts(both)
        self._unknown, self._unknown_ns = both[first], when[first]
        return new

    def unknown_points(self, now_ns: int) -> FloatArray:
        """The unknown-obstacle layer now: points seen within `unknown_keep` that no known object
        explains (an object reported since, or its estimate corrected, takes its points away)."""
        if len(self._unknown):
            keep = (now_ns - self._unknown_ns <= self.cfg.unknown_keep_ns) & ~self._explained(self._unknown)
            self._unknown, self._unknown_ns = self._unknown[keep], self._unknown_ns[keep]
        return self._unknown

    def _forget_unknown_near(self, object_id: str) -> None:
        """An object lifted: layer points next to where it was believed go (they were likely its true
        surface, off the estimate; they would stay behind as phantoms)."""
        obj = self.book.current(self.pose()).get(object_id)
        if obj is None or len(self._unknown) == 0:
            return
        d = point_rect_distance(self._unknown, rect_corners(obj.pose, obj.size)[None])
        keep = d > UNKNOWN_LIFT_MARGIN
        self._unknown, self._unknown_ns = self._unknown[keep], self._unknown_ns[keep]

    def _explained(self, pts: FloatArray) -> BoolArray:
        """Which points lie within `unknown_margin` of a known object (the carried one at the lift)."""
        objs = list(self.book.current(self.pose()).values())
        if not objs or len(pts) == 0:
            return np.zeros(len(pts), dtype=bool)
        corners = rect_corners(np.array([o.pose for o in objs]), np.array([o.size for o in objs]))
        d = point_rect_distance(pts[:, None, :], corners[None, :, :, :])
        return np.asarray((d <= self.cfg.unknown_margin).any(axis=1))

    # ------------------------------------------------------------------ goals
    def on_goal(self, goal: Goal, now_ns: int) -> Output:
        """A new goal: pre-empt the current one, plan (or wait for the planner)."""
        self.now_ns = now_ns
        out = Output()
        # a goal is keyed by its stamp: the same goal sent again (a commander that missed our status)
        # is not a new goal; it gets the current status and changes nothing
        if self.active is not None and _same_goal(self.active.goal, goal):
            act = self.active
            remaining = act.last_cmd.remaining if act.last_cmd is not None else (
                act.plan.length if act.plan is not None else math.nan)
            return Output(statuses=[Status(goal.stamp, GoalState.ACTIVE, remaining, "repeated goal: already active")])
        if self.active is None and self._final is not None and _same_goal(self._final[0], goal):
            return Output(statuses=[self._final[1]])
        if self.active is not None:
            out.merge(self._finish(GoalState.ABORTED, f"pre-empted by goal {goal.stamp}"))
        self.active = _Active(goal)
        if self.planner is None or self.pose() is None:
            what = "the map" if self.grid is None else ("odometry" if self.pose() is None else "the planner")
            out.statuses.append(Status(goal.stamp, GoalState.ACTIVE, math.nan, f"waiting for {what}"))
            return out
        return out.merge(self._plan_active(initial=True))

    def refuse(self, stamp: str, reason: str) -> Output:
        """A goal message that could not be read: report it refused (the current goal goes on)."""
        return Output(statuses=[Status(stamp, GoalState.REFUSED, 0.0, reason)])

    def cancel(self, now_ns: int) -> tuple[bool, str, Output]:
        """Drop the current goal (aborted) and stop."""
        self.now_ns = now_ns
        if self.active is None:
            return False, "no active goal", Output()
        stamp = self.active.goal.stamp
        return True, f"cancelled goal {stamp}", self._finish(GoalState.ABORTED, "cancelled")

    def _plan_active(self, initial: bool, why: str = "") -> Output:
        """(Re)plan the active goal from the current pose; refuse/block it on failure."""
        act = self.active
        assert act is not None and self.planner is not None
        pose = self.pose()
        assert pose is not None
        objects = self.book.current(pose)
        laser = self.unknown_points(self.now_ns)
        plan = self.planner.plan(pose, act.goal.pose, objects, self.book.carried, laser)
        act.around_unknown = ""
        if not plan.ok and len(laser):
            # the layer may only open a way, never close one: the robot stalled against the obstacle (its
            # start may lie in the layer's margin) or the way around is shut; plan as without it
            plain = self.planner.plan(pose, act.goal.pose, objects, self.book.carried)
            if plain.ok:
                act.around_unknown = plan.message
            plan = plain  # failing both ways, the failure without the layer is the one to report
        self._world_fresh = False
        act.planned_ns = self.now_ns
        act.plan_objects = objects
        if not plan.ok:
            if not initial and plan.outcome is PlanOutcome.START_BLOCKED and act.follower is not None:
                return Output(warnings=[("replan_start", f"replanning ({why}) failed at the start, following the "
                                         f"old path: {plan.message}")])
            state = GoalState.REFUSED if initial else GoalState.BLOCKED
            prefix = "" if initial else f"replanning after {why} failed: "
            return self._finish(state, prefix + plan.message, remaining=0.0 if initial else None)
        carrying = self.book.carried is not None
        velocity = act.follower.velocity if act.follower is not None else (0.0, 0.0, 0.0)
        act.plan = plan
        act.follower = PathFollower(plan.poses, HeadingMode.PATH if carrying else HeadingMode.FREE,
                                    self.cfg.carry_control if carrying else self.cfg.control, velocity)
        act.stall = ProgressMonitor(self.cfg.stall_timeout_ns, self.cfg.stall_distance, self.cfg.stall_ticks)
        load = f" carrying object {self.book.carried}" if carrying else ""
        text = f"following a {plan.length:.2f} m path{load}" + (f" (replanned: {why})" if why else "")
        if act.around_unknown:
            text += " without the laser's unknown obstacles (no way around them)"
        status = Status(act.goal.stamp, GoalState.ACTIVE, plan.length, text)
        act.last_status_ns = self.now_ns
        return Output(statuses=[status], path=plan.poses)

    def _finish(self, state: GoalState, message: str, remaining: float | None = None) -> Output:
        act = self.active
        assert act is not None
        if remaining is None:
            remaining = act.last_cmd.remaining if act.last_cmd is not None else (
                act.plan.length if act.plan is not None else 0.0)
        self.active = None
        self._stop_ticks = STOP_TICKS
        final = Status(act.goal.stamp, state, remaining, message)
        self._final = (act.goal, final)
        return Output(cmd=(0.0, 0.0, 0.0), statuses=[final])

    # ------------------------------------------------------------------ lift
    def lift_refusal(self, lift: bool) -> str | None:
        """Why the driver refuses a lift/lower request itself (None: pass it to the simulator)."""
        if self.active is not None:
            return (f"refused by the driver: goal {self.active.goal.stamp} is active (wait for it or cancel it "
                    f"before {'lifting' if lift else 'lowering'})")
        return None

    def lift_done(self, lift: bool, success: bool, message: str, now_ns: int) -> list[str]:
        """The simulator answered a lift (message = object id) or lower request."""
        self.now_ns = now_ns
        held = message[len(ALREADY_CARRYING):].strip() if message.startswith(ALREADY_CARRYING) else ""
        if lift and not success and held and self.book.carried != held:
            # the simulator holds an object this driver does not know it holds (an earlier lift was
            # answered after the driver had given up waiting): plan with its footprint from now on
            self.book.lifted(held)
            return [f"the simulator holds object {held} (an earlier lift answered late): planning with its footprint"]
        if not success:
            return []
        if lift:
            self._forget_unknown_near(message)
            self.book.lifted(message)
            if message not in self.book.perceived:
                return [f"lifted object {message}, which /objects has not reported: goals are refused until it "
                        "is lowered or reported (its footprint is unknown)"]
            return [f"lifted object {message}: planning with its footprint"]
        pose = self.pose()
        placed = self.book.lowered(pose if pose is not None else np.array(self.cfg.initial_pose), now_ns)
        if placed is None:
            return ["lowered: planning with the empty footprint"]
        return [f"lowered: planning with the empty footprint, the object set down at "
                f"({placed[0]:.3f}, {placed[1]:.3f}, {math.degrees(placed[2]):.1f} deg)"]

    # ------------------------------------------------------------------ control
    def tick(self, now_ns: int) -> Output:
        """The control timer: follow, replan, watch progress, report."""
        self.now_ns = now_ns
        act = self.active
        if act is None:
            if self._stop_ticks > 0:
                self._stop_ticks -= 1
                return Output(cmd=(0.0, 0.0, 0.0))
            return Output()
        pose = self.pose()
        stamp = self.pose_stamp()
        if act.follower is None:  # waiting for the map / planner / odometry
            if self.planner is None or pose is None or self._awaiting_load(now_ns):
                return Output()
            self._world_fresh = False
            return self._plan_active(initial=True)
        assert pose is not None and stamp is not None
        out = Output()
        why = ""
        if self._world_fresh:
            self._world_fresh = False
            why = "new object set"
        elif now_ns - act.planned_ns >= self.cfg.replan_interval_ns:
            changed = moved_objects(act.plan_objects, self.book.current(pose), self.cfg.object_move_threshold,
                                    skip=self.book.carried)
            if changed:
                why = f"object{'s' if len(changed) > 1 else ''} {', '.join(changed)} moved or appeared"
            else:
                seen = self._unknown_on_path(now_ns, pose)
                if seen:
                    why = (f"the laser shows {seen} new points of an obstacle on the path that no map or known "
                           "object explains")
        if why:
            out.merge(self._plan_active(initial=False, why=why))
            if self.active is None:
                return out
        assert act.follower is not None
        if now_ns - stamp > self.cfg.pose_timeout_ns:
            out.cmd = (0.0, 0.0, 0.0)
            out.warnings.append(("pose_stale", f"no odometry for {(now_ns - stamp) * 1e-9:.2f} s: holding the base"))
            return out
        # the pose is as old as its odometry: predict it to now with the measured velocity
        lag = min(max(0, now_ns - stamp), self.cfg.pose_timeout_ns) * 1e-9
        vx, vy, wz = self._twist
        pose = compose(pose, np.array([vx * lag, vy * lag, wz * lag]))
        cmd = act.follower.step(pose, now_ns * 1e-9, self._twist)
        act.last_cmd = cmd
        if cmd.phase is Phase.REACHED:
            g = act.goal.pose
            d = math.hypot(g[0] - pose[0], g[1] - pose[1])
            yaw = abs(wrap_angle(float(g[2] - pose[2])))
            return out.merge(self._finish(GoalState.REACHED, f"reached within {d:.3f} m and "
                                          f"{math.degrees(yaw):.2f} deg", remaining=d))
        stall = act.stall
        assert stall is not None
        if stall.stalled(now_ns, cmd.progress):
            idle = stall.idle_s(now_ns)
            seen = self.see_unknown(now_ns)
            if act.stall_replans == 0 or (seen and act.stall_replans < MAX_STALL_REPLANS):
                act.stall_replans += 1
                why = f"no progress for {idle:.1f} s" + (f"; the laser shows {seen} new points of obstacles no map "
                                                         "or known object explains" if seen else "")
                out.merge(self._plan_active(initial=False, why=why))
                return out if self.active is None else out.merge(Output(cmd=(cmd.vx, cmd.vy, cmd.wz)))
            unknown = (f"; around the obstacles the laser showed: {act.around_unknown}" if act.around_unknown else "")
            return out.merge(self._finish(GoalState.BLOCKED, f"no progress for {idle:.1f} s ({cmd.remaining:.2f} m "
                                          f"left): something the driver does not know blocks the way{unknown}"))
        out.cmd = (cmd.vx, cmd.vy, cmd.wz)
        if now_ns - act.last_status_ns >= self.cfg.status_period_ns:
            act.last_status_ns = now_ns
            text = f"{cmd.phase.value}: {cmd.remaining:.2f} m left"
            out.statuses.append(Status(act.goal.stamp, GoalState.ACTIVE, cmd.remaining, text))
        return out
