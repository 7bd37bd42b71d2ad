"""The paper's experiment on a ROS 2 Jazzy install (launch_ros), any scenario:

    ros2 launch subgoal_bringup experiment.launch.py [scenario:=field3|paper3|PATH] [seed:=1]
        [real_time_factor:=0.0] [library:=FILE] [params_file:=FILE] [record:=true bag:=DIR]
        [foxglove:=true foxglove_port:=8765 foxglove_host:=127.0.0.1]

Starts sim, driver, perception, explorer, executive and tf_broadcaster, each its own process, on
simulated time, with the parameters `subgoal-demo` gives them: both take them from
`subgoal_bringup.graph.node_parameters` over the same params file (default
`share/subgoal_bringup/config/params.yaml`); the launch arguments override its `graph:` values.
`library` empty means the paper's method: the scenario's library is found, or built on first use
(2000 initial states per goal set, seed 1; ~2 min for field3), in `SUBGOAL_LIBRARY_DIR`, else the
repository's `libraries/`, else `~/.cache/subgoal/libraries`. With record:=true our recorder
(`subgoal-bag record`, which also writes /tf and /tf_static) records every topic; with foxglove:=true
`subgoal-foxglove` serves the run to the Foxglove app (127.0.0.1 unless foxglove_host says otherwise).
"""
from __future__ import annotations

from typing import Any

from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = (
    ("scenario", "", "built-in scenario name or YAML path (default: the params file's)"),
    ("seed", "", "seed of the simulator and the executive (default: the params file's)"),
    ("real_time_factor", "", "sim speed / wall speed, 0 = as fast as possible (default: the params file's)"),
    ("library", "", "subgoal library (.npz); empty: the scenario's, built on first use (the paper's method)"),
    ("params_file", "", "the graph's parameters (default share/subgoal_bringup/config/params.yaml)"),
    ("record", "false", "record every topic (and /tf) with subgoal-bag record"),
    ("bag", "experiment_bag", "bag directory when recording"),
    ("foxglove", "false", "serve the run to the Foxglove app (subgoal-foxglove)"),
    ("foxglove_port", "8765", "Foxglove WebSocket port"),
    ("foxglove_host", "127.0.0.1", "address the Foxglove bridge listens on (default: this machine only)"),
)


def graph_actions(context: LaunchContext, *_: Any) -> list[Any]:
    """The nodes, with the parameters resolved from the params file and the launch arguments."""
    from subgoal_bringup.graph import NODES, library_dir, load_params_file, node_parameters
    from subgoal_bringup.library import resolve_library
    from subgoal_common.scenario import load_scenario

    def arg(name: str) -> str:
        return str(LaunchConfiguration(name).perform(context)).strip()

    params = load_params_file(arg("params_file") or None)
    scenario = arg("scenario") or str(params.shared["scenario"])
    seed = int(arg("seed") or params.shared["seed"])
    rtf = float(arg("real_time_factor") or params.shared["real_time_factor"])
    scen = load_scenario(scenario)
    library = resolve_library(scen, arg("library") or str(params.shared["library"]), library_dir())
    per_node = node_parameters(params, scenario, float(scen.robot_radius), library, seed, rtf)
    actions: list[Any] = [Node(package=n.pkg, executable=n.exe, name=n.name, output="screen",
                               parameters=[per_node[n.name]]) for n in NODES]
    actions.append(Node(package="subgoal_bringup", executable="tf_broadcaster", name="tf_broadcaster",
                        output="screen", parameters=[{"use_sim_time": True}]))
    if arg("record").lower() == "true":
        actions.append(Node(package="subgoal_bag", executable="subgoal-bag", name="recorder", output="screen",
                            arguments=["record", "--all", "--use-sim-time", "--compress-images", "png",
                                       "-o", arg("bag")]))
    if arg("foxglove").lower() == "true":
        actions.append(Node(package="subgoal_bringup", executable="subgoal-foxglove", name="foxglove_bridge",
                            output="screen", arguments=["--port", arg("foxglove_port"), "--host",
                                                        arg("foxglove_host"), "--use-sim-time"]))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text) for name, default, text in ARGUMENTS),
        # DDS stays on this machine
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
        OpaqueFunction(function=graph_actions),
    ])
