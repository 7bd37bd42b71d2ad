"""The explorer's parameters: defaults, ranges and errors (no ROS)."""
from __future__ import annotations

import math

import pytest
from subgoal_common.errors import InputError
from subgoal_planner.exploration.params import defaults, parse_start_pose, validate
from subgoal_planner.exploration.planner import CoverMethod


def test_parameters_defaults_and_errors() -> None:
    cfg = validate(defaults())
    assert cfg.start_pose is None and cfg.mission.sensing_radius == 0.8 and cfg.mission.approach_distance == 0.6
    assert cfg.mission.cover_method is CoverMethod.LATTICE
    cfg = validate({"sensing_radius": 1, "cover_method": "greedy"}, [0, 1])
    assert cfg.mission.sensing_radius == 1.0 and cfg.start_pose == (0.0, 1.0, 0.0)
    assert cfg.mission.cover_method is CoverMethod.GREEDY
    cases: list[tuple[dict[str, object], object, str]] = [
        ({"sensing_radius": 0.0}, None, "sensing_radius"),
        ({"dwell_s": "1"}, None, "dwell_s = .1.: must be a number"),
        ({"approach_attempts": 1.5}, None, "approach_attempts = 1.5: must be an integer"),
        ({"prune_along_path": 1}, None, "prune_along_path = 1: must be true or false"),
        ({"plan_margin": 0.9}, None, "plan_margin"),
        ({"goal_timeout_s": math.inf}, None, "finite"),
        ({"bogus": 1}, None, "unknown parameter"),
        ({}, [1.0, math.nan, 0.0], "start_pose"),
        ({}, "0,0,0", "start_pose"),
    ]
    for values, start, msg in cases:
        with pytest.raises(InputError, match=msg):
            validate(values, start)
    assert parse_start_pose(None) is None
