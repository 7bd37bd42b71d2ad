"""Make the workspace's built interface packages (subgoal_interfaces; tf2_msgs where it is our fallback)
importable in this process, as `source ros_ws/install/setup.bash` makes them for a node process.

pytest is not started from a sourced workspace. Putting a package's `site-packages` on sys.path is not
enough: rosidl's typesupport dispatch dlopen()s `lib<pkg>__rosidl_typesupport_<impl>.so` by its bare
name, which the dynamic loader resolves from LD_LIBRARY_PATH as it was when the process started. A
library that is already loaded matches by its soname, so the package's libraries are loaded here
first (their RUNPATH finds each other and the wheels' libraries).
"""
from __future__ import annotations

import ctypes
import sys
from pathlib import Path


def interface_packages(install: Path) -> list[Path]:
    """The install prefixes under `install` of packages with generated Python interfaces."""
    site = f"lib/python{sys.version_info[0]}.{sys.version_info[1]}/site-packages"
    return [prefix for prefix in sorted(install.glob("*"))
            if any((prefix / site / prefix.name / kind).is_dir() for kind in ("msg", "srv", "action"))]


def load_interface_packages(install: Path) -> list[str]:
    """Load every interface package built in `install` into this process; the package names."""
    site = f"lib/python{sys.version_info[0]}.{sys.version_info[1]}/site-packages"
    names = []
    for prefix in interface_packages(install):
        for lib in sorted((prefix / "lib").glob(f"lib{prefix.name}__*.so")):
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
        path = str(prefix / site)
        if path not in sys.path:
            sys.path.append(path)
        names.append(prefix.name)
    return names
