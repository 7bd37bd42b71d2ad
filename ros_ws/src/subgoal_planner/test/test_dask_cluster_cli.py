"""A cluster started by hand as docs/dask.md says (`.venv/bin/dask scheduler`, `.venv/bin/dask worker`, on
127.0.0.1), and `subgoal-library build --scheduler` on it: the same library as a build in one process. A
cluster whose scheduler and workers lack our packages is refused in one line naming where they are
missing, before any task is sent."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from subgoal_common.scenario import load_scenario
from subgoal_planner.core.library import build_library, load_library

pytestmark = [pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[4]
BIN = ROOT / ".venv" / "bin"
# a scheduler and a worker that do not see the workspace: our paths (the venv's .pth, PYTHONPATH) removed
BARE = ("import sys; sys.path[:] = [p for p in sys.path if 'ros_ws' not in p]; "
        "from distributed.cli.{cli} import main; sys.argv[0] = 'dask'; main()")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(cmd: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    with log.open("wb") as fh:
        return subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=log.parent)


def wait_for_workers(address: str, n: int) -> None:
    from distributed import Client

    with Client(address, timeout=60, set_as_default=False) as client:
        client.wait_for_workers(n, timeout=90)


@pytest.fixture
def cluster(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[str]:
    """The docs' two commands on loopback; `bare` (indirect parameter) starts them without our packages."""
    bare = bool(getattr(request, "param", False))
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    if bare:
        sched_cmd = [sys.executable, "-c", BARE.format(cli="dask_scheduler"), "--host", "127.0.0.1",
                     "--port", str(port), "--no-dashboard"]
        worker_cmd = [sys.executable, "-c", BARE.format(cli="dask_worker"), address, "--nworkers", "2",
                      "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"]
    else:
        dash = free_port()
        sched_cmd = [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                     "--dashboard-address", f"127.0.0.1:{dash}"]
        worker_cmd = [str(BIN / "dask"), "worker", address, "--nworkers", "2", "--nthreads", "1",
                      "--host", "127.0.0.1"]
    procs = [start(sched_cmd, tmp_path / "scheduler.log")]
    try:
        time.sleep(2.0)
        procs.append(start(worker_cmd, tmp_path / "workers.log"))
        wait_for_workers(address, 2)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_build_on_a_cluster_started_as_the_docs_say_gives_the_local_library(cluster: str, tmp_path: Path) -> None:
    out = tmp_path / "field3.npz"
    run = subprocess.run([str(BIN / "subgoal-library"), "build", "--scenario", "field3", "--initial-states", "3",
                          "--seed", "5", "--chunk", "1", "--out", str(out), "--no-progress", "--scheduler", cluster],
                         capture_output=True, text=True, check=False, timeout=600)
    assert run.returncode == 0, run.stderr
    remote = load_library(out)
    local = build_library(load_scenario("field3"), initial_states=3, seed=5, workers=1, chunk=1)
    assert remote.header["data_sha256"] == local.header["data_sha256"]
    for name, arr in local.arrays().items():
        np.testing.assert_array_equal(remote.arrays()[name], arr, err_msg=name)


@pytest.mark.parametrize("cluster", [True], indirect=True, ids=["without-our-packages"])
def test_a_cluster_without_our_packages_is_one_line_naming_where(cluster: str, tmp_path: Path) -> None:
    out = tmp_path / "never.npz"
    run = subprocess.run([str(BIN / "subgoal-library"), "build", "--scenario", "field3", "--initial-states", "3",
                          "--out", str(out), "--no-progress", "--scheduler", cluster],
                         capture_output=True, text=True, check=False, timeout=300)
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    line = run.stderr.strip()
    assert "\n" not in line, run.stderr
    assert "the scheduler lacks subgoal_common, subgoal_planner" in line
    assert line.count("worker tcp://127.0.0.1:") == 2
    assert "make setup" in line
    assert not out.exists()
