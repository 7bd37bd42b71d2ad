"""Test support: a SimWorld driven by DriverCore in one thread (no ROS), sensors at the sim's rates.

The core is the node's logic itself; only the message transport is left out (commands can be
delayed by a few physics steps to stand in for it).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from omni_robot_driver.core import CoreConfig, DriverCore, Output
from omni_robot_driver.goals import Goal, GoalState, Status
from omni_robot_driver.localization import scan_points
from omni_robot_driver.params import parse_params
from omni_robot_driver.planning import KnownObject, build_world
from omni_robot_sim.config import SimConfig
from omni_robot_sim.world import SimWorld
from subgoal_common.geometry import compose, inverse
from subgoal_common.occupancy import MapGrid
from subgoal_common.scenario import Scenario

FloatArray = NDArray[np.float64]


@dataclass
class Record:
    """What happened during a run: poses by stamp (s) and every status report."""

    t: list[float] = field(default_factory=list)
    truth: list[FloatArray] = field(default_factory=list)
    localized: list[FloatArray] = field(default_factory=list)
    odometry: list[FloatArray] = field(default_factory=list)  # raw odometry mapped by the start pose
    statuses: list[Status] = field(default_factory=list)
    paths: list[FloatArray] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    contacts: list[str] = field(default_factory=list)  # what the robot (or its load) touched, per physics step

    def errors(self) -> tuple[FloatArray, FloatArray]:
        """Position errors (m) of the localised pose and of raw odometry against the truth."""
        tr = np.array(self.truth)
        loc = np.linalg.norm(np.array(self.localized)[:, :2] - tr[:, :2], axis=1)
        odo = np.linalg.norm(np.array(self.odometry)[:, :2] - tr[:, :2], axis=1)
        return loc, odo


class ClosedLoop:
    """SimWorld + DriverCore; `run_until` steps physics and feeds odometry, scans and ticks."""

    def __init__(self, scenario: Scenario, sim: dict[str, Any] | None = None, params: dict[str, Any] | None = None,
                 known: tuple[str, ...] | None = None, cmd_delay_steps: int = 3, tick_skips: tuple[int, ...] = (1,),
                 seed: int = 0) -> None:
        """`known`: the objects the core is told about (default all); `cmd_delay_steps`: physics steps
        between a command and its effect; `tick_skips`: control periods between two ticks, drawn at
        random from this tuple (sim time advancing in jumps)."""
        self.world = SimWorld(scenario, SimConfig(**(sim or {})))
        self.cfg = self.world.cfg
        p = parse_params(params or {})
        self.period_ns = round(1e9 / p.control_rate)
        self.core = DriverCore(CoreConfig.from_params(p, scenario.robot_radius, scenario.robot_start))
        self.start = np.array(scenario.robot_start)
        self.core.set_map(MapGrid(self.world.occupancy() > 50, scenario.cell))
        ids = [o.id for o in scenario.objects] if known is None else list(known)
        self.set_objects(ids)
        self.rec = Record()
        self._cmds: deque[tuple[int, tuple[float, float, float]]] = deque()
        self.delay_ns = cmd_delay_steps * round(self.cfg.physics_dt * 1e9)
        self.build_world()
        self._stamp = 0
        self._rng = np.random.default_rng(seed)
        self._skips = tick_skips
        self._next_tick = 0

    def set_objects(self, ids: list[str]) -> None:
        """Tell the core these objects, at their true poses (a perfect perception)."""
        sc = self.world.scenario
        objs = []
        for oid in ids:
            o = sc.objects[sc.index(oid)]
            objs.append(KnownObject(oid, self.world.object_pose(oid), np.array(o.size), np.array(o.holding)))
        self.core.on_objects(objs, self.world.time_ns)

    def build_world(self) -> None:
        req = self.core.world_request()
        if req is not None:
            self._take(self.core.set_world(req, build_world(req.grid, req.robot_radius, req.objects)))

    def _take(self, out: Output) -> None:
        if out.cmd is not None:
            self._cmds.append((self.world.time_ns + self.delay_ns, out.cmd))
        self.rec.statuses += out.statuses
        if out.path is not None:
            self.rec.paths.append(out.path)
        self.rec.log += out.log + [text for _, text in out.warnings]

    def goal(self, x: float, y: float, theta: float) -> str:
        self._stamp += 1
        stamp = f"{self._stamp}.000000000"
        self._take(self.core.on_goal(Goal(stamp, np.array([x, y, theta])), self.world.time_ns))
        return stamp

    def lift(self, up: bool) -> tuple[bool, str]:
        refusal = self.core.lift_refusal(up)
        if refusal is not None:
            return False, refusal
        res = self.world.lift() if up else self.world.lower()
        self.rec.log += self.core.lift_done(up, res.ok, res.message, self.world.time_ns)
        return res.ok, res.message

    def last_status(self, stamp: str) -> Status | None:
        mine = [s for s in self.rec.statuses if s.goal == stamp]
        return mine[-1] if mine else None

    def run_until_final(self, stamp: str, timeout_s: float) -> Status:
        """Step until the goal's status is final (or the timeout, sim seconds)."""
        end = self.world.time_ns + round(timeout_s * 1e9)
        while self.world.time_ns < end:
            self.step()
            st = self.last_status(stamp)
            if st is not None and st.state is not GoalState.ACTIVE:
                self.run_for(0.3)
                return st
        raise AssertionError(f"goal {stamp} not final after {timeout_s} s: {self.last_status(stamp)}")

    def run_for(self, seconds: float) -> None:
        end = self.world.time_ns + round(seconds * 1e9)
        while self.world.time_ns < end:
            self.step()

    def step(self) -> None:
        w = self.world
        while self._cmds and self._cmds[0][0] <= w.time_ns:
            w.set_command(*self._cmds.popleft()[1])
        w.step()
        if w.last_step.blocked:
            self.rec.contacts.append(str(w.last_step.blocker))
        t = w.time_ns
        if t % round(1e9 / self.cfg.odom_rate) == 0:
            odom = w.odometry.pose.copy()
            pose, _ = self.core.on_odom(t, odom, tuple(w.odometry.twist))
            if pose is not None:
                self.rec.t.append(t * 1e-9)
                self.rec.truth.append(w.robot_pose)
                self.rec.localized.append(pose)
                self.rec.odometry.append(compose(self.start, odom))
        if t % round(1e9 / self.cfg.scan_rate) == 0:
            scan = w.scan()
            pts = scan_points(scan.angle_min, scan.angle_increment, scan.ranges, self.cfg.laser_range_min,
                              self.cfg.laser_range_max)
            self.core.on_scan(t, pts)
        if t >= self._next_tick:
            self._next_tick = t + self.period_ns * int(self._rng.choice(self._skips))
            self._take(self.core.tick(t))

    def travelled(self) -> float:
        """Metres the robot really moved so far."""
        if len(self.rec.truth) < 2:
            return 0.0
        tr = np.array(self.rec.truth)[:, :2]
        return float(np.linalg.norm(np.diff(tr, axis=0), axis=1).sum())

    def truth_to(self, goal: tuple[float, float, float]) -> tuple[float, float]:
        """(m, rad) from the true pose to a goal."""
        p = self.world.robot_pose
        return math.hypot(p[0] - goal[0], p[1] - goal[1]), abs(math.remainder(float(p[2] - goal[2]), 2 * math.pi))

    def truth_error(self) -> tuple[float, float]:
        """(m, rad) between the localised and the true pose now."""
        loc = self.core.pose()
        assert loc is not None
        d = compose(inverse(self.world.robot_pose), loc)
        return math.hypot(d[0], d[1]), abs(float(d[2]))

    def close(self) -> None:
        self.world.close()
