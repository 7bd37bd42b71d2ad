"""Random rearrangement scenarios (`subgoal-scenario random`) and a solvability check
(`subgoal-scenario check`).

A generated scenario is one the robot can do: the field's walls, K static boxes kept apart from the
walls and from each other by more than the robot's width (no sealed pockets), objects of the suite's
two shapes (0.4 x 0.3 m held 0.45 m behind, 0.3 x 0.3 m held 0.4 m behind) at headings of 0, 90,
180 or 270 degrees. Order and buffers matter: the goals are drawn first, then a share `interlock`
of the starts is drawn next to another object's goal (the start footprint or its holding pose then
overlaps that goal, so that object must leave before the other is placed, and cycles force
temporary moves); no object is drawn onto the holding pose of one drawn before it, so that the
"holding pose under another object" relations form no cycle. A draw is kept only when
1. the scenario loader accepts it (`scenario_from_mapping`, `World.check_scenario`): inside the
   field, no overlaps, every holding pose reachable;
2. no certificate of infeasibility holds (`certificates.quick_no_plan`);
3. the planner's greedy first plan (`_FirstPlan`, bounded by path queries, not by time) finds a
   plan: the scenario is solvable, by a plan `World.transfer` replays.
Everything is drawn from one `numpy.random.Generator(seed)` and the planner check is bounded by
evaluations, so the same settings give the same file on every machine.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml
from subgoal_common.geometry import compose, point_rect_distance, rect_corners, rects_overlap
from subgoal_common.scenario import MAX_OBJECTS, Scenario, ScenarioError, scenario_from_mapping
from subgoal_common.world import World, same_config

from .candidates import candidate_set
from .certificates import quick_no_plan
from .first_plan import _FirstPlan
from .plan_types import Mode, PlannerSettings, PlanStatus
from .planner import plan_rearrangement
from .transfers import TransferCache

# (size, holding offset): the suite's two object shapes
SHAPES: tuple[tuple[tuple[float, float], tuple[float, float, float]], ...] = (
    ((0.4, 0.3), (-0.45, 0.0, 0.0)),
    ((0.3, 0.3), (-0.4, 0.0, 0.0)),
)
HEADINGS = (0.0, math.pi / 2, math.pi, -math.pi / 2)
LETTERS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"


@dataclass(frozen=True)
class GeneratorSettings:
    """What `random_scenario` draws (defaults: the CLI's)."""

    objects: int
    seed: int = 0
    width: float = 5.0  # m
    height: float = 4.0  # m
    obstacles: int = 2  # static boxes
    cell: float = 0.05  # m
    robot_radius: float = 0.2  # m
    interlock: float = 0.6  # share of starts drawn next to another object's goal
    attempts: int = 300  # draws before giving up
    # path queries of the planner check per draw (bounds a failing draw); 0: 300 per object
    verify_evaluations: int = 0

    def problems(self) -> list[str]:
        """What is wrong with these settings (empty when usable), one phrase each."""
        out = []
        if not 1 <= self.objects <= MAX_OBJECTS:
            out.append(f"objects must be 1..{MAX_OBJECTS}, got {self.objects}")
        if self.seed < 0:
            out.append(f"seed must be >= 0, got {self.seed}")
        for name, v in (("width", self.width), ("height", self.height)):
            if not (math.isfinite(v) and 1.5 <= v <= 20.0):
                out.append(f"field {name} must be 1.5..20 m, got {v}")
        if not 0 <= self.obstacles <= 20:
            out.append(f"obstacles must be 0..20, got {self.obstacles}")
        if not 0.0 <= self.interlock <= 1.0:
            out.append(f"interlock must be 0..1, got {self.interlock}")
        return out


class GenerationError(Exception):
    """No scenario passed the checks within the attempts (one line)."""


@dataclass
class _Draft:
    """One draw under way: the boxes (E, 4, 2 corners) and the objects placed so far."""

    boxes: list[tuple[float, float, float, float]]
    box_corners: np.ndarray
    shapes: list[int]
    goals: list[tuple[float, float, float]]
    starts: list[tuple[float, float, float]]


def _r(x: float) -> float:
    """To a multiple of 5 cm: holding poses off the grid's cell corners can miss the clearance test of
    the path planner's grid by a fraction of a cell (the loader then rejects the draw)."""
    return round(round(float(x) / 0.05) * 0.05, 2)


class _Drawer:
    """The draws of one scenario, all from one generator."""

    def __init__(self, s: GeneratorSettings, rng: np.random.Generator) -> None:
        self.s = s
        self.rng = rng
        # the robot at a holding pose: clear of walls and boxes by its radius plus the path planner's
        # clearance (sqrt 2 over it, as the loader's default start does)
        self.reach = s.robot_radius + s.cell * (math.sqrt(2.0) / 2.0 + 0.05) * math.sqrt(2.0)

    def boxes(self) -> tuple[list[tuple[float, float, float, float]], np.ndarray]:
        s, gap = self.s, 2.0 * self.reach + 0.1  # wider than the robot: nothing sealed off
        out: list[tuple[float, float, float, float]] = []
        corners: list[np.ndarray] = []
        for _ in range(50 * max(1, s.obstacles)):
            if len(out) >= s.obstacles:
                break
            w, h = (_r(v) for v in self.rng.uniform(0.3, 0.9, size=2))
            if s.width - w < 2 * gap or s.height - h < 2 * gap:
                continue
            x, y = _r(self.rng.uniform(gap, s.width - gap - w)), _r(self.rng.uniform(gap, s.height - gap - h))
            c = rect_corners(np.array([x + w / 2, y + h / 2, 0.0]), np.array([w, h])).reshape(4, 2)
            grown = rect_corners(np.array([x + w / 2, y + h / 2, 0.0]), np.array([w + 2 * gap, h + 2 * gap]))
            if any(rects_overlap(grown.reshape(4, 2), o) for o in corners):
                continue
            out.append((x, y, w, h))
            corners.append(c)
        return out, (np.array(corners) if corners else np.zeros((0, 4, 2)))

    def fits(self, d: _Draft, k: int, pose: tuple[float, float, float], others: list[tuple[float, float, float]],
             other_shapes: list[int]) -> bool:
        """Object of shape k at pose: inside the field, off the boxes and the `others`, its holding pose
        clear of walls and boxes."""
        size, hold = SHAPES[k]
        p = np.array(pose)
        c = rect_corners(p, np.array(size)).reshape(4, 2)
        # the carried object keeps the path planner's clearance from walls and boxes too
        m = 0.1
        if (c < m).any() or (c[:, 0] > self.s.width - m).any() or (c[:, 1] > self.s.height - m).any():
            return False
        grown = rect_corners(p, np.array(size) + 2 * m).reshape(4, 2)
        if len(d.box_corners) and rects_overlap(grown[None], d.box_corners).any():
            return False
        hp = compose(p, np.array(hold))
        r = self.reach
        if hp[0] < r or hp[1] < r or hp[0] > self.s.width - r or hp[1] > self.s.height - r:
            return False
        if len(d.box_corners) and (point_rect_distance(hp[None, :2], d.box_corners) < r).any():
            return False
        for o, ko in zip(others, other_shapes, strict=True):
            oc = rect_corners(np.array(o), np.array(SHAPES[ko][0]) + 0.04).reshape(4, 2)
            if rects_overlap(c, oc):
                return False
            # not on an earlier object's holding pose: every "holding pose under" relation then goes from
            # a later object to an earlier one, so none closes a cycle (no certificate of infeasibility)
            oh = compose(np.array(o), np.array(SHAPES[ko][1]))
            if point_rect_distance(oh[None, :2], c[None])[0] < self.s.robot_radius + 0.02:
                return False
        return True

    def pose_uniform(self) -> tuple[float, float, float]:
        return (_r(self.rng.uniform(0.0, self.s.width)), _r(self.rng.uniform(0.0, self.s.height)),
                HEADINGS[int(self.rng.integers(4))])

    def draft(self) -> _Draft | None:
        s = self.s
        boxes, corners = self.boxes()
        d = _Draft(boxes, corners, [int(self.rng.integers(len(SHAPES))) for _ in range(s.objects)], [], [])
        for i in range(s.objects):
            for _ in range(400):
                pose = self.pose_uniform()
                if self.fits(d, d.shapes[i], pose, d.goals, d.shapes[:i]):
                    d.goals.append(pose)
                    break
            else:
                return None
        for i in range(s.objects):
            near = s.objects > 1 and self.rng.random() < s.interlock
            for tries in range(400):
                if near and tries < 200:
                    j = int(self.rng.integers(s.objects - 1))
                    j += j >= i
                    off = self.rng.uniform(-0.45, 0.45, size=2)
                    g = d.goals[j]
                    pose = (_r(g[0] + off[0]), _r(g[1] + off[1]), HEADINGS[int(self.rng.integers(4))])
                else:
                    pose = self.pose_uniform()
                if self.fits(d, d.shapes[i], pose, d.starts, d.shapes[:i]):
                    d.starts.append(pose)
                    break
            else:
                return None
        return d

    def mapping(self, d: _Draft, attempt: int) -> dict[str, Any]:
        s = self.s
        objs = []
        for i in range(s.objects):
            size, hold = SHAPES[d.shapes[i]]
            name = LETTERS[i] if i < len(LETTERS) else f"O{i}"
            objs.append({"id": name, "size": list(size), "start": list(d.starts[i]), "goal": list(d.goals[i]),
                         "holding": list(hold)})
        return {
            "name": f"random_n{s.objects}_s{s.seed}",
            "description": (f"Generated by subgoal-scenario random --objects {s.objects} --seed {s.seed} --field "
                            f"{s.width:g} {s.height:g} --obstacles {s.obstacles} (draw {attempt + 1}): goals drawn "
                            f"first, {s.interlock:.0%} of the starts next to another object's goal; solvable "
                            "(the planner's first plan found one)."),
            "field": {"width": s.width, "height": s.height},
            "cell": s.cell,
            "robot": {"radius": s.robot_radius},
            "obstacles": [{"x": x, "y": y, "width": w, "height": h} for x, y, w, h in d.boxes],
            "objects": objs,
        }


def first_plan_found(world: World, scen: Scenario, evaluations: int) -> list[tuple[int, int, float]] | None:
    """The planner's greedy first plan from the scenario's start as (object, candidate, cost) steps
    (bounded by path queries), or None when it finds none (not a proof of infeasibility)."""
    start, goal = scen.start_state(), scen.goal_state()
    cands = candidate_set(world, start, goal, 0.5)
    cache = TransferCache(world, cands, np.array(scen.robot_start))
    return _FirstPlan(cache, lambda: cache.evaluations >= evaluations).run()


@dataclass(frozen=True)
class Solvability:
    """What `solvability` found: `solvable` True (a plan), False (proven: `reason`), None (undecided)."""

    solvable: bool | None
    reason: str = ""  # a NoPlanReason value when not solvable
    detail: str = ""
    transfers: int = 0
    temporaries: int = 0
    cost: float = math.inf


def solvability(world: World, scen: Scenario, evaluations: int) -> Solvability:
    """Whether the scenario is solvable: the certificates first (a reason in a few path queries), then
    the greedy first plan, then the planner's search on the candidate set within `evaluations` path
    queries (which proves "no plan" when it searches it to the end)."""
    start, goal = scen.start_state(), scen.goal_state()
    quick = quick_no_plan(world, start, goal)
    if quick is not None:
        return Solvability(False, quick[0].value, quick[1])
    steps = first_plan_found(world, scen, evaluations)
    if steps is not None:
        goal_index = [0 if same_config(start[i], goal[i]) else 1 for i in range(len(start))]
        temps = sum(to != goal_index[i] for i, to, _ in steps)
        return Solvability(True, "", "", len(steps), temps, float(sum(c for *_, c in steps)))
    plan = plan_rearrangement(world, start, np.array(scen.robot_start), goal,
                              PlannerSettings(mode=Mode.EXACT, max_evaluations=evaluations, first_plan=False))
    if plan.status is PlanStatus.NO_PLAN:
        return Solvability(False, plan.reason.value, plan.detail)
    if not plan.ok:
        return Solvability(None, "", f"no plan within {evaluations} path queries, and no proof that none exists")
    return Solvability(True, "", "", len(plan.steps), sum(st.temporary for st in plan.steps), plan.cost)


def random_scenario(s: GeneratorSettings) -> Scenario:
    """A scenario drawn as the module docstring says; raises GenerationError after `attempts` draws."""
    bad = s.problems()
    if bad:
        raise GenerationError("; ".join(bad))
    rng = np.random.default_rng(s.seed)
    drawer = _Drawer(s, rng)
    why: dict[str, int] = {}
    for attempt in range(s.attempts):
        d = drawer.draft()
        if d is None:
            why["no room"] = why.get("no room", 0) + 1
            continue
        data = drawer.mapping(d, attempt)
        try:
            scen = scenario_from_mapping(data, source=data["name"])
            world = World.from_scenario(scen)
        except ScenarioError:
            why["rejected by the loader"] = why.get("rejected by the loader", 0) + 1
            continue
        if quick_no_plan(world, scen.start_state(), scen.goal_state()) is not None:
            why["certified infeasible"] = why.get("certified infeasible", 0) + 1
            continue
        if first_plan_found(world, scen, s.verify_evaluations or 300 * s.objects) is None:
            why["no first plan"] = why.get("no first plan", 0) + 1
            continue
        return scen
    detail = ", ".join(f"{k} {v}" for k, v in sorted(why.items()))
    raise GenerationError(f"no scenario passed the checks in {s.attempts} draws ({detail}): try a larger field, "
                          "fewer objects or fewer obstacles")


def scenario_yaml(scen: Scenario) -> str:
    """The scenario as schema-v1 YAML (what `load_scenario` reads back to the same content)."""
    header = f"# {scen.name}: generated by subgoal-scenario (same settings, same file)\n"
    return header + yaml.safe_dump(scen.to_dict(), sort_keys=False, default_flow_style=None, width=110)
