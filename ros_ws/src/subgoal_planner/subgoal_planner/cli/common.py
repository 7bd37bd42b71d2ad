"""Shared CLI plumbing: one clear error line and exit code 2 for bad input, clean Ctrl-C."""
from __future__ import annotations

import sys
from collections.abc import Callable

from subgoal_common.cliargs import (
    OneLineParser,
    input_file,
    non_negative_int,
    output_dir,
    output_file,
    positive_int,
    seed,
    workers,
)


class CliError(Exception):
    """Bad input: printed as one line, exit code 2."""


__all__ = [
    "CliError", "OneLineParser", "input_file", "non_negative_int", "output_dir", "output_file", "positive_int",
    "run_cli", "seed", "workers",
]


def run_cli(fn: Callable[[list[str] | None], int], args: list[str] | None, prog: str | None = None) -> int:
    """Run a CLI body: CliError -> 'prog: error: msg' and 2; Ctrl-C -> 130."""
    if prog is None:
        prog = sys.argv[0].rsplit("/", 1)[-1] if sys.argv and sys.argv[0] else "subgoal"
    try:
        return fn(args)
    except CliError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
