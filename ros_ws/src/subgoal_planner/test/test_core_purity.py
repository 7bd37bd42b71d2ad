"""The planning core never imports rclpy (nor any ROS package): it runs anywhere numpy runs."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "subgoal_planner" / "core"
ROS_MODULES = ("rclpy", "rosidl", "std_msgs", "geometry_msgs", "nav_msgs", "sensor_msgs", "visualization_msgs",
               "rosgraph_msgs", "std_srvs", "builtin_interfaces")


def test_no_ros_import_statement_in_core() -> None:
    offenders = []
    for path in sorted(CORE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in ROS_MODULES]
    assert not offenders, offenders


def test_core_imports_with_ros_unimportable() -> None:
    # import every core module in a fresh interpreter where any ROS import fails loudly
    modules = sorted(p.stem for p in CORE.glob("*.py") if p.stem != "__init__")
    code = (
        "import sys, importlib.abc\n"
        f"BAN = {ROS_MODULES!r}\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in BAN: raise ImportError('ROS import from the core: ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        f"sys.path.insert(0, {str(CORE.parents[1])!r})\n"
        f"for m in {modules!r}: __import__('subgoal_planner.core.' + m)\n"
        "print('ok', len(sys.modules))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ok")
