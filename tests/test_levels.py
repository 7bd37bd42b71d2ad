"""The test levels of tests/support/levels.py: how a test gets its level, and that `make unit` (SUBGOAL_NO_DDS=1)
fails a test that starts DDS, in its own process or in one it starts (no node of a probe test ever starts: the
guard stops it first)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import levels
import pytest

ROOT = Path(__file__).resolve().parents[1]
SUPPORT = ROOT / "tests" / "support"

pytestmark = pytest.mark.tools

PROBE_TESTS = '''
import subprocess
import sys

import pytest
import rclpy


@pytest.fixture
def ros_domain():
    return 99


@pytest.mark.unit
def test_pure():
    assert 1 + 1 == 2


@pytest.mark.unit
def test_starts_dds():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    rclpy.shutdown(context=ctx)


@pytest.mark.unit
def test_starts_a_node_process():
    code = "import rclpy; rclpy.init(); rclpy.create_node('probe'); print('node started')"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "node started" in proc.stdout, proc.returncode


@pytest.mark.unit
def test_wants_a_domain(ros_domain):
    assert ros_domain


def test_unmarked_with_a_domain(ros_domain, request):
    assert request.node.get_closest_marker("node") is not None
'''


def run_probe(tmp_path: Path, no_dds: bool, *args: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / "test_probe.py").write_text(PROBE_TESTS, encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SUPPORT), os.environ.get("PYTHONPATH", "")])}
    env.pop(levels.NO_DDS_ENV, None)
    if no_dds:
        env[levels.NO_DDS_ENV] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "levels", "-p", "no:cacheprovider", "-q",
                           "--rootdir", str(tmp_path), str(tmp_path / "test_probe.py"), *args],
                          cwd=tmp_path, env=env, capture_output=True, text=True, check=False, timeout=120)


def test_no_dds_mode_fails_a_unit_test_that_initialises_rclpy(tmp_path: Path) -> None:
    proc = run_probe(tmp_path, True, "-m", "unit")
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "2 failed, 1 passed, 1 deselected, 1 error" in out, out
    assert "test_starts_dds" in out and "initialises rclpy (DDS)" in out, out
    assert "FAILED test_probe.py::test_starts_a_node_process" in out, out
    assert "asks for a ROS domain; it is not a unit test" in out, out


def test_without_no_dds_mode_a_unit_test_may_ask_for_a_domain(tmp_path: Path) -> None:
    proc = run_probe(tmp_path, False, "-m", "unit", "-k", "pure or wants_a_domain")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_an_unmarked_test_with_a_ros_domain_is_a_node_test(tmp_path: Path) -> None:
    proc = run_probe(tmp_path, False, "-m", "node")
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "1 passed, 4 deselected" in out, out


def test_default_levels_from_path_and_fixtures() -> None:
    pkg_test = ROOT / "ros_ws" / "src" / "subgoal_common" / "test" / "test_world.py"
    assert levels.default_level(pkg_test, ["tmp_path"]) == "unit"
    assert levels.default_level(pkg_test, ["ros_domain", "tmp_path"]) == "node"
    assert levels.default_level(ROOT / "tests" / "test_layering.py", []) == "tools"
    assert levels.default_level(ROOT / "tests" / "test_sim_topics.py", ["launch", "ros_domain"]) == "node"


def test_two_levels_on_one_test_are_refused(tmp_path: Path) -> None:
    (tmp_path / "test_two.py").write_text("import pytest\n\n@pytest.mark.unit\n@pytest.mark.graph\n"
                                          "def test_x():\n    pass\n", encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SUPPORT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-m", "pytest", "-p", "levels", "-p", "no:cacheprovider", "-q",
                           "--rootdir", str(tmp_path), str(tmp_path / "test_two.py")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, check=False, timeout=120)
    assert proc.returncode != 0 and "more than one test level" in proc.stdout + proc.stderr
