"""A node killed with SIGKILL and started again as an operator would, at each phase of the mission.

For each node (perception, driver, explorer, executive) and each phase (exploring, carrying,
returning) one whole-graph run: `subgoal-demo --external NODE` starts every other node; the
benchmark starts NODE itself with the demo's parameters but no state file, waits for the phase
(from the latched topics: `/exploration/state` "exploring" with no object on the lift and some
coverage; `/sim/lifted` naming an object for CARRY_S; `/exploration/state` "returning"), kills it
with SIGKILL and starts it again with the plain command

    ros2 run <pkg> <exe> --ros-args -p use_sim_time:=true

(the installed executable with the workspace sourced, on the run's loopback domain: what the
venv wrapper runs), nothing else: no scenario, no state file, no start pose. The run's verdict
is the demo's (every object at its goal, the robot back at its start). Prints one line per run
and the SUCCESS count, and writes the results as JSON.

    .venv/bin/python benchmarks/bench_restart.py [--scenario field3] [--nodes perception driver ...]
        [--phases exploring carrying returning] [--real-time-factor 4] [--json out.json]
    .venv/bin/python benchmarks/bench_restart.py --report a.json b.json ...   # the table of several chunks

A phase that never comes (the mission ended first, or the phase was over before the node was up)
is reported as such: the run counts as not done, never as a success.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests" / "support"), str(ROOT / "tools")]

PACKAGES = {"perception": "qr_perception", "driver": "omni_robot_driver", "explorer": "subgoal_planner",
            "executive": "subgoal_planner"}
PHASES = ("exploring", "carrying", "returning")
EXPLORED_MIN = 0.15  # coverage before an "exploring" kill: the tour is under way
CARRY_S = 2.0  # wall s an object has been on the lift before a "carrying" kill: mid-transfer
PHASE_TIMEOUT_S = 700.0


def _demo(args: list[str]) -> subprocess.Popen[str]:
    """`subgoal-demo ARGS` of this checkout (its install sourced, as the venv wrapper does)."""
    install = ROOT / "ros_ws" / "install"
    exe = install / "subgoal_bringup" / "lib" / "subgoal_bringup" / "subgoal-demo"
    cmd = ["bash", "-c", f'source "{install}/setup.bash" && exec "{exe}" "$@"', "subgoal-demo", *args]
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env["PATH"] = f"{ROOT / '.venv' / 'bin'}:{env.get('PATH', '')}"
    env["SUBGOAL_REPO"] = str(ROOT)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _drain(stream: Any, into: list[str]) -> None:
    for line in stream:
        into.append(line.rstrip("\n"))


def _domain(proc: subprocess.Popen[str], err: list[str]) -> int:
    """The demo's ROS_DOMAIN_ID (its first stderr lines); its output is read on in threads."""
    for stream, into in ((proc.stderr, err), (proc.stdout, [])):
        threading.Thread(target=_drain, args=(stream, into), daemon=True).start()
    end = time.monotonic() + 300.0
    while time.monotonic() < end:
        for line in list(err):
            if "ROS_DOMAIN_ID=" in line:
                return int(line.split("ROS_DOMAIN_ID=")[1].split()[0])
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    raise RuntimeError("subgoal-demo did not name its domain: " + " | ".join(err[-5:]))


def _first_params(node: str, scenario: str, out: Path, library: str | None, rtf: float, seed: int) -> dict[str, Any]:
    """The demo's parameters for `node` (the first start), without the state file."""
    from subgoal_bringup.run import RunOptions, node_specs
    from subgoal_common.scenario import load_scenario

    scen = load_scenario(scenario)
    opts = RunOptions(scenario=scen, scenario_param=scenario if scen.source.startswith("builtin:") else
                      str(Path(scenario).resolve()), out=out, library=Path(library) if library else None,
                      timeout_s=900, real_time_factor=rtf, seed=seed, bag=False)
    params = dict(next(s for s in node_specs(opts) if s.name == node).params)
    params.pop("state_file", None)
    return params


def _phase_reached(phase: str, probe: Any, lifted_since: list[float]) -> bool:
    expl = probe.latest("/exploration/state")
    state = {} if expl is None else json.loads(expl.data)
    lifted = probe.latest("/sim/lifted")
    carrying = lifted is not None and bool(lifted.data)
    if not carrying:
        lifted_since.clear()
    elif not lifted_since:
        lifted_since.append(time.monotonic())
    if phase == "exploring":
        return state.get("state") == "exploring" and not carrying and float(state.get("coverage", 0)) >= EXPLORED_MIN
    if phase == "carrying":
        return bool(lifted_since) and time.monotonic() - lifted_since[0] >= CARRY_S
    return state.get("state") == "returning"


def run_once(node: str, phase: str, scenario: str, library: str | None, rtf: float, seed: int, timeout_s: float,
             work: Path) -> dict[str, Any]:
    """One run: NODE killed (SIGKILL) in PHASE and started again with the plain command."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosnodes import NodeProcess, TopicProbe
    from std_msgs.msg import String

    out = work / f"{node}-{phase}-{time.strftime('%H%M%S')}"
    args = ["--scenario", scenario, "--out", str(out), "--seed", str(seed), "--no-bag", "--no-progress",
            "--timeout-s", str(timeout_s), "--real-time-factor", str(rtf), "--external", node]
    if library:
        args += ["--library", library]
    t0 = time.monotonic()
    demo = _demo(args)
    err: list[str] = []
    result: dict[str, Any] = {"node": node, "phase": phase, "success": False}
    first = second = None
    probe = None
    try:
        domain = _domain(demo, err)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        probe = TopicProbe(domain, name="bench_restart")
        probe.subscribe("/exploration/state", String, latched)
        probe.subscribe("/sim/lifted", String, latched)
        (out / "first").mkdir(parents=True, exist_ok=True)
        (out / "second").mkdir(parents=True, exist_ok=True)
        first = NodeProcess(PACKAGES[node], node, domain, out / "first",
                            _first_params(node, scenario, out, library, rtf, seed))
        since: list[float] = []
        end = time.monotonic() + PHASE_TIMEOUT_S
        while not _phase_reached(phase, probe, since):
            if demo.poll() is not None or time.monotonic() > end:
                result["reason"] = f"phase {phase} not reached (the run ended or {PHASE_TIMEOUT_S:.0f} s passed)"
                result["demo_stderr"] = err[-8:]
                break
            time.sleep(0.05)
        else:
            expl = probe.latest("/exploration/state")
            result["killed_at"] = {"exploration": None if expl is None else json.loads(expl.data),
                                   "lifted": getattr(probe.latest("/sim/lifted"), "data", None),
                                   "wall_s": round(time.monotonic() - t0, 1)}
            first.kill()
            second = NodeProcess(PACKAGES[node], node, domain, out / "second", {"use_sim_time": True})
        try:
            demo.wait(timeout_s + 300)
        except subprocess.TimeoutExpired:
            demo.send_signal(signal.SIGINT)
            demo.wait(120)
        summary_path = out / "summary.json"
        if "reason" not in result:
            if summary_path.is_file():
                s = json.loads(summary_path.read_text())
                result.update(success=bool(s["success"]), reason=s.get("reason", ""),
                              sim_time_s=s.get("sim_time_s"), wall_time_s=s.get("wall_time_s"),
                              moving_distance_m=s.get("moving_distance_m"))
            else:
                result["reason"] = f"no summary (exit {demo.returncode})"
        result["operator_command"] = [ln.strip() for ln in err if "ros2 run" in ln or "/.venv/bin/" in ln][:2]
        if second is not None:
            log = second.log()
            result["restart_log"] = [ln.split("]: ", 1)[-1] for ln in log.splitlines()
                                     if any(k in ln for k in ("restart", "from the graph", "the simulator's"))][:6]
            result["second_alive_at_end"] = second.alive()
    finally:
        if demo.poll() is None:
            demo.send_signal(signal.SIGINT)
            try:
                demo.wait(120)
            except subprocess.TimeoutExpired:
                demo.kill()
        for p in (first, second):
            if p is not None:
                p.stop()
        if probe is not None:
            probe.close()
    result["bench_wall_s"] = round(time.monotonic() - t0, 1)
    return result


def report(results: list[dict[str, Any]]) -> str:
    lines = ["| node | killed while | result | reason |", "|---|---|---|---|"]
    for r in results:
        verdict = 'SUCCESS' if r['success'] else 'FAILED'
        lines.append(f"| {r['node']} | {r['phase']} | {verdict} | {r.get('reason', '')} |")
    ok = sum(1 for r in results if r["success"])
    lines.append(f"\n{ok} of {len(results)} SUCCESS")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="field3")
    p.add_argument("--nodes", nargs="+", choices=list(PACKAGES), default=list(PACKAGES))
    p.add_argument("--phases", nargs="+", choices=PHASES, default=list(PHASES))
    p.add_argument("--runs", nargs="+", metavar="NODE:PHASE",
                   help="these runs instead of --nodes x --phases (e.g. driver:carrying explorer:returning)")
    p.add_argument("--library", help="library file (default: subgoal-demo's, built on first use)")
    p.add_argument("--real-time-factor", type=float, default=4.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--timeout-s", type=float, default=900.0)
    p.add_argument("--json", type=Path, help="write the results here")
    p.add_argument("--keep", type=Path, help="keep each run's directory (logs, summary) under this one")
    p.add_argument("--report", type=Path, nargs="+", help="print the table of these result files and exit")
    ns = p.parse_args(argv)
    if ns.report:
        results = [r for f in ns.report for r in json.loads(f.read_text())]
        print(report(results))
        return 0
    runs = [(n, ph) for n in ns.nodes for ph in ns.phases]
    if ns.runs:
        bad = [r for r in ns.runs if r.count(":") != 1 or r.split(":")[0] not in PACKAGES
               or r.split(":")[1] not in PHASES]
        if bad:
            p.error(f"--runs {bad[0]}: not NODE:PHASE with NODE in {list(PACKAGES)}, PHASE in {list(PHASES)}")
        runs = [(r.split(":")[0], r.split(":")[1]) for r in ns.runs]
    if not ns.library:  # subgoal-demo's library for the scenario (built on first use): the first executive's too
        from subgoal_bringup.library import default_library_path, ensure_library, needs_library
        from subgoal_common.scenario import load_scenario

        scen = load_scenario(ns.scenario)
        if needs_library(scen):
            ns.library = str(ensure_library(default_library_path(ROOT, scen), scen, progress=False))
    results = []
    with tempfile.TemporaryDirectory(prefix="bench_restart_") as tmp:
        work = ns.keep or Path(tmp)
        for node, phase in runs:
            r = run_once(node, phase, ns.scenario, ns.library, ns.real_time_factor, ns.seed, ns.timeout_s, work)
            results.append(r)
            print(f"{node:10s} {phase:9s} {'SUCCESS' if r['success'] else 'FAILED '} {r.get('reason', '')} "
                  f"(wall {r['bench_wall_s']} s) {r.get('restart_log', '')}", flush=True)
            if ns.json:
                ns.json.write_text(json.dumps(results, indent=2) + "\n")
    print(report(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
