"""Camera: rendered QR faces decode (OpenCV at 0.6 m, zxing-cpp at 1 m), intrinsics match the render."""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
import pytest
import zxingcpp
from omni_robot_sim.world import SimWorld
from subgoal_common.payload import parse_payload
from subgoal_common.scenario import Scenario

MakeWorld = Callable[..., SimWorld]
MakeScenario = Callable[..., Scenario]


THETA = 0.3  # the object is turned, so faces are not axis-aligned
CENTRE = (2.0, 2.0)
SIZE = (0.4, 0.3)


@pytest.fixture
def lone_object(open_scenario: MakeScenario) -> Scenario:
    """A 4 x 4 m field with one object Q in the middle, turned by THETA."""
    return open_scenario(
        field={"width": 4.0, "height": 4.0},
        robot={"radius": 0.2, "start": [0.4, 0.4, 0.0]},
        objects=[
            {
                "id": "Q",
                "size": list(SIZE),
                "start": [*CENTRE, THETA],
                "goal": [1.0, 3.0, 0.5],
                "holding": [-0.45, 0.0, 0.0],
            }
        ],
    )


def face_frame(face: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face centre on the floor, outward normal, viewer's right) in map, for the lone object."""
    a = THETA + face * math.pi / 2
    n = np.array([math.cos(a), math.sin(a)])
    off = 0.5 * (SIZE[0] if face % 2 == 0 else SIZE[1])
    centre = np.array(CENTRE) + off * n
    right = np.array([-n[1], n[0]])
    return centre, n, right


def view_pose(face: int, distance: float) -> tuple[float, float, float]:
    centre, n, _ = face_frame(face)
    eye = centre + distance * n
    return (float(eye[0]), float(eye[1]), math.atan2(-n[1], -n[0]))


def opencv_text(detector: cv2.QRCodeDetector | cv2.QRCodeDetectorAruco, img: np.ndarray) -> str:
    text, points, _ = detector.detectAndDecode(img)
    return text if points is not None else ""


@pytest.mark.parametrize("face", [0, 1, 2, 3])
def test_opencv_decodes_each_face_in_front(make_world: MakeWorld, lone_object: Scenario, face: int) -> None:
    # at 0.6 m the 37-module symbol is ~3.2 px per module: OpenCV's Aruco-based detector reads
    # every face there, the classic QRCodeDetector needs ~4 px per module (0.5 m) on every face
    w = make_world(lone_object)
    for detector, distance in ((cv2.QRCodeDetectorAruco(), 0.6), (cv2.QRCodeDetector(), 0.5)):
        img = w.render_from(view_pose(face, distance))
        assert img.shape == (480, 640, 3) and img.dtype == np.uint8
        text = opencv_text(detector, img)
        assert text, f"face {face} not decoded by {type(detector).__name__} at {distance} m"
        payload = parse_payload(text)
        assert (payload.id, payload.face) == ("Q", face)
        assert payload.target == pytest.approx((1.0, 3.0, 0.5), abs=1e-4)


def test_opencv_qrcodedetector_decodes_a_face_seen_from_0_6_m(
    make_world: MakeWorld, lone_object: Scenario, field3: Scenario
) -> None:
    w = make_world(lone_object)
    assert parse_payload(opencv_text(cv2.QRCodeDetector(), w.render_from(view_pose(1, 0.6)))).face == 1
    # and in field3: object B's face 0 (B turned by pi: it faces -x), camera 0.6 m in front of it
    f3 = make_world(field3)
    img = f3.render_from((1.95 - 0.2 - 0.6, 1.2, 0.0))
    payload = parse_payload(opencv_text(cv2.QRCodeDetector(), img))
    assert (payload.id, payload.face) == ("B", 0)


@pytest.mark.parametrize("face", [0, 1, 2, 3])
def test_zxing_decodes_each_face_seen_from_1_m(make_world: MakeWorld, lone_object: Scenario, face: int) -> None:
    w = make_world(lone_object)
    img = w.render_from(view_pose(face, 1.0))
    results = zxingcpp.read_barcodes(img)
    assert [parse_payload(r.text).face for r in results] == [face]


def test_the_symbol_appears_where_the_camera_info_intrinsics_project_it(
    make_world: MakeWorld, lone_object: Scenario
) -> None:
    w = make_world(lone_object)
    fx, fy, cx, cy = w.intrinsics()
    assert fx == pytest.approx(320.0 / math.tan(math.radians(30.0)))
    assert fy == fx
    d = 0.6
    img = w.render_from(view_pose(0, d))
    (r,) = zxingcpp.read_barcodes(img)
    half = 0.06
    dz = 0.17 - 0.17  # code centre height minus camera height
    expected = {  # (lateral offset on the face, height offset): symbol corners in camera pixels
        "top_left": (-half, dz + half),
        "top_right": (half, dz + half),
        "bottom_right": (half, dz - half),
        "bottom_left": (-half, dz - half),
    }
    for name, (lat, up) in expected.items():
        p = getattr(r.position, name)
        u, v = cx + fx * lat / d, cy - fy * up / d
        assert p.x == pytest.approx(u, abs=2.5), name
        assert p.y == pytest.approx(v, abs=2.5), name


@pytest.mark.parametrize("renderer", ["columns", "tinyrenderer"])
def test_principal_point_matches_the_renderer_to_a_quarter_pixel(
    make_world: MakeWorld, open_scenario: MakeScenario, renderer: str
) -> None:
    # object E spans y 0..2 with its -x face at x = 2.9. A camera at (2.9 - depth, y_eye) facing +x
    # sees E's left edge (y = 2.0) at u = cx + f (y_eye - 2.0) / depth and E's bottom edge (z = 0)
    # at v = cy + f camera_height / depth. Placing the edges 0.25 px either side of a pixel centre
    # relative to the claimed principal point, the first column / last row showing E must be the
    # expected pixel.
    scen = open_scenario(
        field={"width": 4.0, "height": 4.0},
        objects=[{"id": "E", "size": [0.2, 2.0], "start": [3.0, 1.0, 0.0], "goal": [3.0, 3.0, 0.0],
                  "holding": [-0.45, 0.0, 0.0]}],
    )
    w = make_world(scen, camera_renderer=renderer)
    fx, fy, cx, cy = w.intrinsics()
    rows_below = 100
    for off in (0.25, -0.25):
        depth = w.cfg.camera_height * fy / (rows_below + off)
        img = w.render_from((2.9 - depth, 2.0 + off * depth / fx, 0.0)).astype(int)
        cardboard = img[int(cy) + 60, 500]  # on E's face, below the label, right of the edge
        on_e = np.abs(img - cardboard).sum(axis=2) < 12
        first_col = int(np.nonzero(on_e[int(cy) + 60])[0].min())
        assert first_col == math.ceil(cx + off), (off, first_col)
        last_row = int(np.nonzero(on_e[:, 500])[0].max())
        assert last_row == math.floor(cy + rows_below + off), (off, last_row)


def test_an_unchanged_view_is_not_rendered_again(make_world: MakeWorld, lone_object: Scenario) -> None:
    w = make_world(lone_object)
    a = w.camera()
    b = w.camera()
    assert a is b and not a.flags.writeable
    w.set_command(0.0, 0.0, 0.5)
    w.step()
    c = w.camera()
    assert c is not a and not np.array_equal(c, a)
