"""`/robot_pose` at `pose_rate`: which odometry stamps pass (rates.StampRate, no node)."""

from __future__ import annotations

import itertools

from omni_robot_driver.params import defaults, parse_params
from omni_robot_driver.rates import StampRate

MS = 1_000_000


def passed(rate: StampRate, stamps_ms: list[int]) -> list[int]:
    return [t for t in stamps_ms if rate.due(t * MS)]


def test_50_hz_odometry_at_20_hz_passes_20_per_second_never_two_within_40_ms() -> None:
    out = passed(StampRate(20.0), list(range(0, 10_001, 20)))
    assert out[0] == 0
    assert len(out) == 201  # 10 s at 20 Hz, both ends
    gaps = {b - a for a, b in itertools.pairwise(out)}
    assert gaps <= {40, 60}


def test_rate_zero_passes_every_message() -> None:
    assert passed(StampRate(0.0), [0, 1, 2, 20, 40]) == [0, 1, 2, 20, 40]


def test_a_rate_above_the_stream_passes_every_message() -> None:
    assert passed(StampRate(100.0), list(range(0, 200, 20))) == list(range(0, 200, 20))


def test_a_stream_that_pauses_is_not_made_up_for() -> None:
    assert passed(StampRate(20.0), [0, 20, 40, 60, 500, 520, 540, 560]) == [0, 60, 500, 560]


def test_a_clock_going_back_starts_the_slots_again() -> None:
    assert passed(StampRate(20.0), [0, 20, 40, 60, 10, 30, 50, 70, 90]) == [0, 60, 10, 70]


def test_pose_rate_default_and_range() -> None:
    assert parse_params(defaults()).pose_rate == 20.0
    assert parse_params({**defaults(), "pose_rate": 0.0}).pose_rate == 0.0
