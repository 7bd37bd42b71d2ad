"""The planner's settings and results: `PlannerSettings`, `Plan` (and its steps), the status and
reason enums. Split from `planner` (whose docstring states the search); re-exported there."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from subgoal_common.geometry import FloatArray


class PlanStatus(Enum):
    """How planning ended."""

    OPTIMAL = "optimal"  # a plan, optimal on the candidate set (an exact pass finished)
    FEASIBLE = "feasible"  # a plan, optimality not proven within the budget
    NO_PLAN = "no_plan"  # proven: no plan exists on the candidate set (see `reason`)
    BUDGET = "budget"  # the budget ran out before any plan was found (not a proof)


class NoPlanReason(Enum):
    """Why there is no plan (with PlanStatus.NO_PLAN, or BUDGET)."""

    NONE = "none"
    BAD_INPUT = "bad_input"  # shapes or values of the inputs are wrong
    GOAL_OVERLAP = "goal_overlap"  # two goal configurations overlap
    GOAL_UNUSABLE = "goal_unusable"  # a goal configuration is off the free space or cannot be held
    OBJECT_ALONE = "object_alone"  # even with every other object removed, an object cannot reach its goal
    LIFT_BLOCKED = "lift_blocked"  # objects that must move, each one's holding pose under the next one (a cycle)
    HOLD_UNDER_GOAL = "hold_under_goal"  # goals whose holding poses lie under each other's goals (a cycle)
    NO_FIRST_MOVE = "no_first_move"  # no object can be moved anywhere from the start
    EXHAUSTED = "exhausted"  # every node reachable on the candidate set was searched
    BUDGET = "budget"  # time or evaluation budget spent


class Mode(Enum):
    """Which search to run."""

    EXACT = "exact"  # A* with weight 1 only
    ANYTIME = "anytime"  # a first plan fast, then better ones until the budget or optimality
    AUTO = "auto"  # EXACT when the set is small (`PlannerSettings.exact_max_objects`), else ANYTIME


@dataclass(frozen=True)
class PlannerSettings:
    """Parameters of the planner (defaults: the values the benchmarks report)."""

    spacing: float = 0.5  # m, lattice of temporary positions
    avoid_goals: bool = True  # no temporary overlapping another object's goal footprint
    mode: Mode = Mode.AUTO
    exact_max_objects: int = 3  # AUTO: exact search up to this many objects
    time_budget: float = 10.0  # s of wall time (anytime passes and the exact search alike)
    max_evaluations: int = 200_000  # World.transfer calls at most (a machine-independent budget)
    # the passes before the last one: (weight, temporaries per object; 0 = all), each pruned by the best
    # plan so far; the last pass is always (1.0, all): it proves optimality when it ends
    passes: tuple[tuple[float, int], ...] = ((3.0, 4), (2.0, 8), (1.5, 16))
    mask_cache: int = 4096  # states whose C-space masks the World keeps while planning
    seed: int = 0  # tie-breaking among equal keys (a deterministic function of it)
    # loaded part of the heuristic from paths among the static obstacles only (object alone): one path
    # query per candidate, far tighter than straight lines around walls
    static_heuristic: bool = True
    # a greedy first plan (`_FirstPlan`: goal dependency order, blockers to buffers) before the A* passes;
    # its cost prunes them. Off: the passes alone (as before issue 16's first-plan work)
    first_plan: bool = True
    improve_trials: int = 2000  # local search on the first plan: candidate plans costed at most (per descent)
    recreate_rounds: int = 0  # ruin-and-recreate rounds after the local search (`LocalSearch.recreate`)

    def problems(self) -> list[str]:
        """What is wrong with these settings (empty when usable)."""
        out = []
        if not (math.isfinite(self.spacing) and self.spacing > 0):
            out.append(f"spacing must be > 0 m, got {self.spacing}")
        if not (self.time_budget > 0):
            out.append(f"time_budget must be > 0 s, got {self.time_budget}")
        if self.max_evaluations <= 0:
            out.append(f"max_evaluations must be > 0, got {self.max_evaluations}")
        if any(not (w >= 1.0) or k < 0 for w, k in self.passes):
            out.append(f"passes must be (weight >= 1, temporaries >= 0), got {self.passes}")
        return out


@dataclass(frozen=True)
class PlanStep:
    """One transfer of the plan: carry object `obj` to `target`, at `cost` metres of robot travel."""

    obj: int
    target: FloatArray
    cost: float
    temporary: bool  # the target is not the object's goal


@dataclass(frozen=True)
class Plan:
    """The planner's answer. `steps` is empty unless a plan was found (status OPTIMAL or FEASIBLE)."""

    status: PlanStatus
    start: FloatArray  # (N, 3)
    robot: FloatArray  # (3,)
    goal: FloatArray  # (N, 3)
    steps: tuple[PlanStep, ...] = ()
    cost: float = math.inf  # m, sum of the steps' costs
    lower_bound: float = 0.0  # m, no plan on the candidate set costs less
    reason: NoPlanReason = NoPlanReason.NONE
    detail: str = ""  # one line for people
    evaluations: int = 0  # World.transfer calls made (memo misses)
    expansions: int = 0
    # (weight, cost of the best plan after the pass); weight 0: the greedy first plan
    passes: tuple[tuple[float, float], ...] = ()
    time_s: float = 0.0
    candidates: int = 0  # temporary configurations per object (mean)
    holding: FloatArray | None = field(default=None, repr=False)  # (N, 3) holding offsets, for robots()
    first_s: float = math.nan  # s from the call to the first plan found (nan: none)
    # transfers beyond one per misplaced object that every plan makes (a minimum feedback vertex set of the
    # proven goal dependencies; -1: not computed)
    forced_moves: int = -1

    @property
    def ok(self) -> bool:
        return self.status in (PlanStatus.OPTIMAL, PlanStatus.FEASIBLE)

    def __len__(self) -> int:
        return len(self.steps)

    def states(self) -> FloatArray:
        """The time series f(0..T) of the plan (T = number of transfers): what `acquire` takes."""
        out = [np.array(self.start, dtype=np.float64)]
        for st in self.steps:
            nxt = out[-1].copy()
            nxt[st.obj] = st.target
            out.append(nxt)
        return np.stack(out)

    def robots(self) -> FloatArray:
        """Robot poses f(0..T): the start pose, then the holding pose after every set-down."""
        from subgoal_common.geometry import compose

        out = [np.array(self.robot, dtype=np.float64)]
        for st in self.steps:
            assert self.holding is not None
            out.append(compose(np.asarray(st.target, dtype=np.float64), self.holding[st.obj]))
        return np.stack(out)

    def summary(self) -> str:
        """One line for people."""
        if self.ok:
            temps = sum(s.temporary for s in self.steps)
            return (f"{self.status.value}: {len(self.steps)} transfers ({temps} temporary), {self.cost:.2f} m "
                    f"(lower bound {self.lower_bound:.2f} m), {self.evaluations} transfers evaluated, "
                    f"{self.time_s:.2f} s")
        return f"{self.status.value} ({self.reason.value}): {self.detail}"
