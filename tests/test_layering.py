"""The packages are layered one way, every package.xml lists what its code imports, and the ROS-free
code imports with every ROS module blocked.

Layers (docs/architecture.md): `subgoal_common` and `subgoal_interfaces` (messages, actions, a service; no
code) at the bottom; `subgoal_evaluation` (ROS-free) and
`subgoal_ros` (the one rclpy adapter) on it; the node and tool packages above; `subgoal_bringup`,
which starts the whole graph, on top. A package may import only the packages `ALLOWED` names.
"""
from __future__ import annotations

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros_ws" / "src"

ALLOWED: dict[str, set[str]] = {
    "subgoal_common": set(),
    "subgoal_interfaces": set(),  # messages, actions, a service (ament_cmake + rosidl): no Python code
    "subgoal_evaluation": {"subgoal_common"},
    "subgoal_ros": {"subgoal_common", "subgoal_interfaces"},
    "omni_robot_sim": {"subgoal_common", "subgoal_interfaces", "subgoal_ros"},
    "omni_robot_driver": {"subgoal_common", "subgoal_interfaces", "subgoal_ros"},
    "qr_perception": {"subgoal_common", "subgoal_interfaces", "subgoal_ros"},
    "subgoal_planner": {"subgoal_common", "subgoal_interfaces", "subgoal_ros", "subgoal_evaluation"},
    "subgoal_bag": {"subgoal_common", "subgoal_interfaces", "subgoal_ros", "subgoal_evaluation"},
    "subgoal_bringup": {"subgoal_common", "subgoal_interfaces", "subgoal_ros", "subgoal_evaluation",
                        "omni_robot_sim", "omni_robot_driver",
                        "qr_perception", "subgoal_planner", "subgoal_bag"},
}
ROS_INTERFACES = {"std_msgs", "geometry_msgs", "nav_msgs", "sensor_msgs", "visualization_msgs", "rosgraph_msgs",
                  "std_srvs", "builtin_interfaces", "rcl_interfaces", "tf2_msgs", "foxglove_msgs"}
ROS_MODULES = {"rclpy", "rosidl_runtime_py", "launch", "launch_ros", "subgoal_interfaces", *ROS_INTERFACES}
# import name -> rosdep key (rosdistro's rosdep/python.yaml; the -pip keys install from PyPI; the keys
# rosdistro does not have are in ros_ws/rosdep.yaml)
ROSDEP = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "numba": "python3-numba-pip", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "cv2": "python3-opencv", "pybullet": "python3-pybullet-pip",
    "rosbags": "python3-rosbags-pip", "mcap": "python3-mcap-pip", "mcap_ros2": "mcap-ros2-support",
    "zxingcpp": "python3-zxing-cpp", "segno": "python3-segno", "tqdm": "python3-tqdm",
    "zstandard": "python3-zstandard-pip", "lz4": "python3-lz4-pip", "dask": "python3-dask-distributed-pip",
    "distributed": "python3-dask-distributed-pip", "foxglove": "python3-foxglove-sdk-pip",
    "websockets": "python3-websockets",
    "pytest": "python3-pytest", "hypothesis": "python3-hypothesis",
    "rclpy": "rclpy", "launch": "launch", "launch_ros": "launch_ros", "rosidl_runtime_py": "rosidl_runtime_py",
}
# imported only when a bag needs them (optional decompressors of foreign MCAP chunks)
OPTIONAL = {"compression", "backports", "lz4"}
# ROS-free: whole packages, and the modules of the others that hold their logic (a node file, its message
# conversions and test scene builders are the only ones that may touch ROS)
ROS_FREE_PACKAGES = ("subgoal_common", "subgoal_evaluation")
ROS_BOUND = {
    "omni_robot_sim": {"sim_node", "conversions"},
    # restart: the restart state read from the graph's messages (docs/restart.md)
    "omni_robot_driver": {"driver_node", "conversions", "lift_relay", "restart"},
    "qr_perception": {"perception_node", "conversions", "scenes", "restart"},
    "subgoal_planner": {"nodes"},
}


def packages() -> list[str]:
    return sorted(p.name for p in SRC.iterdir() if (p / "package.xml").is_file())


def code_files(pkg: str, tests: bool = False) -> list[Path]:
    root = SRC / pkg
    if tests:
        return sorted((root / "test").rglob("*.py")) if (root / "test").is_dir() else []
    files = sorted((root / pkg).rglob("*.py")) + sorted((root / "launch").glob("*.py"))
    return files


def stdlib() -> frozenset[str]:
    return frozenset(sys.stdlib_module_names)


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def depends(pkg: str) -> tuple[set[str], set[str]]:
    """(exec/build depends, test depends) of a package.xml."""
    tree = ET.parse(SRC / pkg / "package.xml")
    run = {e.text or "" for tag in ("depend", "exec_depend", "build_depend") for e in tree.iter(tag)}
    test = {e.text or "" for e in tree.iter("test_depend")}
    return run, test


def third_party(names: set[str], pkg: str) -> set[str]:
    ours = set(packages())
    return {n for n in names if n not in stdlib() and n not in ours and n != pkg and n != "__future__"
            and n not in OPTIONAL}


def started_packages(pkg: str) -> set[str]:
    """Our packages whose executables `pkg` starts as processes (launch `Node(package=...)`, the demo
    runner's node table, `GraphNode(name, pkg, exe)`): run-time dependencies that no import shows."""
    out: set[str] = set()
    for path in code_files(pkg):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                args = node.args[1:2] if getattr(node.func, "id", "") in ("NodeSpec", "GraphNode") else []
                out |= {str(a.value) for a in args if isinstance(a, ast.Constant) and a.value in ALLOWED}
                for kw in node.keywords:
                    if kw.arg == "package" and isinstance(kw.value, ast.Constant) and kw.value.value in ALLOWED:
                        out.add(str(kw.value.value))
    return out - {pkg}


def support_modules(pkg: str) -> set[str]:
    """Modules a package's tests import from their own folder or from tests/support."""
    return {p.stem for d in (SRC / pkg / "test", ROOT / "tests" / "support") if d.is_dir() for p in d.glob("*.py")}


def key_of(name: str) -> str:
    return name if name in ROS_INTERFACES else ROSDEP.get(name, f"<no rosdep key for {name}>")


def test_every_package_imports_only_the_packages_below_it() -> None:
    assert set(packages()) == set(ALLOWED)
    offenders = []
    for pkg in packages():
        for path in code_files(pkg):
            for name in imports_of(path) & set(ALLOWED):
                if name != pkg and name not in ALLOWED[pkg]:
                    offenders.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not offenders, "\n".join(offenders)


def interface_dependencies(pkg: str) -> set[str]:
    """What an interface package's definitions use: the packages of their field types, and what rosidl
    needs at run time (action_msgs for actions)."""
    root = SRC / pkg
    used = {"rosidl_default_runtime"}
    for path in [*root.glob("msg/*.msg"), *root.glob("srv/*.srv"), *root.glob("action/*.action")]:
        for line in path.read_text().splitlines():
            field = line.split("#")[0].split()
            if field and "/" in field[0]:
                used.add(field[0].split("/")[0])
        if path.suffix == ".action":
            used.add("action_msgs")
    return used - {pkg}


def test_every_package_xml_lists_what_its_code_imports() -> None:
    problems = []
    for pkg in packages():
        run, test = depends(pkg)
        used: set[str] = set()
        for path in code_files(pkg):
            used |= imports_of(path)
        ours = {n for n in used if n in ALLOWED and n != pkg} | started_packages(pkg)
        needed = ours | {key_of(n) for n in third_party(used, pkg) if n not in ALLOWED}
        if (SRC / pkg / "CMakeLists.txt").is_file():
            needed |= interface_dependencies(pkg)
        if missing := sorted(needed - run):
            problems.append(f"{pkg}/package.xml lacks {missing}")
        if unused := sorted(run - needed):
            problems.append(f"{pkg}/package.xml lists {unused}, which its code does not import")
        tused: set[str] = set()
        for path in code_files(pkg, tests=True):
            tused |= imports_of(path)
        tused -= support_modules(pkg)
        tneeded = {n for n in tused if n in ALLOWED and n != pkg} | {
            key_of(n) for n in third_party(tused, pkg) if n not in ALLOWED}
        if tmissing := sorted(tneeded - run - test):
            problems.append(f"{pkg}/package.xml lacks test_depend {tmissing}")
    assert not problems, "\n".join(problems)


def ros_free_modules() -> list[str]:
    out = []
    for pkg in packages():
        for path in code_files(pkg):
            if path.parent.name == "launch":
                continue
            rel = path.relative_to(SRC / pkg).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            bound = pkg not in ROS_BOUND or any(p in ROS_BOUND[pkg] for p in parts[1:])
            if pkg not in ROS_FREE_PACKAGES and bound:
                continue
            out.append(".".join(parts))
    return sorted(out)


def test_ros_free_code_has_no_ros_import_statement() -> None:
    offenders = []
    mods = set(ros_free_modules())
    for pkg in packages():
        for path in code_files(pkg):
            rel = path.relative_to(SRC / pkg).with_suffix("")
            name = ".".join(p for p in rel.parts if p != "__init__")
            if name in mods and (bad := imports_of(path) & ROS_MODULES):
                offenders.append(f"{path.relative_to(ROOT)}: {sorted(bad)}")
    assert not offenders, "\n".join(offenders)


def test_ros_free_code_imports_with_ros_unimportable() -> None:
    """Every ROS-free module imports in a fresh interpreter where any ROS import fails loudly."""
    modules = ros_free_modules()
    assert any(m.startswith("subgoal_planner.executive") for m in modules), "the executive core is ROS-free"
    paths = [str(SRC / p) for p in packages()]
    code = (
        "import sys, importlib, importlib.abc\n"
        f"BAN = {sorted(ROS_MODULES)!r}\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in BAN: raise ImportError('ROS import from ROS-free code: ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        f"sys.path[:0] = {paths!r}\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "print('ok', len(sys.modules))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("ok")


# ---------------------------------------------------------------- one definition each
# What every node repeats is defined once (the adapter subgoal_ros and the ROS-free subgoal_common);
# each entry: a pattern, where it may appear, and why there.
ONE_DEFINITION = {
    "angle wrap": (
        r"%\s*\(?\s*(2(\.0)?\s*\*\s*(math|np)\.pi|TWO_PI)\s*\)?\s*-\s*(math|np)\.pi|(math|np)\.remainder\(",
        {"subgoal_common/subgoal_common/geometry.py": "wrap_angle itself, and compose's one-pose fast path",
         "subgoal_common/subgoal_common/scenario.py": "a scenario's yaw as written is kept in [-pi, pi] (a written "
                                                      "pi stays pi, which wrap_angle would turn to -pi)"}),
    "latched QoS": (
        r"DurabilityPolicy\.TRANSIENT_LOCAL",
        {"subgoal_ros/subgoal_ros/qos.py": "LATCHED and EVENTS",
         "subgoal_bringup/subgoal_bringup/watch.py": "the run watcher subscribes with a deeper history than LATCHED",
         "subgoal_bag/subgoal_bag/qos.py": "recorded QoS profiles converted to rclpy's and back"}),
    "yaw <-> quaternion": (
        r"def \w*quaternion\w*\(|def yaw_(of|from)\w*\(",
        {"subgoal_common/subgoal_common/geometry.py": "yaw_from_quaternion, quaternion_from_yaw",
         "subgoal_ros/subgoal_ros/conversions.py": "the same on geometry_msgs/Quaternion"}),
    "/map parsing": (
        r"\binfo\.resolution\b(?!\s*=[^=])",  # a read of the cell size (writing one is building a map)
        {"subgoal_ros/subgoal_ros/conversions.py": "map_from_msg"}),
}


def test_what_every_node_repeats_is_defined_once() -> None:
    """One angle wrap, one latched QoS, one yaw/quaternion pair, one /map parser: any other place that
    writes one fails here (the allowed places say why)."""
    import re

    found: dict[str, set[str]] = {name: set() for name in ONE_DEFINITION}
    for py in sorted(SRC.glob("*/*/**/*.py")):
        rel = py.relative_to(SRC).as_posix()
        if "/test/" in rel or rel.split("/")[1] == "test":
            continue
        text = py.read_text()
        for name, (pattern, _allowed) in ONE_DEFINITION.items():
            if re.search(pattern, text):
                found[name].add(rel)
    extra = {name: sorted(found[name] - set(allowed)) for name, (_p, allowed) in ONE_DEFINITION.items()}
    assert not any(extra.values()), extra
    # the allowed places still hold what they are allowed for (a stale entry is an error too)
    assert found["angle wrap"] >= {"subgoal_common/subgoal_common/geometry.py"}
    assert found["latched QoS"] >= {"subgoal_ros/subgoal_ros/qos.py"}
    assert found["yaw <-> quaternion"] == set(ONE_DEFINITION["yaw <-> quaternion"][1])
    assert found["/map parsing"] == {"subgoal_ros/subgoal_ros/conversions.py"}
