"""The node graph and every node's parameters, one definition for the launch file and `subgoal-demo`.

`config/params.yaml` (installed to `share/subgoal_bringup/config/`) is a standard ROS 2 parameters
file, which rcl reads too (`driver --ros-args --params-file params.yaml`):

- `/**: ros__parameters:` the shared values, `scenario`, `seed`, `real_time_factor`, `library`
  (`""`: the paper's method with the library found or built for the scenario, as `subgoal-demo`
  does); each node takes those it declares;
- per node (`sim`, `driver`, `perception`, `explorer`, `executive`, or `/driver` ...),
  `ros__parameters:`: that node's own tunables.

The older form, a `graph:` mapping of the shared values, is still read here (rcl refuses it).
`node_parameters` turns them into each node's parameters: its section, then the shared values
for every node that declares them (scenario: sim, driver, executive; seed: sim, executive;
robot_radius from the scenario: driver's and executive's 0 means "the scenario's", the explorer
gets the number; library: executive; use_sim_time: every node but the simulator, which is the
clock). A node section may not set a shared parameter (it could disagree with the others), nor
one its node does not declare, nor a value outside the parameter's type and range: each is an error
naming the file, node and parameter. The launch file's arguments and `subgoal-demo`'s
options override the shared values.
"""
from __future__ import annotations

import difflib
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from subgoal_common.errors import InputError
from subgoal_common.params import ParamSpec

PACKAGE = "subgoal_bringup"


@dataclass(frozen=True)
class GraphNode:
    """One node process: its name, package and executable (`ros2 run <pkg> <exe>`)."""

    name: str
    pkg: str
    exe: str


NODES: tuple[GraphNode, ...] = (
    GraphNode("sim", "omni_robot_sim", "sim"),
    GraphNode("driver", "omni_robot_driver", "driver"),
    GraphNode("perception", "qr_perception", "perception"),
    GraphNode("explorer", "subgoal_planner", "explorer"),
    GraphNode("executive", "subgoal_planner", "executive"),
)
NODE_NAMES = tuple(n.name for n in NODES)
SHARED_KEYS = ("scenario", "seed", "real_time_factor", "library")
# the parameters set from the shared values, per node (a node section must not set these)
SHARED_PARAMS: Mapping[str, tuple[str, ...]] = {
    "sim": ("scenario", "seed", "real_time_factor"),
    "driver": ("use_sim_time", "scenario"),
    "perception": ("use_sim_time",),
    "explorer": ("use_sim_time", "robot_radius"),
    "executive": ("use_sim_time", "scenario", "seed", "library"),
}
WILDCARD = "/**"  # the section of a ROS 2 parameters file that every node reads
DEFAULT_SHARED: Mapping[str, Any] = {"scenario": "field3", "seed": 1, "real_time_factor": 0.0, "library": ""}


class ParamsFileError(Exception):
    """A params file that cannot be used; str() is one line naming file, place and value."""


@dataclass(frozen=True)
class GraphParams:
    """A params file, read and checked: the shared values and each node's own parameters."""

    shared: Mapping[str, Any]
    nodes: Mapping[str, Mapping[str, Any]]
    source: str


def default_params_file() -> Path:
    """The shipped `config/params.yaml`: next to the package source (a checkout, `--symlink-install`)
    or in the installed share directory."""
    here = Path(__file__).resolve().parent
    candidates = [here.parent / "config" / "params.yaml"]
    candidates += [Path(p) / "share" / PACKAGE / "config" / "params.yaml"
                   for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for c in candidates:
        if c.is_file():
            return c
    return candidates[0]


def load_params_file(path: Path | str | None = None) -> GraphParams:
    """Read and check a params file (`yaml.safe_load`); ParamsFileError for anything unusable."""
    path = Path(path) if path is not None else default_params_file()
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParamsFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ParamsFileError(f"{path}: not YAML{where}") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ParamsFileError(f"{path}: must be a mapping of /** and node sections")
    data = {(k[1:] if isinstance(k, str) and k.startswith("/") and k != WILDCARD else k): v for k, v in data.items()}
    unknown = sorted(str(k) for k in set(data) - {WILDCARD, "graph", *NODE_NAMES})
    if unknown:
        raise ParamsFileError(f"{path}: unknown section {unknown[0]!r} (known: {WILDCARD}, {', '.join(NODE_NAMES)})")
    if WILDCARD in data and "graph" in data:
        raise ParamsFileError(f"{path}: graph: and {WILDCARD}: both give the shared values; keep {WILDCARD} only")
    shared = dict(DEFAULT_SHARED)
    if WILDCARD in data:
        label = f"{WILDCARD}.ros__parameters"
        section = data[WILDCARD] or {}
        if not isinstance(section, dict) or set(section) - {"ros__parameters"}:
            raise ParamsFileError(f"{path}: {WILDCARD}: must hold only ros__parameters:")
        graph = section.get("ros__parameters") or {}
    else:
        label, graph = "graph", data.get("graph") or {}
    if not isinstance(graph, dict):
        raise ParamsFileError(f"{path}: {label}: must be a mapping")
    for key, value in graph.items():
        if key not in SHARED_KEYS:
            raise ParamsFileError(f"{path}: {label}.{key}: unknown (known: {', '.join(SHARED_KEYS)}; a node's own "
                                  "parameters go in its section)")
        shared[key] = value
    _check_shared(shared, str(path), label)
    nodes: dict[str, dict[str, Any]] = {}
    for name in NODE_NAMES:
        section = data.get(name) or {}
        if not isinstance(section, dict) or set(section) - {"ros__parameters"}:
            raise ParamsFileError(f"{path}: {name}: must hold only ros__parameters:")
        params = section.get("ros__parameters") or {}
        if not isinstance(params, dict):
            raise ParamsFileError(f"{path}: {name}.ros__parameters: must be a mapping")
        for key, value in params.items():
            if key in SHARED_PARAMS[name] or key in SHARED_KEYS:
                raise ParamsFileError(f"{path}: {name}.ros__parameters.{key}: set for every node from {WILDCARD} "
                                      "(or the launch arguments), not per node")
            if not isinstance(value, bool | int | float | str | list):
                raise ParamsFileError(f"{path}: {name}.ros__parameters.{key}: {value!r} is not a parameter value")
        if params:
            _check_node_section(path, name, params)
        nodes[name] = dict(params)
    return GraphParams(shared, nodes, str(path))


def node_specs(name: str) -> Mapping[str, ParamSpec]:
    """The parameters node `name` declares, by name: the table its node declares from (imported
    only when asked, as the executive's pulls in the planner and the perception's OpenCV)."""
    if name == "sim":
        from omni_robot_sim.config import SPECS
    elif name == "driver":
        from omni_robot_driver.params import SPECS
    elif name == "perception":
        from qr_perception.params import SPECS
    elif name == "explorer":
        from subgoal_planner.exploration.params import SPECS
    elif name == "executive":
        from subgoal_planner.executive.params import SPECS
    else:
        raise KeyError(name)
    return {spec.name: spec for spec in SPECS}


def _check_node_section(path: Path, name: str, params: Mapping[str, Any]) -> None:
    """Each parameter of a node section is one the node declares, with a value it takes: rclpy
    ignores an override of a parameter nobody declares, so a misspelt name would change nothing."""
    specs = node_specs(name)
    for key, value in params.items():
        where = f"{path}: {name}.ros__parameters.{key}"
        spec = specs.get(key)
        if spec is None:
            near = difflib.get_close_matches(key, list(specs), n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise ParamsFileError(f"{where}: {name} has no such parameter ({hint}docs/parameters.md lists them)")
        try:
            spec.check(value)
        except InputError as exc:
            raise ParamsFileError(f"{where}: {exc}") from None


def _check_shared(shared: Mapping[str, Any], source: str, label: str = "graph") -> None:
    if not isinstance(shared["scenario"], str) or not shared["scenario"].strip():
        raise ParamsFileError(f"{source}: {label}.scenario: {shared['scenario']!r} must be a scenario name or path")
    if isinstance(shared["seed"], bool) or not isinstance(shared["seed"], int) or shared["seed"] < 0:
        raise ParamsFileError(f"{source}: {label}.seed: {shared['seed']!r} must be an integer >= 0")
    rtf = shared["real_time_factor"]
    if isinstance(rtf, bool) or not isinstance(rtf, int | float) or not rtf >= 0:
        raise ParamsFileError(f"{source}: {label}.real_time_factor: {rtf!r} must be a number >= 0")
    if not isinstance(shared["library"], str):
        raise ParamsFileError(f"{source}: {label}.library: {shared['library']!r} must be a path or \"\"")


def node_parameters(params: GraphParams, scenario_param: str, robot_radius: float, library: str, seed: int,
                    real_time_factor: float) -> dict[str, dict[str, Any]]:
    """Every node's parameters: its own section, then the shared values (see the module docstring)."""
    shared: dict[str, Any] = {"use_sim_time": True, "scenario": scenario_param, "seed": int(seed),
                              "real_time_factor": float(real_time_factor), "robot_radius": float(robot_radius),
                              "library": library}
    return {name: {**params.nodes.get(name, {}), **{k: shared[k] for k in SHARED_PARAMS[name]}}
            for name in NODE_NAMES}


def library_dir() -> Path:
    """Where the libraries are kept: `SUBGOAL_LIBRARY_DIR`, else `libraries/` of the repository
    (`subgoal-demo`'s), else `~/.cache/subgoal/libraries` (an install without the repository)."""
    env = os.environ.get("SUBGOAL_LIBRARY_DIR")
    if env:
        return Path(env)
    from .processes import SetupError, repo_root

    try:
        return repo_root() / "libraries"
    except SetupError:
        return Path.home() / ".cache" / "subgoal" / "libraries"


def operator_commands(name: str, domain: int, root: Path, sim_params: Mapping[str, Any] | None = None) -> list[str]:
    """What an operator types to start node `name` by hand on a running graph of `domain` (docs/restart.md):
    the plain `ros2 run` line (a ROS install with `ros_ws/install` sourced) and the venv wrapper's (it
    sets the loopback settings itself). Every node but the simulator takes nothing but `use_sim_time`:
    the rest it learns from the graph. The simulator is the world: it needs its scenario (`sim_params`)."""
    node = next(n for n in NODES if n.name == name)
    args = ["--ros-args"]
    if name == "sim":
        args += [f"-p {k}:={v}" for k, v in (sim_params or {}).items()]
    else:
        args.append("-p use_sim_time:=true")
    profile = root / "config" / "fastdds_localhost.xml"
    ros_args = " ".join(args)
    return [f"ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST FASTRTPS_DEFAULT_PROFILES_FILE={profile} "
            f"ros2 run {node.pkg} {node.exe} {ros_args}",
            f"ROS_DOMAIN_ID={domain} {root / '.venv' / 'bin' / node.exe} {ros_args}"]
