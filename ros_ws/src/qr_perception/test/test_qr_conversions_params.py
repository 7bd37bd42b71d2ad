"""Message conversions (both directions, hostile fields) and parameter validation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from qr_perception import conversions as conv
from qr_perception.geometry import Pose2D, angle_diff
from qr_perception.params import SPECS, defaults, validate
from qr_perception.synth import CameraSpec
from qr_perception.tracker import Candidate, TrackedObject
from subgoal_common.errors import InputError
from subgoal_common.payload import Payload

STAMP = conv.sec_to_stamp(12.5)


@given(st.floats(0.0, 1e9))
def test_stamps_round_trip(t: float) -> None:
    s = conv.sec_to_stamp(t)
    assert 0 <= s.nanosec < 1_000_000_000
    assert conv.stamp_sec(s) == pytest.approx(t, abs=2e-9 * max(1.0, t))


def test_images_of_every_accepted_encoding_give_the_same_gray() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    g_rgb = conv.image_to_gray(conv.image_to_msg(rgb, STAMP))
    g_bgr = conv.image_to_gray(conv.image_to_msg(np.ascontiguousarray(rgb[..., ::-1]), STAMP, encoding="bgr8"))
    assert np.array_equal(g_rgb, g_bgr) and g_rgb.shape == (48, 64)
    mono = conv.image_to_gray(conv.image_to_msg(g_rgb, STAMP, encoding="mono8"))
    assert np.array_equal(mono, g_rgb)


def test_row_padding_is_respected() -> None:
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[:, :, 1] = 200
    msg = conv.image_to_msg(rgb, STAMP)
    padded = np.zeros((4, 5 * 3 + 3), np.uint8)
    padded[:, :15] = rgb.reshape(4, 15)
    padded[:, 15:] = 255  # junk in the padding
    msg.step = 18
    msg.data = padded.tobytes()
    g = conv.image_to_gray(msg)
    assert g.shape == (4, 5) and np.all(g == g[0, 0])


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"encoding": "16UC1"}, "encoding"),
        ({"encoding": "RGB8"}, "encoding"),
        ({"encoding": ""}, "encoding"),
        ({"width": 0}, "size"),
        ({"height": 100000}, "size"),
        ({"step": 10}, "size"),
        ({"data": b"\x00" * 7}, "size"),
    ],
)
def test_bad_images_are_input_errors(change: dict[str, object], reason: str) -> None:
    msg = conv.image_to_msg(np.zeros((8, 8, 3), np.uint8), STAMP)
    for k, v in change.items():
        setattr(msg, k, v)
    with pytest.raises(conv.InputError) as info:
        conv.image_to_gray(msg)
    assert info.value.kind == reason


def test_image_must_match_camera_info() -> None:
    msg = conv.image_to_msg(np.zeros((8, 8, 3), np.uint8), STAMP)
    with pytest.raises(conv.InputError, match="camera_info"):
        conv.image_to_gray(msg, (640, 480))


def test_camera_info_parsed_and_checked() -> None:
    cam = CameraSpec()
    msg = conv.camera_info_msg(cam.k(), 640, 480, STAMP)
    model = conv.camera_from_msg(msg)
    assert np.allclose(model.k, cam.k()) and (model.width, model.height) == (640, 480)
    for field, value in (("k", [0.0] * 9), ("k", [math.nan] * 9), ("width", 0), ("d", [math.inf] * 5)):
        bad = conv.camera_info_msg(cam.k(), 640, 480, STAMP)
        setattr(bad, field, value)
        with pytest.raises(conv.InputError):
            conv.camera_from_msg(bad)
    odd = conv.camera_info_msg(cam.k(), 640, 480, STAMP)
    odd.d = [0.1, 0.0, 0.0, 0.0, 0.0]
    odd.distortion_model = "equidistant"
    with pytest.raises(conv.InputError, match="unsupported"):
        conv.camera_from_msg(odd)


def test_map_bounds() -> None:
    b = conv.bounds_from_map(conv.map_msg(2.7, 3.5, 0.05, STAMP))
    assert (b.width, b.height) == pytest.approx((2.7, 3.5))
    m = conv.map_msg(2.7, 3.5, 0.05, STAMP)
    m.data = m.data[:-1]
    with pytest.raises(conv.InputError):
        conv.bounds_from_map(m)
    m = conv.map_msg(2.7, 3.5, 0.05, STAMP)
    m.info.origin.position.x = -10.0
    with pytest.raises(conv.InputError):
        conv.bounds_from_map(m)


def test_pose_round_trip_and_hostile_poses() -> None:
    p = conv.pose_from_msg(conv.pose_to_msg(Pose2D(1.0, 2.0, -2.5), STAMP))
    assert (p.x, p.y) == (1.0, 2.0) and abs(angle_diff(p.yaw, -2.5)) < 1e-12
    msg = conv.pose_to_msg(Pose2D(1.0, 2.0, 0.3), STAMP)
    msg.pose.orientation.z *= 7.0  # not normalised: still the same yaw
    msg.pose.orientation.w *= 7.0
    assert conv.pose_from_msg(msg).yaw == pytest.approx(0.3)
    for attr, val in (("x", math.nan), ("x", 1e9)):
        bad = conv.pose_to_msg(Pose2D(1.0, 2.0, 0.3), STAMP)
        setattr(bad.pose.position, attr, val)
        with pytest.raises(conv.InputError):
            conv.pose_from_msg(bad)
    zero = conv.pose_to_msg(Pose2D(1.0, 2.0, 0.3), STAMP)
    zero.pose.orientation.z = zero.pose.orientation.w = 0.0
    with pytest.raises(conv.InputError, match="quaternion"):
        conv.pose_from_msg(zero)


def test_markers_follow_the_contract() -> None:
    p = Payload("A", 1, (0.4, 0.3), (2.0, 3.0, 1.0), (-0.45, 0.0, 0.0))
    objs = [
        TrackedObject(p, Pose2D(1.0, 1.2, 0.4), 1.0, 0, {1, 3}, 5, last_stamp=13.0, pose_stamp=12.5),
        TrackedObject(Payload("B", 0, (0.3, 0.3), (0.5, 0.5, 0.0), (0.0, 0.0, 0.0)), Pose2D(2, 2, 0), 1.0, 1, {0}, 1),
    ]
    msg = conv.objects_to_markers(objs, "map", STAMP, 0.25)
    assert [(m.ns, m.id, m.type) for m in msg.markers] == [
        ("objects", 0, 1),
        ("objects_label", 0, 9),
        ("objects_info", 0, 9),
        ("objects", 1, 1),
        ("objects_label", 1, 9),
        ("objects_info", 1, 9),
    ]
    cube, label, text = msg.markers[0], msg.markers[1], msg.markers[2]
    assert cube.text == label.text == "A" and label.color.a == 1.0
    assert text.color.a == 0.0  # the payload JSON is never drawn
    assert (cube.scale.x, cube.scale.y, cube.scale.z) == pytest.approx((0.4, 0.3, 0.25))
    assert cube.pose.position.z == pytest.approx(0.125) and cube.header.frame_id == "map"
    assert json.loads(text.text) == {
        "id": "A",
        "target": [2.0, 3.0, 1.0],
        "holding": [-0.45, 0.0, 0.0],
        "size": [0.4, 0.3],
        "faces": [1, 3],
        "seen": 5,
        "stamp": 12.5,
    }
    views = conv.objects_from_markers(msg)
    assert [v.id for v in views] == ["A", "B"]
    assert abs(angle_diff(views[0].pose.yaw, 0.4)) < 1e-9


def test_candidates_pose_array() -> None:
    msg = conv.candidates_to_pose_array([Candidate(1.0, 2.0, math.pi / 2)], "map", STAMP)
    assert msg.header.frame_id == "map" and len(msg.poses) == 1
    q = msg.poses[0].orientation
    assert (msg.poses[0].position.x, msg.poses[0].position.y) == (1.0, 2.0)
    assert (q.z, q.w) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))


def test_scan_round_trip() -> None:
    r = np.array([1.0, math.inf, 0.5])
    msg = conv.scan_to_msg(-0.1, 0.1, r, np.array([100.0, 0.0, 1000.0]), STAMP)
    s = conv.scan_from_msg(msg)
    assert s.angle_max == pytest.approx(0.1) and np.array_equal(s.ranges, r, equal_nan=True)


# ---------------------------------------------------------------- parameters


def test_defaults_are_valid_and_documented() -> None:
    cfg = validate(defaults())
    assert cfg.sensing_radius == 0.8 and cfg.code_size == 0.12 and cfg.qr_backend == "zxing"
    assert all(spec.doc for spec in SPECS)


@settings(max_examples=200)
@given(
    st.sampled_from(sorted(s.name for s in SPECS)),
    st.one_of(st.floats(allow_nan=True), st.integers(-(10**6), 10**6), st.text(max_size=8), st.booleans(), st.none()),
)
def test_validation_never_raises_anything_but_config_error(name: str, value: object) -> None:
    try:
        cfg = validate({name: value})
    except InputError as exc:
        assert name in str(exc) and "\n" not in str(exc)
    else:
        assert getattr(cfg, name) == value


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("sensing_radius", 0.0),
        ("sensing_radius", True),
        ("code_size", -0.1),
        ("min_cluster_points", 0),
        ("candidate_min_hits", 1.0),
        ("max_nan_fraction", 1.5),
        ("qr_upscale", 5.0),
        ("pose_max_dt", math.inf),
        ("map_frame", 3),
    ],
)
def test_out_of_range_or_wrong_type(name: str, value: object) -> None:
    with pytest.raises(InputError, match=name):
        validate({name: value})


def test_unknown_parameter() -> None:
    with pytest.raises(InputError, match="sensing_raduis"):
        validate({"sensing_raduis": 1.0})
