"""Holonomic path following: straight legs with a speed profile, P on heading, exact final approach.

The planner's path is a polyline of poses. Each consecutive pair is a *leg*: a straight move
(the heading interpolated along it) or, where the position does not change, a turn in place
(the carried footprint only turns where the planner checked the sweep). On a move leg the
commanded velocity (map frame) is

    v = v_along * u - k_cross * e

with u the leg's direction, e the offset from the leg's line, and v_along from a profile: at most
the speed limit, at most sqrt(v_end^2 + 2 a r) (braking to the leg's end speed over the r metres
left), at most v_end + k_pos * r (a P law at a stop, so no sqrt-law chatter), at least `min_speed`.
The end speed of a leg is 0 before a turn in place and at the goal, else the speed at which
switching direction overshoots the corner by at most `corner_deviation`
(v_c = sqrt(2 a dev) / (2 sin(phi / 2)) for a corner of phi), and braking-feasible for the legs after.
Within `final_radius` of the goal a P law on (x, y) takes over (speed = k_pos * distance, limited);
the goal is reached when position and heading are within tolerance and the measured velocity has
settled, on every command for `settle_time` (a late pose passing the goal is not "reached").

Heading: `HeadingMode.FREE` (empty robot, a disk: turn to the goal heading right away) or
`HeadingMode.PATH` (carrying: follow the path's headings, slowing the translation down when the
heading error grows, since the load's far corner swings with it).

Commands are limited in acceleration using the *measured* time since the previous command (sim
time may advance in jumps), the component across the leg first (so a corner's sideways velocity
is braked at full deceleration), and converted to base_link with the heading at mid-period. Ahead
of a corner, braking and the switch to the next leg start `latency` seconds early (the pose is a
little old and the command acts a little late).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import NDArray
from subgoal_common.geometry import wrap_angle

FloatArray = NDArray[np.float64]
ROTATION_EQUIVALENT_M = 0.2  # m of progress per radian turned (stall detection)
MAX_DT = 0.25  # s; a longer gap between commands is limited as if it were this long


class HeadingMode(Enum):
    """How the heading is controlled along the path."""

    FREE = "free"
    PATH = "path"


class Phase(Enum):
    """What the follower is doing."""

    FOLLOW = "follow"
    TURN = "turn"
    FINAL = "final"
    REACHED = "reached"


@dataclass(frozen=True)
class ControlSettings:
    """Limits, gains and tolerances of the follower (SI units, rad)."""

    max_speed: float = 0.4
    max_angular_speed: float = 1.0
    max_accel: float = 0.5
    max_angular_accel: float = 2.0
    position_gain: float = 2.0
    heading_gain: float = 2.5
    cross_track_gain: float = 3.0
    corner_deviation: float = 0.015
    min_speed: float = 0.02
    goal_tolerance_xy: float = 0.01
    goal_tolerance_yaw: float = math.radians(1.0)
    period: float = 0.05  # s, nominal time between commands
    final_radius: float = 0.08  # m, the P law on the goal takes over within this distance
    turn_tolerance: float = 0.02  # rad, a turn in place is done within this
    heading_slowdown: tuple[float, float] = (0.02, 0.08)  # rad: full speed below, stopped above (PATH mode)
    settle_speed: float = 0.015  # m/s: the goal is reached only when the measured speed is below this
    settle_rate: float = 0.03  # rad/s: and the measured turn rate below this
    settle_time: float = 0.15  # s: all of it, on every command for this long (a late pose can mislead once)
    latency: float = 0.1  # s from a pose to its command taking effect: braking and corners start this early


@dataclass(frozen=True)
class Command:
    """Body-frame velocity command and the follower's view of the progress."""

    vx: float
    vy: float
    wz: float
    phase: Phase
    remaining: float  # m of path left
    progress: float  # remaining + ROTATION_EQUIVALENT_M * turning left (what stall detection watches)
    leg: int


@dataclass(frozen=True)
class Leg:
    """One straight piece of the path (a turn in place when `length` is 0)."""

    a: FloatArray
    b: FloatArray
    length: float
    u: FloatArray
    turn: float
    v_max: float
    v_end: float = 0.0

    @property
    def is_turn(self) -> bool:
        return self.length < 1e-4


def make_legs(poses: FloatArray, mode: HeadingMode, st: ControlSettings) -> list[Leg]:
    """Legs of a path with their speed limits and end speeds (backward braking pass)."""
    raw: list[Leg] = []
    for a, b in itertools.pairwise(poses):
        d = b[:2] - a[:2]
        length = float(math.hypot(d[0], d[1]))
        turn = wrap_angle(float(b[2] - a[2])) if mode is HeadingMode.PATH else 0.0
        if length < 1e-4 and abs(turn) < 1e-6:
            continue
        u = d / length if length >= 1e-4 else np.zeros(2)
        v_max = st.max_speed
        if length >= 1e-4 and abs(turn) > 1e-6:  # the heading must keep up with the move
            v_max = min(v_max, 0.8 * st.max_angular_speed * length / abs(turn))
        raw.append(Leg(a.copy(), b.copy(), length if length >= 1e-4 else 0.0, u, turn, v_max))
    legs: list[Leg] = []
    v_next_end = 0.0
    for i in range(len(raw) - 1, -1, -1):
        leg = raw[i]
        if i == len(raw) - 1:
            v_end = 0.0
        else:
            nxt = raw[i + 1]
            if leg.is_turn or nxt.is_turn:
                v_end = 0.0
            else:
                cos_phi = float(np.clip(np.dot(leg.u, nxt.u), -1.0, 1.0))
                phi = math.acos(cos_phi)
                v_end = st.max_speed if phi < 1e-3 else math.sqrt(2.0 * st.max_accel * st.corner_deviation) / (
                    2.0 * math.sin(0.5 * phi))
                v_end = min(v_end, leg.v_max, nxt.v_max,
                            math.sqrt(v_next_end**2 + 2.0 * st.max_accel * nxt.length))
        legs.append(Leg(leg.a, leg.b, leg.length, leg.u, leg.turn, leg.v_max, v_end))
        v_next_end = v_end
    legs.reverse()
    return legs


def _profile(err: float, v_max: float, accel: float, gain: float, v_end: float = 0.0) -> float:
    """Speed toward a stop `err` away: min(limit, braking sqrt law, P law), >= 0."""
    e = max(0.0, err)
    return min(v_max, math.sqrt(v_end * v_end + 2.0 * accel * e), v_end + gain * e)


class PathFollower:
    """Follows one path; `step(pose, t)` returns the next command (see the module docstring)."""

    def __init__(self, poses: FloatArray, mode: HeadingMode, settings: ControlSettings,
                 velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if len(poses) < 2:
            poses = np.vstack([poses, poses])
        self.st = settings
        self.mode = mode
        self.goal = poses[-1].copy()
        self._poses = poses
        self.legs = make_legs(poses, mode, settings)
        self.leg = 0
        self._v = np.array(velocity[:2], dtype=np.float64)  # last commanded velocity, map frame
        self._w = float(velocity[2])
        self._t: float | None = None
        self._settled_since: float | None = None
        self.phase = Phase.FOLLOW if self.legs else Phase.FINAL

    def retune(self, settings: ControlSettings) -> None:
        """New limits, gains and tolerances from the next step on (a run-time parameter change): the legs'
        speed limits are recomputed for the same path (the same legs: which ones there are depends on the
        path only), and the progress along it is kept."""
        self.st = settings
        self.legs = make_legs(self._poses, self.mode, settings)

    @property
    def velocity(self) -> tuple[float, float, float]:
        """The last commanded velocity (vx, vy in map, wz)."""
        return float(self._v[0]), float(self._v[1]), self._w

    def _remaining(self, pose: FloatArray) -> tuple[float, float]:
        """(metres, radians) of path left from the current leg on."""
        if not self.legs or self.leg >= len(self.legs):
            return math.hypot(self.goal[0] - pose[0], self.goal[1] - pose[1]), abs(wrap_angle(self.goal[2] - pose[2]))
        leg = self.legs[self.leg]
        s = float(np.dot(pose[:2] - leg.a[:2], leg.u)) if not leg.is_turn else 0.0
        dist = max(0.0, leg.length - s) + sum(lg.length for lg in self.legs[self.leg + 1:])
        if self.mode is HeadingMode.PATH:
            frac = 0.0 if leg.is_turn else min(1.0, max(0.0, s / leg.length))
            turn = abs(wrap_angle(leg.b[2] - pose[2])) if leg.is_turn else abs(leg.turn) * (1.0 - frac)
            turn += sum(abs(lg.turn) for lg in self.legs[self.leg + 1:])
        else:
            turn = abs(wrap_angle(self.goal[2] - pose[2]))
        return dist, turn

    def step(self, pose: FloatArray, t: float, measured: tuple[float, float, float] | None = None) -> Command:
        """The command for the robot at `pose` (map) at time `t` (s); `measured`: its body velocity
        (the goal counts as reached only once the robot has settled there)."""
        st = self.st
        pose = np.asarray(pose, dtype=np.float64)
        dt = st.period if self._t is None else min(MAX_DT, max(0.0, t - self._t))
        self._t = t
        if self.phase is Phase.REACHED:
            return self._out(np.zeros(2), 0.0, pose, dt, stop=True)
        # advance over finished legs
        while self.leg < len(self.legs):
            leg = self.legs[self.leg]
            if leg.is_turn:
                if abs(wrap_angle(leg.b[2] - pose[2])) > st.turn_tolerance:
                    break
            elif float(np.dot(pose[:2] - leg.a[:2], leg.u)) < leg.length - 0.002 - self._lead(leg):
                break
            self.leg += 1
        to_goal = self.goal[:2] - pose[:2]
        dist_goal = float(math.hypot(to_goal[0], to_goal[1]))
        last = self.leg >= len(self.legs) - 1
        final = self.leg >= len(self.legs) or (last and not self.legs[-1].is_turn and dist_goal < st.final_radius)
        if final:
            yaw_err = wrap_angle(self.goal[2] - pose[2])
            settled = measured is None or (math.hypot(measured[0], measured[1]) < st.settle_speed
                                           and abs(measured[2]) < st.settle_rate)
            if dist_goal < st.goal_tolerance_xy and abs(yaw_err) < st.goal_tolerance_yaw and settled:
                if self._settled_since is None:
                    self._settled_since = t
                if t - self._settled_since >= st.settle_time:
                    self.phase = Phase.REACHED
                    return self._out(np.zeros(2), 0.0, pose, dt, stop=True)
            else:
                self._settled_since = None
            self.phase = Phase.FINAL
            speed = _profile(dist_goal, st.max_speed, st.max_accel, st.position_gain)
            v = to_goal / dist_goal * speed if dist_goal > 1e-9 else np.zeros(2)
            w = math.copysign(_profile(abs(yaw_err), st.max_angular_speed, st.max_angular_accel, st.heading_gain),
                              yaw_err)
            return self._out(v, w, pose, dt)
        leg = self.legs[self.leg]
        if leg.is_turn:
            self.phase = Phase.TURN
            hold = leg.a[:2] - pose[:2]
            v = np.clip(st.position_gain * hold, -0.1, 0.1)
            err = wrap_angle(leg.b[2] - pose[2])
            w = math.copysign(_profile(abs(err), st.max_angular_speed, st.max_angular_accel, st.heading_gain), err)
            return self._out(v, w, pose, dt)
        self.phase = Phase.FOLLOW
        rel = pose[:2] - leg.a[:2]
        s = float(np.dot(rel, leg.u))
        e = rel - s * leg.u
        r = leg.length - s
        r_eff = r - self._lead(leg)  # where the robot will be when this command acts
        v_along = max(_profile(r_eff, leg.v_max, st.max_accel, st.position_gain, leg.v_end),
                      min(st.min_speed, leg.v_max) if r > 0.0 else 0.0)
        v_cross = -st.cross_track_gain * e
        norm = float(math.hypot(v_cross[0], v_cross[1]))
        if norm > 0.5 * st.max_speed:
            v_cross *= 0.5 * st.max_speed / norm
        if self.mode is HeadingMode.PATH:
            frac = min(1.0, max(0.0, s / leg.length))
            ref = leg.a[2] + leg.turn * frac
            err = wrap_angle(ref - pose[2])
            lo, hi = st.heading_slowdown
            slow = min(1.0, max(0.0, 1.0 - (abs(err) - lo) / (hi - lo)))
            v_along *= slow
            w = leg.turn / leg.length * v_along + st.heading_gain * err
        else:
            err = wrap_angle(self.goal[2] - pose[2])
            w = math.copysign(_profile(abs(err), st.max_angular_speed, st.max_angular_accel, st.heading_gain), err)
        return self._out(v_along * leg.u + v_cross, w, pose, dt, along=leg.u)

    def _lead(self, leg: Leg) -> float:
        """Metres the robot moves along a leg during the latency, at the current commanded speed
        (only ahead of a corner: before a stop the P law is left to do its job)."""
        if leg.v_end <= 0.0:
            return 0.0
        return max(0.0, float(np.dot(self._v, leg.u))) * self.st.latency

    def _out(self, v: FloatArray, w: float, pose: FloatArray, dt: float, stop: bool = False,
             along: FloatArray | None = None) -> Command:
        """Limit speed and acceleration (across the leg first: staying on the path beats speed),
        convert to base_link, package with the progress."""
        st = self.st
        if stop:
            self._v[:] = 0.0
            self._w = 0.0
        else:
            speed = float(math.hypot(v[0], v[1]))
            if speed > st.max_speed:
                v = v * (st.max_speed / speed)
            w = max(-st.max_angular_speed, min(st.max_angular_speed, w))
            dv = v - self._v
            lim = st.max_accel * dt
            n = float(math.hypot(dv[0], dv[1]))
            if lim <= 0.0:
                dv = np.zeros(2)
            elif n > lim and along is not None:
                dv_along = float(np.dot(dv, along))
                dv_cross = dv - dv_along * along
                nc = float(math.hypot(dv_cross[0], dv_cross[1]))
                if nc >= lim:
                    dv = dv_cross * (lim / nc)
                else:
                    rest = math.sqrt(lim * lim - nc * nc)
                    dv = dv_cross + max(-rest, min(rest, dv_along)) * along
            elif n > lim:
                dv *= lim / n
            self._v = self._v + dv
            lim_w = st.max_angular_accel * dt
            self._w += max(-lim_w, min(lim_w, w - self._w))
        mid = float(pose[2]) + 0.5 * self._w * st.period
        c, s = math.cos(mid), math.sin(mid)
        vx = c * self._v[0] + s * self._v[1]
        vy = -s * self._v[0] + c * self._v[1]
        dist, turn = self._remaining(pose)
        return Command(float(vx), float(vy), float(self._w), self.phase, dist,
                       dist + ROTATION_EQUIVALENT_M * turn, self.leg)
