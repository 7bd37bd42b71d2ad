"""Library builds on Dask (core.distributed): the same arrays in this process, on a local cluster,
after a worker is killed mid-build and after a killed build is resumed (the experiment on a local
cluster: test_experiment.py)."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from subgoal_common.scenario import load_scenario
from subgoal_planner.core.distributed import ClusterConfig, ShardError, ShardStore, open_cluster, run_units
from subgoal_planner.core.library import Library, build_library, load_library

ROOT = Path(__file__).resolve().parents[4]
CLI = ROOT / ".venv" / "bin" / "subgoal-library"
STATES = 4


def assert_same_arrays(a: Library, b: Library) -> None:
    xa, xb = a.arrays(), b.arrays()
    assert sorted(xa) == sorted(xb)
    for name in xa:
        assert xa[name].dtype == xb[name].dtype, name
        np.testing.assert_array_equal(xa[name], xb[name], err_msg=name)
    assert a.header["data_sha256"] == b.header["data_sha256"]


@pytest.fixture(scope="module")
def local() -> Library:
    """The reference: every chunk in this process, in order."""
    return build_library(load_scenario("field3"), initial_states=STATES, seed=5, workers=1, chunk=2)


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """A cluster of 2 worker processes (with nannies, which restart a killed worker), on loopback."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as lc:
        yield str(lc.scheduler_address)


def test_a_local_cluster_of_two_workers_gives_the_local_arrays(local: Library) -> None:
    cfg = ClusterConfig(workers=2)
    with open_cluster(cfg) as session:
        assert session.client is not None and session.workers() == 2
        # nothing listens off loopback: scheduler and workers on 127.0.0.1, no dashboard
        info = session.client.scheduler_info(n_workers=-1)
        assert info["address"].startswith("tcp://127.0.0.1:")
        assert all(w.startswith("tcp://127.0.0.1:") for w in info["workers"])
        assert session.dashboard is None
        lib = build_library(load_scenario("field3"), initial_states=STATES, seed=5, chunk=1, cluster=cfg)
    assert_same_arrays(local, lib)


def test_results_are_placed_by_index_not_by_finish_order(cluster: str) -> None:
    # later units finish first; the result is still in unit order
    out = run_units(_sleep_then_square, [(i, (i, 0.05 * (5 - i))) for i in range(6)],
                    ClusterConfig(scheduler=cluster))
    assert out == {i: i * i for i in range(6)}


def _sleep_then_square(arg: tuple[int, float]) -> int:
    time.sleep(max(arg[1], 0.0))
    return arg[0] * arg[0]


def test_a_worker_killed_mid_build_gives_the_same_arrays(local: Library, cluster: str) -> None:
    from distributed import Client

    with Client(cluster, set_as_default=False) as client:
        pids = client.run(os.getpid)
    killed: list[int] = []

    def kill_one_worker(_: int) -> None:
        if not killed:  # at the first finished chunk: the other worker is busy with its own
            pid = next(iter(pids.values()))
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    lib = build_library(load_scenario("field3"), initial_states=STATES, seed=5, chunk=1,
                        cluster=ClusterConfig(scheduler=cluster), progress=kill_one_worker)
    assert killed
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    assert_same_arrays(local, lib)


def test_a_build_killed_with_sigkill_resumes_from_its_shards(tmp_path: Path) -> None:
    out = tmp_path / "lib.npz"
    shards = tmp_path / "shards"
    cmd = [str(CLI), "build", "--scenario", "field3", "--initial-states", "12", "--seed", "3", "--chunk", "1",
           "--out", str(out), "--shards", str(shards), "--workers", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(shards.glob("unit*.npz"))) < 5:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no shards written"
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert not out.exists()
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in shards.glob("unit*.npz")}
    assert 5 <= len(before) < 48
    # without --resume the shards are not thrown away
    again = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=300)
    assert again.returncode == 2 and "--resume" in again.stderr and "Traceback" not in again.stderr
    resumed = subprocess.run([*cmd, "--resume", "--keep-shards"], capture_output=True, text=True, check=False,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resumed {len(before)} of 48 chunks from {shards}, computed {48 - len(before)}" in resumed.stdout
    for name, stamp in before.items():  # not written again
        p = shards / name
        assert (p.stat().st_ino, p.stat().st_mtime_ns) == stamp, name
    assert not list(shards.glob(".*.tmp"))
    reference = build_library(load_scenario("field3"), initial_states=12, seed=3, workers=1)
    assert_same_arrays(reference, load_library(out, load_scenario("field3")))


def test_shards_of_another_build_are_refused(tmp_path: Path) -> None:
    ShardStore.open(tmp_path / "s", {"seed": 1}, resume=False).write(0, {"x": np.zeros(3)})
    with pytest.raises(ShardError, match=r"another build.*seed"):
        ShardStore.open(tmp_path / "s", {"seed": 2}, resume=True)
    with pytest.raises(ShardError, match="--resume"):
        ShardStore.open(tmp_path / "s", {"seed": 1}, resume=False)
    store = ShardStore.open(tmp_path / "s", {"seed": 1}, resume=True)
    assert list(store.load([0, 1])) == [0]
    store.remove()
    assert not (tmp_path / "s").exists()


def test_cli_rejects_a_bad_or_unreachable_scheduler_in_one_line(tmp_path: Path) -> None:
    base = [str(CLI), "build", "--scenario", "field3", "--out", str(tmp_path / "never.npz"), "--no-progress"]
    bad = subprocess.run([*base, "--scheduler", "not an address"], capture_output=True, text=True, check=False,
                         timeout=120)
    assert bad.returncode == 2 and "--scheduler" in bad.stderr and "Traceback" not in bad.stderr
    gone = subprocess.run([*base, "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True, check=False,
                          timeout=120)
    assert gone.returncode == 2 and "cannot connect" in gone.stderr and "Traceback" not in gone.stderr
    assert not (tmp_path / "never.npz").exists()
