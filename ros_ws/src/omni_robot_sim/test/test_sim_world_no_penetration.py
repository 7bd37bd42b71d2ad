"""Property: whatever the commands, the base and its load never overlap walls, boxes or objects.

The check is independent of pybullet: the planning core's planar geometry (disk-to-rectangle
distance, rectangle overlap) on the scenario's rectangles.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omni_robot_sim.config import SimConfig
from omni_robot_sim.world import SimWorld
from subgoal_common.geometry import point_rect_distance, rect_corners, rects_overlap
from subgoal_common.scenario import Scenario, load_scenario

FIELD3 = load_scenario("field3")
TOL = 1.5e-4  # m; the simulator allows resting contact and 1e-4 m of numerical penetration

command = st.tuples(
    st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-1.5, 1.5), st.integers(5, 80)
)  # vx, vy, wz, steps


def static_rects(scen: Scenario) -> np.ndarray:
    w, h, t = scen.width, scen.height, 0.1
    boxes = [(-t, -t, t, h + 2 * t), (w, -t, t, h + 2 * t), (0, -t, w, t), (0, h, w, t)]
    boxes += [(b.x, b.y, b.width, b.height) for b in scen.obstacles]
    poses = np.array([(x + 0.5 * bw, y + 0.5 * bh, 0.0) for x, y, bw, bh in boxes])
    sizes = np.array([(bw, bh) for _, _, bw, bh in boxes])
    return rect_corners(poses, sizes)


def check(world: SimWorld, statics: np.ndarray) -> None:
    scen = world.scenario
    robot = world.robot_pose
    poses = world.object_poses()
    others = {oid: rect_corners(p, scen.sizes()[scen.index(oid)]) for oid, p in poses.items() if oid != world.lifted}
    rects = np.concatenate([statics, np.array(list(others.values())).reshape(-1, 4, 2)])
    gap = point_rect_distance(robot[None, :2], rects).min()
    assert gap >= scen.robot_radius - TOL, f"robot at {robot} within {gap:.4f} m of an obstacle"
    if world.lifted is not None:
        shrunk = rect_corners(poses[world.lifted], scen.sizes()[scen.index(world.lifted)] - 2 * TOL)
        assert not rects_overlap(shrunk[None], rects).any(), f"load {world.lifted} at {poses[world.lifted]} overlaps"


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(command, min_size=1, max_size=10), st.sampled_from([None, "A", "B", "C"]))
def test_no_command_sequence_makes_the_base_or_its_load_overlap_anything(
    commands: list[tuple[float, float, float, int]], carry: str | None
) -> None:
    statics = static_rects(FIELD3)
    with SimWorld(FIELD3, SimConfig(laser_noise=0.0)) as w:
        if carry is not None:
            assert w.teleport_robot(tuple(w.holding_pose(carry)))
            assert w.lift().ok
        check(w, statics)
        for vx, vy, wz, steps in commands:
            for _ in range(steps):
                w.set_command(vx, vy, wz)
                w.step()
                check(w, statics)
