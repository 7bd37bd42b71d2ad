"""The distributions of a venv that only building, testing and checking the product need.

The image installs requirements.txt as `make setup` does (every pin, `--require-hashes`), builds the
workspace with colcon, and then removes, before the venv goes into the final image, the
distributions that only the build tools (colcon, ament_cmake), the tests (pytest, hypothesis) and the static
checks (mypy, ruff, pip-tools) need: the dependency closure of those roots in requirements.in
minus the closure of every other root (what the product runs on), pip and setuptools kept.

    python docker/prune_venv.py REQUIREMENTS_IN            # prints the names, one a line

It reads the installed distributions' metadata of the interpreter it runs in (importlib.metadata);
a root that is not installed is an error (exit 2, one line).
"""
from __future__ import annotations

import argparse
import importlib.metadata
import re
import sys
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

# requirements.in roots that only the build, the tests and the checks use
BUILD_AND_CHECK_ROOTS = frozenset({
    # building the workspace: colcon, ament_cmake's modules and the test vendor packages
    "colcon-common-extensions", "ros-jazzy-ament-cmake", "ros-jazzy-ament-cmake-include-directories",
    "ros-jazzy-ament-cmake-gmock", "ros-jazzy-ament-cmake-gtest", "ros-jazzy-ament-cmake-pytest",
    "ros-jazzy-ament-cmake-ros", "ros-jazzy-gmock-vendor", "ros-jazzy-gtest-vendor",
    # the tests, the static checks and the requirements compiler
    "pytest", "pytest-timeout", "hypothesis", "mypy", "ruff", "types-pyyaml", "wheel", "pip-tools"})
KEPT = frozenset({"pip", "setuptools"})


def roots(requirements_in: Path) -> list[str]:
    """The canonical names pinned in requirements.in (`name==version` lines)."""
    names: list[str] = []
    for line in requirements_in.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            names.append(canonicalize_name(re.split(r"[=<>!~\[; ]", line, maxsplit=1)[0]))
    return names


def closure(names: list[str] | frozenset[str]) -> set[str]:
    """`names` and every installed distribution they require (markers evaluated, extras not followed)."""
    seen: set[str] = set()
    todo = list(names)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        try:
            dist = importlib.metadata.distribution(name)
        except importlib.metadata.PackageNotFoundError:
            raise SystemExit(f"prune_venv: {name} is not installed in {sys.prefix}") from None
        seen.add(name)
        for text in dist.requires or []:
            req = Requirement(text)
            if req.marker is not None and not req.marker.evaluate({"extra": ""}):
                continue
            todo.append(canonicalize_name(req.name))
    return seen


def removable(requirements_in: Path) -> list[str]:
    """What only the build/test/check roots need, sorted."""
    pinned = roots(requirements_in)
    missing = sorted(BUILD_AND_CHECK_ROOTS - set(pinned))
    if missing:
        raise SystemExit(f"prune_venv: {requirements_in}: no pin of {', '.join(missing)} (BUILD_AND_CHECK_ROOTS)")
    runtime = closure([n for n in pinned if n not in BUILD_AND_CHECK_ROOTS])
    return sorted(closure(BUILD_AND_CHECK_ROOTS) - runtime - KEPT)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("requirements_in", type=Path)
    ns = parser.parse_args(argv)
    if not ns.requirements_in.is_file():
        print(f"prune_venv: {ns.requirements_in}: no such file", file=sys.stderr)
        return 2
    try:
        names = removable(ns.requirements_in)
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 2
    print("\n".join(names))
    return 0


if __name__ == "__main__":
    sys.exit(main())
