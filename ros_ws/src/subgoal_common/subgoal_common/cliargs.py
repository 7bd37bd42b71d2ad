"""Command-line plumbing shared by every `subgoal-*` program: bad input is one line and exit code 2.

argparse's own error output is a usage block and then the error; `OneLineParser` prints only
'prog: error: <what is wrong>' (the usage stays with --help). The argument types reject what the
programs could not use later (a negative seed ends in numpy's SeedSequence with a traceback, an
infinite rate never finishes), naming the value.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import NoReturn

MAX_SEED = 2**63 - 1  # numpy SeedSequence takes any non-negative int; JSON readers take int64
MAX_WORKERS = 1024


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr and exit code 2 (subparsers too)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        if message:
            sys.stderr.write(message)
        raise SystemExit(status)


def _integer(text: str) -> int:
    try:
        return int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def _number(text: str) -> float:
    try:
        value = float(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number: {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _integer(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {value}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {value}")
    return value


def seed(text: str) -> int:
    """A random seed: an integer 0 .. 2**63 - 1."""
    value = _integer(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be an integer from 0 to {MAX_SEED}: {value}")
    return value


def workers(text: str) -> int:
    """A number of worker processes: 0 (one per core) .. MAX_WORKERS."""
    value = _integer(text)
    if not 0 <= value <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be 0 (one per core) to {MAX_WORKERS}: {value}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {text}")
    return value


def output_file(text: str) -> Path:
    """A file to write: not an existing directory, its nearest existing parent a writable directory
    (checked before the work that produces it, so that nothing is computed for nothing)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path")
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory, not a file")
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(f"{text}: {parent} is not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise argparse.ArgumentTypeError(f"{text}: directory {parent} is not writable")
            break
    return path


def output_dir(text: str) -> Path:
    """A directory to write into: not an existing non-directory, its nearest existing parent a
    writable directory."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path")
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} exists and is not a directory")
    for parent in [path.absolute(), *path.absolute().parents]:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(f"{text}: {parent} is not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise argparse.ArgumentTypeError(f"{text}: directory {parent} is not writable")
            break
    return path


def host(text: str) -> str:
    """An address to listen on: an IPv4/IPv6 address or a host name (letters, digits, '-', '.')."""
    import ipaddress
    import re

    body = text.strip()
    try:
        ipaddress.ip_address(body)
        return body
    except ValueError:
        pass
    if not re.fullmatch(r"(?=.{1,253}$)[A-Za-z0-9](?:[A-Za-z0-9-]{0,62}[A-Za-z0-9])?"
                        r"(?:\.[A-Za-z0-9](?:[A-Za-z0-9-]{0,62}[A-Za-z0-9])?)*", body):
        raise argparse.ArgumentTypeError(f"not an IP address or host name: {text!r}")
    return body


def input_file(text: str) -> Path:
    """An existing regular file to read."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file" if not path.exists() else f"{text}: not a file")
    return path
