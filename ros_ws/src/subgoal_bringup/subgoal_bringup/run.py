"""`subgoal-demo`: the paper's experiment on the whole node graph, each node its own process.

    subgoal-demo [--scenario field3|NAME|PATH] [--out runs/<UTC timestamp>] [--library FILE]
                 [--timeout-s 300] [--real-time-factor R] [--seed S] [--no-bag] [--params-file FILE]
                 [--foxglove [PORT]] [--foxglove-host 127.0.0.1] [--external NODE ...]
                 [--sim-param NAME=VALUE ...] [--no-progress]

Claims a free ROS_DOMAIN_ID (loopback-only DDS), builds the scenario's subgoal library on first
use, starts the recorder (`subgoal-bag record --all --use-sim-time --compress-images png -o <out>/bag`), `sim`,
`driver`, `perception`, `explorer` and `executive`, and watches the run from its own node. The
run ends when the explorer is `done` (field covered, back at the start) and the executive is
`done` (or idle with every object at its goal), when the executive gives up (state `failed`: the
mission cannot progress, its reason ends the run's summary), when a node dies, at `--timeout-s` (wall seconds) or
on Ctrl-C / SIGTERM. Then the nodes get SIGINT (after a grace period SIGABRT, so that a hung node
writes its threads' stacks to its log, then SIGKILL): the simulator first
(the clock and the sensor streams stop, so nothing moves), then the recorder, which takes what
it has fallen behind on while every other publisher is still there, then the rest. `<out>/`
receives `summary.json`, `trajectory.png`, the bag, `logs/<node>.log` and `state/<node>.json`
(what a node started again needs, docs/restart.md).

Every node's parameters come from `graph.node_parameters` over `--params-file` (default the shipped
`subgoal_bringup/config/params.yaml`, which the launch file reads too); `--scenario`, `--seed`,
`--real-time-factor` and `--library` override its `graph:` values. `--foxglove [PORT]` also starts
`subgoal-foxglove` (the run live in the Foxglove app, ws://127.0.0.1:PORT, default 8765; listening
elsewhere only with `--foxglove-host`). Where tf2_msgs imports, `tf_broadcaster` publishes /tf live.

Exit code 0 only when the rearrangement succeeded (ground truth: every object within 5 cm and
5 deg of its goal, the robot back within 0.15 m of its start); 1 when it did not (one line says
why), 2 for bad input, 130 when interrupted (the summary is still written, marked interrupted).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType
from typing import Any

from subgoal_common.cliargs import OneLineParser
from subgoal_common.cliargs import host as host_arg
from subgoal_common.cliargs import seed as seed_arg
from subgoal_common.scenario import Scenario, ScenarioError, load_scenario
from subgoal_evaluation.summary import executive_finished
from subgoal_planner.core.library import LibraryError

from .graph import NODE_NAMES as GRAPH_NODES
from .graph import NODES, GraphParams, ParamsFileError, load_params_file, node_parameters, operator_commands
from .processes import ManagedProcess, NodeSpec, SetupError, repo_root, ros_domain_module, sourced_env, stop_processes

PROG = "subgoal-demo"
NODE_NAMES = (*GRAPH_NODES, "tf", "foxglove")
FOXGLOVE_PORT = 8765
DEMO_STATE_FILES = ("driver", "perception", "explorer")  # the nodes subgoal-demo gives a state_file
FINISH_HOLD_S = 2.0  # wall s the end condition must hold (the last messages arrive meanwhile)
STOP_GRACE_S = 15.0  # wall s a node gets after SIGINT before SIGABRT (stack dump) and SIGKILL
RECORDER_DRAIN_S = 60.0  # wall s the recorder may take to catch up after SIGINT (`subgoal-bag record --drain-s`)
RECORDER_GRACE_S = 120.0  # the recorder catches up, writes its cache and metadata.yaml
RECORDER_READY_S = 30.0
RECORDER_NODE = "subgoal_bag_recorder"
SIM_TOPICS = ("/sim/robot_pose", "/clock", "/sim/objects")  # in the bag before anything moves the robot
STATUS_PERIOD_S = 0.5  # progress line on a terminal
LOG_PERIOD_S = 15.0  # progress line when stderr is not a terminal


class UsageError(Exception):
    """Bad input: one line, exit code 2."""


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be > 0: {text}")
    return value


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be >= 0: {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=PROG, description="Run the whole node graph on one scenario and evaluate it.")
    p.add_argument("--scenario", help="built-in scenario name or YAML path (default: the params file's, field3)")
    p.add_argument("--out", type=Path, help="output directory (default runs/<UTC timestamp> in the repository)")
    p.add_argument("--library", type=Path,
                   help="subgoal library file (default libraries/<scenario>-<hash>-s<schema>.npz, built on first use)")
    p.add_argument("--timeout-s", type=_positive, default=300.0, help="wall seconds before giving up (default 300)")
    p.add_argument("--real-time-factor", type=_non_negative,
                   help="sim speed / wall speed for the simulator; 0 = as fast as possible (default: the params "
                        "file's, 0)")
    p.add_argument("--seed", type=seed_arg,
                   help="seed of the simulator (odometry drift, sensor noise) and the executive (random actions "
                        "between intermediate goals); default: the params file's, 1")
    p.add_argument("--params-file", type=Path,
                   help="the graph's parameters (default subgoal_bringup/config/params.yaml, as the launch file)")
    p.add_argument("--foxglove", nargs="?", type=int, const=FOXGLOVE_PORT, default=None, metavar="PORT",
                   help=f"serve the run to the Foxglove app over WebSocket (subgoal-foxglove), port default "
                        f"{FOXGLOVE_PORT}")
    p.add_argument("--foxglove-host", type=host_arg, default="127.0.0.1",
                   help="address the Foxglove bridge listens on (default 127.0.0.1: this machine only)")
    p.add_argument("--no-bag", action="store_true", help="do not record a bag")
    p.add_argument("--external", nargs="+", default=[], choices=NODE_NAMES, metavar="NODE",
                   help="do not start these nodes: you start them yourself on the printed ROS_DOMAIN_ID "
                        "(e.g. under a debugger)")
    p.add_argument("--sim-param", action="append", default=[], type=_sim_param, metavar="NAME=VALUE",
                   help="a parameter of the simulator (e.g. laser_noise=0.02), repeatable; checked by the "
                        "simulator's own validation before anything starts")
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    return p


def _sim_param(text: str) -> tuple[str, Any]:
    """NAME=VALUE of one simulator parameter: VALUE an integer, a number, true/false or else a string."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"not NAME=VALUE: {text!r}")
    v = value.strip()
    if v.lower() in ("true", "false"):
        return name.strip(), v.lower() == "true"
    for kind in (int, float):
        try:
            return name.strip(), kind(v)
        except ValueError:
            pass
    return name.strip(), v


def check_sim_params(params: Mapping[str, Any]) -> None:
    """UsageError naming the first simulator parameter that is unknown, of the wrong type or invalid
    (the simulator's own `SimConfig.validate`), so a typo fails before any process starts."""
    from dataclasses import replace

    from omni_robot_sim.config import SimConfig

    base = SimConfig()
    for name, value in params.items():
        if name in ("scenario", "seed", "real_time_factor"):
            raise UsageError(f"--sim-param {name}: set by --{name.replace('_', '-')}, not here")
        if not hasattr(base, name):
            raise UsageError(f"--sim-param {name}={value!r}: the simulator has no parameter {name}")
        want = type(getattr(base, name))
        got = _sim_values({name: value})[name]
        if type(got) is not want:
            raise UsageError(f"--sim-param {name}={value!r}: must be a {want.__name__}")
    problems = replace(base, **_sim_values(params)).validate()
    if problems:
        raise UsageError(f"--sim-param: {problems[0]}")


@dataclass
class RunOptions:
    """Everything `run_demo` needs, resolved and validated."""

    scenario: Scenario
    scenario_param: str  # what the nodes get as their `scenario` parameter
    out: Path
    library: Path | None
    timeout_s: float
    real_time_factor: float
    seed: int
    bag: bool
    external: tuple[str, ...] = ()
    progress: bool = True
    sim_params: Mapping[str, Any] = field(default_factory=dict)  # extra simulator parameters (--sim-param)
    root: Path = field(default_factory=Path.cwd)
    params: GraphParams = field(default_factory=lambda: GraphParams({}, {}, "defaults"))
    foxglove_port: int | None = None
    foxglove_host: str = "127.0.0.1"
    live_tf: bool = False  # start tf_broadcaster (where tf2_msgs imports)


def node_specs(opts: RunOptions) -> list[NodeSpec]:
    """The graph's processes in start order (recorder first, the executive last)."""
    scen = opts.scenario
    specs: list[NodeSpec] = []
    if opts.bag:
        specs.append(NodeSpec("recorder", "subgoal_bag", "subgoal-bag", {},
                              ("record", "--all", "--use-sim-time", "--drain-s", f"{RECORDER_DRAIN_S:g}",
                               # camera frames as PNG (lossless): a field3 bag of ~2 GB is ~0.2 GB
                               "--compress-images", "png", "-o", str(opts.out / "bag"))))
    if opts.foxglove_port is not None and "foxglove" not in opts.external:
        specs.append(NodeSpec("foxglove", "subgoal_bringup", "subgoal-foxglove", {},
                              ("--port", str(opts.foxglove_port), "--host", opts.foxglove_host, "--use-sim-time")))
    # the simulator is the clock source: use_sim_time stays false there (graph.SHARED_PARAMS)
    params = node_parameters(opts.params, opts.scenario_param, float(scen.robot_radius),
                             str(opts.library) if opts.library is not None else "", opts.seed,
                             float(opts.real_time_factor))
    # subgoal-demo's own additions: --sim-param values, and per node a state file, so a node killed and
    # started again (same parameters) goes on from its state (docs/restart.md)
    params["sim"] = {**_sim_values(opts.sim_params), **params["sim"]}
    for name in DEMO_STATE_FILES:
        params[name]["state_file"] = state_file(opts.out, name)
    nodes = [NodeSpec(n.name, n.pkg, n.exe, params[n.name]) for n in NODES]
    if opts.live_tf:
        nodes.insert(1, NodeSpec("tf", "subgoal_bringup", "tf_broadcaster", {"use_sim_time": True}))
    specs += [n for n in nodes if n.name not in opts.external]
    return specs


def state_file(out: Path, node: str) -> str:
    """Where a node of the run at `out` keeps what it needs after a restart (`<out>/state/<node>.json`)."""
    return str(out / "state" / f"{node}.json")


def _sim_values(params: Mapping[str, Any]) -> dict[str, Any]:
    """--sim-param values as the simulator declares them (an integer given for a float parameter is a float)."""
    from omni_robot_sim.config import SimConfig

    base = SimConfig()
    return {k: float(v) if isinstance(getattr(base, k, None), float) and type(v) is int else v
            for k, v in params.items()}


def run_info(opts: RunOptions, domain: int) -> dict[str, Any]:
    """What `/demo/run` says about this run (the bag keeps it: analysis knows the scenario)."""
    return {
        "scenario_name": opts.scenario.name,
        "scenario_param": opts.scenario_param,
        "scenario_hash": opts.scenario.content_hash(),
        "scenario": opts.scenario.to_dict(),
        "library": str(opts.library) if opts.library else None,
        "seed": opts.seed,
        "real_time_factor": opts.real_time_factor,
        "timeout_s": opts.timeout_s,
        "domain_id": domain,
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "external": list(opts.external),
        "params_file": opts.params.source,
        "foxglove": f"ws://{opts.foxglove_host}:{opts.foxglove_port}" if opts.foxglove_port is not None else None,
        "sim_params": dict(opts.sim_params),
    }


class _Signals:
    """SIGINT/SIGTERM: the first asks for a clean stop, the second hurries it."""

    def __init__(self) -> None:
        self.received: str | None = None
        self.hurry = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.received is None:
            self.received = signal.Signals(signum).name
            print(f"\n[{PROG}] {self.received}: stopping every node (again to hurry)", file=sys.stderr, flush=True)
        else:
            self.hurry = True

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _status_line(watcher: Any, wall: float) -> str:
    sim = watcher.sim_time()
    xp = watcher.latest("exploration") or {}
    ex = watcher.latest("executive") or {}
    cov = xp.get("coverage")
    task = ex.get("task") if isinstance(ex.get("task"), Mapping) else None
    listed = ex.get("recognized")
    objs: list[Any] = listed if isinstance(listed, list) else watcher.recognized_ids()
    parts = [
        f"wall {wall:5.0f} s",
        f"sim {sim:6.1f} s" if sim is not None else "sim -",
        f"coverage {100 * cov:3.0f} %" if isinstance(cov, int | float) else "coverage -",
        f"objects {','.join(map(str, objs)) or '-'}",
        f"explorer {xp.get('state', '-')}",
        f"executive {ex.get('state', '-')}" + (f" ({task.get('id')}->{task.get('purpose')})" if task else ""),
    ]
    return " | ".join(parts)


def _brief(watcher: Any) -> str:
    xp = watcher.latest("exploration") or {}
    ex = watcher.latest("executive") or {}
    sim = watcher.sim_time()
    return (f"sim {sim:.1f} s, " if sim is not None else "") + \
        f"explorer {xp.get('state', 'silent')}, executive {ex.get('state', 'silent')}"


def finished(exploration: Mapping[str, Any] | None, executive: Mapping[str, Any] | None) -> bool:
    """The run is over: the explorer is `done` (field covered, back at the start) and the executive
    has nothing left to do (`summary.executive_finished`)."""
    if exploration is None or exploration.get("state") != "done":
        return False
    return executive_finished(executive)


def gave_up(executive: Mapping[str, Any] | None) -> str | None:
    """The executive's named reason when it says the mission cannot progress (state `failed`)."""
    if executive is None or executive.get("state") != "failed":
        return None
    return str(executive.get("reason") or "no reason given")


def _wait_recorder(rec: ManagedProcess, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if not rec.alive():
            raise SetupError(f"the recorder exited with code {rec.returncode()}: {rec.tail(1)}")
        if "recording to" in rec.tail(20):
            return
        time.sleep(0.1)


def _wait_recorded(watcher: Any, rec: ManagedProcess, topics: Sequence[str], timeout_s: float) -> bool:
    """Wait until the recorder subscribes to `topics` (it finds new topics by re-scanning the graph),
    so nothing published on them later is missing from the bag. False after `timeout_s`."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and rec.alive():
        if all(RECORDER_NODE in watcher.subscribers(t) for t in topics):
            return True
        time.sleep(0.1)
    return False


def run_demo(opts: RunOptions) -> int:
    """Start, watch, stop and evaluate one run (see the module docstring). Returns the exit code."""
    from subgoal_evaluation.plotting import plot_trajectory
    from subgoal_evaluation.summary import build_summary

    from .watch import Watcher

    rd = ros_domain_module(opts.root)
    install = opts.root / "ros_ws" / "install"
    specs = node_specs(opts)
    for s in specs:
        s.command(install)  # every executable is built, before anything starts
    try:
        domain, lock = rd.claim_domain()
    except RuntimeError as exc:  # NoFreeDomainError
        raise SetupError(str(exc)) from None
    try:
        env = rd.loopback_env(domain, sourced_env(install))
        env.update(PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0", PYTHONFAULTHANDLER="1")
        # this process talks DDS too: the same loopback-only settings before rclpy starts
        for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE",
                    "FASTDDS_DEFAULT_PROFILES_FILE"):
            os.environ[key] = env[key]
        os.environ.pop("ROS_STATIC_PEERS", None)
        opts.out.mkdir(parents=True, exist_ok=True)
        info = run_info(opts, domain)
        (opts.out / "run.json").write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
        print(f"[{PROG}] ROS_DOMAIN_ID={domain} (loopback only), scenario {opts.scenario.name}, output {opts.out}",
              file=sys.stderr, flush=True)
        if opts.foxglove_port is not None:
            print(f"[{PROG}] Foxglove: open a Foxglove WebSocket connection to ws://{opts.foxglove_host}:"
                  f"{opts.foxglove_port} (layout: subgoal_bringup/config/foxglove_layout.json)", file=sys.stderr,
                  flush=True)
        for name in opts.external:  # the exact command an operator types (docs/restart.md)
            sim = {"scenario": opts.scenario_param, "seed": opts.seed, "real_time_factor": opts.real_time_factor}
            lines = operator_commands(name, domain, opts.root, sim)
            print(f"[{PROG}] not starting {name}: start it yourself (the same after a kill) with\n    {lines[0]}\n"
                  f"  or, with this repository's venv,\n    {lines[1]}", file=sys.stderr, flush=True)
        return _supervise(opts, specs, install, env, domain, info, Watcher, build_summary, plot_trajectory)
    finally:
        lock.close()


def _supervise(opts: RunOptions, specs: Sequence[NodeSpec], install: Path, env: Mapping[str, str], domain: int,
               info: Mapping[str, Any], watcher_cls: Any, build_summary: Any, plot_trajectory: Any) -> int:
    logs = opts.out / "logs"
    procs: list[ManagedProcess] = []
    recorder: ManagedProcess | None = None
    stopped_by = "finished"
    interrupted = False
    tty = sys.stderr.isatty() and opts.progress
    with _Signals() as sigs:
        watcher = watcher_cls(domain, info)
        t0 = time.monotonic()
        try:
            for spec in specs:
                if sigs.received:
                    break
                proc = ManagedProcess.start(spec, install, env, logs)
                if spec.name == "recorder":
                    recorder = proc
                    _wait_recorder(proc, RECORDER_READY_S)
                    continue
                procs.append(proc)
                if spec.name == "sim" and recorder is not None and not _wait_recorded(
                        watcher, recorder, SIM_TOPICS, RECORDER_READY_S):
                    print(f"[{PROG}] warning: the recorder did not subscribe to {', '.join(SIM_TOPICS)} in "
                          f"{RECORDER_READY_S:g} s; the bag may miss the start", file=sys.stderr, flush=True)
            hold_since: float | None = None
            last_status = 0.0
            while True:
                now = time.monotonic()
                if sigs.received:
                    stopped_by, interrupted = f"interrupted by {sigs.received}", True
                    break
                dead = [p for p in ([recorder] if recorder else []) + procs if not p.alive()]
                if dead:
                    p = dead[0]
                    last = p.tail(1).strip()
                    stopped_by = f"{p.name} exited with code {p.returncode()} ({last[:160]}; see {p.log_path})"
                    break
                why = gave_up(watcher.latest("executive"))
                if why is not None:
                    stopped_by = f"the executive gave up: {why}"
                    break
                if finished(watcher.latest("exploration"), watcher.latest("executive")):
                    hold_since = hold_since if hold_since is not None else now
                    if now - hold_since >= FINISH_HOLD_S:
                        stopped_by = "finished"
                        break
                else:
                    hold_since = None
                if now - t0 > opts.timeout_s:
                    stopped_by = f"timeout after {opts.timeout_s:g} s wall ({_brief(watcher)})"
                    break
                if opts.progress and now - last_status >= (STATUS_PERIOD_S if tty else LOG_PERIOD_S):
                    last_status = now
                    line = _status_line(watcher, now - t0)
                    print(("\r" + line[:150].ljust(150)) if tty else f"[{PROG}] {line}", end="" if tty else "\n",
                          file=sys.stderr, flush=True)
                time.sleep(0.1)
        except SetupError as exc:
            stopped_by = f"could not start the graph: {exc}"
        finally:
            if tty:
                print(file=sys.stderr)
            grace = 3.0 if sigs.hurry else STOP_GRACE_S
            ended = stop_processes([p for p in procs if p.name == "sim"], grace)
            if recorder is not None:
                # the recorder may run many seconds behind (images); what it has not taken yet from
                # DDS still arrives while the publishers live (a run's last /exploration/state was
                # missing from its bag when the recorder was stopped after them)
                ended.update(stop_processes([recorder], 10.0 if sigs.hurry else RECORDER_GRACE_S))
            ended.update(stop_processes([p for p in reversed(procs) if p.name != "sim"], grace))
            records = watcher.snapshot()
            bad = watcher.bad_messages()
            watcher.close()
            wall = time.monotonic() - t0
    summary = build_summary(records, opts.scenario, wall_time_s=wall, interrupted=interrupted, stopped_by=stopped_by)
    summary["processes"] = ended
    summary["domain_id"] = domain
    summary["bag"] = str(opts.out / "bag") if recorder is not None else None
    summary["library"] = str(opts.library) if opts.library else None
    if bad:
        summary["unusable_messages"] = bad
    (opts.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    try:
        plot_trajectory(opts.scenario, records, summary, opts.out / "trajectory.png")
    except Exception as exc:  # the summary is written; a failed picture must not hide it
        print(f"[{PROG}] warning: trajectory.png not written: {type(exc).__name__}: {exc}", file=sys.stderr)
    verdict = "SUCCESS" if summary["success"] else ("INTERRUPTED" if interrupted else "FAILED")
    print(f"{PROG}: {verdict}: {summary['reason']} (moving distance {summary['moving_distance_m']} m, "
          f"sim {summary['sim_time_s']} s, wall {summary['wall_time_s']} s) -> {opts.out}", flush=True)
    if interrupted:
        return 130
    return 0 if summary["success"] else 1


def resolve_options(ns: argparse.Namespace) -> RunOptions:
    """Validate the command line (UsageError, one line) and build the library if it is missing."""
    from .library import default_library_path, ensure_library, needs_library
    from .tf_broadcaster import tf2_available

    try:
        root = repo_root()
    except SetupError as exc:
        raise UsageError(str(exc)) from None
    try:
        params = load_params_file(ns.params_file)
    except ParamsFileError as exc:
        raise UsageError(f"--params-file: {exc}") from None
    scenario_arg = ns.scenario if ns.scenario is not None else str(params.shared["scenario"])
    seed = ns.seed if ns.seed is not None else int(params.shared["seed"])
    rtf = ns.real_time_factor if ns.real_time_factor is not None else float(params.shared["real_time_factor"])
    if ns.library is None and params.shared["library"]:
        ns.library = Path(str(params.shared["library"]))
    if ns.foxglove is not None and not 0 <= ns.foxglove <= 65535:
        raise UsageError(f"--foxglove {ns.foxglove}: not a TCP port")
    try:
        scen = load_scenario(scenario_arg)
    except ScenarioError as exc:
        raise UsageError(f"--scenario: {exc}") from None
    builtin = scen.source.startswith("builtin:")
    scenario_param = scenario_arg if builtin else str(Path(scenario_arg).resolve())
    out = ns.out or root / "runs" / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UsageError(f"--out {out}: exists and is not an empty directory")
    sim_params = dict(ns.sim_param)
    check_sim_params(sim_params)  # before the library: a typo fails at once
    library: Path | None = None
    starts_executive = "executive" not in ns.external  # the library is only the executive's
    if ns.library is not None:
        library = ns.library.resolve()
        if not library.is_file():
            raise UsageError(f"--library {ns.library}: no such file")
    elif needs_library(scen) and starts_executive:
        library = default_library_path(root, scen)
    if library is not None and starts_executive:
        try:
            ensure_library(library, scen, progress=not ns.no_progress)
        except LibraryError as exc:
            raise UsageError(f"--library: {exc}") from None
    return RunOptions(scenario=scen, scenario_param=scenario_param, out=out.resolve(), library=library,
                      timeout_s=ns.timeout_s, real_time_factor=rtf, seed=seed, bag=not ns.no_bag,
                      external=tuple(ns.external), progress=not ns.no_progress, root=root, params=params,
                      foxglove_port=ns.foxglove, foxglove_host=ns.foxglove_host, live_tf=tf2_available(),
                      sim_params=sim_params)


def main(args: Sequence[str] | None = None) -> int:
    """Run `subgoal-demo`; returns the exit code."""
    argv = list(sys.argv[1:] if args is None else args)
    try:
        ns = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    try:
        opts = resolve_options(ns)
        return run_demo(opts)
    except (UsageError, SetupError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr, flush=True)
        return 130


if __name__ == "__main__":
    sys.exit(main())
