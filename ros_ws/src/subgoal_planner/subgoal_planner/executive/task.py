"""The executive's task vocabulary: phases of a transfer, the task under way, the driver's links and
the timing constants every part of the machine shares."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from subgoal_common.geometry import FloatArray

from ..core.rearrange import Move, Purpose
from .identify import GoalLink

WARN_PERIOD_S = 5.0
MAX_TICK_S = 2.0  # s between two decision ticks beyond which the gap is a clock jump, not age
VERIFY_FRESH_S = 0.2  # s: a robot pose at least this much newer than "reached" confirms it
VERIFY_TIMEOUT_S = 3.0  # s to wait for such a pose before lowering anyway
MAX_TARGET_RESENDS = 2
ACK_S = 2.0  # s without a driver status for a goal before it is sent again (the driver may not have
# been matched when it was sent)
STARTUP_S = 10.0  # s to wait for the answer to the start-up lower request
CHECK_WAIT_S = 1.0  # s at the holding pose waiting for a fresh estimate of the object
REFINE_M, REFINE_RAD = 0.015, 0.026  # a close look this far off the estimate used: approach again
MAX_REFINEMENTS = 2
FAILED_STATES = ("blocked", "refused", "aborted")
TARGET_ROUNDING = 1e-4  # m and rad: a code's target this close to the scenario's goal is that goal


def counted_age(age: float, last_tick: float, now: float) -> float:
    """`age` plus the time since the last tick, unless that gap is a clock jump (the node's clock
    lags while it decides and then jumps: a jump is not time the driver had)."""
    gap = now - last_tick
    return age + gap if 0.0 <= gap <= MAX_TICK_S else age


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


@dataclass(frozen=True)
class DriverLinks:
    """Which of the driver's endpoints the node can reach now."""

    goal_subscribed: bool = True
    lift_ready: bool = True
    cancel_ready: bool = True


@dataclass
class Task:
    """One transfer under way."""

    move: Move
    oid: str
    source: FloatArray
    purpose: Purpose
    goal: GoalLink = field(default_factory=GoalLink)
    goal_age: float = 0.0  # s the driver has had the current goal (acknowledged)
    last_tick: float = math.inf
    lift_attempts: int = 0
    refinements: int = 0
    arrived_at: float = 0.0
    seen_at_arrival: int = 0
    reached_at: float | None = None  # s the driver reported the target pose reached
    target_resends: int = 0  # target goals sent again because the robot was not where "reached" said
    failed: bool = False  # the move failed while carrying: the object is carried back or set down where free
    set_down_here: bool = False  # set down where the robot stopped (after a cancel), not at a planned target
    aside: bool = False  # moved aside so that exploration can look behind it (see `aside.py`)
