"""Repository-wide pytest setup: loopback-only DDS, the shared test support on sys.path, and the test levels
(tests/support/levels.py, docs/testing.md)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "tests" / "support"))
sys.path.insert(0, str(ROOT / "tools"))
for pkg_dir in sorted((ROOT / "ros_ws" / "src").iterdir()):
    if (pkg_dir / "package.xml").is_file():
        sys.path.insert(0, str(pkg_dir))

# Nothing a test starts may talk DDS beyond loopback.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(ROOT / "config" / "fastdds_localhost.xml"))

pytest_plugins = ["rosfixtures", "levels"]

# the workspace's built interface packages (subgoal_interfaces, the tf2_msgs fallback), as a sourced
# workspace has them (tests/support/workspace_interfaces.py)
from workspace_interfaces import load_interface_packages  # noqa: E402

load_interface_packages(ROOT / "ros_ws" / "install")
