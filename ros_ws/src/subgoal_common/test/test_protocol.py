"""The JSON strings of the node graph (driver status, executive state, exploration milestones), no ROS."""
from __future__ import annotations

import json
import math

import pytest
from subgoal_common.protocol import (
    DriverState,
    Milestone,
    MilestoneTracker,
    ProtocolError,
    ns_to_stamp_text,
    parse_driver_status,
    parse_executive_state,
    same_stamp,
    stamp_to_ns,
)


@pytest.mark.parametrize(("value", "ns"), [
    ("12.000000345", 12_000_000_345), ("0.500000000", 500_000_000), ("12.5", 12_500_000_000), (12.5, 12_500_000_000),
    (3, 3_000_000_000), ({"sec": 4, "nanosec": 7}, 4_000_000_007), ("x", None), (None, None), (True, None),
    (float("nan"), None), ({"sec": "4"}, None),
])
def test_goal_stamps_in_every_form_the_driver_may_write(value: object, ns: int | None) -> None:
    assert stamp_to_ns(value) == ns


def test_stamp_text_round_trips_and_matches_within_a_microsecond() -> None:
    ns = 1_797_162_024_623_456_789
    assert ns_to_stamp_text(ns) == "1797162024.623456789"
    assert stamp_to_ns(ns_to_stamp_text(ns)) == ns
    assert same_stamp(ns, ns + 999) and not same_stamp(ns, ns + 2000) and not same_stamp(None, ns)


def test_driver_status_parsing() -> None:
    st = parse_driver_status(json.dumps({"goal": "5.000000001", "state": "blocked", "remaining_m": 1.5,
                                         "message": "no path"}))
    assert (st.goal_ns, st.state, st.remaining_m, st.message) == (5_000_000_001, DriverState.BLOCKED, 1.5, "no path")
    st = parse_driver_status('{"state": "active"}')
    assert st.goal_ns is None and math.isnan(st.remaining_m)
    for bad in ("", "[1]", "{", '{"state": "flying"}', '{"goal": "1.0"}'):
        with pytest.raises(ProtocolError):
            parse_driver_status(bad)


def test_executive_state_parsing() -> None:
    assert parse_executive_state('{"state": "busy", "recognized": ["A"]}') == "busy"
    for bad in ("busy", '{"state": ""}', '{"state": 3}', "[]"):
        with pytest.raises(ProtocolError):
            parse_executive_state(bad)


def test_milestones_of_a_mission_with_interruptions_and_a_second_return() -> None:
    tracker = MilestoneTracker()
    states = ["waiting", "waiting", "exploring", "approaching", "waiting", "exploring", "returning", "waiting",
              "returning", "done", "done", "approaching", "returning", "done"]
    got = [(i, m) for i, s in enumerate(states) for m in tracker.update(s)]
    # started once (the first non-waiting state), returning once (the first), returned at every
    # change into done
    assert got == [(2, Milestone.STARTED), (6, Milestone.RETURNING), (9, Milestone.RETURNED),
                   (13, Milestone.RETURNED)]
    # straight from waiting to done (a field already covered): both at once, in that order
    assert MilestoneTracker().update("done") == [Milestone.STARTED, Milestone.RETURNED]
    assert [m.value for m in Milestone] == ["exploration_started", "returning", "returned"]
