"""Execution layer of the offline work: independent units (library series chunks, experiment trials)
run as dask.distributed tasks, and the shards that let an interrupted library build resume.

Why Dask and not our own pool: the scheduler already retries the tasks of a worker that dies on
another worker, the same code runs on a local cluster or on one spread over several machines,
and its dashboard shows the work. What is ours: determinism (every unit draws only from its own
seed, results are placed by unit index, never by finish order), the shard files (written by
the client as results arrive, so a remote cluster needs no shared file system) and the network
rule (a local cluster binds 127.0.0.1, its dashboard is off unless asked for).

`ClusterConfig(workers=1)` without a scheduler runs the units in this process, in index order:
with one worker a cluster costs its start-up and gains nothing (tests and debugging use it).
"""
from __future__ import annotations

import contextlib
import contextvars
import json
import logging
import os
import sys
import tempfile
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, TypeVar

import numpy as np

A = TypeVar("A")
R = TypeVar("R")
LOOPBACK = "127.0.0.1"
CONNECT_TIMEOUT_S = 10.0
SHARD_FORMAT = "subgoal-shards"
# what a scheduler and its workers must import to take our tasks (they arrive as pickles naming them)
REQUIRED_MODULES = ("subgoal_common", "subgoal_planner")
INSTALL_HINT = ("install this workspace there (a checkout of the same commit and `make setup`) and start the "
                "scheduler and the workers with its .venv/bin/dask (docs/dask.md)")


class ClusterError(RuntimeError):
    """The cluster cannot be reached or started, or a task killed every worker it ran on."""


class ShardError(ValueError):
    """A shard directory belongs to another build, or a fresh build would overwrite one."""


@dataclass(frozen=True)
class ClusterConfig:
    """Where the units run.

    scheduler: address of a running Dask scheduler (`tcp://host:8786`); None starts a local cluster.
    workers: local worker processes (0: one per core of this machine; 1: in this process, no cluster).
    dashboard: serve the local cluster's dashboard (on `host`, a free port) and print its address.
    host: the address a local cluster's scheduler, workers and dashboard listen on (loopback).
    """

    scheduler: str | None = None
    workers: int = 0
    dashboard: bool = False
    host: str = LOOPBACK

    @property
    def in_process(self) -> bool:
        return self.scheduler is None and self.local_workers() == 1

    def local_workers(self) -> int:
        if self.workers > 0:
            return self.workers
        try:
            return len(os.sched_getaffinity(0))
        except AttributeError:  # not on Linux
            return os.cpu_count() or 1


class Session:
    """An open client on a (local or remote) cluster, or the in-process runner."""

    def __init__(self, cfg: ClusterConfig, client: Any = None, cluster: Any = None) -> None:
        self.cfg = cfg
        self.client = client
        self.cluster = cluster

    @property
    def dashboard(self) -> str | None:
        link = getattr(self.client, "dashboard_link", None) if self.client is not None else None
        return str(link) if link and (self.cfg.dashboard or self.cfg.scheduler) else None

    def workers(self) -> int:
        if self.client is None:
            return 1
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def run(self, fn: Callable[[A], R], units: Sequence[tuple[int, A]],
            on_result: Callable[[int, R], None] | None = None, name: str = "unit") -> dict[int, R]:
        """fn(arg) for every (index, arg); results by index. `on_result(index, result)` is called in
        this process as each finishes (in finish order: shards, progress)."""
        out: dict[int, R] = {}
        if self.client is None:
            for index, arg in units:
                out[index] = fn(arg)
                if on_result is not None:
                    on_result(index, out[index])
            return out
        dd = _dask()
        token = uuid.uuid4().hex[:8]
        index_of: dict[str, int] = {}
        futures = []
        for index, arg in units:
            # pure=False: a unit's key is never shared with another build's; its result depends on
            # its argument only, so a retry on another worker gives the same result
            fut = self.client.submit(fn, arg, key=f"{name}-{token}-{index}", pure=False)
            index_of[fut.key] = index
            futures.append(fut)
        try:
            for fut, result in dd.as_completed(futures, loop=self.client.loop, with_results=True):
                index = index_of[fut.key]
                out[index] = result
                if on_result is not None:
                    on_result(index, result)
        except dd.KilledWorker as exc:
            raise ClusterError(f"a task killed every worker that ran it ({exc}); see the workers' logs") from None
        except ImportError as exc:  # a worker could not unpickle the task
            raise ClusterError(f"a worker of the cluster cannot import {exc.name or exc}: {INSTALL_HINT}") from None
        except RuntimeError as exc:
            if "deserialization" not in str(exc):
                raise
            # the scheduler could not unpickle the task graph: it lacks our packages
            raise ClusterError(f"the cluster's scheduler cannot read our tasks ({str(exc).splitlines()[0]}): "
                               f"{INSTALL_HINT}") from None
        finally:
            unfinished = [f for f in futures if index_of[f.key] not in out]
            if unfinished:
                with contextlib.suppress(Exception):
                    self.client.cancel(unfinished, force=True)
            del futures
        return out

    def close(self) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close(timeout=10)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=10)


def _dask() -> Any:
    """dask.distributed, imported when a cluster is used (it has no type hints: Any)."""
    import distributed

    return distributed


# run on the scheduler and every worker: a builtin (eval) pickles by name, so the check itself needs none
# of our modules where it runs
_FIND = "[m for m in {mods!r} if __import__('importlib.util').util.find_spec(m) is None]"


def check_imports(client: Any, address: str) -> None:
    """ClusterError naming where our packages are missing, before any task is sent: a scheduler or
    worker without them fails every task with a pickling traceback that names neither."""
    expr = _FIND.format(mods=REQUIRED_MODULES)
    missing: dict[str, list[str]] = {}
    try:
        on_scheduler = client.run_on_scheduler(eval, expr)
        on_workers = client.run(eval, expr)
    except Exception as exc:  # the cluster's own error types; nothing ran
        raise ClusterError(f"--scheduler {address}: cannot check the cluster's packages "
                           f"({type(exc).__name__}: {exc})") from None
    if on_scheduler:
        missing["the scheduler"] = list(on_scheduler)
    for worker, mods in sorted(on_workers.items()):
        if mods:
            missing[f"worker {worker}"] = list(mods)
    if missing:
        where = "; ".join(f"{who} lacks {', '.join(mods)}" for who, mods in missing.items())
        raise ClusterError(f"--scheduler {address}: {where}: {INSTALL_HINT}")


_ACTIVE: contextvars.ContextVar[Session | None] = contextvars.ContextVar("subgoal_dask_session", default=None)


def _start(cfg: ClusterConfig) -> Session:
    if cfg.in_process:
        return Session(cfg)
    dd = _dask()
    if cfg.scheduler is not None:
        try:
            client = dd.Client(cfg.scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterError(f"--scheduler {cfg.scheduler}: cannot connect within {CONNECT_TIMEOUT_S:.0f} s "
                               f"({type(exc).__name__}: {exc})") from None
        try:
            check_imports(client, cfg.scheduler)
        except BaseException:
            with contextlib.suppress(Exception):
                client.close(timeout=10)
            raise
        return Session(cfg, client)
    try:
        cluster = dd.LocalCluster(
            n_workers=cfg.local_workers(), threads_per_worker=1, processes=True, host=cfg.host,
            dashboard_address=f"{cfg.host}:0" if cfg.dashboard else None, silence_logs=logging.ERROR)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"cannot start a local Dask cluster on {cfg.host} ({type(exc).__name__}: {exc})") from None
    client = dd.Client(cluster, set_as_default=False)
    return Session(cfg, client, cluster)


@contextlib.contextmanager
def open_cluster(cfg: ClusterConfig, announce: Callable[[str], None] | None = None) -> Iterator[Session]:
    """Start (or connect to) the cluster once for several `run_units` calls inside the block."""
    session = _start(cfg)
    if announce is not None and session.dashboard:
        announce(f"dask dashboard: {session.dashboard}")
    token = _ACTIVE.set(session)
    try:
        yield session
    finally:
        _ACTIVE.reset(token)
        session.close()


def run_units(fn: Callable[[A], R], units: Sequence[tuple[int, A]], cfg: ClusterConfig,
              on_result: Callable[[int, R], None] | None = None, name: str = "unit") -> dict[int, R]:
    """Run fn over the units on the session opened by `open_cluster`, or on one opened for this call."""
    if not units:
        return {}
    active = _ACTIVE.get()
    if active is not None:
        return active.run(fn, units, on_result, name)
    with open_cluster(cfg) as session:
        return session.run(fn, units, on_result, name)


# --- atomic files and shards ---------------------------------------------------------------------
def atomic_write(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Write `path` through a temporary file in the same directory and os.replace: a reader (or a
    resumed build) sees the old file or the whole new one, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


class ShardStore:
    """One .npz per finished unit (no pickles) under `root`, and `build.json` naming the build they
    belong to, so a resumed build takes only shards of the same build."""

    def __init__(self, root: Path, build: dict[str, Any]) -> None:
        self.root = root
        self.build = build

    @property
    def manifest(self) -> Path:
        return self.root / "build.json"

    def path(self, index: int) -> Path:
        return self.root / f"unit{index:06d}.npz"

    @classmethod
    def open(cls, root: Path, build: dict[str, Any], resume: bool) -> ShardStore:
        """The store for this build; with resume, shards already there must be of this build;
        without it, a directory with shards is an error (never silently thrown away)."""
        store = cls(root, json.loads(json.dumps(build, sort_keys=True)))
        if store.manifest.is_file():
            try:
                old = json.loads(store.manifest.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise ShardError(f"{store.manifest}: unreadable ({type(exc).__name__}: {exc}); "
                                 "delete the directory to start afresh") from None
            if not resume:
                raise ShardError(f"{root} holds shards of an unfinished build: pass --resume to continue it, "
                                 "or delete the directory to start afresh")
            if old != store.build:
                diff = sorted(k for k in set(old) | set(store.build) if old.get(k) != store.build.get(k))
                raise ShardError(f"{root}: the shards are of another build (differs in {', '.join(diff)}); "
                                 "delete the directory or build with the same options")
        else:
            root.mkdir(parents=True, exist_ok=True)
            atomic_write(store.manifest, lambda fh: fh.write(json.dumps(store.build, sort_keys=True).encode()))
        return store

    def load(self, indices: Sequence[int]) -> dict[int, dict[str, np.ndarray]]:
        """The shards present among `indices`; an unreadable one is left to be recomputed."""
        out: dict[int, dict[str, np.ndarray]] = {}
        for index in indices:
            p = self.path(index)
            if not p.is_file():
                continue
            try:
                with np.load(p, allow_pickle=False) as npz:
                    out[index] = {k: npz[k] for k in npz.files}
            except (OSError, ValueError, EOFError) as exc:
                print(f"warning: {p}: unreadable shard ({type(exc).__name__}), computing it again", file=sys.stderr)
        return out

    def write(self, index: int, arrays: dict[str, np.ndarray]) -> None:
        atomic_write(self.path(index), lambda fh: np.savez(fh, **arrays))  # type: ignore[arg-type]

    def remove(self) -> None:
        """Delete the shards and the manifest (after the final file is written)."""
        for p in self.root.glob("unit*.npz"):
            p.unlink()
        for p in self.root.glob(".*.tmp"):
            p.unlink()
        self.manifest.unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            self.root.rmdir()
