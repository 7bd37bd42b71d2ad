"""The executive's subgoal library on first use: `libraries/<scenario>-<content hash[:12]>-s<library schema>.npz`.

The file name carries the scenario's content hash, so a changed scenario gets a new library.
A missing library is made under an exclusive lock so two runs never build the same file at once;
the write is atomic (`Library.save`):
- up to RANDOM_MAX_OBJECTS objects, the paper's way: 2000 initial states per goal set, seed 1, as
  `subgoal-library build`, with a progress bar and its time estimate;
- beyond that (57 goal sets for 6 objects, each from random runs that cost kilometres), the full
  set only, one series planned from the scenario's start (rearrangement planner, at most
  PLAN_BUDGET_S); the executive plans the sets it recognizes on the way at run time and adds them.
"""
from __future__ import annotations

import fcntl
import sys
import time
from collections.abc import Callable
from pathlib import Path

from subgoal_common.scenario import Scenario
from subgoal_planner.core.library import LIBRARY_SCHEMA, LibraryError, build_library, goal_sets, load_library

INITIAL_STATES = 2000
SEED = 1
RANDOM_MAX_OBJECTS = 4
PLAN_BUDGET_S = 60.0


def library_file(directory: Path, scen: Scenario) -> Path:
    """The library of `scen` in `directory`: the name carries the scenario's content hash and the schema."""
    return directory / f"{scen.name}-{scen.content_hash()[:12]}-s{LIBRARY_SCHEMA}.npz"


def default_library_path(root: Path, scen: Scenario) -> Path:
    """Where the demo keeps the library of `scen` in the repository (gitignored)."""
    return library_file(root / "libraries", scen)


def resolve_library(scen: Scenario, library: str, directory: Path, progress: bool = True) -> str:
    """The executive's `library` parameter as `subgoal-demo` chooses it: `library` if given (must
    exist), else "" for a scenario without goal sets (one object goes straight), else the paper's
    method: the library in `directory`, built on first use. Raises LibraryError."""
    if library:
        path = Path(library).expanduser().resolve()
        if not path.is_file():
            raise LibraryError(f"{library}: no such file")
        return str(path)
    if not needs_library(scen):
        return ""
    return str(ensure_library(library_file(directory, scen), scen, progress=progress))


def needs_library(scen: Scenario) -> bool:
    """A library exists only for scenarios with two or more objects (one object goes straight)."""
    return bool(goal_sets(scen))


def ensure_library(path: Path, scen: Scenario, progress: bool = True,
                   log: Callable[[str], None] | None = None) -> Path:
    """Build the library at `path` if it is not there; check it was built for `scen`.

    Raises LibraryError (a bad or foreign library file)."""
    say = log or (lambda text: print(text, file=sys.stderr, flush=True))
    path.parent.mkdir(parents=True, exist_ok=True)
    lock_path = path.with_name(path.name + ".lock")
    with open(lock_path, "a+", encoding="utf-8") as lock:
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            say(f"[subgoal-demo] waiting: another run is building {path.name}")
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        if not path.is_file():
            _build(path, scen, progress, say)
    load_library(path, scen)
    return path


def _build(path: Path, scen: Scenario, progress: bool, say: Callable[[str], None]) -> None:
    if len(scen.objects) > RANDOM_MAX_OBJECTS:
        plan_library(path, scen, say)
        return
    from tqdm import tqdm

    sets = goal_sets(scen)
    total = len(sets) * INITIAL_STATES
    say(f"[subgoal-demo] building the subgoal library for {scen.name} (first use): {len(sets)} goal sets x "
        f"{INITIAL_STATES} initial states, seed {SEED} -> {path}")
    t0 = time.monotonic()
    with tqdm(total=total, desc=f"library {scen.name}", unit="series", disable=not progress, file=sys.stderr,
              mininterval=1.0) as bar:
        lib = build_library(scen, INITIAL_STATES, SEED, progress=bar.update)
    size = lib.save(path)
    say(f"[subgoal-demo] library written: {lib.header['series']} series in {time.monotonic() - t0:.0f} s, "
        f"{size / 1e6:.1f} MB")
    if lib.header.get("failed"):
        say(f"[subgoal-demo] warning: {lib.header['failed']} trial-and-error runs hit the step cap")


__all__ = ["LibraryError", "default_library_path", "ensure_library", "library_file", "needs_library", "plan_library",
           "resolve_library"]


def plan_library(path: Path, scen: Scenario, say: Callable[[str], None]) -> None:
    """The full set's series planned from the scenario's start, in a library of its own."""
    import numpy as np
    from subgoal_common.world import World
    from subgoal_planner.core.library import empty_library
    from subgoal_planner.executive.planning import plan_series

    say(f"[subgoal-demo] {scen.name}: {len(scen.objects)} objects, planning the full set's series (first use, "
        f"at most {PLAN_BUDGET_S:.0f} s) -> {path}")
    t0 = time.monotonic()
    world = World.from_scenario(scen)
    start = np.array([o.start for o in scen.objects], dtype=np.float64)
    goal = np.array([o.goal for o in scen.objects], dtype=np.float64)
    online = plan_series(world, start, np.asarray(scen.robot_start, dtype=np.float64), goal, PLAN_BUDGET_S, SEED)
    if online.record is None:
        raise LibraryError(f"scenario {scen.name}: no plan for the full set ({online.plan.summary()})")
    lib = empty_library(scen, note="full set planned from the start; sets recognized on the way planned at run time")
    lib.add_series(tuple(scen.object_ids), online.record)
    size = lib.save(path)
    say(f"[subgoal-demo] library written: {online.plan.summary()}; {time.monotonic() - t0:.0f} s, "
        f"{size / 1e3:.0f} kB")
