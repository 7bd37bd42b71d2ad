"""The whole node graph under more sensor noise and odometry drift: `subgoal-demo` on one scenario
with the simulator's noise parameters at several multiples of their defaults, several seeds each.

Scaled together (k x the `SimConfig` default): the laser's range noise (`laser_noise`), the
odometry's scale errors (`odom_linear_scale_error`, `odom_angular_scale_error`) and its random
walks (`odom_heading_noise`, `odom_position_noise`). Each run is the real graph, no bag, each
node its own process; the simulator's seed is the run's seed (which noise is drawn, and the
sign of the scale errors). Per run: success (every object within 5 cm and 5 deg of its goal,
robot back at its start), the objects' final position and angle errors against the ground truth
(mean and worst over the objects), the moving distance; per scale the success rate and means.

    .venv/bin/python benchmarks/bench_noise.py [--scenario field3] [--scales 1 2 4] [--seeds 5]
        [--first-seed 1] [--real-time-factor 4] [--timeout-s 600] [--lock /tmp/heavy.lock]
        [--json runs/bench_noise.json] [--png docs/img/bench_noise.png] [--library FILE]

`--from-json FILE` makes the table and the figure from the runs a (possibly interrupted) benchmark
wrote, without running anything. With `--lock FILE` every run holds an exclusive flock on FILE
while it runs (other heavy jobs of the machine run between two runs, never beside one). Prints a
Markdown table (the results doc's "Noise" section).
"""
from __future__ import annotations

import argparse
import contextlib
import fcntl
import json
import math
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / ".venv" / "bin" / "subgoal-demo"
for _pkg in ("subgoal_common", "omni_robot_sim"):  # the simulator's defaults, read from its sources
    sys.path.insert(0, str(ROOT / "ros_ws" / "src" / _pkg))
# the simulator's noise and drift parameters scaled together (names of omni_robot_sim.config.SimConfig)
NOISE_PARAMS = ("laser_noise", "odom_linear_scale_error", "odom_angular_scale_error", "odom_heading_noise",
                "odom_position_noise")


@dataclass(frozen=True)
class RunResult:
    """One run's numbers (None where the run gave none, e.g. no summary)."""

    scale: float
    seed: int
    success: bool
    position_error_mean_m: float | None
    position_error_max_m: float | None
    angle_error_mean_deg: float | None
    angle_error_max_deg: float | None
    moving_distance_m: float | None
    wall_time_s: float | None
    sim_time_s: float | None
    reason: str


def noise_params(scale: float) -> dict[str, float]:
    """The noise parameters at `scale` x their defaults."""
    from omni_robot_sim.config import SimConfig

    base = SimConfig()
    return {name: float(getattr(base, name)) * scale for name in NOISE_PARAMS}


@contextlib.contextmanager
def held(lock: Path | None) -> Iterator[None]:
    """An exclusive flock on `lock` for the block (nothing when None)."""
    if lock is None:
        yield
        return
    with lock.open("a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def run_once(scenario: str, scale: float, seed: int, out: Path, library: str | None, timeout_s: float,
             real_time_factor: float) -> RunResult:
    """One `subgoal-demo` run at `scale` x the default noise."""
    cmd = [str(DEMO), "--scenario", scenario, "--out", str(out), "--seed", str(seed), "--no-bag", "--no-progress",
           "--timeout-s", str(timeout_s), "--real-time-factor", str(real_time_factor)]
    for name, value in noise_params(scale).items():
        cmd += ["--sim-param", f"{name}={value!r}"]
    if library:
        cmd += ["--library", library]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s + 300, check=False)
    path = out / "summary.json"
    if not path.is_file():
        return RunResult(scale, seed, False, None, None, None, None, None, None, None,
                         f"no summary (exit {proc.returncode}): " + proc.stderr.strip()[-300:])
    s = json.loads(path.read_text())
    objs = list(s.get("objects", {}).values())
    pos = [o["position_error_m"] for o in objs if o.get("position_error_m") is not None]
    ang = [o["angle_error_deg"] for o in objs if o.get("angle_error_deg") is not None]
    complete = len(pos) == len(objs) and len(objs) > 0  # an object never seen has no final pose
    return RunResult(
        scale, seed, bool(s["success"]),
        sum(pos) / len(pos) if complete else None, max(pos) if complete else None,
        sum(ang) / len(ang) if complete else None, max(ang) if complete else None,
        s.get("moving_distance_m"), s.get("wall_time_s"), s.get("sim_time_s"), str(s.get("reason", "")))


def _mean(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


def _fmt(v: float | None, digits: int, factor: float = 1.0) -> str:
    return "-" if v is None else f"{v * factor:.{digits}f}"


def table(results: Sequence[RunResult]) -> str:
    """Markdown table: one row per scale (success rate; means over its runs, worst in brackets)."""
    rows = ["| noise and drift | success | final position error, mm: mean (worst) | final angle error, deg: "
            "mean (worst) | moving distance, m: mean (min-max) | wall, s: mean |",
            "|---|---|---|---|---|---|"]
    for scale in sorted({r.scale for r in results}):
        rs = [r for r in results if r.scale == scale]
        ok = sum(r.success for r in rs)
        worst_p = max((r.position_error_max_m for r in rs if r.position_error_max_m is not None), default=None)
        worst_a = max((r.angle_error_max_deg for r in rs if r.angle_error_max_deg is not None), default=None)
        dist = [r.moving_distance_m for r in rs if r.moving_distance_m is not None]
        rows.append(
            f"| {scale:g}x | {ok}/{len(rs)} | {_fmt(_mean([r.position_error_mean_m for r in rs]), 1, 1000)} "
            f"({_fmt(worst_p, 1, 1000)}) | {_fmt(_mean([r.angle_error_mean_deg for r in rs]), 2)} "
            f"({_fmt(worst_a, 2)}) | {_fmt(_mean(dist), 1)} "
            f"({_fmt(min(dist, default=None), 1)}-{_fmt(max(dist, default=None), 1)}) "
            f"| {_fmt(_mean([r.wall_time_s for r in rs]), 0)} |")
    return "\n".join(rows)


def plot(results: Sequence[RunResult], path: Path, scenario: str) -> None:
    """Success rate, final errors and moving distance against the noise scale (one dot per run)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scales = sorted({r.scale for r in results})
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
    rate = [sum(r.success for r in results if r.scale == s) / max(1, sum(r.scale == s for r in results))
            for s in scales]
    axes[0].bar([f"{s:g}x" for s in scales], [100 * v for v in rate], color="tab:green")
    axes[0].set_ylim(0, 105)
    axes[0].set_ylabel("success, %")
    panels = [(axes[1], "position_error_max_m", 1000.0, "worst final position error, mm"),
              (axes[2], "angle_error_max_deg", 1.0, "worst final angle error, deg"),
              (axes[3], "moving_distance_m", 1.0, "moving distance, m")]
    for ax, name, factor, label in panels:
        for k, s in enumerate(scales):
            for r in results:
                v = getattr(r, name)
                if r.scale == s and v is not None:
                    ax.plot(k, v * factor, "o", color="tab:blue" if r.success else "tab:red", alpha=0.8)
        ax.set_xticks(range(len(scales)), [f"{s:g}x" for s in scales])
        ax.set_xlim(-0.5, len(scales) - 0.5)
        ax.set_ylabel(label)
    axes[1].axhline(50.0, color="grey", ls="--", lw=0.8)  # the success bound: 5 cm, 5 deg
    axes[2].axhline(5.0, color="grey", ls="--", lw=0.8)
    for ax in axes:
        ax.set_xlabel("noise and drift (x default)")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{scenario}: whole graph under sensor noise and odometry drift (blue: success, red: failed)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--scenario", default="field3", help="built-in name or YAML path (default field3)")
    p.add_argument("--scales", type=float, nargs="+", default=[1.0, 2.0, 4.0],
                   help="multiples of the default noise and drift (default 1 2 4)")
    p.add_argument("--seeds", type=int, default=5, help="runs per scale (default 5)")
    p.add_argument("--first-seed", type=int, default=1, help="seed of the first run of each scale (default 1)")
    p.add_argument("--library", help="library file (default: subgoal-demo's, built on first use)")
    p.add_argument("--timeout-s", type=float, default=600.0, help="wall seconds per run (default 600)")
    p.add_argument("--real-time-factor", type=float, default=4.0, help="simulator at most R x real time (default 4)")
    p.add_argument("--lock", type=Path, help="hold an exclusive flock on this file during each run")
    p.add_argument("--json", type=Path, help="write the runs here")
    p.add_argument("--png", type=Path, help="write the figure here")
    p.add_argument("--out", type=Path, help="keep every run's directory (summary, logs) under this one (default: "
                   "a temporary directory, removed)")
    p.add_argument("--from-json", type=Path, help="no runs: the table and figure of the runs in this --json file")
    a = p.parse_args(argv)
    if a.from_json is not None:
        try:
            doc = json.loads(a.from_json.read_text())
            done = [RunResult(**r) for r in doc["runs"]]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"bench_noise: error: --from-json {a.from_json}: {exc}", file=sys.stderr)
            return 2
        print(table(done))
        if a.png:
            plot(done, a.png, str(doc.get("scenario", a.scenario)))
            print(f"figure: {a.png}")
        return 0
    if a.seeds < 1:
        p.error(f"--seeds {a.seeds}: must be >= 1")
    if any(not (s >= 0 and math.isfinite(s)) for s in a.scales):
        p.error(f"--scales {a.scales}: must be finite and >= 0")
    if not DEMO.is_file():
        print(f"bench_noise: error: {DEMO} missing: run `make setup` first", file=sys.stderr)
        return 2
    from tqdm import tqdm

    # seed by seed, every scale each time: a benchmark cut short still has every scale
    jobs = [(scale, a.first_seed + k) for k in range(a.seeds) for scale in a.scales]
    results: list[RunResult] = []
    with tempfile.TemporaryDirectory(prefix="bench_noise_") as scratch, tqdm(total=len(jobs), unit="run") as bar:
        tmp = str(a.out) if a.out is not None else scratch
        for scale, seed in jobs:
            bar.set_description(f"{scale:g}x seed {seed}")
            with held(a.lock):
                r = run_once(a.scenario, scale, seed, Path(tmp) / f"{scale:g}x_seed{seed}", a.library, a.timeout_s,
                             a.real_time_factor)
            results.append(r)
            verdict = "SUCCESS" if r.success else "FAILED"
            bar.write(f"{scale:g}x seed {seed}: {verdict}, {r.moving_distance_m} m, worst error "
                      f"{_fmt(r.position_error_max_m, 1, 1000)} mm / {_fmt(r.angle_error_max_deg, 2)} deg, wall "
                      f"{r.wall_time_s} s, sim {r.sim_time_s} s" + ("" if r.success else f": {r.reason[:300]}"))
            bar.update()
            if a.json:  # after every run: an interrupted benchmark keeps what it measured
                a.json.parent.mkdir(parents=True, exist_ok=True)
                a.json.write_text(json.dumps({"scenario": a.scenario, "noise_params": list(NOISE_PARAMS),
                                              "defaults": noise_params(1.0),
                                              "runs": [asdict(x) for x in results]}, indent=2) + "\n")
    print(table(results))
    if a.png:
        plot(results, a.png, a.scenario)
        print(f"figure: {a.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
