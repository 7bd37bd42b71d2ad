"""Test levels (docs/testing.md): every test gets exactly one of the markers unit, node, subgraph, graph, tools.

An explicit marker (a module's `pytestmark` or a test's own) wins. Otherwise the level comes from where the
test lives and what it uses: a test that asks for a ROS domain (the `ros_domain` fixture, also through
`launch` and `probe`) is a node test; a test in a package's `test/` folder is a unit test; any other test
under `tests/` is a tools test.

With SUBGOAL_NO_DDS=1 (`make unit`) nothing may start DDS: initialising an rclpy Context, or asking for a
ROS domain, fails the test with a line saying so, and ROS_DOMAIN_ID is set out of DDS's range (0-232) so that
a process a test starts dies at its first node instead of joining a domain. That is how `make unit` proves it
needs no middleware.
"""
from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

LEVELS: dict[str, str] = {
    "unit": "in-process tests of ROS-free code: no DDS, no node process (make unit runs only these)",
    "node": "one node, in this process on a private rclpy Context or as a process, driven by test doubles",
    "subgraph": "several real node processes together, not the whole graph",
    "graph": "the whole node graph (sim, driver, perception, explorer, executive, recorder)",
    "tools": "repository checks: layering, packaging, docs, ruff and mypy",
}
NO_DDS_ENV = "SUBGOAL_NO_DDS"
DDS_FIXTURES = frozenset({"ros_domain"})
# Fast DDS refuses domain ids above 232 ("Calculated port number is too high"): a node started with this
# one fails at once, before it sends anything
NO_DDS_DOMAIN_ID = "999"


def no_dds() -> bool:
    """True in `make unit`: nothing may touch DDS."""
    return os.environ.get(NO_DDS_ENV, "") not in ("", "0")


def default_level(path: Path, fixturenames: list[str]) -> str:
    """The level of a test that names none: from the fixtures it uses and where it lives."""
    if DDS_FIXTURES & set(fixturenames):
        return "node"
    if path.parent.name == "test" and (path.parent.parent / "package.xml").is_file():
        return "unit"
    return "tools"


def pytest_configure(config: pytest.Config) -> None:
    for name, doc in LEVELS.items():
        config.addinivalue_line("markers", f"{name}: {doc}")
    if no_dds():
        os.environ["ROS_DOMAIN_ID"] = NO_DDS_DOMAIN_ID


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        named = [m.name for m in item.iter_markers() if m.name in LEVELS]
        if len(set(named)) > 1:
            raise pytest.UsageError(f"{item.nodeid}: more than one test level: {sorted(set(named))}")
        if not named:
            fixtures: list[str] = list(getattr(item, "fixturenames", []))
            item.add_marker(getattr(pytest.mark, default_level(Path(str(item.path)), fixtures)))


class DdsForbiddenError(RuntimeError):
    """A test in `make unit` tried to start DDS."""


@pytest.fixture(autouse=True)
def _no_dds_in_unit_mode(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """In SUBGOAL_NO_DDS mode, any rclpy Context initialisation fails the test at once."""
    if not no_dds():
        yield
        return
    if DDS_FIXTURES & set(request.fixturenames):
        pytest.fail(f"{NO_DDS_ENV}=1: {request.node.nodeid} asks for a ROS domain; it is not a unit test",
                    pytrace=False)
    try:
        from rclpy.context import Context
    except ImportError:  # no rclpy at all: nothing can start DDS
        yield
        return

    def forbidden(*_args: Any, **_kwargs: Any) -> None:
        raise DdsForbiddenError(f"{NO_DDS_ENV}=1: {request.node.nodeid} initialises rclpy (DDS); "
                                "it is not a unit test: mark it node/subgraph/graph")

    monkeypatch.setattr(Context, "init", forbidden)
    yield
