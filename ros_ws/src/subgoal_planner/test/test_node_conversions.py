"""The executive's reading of perception's /objects (nodes.conversions), on hand-made markers."""
from __future__ import annotations

import json
import math

import pytest
from subgoal_planner.nodes.conversions import ConversionError, objects_from_markers, pose_msg
from visualization_msgs.msg import Marker, MarkerArray


def objects(**extra: object) -> MarkerArray:
    cube = Marker(ns="objects", id=0, type=Marker.CUBE, action=Marker.ADD, text="A")
    cube.header.frame_id = "map"
    cube.pose = pose_msg(1.0, 2.0, 0.5, 0.125)
    text = Marker(ns="objects_info", id=0, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD)
    text.text = json.dumps({"id": "A", "target": [2.0, 3.0, 0.0], "holding": [-0.45, 0.0, 0.0], "size": [0.4, 0.3],
                            "faces": [0], "seen": 3, **extra})
    return MarkerArray(markers=[cube, text])


def test_the_stamp_of_the_estimate_is_read_when_given() -> None:
    (obj,) = objects_from_markers(objects(stamp=12.5))
    assert obj.id == "A" and obj.stamp == 12.5 and obj.pose[2] == pytest.approx(0.5)
    (old,) = objects_from_markers(objects())  # a perception without stamps: unknown, not 0
    assert old.stamp is None


@pytest.mark.parametrize("bad", ["soon", math.nan, [1.0]])
def test_a_bad_stamp_rejects_the_message(bad: object) -> None:
    with pytest.raises(ConversionError, match="object"):
        objects_from_markers(objects(stamp=bad))
