"""Fixtures of the simulator and driver unit tests: small hand-made scenarios and worlds (SimWorld)."""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import pytest
from omni_robot_sim.config import SimConfig
from omni_robot_sim.world import SimWorld
from subgoal_common.scenario import Scenario, load_scenario, scenario_from_mapping

# A 3 m x 2 m walled field, no static obstacles, one object X; the robot starts at (1.0, 0.8).
OPEN_FIELD: dict[str, Any] = {
    "name": "open",
    "field": {"width": 3.0, "height": 2.0},
    "cell": 0.05,
    "robot": {"radius": 0.2, "start": [1.0, 0.8, 0.0]},
    "obstacles": [],
    "objects": [
        {"id": "X", "size": [0.4, 0.3], "start": [2.4, 1.6, 0.0], "goal": [2.4, 0.4, 0.0], "holding": [-0.45, 0.0, 0.0]}
    ],
}


def open_field(**changes: Any) -> Scenario:
    """OPEN_FIELD with top-level keys replaced (e.g. objects=[...], robot={...})."""
    data = copy.deepcopy(OPEN_FIELD)
    data.update(copy.deepcopy(changes))
    return scenario_from_mapping(data, source="test:open")


@pytest.fixture
def open_scenario() -> Callable[..., Scenario]:
    """open_scenario(**changes) -> OPEN_FIELD with top-level keys replaced."""
    return open_field


@pytest.fixture
def make_world() -> Iterator[Callable[..., SimWorld]]:
    """make_world(scenario=None, **config_overrides) -> SimWorld, closed after the test."""
    worlds: list[SimWorld] = []

    def make(scenario: Scenario | None = None, **overrides: Any) -> SimWorld:
        world = SimWorld(scenario if scenario is not None else open_field(), replace(SimConfig(), **overrides))
        worlds.append(world)
        return world

    yield make
    for w in worlds:
        w.close()


@pytest.fixture(scope="module")
def field3() -> Scenario:
    return load_scenario("field3")
