"""The column renderer draws the images TinyRenderer draws (it is the default camera because it is faster)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest
import zxingcpp
from omni_robot_sim.config import SimConfig
from omni_robot_sim.world import SimWorld
from subgoal_common.scenario import Scenario

MakeWorld = Callable[..., SimWorld]
MakeScenario = Callable[..., Scenario]


def agreement(a: np.ndarray, b: np.ndarray) -> tuple[float, int]:
    """(fraction of identical pixels, largest channel difference)."""
    diff = np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2)
    return float((diff == 0).mean()), int(diff.max())


def free_poses(w: SimWorld, n: int, seed: int) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    out: list[tuple[float, float, float]] = []
    while len(out) < n:
        pose = (
            float(rng.uniform(0.2, w.scenario.width - 0.2)),
            float(rng.uniform(0.2, w.scenario.height - 0.2)),
            float(rng.uniform(-math.pi, math.pi)),
        )
        if w.teleport_robot(pose):
            out.append(pose)
    return out


def test_default_camera_is_the_column_renderer() -> None:
    assert SimConfig().camera_renderer == "columns"


def test_same_images_as_tinyrenderer_all_over_field3(make_world: MakeWorld, field3: Scenario) -> None:
    w = make_world(field3)
    worst = 1.0
    for pose in free_poses(w, 25, seed=5):
        same, _ = agreement(w.render_tiny(pose), w.render_columns(pose))
        worst = min(worst, same)
    assert worst >= 0.999  # at most a few edge pixels of a frame differ


def test_same_images_close_to_turned_textured_faces(make_world: MakeWorld, open_scenario: MakeScenario) -> None:
    scen = open_scenario(
        field={"width": 4.0, "height": 4.0},
        robot={"radius": 0.2, "start": [0.4, 0.4, 0.0]},
        objects=[
            {
                "id": "Q",
                "size": [0.4, 0.3],
                "start": [2.0, 2.0, 0.3],
                "goal": [1.0, 3.0, 0.5],
                "holding": [-0.45, 0.0, 0.0],
            }
        ],
    )
    w = make_world(scen)
    for face in range(4):
        a = 0.3 + face * math.pi / 2
        off = 0.2 if face % 2 == 0 else 0.15
        for dist, skew in ((0.3, 0.0), (0.6, 0.4), (1.0, -0.3)):
            eye = (2.0 + (off + dist) * math.cos(a), 2.0 + (off + dist) * math.sin(a), a + math.pi + skew)
            tiny, cols = w.render_tiny(eye), w.render_columns(eye)
            same, _ = agreement(tiny, cols)
            assert same >= 0.999, (face, dist, skew, same)
            assert [r.text for r in zxingcpp.read_barcodes(tiny)] == [r.text for r in zxingcpp.read_barcodes(cols)]


def test_same_images_while_carrying_an_object(make_world: MakeWorld, field3: Scenario) -> None:
    w = make_world(field3)
    assert w.teleport_robot(tuple(w.holding_pose("B")))
    assert w.lift().ok
    for _ in range(60):  # turn a little with B on the lift: B fills most of the frame
        w.set_command(0.0, 0.0, 0.5)
        w.step()
    pose = w.robot_pose
    same, _ = agreement(w.render_tiny(pose), w.render_columns(pose))
    assert same >= 0.999
    assert (w.render_columns(pose) != 255).mean() > 0.8  # B's face 2, 0.25 m ahead


def test_columns_needs_the_camera_below_every_top(field3: Scenario) -> None:
    problems = replace(SimConfig(), camera_height=0.26).validate()
    assert any("camera_height" in p and "tinyrenderer" in p for p in problems)
    assert replace(SimConfig(), camera_height=0.26, camera_renderer="tinyrenderer").validate() == []
    with pytest.raises(ValueError, match="camera_renderer"):
        SimWorld(field3, replace(SimConfig(), camera_renderer="opengl"))
