"""The subgoal executive: rearranges the objects recognized so far with the subgoal library.

On every change of the recognized set it reselects: one object -> carry it to its goal; two or
more -> the nearest reachable intermediate goal of the library's series for that set, followed
one transfer at a time (`core.rearrange`). Each transfer is driver commands: go to the object's
holding pose, lift, go to the target configuration, lower (only once a robot pose newer than the
driver's "reached" confirms the robot stands there; else the goal is sent again). A new object interrupts between
transfers, or while carrying if the object can be set down where it is (free, liftable again).
So does a reflector candidate of an unrecognized object (the laser sees farther and all round;
the paper: the laser finds an object, the robot approaches to read its code): before lifting, the
robot goes to read the code at once and reselects for the grown set; while carrying, after the
transfer.
The explorer drives only while this node's state is "idle".

Restart: on start it rebuilds everything from the transient-local `/objects` and `/map` and the
current `/robot_pose`; if the robot may be carrying an object it first lowers it in place.
"""
from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, String
from std_srvs.srv import SetBool, Trigger
from subgoal_common.geometry import (
    FloatArray,
    compose,
    inverse,
    point_rect_distance,
    rect_corners,
    rects_overlap,
    wrap_angle,
)
from subgoal_common.scenario import ScenarioError, load_scenario
from subgoal_common.world import CSpacePool, World, same_configs
from visualization_msgs.msg import MarkerArray

from ..core.library import Library, LibraryError, load_library
from ..core.rearrange import Decision, DecisionKind, Move, Purpose, Rearranger, canonical_order
from .conversions import (
    ConversionError,
    RecognizedObject,
    candidates_from_posearray,
    delete_all,
    grid_from_map,
    json_msg,
    marker_array,
    objects_from_markers,
    outline_marker,
    pose_from_msg,
    pose_stamped,
    stamp_key,
    text_marker,
)

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
EVENTS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
WARN_PERIOD_S = 5.0
MAX_TICK_S = 2.0  # sim seconds between two decision ticks beyond which the gap is a clock jump, not age
VERIFY_FRESH_S = 0.2  # sim s: a robot pose at least this much newer than "reached" confirms it
VERIFY_TIMEOUT_S = 3.0  # sim s to wait for such a pose before lowering anyway
MAX_TARGET_RESENDS = 2
ACK_WALL_S = 2.0  # wall seconds without a driver status for a goal before it is sent again
STARTUP_WALL_S = 10.0  # wall seconds to wait for the answer to the start-up lower request
CHECK_WAIT_S = 1.0  # sim seconds at the holding pose waiting for a fresh estimate of the object
IDENTIFY_LOOK_S = 3.0  # sim seconds at an approach pose waiting for a candidate's code to be read
APPROACH_DISTANCES = (0.6, 0.5, 0.7)  # m from a candidate's face to read its code
APPROACH_ANGLES = (0.0, 0.2618, -0.2618, 0.5236, -0.5236)  # rad off the face's normal
APPROACH_POSES = 3  # approach poses tried before a candidate is given up
TRACE_STEP_M = 0.05  # an object's trace gets a new entry when it is this far from the last one


def counted_age(age: float, last_tick: float, now: float) -> float:
    """`age` plus the sim time since the last tick, unless that gap is a clock jump (the node's clock
    lags while it decides and then jumps: a jump is not time the driver had)."""
    gap = now - last_tick
    return age + gap if 0.0 <= gap <= MAX_TICK_S else age


class ParameterError(ValueError):
    """A parameter value that cannot be used."""


@dataclass(frozen=True)
class ExecutiveParams:
    """Validated parameters."""

    scenario: str
    library: str
    robot_radius: float
    seed: int
    interrupt_while_carrying: bool
    decision_period_s: float
    goal_timeout_s: float
    lift_retries: int
    moved_tolerance_m: float
    object_settle_s: float
    interrupt_on_candidates: bool
    candidate_margin_m: float
    identify_timeout_s: float
    at_goal_tolerance_m: float
    at_goal_tolerance_deg: float


DEFAULTS: dict[str, Any] = {
    "scenario": "field3",
    "library": "",
    "robot_radius": 0.0,
    "seed": 1,
    "interrupt_while_carrying": True,
    "decision_period_s": 0.25,
    "goal_timeout_s": 120.0,
    "lift_retries": 2,
    "moved_tolerance_m": 0.10,
    "object_settle_s": 2.0,
    "interrupt_on_candidates": True,
    "candidate_margin_m": 0.3,
    "identify_timeout_s": 60.0,
    "at_goal_tolerance_m": 0.03,
    "at_goal_tolerance_deg": 4.0,
}
# What each parameter means (the README's parameter table is generated from this and DEFAULTS).
PARAM_DOCS: dict[str, str] = {
    "scenario": "scenario name or YAML path: the robot radius; the library must have been built for it (checked)",
    "library": "subgoal library file (.npz); empty: every object straight to its goal, no intermediate goals",
    "robot_radius": "m; 0: the scenario's",
    "seed": "seed of the executive's random choices (numpy Generator)",
    "interrupt_while_carrying": "a new object interrupts a transfer: the load is set down at the next free place",
    "decision_period_s": "s (ROS time: sim time under use_sim_time), period of the decision loop",
    "goal_timeout_s": "s (sim) the driver has a goal (after its first status) before it is given up",
    "lift_retries": "re-approaches after a refused lift before that move is given up (and banned)",
    "moved_tolerance_m": "m, perceived displacement of an object we placed that counts as moved by someone else",
    "object_settle_s": "s (sim) a newly recognized object's estimate settles before it is used",
    "interrupt_on_candidates": "a reflector candidate of an unrecognized object seen during a transfer: the robot "
                               "goes to read its code (before lifting: at once; while carrying: after the transfer)",
    "candidate_margin_m": "m, a candidate this close to a recognized (or the carried) object belongs to it",
    "identify_timeout_s": "s (sim) to read a candidate's code before it is given up",
    "at_goal_tolerance_m": "m, an object perceived this close to its goal (and within at_goal_tolerance_deg) counts as "
                           "there: a perceived pose is never exact, and re-placing it would cost travel, or be "
                           "impossible once the next object stands on its holding pose (default: above perception's "
                           "p95 error, below the task's 5 cm / 5 deg)",
    "at_goal_tolerance_deg": "deg, the angle part of at_goal_tolerance_m",
}


def read_params(node: Node) -> ExecutiveParams:
    """Declare every parameter with its default and validate it."""
    for name, default in DEFAULTS.items():
        node.declare_parameter(name, default)
    v = {name: node.get_parameter(name).value for name in DEFAULTS}
    for name in ("decision_period_s", "goal_timeout_s", "moved_tolerance_m", "object_settle_s", "candidate_margin_m",
                 "identify_timeout_s", "at_goal_tolerance_m", "at_goal_tolerance_deg"):
        if not isinstance(v[name], int | float) or not math.isfinite(v[name]) or v[name] <= 0:
            raise ParameterError(f"parameter {name} = {v[name]!r}: must be a finite number > 0")
    if not isinstance(v["robot_radius"], int | float) or not math.isfinite(v["robot_radius"]) or v["robot_radius"] < 0:
        raise ParameterError(f"parameter robot_radius = {v['robot_radius']!r}: must be >= 0")
    if not isinstance(v["lift_retries"], int) or v["lift_retries"] < 0:
        raise ParameterError(f"parameter lift_retries = {v['lift_retries']!r}: must be an integer >= 0")
    if v["library"] and not Path(str(v["library"])).is_file():
        raise ParameterError(f"parameter library = {v['library']!r}: no such file")
    return ExecutiveParams(scenario=str(v["scenario"]), library=str(v["library"]),
                           robot_radius=float(v["robot_radius"]), seed=int(v["seed"]),
                           interrupt_while_carrying=bool(v["interrupt_while_carrying"]),
                           decision_period_s=float(v["decision_period_s"]), goal_timeout_s=float(v["goal_timeout_s"]),
                           lift_retries=int(v["lift_retries"]), moved_tolerance_m=float(v["moved_tolerance_m"]),
                           object_settle_s=float(v["object_settle_s"]),
                           interrupt_on_candidates=bool(v["interrupt_on_candidates"]),
                           candidate_margin_m=float(v["candidate_margin_m"]),
                           identify_timeout_s=float(v["identify_timeout_s"]),
                           at_goal_tolerance_m=float(v["at_goal_tolerance_m"]),
                           at_goal_tolerance_deg=float(v["at_goal_tolerance_deg"]))


class Phase(Enum):
    """Where the current transfer is."""

    IDLE = "idle"
    STARTUP = "startup"  # lowering whatever may still be on the lift after a restart
    GO_HOLD = "go_hold"
    CHECKING = "checking"  # at the holding pose: a close look before lifting
    LIFTING = "lifting"
    GO_TARGET = "go_target"
    VERIFYING = "verifying"  # the driver said reached: a fresh robot pose must confirm it before lowering
    LOWERING = "lowering"
    LOWER_RETRY = "lower_retry"  # the lower request was refused: asked again at the next tick
    IDENTIFY = "identify"  # going to read the code of a reflector candidate (no object on the lift)


@dataclass
class DriverGoal:
    """The goal last sent to the driver: the key its status reports carry, and whether one came."""

    key: str = ""
    msg: PoseStamped | None = None
    acked: bool = False
    sent_wall: float = 0.0

    def send(self, pose: FloatArray, stamp: Any, publish: Callable[[PoseStamped], None]) -> None:
        self.key, self.msg = stamp_key(stamp), pose_stamped(pose, stamp)
        self.acked, self.sent_wall = False, time.monotonic()
        publish(self.msg)

    def resend_unacked(self, publish: Callable[[PoseStamped], None]) -> None:
        """Sent again after ACK_WALL_S without a status for it (the driver may not have been matched
        when it was sent)."""
        if not self.acked and self.msg is not None and time.monotonic() - self.sent_wall > ACK_WALL_S:
            self.sent_wall = time.monotonic()
            publish(self.msg)


@dataclass
class Task:
    """One transfer under way."""

    move: Move
    oid: str
    source: FloatArray
    purpose: Purpose
    goal: DriverGoal = field(default_factory=DriverGoal)
    goal_age: float = 0.0  # sim seconds the driver has had the current goal (acknowledged)
    last_tick: float = math.inf
    lift_attempts: int = 0
    refinements: int = 0
    arrived_at: float = 0.0
    seen_at_arrival: int = 0
    reached_at: float | None = None  # sim s the driver reported the target pose reached
    target_resends: int = 0  # target goals sent again because the robot was not where "reached" said
    failed: bool = False  # the move failed while carrying: the object is carried back or set down where free
    set_down_here: bool = False  # set down where the robot stopped (after a cancel), not at a planned target


@dataclass
class Identify:
    """Reading the code of a reflector candidate seen during a transfer."""

    cand: FloatArray  # strip centre x, y and the face normal's yaw
    poses: list[FloatArray]  # approach poses still to try, best first
    known_before: frozenset[str]
    goal: DriverGoal = field(default_factory=DriverGoal)
    reached_at: float | None = None
    age: float = 0.0  # sim seconds, counted tick by tick like a goal's age
    last_tick: float = math.inf


class ExecutiveNode(Node):
    """Turns recognized objects into driver commands, following the subgoal library."""

    def __init__(self) -> None:
        super().__init__("executive")
        if not self.has_parameter("use_sim_time"):
            self.declare_parameter("use_sim_time", False)
        self.params = read_params(self)
        scen = load_scenario(self.params.scenario)
        self.scenario = scen
        self.robot_radius = self.params.robot_radius or scen.robot_radius
        self.library: Library | None = load_library(Path(self.params.library), scen) if self.params.library else None
        self.rng = np.random.default_rng(self.params.seed)
        # what the robot knows
        self.grid: Any = None
        self.occupied: np.ndarray | None = None
        self.robot: FloatArray | None = None
        self.robot_stamp = -math.inf  # sim s of the latest /robot_pose
        self.known: dict[str, RecognizedObject] = {}
        self.belief: dict[str, FloatArray] = {}
        self.placed: set[str] = set()  # objects this node has moved (belief = where it put them)
        # perception's estimate of a placed object when it was put down, and when (ROS time): /objects
        # repeats every object on any change, and an estimate from before (e.g. a sighting while it
        # was carried) says nothing about where it stands now
        self.perceived_at_placement: dict[str, FloatArray] = {}
        self.placed_at: dict[str, float] = {}
        self.cspaces: CSpacePool | None = None  # C-spaces of the map, kept across recognized sets
        self.world: World | None = None
        self.rearranger: Rearranger | None = None
        self.order: tuple[str, ...] = ()
        self.phase = Phase.STARTUP
        self.task: Task | None = None
        self.carrying: str | None = None
        self.reselect = False
        self.pending_interrupt = False
        self.last_decision: Decision | None = None
        self.failures: dict[tuple[str, bytes], int] = {}
        self.object_updates = 0
        self.lower_refusals = 0
        self.discovered_at: dict[str, float] = {}
        self._warned: dict[str, float] = {}
        self._last_state = ""
        self._selected_key: tuple[Any, ...] | None = None
        self._carry_failures = 0
        self._startup_sent: float | None = None
        self.candidates: FloatArray = np.zeros((0, 3))  # perception's latest reflector candidates
        self.given_up: list[FloatArray] = []  # candidates whose code could not be read (x, y)
        # the cells within candidate_margin_m of every pose a recognized object stood at or was carried
        # through: perception keeps a reflector cluster until it looks there again, so strips of objects
        # that have moved on (and of the carried one) linger as candidates; a candidate on this trace is
        # not new
        self.traced: np.ndarray | None = None
        self._trace_last: dict[str, FloatArray] = {}
        self.pending_identify: FloatArray | None = None
        self.identify_now = False  # the pending candidate interrupts the transfer (else: read after it)
        self._last_done: tuple[str, list[float]] | None = None  # the current task's set-down: id, where
        self.identify_after_carry = False  # the pending candidate was seen while carrying (read after the transfer)
        self.identify: Identify | None = None
        # ROS
        self.pub_goal = self.create_publisher(PoseStamped, "/goal_pose", 10)
        self.pub_state = self.create_publisher(String, "/executive/state", LATCHED)
        self.pub_events = self.create_publisher(String, "/executive/events", EVENTS)
        self.pub_markers = self.create_publisher(MarkerArray, "/executive/markers", LATCHED)
        self.create_subscription(OccupancyGrid, "/map", self._on_map, LATCHED)
        self.create_subscription(MarkerArray, "/objects", self._on_objects, LATCHED)
        self.create_subscription(PoseStamped, "/robot_pose", self._on_pose, 10)
        self.create_subscription(String, "/driver/status", self._on_status, LATCHED)
        self.create_subscription(PoseArray, "/perception/candidates", self._on_candidates, 10)
        self.lift_client = self.create_client(SetBool, "/driver/lift")
        self.cancel_client = self.create_client(Trigger, "/driver/cancel")
        self.create_timer(self.params.decision_period_s, self._tick)
        self._publish_state()
        self.get_logger().info(
            f"executive: scenario {scen.name}, library {self.params.library or '(none: straight to the goals)'}")

    # --- helpers ----------------------------------------------------------------------------------
    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def warn(self, kind: str, text: str) -> None:
        t = self.now()
        if t - self._warned.get(kind, -math.inf) >= WARN_PERIOD_S or self._warned.get(kind, 0.0) > t:
            self._warned[kind] = t
            self.get_logger().warning(text)

    def event(self, etype: str, **data: Any) -> None:
        self.pub_events.publish(json_msg({"t": round(self.now(), 3), "type": etype, **data}))

    def _publish_state(self) -> None:
        all_at_goal = self._all_at_goal()
        # a candidate to read next is work: no idle tick in which the explorer would take the robot
        busy = self.phase not in (Phase.IDLE,) or self.task is not None or self.pending_identify is not None
        sel = self.rearranger.selection if self.rearranger is not None else None
        task = None
        if self.task is not None:
            task = {"id": self.task.oid, "to": self.task.move.target, "purpose": self.task.purpose.value,
                    "phase": self.phase.value}
        msg = json_msg({
            "state": "busy" if busy else "idle",
            "recognized": sorted(self.known),
            "all_at_goal": all_at_goal,
            "goal_set": list(sel.goal_set) if sel is not None else None,
            "series": sel.series_id if sel is not None else None,
            "index": self.last_decision.series_index if self.last_decision is not None else None,
            "task": task,
            "carrying": self.carrying,
        })
        if msg.data != self._last_state:  # latched: publish changes only
            self._last_state = msg.data
            self.pub_state.publish(msg)

    def _all_at_goal(self) -> bool:
        """Every recognized object stands (as believed) at its target."""
        return bool(self.known) and all(same_configs(self.belief[i], self.known[i].target) for i in self.known)

    # --- inputs -----------------------------------------------------------------------------------
    def _on_map(self, msg: OccupancyGrid) -> None:
        try:
            grid, occupied = grid_from_map(msg)
        except ConversionError as exc:
            self.warn("map", f"map rejected: {exc}")
            return
        self.grid, self.occupied = grid, occupied
        self.cspaces = CSpacePool(grid, occupied, self.robot_radius)  # a new map: C-spaces anew
        self.traced = np.zeros((grid.ny, grid.nx), dtype=bool)
        self._trace_last.clear()
        for oid, obj in self.known.items():
            self._add_trace(oid, obj.pose)
        self._rebuild_world()

    def _on_candidates(self, msg: PoseArray) -> None:
        try:
            self.candidates = candidates_from_posearray(msg)
        except ConversionError as exc:
            self.warn("candidates", f"/perception/candidates rejected: {exc}")

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            self.robot = pose_from_msg(msg.pose)
        except ConversionError as exc:
            self.warn("pose", f"robot pose rejected: {exc}")
            return
        self.robot_stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if self.carrying is not None and self.task is not None:
            here = self._carried_pose()
            if here is not None:
                self._add_trace(self.carrying, here)

    def _add_trace(self, oid: str, pose: FloatArray) -> None:
        """Mark the cells within candidate_margin_m of the object standing at `pose`."""
        last = self._trace_last.get(oid)
        if self.traced is None or self.grid is None or (
                last is not None and math.hypot(pose[0] - last[0], pose[1] - last[1]) < TRACE_STEP_M):
            return
        self._trace_last[oid] = np.array(pose, dtype=np.float64)
        corners = rect_corners(np.asarray(pose, dtype=np.float64), np.asarray(self.known[oid].size))
        c, margin = self.grid.cell, self.params.candidate_margin_m
        lo = np.floor((corners.min(axis=0) - margin) / c).astype(int)
        hi = np.ceil((corners.max(axis=0) + margin) / c).astype(int)
        q0, r0 = max(lo[0], 0), max(lo[1], 0)
        q1, r1 = min(hi[0], self.grid.nx), min(hi[1], self.grid.ny)
        if q0 >= q1 or r0 >= r1:
            return
        qs, rs = np.meshgrid(np.arange(q0, q1), np.arange(r0, r1))
        centres = np.stack([(qs.ravel() + 0.5) * c, (rs.ravel() + 0.5) * c], axis=1)
        near = point_rect_distance(centres, corners[None]) <= margin
        self.traced[rs.ravel()[near], qs.ravel()[near]] = True

    def _on_trace(self, x: float, y: float) -> bool:
        if self.traced is None or self.grid is None:
            return False
        q, r = int(math.floor(x / self.grid.cell)), int(math.floor(y / self.grid.cell))
        return 0 <= r < self.traced.shape[0] and 0 <= q < self.traced.shape[1] and bool(self.traced[r, q])

    def _on_objects(self, msg: MarkerArray) -> None:
        try:
            objects = objects_from_markers(msg)
        except ConversionError as exc:
            self.warn("objects", f"/objects rejected: {exc}")
            return
        new = [o for o in objects if o.id not in self.known]
        self.object_updates += 1
        for obj in objects:
            self.known[obj.id] = obj
            self._add_trace(obj.id, obj.pose)
            if obj.id == self.carrying:
                continue
            if obj.id not in self.placed:
                if obj.id not in self.belief:
                    self.belief[obj.id] = self._perceived(obj)
                # otherwise refreshed from perception between tasks (_refresh_beliefs)
            elif self._estimate_changed_since_placement(obj) and (
                    np.hypot(*(obj.pose[:2] - self.belief[obj.id][:2])) > self.params.moved_tolerance_m):
                self.warn("moved", f"object {obj.id} is not where it was put: using the perceived pose")
                self.belief[obj.id] = self._perceived(obj)
                self.placed.discard(obj.id)
                self.reselect = True
        for obj in new:
            self.discovered_at[obj.id] = self.now()
            self._check_target(obj)
            self.event("discovered", id=obj.id, pose=obj.pose, recognized=sorted(self.known))
            self.get_logger().info(f"discovered object {obj.id} at {np.round(obj.pose, 3).tolist()}; "
                                   f"recognized {sorted(self.known)}")
        if new:
            self.reselect = True
            self.failures.clear()  # what blocked a move may be what was just recognized: plan again
            self.pending_interrupt = self.task is not None
            self._rebuild_world()

    def _check_target(self, obj: RecognizedObject) -> None:
        if obj.id not in self.scenario.object_ids:
            self.warn("unknown", f"object {obj.id} is not in scenario {self.scenario.name}: no series for it")
            return
        goal = np.array(self.scenario.objects[self.scenario.index(obj.id)].goal)
        if not same_configs(goal, obj.target, tol=0.01):
            self.warn("target", f"object {obj.id}: its code's target {np.round(obj.target, 3).tolist()} differs "
                                f"from the scenario's goal {goal.tolist()}; following the code")

    def _on_status(self, msg: String) -> None:
        import json

        try:
            status = json.loads(msg.data)
            goal, state = str(status["goal"]), str(status["state"])
        except (ValueError, KeyError, TypeError):
            self.warn("status", "driver status rejected: not the documented JSON")
            return
        ident = self.identify
        if ident is not None and goal == ident.goal.key:
            ident.goal.acked = True
            if state == "reached" and ident.reached_at is None:
                ident.reached_at = self.now()
            elif state in ("blocked", "refused", "aborted"):
                self._identify_next(f"driver {state}: {status.get('message', '')}")
            return
        task = self.task
        if task is None or goal != task.goal.key:
            return
        task.goal.acked = True
        if state == "reached":
            if self.phase is Phase.GO_HOLD:
                self.phase = Phase.CHECKING
                task.arrived_at = self.now()
                task.seen_at_arrival = self.object_updates
            elif self.phase is Phase.GO_TARGET:
                self.phase = Phase.VERIFYING
                task.reached_at = self.now()
        elif state in ("blocked", "refused", "aborted") and self.phase in (Phase.GO_HOLD, Phase.GO_TARGET):
            message = str(status.get("message", ""))
            if (self.phase is Phase.GO_HOLD and task.oid in self.placed and state == "refused"
                    and f"object {task.oid}" in message):
                # the driver plans with perception's estimate of the object and finds the holding pose
                # of the pose we put it at too close to it: the two disagree, take perception's
                self.warn("approach", f"object {task.oid}: the driver refused its holding pose ({message}); "
                                      "using the perceived pose")
                self.belief[task.oid] = self.known[task.oid].pose
                self.placed.discard(task.oid)
            self._task_failed(f"driver {state}: {message}")

    # --- world ------------------------------------------------------------------------------------
    def _rebuild_world(self) -> None:
        if self.cspaces is None or not self.known:
            return
        ids = canonical_order(self.library, list(self.known)) if self.library is not None else tuple(sorted(self.known))
        objs = [self.known[i] for i in ids]
        self.world = self.cspaces.world(ids, np.array([o.size for o in objs]), np.array([o.holding for o in objs]))
        self.order = ids
        goals = np.array([o.target for o in objs])
        self.rearranger = Rearranger(self.world, goals, self.library, self.rng)

    def _state(self) -> FloatArray:
        return np.array([self.belief[i] for i in self.order])

    # --- the decision loop ------------------------------------------------------------------------
    def _tick(self) -> None:
        if not self.context.ok():
            return  # shutting down (Ctrl-C): nothing may be published any more
        self._step()
        self._publish_state()

    def _step(self) -> None:
        if self.phase is Phase.STARTUP:
            self._startup()
            return
        if self.robot is None or self.world is None or self.rearranger is None:
            return
        if self.pub_goal.get_subscription_count() == 0 or not self.lift_client.service_is_ready():
            self.warn("driver", "waiting for the driver (/goal_pose subscriber, /driver/lift service)")
            return
        if self.task is not None:
            self._watch_task()
            return
        if self.phase is Phase.IDENTIFY:
            self._watch_identify()
            return
        if self.pending_identify is not None:
            self._start_identify()
            if self.phase is Phase.IDENTIFY:  # type: ignore[comparison-overlap]  # _start_identify() sets it
                return
            # nothing to read any more: decide in this tick (an idle tick would let the explorer drive)
        newest = max(self.discovered_at.values(), default=-math.inf)
        if self.now() - newest < self.params.object_settle_s:
            return  # a new object's first estimate is the roughest: let perception see it again
        if self.reselect:
            self._rebuild_world()
            self.reselect = False
        self._refresh_beliefs()
        assert self.rearranger is not None
        decision = self.rearranger.decide(self._state(), self.robot, banned=self._banned())
        if decision.move is None:
            if decision.kind is DecisionKind.STUCK:
                self.warn("stuck", f"no feasible move: {decision.reason}")
            elif self.last_decision is None or self.last_decision.kind is not DecisionKind.DONE:
                self.event("finished", all_at_goal=True, recognized=sorted(self.known))
            self.last_decision = decision
            return
        sel = decision.selection if decision.kind is not DecisionKind.DIRECT else None
        key = (decision.kind is DecisionKind.DIRECT, self.order, sel.series_id if sel else None,
               sel.index if sel else None)
        if key != self._selected_key or decision.reselected:
            self._selected_key = key
            self.event("selected", goal_set=list(sel.goal_set) if sel else list(self.order),
                       kind="library" if sel else "direct", series=sel.series_id if sel else None,
                       index=sel.index if sel else None, distance=round(sel.distance, 4) if sel else None,
                       remaining=len(sel.remaining) if sel else None)
            self.get_logger().info(
                f"selected for {list(self.order)}: " + (f"series {sel.series_id}, intermediate goal {sel.index} "
                                                         f"(distance {sel.distance:.3f}, {len(sel.remaining)} to go)"
                                                         if sel else "straight to the goals"))
        self._publish_markers(decision)
        self.last_decision = decision
        self._start_task(decision.move)

    def _publish_markers(self, decision: Decision) -> None:
        """The selected series' current intermediate goal and the rest of the series, for RViz."""
        stamp = self.get_clock().now().to_msg()
        markers = [delete_all(stamp)]
        sel = decision.selection
        idx = decision.series_index
        if sel is not None and idx is not None:
            cur = ColorRGBA(r=1.0, g=0.6, b=0.0, a=1.0)
            rest = ColorRGBA(r=0.5, g=0.5, b=1.0, a=0.5)
            n = len(self.order)
            for k, m in enumerate(range(idx, len(sel.series))):
                for i, oid in enumerate(self.order):
                    ns = "intermediate_goal" if k == 0 else "series"
                    markers.append(outline_marker(ns, k * n + i, sel.series.states[m][i], self.known[oid].size, stamp,
                                                  cur if k == 0 else rest, 0.03 if k == 0 else 0.01))
        text = f"{decision.kind.value}: {decision.reason}"
        markers.append(text_marker("executive_text", 0, text, 0.1, self.grid.height - 0.1 if self.grid else 0.0,
                                   stamp))
        self.pub_markers.publish(marker_array(markers))

    def _estimate_changed_since_placement(self, obj: RecognizedObject) -> bool:
        """Whether perception has a new estimate of a placed object since it was put down.

        By the stamp of the latest sighting in the estimate where perception gives one: the executive
        may handle an /objects message published before the set-down after it (its callbacks queue
        behind a long decision), and such a message can carry a mid-carry estimate it never saw."""
        placed_at = self.placed_at.get(obj.id)
        if obj.stamp is not None and placed_at is not None:
            return obj.stamp > placed_at
        before = self.perceived_at_placement.get(obj.id)
        return before is None or not np.allclose(obj.pose, before, atol=1e-4)

    def _perceived(self, obj: RecognizedObject) -> FloatArray:
        """Perception's estimate as a belief: its goal when within the at-goal tolerance."""
        dth = abs(float(wrap_angle(obj.pose[2] - obj.target[2])))
        if (np.hypot(*(obj.pose[:2] - obj.target[:2])) <= self.params.at_goal_tolerance_m
                and dth <= math.radians(self.params.at_goal_tolerance_deg)):
            return np.asarray(obj.target, dtype=np.float64).copy()
        return obj.pose

    def _refresh_beliefs(self) -> None:
        """Objects this node has not moved: take perception's latest estimate when it differs by more
        than 2 cm or 2 degrees (smaller refinements would only make the plan under way restart)."""
        for oid, obj in self.known.items():
            if oid in self.placed or oid == self.carrying:
                continue
            old = self.belief[oid]
            dth = abs(float(np.remainder(obj.pose[2] - old[2] + np.pi, 2 * np.pi) - np.pi))
            if np.hypot(*(obj.pose[:2] - old[:2])) > 0.02 or dth > 0.035:
                self.belief[oid] = self._perceived(obj)

    def _banned(self) -> set[tuple[int, bytes]]:
        """Moves that failed twice from the current state: the rearranger looks for another."""
        out = set()
        for (oid, target_bytes), count in self.failures.items():
            if count >= 2 and oid in self.order:
                out.add((self.order.index(oid), target_bytes))
        return out

    def _startup(self) -> None:
        """After a (re)start the lift may still hold an object: lower it where it is, once. Without an
        answer in STARTUP_WALL_S the node goes on (the driver answers a later lift request then)."""
        if self._startup_sent is not None:
            if time.monotonic() - self._startup_sent > STARTUP_WALL_S:
                self.warn("startup", "no answer to the start-up lower request: going on")
                self.phase = Phase.IDLE
            return
        if not self.lift_client.service_is_ready():
            return
        self._startup_sent = time.monotonic()
        future = self.lift_client.call_async(SetBool.Request(data=False))
        future.add_done_callback(self._startup_lowered)

    def _startup_lowered(self, future: Any) -> None:
        if self.phase is not Phase.STARTUP or not self.context.ok():
            return
        res = future.result()
        if res is not None and res.success:
            self.get_logger().info(f"startup: the lift held an object, lowered it ({res.message})")
            self.event("interrupted", id=None, reason="restart: lowered the object on the lift", dropped_at=None)
            self.reselect = True
        self.phase = Phase.IDLE

    def _start_task(self, move: Move) -> None:
        oid = self.order[move.obj]
        self._last_done = None
        self.task = Task(move=move, oid=oid, source=self.belief[oid].copy(), purpose=move.purpose)
        self.event("task_started", id=oid, **{"from": self.task.source}, to=move.target, purpose=move.purpose.value)
        self.get_logger().info(f"task: carry {oid} to {np.round(move.target, 3).tolist()} ({move.purpose.value})")
        self._go(self._holding(oid, self.belief[oid]), Phase.GO_HOLD)

    def _holding(self, oid: str, obj_pose: FloatArray) -> FloatArray:
        return compose(obj_pose, self.known[oid].holding)

    def _go(self, pose: FloatArray, phase: Phase) -> None:
        assert self.task is not None
        self.task.goal_age, self.task.last_tick = 0.0, math.inf
        self.phase = phase
        self.task.goal.send(pose, self.get_clock().now().to_msg(), self.pub_goal.publish)

    def _verify_target(self, task: Task) -> None:
        """Lower only where the target says: with a robot pose stamped after the driver's "reached",
        the robot must stand within the at-goal tolerance of the target's holding pose; else the goal
        is sent again (at most MAX_TARGET_RESENDS times). A driver that stalled under load judged
        "reached" on a stale pose once, and an object was set down 7 cm off its goal."""
        assert task.reached_at is not None
        fresh = self.robot is not None and self.robot_stamp >= task.reached_at + VERIFY_FRESH_S
        if not fresh and self.now() - task.reached_at < VERIFY_TIMEOUT_S:
            return
        goal = self._holding(task.oid, task.move.target)
        if not fresh or self.robot is None:
            self.warn("verify", f"no fresh robot pose {VERIFY_TIMEOUT_S:g} s after reaching {task.oid}'s target: "
                                "lowering")
            self._lift(False)
            return
        off_m = math.hypot(float(self.robot[0] - goal[0]), float(self.robot[1] - goal[1]))
        off_deg = math.degrees(abs(wrap_angle(float(self.robot[2] - goal[2]))))
        if (off_m <= self.params.at_goal_tolerance_m and off_deg <= self.params.at_goal_tolerance_deg) \
                or task.target_resends >= MAX_TARGET_RESENDS:
            self._lift(False)
            return
        task.target_resends += 1
        self.get_logger().warning(
            f"the driver reached {task.oid}'s target, but the robot stands {off_m:.3f} m / {off_deg:.1f} deg "
            f"from it: sending the goal again ({task.target_resends} of {MAX_TARGET_RESENDS})")
        self._go(goal, Phase.GO_TARGET)

    def _watch_task(self) -> None:
        task = self.task
        assert task is not None
        if self.phase is Phase.LOWER_RETRY:
            self._lift(False)
            return
        if self.phase is Phase.VERIFYING:
            self._verify_target(task)
            return
        if (self.params.interrupt_on_candidates and self.pending_identify is None and not self.pending_interrupt
                and self.phase in (Phase.GO_HOLD, Phase.CHECKING, Phase.GO_TARGET)):
            cand = self._new_candidate()
            if cand is not None:
                self.pending_identify = cand
                # before lifting, if the robot can stand in front of it; a load is not set down for it:
                # where it would stand, with objects not recognized yet around, is unknown (set down
                # mid-way, it broke every library series in two demo runs), so it is read after the transfer
                self.identify_now = self.phase is not Phase.GO_TARGET and bool(self._approach_poses(cand))
                self.identify_after_carry = self.phase is Phase.GO_TARGET
                where = f"a reflector of an unrecognized object at ({cand[0]:.2f}, {cand[1]:.2f})"
                self.get_logger().info(f"{where}: interrupting to read its code" if self.identify_now else
                                       f"{where}: reading its code after this transfer")
        identify = self.pending_identify is not None and self.identify_now
        if (self.pending_interrupt or identify) and self.phase is Phase.CHECKING:
            self.phase = Phase.GO_HOLD  # not lifted yet: the interrupt below applies
        if self.phase is Phase.CHECKING:
            self._check_before_lifting(task)
            return
        moving = self.phase in (Phase.GO_HOLD, Phase.GO_TARGET)
        if moving:
            task.goal.resend_unacked(self.pub_goal.publish)
        if moving and task.goal.acked:
            # the goal's age in sim time, counted tick by tick: the node's clock lags while it decides
            # (no /clock is handled then) and then jumps; a jump is not time the driver had
            now = self.now()
            task.goal_age, task.last_tick = counted_age(task.goal_age, task.last_tick, now), now
        if moving and task.goal_age > self.params.goal_timeout_s:
            self._task_failed("the driver did not reach the goal in time")
            return
        if self.pending_interrupt and self.phase is Phase.GO_HOLD:
            self.pending_interrupt = False
            self._cancel("a new object was recognized: reselecting")
            self.event("interrupted", id=task.oid, reason="new object before lifting", dropped_at=None)
            self.task = None
            self.phase = Phase.IDLE
        elif self.pending_interrupt and self.phase is Phase.GO_TARGET and self.params.interrupt_while_carrying:
            self.pending_interrupt = False
            here = self._carried_pose()
            if here is not None and self._free_placement(task.oid, here):
                task.move = Move(task.move.obj, here, Purpose.TEMPORARY)
                task.set_down_here = True
                self.event("interrupted", id=task.oid, reason="new object while carrying", dropped_at=here)
                # the driver refuses to lower while its goal is active: lower once the cancel is answered
                self._cancel("a new object was recognized: setting the carried object down to reselect",
                             then_lower=True)
            else:
                self.get_logger().info("new object while carrying: no free place here, going on to the target")
        elif identify and self.phase is Phase.GO_HOLD:
            # no cancel: the approach goal sent at the next tick pre-empts this one (a cancel answered
            # after that goal would drop it)
            self.get_logger().info("an unrecognized reflector: reading its code before lifting")
            self.event("interrupted", id=task.oid, reason="unrecognized reflector before lifting", dropped_at=None)
            self.task = None
            self.phase = Phase.IDLE

    def _check_before_lifting(self, task: Task) -> None:
        """At the holding pose the camera sees the object from close by: when that estimate differs
        from the pose the approach was planned for (more than 1.5 cm or 1.5 deg), approach again.

        The lift takes the object as it really stands, so this is what keeps placement errors small.
        An object this node put down whose estimate has not changed since is not seen yet (perception
        still has where it was before the carry, e.g. when the same object is carried again at once):
        it is lifted where it was put."""
        stale = task.oid in self.placed and not self._estimate_changed_since_placement(self.known[task.oid])
        fresh = self.object_updates > task.seen_at_arrival and not stale
        if not fresh and self.now() - task.arrived_at < CHECK_WAIT_S:
            return
        if stale:
            self.get_logger().info(f"{task.oid} not seen since it was put down: lifting it where it was put")
            self._lift(True)
            return
        seen = self.known[task.oid].pose
        used = self.belief[task.oid]
        dth = abs(float(np.remainder(seen[2] - used[2] + np.pi, 2 * np.pi) - np.pi))
        if (np.hypot(*(seen[:2] - used[:2])) > 0.015 or dth > 0.026) and task.refinements < 2:
            task.refinements += 1
            self.belief[task.oid] = seen.copy()
            self.get_logger().info(f"{task.oid} seen from close by at {np.round(seen, 3).tolist()}: approaching again")
            self._go(self._holding(task.oid, seen), Phase.GO_HOLD)
            return
        self._lift(True)

    # --- reading a candidate's code ----------------------------------------------------------------
    def _new_candidate(self) -> FloatArray | None:
        """The nearest candidate that is no recognized object's (at its believed or perceived pose, or
        carried) and was not given up; None if there is none."""
        if not len(self.candidates) or self.robot is None:
            return None
        poses = [self.belief[i] for i in self.known if i != self.carrying] + [o.pose for o in self.known.values()]
        sizes = [self.known[i].size for i in self.known if i != self.carrying] + [o.size for o in self.known.values()]
        carried = self._carried_pose() if self.carrying is not None else None
        if carried is not None and self.carrying is not None:
            poses.append(carried)
            sizes.append(self.known[self.carrying].size)
        corners = rect_corners(np.array(poses), np.array(sizes)) if poses else np.zeros((0, 4, 2))
        margin = self.params.candidate_margin_m
        best: FloatArray | None = None
        for c in self.candidates:
            if self._on_trace(float(c[0]), float(c[1])):
                continue
            if len(corners) and (point_rect_distance(c[None, :2], corners) <= margin).any():
                continue
            if any(math.hypot(c[0] - g[0], c[1] - g[1]) <= margin for g in self.given_up):
                continue
            if best is None or (math.hypot(c[0] - self.robot[0], c[1] - self.robot[1])
                                < math.hypot(best[0] - self.robot[0], best[1] - self.robot[1])):
                best = c.copy()
        return best

    def _approach_poses(self, cand: FloatArray) -> list[FloatArray]:
        """Poses in front of the candidate's face, facing it, that the empty robot can reach."""
        assert self.world is not None and self.robot is not None
        state = self._state()
        out: list[FloatArray] = []
        for d in APPROACH_DISTANCES:
            for a in APPROACH_ANGLES:
                th = float(cand[2]) + a
                x, y = float(cand[0]) + d * math.cos(th), float(cand[1]) + d * math.sin(th)
                pose = np.array([x, y, math.atan2(cand[1] - y, cand[0] - x)])
                if self.world.plan_empty(self.robot, pose, state, smooth=False).ok:
                    out.append(pose)
                    if len(out) >= APPROACH_POSES:
                        return out
        return out

    def _start_identify(self) -> None:
        self.pending_identify = None
        cand = self._new_candidate()  # still unrecognized? (the interrupt may have been for a recognition)
        if cand is None or self.world is None or self.robot is None:
            return
        if self.identify_after_carry and self._last_done is not None and not self._all_at_goal():
            # seen while carrying, read now that the load is down (the next safe point): the rest of the
            # rearrangement waits for the code, and the selection after it is for the grown set
            oid, where = self._last_done
            self.event("interrupted", id=oid, reason="unrecognized reflector while carrying: read after the transfer",
                       dropped_at=where)
            self.get_logger().info(f"the rearrangement interrupted after {oid}'s transfer: reading the code of the "
                                   f"reflector at ({cand[0]:.2f}, {cand[1]:.2f})")
        poses = self._approach_poses(cand)
        self.identify = Identify(cand, poses, frozenset(self.known))
        self._identify_next("")

    def _identify_go(self) -> None:
        ident = self.identify
        assert ident is not None
        ident.reached_at = None
        self.phase = Phase.IDENTIFY
        self.get_logger().info(f"reading the code of the reflector at ({ident.cand[0]:.2f}, {ident.cand[1]:.2f}) from "
                               f"{np.round(ident.poses[0], 3).tolist()}")
        ident.goal.send(ident.poses[0], self.get_clock().now().to_msg(), self.pub_goal.publish)

    def _identify_next(self, why: str) -> None:
        """The next approach pose (the first one when `why` is empty), or give the candidate up."""
        ident = self.identify
        assert ident is not None
        if why and ident.poses:
            ident.poses.pop(0)
        if ident.poses:
            self._identify_go()
            return
        self._end_identify(f"candidate ({ident.cand[0]:.2f}, {ident.cand[1]:.2f}) given up"
                           + (f": {why}" if why else ": no reachable pose in front of it"))

    def _end_identify(self, outcome: str, read: bool = False) -> None:
        ident = self.identify
        assert ident is not None
        if read:
            self.get_logger().info(outcome)
        else:
            self.given_up.append(ident.cand[:2].copy())
            self.get_logger().warning(outcome)  # the next goal pre-empts the approach (no cancel to race it)
        self.identify = None
        self.phase = Phase.IDLE

    def _watch_identify(self) -> None:
        ident = self.identify
        assert ident is not None
        new = sorted(set(self.known) - ident.known_before)
        if new:
            self._end_identify(f"read the code: {', '.join(new)}", read=True)
            return
        now = self.now()
        ident.age, ident.last_tick = counted_age(ident.age, ident.last_tick, now), now
        if ident.age > self.params.identify_timeout_s:
            self._end_identify(f"candidate ({ident.cand[0]:.2f}, {ident.cand[1]:.2f}) given up: no code read in "
                               f"{self.params.identify_timeout_s:g} s")
            return
        ident.goal.resend_unacked(self.pub_goal.publish)
        if ident.reached_at is not None and now - ident.reached_at > IDENTIFY_LOOK_S:
            self._identify_next("no code read from there")

    def _carried_pose(self) -> FloatArray | None:
        if self.robot is None or self.task is None:
            return None
        return compose(self.robot, inverse(self.known[self.task.oid].holding))

    def _free_placement(self, oid: str, pose: FloatArray) -> bool:
        """The object can stand at `pose`: inside the field, off walls and other objects, liftable again,
        and it cuts off no free space the robot reaches now (e.g. the only way to the bay)."""
        assert self.world is not None
        i = self.order.index(oid)
        corners = rect_corners(pose, np.array(self.known[oid].size))
        w, h = self.world.grid.width, self.world.grid.height
        if (corners[:, 0] < 0).any() or (corners[:, 0] > w).any() or (corners[:, 1] < 0).any() or (
                corners[:, 1] > h).any():
            return False
        others = [j for j in self.order if j != oid]
        if others:
            oc = rect_corners(np.array([self.belief[j] for j in others]),
                              np.array([self.known[j].size for j in others]))
            if rects_overlap(corners[None], oc).any():
                return False
            robot_here = self._holding(oid, pose)
            if (point_rect_distance(robot_here[None, :2], oc) < self.robot_radius).any():
                return False
        if not self.world.liftable(i, pose):
            return False
        return self.robot is None or not self.world.cuts_free_space(self._state(), i, pose, self.robot)

    def _reachable_temporary(self, oid: str) -> FloatArray:
        """A random free configuration the robot can carry `oid` to from where it is now."""
        assert self.world is not None and self.robot is not None
        i = self.order.index(oid)
        state = self._state()
        for _ in range(200):
            conf = self.world.random_temporary(i, self.rng)
            if self.world.plan_carry(i, self.robot, self._holding(oid, conf), state, smooth=False).ok:
                return conf
        return self.world.random_temporary(i, self.rng)

    def _cancel(self, why: str, then_lower: bool = False) -> None:
        self.get_logger().info(why)
        if then_lower:
            self.phase = Phase.LOWERING
        if not self.cancel_client.service_is_ready():
            if then_lower:
                self._lift(False)
            return
        future = self.cancel_client.call_async(Trigger.Request())
        if then_lower:
            future.add_done_callback(lambda _f: self._lift(False))

    def _lift(self, up: bool) -> None:
        self.phase = Phase.LIFTING if up else Phase.LOWERING
        future = self.lift_client.call_async(SetBool.Request(data=up))
        future.add_done_callback(lambda f, up=up: self._lift_done(up, f))

    def _lift_done(self, up: bool, future: Any) -> None:
        if not self.context.ok():
            return
        task = self.task
        res = future.result()
        if task is None:
            return
        if up and res is not None and not res.success and res.message.strip().endswith(
                f"already carrying object {task.oid}"):
            # an earlier lift of this object was answered too late (the driver had given up waiting):
            # it is on the lift, so this lift has happened
            self.get_logger().info(f"the lift already holds {task.oid}: carrying it")
            res = SetBool.Response(success=True, message=task.oid)
        if res is None or not res.success:
            msg = "no answer" if res is None else res.message
            if up and task.lift_attempts < self.params.lift_retries:
                task.lift_attempts += 1
                self.get_logger().info(f"lift refused ({msg}); approaching again")
                latest = self.known[task.oid].pose if task.oid not in self.placed else self.belief[task.oid]
                self.belief[task.oid] = latest
                self._go(self._holding(task.oid, latest), Phase.GO_HOLD)
                return
            if not up:
                # the lift still holds the object (the driver may still be busy): try again next tick
                self.lower_refusals += 1
                self.warn("lower", f"lower refused ({msg}); retrying")
                if self.lower_refusals % 5 == 0:
                    self._cancel("cancelling the driver's goal before lowering again")
                self.phase = Phase.LOWER_RETRY
                return
            self._task_failed(f"lift refused: {msg}")
            return
        if up:
            self.carrying = task.oid
            self._go(self._holding(task.oid, task.move.target), Phase.GO_TARGET)
            return
        # lowered: the object is where the target says (the driver brought the robot there), or, set down
        # after a cancel, where the robot came to a stop (it goes on a little after the cancel)
        if task.set_down_here:
            stopped = self._carried_pose()
            if stopped is not None:
                task.move = Move(task.move.obj, stopped, Purpose.TEMPORARY)
        self.carrying = None
        self._carry_failures = 0
        self.lower_refusals = 0
        self.belief[task.oid] = np.asarray(task.move.target, dtype=np.float64)
        self.placed.add(task.oid)
        self.perceived_at_placement[task.oid] = self.known[task.oid].pose.copy()
        self.placed_at[task.oid] = self.now()
        if not task.failed:
            # the state changed: earlier failures say nothing about it. A set-down after a failure
            # does not count: the same move would fail again (e.g. an object not recognized yet in
            # the way), so its count goes on and the move is banned after two failures
            self.failures.clear()
        self.event("task_done", id=task.oid, to=task.move.target, ok=True, purpose=task.purpose.value, message="")
        self._last_done = (task.oid, [float(v) for v in task.move.target])
        self.task = None
        self.phase = Phase.IDLE

    def _task_failed(self, why: str) -> None:
        task = self.task
        assert task is not None
        key = (task.oid, np.round(np.asarray(task.move.target, dtype=np.float64), 6).tobytes())
        self.failures[key] = self.failures.get(key, 0) + 1
        self.get_logger().warning(f"task {task.oid} -> {np.round(task.move.target, 3).tolist()} failed: {why}")
        self.event("task_done", id=task.oid, to=task.move.target, ok=False, purpose=task.purpose.value, message=why)
        if self.carrying is not None:
            task.failed = True
            self._carry_failures += 1
            if self._carry_failures == 1 and not same_configs(task.move.target, task.source, tol=0.01):
                # undo, as a failed action in the paper leaves the state unchanged: carry the object back
                # to where it was lifted (it stood there, and the way back is the way it came). Setting
                # it down on the way may box in objects that are not recognized yet
                task.move = Move(task.move.obj, task.source.copy(), Purpose.TEMPORARY)
                self._go(self._holding(task.oid, task.move.target), Phase.GO_TARGET)
                return
            # never leave an object on the lift, never drop it where it is not free: set it down here if
            # that is a free placement, else carry it to another free place the planner can reach
            here = self._carried_pose()
            if here is not None and self._free_placement(task.oid, here):
                task.move = Move(task.move.obj, here, Purpose.TEMPORARY)
                self._lift(False)
                return
            target = self._reachable_temporary(task.oid) if self._carry_failures > 1 else task.move.target
            task.move = Move(task.move.obj, target, Purpose.TEMPORARY if self._carry_failures > 1 else task.purpose)
            self._go(self._holding(task.oid, task.move.target), Phase.GO_TARGET)
            return
        self.task = None
        self.phase = Phase.IDLE
        self.reselect = True


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node: ExecutiveNode | None = None
    try:
        node = ExecutiveNode()
        rclpy.spin(node)
    except (ParameterError, ScenarioError, LibraryError) as exc:
        print(f"executive: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


