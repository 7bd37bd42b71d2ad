"""Wheel odometry with realistic drift: systematic scale errors plus random walks.

Odometry integrates the robot's *true* body-frame displacement of each physics step (what the
wheels actually did, so a blocked robot does not drift forward), distorted by
- a fixed linear scale error (odometry over- or under-reports distance by
  `odom_linear_scale_error`, sign drawn once from the seed), same for x and y of the base;
- a fixed angular scale error on rotation (`odom_angular_scale_error`, sign from the seed);
- a heading random walk of `odom_heading_noise` rad per sqrt(m of travel + 0.2 m per rad turned);
- a position random walk of `odom_position_noise` m per sqrt(m of travel).
The odom frame starts at the robot's start pose (odom pose (0, 0, 0) at t=0), as REP-105 allows.
"""

from __future__ import annotations

import math

import numpy as np
from subgoal_common.geometry import wrap_angle

from .config import SimConfig

TURN_EQUIVALENT_M_PER_RAD = 0.2


class DriftingOdometry:
    """Integrates body-frame displacements into a drifting odom -> base_link pose."""

    def __init__(self, cfg: SimConfig, rng: np.random.Generator) -> None:
        self._rng = rng
        self.linear_scale = 1.0 + cfg.odom_linear_scale_error * float(rng.choice([-1.0, 1.0]))
        self.angular_scale = 1.0 + cfg.odom_angular_scale_error * float(rng.choice([-1.0, 1.0]))
        self._heading_noise = cfg.odom_heading_noise
        self._position_noise = cfg.odom_position_noise
        self.pose = np.zeros(3)  # x, y, theta in odom
        self.twist = np.zeros(3)  # vx, vy, wz in base_link, as measured

    def update(self, dx: float, dy: float, dtheta: float, dt: float) -> None:
        """Add one step of true body-frame motion (dx, dy in the frame at the step's start)."""
        mx = dx * self.linear_scale
        my = dy * self.linear_scale
        mth = dtheta * self.angular_scale
        dist = math.hypot(dx, dy)
        effort = dist + TURN_EQUIVALENT_M_PER_RAD * abs(dtheta)
        if effort > 0.0:
            if self._heading_noise > 0.0:
                mth += float(self._rng.normal(0.0, self._heading_noise * math.sqrt(effort)))
            if self._position_noise > 0.0 and dist > 0.0:
                nx, ny = self._rng.normal(0.0, self._position_noise * math.sqrt(dist), size=2)
                mx += float(nx)
                my += float(ny)
        th = float(self.pose[2])
        mid = th + 0.5 * mth
        c, s = math.cos(mid), math.sin(mid)
        self.pose[0] += c * mx - s * my
        self.pose[1] += s * mx + c * my
        self.pose[2] = wrap_angle(th + mth)
        if dt > 0.0:
            self.twist[:] = (mx / dt, my / dt, mth / dt)
