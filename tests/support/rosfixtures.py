"""pytest fixtures: a private ROS domain per test, node processes that are always stopped."""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ros_domain import claim_domain
from rosnodes import NodeProcess, TopicProbe


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID no other test or run on this machine holds, for this test only."""
    domain, lock = claim_domain()
    try:
        yield domain
    finally:
        lock.close()


@pytest.fixture
def launch(ros_domain: int, tmp_path: Path) -> Iterator[Any]:
    """launch(pkg, exe, params=..., args=...) -> NodeProcess, stopped (SIGINT) at teardown."""
    procs: list[NodeProcess] = []

    def start(pkg: str, exe: str, **kw: Any) -> NodeProcess:
        proc = NodeProcess(pkg, exe, ros_domain, tmp_path, **kw)
        procs.append(proc)
        return proc

    yield start
    for proc in reversed(procs):
        proc.stop()


@pytest.fixture
def probe(ros_domain: int) -> Iterator[TopicProbe]:
    """A TopicProbe on the test's domain."""
    p = TopicProbe(ros_domain)
    try:
        yield p
    finally:
        p.close()
