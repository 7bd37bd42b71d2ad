"""The cluster options shared by `subgoal-library build` and `subgoal-experiment` (core.distributed)."""
from __future__ import annotations

import argparse
import re

from ..core.distributed import LOOPBACK, ClusterConfig
from .common import CliError, workers

_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx)://[^\s/]+$|^[^\s/:]+:\d+$")


def add_cluster_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("where the work runs (Dask, docs/dask.md)")
    g.add_argument("--workers", type=workers, default=0,
                   help="local cluster: worker processes (default: one per core; 1: in this process, no cluster)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (default: a local cluster)")
    g.add_argument("--dashboard", action="store_true",
                   help="local cluster: serve the Dask dashboard, print its address")
    g.add_argument("--host", default=LOOPBACK,
                   help=f"local cluster: the address it listens on (default {LOOPBACK}: nothing off loopback)")


def cluster_from_args(ns: argparse.Namespace) -> ClusterConfig:
    """The ClusterConfig of the parsed options; CliError on a bad value."""
    if ns.scheduler is not None:
        if not _ADDRESS.match(ns.scheduler):
            raise CliError(f"--scheduler: {ns.scheduler!r} is not an address like tcp://HOST:PORT")
        if ns.workers or ns.dashboard or ns.host != LOOPBACK:
            raise CliError("--scheduler: --workers, --dashboard and --host are for a local cluster; "
                           "set them where the scheduler and workers are started")
    return ClusterConfig(scheduler=ns.scheduler, workers=ns.workers, dashboard=ns.dashboard, host=ns.host)
