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
