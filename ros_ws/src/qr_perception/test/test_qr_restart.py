"""Perception's recognized set back from the executive's copy of /objects (`qr_perception.restart`)."""
from __future__ import annotations

import json

import pytest
from builtin_interfaces.msg import Time
from qr_perception.conversions import objects_to_markers
from qr_perception.geometry import Pose2D
from qr_perception.restart import state_from_objects
from qr_perception.tracker import ObjectTracker, TrackedObject
from subgoal_common.payload import Payload
from subgoal_common.statefile import StateError


def _objects() -> list[TrackedObject]:
    return [TrackedObject(Payload("A", 1, (0.4, 0.3), (2.75, 1.675, 0.0), (-0.45, 0.0, 0.0)), Pose2D(1.2, 0.6, 0.3),
                          4.0, 0, {1, 2}, 6, 30.0, pose_stamp=30.0),
            TrackedObject(Payload("B", 0, (0.3, 0.3), (0.5, 1.6, 1.57), (0.0, -0.4, 1.57)), Pose2D(2.0, 1.0, 0.0),
                          1.0, 3, {0}, 1, 31.0, pose_stamp=31.0)]


def test_the_kept_objects_come_back_with_their_pose_payload_faces_and_index() -> None:
    msg = objects_to_markers(_objects(), "map", Time(), 0.25)
    tracker = ObjectTracker()
    assert tracker.restore(state_from_objects(msg, max_weight=5.0)) == ["A", "B"]
    a, b = tracker.objects["A"], tracker.objects["B"]
    assert (a.pose.x, a.pose.y, a.pose.yaw) == pytest.approx((1.2, 0.6, 0.3))
    assert a.payload.target == (2.75, 1.675, 0.0) and a.payload.holding == (-0.45, 0.0, 0.0)
    assert a.faces == {1, 2} and a.seen == 6 and a.weight == 5.0  # sightings, capped at max_weight
    assert b.index == 3 and b.weight == 1.0 and b.pose_stamp == pytest.approx(31.0)


def test_an_empty_copy_restores_nothing() -> None:
    assert ObjectTracker().restore(state_from_objects(objects_to_markers([], "map", Time(), 0.25), 10.0)) == []


def test_a_copy_without_its_objects_info_is_refused() -> None:
    msg = objects_to_markers(_objects(), "map", Time(), 0.25)
    msg.markers = [m for m in msg.markers if m.ns != "objects_info"]
    with pytest.raises(StateError, match="objects_info"):
        state_from_objects(msg, 10.0)


def test_a_copy_with_a_size_that_is_not_numbers_is_refused_not_a_traceback() -> None:
    msg = objects_to_markers(_objects(), "map", Time(), 0.25)
    info = next(m for m in msg.markers if m.ns == "objects_info")  # one marker per object: A's
    doc = json.loads(info.text)
    assert doc["id"] == "A"
    doc["size"] = ["wide", 0.3]
    info.text = json.dumps(doc)
    with pytest.raises(StateError, match="size is not 2 numbers"):
        state_from_objects(msg, 10.0)
