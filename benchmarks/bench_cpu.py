"""What the whole graph costs: CPU seconds per simulated second, per process and summed, and the
real-time factor the simulator achieves, for one or more checkouts run back to back.

Each run is `subgoal-demo` (bag on, as `make demo`, unless --no-bag) of a checkout, started with
that checkout's own built workspace (`ros_ws/install/setup.bash`). While it runs, every process
of the run is sampled every --sample-s from /proc (utime + stime); a process is named after its
executable (`sim`, `driver`, `perception`, `explorer`, `executive`, `subgoal-bag` for the
recorder, `subgoal-demo` for the runner). The figures are taken over the simulated part of the
run: from the simulator's first status line (logged 10 s of wall time after it started stepping)
to its last one, so start-up (imports, library load, JIT) and shutdown are not counted. CPU per
simulated second = CPU seconds in that window / simulated seconds in it; the achieved real-time
factor = simulated seconds / wall seconds in it. With several checkouts the runs alternate
(A B A B ...) on the same seeds, so a drifting machine load falls on both alike.

    .venv/bin/python benchmarks/bench_cpu.py --seeds 1,2 --real-time-factor 4 \
        [--checkout '/path/to/old/checkout [subgoal-demo args]' ...] [--scenario field3] [--no-bag] [--json out.json]

Without --checkout it measures this repository; a --checkout value is a path, optionally followed
by more `subgoal-demo` arguments for its runs (e.g. `. --sim-param clock_rate=100`).
Every run claims its own ROS_DOMAIN_ID over loopback only (subgoal-demo does that). Run it
alone on the machine (`flock` a shared lock): the achieved factor depends on what else runs;
the CPU per simulated second much less.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TICKS = os.sysconf("SC_CLK_TCK")
# "[INFO] [1766669123.456789012] [sim]: sim time 41.3 s, real-time factor 3.9, ..."
STATUS = re.compile(r"\[(\d+\.\d+)\] \[sim\]: sim time (\d+(?:\.\d+)?) s, real-time factor")


@dataclass
class Sample:
    """CPU seconds of every process of the run (by pid) at one wall time."""

    wall: float
    cpu: dict[int, float]


@dataclass
class Run:
    """One run's samples and the names of its processes."""

    samples: list[Sample] = field(default_factory=list)
    names: dict[int, str] = field(default_factory=dict)


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(_children(p))
    return out


def _cpu_s(pid: int) -> float | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


def _name(pid: int) -> str:
    """The executable a process runs: the script after the interpreter, or the binary."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return "?"
    args = [a.decode(errors="replace") for a in argv if a]
    if not args:
        return "?"
    exe = Path(args[0]).name
    if exe.startswith("python") and len(args) > 1:
        rest = [a for a in args[1:] if not a.startswith("-")]
        exe = Path(rest[0]).name if rest else exe
    return exe


def demo_command(checkout: Path, args: list[str]) -> list[str]:
    """`subgoal-demo ARGS` of a checkout, with its workspace sourced (its nodes, its code)."""
    setup = checkout / "ros_ws" / "install" / "setup.bash"
    demo = checkout / "ros_ws" / "install" / "subgoal_bringup" / "lib" / "subgoal_bringup" / "subgoal-demo"
    if not demo.is_file():
        raise SystemExit(f"bench_cpu: error: {demo} missing: build that checkout's ros_ws first")
    quoted = " ".join("'" + a.replace("'", "'\\''") + "'" for a in args)
    return ["bash", "-c", f'source "{setup}" >/dev/null && cd "{checkout}" && exec "{demo}" {quoted}']


def watch(cmd: list[str], sample_s: float, timeout_s: float) -> tuple[Run, int]:
    """Run `cmd`, sampling the CPU time of it and all its descendants until it exits."""
    env = dict(os.environ)
    env["PATH"] = f"{ROOT / '.venv' / 'bin'}:{env.get('PATH', '')}"
    env.pop("SUBGOAL_REPO", None)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run = Run()
    start = time.monotonic()
    while proc.poll() is None:
        if time.monotonic() - start > timeout_s:
            proc.kill()
            break
        now = time.time()
        cpu = {}
        for pid in _descendants(proc.pid):
            c = _cpu_s(pid)
            if c is None:
                continue
            cpu[pid] = c
            # read every time: a child sampled between fork and exec still shows its parent's command
            name = _name(pid)
            if name != "?" or pid not in run.names:
                run.names[pid] = name
        run.samples.append(Sample(now, cpu))
        time.sleep(sample_s)
    out, _ = proc.communicate()
    sys.stdout.write("".join("    | " + line + "\n" for line in out.splitlines()[-3:]))
    return run, proc.returncode


def _cpu_at(run: Run, pid: int, wall: float) -> float:
    """A process's CPU seconds at `wall`, linear between samples (0 before it started)."""
    prev: tuple[float, float] | None = None
    for s in run.samples:
        if pid not in s.cpu:
            if prev is not None and s.wall >= wall:
                return prev[1]
            continue
        if s.wall >= wall:
            if prev is None:
                return s.cpu[pid] if s.wall == wall else 0.0
            w0, c0 = prev
            return c0 + (s.cpu[pid] - c0) * (wall - w0) / max(s.wall - w0, 1e-9)
        prev = (s.wall, s.cpu[pid])
    return prev[1] if prev else 0.0


def status_window(sim_log: Path) -> tuple[float, float, float, float]:
    """(wall0, sim0, wall1, sim1): the simulator's first and last status lines."""
    hits = [(float(w), float(s)) for w, s in STATUS.findall(sim_log.read_text(errors="replace"))]
    if len(hits) < 2:
        raise ValueError(f"{sim_log}: fewer than two status lines (run too short?)")
    return hits[0][0], hits[0][1], hits[-1][0], hits[-1][1]


def evaluate(run: Run, out: Path) -> dict[str, Any]:
    """CPU per simulated second per process name and summed, achieved real-time factor."""
    summary = json.loads((out / "summary.json").read_text())
    wall0, sim0, wall1, sim1 = status_window(out / "logs" / "sim.log")
    sim_s, wall_s = sim1 - sim0, wall1 - wall0
    per: dict[str, float] = {}
    for pid, name in run.names.items():
        if name in ("bash",):
            continue
        used = _cpu_at(run, pid, wall1) - _cpu_at(run, pid, wall0)
        if used > 0.0:
            per[name] = per.get(name, 0.0) + used
    return {
        "success": bool(summary.get("success")), "reason": summary.get("reason", ""),
        "moving_distance_m": summary.get("moving_distance_m"), "sim_time_s": summary.get("sim_time_s"),
        "window_sim_s": round(sim_s, 1), "window_wall_s": round(wall_s, 1),
        "rtf": round(sim_s / wall_s, 2),
        "cpu_per_sim_s": round(sum(per.values()) / sim_s, 3),
        "per_process": {k: round(v / sim_s, 3) for k, v in sorted(per.items(), key=lambda kv: -kv[1])},
        "cores": round(sum(per.values()) / wall_s, 2),
    }


def _loadavg() -> str:
    return Path("/proc/loadavg").read_text().split(" ")[0]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkout", action="append", default=[],
                   help="'PATH [demo args]': a checkout (built ros_ws) to measure, and more subgoal-demo "
                        "arguments for its runs; repeatable; default this repository")
    p.add_argument("--scenario", default="field3", help="built-in name or YAML path (default field3)")
    p.add_argument("--seeds", default="1", help="comma-separated seeds (default 1)")
    p.add_argument("--real-time-factor", type=float, default=4.0, help="the simulator's limit (default 4)")
    p.add_argument("--library", help="library file for every run (default: each checkout's, built on first use)")
    p.add_argument("--no-bag", action="store_true", help="no recorder (bench_graph.py's runs)")
    p.add_argument("--timeout-s", type=float, default=600.0, help="wall seconds per run (default 600)")
    p.add_argument("--sample-s", type=float, default=0.25, help="seconds between /proc samples (default 0.25)")
    p.add_argument("--json", type=Path, help="write every run's figures here")
    a = p.parse_args(argv)
    try:
        seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
    except ValueError:
        p.error(f"--seeds {a.seeds!r}: not a comma-separated list of integers")
    if not seeds:
        p.error("--seeds: no seed given")
    variants: list[tuple[str, Path, list[str]]] = []
    for value in a.checkout or [str(ROOT)]:
        words = shlex.split(value)
        if not words:
            p.error("--checkout '': no path")
        path = Path(words[0]).resolve()
        if not (path / "ros_ws" / "install" / "setup.bash").is_file():
            print(f"bench_cpu: error: --checkout {value!r}: no {path}/ros_ws/install/setup.bash (build it first)",
                  file=sys.stderr)
            return 2
        variants.append((" ".join([str(path), *words[1:]]), path, words[1:]))
    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="bench_cpu_") as tmp:
        for seed in seeds:
            for k, (label, checkout, extra) in enumerate(variants):
                out = Path(tmp) / f"s{seed}_c{k}"
                args = ["--scenario", a.scenario, "--seed", str(seed), "--real-time-factor", str(a.real_time_factor),
                        "--out", str(out), "--no-progress", "--timeout-s", str(a.timeout_s)]
                args += ["--no-bag"] if a.no_bag else []
                args += ["--library", a.library] if a.library else []
                args += extra
                load = _loadavg()
                print(f"{datetime.now().strftime('%H:%M:%S')} seed {seed}, {label} (load {load})", flush=True)
                run, code = watch(demo_command(checkout, args), a.sample_s, a.timeout_s + 120)
                try:
                    r = evaluate(run, out)
                except (OSError, ValueError) as exc:
                    r = {"success": False, "reason": f"exit {code}: {exc}"}
                r.update(seed=seed, checkout=label, load_before=float(load), load_after=float(_loadavg()))
                results.append(r)
                if "rtf" in r:
                    procs = ", ".join(f"{n} {v:.3f}" for n, v in r["per_process"].items())
                    print(f"  {'SUCCESS' if r['success'] else 'FAILED'} {r['moving_distance_m']} m; "
                          f"achieved {r['rtf']}x over {r['window_sim_s']} sim s; "
                          f"CPU {r['cpu_per_sim_s']:.3f} s per sim s ({r['cores']} cores): {procs}", flush=True)
                else:
                    print(f"  FAILED: {r['reason']}", flush=True)
    print("\ncheckout: median CPU s per sim s (sum), median achieved real-time factor, successes")
    for label, _path, _extra in variants:
        rs = [r for r in results if r["checkout"] == label and "rtf" in r]
        if not rs:
            print(f"  {label}: no measured run")
            continue
        names = sorted({n for r in rs for n in r["per_process"]},
                       key=lambda n: -statistics.median(r["per_process"].get(n, 0.0) for r in rs))
        per = ", ".join(f"{n} {statistics.median(r['per_process'].get(n, 0.0) for r in rs):.3f}" for n in names)
        print(f"  {label}: {statistics.median(r['cpu_per_sim_s'] for r in rs):.3f} CPU s/sim s, "
              f"{statistics.median(r['rtf'] for r in rs):.2f}x, "
              f"{sum(r['success'] for r in rs)}/{len(rs)} succeeded; per process: {per}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"scenario": a.scenario, "real_time_factor": a.real_time_factor,
                                      "runs": results}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
