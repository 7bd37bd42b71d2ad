"""Shared CLI plumbing: one clear error line and exit code 2 for bad input, clean Ctrl-C."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable


class CliError(Exception):
    """Bad input: printed as one line, exit code 2."""


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {value}")
    return value


def run_cli(fn: Callable[[list[str] | None], int], args: list[str] | None) -> int:
    """Run a CLI body: CliError -> 'prog: error: msg' and 2; Ctrl-C -> 130."""
    prog = sys.argv[0].rsplit("/", 1)[-1] if sys.argv and sys.argv[0] else "subgoal"
    try:
        return fn(args)
    except CliError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
