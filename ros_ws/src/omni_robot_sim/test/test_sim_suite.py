"""Every built-in scenario (the suite of issue 16 included) loads into the simulator: the robot
stands where the scenario says, free, the objects stay put when nothing moves, the laser sees the
objects and the map marks the obstacles."""
from __future__ import annotations

import numpy as np
import pytest
from omni_robot_sim.world import SimWorld
from subgoal_common.geometry import point_rect_distance, rect_corners
from subgoal_common.scenario import builtin_names, load_scenario


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_scenario_runs_in_the_simulator(name: str) -> None:
    scen = load_scenario(name)
    world = SimWorld(scen)
    try:
        for _ in range(20):  # 20 physics steps standing still
            world.step()
        assert np.allclose(world.robot_pose, scen.robot_start, atol=1e-3)
        poses = world.object_poses()
        assert set(poses) == set(scen.object_ids)
        for obj in scen.objects:
            assert np.allclose(poses[obj.id], obj.start, atol=1e-3)
        corners = rect_corners(np.array([poses[i] for i in scen.object_ids]), scen.sizes())
        assert point_rect_distance(world.robot_pose[None, :2], corners).min() >= scen.robot_radius - 1e-4
        occ = world.occupancy()
        assert occ.shape == (round(scen.height / scen.cell), round(scen.width / scen.cell))
        assert bool((occ > 0).any()) == bool(scen.obstacles)
        scan = world.scan()
        assert np.isfinite(np.asarray(scan.ranges)).any()
    finally:
        world.close()
