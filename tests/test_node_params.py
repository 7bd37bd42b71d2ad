"""Parameters of real node processes through `subgoal_ros`: an integer given for a float is accepted,
a value out of range ends the node with one line and exit code 2 (never a traceback), a standard
ROS 2 parameters file (the shipped one) is taken with `--params-file`, and SIGTERM ends a running node
cleanly with exit code 0."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from rcl_interfaces.srv import GetParameters
from rosnodes import node_env

pytestmark = pytest.mark.topic

START_TIMEOUT = 60.0  # s wall: process start and imports on a loaded machine


def wait_log(proc: Any, text: str, timeout: float = START_TIMEOUT) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if text in proc.log():
            return
        assert proc.alive(), proc.log()
        time.sleep(0.2)
    raise AssertionError(f"no {text!r} within {timeout} s:\n{proc.log()}")


def test_an_integer_for_a_float_parameter_is_accepted_and_sigterm_is_a_clean_stop(launch: Any) -> None:
    # rclpy alone refuses `goal_timeout_s:=60` (INTEGER for a DOUBLE) with InvalidParameterTypeException
    proc = launch("subgoal_planner", "explorer", params={"goal_timeout_s": 60, "sensing_radius": 1})
    wait_log(proc, "explorer up: sensing radius 1.0 m")
    code = proc.stop(signal.SIGTERM)
    log = proc.log_path.read_text(encoding="utf-8", errors="replace")
    assert code == 0 and "Traceback" not in log, log


@pytest.mark.parametrize(("pkg", "exe", "params", "line"), [
    ("omni_robot_driver", "driver", {"max_speed": 5},
     "driver: error: parameter max_speed = 5: must be in (0, 2] (m/s, empty robot)"),
    ("subgoal_planner", "explorer", {"goal_timeout_s": 0},
     "explorer: error: parameter goal_timeout_s = 0: must be in (0, 3600]"),
])
def test_out_of_range_is_one_line_and_exit_2(launch: Any, pkg: str, exe: str, params: dict[str, Any],
                                             line: str) -> None:
    proc = launch(pkg, exe, params=params)
    assert proc.proc.wait(START_TIMEOUT) == 2
    lines = [ln for ln in proc.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(line), lines


STUCK_NODE = """
import os, signal, sys, threading
import subgoal_ros.node as n
from rclpy.node import Node
n.TEARDOWN_S = 1.0
class Stuck(Node):
    def __init__(self):
        super().__init__("stuck_teardown")
        self.create_timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT))
    def destroy_node(self):
        threading.Event().wait()  # a teardown that never returns
sys.exit(n.run_node(Stuck, [], "stuck"))
"""


def test_a_teardown_that_hangs_ends_the_process_with_its_stacks(ros_domain: int) -> None:
    # once in CI the executive hung in rclpy's destroy_node after SIGINT until it was killed
    done = subprocess.run([sys.executable, "-c", STUCK_NODE], env=node_env(ros_domain), capture_output=True,
                          text=True, timeout=START_TIMEOUT)
    assert done.returncode == 1, (done.returncode, done.stderr)
    assert "Timeout (0:00:01)!" in done.stderr and "in destroy_node" in done.stderr, done.stderr


SHIPPED = Path(__file__).resolve().parents[1] / "ros_ws" / "src" / "subgoal_bringup" / "config" / "params.yaml"


def test_nodes_take_the_standard_params_file_with_params_file(launch: Any, probe: Any, tmp_path: Path) -> None:
    """rcl reads the shipped file (`/**` plus node sections) and each node takes what it declares: the shared
    values from `/**`, its own section; a node that does not declare a shared value says nothing of it."""
    own = tmp_path / "params.yaml"
    own.write_text(SHIPPED.read_text().replace("driver:\n  ros__parameters: {}",
                                               "driver:\n  ros__parameters: {max_speed: 0.3}"))
    driver = launch("omni_robot_driver", "driver", args=["--ros-args", "--params-file", str(own)])
    perception = launch("qr_perception", "perception", args=["--ros-args", "--params-file", str(SHIPPED)])
    wait_log(driver, "robot radius 0.2 m")
    request = GetParameters.Request(names=["max_speed", "scenario", "carry_max_speed"])
    values = probe.call(GetParameters, "/driver/get_parameters", request, timeout=30.0).values
    assert (values[0].double_value, values[1].string_value, values[2].double_value) == (0.3, "field3", 0.25)
    wait_log(perception, "perception up")
    time.sleep(1.0)
    for proc in (driver, perception):
        assert proc.alive() and "ignoring unknown parameter" not in proc.log() and "Traceback" not in proc.log()
