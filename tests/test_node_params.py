"""Parameters of real node processes through `subgoal_ros`: an integer given for a float is accepted,
a value out of range ends the node with one line and exit code 2 (never a traceback), and
SIGTERM ends a running node cleanly with exit code 0."""
from __future__ import annotations

import signal
import time
from typing import Any

import pytest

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
