"""What `ros2 run` / `ros2 launch` on a real install would need is where it must be."""
from __future__ import annotations

import ast
import os
from pathlib import Path

from dockerfile import dockerfile_instructions

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "ros_ws" / "install"
PACKAGES = tuple(sorted(p.name for p in (ROOT / "ros_ws" / "src").iterdir() if (p / "package.xml").is_file()))


def console_scripts(pkg: str) -> list[str]:
    """The console scripts of an ament_python package's setup.py (none for an ament_cmake one)."""
    setup_py = ROOT / "ros_ws" / "src" / pkg / "setup.py"
    if not setup_py.is_file():
        return []
    tree = ast.parse(setup_py.read_text())
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and " = " in node.value and ":" in node.value:
            names.append(node.value.split("=")[0].strip())
    return names


def test_every_executable_is_where_ros2_run_looks_and_in_the_venv() -> None:
    for pkg in PACKAGES:
        for exe in console_scripts(pkg):
            path = INSTALL / pkg / "lib" / pkg / exe
            assert path.is_file() and os.access(path, os.X_OK), path
            assert (ROOT / ".venv" / "bin" / exe).is_file(), exe
        assert (INSTALL / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file()
        assert (INSTALL / pkg / "share" / pkg / "package.xml").is_file()


def test_interface_packages_are_built_with_their_python_types() -> None:
    """subgoal_interfaces (ament_cmake + rosidl) is built by `make setup` into an importable Python package,
    and tf2_msgs is there: the real one, or our fallback (ros_ws/fallback) where the wheels have none."""
    from workspace_interfaces import interface_packages

    built = {p.name for p in interface_packages(INSTALL)}
    assert "subgoal_interfaces" in built, built
    import importlib.util

    assert importlib.util.find_spec("tf2_msgs") is not None


def test_launch_file_starts_installed_executables() -> None:
    """What the launch file starts (subgoal_bringup.graph, tests/test_launch.py) is installed."""
    from subgoal_bringup.graph import NODES

    launch = ROOT / "ros_ws" / "src" / "subgoal_bringup" / "launch" / "experiment.launch.py"
    assert (INSTALL / "subgoal_bringup" / "share" / "subgoal_bringup" / "launch" / launch.name).exists()
    text = launch.read_text()
    for pkg, exe in [(n.pkg, n.exe) for n in NODES] + [("subgoal_bringup", "tf_broadcaster"),
                                                       ("subgoal_bringup", "subgoal-foxglove"),
                                                       ("subgoal_bag", "subgoal-bag")]:
        assert (INSTALL / pkg / "lib" / pkg / exe).is_file(), (pkg, exe)
    for exe in ("tf_broadcaster", "subgoal-foxglove", "subgoal-bag"):
        assert f'executable="{exe}"' in text, exe


# keys rosdistro's rosdep/python.yaml resolves (checked against rosdistro); ROS packages resolve from
# rosdistro's jazzy/distribution.yaml; every other key must be in ros_ws/rosdep.yaml
ROSDISTRO_PYTHON_KEYS = {
    "python3-numpy", "python3-scipy", "python3-yaml", "python3-matplotlib", "python3-opencv",
    "python3-tqdm", "python3-segno", "python3-zxing-cpp", "python3-pytest", "python3-hypothesis",
    "python3-websockets", "python3-pybullet-pip", "python3-rosbags-pip", "mcap-ros2-support",
}
ROS_PACKAGE_KEYS = {"rclpy", "launch", "launch_ros", "std_msgs", "geometry_msgs", "nav_msgs", "sensor_msgs",
                    "visualization_msgs", "rosgraph_msgs", "std_srvs", "builtin_interfaces", "rcl_interfaces",
                    "tf2_msgs", "action_msgs", "ament_cmake", "ament_cmake_pytest", "rosidl_default_generators",
                    "rosidl_default_runtime"}
# what ros:jazzy-ros-base has, and what an earlier step of docker/Dockerfile.ros installs
BASE_COMMANDS = {"apt-get", "rm", "rosdep", "colcon", "echo", "source", "cd", "bash"}


def test_ros_dockerfile_copies_what_exists_and_calls_what_it_installs() -> None:
    """docker/Dockerfile.ros (for a ROS base; not built here, docs/ros.md) is consistent as far as
    reading it can tell."""
    instructions = dockerfile_instructions(ROOT / "docker" / "Dockerfile.ros")
    assert instructions[0] == "FROM ros:jazzy-ros-base"
    available = set(BASE_COMMANDS)
    copied: list[str] = []
    for ins in instructions:
        word, _, rest = ins.partition(" ")
        if word == "COPY":
            *sources, _dest = rest.split()
            for src in sources:
                assert (ROOT / src).exists(), src
                copied.append(src)
        elif word == "RUN":
            for part in rest.replace("&&", ";").split(";"):
                cmd = part.strip().split()
                if not cmd:
                    continue
                assert cmd[0] in available, f"the Dockerfile calls {cmd[0]!r}, which nothing installs before"
                if cmd[:2] == ["apt-get", "install"] and "python3-pip" in cmd:
                    available.add("pip3")
                if cmd[:2] == ["apt-get", "install"] and "python3-numpy" in cmd:
                    available.add("numpy")
                if cmd[0] == "pip3":
                    assert "pybullet==3.2.7" in cmd  # the pin of requirements.txt, built from its sdist
                    # built without numpy, pybullet's camera images come back as lists (docker/check_base.sh)
                    assert "numpy" in available, "pybullet is built before numpy is installed"
        elif word == "ENTRYPOINT":
            assert rest == '["/entrypoint.sh"]'
        elif word == "CMD":
            cmd = ast.literal_eval(rest)
            assert cmd[0] in console_scripts("subgoal_bringup"), cmd
    text = (ROOT / "docker" / "Dockerfile.ros").read_text()
    assert "not built here" in text.split("FROM")[0].lower()
    assert "rosdep install --from-paths ros_ws/src" in text
    # subgoal-demo in the image: its repository layout (processes.repo_root) and the loopback profile
    for needed in ("ros_ws/src", "tools/ros_domain.py", "config", "docker/entrypoint-ros.sh", "ros_ws/rosdep.yaml"):
        assert needed in copied, needed
    assert os.access(ROOT / "docker" / "entrypoint-ros.sh", os.X_OK)
    entry = (ROOT / "docker" / "entrypoint-ros.sh").read_text()
    for pkg in ("subgoal_bringup", "subgoal_bag"):
        assert pkg in entry  # their executables on PATH
    on_path = next(line for line in entry.splitlines() if line.startswith("for pkg in ")).split(" in ")[1]
    for pkg in on_path.removesuffix("; do").split():  # each a package of ours with executables
        assert pkg in PACKAGES and console_scripts(pkg), pkg
    # the documented runs call what exists
    for line in text.splitlines():
        if line.startswith("#   docker run"):
            words = line.split("(")[0].split()
            args = words[words.index("subgoal-ros") + 1:] if "subgoal-ros" in words else []
            if args[:2] == ["ros2", "launch"]:
                assert (ROOT / "ros_ws" / "src" / args[2] / "launch" / args[3]).is_file(), line
            elif args:
                assert args[0] in console_scripts("subgoal_bringup"), line


def test_every_rosdep_key_resolves() -> None:
    import yaml

    ours = set(yaml.safe_load((ROOT / "ros_ws" / "rosdep.yaml").read_text()))
    for pkg in PACKAGES:
        text = (ROOT / "ros_ws" / "src" / pkg / "package.xml").read_text()
        import re

        for key in re.findall(r"<(?:\w+_)?depend>([^<]+)</", text):
            assert key in ROSDISTRO_PYTHON_KEYS | ROS_PACKAGE_KEYS | ours | set(PACKAGES), (pkg, key)


def test_parameters_doc_lists_every_parameter_of_every_node() -> None:
    """docs/parameters.md's tables are what tools/param_docs.py generates from the nodes' defaults."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
    import param_docs

    doc = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"
    text = doc.read_text(encoding="utf-8")
    assert param_docs.main(["--check", "--doc", str(doc)]) == 0, "run: python tools/param_docs.py --write"
    for name in ("real_time_factor", "goal_tolerance_xy", "sensing_radius", "approach_distance", "library"):
        assert f"| `{name}` |" in text
