"""Helpers for the demo-runner and bag-analysis topic tests: the installed CLIs as processes."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rosnodes import ROOT

DEMO = ROOT / ".venv" / "bin" / "subgoal-demo"  # the wrappers source the workspace, as a user's shell
BAG_CLI = ROOT / ".venv" / "bin" / "subgoal-bag"


class Runner:
    """`subgoal-demo ARGS` started as a user would; stdout and stderr collected in threads."""

    def __init__(self, *args: str) -> None:
        env = dict(os.environ)
        env.pop("ROS_DOMAIN_ID", None)
        self.proc = subprocess.Popen([str(DEMO), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=env)
        self.err: list[str] = []
        self.out: list[str] = []
        self._threads = [threading.Thread(target=self._read, args=(self.proc.stderr, self.err), daemon=True),
                         threading.Thread(target=self._read, args=(self.proc.stdout, self.out), daemon=True)]
        for t in self._threads:
            t.start()

    @staticmethod
    def _read(stream: Any, into: list[str]) -> None:
        for line in stream:
            into.append(line.rstrip("\n"))

    def domain(self, timeout: float = 120.0) -> int:
        """The ROS_DOMAIN_ID the runner claimed (from its first stderr line)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.err):
                if "ROS_DOMAIN_ID=" in line:
                    return int(line.split("ROS_DOMAIN_ID=")[1].split()[0])
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        raise AssertionError(f"no domain line from subgoal-demo: {self.err}")

    def wait(self, timeout: float) -> int:
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)  # subgoal-demo stops its nodes on SIGINT
            try:
                self.proc.wait(120)
            except subprocess.TimeoutExpired:  # fail the test, never hang it
                self.proc.kill()
                self.proc.wait(10)
            raise AssertionError(f"subgoal-demo did not end in {timeout} s: {self.err[-10:]}") from None
        for t in self._threads:
            t.join(5)
        return rc


def wait_for(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def analyse(bag: Path, *args: str, out: Path | None = None) -> dict[str, Any]:
    """`subgoal-bag analyse BAG ARGS` (installed CLI); the summary it wrote."""
    extra = ["-o", str(out)] if out is not None else []
    proc = subprocess.run([str(BAG_CLI), "analyse", str(bag), *args, *extra], capture_output=True, text=True,
                          timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr
    where = out if out is not None else bag.parent / "analysis"
    return dict(json.loads((where / "summary.json").read_text()))


def pids_gone(summary: dict[str, Any]) -> bool:
    """Every process the runner reports has exited (no process, or a zombie of another parent)."""
    def gone(pid: int) -> bool:
        try:
            return "zombie" in Path(f"/proc/{pid}/status").read_text().lower()
        except OSError:
            return True

    return all(gone(int(p["pid"])) for p in summary["processes"].values())


EXECUTIVE_EVENTS = ("discovered", "selected", "task_started", "task_done", "interrupted", "finished")


def assert_same_timeline(live: list[dict[str, Any]], offline: list[dict[str, Any]], milestone_tol_s: float = 0.0,
                         recognized_tol_s: float = 5.0) -> None:
    """The issue-7 round-trip bar on timelines. The executive's events carry their own `t` and come
    on a reliable depth-100 topic: identical. Perception's first recognitions (the /objects stamp)
    are the same objects in the same order, at most `recognized_tol_s` apart with poses within
    0.1 m: /objects is latched with depth 1 and republished at 5 Hz while a pose is refined, so each
    subscriber is only promised the latest snapshot, and under load the recorder or the runner can
    first see an object one snapshot later (a CI run did). The exploration milestones are the same
    entries in the same order with times at most `milestone_tol_s` apart: 0 for the explorer's own
    /exploration/events; more for a graph that publishes only /exploration/state without `t`
    (receive times). The ground-truth robot pose at `returned` within 5 cm: it is interpolated
    between /sim/robot_pose samples, and the runner and the recorder each miss some while the robot
    still moves (a make demo run: 1.1 cm apart)."""
    def part(tl: list[dict[str, Any]], kinds: tuple[str, ...]) -> list[dict[str, Any]]:
        return [e for e in tl if e["type"] in kinds]

    ev_live, ev_off = part(live, EXECUTIVE_EVENTS), part(offline, EXECUTIVE_EVENTS)
    for i, (x, y) in enumerate(zip(ev_live, ev_off, strict=False)):
        assert x == y, f"executive event {i} differs: live {x} vs bag {y}"
    assert len(ev_live) == len(ev_off), f"{len(ev_live)} executive events live, {len(ev_off)} in the bag"

    rec_live, rec_off = part(live, ("recognized",)), part(offline, ("recognized",))
    assert [e["id"] for e in rec_off] == [e["id"] for e in rec_live], (rec_live, rec_off)
    for x, y in zip(rec_live, rec_off, strict=True):
        assert abs(x["t"] - y["t"]) <= recognized_tol_s, (x, y)
        assert math.hypot(x["pose"][0] - y["pose"][0], x["pose"][1] - y["pose"][1]) <= 0.1, (x, y)

    other = (*EXECUTIVE_EVENTS, "recognized")
    a = [e for e in live if e["type"] not in other]
    b = [e for e in offline if e["type"] not in other]
    assert [e["type"] for e in b] == [e["type"] for e in a], (a, b)
    for x, y in zip(a, b, strict=True):
        assert abs(x["t"] - y["t"]) <= milestone_tol_s, (x, y)
        if milestone_tol_s == 0.0:
            assert x.get("coverage") == y.get("coverage"), (x, y)
        if "robot" in x and "robot" in y:
            assert math.hypot(x["robot"][0] - y["robot"][0], x["robot"][1] - y["robot"][1]) <= 0.05, (x, y)
