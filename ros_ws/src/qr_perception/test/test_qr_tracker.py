"""The recognized set: one entry per id across faces, averaging, moves, conflicts; candidates."""

from __future__ import annotations

import math

import pytest
from qr_perception.geometry import Pose2D, angle_diff, face_pose, object_from_face
from qr_perception.reflectors import Cluster
from qr_perception.tracker import CandidateParams, CandidateTracker, ObjectTracker
from subgoal_common.payload import Payload

SIZE = (0.4, 0.3)


def payload(face: int, oid: str = "A", size: tuple[float, float] = SIZE) -> Payload:
    return Payload(oid, face, size, (2.0, 1.0, 0.5), (-0.45, 0.0, 0.0))


def test_face_geometry_round_trip() -> None:
    obj = Pose2D(1.0, 2.0, 0.7)
    for f in range(4):
        fp = face_pose(obj, f, SIZE)
        back = object_from_face(fp, f, SIZE)
        assert (back.x, back.y) == pytest.approx((obj.x, obj.y))
        assert abs(angle_diff(back.yaw, obj.yaw)) < 1e-12
    # face 0 of an unrotated box is at +x, half the x size away, normal +x
    assert face_pose(Pose2D(0, 0, 0), 0, SIZE) == Pose2D(0.2, 0.0, 0.0)
    fp1 = face_pose(Pose2D(0, 0, 0), 1, SIZE)
    assert (fp1.x, fp1.y, fp1.yaw) == pytest.approx((0.0, 0.15, math.pi / 2))


def test_two_faces_of_one_object_are_one_entry_with_both_faces() -> None:
    t = ObjectTracker()
    assert t.observe(payload(0), Pose2D(1.0, 1.0, 0.1), 1.0, 1.0) == "new"
    assert t.observe(payload(1), Pose2D(1.02, 1.0, 0.12), 1.0, 2.0) == "updated"
    assert t.observe(payload(3), Pose2D(1.01, 0.99, 0.11), 1.0, 3.0) == "updated"
    assert list(t.objects) == ["A"]
    obj = t.objects["A"]
    assert obj.faces == {0, 1, 3}
    assert obj.seen == 3
    assert (obj.pose.x, obj.pose.y, obj.pose.yaw) == pytest.approx((1.01, 0.99 + 0.01 * 2 / 3, 0.11), abs=1e-9)


def test_weighted_average_and_yaw_across_pi() -> None:
    t = ObjectTracker()
    t.observe(payload(0), Pose2D(0.0, 0.0, math.pi - 0.05), 1.0, 0.0)
    t.observe(payload(0), Pose2D(0.04, 0.0, -math.pi + 0.05), 3.0, 1.0)
    obj = t.objects["A"]
    assert obj.pose.x == pytest.approx(0.03)
    assert abs(angle_diff(obj.pose.yaw, -math.pi + 0.025)) < 1e-9  # averaged on the circle, not to 0


def test_weight_cap_keeps_the_estimate_responsive() -> None:
    t = ObjectTracker()
    for _ in range(100):
        t.observe(payload(0), Pose2D(0.0, 0.0, 0.0), 1.0, 0.0)
    t.observe(payload(0), Pose2D(0.05, 0.0, 0.0), 1.0, 0.0)
    assert t.objects["A"].pose.x == pytest.approx(0.05 / 11)  # weight capped at 10


def test_two_consecutive_far_sightings_mean_the_object_was_moved() -> None:
    t = ObjectTracker()
    t.observe(payload(0), Pose2D(0.0, 0.0, 0.0), 1.0, 0.0)
    assert t.observe(payload(2), Pose2D(1.0, 0.0, 0.0), 1.0, 1.0) == "pending"
    assert t.objects["A"].pose == Pose2D(0.0, 0.0, 0.0)  # one far sighting changes nothing
    assert t.objects["A"].pose_stamp == 0.0 and t.objects["A"].last_stamp == 1.0  # nor the pose's stamp
    assert t.observe(payload(2), Pose2D(1.01, 0.0, 0.0), 1.0, 1.1) == "moved"
    assert t.objects["A"].pose == Pose2D(1.01, 0.0, 0.0) and t.objects["A"].pose_stamp == 1.1
    assert t.observe(payload(2), Pose2D(1.01, 0.0, 0.5), 1.0, 1.2) == "pending"  # turned by > 12 deg
    assert t.observe(payload(2), Pose2D(1.01, 0.0, 0.5), 1.0, 1.3) == "moved"


def test_a_single_outlier_is_ignored_and_forgotten() -> None:
    t = ObjectTracker()
    t.observe(payload(0), Pose2D(0.0, 0.0, 0.0), 1.0, 0.0)
    assert t.observe(payload(0), Pose2D(0.5, 0.0, 0.0), 1.0, 0.1) == "pending"
    assert t.observe(payload(0), Pose2D(0.01, 0.0, 0.0), 1.0, 0.2) == "updated"  # clears the pending one
    assert t.observe(payload(0), Pose2D(0.5, 0.0, 0.0), 1.0, 0.3) == "pending"
    assert t.objects["A"].pose.x == pytest.approx(0.005)


def test_a_carried_object_is_followed() -> None:
    t = ObjectTracker()
    x = 0.0
    t.observe(payload(2), Pose2D(x, 0.0, 0.0), 1.0, 0.0)
    for k in range(1, 200):  # carried at 0.2 m/s, a sighting at 15 Hz
        x = 0.2 * k / 15.0
        t.observe(payload(2), Pose2D(x, 0.0, 0.0), 1.0, k / 15.0)
        assert abs(t.objects["A"].pose.x - x) <= 0.08 + 0.02
    for k in range(30):  # set down: the estimate settles on where it is
        t.observe(payload(2), Pose2D(x, 0.0, 0.0), 1.0, 20.0 + k)
    assert t.objects["A"].pose.x == pytest.approx(x, abs=0.005)


def test_a_contradicting_payload_for_a_known_id_is_refused() -> None:
    t = ObjectTracker()
    t.observe(payload(0), Pose2D(0.0, 0.0, 0.0), 1.0, 0.0)
    v = t.version
    assert t.observe(payload(1, size=(0.5, 0.3)), Pose2D(0.0, 0.0, 0.0), 1.0, 1.0) == "conflict"
    other = Payload("A", 1, SIZE, (0.1, 1.0, 0.5), (-0.45, 0.0, 0.0))
    assert t.observe(other, Pose2D(0.0, 0.0, 0.0), 1.0, 1.0) == "conflict"
    assert t.version == v and t.objects["A"].faces == {0}
    assert t.observe(payload(1), Pose2D(float("nan"), 0.0, 0.0), 1.0, 1.0) == "invalid"


def test_distinct_ids_are_distinct_objects_with_stable_indices() -> None:
    t = ObjectTracker()
    t.observe(payload(0, "A"), Pose2D(0.0, 0.0, 0.0), 1.0, 0.0)
    t.observe(payload(0, "B"), Pose2D(1.0, 0.0, 0.0), 1.0, 0.0)
    t.observe(payload(2, "A"), Pose2D(0.0, 0.0, 0.0), 1.0, 0.0)
    assert [(o.payload.id, o.index) for o in t.objects.values()] == [("A", 0), ("B", 1)]


def cl(x: float, y: float) -> Cluster:
    return Cluster(x, y, 0.0, True, 0.05, 8)


ROBOT = Pose2D(0.0, 0.0, 0.0)
FOV = (-2.35, 2.35)


def test_candidates_merge_need_two_hits_and_are_dropped_when_identified() -> None:
    objs = ObjectTracker()
    c = CandidateTracker(CandidateParams(min_hits=2))
    c.update([cl(0.5, 0.0)], objs, ROBOT, 0.8, FOV, 0.0)
    assert c.published() == []
    c.update([cl(0.51, 0.01), cl(0.3, 0.4)], objs, ROBOT, 0.8, FOV, 0.1)
    pub = c.published()
    assert len(pub) == 1 and pub[0].x == pytest.approx(0.505) and pub[0].hits == 2
    assert len(c.candidates) == 2
    # the object whose face 2 (-x) carries the strip at (0.505, 0.005) is recognized
    objs.observe(payload(2), Pose2D(0.705, 0.005, 0.0), 1.0, 0.2)
    c.drop_known(objs)
    assert [(round(k.x, 2), round(k.y, 2)) for k in c.candidates] == [(0.3, 0.4)]
    # and a cluster on another face of the known object is not a new candidate
    c.update([cl(0.705, 0.155)], objs, ROBOT, 0.8, FOV, 0.3)
    assert [(round(k.x, 2), round(k.y, 2)) for k in c.candidates] == [(0.3, 0.4)]


def test_candidates_in_view_but_unseen_are_forgotten_out_of_view_kept() -> None:
    objs = ObjectTracker()
    c = CandidateTracker(CandidateParams(min_hits=1, miss_limit=3))
    c.update([cl(0.5, 0.0), cl(-0.6, 0.0)], objs, ROBOT, 0.8, FOV, 0.0)  # the second is behind (out of FOV)
    for k in range(2):
        c.update([], objs, ROBOT, 0.8, FOV, 0.1 * k)
        assert len(c.candidates) == 2
    c.update([], objs, ROBOT, 0.8, FOV, 0.5)
    assert [(k.x, k.y) for k in c.candidates] == [(-0.6, 0.0)]
    far = Pose2D(5.0, 5.0, 0.0)  # robot away: nothing is in view, nothing forgotten
    for _ in range(10):
        c.update([], objs, far, 0.8, FOV, 1.0)
    assert len(c.candidates) == 1


def test_the_recognized_set_survives_a_restart_through_its_state() -> None:
    """A restarted perception node reads the objects back (payloads checked again as if read)."""
    import json

    from subgoal_common.payload import FieldBounds
    from subgoal_common.statefile import StateError

    t = ObjectTracker()
    t.observe(payload(0), Pose2D(1.0, 1.0, 0.1), 1.0, 1.0)
    t.observe(payload(1), Pose2D(1.02, 1.0, 0.12), 0.2, 2.0)
    t.observe(payload(2, "B"), Pose2D(2.0, 0.5, -1.0), 1.0, 3.0)
    state = json.loads(json.dumps(t.to_state()))  # what the state file holds
    fresh = ObjectTracker()
    assert fresh.restore(state, FieldBounds(3.0, 3.0)) == ["A", "B"]
    for oid in ("A", "B"):
        a, b = t.objects[oid], fresh.objects[oid]
        assert (b.payload, b.pose, b.weight, b.faces, b.seen, b.index) == (a.payload, a.pose, a.weight, a.faces,
                                                                           a.seen, a.index)
    assert fresh.version > 0  # published again at once
    # later sightings fuse with the restored estimate, as before the restart
    assert fresh.observe(payload(0), Pose2D(1.01, 1.0, 0.1), 1.0, 4.0) == "updated"
    # a state whose payload a code could not carry (target outside the field) is refused whole
    bad = json.loads(json.dumps(state))
    bad["objects"][1]["payload"] = bad["objects"][1]["payload"].replace('"target":[2.0', '"target":[9.0')
    other = ObjectTracker()
    with pytest.raises(StateError, match=r"objects\[1\]\.payload"):
        other.restore(bad, FieldBounds(3.0, 3.0))
    assert other.objects == {}
