"""The exploration mission's vocabulary: phases, goals, tour points and the records of candidates
being approached or deferred (`mission.Explorer` uses them; the node and the tests import them
from `mission`)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

from .approach import ApproachPose, Candidate
from .planner import CoverMethod, TourPoint


class Phase(Enum):
    """Mission phase; `published` is the /exploration/state name."""

    STARTING = "starting"
    EXPLORING = "exploring"
    APPROACHING = "approaching"
    DWELLING = "dwelling"
    WAITING = "waiting"
    RETURNING = "returning"
    DONE = "done"

    @property
    def published(self) -> str:
        return {Phase.STARTING: "waiting", Phase.DWELLING: "approaching"}.get(self, self.value)


class GoalKind(Enum):
    TOUR = "tour"
    APPROACH = "approach"
    RETURN = "return"


class PointStatus(Enum):
    PENDING = "pending"
    REACHED = "reached"
    COVERED = "covered"  # skipped: its cells were sensed on the way
    SKIPPED = "skipped"  # skipped: the driver refused / was blocked / timed out


@dataclass(frozen=True)
class GoalCommand:
    """Publish this pose (map frame) on /goal_pose with this stamp."""

    pose: tuple[float, float, float]
    stamp_ns: int
    kind: GoalKind


@dataclass(frozen=True)
class MissionConfig:
    """Mission parameters (the node's parameters of the same names)."""

    sensing_radius: float = 0.8
    plan_margin: float = 0.05
    robot_radius: float = 0.2
    candidate_spacing: float = 0.1
    cover_method: CoverMethod = CoverMethod.LATTICE
    prune_along_path: bool = False
    approach_distance: float = 0.6
    approach_attempts: int = 3
    dwell_s: float = 1.0
    goal_timeout_s: float = 120.0
    status_timeout_s: float = 5.0
    retry_delay_s: float = 1.0
    max_aborts: int = 2
    object_settle_s: float = 2.0
    foreign_hold_s: float = 5.0
    candidate_merge_dist: float = 0.3
    object_margin: float = 0.15
    mop_up_rounds: int = 2
    return_attempts: int = 3
    return_tolerance: float = 0.15


@dataclass
class _Point:
    point: TourPoint
    status: PointStatus = PointStatus.PENDING
    note: str = ""
    retried: bool = False


@dataclass
class _Goal:
    cmd: GoalCommand
    sent_ns: int
    acked_ns: int | None = None  # first status naming it


RETRY_MOVE_M = 0.5  # a candidate without an approach pose is tried again once the robot moved this far
RETRY_OBJECT_MOVE_M = 0.1  # ... or a recognized object did (or one came or went)


@dataclass
class _Deferred:
    """A candidate that had no reachable approach pose: where the robot and the recognized objects
    stood then, how often so far."""

    x: float
    y: float
    robot: tuple[float, float]
    objects: dict[str, tuple[float, float]]
    times: int = 1


@dataclass
class _Task:
    """Approaching one candidate."""

    cand: Candidate
    poses: list[ApproachPose]
    tries: int = 0  # poses driven to (or failed) so far
    resume: Phase = Phase.EXPLORING
    tried: list[tuple[float, float]] = field(default_factory=list)

    @property
    def current(self) -> ApproachPose:
        return self.poses[0]


def fmt_pose(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in p) + ")"
