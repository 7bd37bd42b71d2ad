"""Scenario files (YAML, schema v1): the field, the robot, static obstacles and the objects.

A scenario is validated on load; every problem is reported as one `ScenarioError` line naming
the file, the field and the value. Built-in scenarios ship in `subgoal_common/scenarios/`; each
says in its optional `description` what it is for (the text is not part of `content_hash`).
"""
from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .geometry import FloatArray, compose, point_rect_distance, rect_corners, rects_overlap

SCHEMA_VERSION = 1
_TOP_KEYS = {"name", "description", "field", "cell", "robot", "obstacles", "objects"}
_TOP_REQUIRED = {"name", "field", "cell", "robot", "objects"}
_OBJECT_KEYS = {"id", "size", "start", "goal", "holding", "corrupt_faces"}
_OBJECT_REQUIRED = {"id", "size", "start", "goal", "holding"}
MAX_OBJECTS = 16
MAX_DESCRIPTION = 2000  # characters


class ScenarioError(ValueError):
    """A scenario file is invalid; str() is one line: 'file: field = value: problem'."""

    def __init__(self, source: str, field_path: str, value: object, problem: str) -> None:
        self.source = source
        self.field_path = field_path
        self.value = value
        self.problem = problem
        super().__init__(f"{source}: {field_path} = {_show(value)}: {problem}")


def _show(value: object) -> str:
    text = json.dumps(value, default=str) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


@dataclass(frozen=True)
class Box:
    """A static axis-aligned obstacle: lower-left corner (x, y) and extents."""

    x: float
    y: float
    width: float
    height: float

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x + 0.5 * self.width, self.y + 0.5 * self.height, 0.0)

    @property
    def size(self) -> tuple[float, float]:
        return (self.width, self.height)


@dataclass(frozen=True)
class ObjectSpec:
    """One movable object (one task): its size, start, goal and the robot's holding pose."""

    id: str
    size: tuple[float, float]
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    holding: tuple[float, float, float]
    corrupt_faces: tuple[int, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A validated rearrangement problem."""

    name: str
    width: float
    height: float
    cell: float
    robot_radius: float
    robot_start: tuple[float, float, float]
    obstacles: tuple[Box, ...]
    objects: tuple[ObjectSpec, ...]
    source: str = field(default="<memory>", compare=False)
    description: str = field(default="", compare=False)  # what the scenario is for (not hashed)

    @property
    def object_ids(self) -> tuple[str, ...]:
        return tuple(o.id for o in self.objects)

    @property
    def n_objects(self) -> int:
        return len(self.objects)

    def index(self, object_id: str) -> int:
        """Position of an object id in `objects`."""
        for i, obj in enumerate(self.objects):
            if obj.id == object_id:
                return i
        raise KeyError(f"unknown object id {object_id!r} (scenario {self.name}: {', '.join(self.object_ids)})")

    def start_state(self) -> FloatArray:
        return np.array([o.start for o in self.objects], dtype=np.float64).reshape(-1, 3)

    def goal_state(self) -> FloatArray:
        return np.array([o.goal for o in self.objects], dtype=np.float64).reshape(-1, 3)

    def sizes(self) -> FloatArray:
        return np.array([o.size for o in self.objects], dtype=np.float64).reshape(-1, 2)

    def holdings(self) -> FloatArray:
        return np.array([o.holding for o in self.objects], dtype=np.float64).reshape(-1, 3)

    def subset(self, ids: Iterable[str]) -> Scenario:
        """The same field with only the given objects (in scenario order)."""
        wanted = set(ids)
        unknown = wanted - set(self.object_ids)
        if unknown:
            raise KeyError(f"unknown object ids {sorted(unknown)} (scenario {self.name})")
        objs = tuple(o for o in self.objects if o.id in wanted)
        return replace(self, objects=objs)

    def to_dict(self) -> dict[str, Any]:
        """Plain schema-v1 mapping (round-trips through `parse_scenario`)."""
        out: dict[str, Any] = {
            "name": self.name,
            **({"description": self.description} if self.description else {}),
            "field": {"width": self.width, "height": self.height},
            "cell": self.cell,
            "robot": {"radius": self.robot_radius, "start": list(self.robot_start)},
            "obstacles": [{"x": b.x, "y": b.y, "width": b.width, "height": b.height} for b in self.obstacles],
            "objects": [],
        }
        for o in self.objects:
            d: dict[str, Any] = {
                "id": o.id,
                "size": list(o.size),
                "start": list(o.start),
                "goal": list(o.goal),
                "holding": list(o.holding),
            }
            if o.corrupt_faces:
                d["corrupt_faces"] = list(o.corrupt_faces)
            out["objects"].append(d)
        return out

    def content_hash(self) -> str:
        """sha256 of the canonical JSON of the scenario content (independent of file formatting and
        of the description: rewording the purpose does not invalidate libraries built for it)."""
        content = self.to_dict()
        content.pop("description", None)
        canon = json.dumps(content, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canon.encode("utf-8")).hexdigest()


def builtin_names() -> list[str]:
    """Names of the scenarios shipped inside the package."""
    root = resources.files("subgoal_common") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or a YAML file by path; raises ScenarioError."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if path.suffix in {".yaml", ".yml"} or path.exists() or "/" in text_name:
        if not path.is_file():
            raise ScenarioError(text_name, "<file>", text_name, "no such scenario file")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(text_name, "<file>", text_name, f"cannot read: {exc}") from None
        return parse_scenario(text, source=text_name)
    if text_name not in builtin_names():
        raise ScenarioError(
            text_name, "<name>", text_name,
            f"no built-in scenario of that name (built-ins: {', '.join(builtin_names())})"
        )
    res = resources.files("subgoal_common") / "scenarios" / f"{text_name}.yaml"
    return parse_scenario(res.read_text(encoding="utf-8"), source=f"builtin:{text_name}")


def parse_scenario(text: str, source: str = "<memory>") -> Scenario:
    """Parse and validate schema-v1 YAML text."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "?"
        raise ScenarioError(source, "<yaml>", where, f"not valid YAML: {getattr(exc, 'problem', exc)}") from None
    return scenario_from_mapping(data, source=source)


def scenario_from_mapping(data: object, source: str = "<memory>") -> Scenario:
    """Validate a parsed mapping and build the Scenario."""
    v = _Validator(source)
    if not isinstance(data, Mapping):
        raise ScenarioError(source, "<root>", type(data).__name__, "the file must be a mapping of schema-v1 keys")
    v.keys(data, "", _TOP_KEYS, _TOP_REQUIRED)
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(source, "name", name, "must be a non-empty string")
    description = data.get("description", "")
    if description is None:
        description = ""
    if not isinstance(description, str):
        raise ScenarioError(source, "description", description, "must be a string (what the scenario is for)")
    description = " ".join(description.split())
    if len(description) > MAX_DESCRIPTION:
        raise ScenarioError(source, "description", description, f"longer than {MAX_DESCRIPTION} characters")
    fld = data["field"]
    v.keys(fld, "field", {"width", "height"}, {"width", "height"})
    width = v.positive(fld["width"], "field.width")
    height = v.positive(fld["height"], "field.height")
    if width > 100.0 or height > 100.0:
        raise ScenarioError(source, "field", [width, height], "field larger than 100 m is not supported")
    cell = v.positive(data["cell"], "cell")
    if cell > min(width, height) / 4.0:
        raise ScenarioError(source, "cell", cell,
                            f"cell must be at most a quarter of the field's smaller side "
                            f"({min(width, height) / 4:g} m)")
    if (width / cell) * (height / cell) > 250_000:
        raise ScenarioError(source, "cell", cell, "grid has more than 250000 cells; use a larger cell")
    robot = data["robot"]
    v.keys(robot, "robot", {"radius", "start"}, {"radius"})
    radius = v.positive(robot["radius"], "robot.radius")
    obstacles = []
    raw_obs = data.get("obstacles") or []
    if not isinstance(raw_obs, list):
        raise ScenarioError(source, "obstacles", raw_obs, "must be a list of {x, y, width, height}")
    for k, ob in enumerate(raw_obs):
        p = f"obstacles[{k}]"
        v.keys(ob, p, {"x", "y", "width", "height"}, {"x", "y", "width", "height"})
        box = Box(v.number(ob["x"], f"{p}.x"), v.number(ob["y"], f"{p}.y"),
                  v.positive(ob["width"], f"{p}.width"), v.positive(ob["height"], f"{p}.height"))
        obstacles.append(box)
    raw_objs = data["objects"]
    if not isinstance(raw_objs, list) or not raw_objs:
        raise ScenarioError(source, "objects", raw_objs, "must be a non-empty list of objects")
    if len(raw_objs) > MAX_OBJECTS:
        raise ScenarioError(source, "objects", len(raw_objs), f"at most {MAX_OBJECTS} objects are supported")
    objects: list[ObjectSpec] = []
    seen: set[str] = set()
    for k, ob in enumerate(raw_objs):
        p = f"objects[{k}]"
        v.keys(ob, p, _OBJECT_KEYS, _OBJECT_REQUIRED)
        oid = ob["id"]
        if not isinstance(oid, str) or not oid or len(oid) > 32 or not all(c.isalnum() or c in "_-" for c in oid):
            raise ScenarioError(source, f"{p}.id", oid, "must be a string of 1-32 letters, digits, '_' or '-'")
        if oid in seen:
            raise ScenarioError(source, f"{p}.id", oid, "duplicate object id")
        seen.add(oid)
        size = v.vector(ob["size"], f"{p}.size", 2, positive=True)
        corrupt = ob.get("corrupt_faces") or []
        if not isinstance(corrupt, list) or not all(isinstance(f, int) and 0 <= f <= 3 for f in corrupt):
            raise ScenarioError(source, f"{p}.corrupt_faces", corrupt, "must be a list of face numbers 0..3")
        objects.append(ObjectSpec(
            id=oid, size=(size[0], size[1]),
            start=_pose(v.vector(ob["start"], f"{p}.start", 3)),
            goal=_pose(v.vector(ob["goal"], f"{p}.goal", 3)),
            holding=_pose(v.vector(ob["holding"], f"{p}.holding", 3)),
            corrupt_faces=tuple(sorted(set(corrupt))),
        ))
    scen = Scenario(name=name.strip(), width=width, height=height, cell=cell, robot_radius=radius,
                    robot_start=(0.0, 0.0, 0.0), obstacles=tuple(obstacles), objects=tuple(objects), source=source,
                    description=description)
    _check_geometry(scen, source)
    if "start" in robot:
        start = _pose(v.vector(robot["start"], "robot.start", 3))
        problem = _robot_blocked(scen, np.array(start), scen.start_state())
        if problem:
            raise ScenarioError(source, "robot.start", list(start), problem)
    else:
        start = _default_robot_start(scen, source)
    return replace(scen, robot_start=start)


def _pose(v: Sequence[float]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(math.remainder(v[2], 2 * math.pi)))


class _Validator:
    def __init__(self, source: str) -> None:
        self.source = source

    def keys(self, node: object, path: str, allowed: set[str], required: set[str]) -> None:
        where = path or "<root>"
        if not isinstance(node, Mapping):
            raise ScenarioError(self.source, where, node, "must be a mapping")
        for key in node:
            if key not in allowed:
                raise ScenarioError(self.source, f"{path}.{key}" if path else str(key), node[key],
                                    f"unknown key (allowed: {', '.join(sorted(allowed))})")
        for key in sorted(required):
            if key not in node:
                raise ScenarioError(self.source, f"{path}.{key}" if path else key, None, "missing required key")

    def number(self, value: object, path: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
            raise ScenarioError(self.source, path, value, "must be a finite number")
        return float(value)

    def positive(self, value: object, path: str) -> float:
        x = self.number(value, path)
        if x <= 0.0:
            raise ScenarioError(self.source, path, value, "must be > 0")
        return x

    def vector(self, value: object, path: str, n: int, positive: bool = False) -> list[float]:
        if not isinstance(value, list) or len(value) != n:
            raise ScenarioError(self.source, path, value, f"must be a list of {n} numbers")
        check = self.positive if positive else self.number
        return [check(x, f"{path}[{k}]") for k, x in enumerate(value)]


def _inside_field(corners: FloatArray, scen: Scenario) -> bool:
    x, y = corners[..., 0], corners[..., 1]
    eps = 1e-9
    return bool((x >= -eps).all() and (x <= scen.width + eps).all()
                and (y >= -eps).all() and (y <= scen.height + eps).all())


def _static_corners(scen: Scenario) -> FloatArray:
    if not scen.obstacles:
        return np.zeros((0, 4, 2))
    return rect_corners(np.array([b.pose for b in scen.obstacles]), np.array([b.size for b in scen.obstacles]))


def default_clearance(cell: float) -> float:
    """The path planner's default clearance around the robot disk on a grid of this cell size:
    cell * (sqrt(2)/2 + 1/20), so that grid moves and shortcuts are exact (`world.PlannerConfig`)."""
    return cell * (math.sqrt(2.0) / 2.0 + 0.05)


def _robot_blocked(scen: Scenario, pose: FloatArray, objects: FloatArray, margin: float = 0.0) -> str | None:
    """Why a robot disk at pose (grown by `margin`) is not free among walls, static obstacles and
    objects, or None."""
    r = scen.robot_radius + margin
    x, y = float(pose[0]), float(pose[1])
    if x - r < -1e-9 or y - r < -1e-9 or x + r > scen.width + 1e-9 or y + r > scen.height + 1e-9:
        return "the robot disk leaves the field"
    p = np.array([x, y])
    stat = _static_corners(scen)
    if len(stat) and (point_rect_distance(p[None, :], stat) < r).any():
        return "the robot disk overlaps a static obstacle"
    if len(objects):
        corners = rect_corners(objects, scen.sizes())
        hit = np.nonzero(point_rect_distance(p[None, :], corners) < r)[0]
        if len(hit):
            return f"the robot disk overlaps object {scen.objects[int(hit[0])].id}"
    return None


def _check_geometry(scen: Scenario, source: str) -> None:
    stat = _static_corners(scen)
    for k, box in enumerate(scen.obstacles):
        if not _inside_field(stat[k], scen):
            raise ScenarioError(source, f"obstacles[{k}]", [box.x, box.y, box.width, box.height],
                                "obstacle outside the field")
    sizes = scen.sizes()
    for which in ("start", "goal"):
        state = scen.start_state() if which == "start" else scen.goal_state()
        corners = rect_corners(state, sizes)
        for i, obj in enumerate(scen.objects):
            value = list(getattr(obj, which))
            if not _inside_field(corners[i], scen):
                raise ScenarioError(source, f"objects[{i}].{which}", value,
                                    f"object {obj.id} is (partly) outside the field")
            if len(stat) and rects_overlap(corners[i][None], stat).any():
                raise ScenarioError(source, f"objects[{i}].{which}", value,
                                    f"object {obj.id} overlaps a static obstacle")
            for j in range(i):
                if rects_overlap(corners[i], corners[j]):
                    raise ScenarioError(source, f"objects[{i}].{which}", value,
                                        f"object {obj.id} overlaps object {scen.objects[j].id} at {which}")
        for i, obj in enumerate(scen.objects):
            hold = compose(state[i], np.array(obj.holding))
            own = rect_corners(state[i], sizes[i])
            r = scen.robot_radius
            if point_rect_distance(hold[None, :2], own[None])[0] < r:
                raise ScenarioError(source, f"objects[{i}].holding", list(obj.holding),
                                    f"the robot at the holding pose overlaps object {obj.id} itself")
            solo = _robot_blocked(scen, hold, np.zeros((0, 3)))
            if solo:
                raise ScenarioError(source, f"objects[{i}].holding", list(obj.holding),
                                    f"holding pose of {obj.id} at its {which} can never be reached: {solo}")


def _default_robot_start(scen: Scenario, source: str) -> tuple[float, float, float]:
    """The free cell centre nearest to the field's lower-left corner that keeps the path planner's
    default clearance (times sqrt(2): its C-space test may flag poses up to that far) from walls,
    obstacles and objects, so that `World.check_scenario` accepts it."""
    c = scen.cell
    margin = default_clearance(c) * math.sqrt(2.0)
    xs = (np.arange(int(scen.width / c)) + 0.5) * c
    ys = (np.arange(int(scen.height / c)) + 0.5) * c
    gx, gy = np.meshgrid(xs, ys)
    order = np.argsort((gx**2 + gy**2).ravel(), kind="stable")
    starts = scen.start_state()
    for k in order:
        pose = np.array([gx.ravel()[k], gy.ravel()[k], 0.0])
        if _robot_blocked(scen, pose, starts, margin) is None:
            return (float(pose[0]), float(pose[1]), 0.0)
    raise ScenarioError(source, "robot.start", None, "no free place for the robot in the field")
