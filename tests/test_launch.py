"""The launch file passes every node the parameters `subgoal-demo` gives it, on any scenario.

With launch/launch_ros importable (a ROS 2 install) the description is loaded and visited with
launch's own API; here (PyPI wheels: neither exists) the file runs against recording stand-ins of
the few launch classes it uses, and every Node action is checked against what its node declares
(`tools/param_docs.py`: the tables generated from the dicts the nodes declare from).
"""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml
from subgoal_bringup import graph, library, run
from subgoal_common.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / "ros_ws" / "src" / "subgoal_bringup" / "launch" / "experiment.launch.py"
HAVE_LAUNCH = importlib.util.find_spec("launch") is not None and importlib.util.find_spec("launch_ros") is not None


def declared_parameters() -> dict[str, set[str]]:
    """Node name -> the parameters it declares (use_sim_time: every node's, as rclpy declares it)."""
    sys.path.insert(0, str(ROOT / "tools"))
    import param_docs

    out: dict[str, set[str]] = {}
    node = None
    for line in param_docs.generate().splitlines():
        if line.startswith("#") and line.lstrip("#").strip().startswith("`"):
            node = line.split("`")[1]
            out[node] = {"use_sim_time"}
        elif node and line.startswith("| `"):
            out[node].add(line.split("`")[1])
    return out


class _Config:
    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context: Any) -> str:
        return str(context.launch_configurations.get(self.name, ""))


class _Action:
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


def _stub_modules() -> dict[str, types.ModuleType]:
    launch = types.ModuleType("launch")
    actions = types.ModuleType("launch.actions")
    substitutions = types.ModuleType("launch.substitutions")
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")

    class LaunchDescription(list[Any]):
        pass

    class LaunchContext:
        def __init__(self) -> None:
            self.launch_configurations: dict[str, str] = {}

    class DeclareLaunchArgument(_Action):
        pass

    class OpaqueFunction(_Action):
        pass

    class SetEnvironmentVariable(_Action):
        pass

    class Node(_Action):
        pass

    launch.LaunchDescription, launch.LaunchContext = LaunchDescription, LaunchContext  # type: ignore[attr-defined]
    actions.DeclareLaunchArgument = DeclareLaunchArgument  # type: ignore[attr-defined]
    actions.OpaqueFunction = OpaqueFunction  # type: ignore[attr-defined]
    actions.SetEnvironmentVariable = SetEnvironmentVariable  # type: ignore[attr-defined]
    substitutions.LaunchConfiguration = _Config  # type: ignore[attr-defined]
    ros_actions.Node = Node  # type: ignore[attr-defined]
    return {"launch": launch, "launch.actions": actions, "launch.substitutions": substitutions,
            "launch_ros": launch_ros, "launch_ros.actions": ros_actions}


def load_nodes(monkeypatch: pytest.MonkeyPatch, launch_args: dict[str, str]) -> dict[str, dict[str, Any]]:
    """Name -> {package, executable, parameters, arguments} of every Node the launch file starts."""
    if not HAVE_LAUNCH:
        for name, module in _stub_modules().items():
            monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("experiment_launch", LAUNCH_FILE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    from launch import LaunchContext

    context = LaunchContext()
    nodes: dict[str, dict[str, Any]] = {}
    if HAVE_LAUNCH:  # launch's own API: declare the arguments, run the OpaqueFunction
        for entity in description.entities:
            if type(entity).__name__ == "DeclareLaunchArgument":
                context.launch_configurations[entity.name] = launch_args.get(entity.name, entity.default_value[0].text
                                                                             if entity.default_value else "")
        actions = [a for e in description.entities if type(e).__name__ == "OpaqueFunction"
                   for a in (e.execute(context) or [])]
        for a in actions:
            params = {k: v for d in a._Node__parameters for k, v in d.items()}
            nodes[a._Node__node_name] = {"package": a.node_package, "executable": a.node_executable,
                                         "parameters": params}
        return nodes
    declared = {a.args[0]: a.kwargs["default_value"] for a in description
                if type(a).__name__ == "DeclareLaunchArgument"}
    assert set(launch_args) <= set(declared), sorted(set(launch_args) - set(declared))
    context.launch_configurations.update({**declared, **launch_args})
    (opaque,) = [a for a in description if type(a).__name__ == "OpaqueFunction"]
    for a in opaque.kwargs["function"](context):
        kw = a.kwargs
        nodes[kw["name"]] = {"package": kw["package"], "executable": kw["executable"],
                             "parameters": {k: v for d in kw.get("parameters", []) for k, v in d.items()},
                             "arguments": kw.get("arguments", [])}
    return nodes


@pytest.fixture()
def no_build(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> list[Path]:
    """Library look-ups land in tmp_path and are recorded instead of built (building: test_run.py)."""
    built: list[Path] = []

    def ensure(path: Path, scen: Any, progress: bool = True, log: Any = None) -> Path:
        built.append(path)
        return path

    monkeypatch.setenv("SUBGOAL_LIBRARY_DIR", str(tmp_path / "libs"))
    monkeypatch.setattr(library, "ensure_library", ensure)
    return built


@pytest.mark.parametrize("scenario", ["field3", "paper3"])
def test_every_node_gets_what_subgoal_demo_gives_it(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                    no_build: list[Path], scenario: str) -> None:
    nodes = load_nodes(monkeypatch, {"scenario": scenario, "seed": "7", "real_time_factor": "4"})
    assert {n.name for n in graph.NODES} | {"tf_broadcaster"} == set(nodes)
    scen = load_scenario(scenario)
    lib = library.library_file(tmp_path / "libs", scen)
    assert no_build == [lib]  # the paper's method: the scenario's library, found or built
    # what subgoal-demo starts with the same options and the same params file
    opts = run.RunOptions(scenario=scen, scenario_param=scenario, out=tmp_path / "out", library=lib, timeout_s=1.0,
                          real_time_factor=4.0, seed=7, bag=False, params=graph.load_params_file())
    demo = {s.name: s for s in run.node_specs(opts)}
    declared = declared_parameters()
    for n in graph.NODES:
        got = nodes[n.name]
        assert (got["package"], got["executable"]) == (n.pkg, n.exe)
        # subgoal-demo adds a per-run state file (restart after a crash, docs/restart.md): its own, not shared
        own = {k: v for k, v in demo[n.name].params.items() if k != "state_file"}
        assert got["parameters"] == own, n.name
        unknown = set(got["parameters"]) - declared[n.name]
        assert not unknown, f"{n.name} does not declare {sorted(unknown)}"
    assert nodes["driver"]["parameters"]["scenario"] == scenario
    assert nodes["explorer"]["parameters"]["robot_radius"] == scen.robot_radius
    assert nodes["executive"]["parameters"]["library"] == str(lib)
    assert nodes["sim"]["parameters"] == {"scenario": scenario, "seed": 7, "real_time_factor": 4.0}
    assert "use_sim_time" not in nodes["sim"]["parameters"]  # the simulator is the clock


def test_params_file_values_reach_the_nodes_and_bad_ones_are_one_line(monkeypatch: pytest.MonkeyPatch,
                                                                       tmp_path: Path, no_build: list[Path],
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    own = tmp_path / "params.yaml"
    own.write_text("graph: {scenario: paper3, seed: 4}\nexecutive:\n  ros__parameters: {goal_timeout_s: 60.0}\n")
    nodes = load_nodes(monkeypatch, {"params_file": str(own), "record": "true", "foxglove": "true"})
    assert nodes["sim"]["parameters"]["scenario"] == "paper3" and nodes["sim"]["parameters"]["seed"] == 4
    assert nodes["executive"]["parameters"]["goal_timeout_s"] == 60.0
    assert "goal_timeout_s" in declared_parameters()["executive"]
    if not HAVE_LAUNCH:
        assert nodes["recorder"]["arguments"][:2] == ["record", "--all"]
        assert nodes["foxglove_bridge"]["arguments"][2:4] == ["--host", "127.0.0.1"]
        # what launch_ros runs: the arguments, then `--ros-args -r __node:=NAME`; both programs take
        # all of it (the bridge exits 2 at the bad --nice added last, not at an unknown argument)
        from subgoal_bag.cli import build_parser as bag_parser
        from subgoal_bag.runtime import split_ros_args
        from subgoal_bringup.foxglove_bridge import main as bridge_main

        ros = ["--ros-args", "-r", "__node:=foxglove_bridge"]
        assert bridge_main([*nodes["foxglove_bridge"]["arguments"], "--nice", "99", *ros]) == 2
        assert capsys.readouterr().err == "subgoal-foxglove: error: --nice 99: not in 0-19\n"
        ours, ros_args = split_ros_args([*nodes["recorder"]["arguments"], "--ros-args", "-r", "__node:=recorder"])
        assert ros_args == ["-r", "__node:=recorder"]
        bag_parser().parse_args(ours)
    own.write_text("driver:\n  ros__parameters: {scenario: field3}\n")
    with pytest.raises(graph.ParamsFileError, match=r"driver.ros__parameters.scenario: set for every node"):
        graph.load_params_file(own)
    own.write_text("graph: {seed: -1}\n")
    with pytest.raises(graph.ParamsFileError, match=r"graph.seed: -1"):
        graph.load_params_file(own)
    own.write_text("planner: {}\n")
    with pytest.raises(graph.ParamsFileError, match=r"unknown section 'planner'"):
        graph.load_params_file(own)
    # rclpy ignores an override nobody declares: a misspelt name or a bad value is caught here
    own.write_text("executive:\n  ros__parameters: {goal_timeout: 60.0}\n")
    with pytest.raises(graph.ParamsFileError, match=r"params.yaml: executive.ros__parameters.goal_timeout: "
                                                    r"executive has no such parameter \(did you mean 'goal_timeout_s'"):
        graph.load_params_file(own)
    own.write_text("driver:\n  ros__parameters: {max_speed: fast}\n")
    with pytest.raises(graph.ParamsFileError, match=r"driver.ros__parameters.max_speed: parameter max_speed = 'fast': "
                                                    r"must be a number"):
        graph.load_params_file(own)
    own.write_text("explorer:\n  ros__parameters: {dwell_s: 2}\nsim:\n  ros__parameters: {laser_noise: 0}\n")
    assert graph.load_params_file(own).nodes["sim"] == {"laser_noise": 0}  # an integer for a float


def test_the_params_file_check_knows_what_every_node_declares() -> None:
    declared = declared_parameters()
    for n in graph.NODES:
        assert set(graph.node_specs(n.name)) | {"use_sim_time"} == declared[n.name], n.name


def test_shipped_params_file_is_installed_and_read_by_subgoal_demo(capsys: pytest.CaptureFixture[str],
                                                                   tmp_path: Path) -> None:
    shipped = ROOT / "ros_ws" / "src" / "subgoal_bringup" / "config" / "params.yaml"
    assert graph.default_params_file() == shipped.resolve() or graph.default_params_file().samefile(shipped)
    assert (ROOT / "ros_ws" / "install" / "subgoal_bringup" / "share" / "subgoal_bringup" / "config" /
            "params.yaml").is_file()
    assert graph.load_params_file(shipped).shared == graph.DEFAULT_SHARED
    assert "/**" in yaml.safe_load(shipped.read_text())  # a standard ROS 2 parameters file (rcl reads it too)
    bad = tmp_path / "bad.yaml"
    bad.write_text("graph: [1, 2]\n")
    assert run.main(["--params-file", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"subgoal-demo: error: --params-file: {bad}: graph: must be a mapping"


def test_a_standard_ros_params_file_is_read_with_the_same_checks(tmp_path: Path) -> None:
    """`/**: ros__parameters:` gives the shared values, node sections may be written `/driver` too, and the
    misspelling, shared-key and range checks apply as to the older `graph:` form."""
    own = tmp_path / "params.yaml"
    own.write_text("/**:\n  ros__parameters: {scenario: paper3, seed: 4}\n"
                   "/driver:\n  ros__parameters: {max_speed: 0.3}\nexecutive:\n  ros__parameters: {}\n")
    params = graph.load_params_file(own)
    assert params.shared["scenario"] == "paper3" and params.shared["seed"] == 4
    assert params.nodes["driver"] == {"max_speed": 0.3} and params.nodes["executive"] == {}
    for text, error in [
        ("/**:\n  ros__parameters: {max_speed: 0.3}\n", r"/\*\*.ros__parameters.max_speed: unknown"),
        ("/**:\n  ros__parameters: {seed: -1}\n", r"/\*\*.ros__parameters.seed: -1 must be an integer >= 0"),
        ("/**:\n  ros__parameters: {}\ngraph: {seed: 2}\n", "keep /\\*\\* only"),
        ("/**: {seed: 2}\n", r"/\*\*: must hold only ros__parameters:"),
        ("/drivr:\n  ros__parameters: {}\n", "unknown section 'drivr'"),
        ("/driver:\n  ros__parameters: {max_sped: 0.3}\n", "did you mean 'max_speed'"),
        ("/driver:\n  ros__parameters: {seed: 3}\n", "set for every node from /"),
    ]:
        own.write_text(text)
        with pytest.raises(graph.ParamsFileError, match=error):
            graph.load_params_file(own)
