"""Every argument of subgoal-experiment, subgoal-library, subgoal-scenario, subgoal-demo and subgoal-bag is
validated:
a bad value gives one line on stderr, 'prog: error: ...' naming the problem, and exit code 2, never a
traceback (issue 16: `--seed -1` ended in one). The table below must name a bad value for every
option of every parser: a new option without a case fails `test_every_option_has_a_bad_value_case`."""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from subgoal_bag import cli as bag_cli
from subgoal_bringup import run as demo
from subgoal_planner.cli import experiment, library, scenario

pytestmark = pytest.mark.unit

CLIS: dict[str, tuple[Callable[[Sequence[str] | None], int], Callable[[], argparse.ArgumentParser]]] = {
    "subgoal-experiment": (experiment.main, experiment.build_parser),  # type: ignore[dict-item]
    "subgoal-library": (library.main, library.build_parser),  # type: ignore[dict-item]
    "subgoal-scenario": (scenario.main, scenario.build_parser),  # type: ignore[dict-item]
    "subgoal-demo": (demo.main, demo.build_parser),
    "subgoal-bag": (bag_cli.main, bag_cli.build_parser),
}


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a library")
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("x")
    return {"DIR": str(tmp_path), "JUNK": str(junk), "MISSING": str(tmp_path / "missing.npz"),
            "UNDER_FILE": str(a_file / "out.json"), "FILE": str(a_file), "FULL": str(full)}


# (program, option it exercises, argv, fragment of the one error line)
CASES: list[tuple[str, str, list[str], str]] = [
    ("subgoal-experiment", "scenario", ["--scenario", "nope"], "no built-in scenario"),
    ("subgoal-experiment", "trials", ["--scenario", "paper3", "--trials", "0"], "--trials: must be > 0"),
    ("subgoal-experiment", "seed", ["--scenario", "paper3", "--seed", "-1"], "--seed: must be an integer from 0"),
    ("subgoal-experiment", "seed", ["--scenario", "paper3", "--seed", "1.5"], "--seed: not an integer"),
    ("subgoal-experiment", "workers", ["--scenario", "paper3", "--workers", "-2"], "--workers: must be 0"),
    ("subgoal-experiment", "max_steps", ["--scenario", "paper3", "--max-steps", "x"], "--max-steps: not an integer"),
    ("subgoal-experiment", "json", ["--scenario", "paper3", "--json", "DIR"], "is a directory"),
    ("subgoal-experiment", "json", ["--scenario", "paper3", "--json", "UNDER_FILE"], "is not a directory"),
    ("subgoal-experiment", "plot", ["--scenario", "paper3", "--plot", "DIR"], "is a directory"),
    ("subgoal-experiment", "library", ["--scenario", "paper3", "--library", "MISSING"], "no such file"),
    ("subgoal-experiment", "library", ["--scenario", "paper3", "--library", "JUNK"], "corrupt or truncated"),
    ("subgoal-experiment", "library_states", ["--scenario", "paper3", "--library-states", "-5"], "must be > 0"),
    ("subgoal-experiment", "scheduler", ["--scenario", "paper3", "--scheduler", "not an address"],
     "is not an address"),
    ("subgoal-experiment", "dashboard", ["--scenario", "paper3", "--dashboard=1"], "ignored explicit argument"),
    ("subgoal-experiment", "host", ["--scenario", "paper3", "--scheduler", "tcp://127.0.0.1:1", "--host", "0.0.0.0"],
     "are for a local cluster"),
    ("subgoal-experiment", "no_progress", ["--scenario", "paper3", "--no-progress=1"], "ignored explicit argument"),
    ("subgoal-experiment", "series_source", ["--scenario", "paper3", "--series-source", "best"], "must be one of"),
    ("subgoal-experiment", "conditions", ["--scenario", "paper3", "--conditions", "no_ig,fast"],
     "unknown condition 'fast'"),
    ("subgoal-experiment", "conditions", ["--scenario", "paper3", "--conditions", "ig,,planned"],
     "a comma-separated list"),
    ("subgoal-experiment", "conditions", ["--scenario", "paper3", "--conditions", "ig,ig"], "named twice"),
    ("subgoal-library", "command", ["bogus"], "invalid choice"),
    ("subgoal-library", "build.scenario", ["build", "--scenario", "nope", "--out", "DIR/l.npz"], "no built-in"),
    ("subgoal-library", "build.initial_states", ["build", "--scenario", "paper3", "--initial-states", "0",
                                                 "--out", "DIR/l.npz"], "must be > 0"),
    ("subgoal-library", "build.seed", ["build", "--scenario", "paper3", "--seed", "-1", "--out", "DIR/l.npz"],
     "--seed: must be an integer from 0"),
    ("subgoal-library", "build.out", ["build", "--scenario", "paper3", "--out", "DIR"], "is a directory"),
    ("subgoal-library", "build.workers", ["build", "--scenario", "paper3", "--workers", "x", "--out", "DIR/l.npz"],
     "not an integer"),
    ("subgoal-library", "build.max_steps", ["build", "--scenario", "paper3", "--max-steps", "0",
                                            "--out", "DIR/l.npz"], "must be > 0"),
    ("subgoal-library", "build.series_source", ["build", "--scenario", "paper3", "--series-source", "luck",
                                                "--out", "DIR/l.npz"], "invalid choice"),
    ("subgoal-library", "build.plan_evaluations", ["build", "--scenario", "paper3", "--plan-evaluations", "0",
                                                   "--out", "DIR/l.npz"], "must be > 0"),
    ("subgoal-library", "build.chunk", ["build", "--scenario", "paper3", "--chunk", "0", "--out", "DIR/l.npz"],
     "must be > 0"),
    ("subgoal-library", "build.shards", ["build", "--scenario", "paper3", "--out", "DIR/l.npz", "--shards", "FILE",
                                         "--resume"], "exists and is not a directory"),
    ("subgoal-library", "build.resume", ["build", "--scenario", "paper3", "--out", "DIR/l.npz", "--resume=1"],
     "ignored explicit argument"),
    ("subgoal-library", "build.keep_shards", ["build", "--scenario", "paper3", "--out", "DIR/l.npz",
                                              "--keep-shards=1"], "ignored explicit argument"),
    ("subgoal-library", "build.scheduler", ["build", "--scenario", "paper3", "--out", "DIR/l.npz", "--scheduler",
                                            "x y"], "is not an address"),
    ("subgoal-library", "build.dashboard", ["build", "--scenario", "paper3", "--out", "DIR/l.npz", "--dashboard=1"],
     "ignored explicit argument"),
    ("subgoal-library", "build.host", ["build", "--scenario", "paper3", "--out", "DIR/l.npz", "--scheduler",
                                       "tcp://127.0.0.1:1", "--host", "0.0.0.0"], "are for a local cluster"),
    ("subgoal-library", "build.no_progress", ["build", "--scenario", "paper3", "--out", "DIR/l.npz",
                                              "--no-progress=1"], "ignored explicit argument"),
    ("subgoal-library", "info.library", ["info", "MISSING"], "no such library file"),
    ("subgoal-library", "query.library", ["query", "--library", "JUNK", "--objects", "A=1,1,0"], "corrupt"),
    ("subgoal-library", "query.objects", ["query", "--library", "JUNK", "--objects", "A=1,x,0"],
     "must be numbers"),
    ("subgoal-library", "query.scenario", ["query", "--library", "JUNK", "--objects", "A=1,1,0",
                                           "--scenario", "nope"], "no built-in"),
    ("subgoal-library", "graph.library", ["graph", "--library", "MISSING", "--scenario", "paper3", "--out",
                                          "DIR/g.npz"], "no such library file"),
    ("subgoal-library", "graph.scenario", ["graph", "--library", "JUNK", "--scenario", "nope", "--out", "DIR/g.npz"],
     "no built-in"),
    ("subgoal-library", "graph.out", ["graph", "--library", "JUNK", "--scenario", "paper3", "--out", "DIR"],
     "is a directory"),
    ("subgoal-library", "graph.max_series", ["graph", "--library", "JUNK", "--scenario", "paper3", "--out", "DIR/g",
                                             "--max-series", "0"], "must be > 0"),
    ("subgoal-library", "graph.lookahead", ["graph", "--library", "JUNK", "--scenario", "paper3", "--out", "DIR/g",
                                            "--lookahead", "-1"], "must be > 0"),
    ("subgoal-library", "graph.neighbours", ["graph", "--library", "JUNK", "--scenario", "paper3", "--out", "DIR/g",
                                             "--neighbours", "-1"], "must be >= 0"),
    ("subgoal-library", "graph.no_progress", ["graph", "--no-progress=1"], "ignored explicit argument"),
    ("subgoal-library", "graph-query.graph", ["graph-query", "--graph", "JUNK", "--scenario", "paper3", "--objects",
                                              "A=1,1,0"], "corrupt or truncated graph"),
    ("subgoal-library", "graph-query.scenario", ["graph-query", "--graph", "JUNK", "--scenario", "nope",
                                                 "--objects", "A=1,1,0"], "no built-in"),
    ("subgoal-library", "graph-query.objects", ["graph-query", "--graph", "JUNK", "--scenario", "paper3",
                                                "--objects", "A=1,1"], "three finite numbers"),
    ("subgoal-library", "graph-query.robot", ["graph-query", "--graph", "JUNK", "--scenario", "paper3", "--objects",
                                              "A=1,1,0;B=2,1,0", "--robot", "1,nan,0"], "--robot"),
    ("subgoal-scenario", "command", ["shuffle"], "invalid choice"),
    ("subgoal-scenario", "random.objects", ["random", "--objects", "17", "--seed", "1"], "must be 1..16"),
    ("subgoal-scenario", "random.seed", ["random", "--objects", "3", "--seed", "-1"], "must be an integer from 0"),
    ("subgoal-scenario", "random.field", ["random", "--objects", "3", "--seed", "1", "--field", "5", "0.5"],
     "must be 1.5..20 m"),
    ("subgoal-scenario", "random.obstacles", ["random", "--objects", "3", "--seed", "1", "--obstacles", "x"],
     "not an integer"),
    ("subgoal-scenario", "random.out", ["random", "--objects", "3", "--seed", "1", "--out", "DIR"], "is a directory"),
    ("subgoal-scenario", "check.scenario", ["check", "MISSING"], "no such scenario file"),
    ("subgoal-scenario", "check.evaluations", ["check", "paper3", "--evaluations", "0"], "must be > 0"),
    ("subgoal-demo", "scenario", ["--scenario", "nope"], "no built-in scenario"),
    ("subgoal-demo", "out", ["--out", "FULL"], "exists and is not an empty directory"),
    ("subgoal-demo", "library", ["--library", "MISSING", "--out", "DIR/o"], "no such file"),
    ("subgoal-demo", "timeout_s", ["--timeout-s", "inf"], "must be > 0"),
    ("subgoal-demo", "real_time_factor", ["--real-time-factor", "-1"], "must be >= 0"),
    ("subgoal-demo", "seed", ["--seed", "-1"], "--seed: must be an integer from 0"),
    ("subgoal-demo", "no_bag", ["--no-bag=yes"], "ignored explicit argument"),
    ("subgoal-demo", "external", ["--external", "nobody"], "invalid choice"),
    ("subgoal-demo", "foxglove", ["--foxglove", "99999"], "not a TCP port"),
    ("subgoal-demo", "foxglove_host", ["--foxglove-host", "bad host!"], "not an IP address or host name"),
    ("subgoal-demo", "params_file", ["--params-file", "MISSING"], "cannot read"),
    ("subgoal-demo", "sim_param", ["--sim-param", "nope=1"], "the simulator has no parameter nope"),
    ("subgoal-demo", "no_progress", ["--no-progress=1"], "ignored explicit argument"),
    ("subgoal-bag", "command", ["bogus"], "invalid choice"),
    ("subgoal-bag", "record.positional_topics", ["record", "bad topic!"], "not a valid ROS topic name"),
    ("subgoal-bag", "record.output", ["record", "--all", "-o", "FULL"], "FULL"),
    ("subgoal-bag", "record.topics", ["record", "--topics", "/a//b"], "not a valid ROS topic name"),
    ("subgoal-bag", "record.all", ["record", "--all=1"], "ignored explicit argument"),
    ("subgoal-bag", "record.exclude", ["record", "--all", "--exclude", "("], "not a valid regular expression"),
    ("subgoal-bag", "record.include_hidden", ["record", "--include-hidden=1"], "ignored explicit argument"),
    ("subgoal-bag", "record.max_cache_s", ["record", "--all", "--max-cache-s", "nan"], "finite number"),
    ("subgoal-bag", "record.qos_depth", ["record", "--all", "--qos-depth", "0"], "must be > 0"),
    ("subgoal-bag", "record.rescan_s", ["record", "--all", "--rescan-s", "0"], "must be > 0"),
    ("subgoal-bag", "record.use_sim_time", ["record", "--use-sim-time=1"], "ignored explicit argument"),
    ("subgoal-bag", "record.max_queue_mb", ["record", "--all", "--max-queue-mb", "-1"], "must be > 0"),
    ("subgoal-bag", "record.drain_s", ["record", "--all", "--drain-s", "-1"], "must be >= 0"),
    ("subgoal-bag", "record.executor", ["record", "--all", "--executor", "x"], "invalid choice"),
    ("subgoal-bag", "record.node_name", ["record", "--all", "--node-name", "9bad-name"], "not a valid ROS node name"),
    ("subgoal-bag", "record.compress_images", ["record", "--all", "--compress-images", "gif"], "invalid choice"),
    ("subgoal-bag", "record.jpeg_quality", ["record", "--all", "--jpeg-quality", "0"], "must be in 1..100"),
    ("subgoal-bag", "record.no_tf", ["record", "--no-tf=1"], "ignored explicit argument"),
    ("subgoal-bag", "check-tf.bag", ["check-tf", "MISSING"], "cannot read"),
    ("subgoal-bag", "check-tf.max_p95_m", ["check-tf", "MISSING", "--max-p95-m", "nan"], "finite number"),
    ("subgoal-bag", "check-tf.json", ["check-tf", "MISSING", "--json=1"], "ignored explicit argument"),
    ("subgoal-bag", "play.bag", ["play", "MISSING"], "MISSING"),
    ("subgoal-bag", "play.rate", ["play", "MISSING", "--rate", "inf"], "finite number"),
    ("subgoal-bag", "play.topics", ["play", "MISSING", "--topics", "a b"], "not a valid ROS topic name"),
    ("subgoal-bag", "play.clock", ["play", "MISSING", "--clock", "0"], "must be > 0"),
    ("subgoal-bag", "play.loop", ["play", "MISSING", "--loop=1"], "ignored explicit argument"),
    ("subgoal-bag", "play.start_offset", ["play", "MISSING", "--start-offset", "-1"], "must be >= 0"),
    ("subgoal-bag", "play.delay", ["play", "MISSING", "--delay", "x"], "not a number"),
    ("subgoal-bag", "play.wait_for_subscribers", ["play", "MISSING", "--wait-for-subscribers", "-1"],
     "must be >= 0"),
    ("subgoal-bag", "play.node_name", ["play", "MISSING", "--node-name", "a.b"], "not a valid ROS node name"),
    ("subgoal-bag", "info.bag", ["info", "MISSING"], "MISSING"),
    ("subgoal-bag", "info.json", ["info", "MISSING", "--json=1"], "ignored explicit argument"),
    ("subgoal-bag", "recover.bag", ["recover", "MISSING", "-o", "DIR/r"], "MISSING"),
    # the bag is checked first: these show the input's line; their own checks are in subgoal_bag's tests
    ("subgoal-bag", "recover.output", ["recover", "JUNK", "-o", "FULL"], "not a bag"),
    ("subgoal-bag", "analyse.bag", ["analyse", "MISSING"], "no such bag"),
    ("subgoal-bag", "analyse.output", ["analyse", "JUNK", "-o", "FILE"], "not a bag"),
    ("subgoal-bag", "analyse.at", ["analyse", "MISSING", "--at", "-3"], "--at '-3': must be a finite time >= 0"),
    ("subgoal-bag", "analyse.scenario", ["analyse", "MISSING", "--scenario", "nope"], "no such bag"),
]


def _options(parser: argparse.ArgumentParser, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if isinstance(action, argparse._SubParsersAction):
            out.add(prefix + action.dest)
            for name, sub in action.choices.items():
                out |= _options(sub, f"{prefix}{name}.")
            continue
        out.add(prefix + action.dest)
    return out


@pytest.mark.parametrize("prog", sorted(CLIS))
def test_every_option_has_a_bad_value_case(prog: str) -> None:
    covered = {opt for p, opt, _, _ in CASES if p == prog}
    assert _options(CLIS[prog][1]()) - covered == set()


@pytest.mark.parametrize(("prog", "option", "argv", "fragment"), CASES,
                         ids=[f"{c[0]}:{c[1]}:{k}" for k, c in enumerate(CASES)])
def test_bad_value_is_one_line_and_exit_2(prog: str, option: str, argv: list[str], fragment: str,
                                          files: dict[str, str], capsys: pytest.CaptureFixture[str]) -> None:
    del option
    args = []
    for a in argv:
        for key, value in files.items():
            a = a.replace(key, value) if key in a and key.isupper() else a
        args.append(a)
    fragment = files.get(fragment, fragment)
    main = CLIS[prog][0]
    try:
        code = main(args)
    except SystemExit as exc:  # argparse inside a CLI that does not catch it
        code = exc.code  # type: ignore[assignment]
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    head, _, message = lines[0].partition(": error: ")
    assert head.split()[0] == prog and message and fragment in message, lines[0]
    assert "Traceback" not in err

