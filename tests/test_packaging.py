"""What `ros2 run` / `ros2 launch` on a real install would need is where it must be."""
from __future__ import annotations

import ast
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "ros_ws" / "install"
PACKAGES = tuple(sorted(p.name for p in (ROOT / "ros_ws" / "src").iterdir() if (p / "package.xml").is_file()))


def console_scripts(pkg: str) -> list[str]:
    tree = ast.parse((ROOT / "ros_ws" / "src" / pkg / "setup.py").read_text())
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


def test_launch_file_starts_installed_executables() -> None:
    launch = ROOT / "ros_ws" / "src" / "subgoal_bringup" / "launch" / "experiment.launch.py"
    assert (INSTALL / "subgoal_bringup" / "share" / "subgoal_bringup" / "launch" / launch.name).exists()
    tree = ast.parse(launch.read_text())
    nodes = []
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Node":
            kw = {k.arg: str(k.value.value) for k in call.keywords if isinstance(k.value, ast.Constant)}
            nodes.append((kw["package"], kw["executable"]))
    assert {e for _, e in nodes} == {"sim", "driver", "perception", "explorer", "executive"}
    for pkg, exe in nodes:
        assert (INSTALL / pkg / "lib" / pkg / exe).is_file(), (pkg, exe)


def test_dockerfile_copies_what_exists() -> None:
    text = (ROOT / "docker" / "Dockerfile").read_text()
    assert text.startswith("#") and "FROM ros:jazzy" in text and "colcon build" in text
    for line in text.splitlines():
        if line.startswith("COPY "):
            src = line.split()[1]
            assert (ROOT / src).exists(), src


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
