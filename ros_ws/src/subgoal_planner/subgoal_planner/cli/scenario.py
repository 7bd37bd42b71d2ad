"""`subgoal-scenario`: generate random rearrangement scenarios, and say whether one is solvable.

    subgoal-scenario random --objects N --seed S [--field W H] [--obstacles K] [--out FILE]
    subgoal-scenario check FILE [--evaluations N]

`random` writes a schema-v1 YAML scenario that the loader accepts and the planner solves (same
arguments, same file; `core.scenario_gen`). `check` loads a scenario (a built-in name or a file)
and prints one line: `solvable: ...` (exit 0), `not solvable: <reason>: ...` with the reason the
planner can prove (exit 1), or `undecided: ...` when the planner's budget ran out first (exit 1).
Bad input is one line and exit 2.
"""
from __future__ import annotations

import argparse

from subgoal_common.cliargs import positive_float
from subgoal_common.scenario import MAX_OBJECTS, ScenarioError, load_scenario
from subgoal_common.world import World

from ..core.scenario_gen import GenerationError, GeneratorSettings, random_scenario, scenario_yaml, solvability
from .common import CliError, OneLineParser, non_negative_int, output_file, positive_int, run_cli, seed


def _objects(text: str) -> int:
    value = positive_int(text)
    if value > MAX_OBJECTS:
        raise argparse.ArgumentTypeError(f"must be 1..{MAX_OBJECTS} (the loader's limit): {value}")
    return value


def _side(text: str) -> float:
    value = positive_float(text)
    if not 1.5 <= value <= 20.0:
        raise argparse.ArgumentTypeError(f"must be 1.5..20 m: {value:g}")
    return value


def _obstacles(text: str) -> int:
    value = non_negative_int(text)
    if value > 20:
        raise argparse.ArgumentTypeError(f"must be 0..20: {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="subgoal-scenario", description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("random", help="write a random solvable scenario (YAML)")
    r.add_argument("--objects", type=_objects, required=True, help=f"number of objects, 1..{MAX_OBJECTS}")
    r.add_argument("--seed", type=seed, required=True)
    r.add_argument("--field", type=_side, nargs=2, metavar=("W", "H"), default=(5.0, 4.0),
                   help="field width and height in m (default 5 4)")
    r.add_argument("--obstacles", type=_obstacles, default=2, help="static boxes (default 2)")
    r.add_argument("--out", type=output_file, help="file to write (default: standard output)")
    c = sub.add_parser("check", help="say whether a scenario is solvable, and why not")
    c.add_argument("scenario", help="built-in scenario name or YAML path")
    c.add_argument("--evaluations", type=positive_int, default=50_000,
                   help="planner budget in path queries (default 50000; no wall-clock budget)")
    return p


def _random(ns: argparse.Namespace) -> int:
    settings = GeneratorSettings(objects=ns.objects, seed=ns.seed, width=ns.field[0], height=ns.field[1],
                                 obstacles=ns.obstacles)
    try:
        scen = random_scenario(settings)
    except GenerationError as exc:
        print(f"subgoal-scenario: {exc}")
        return 1
    text = scenario_yaml(scen)
    if ns.out is None:
        print(text, end="")
        return 0
    try:
        ns.out.parent.mkdir(parents=True, exist_ok=True)
        ns.out.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise CliError(f"--out {ns.out}: cannot write: {exc.strerror}") from None
    return 0


def _check(ns: argparse.Namespace) -> int:
    try:
        scen = load_scenario(ns.scenario)
        world = World.from_scenario(scen)
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    got = solvability(world, scen, ns.evaluations)
    if got.solvable:
        print(f"{scen.name}: solvable: a plan of {got.transfers} transfers ({got.temporaries} temporary), "
              f"{got.cost:.2f} m")
        return 0
    if got.solvable is False:
        print(f"{scen.name}: not solvable: {got.reason}: {got.detail}")
        return 1
    print(f"{scen.name}: undecided: {got.detail}")
    return 1


def _main(args: list[str] | None) -> int:
    ns = build_parser().parse_args(args)
    return _random(ns) if ns.command == "random" else _check(ns)


def main(args: list[str] | None = None) -> int:
    return run_cli(_main, args, "subgoal-scenario")
