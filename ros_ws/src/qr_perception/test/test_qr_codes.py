"""QR decoding and pose on synthetic 640x480 views (segno code textures warped by a homography).

Each view puts the robot at a distance d (from the face centre) and a viewing angle (between the
face normal and the line to the camera), heading at the face with a random offset so the code
lands anywhere in the image; the box has a random yaw and position in the field. Measured:
decode rate (the right face's code read), face/object pose error from the camera alone, and
object pose error after fusing with a scan rendered from the same pose (1 cm range noise).
The tables are printed (`pytest -s`); the assertions are bounds with margin, not the numbers.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np
import pytest
from qr_perception.geometry import Pose2D, angle_diff, face_pose, face_width, object_from_face
from qr_perception.qr import QrReader, code_regions, estimate_face_pose, fuse_with_scan
from qr_perception.reflectors import ReflectorParams, Scan, find_reflectors, scan_points
from qr_perception.synth import CameraSpec, SynthObject, render_scan, render_view
from subgoal_common.payload import FieldBounds, Payload, parse_payload

CAM = CameraSpec()
K = CAM.k()
FIELD = FieldBounds(2.7, 3.5)
DISTANCES = (0.3, 0.5, 0.7, 0.9, 1.1, 1.2)
ANGLES = (0, 15, 30, 45, 60)


@dataclass
class Result:
    d: float
    angle: int
    blur: float
    occlusion: float
    decoded: bool
    wrong: bool  # a code decoded to text that is not on the object
    cam_pos: float = math.nan  # object centre error, camera only (m)
    cam_yaw: float = math.nan  # object yaw error, camera only (rad)
    fused: bool = False
    fus_pos: float = math.nan
    fus_yaw: float = math.nan


def make_view(rng: np.random.Generator, d: float, angle_deg: float) -> tuple[SynthObject, int, Pose2D]:
    size = (float(rng.uniform(0.3, 0.5)), float(rng.uniform(0.25, 0.45)))
    p = Payload("OBJ" + str(int(rng.integers(0, 99))), 0, size, (2.0, 1.5, 0.3), (-0.45, 0.0, 0.0))
    obj = SynthObject(p, Pose2D(float(rng.uniform(0.8, 1.9)), float(rng.uniform(0.8, 2.7)), float(rng.uniform(-3, 3))))
    face = int(rng.integers(0, 4))
    fp = face_pose(obj.pose, face, size)
    side = 1.0 if rng.random() < 0.5 else -1.0
    bearing = fp.yaw + side * math.radians(angle_deg)
    rx, ry = fp.x + d * math.cos(bearing), fp.y + d * math.sin(bearing)
    # keep the code's centre inside the image: |offset| + half its angular width < 28 deg
    max_off = max(0.0, math.radians(28.0) - math.atan2(0.08, d))
    heading = math.atan2(fp.y - ry, fp.x - rx) + float(rng.uniform(-max_off, max_off))
    return obj, face, Pose2D(rx, ry, heading)


def evaluate(
    reader: QrReader, obj: SynthObject, face: int, robot: Pose2D, img: np.ndarray, scan: Scan | None, res: Result
) -> Result:
    gray = to_gray(img)
    texts = {obj.code_text(f).encode() for f in range(4)}
    size = obj.payload.size
    regions = None  # no scan: the reader enlarges the whole frame
    if scan is not None:  # as the node: enlarged crops only where a strip is (laser frame = base_link)
        strips = [(c.x, c.y) for c in find_reflectors(scan, ReflectorParams(sensing_radius=1.5))]
        regions = code_regions(strips, K, (CAM.width, CAM.height), 0.12, 0.17, 0.17, 1.5)
    for det in reader.read(gray, regions).codes:
        if det.data not in texts:
            res.wrong = True
            continue
        p = parse_payload(det.data, FIELD)
        if p.face != face:
            continue  # another face of the same box, also in view
        res.decoded = True
        est = estimate_face_pose(det.corners, K, None, 0.12, 0.17, 0.17)
        if est is None:
            continue
        face_map = robot.compose(est.pose)
        o = object_from_face(face_map, face, size)
        res.cam_pos = math.hypot(o.x - obj.pose.x, o.y - obj.pose.y)
        res.cam_yaw = abs(angle_diff(o.yaw, obj.pose.yaw))
        if scan is not None:
            pts, _ = scan_points(scan)
            # as the node does: clusters for fusion out to max_code_distance (1.5 m)
            clusters = [c.transformed(robot) for c in find_reflectors(scan, ReflectorParams(sensing_radius=1.5))]
            fused = fuse_with_scan(
                face_map,
                face_width(face, size),
                robot.transform_array(pts),
                [(c.x, c.y) for c in clusters],
                (robot.x, robot.y),
                0.15,
                math.radians(25),
            )
            of = object_from_face(fused.pose, face, size)
            res.fused = fused.laser
            res.fus_pos = math.hypot(of.x - obj.pose.x, of.y - obj.pose.y)
            res.fus_yaw = abs(angle_diff(of.yaw, obj.pose.yaw))
    return res


def run_grid(
    reader: QrReader,
    seed: int,
    blurs: tuple[float, ...],
    occlusions: tuple[float, ...],
    distances: tuple[float, ...] = DISTANCES,
    angles: tuple[int, ...] = ANGLES,
    reps: int = 2,
    with_scan: bool = False,
    nearest: bool = False,
) -> list[Result]:
    rng = np.random.default_rng(seed)
    out = []
    for blur in blurs:
        for occ in occlusions:
            for d in distances:
                for ang in angles:
                    for _ in range(reps):
                        obj, face, robot = make_view(rng, d, ang)
                        img = render_view([obj], robot, blur_sigma=blur, occlusion=occ, rng=rng, nearest=nearest)
                        scan = None
                        if with_scan:
                            a0, inc, r, inten = render_scan([obj], robot, rng=rng)
                            scan = Scan(a0, a0 + inc * (len(r) - 1), inc, 0.05, 10.0, r, inten)
                        out.append(
                            evaluate(reader, obj, face, robot, img, scan, Result(d, ang, blur, occ, False, False))
                        )
    return out


def rate(rs: list[Result]) -> float:
    return sum(r.decoded for r in rs) / max(1, len(rs))


def pct(vals: list[float], q: float) -> float:
    v = [x for x in vals if math.isfinite(x)]
    return float(np.percentile(v, q)) if v else math.nan


def table(title: str, rs: list[Result], key: str, values: tuple[float, ...]) -> str:
    head = "decoded | cam pos p50/p95 cm | cam yaw p50/p95 deg | fused   | fus pos p95 cm | fus yaw p95 deg"
    lines = [title, f"{key:>10} | {head}"]
    for v in values:
        sel = [r for r in rs if getattr(r, key) == v]
        if not sel:
            continue
        cp = [r.cam_pos for r in sel]
        cy = [r.cam_yaw for r in sel]
        cols = [
            f"{rate(sel) * 100:6.1f}%",
            f"{pct(cp, 50) * 100:6.2f} / {pct(cp, 95) * 100:6.2f}  ",
            f"{math.degrees(pct(cy, 50)):6.2f} / {math.degrees(pct(cy, 95)):6.2f}   ",
            f"{sum(r.fused for r in sel):3d}/{sum(r.decoded for r in sel):3d}",
            f"{pct([r.fus_pos for r in sel], 95) * 100:8.2f}     ",
            f"{math.degrees(pct([r.fus_yaw for r in sel], 95)):8.2f}",
        ]
        lines.append(f"{v:>10} | " + " | ".join(cols))
    return "\n".join(lines)


def to_gray(img: np.ndarray) -> np.ndarray:
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), np.uint8)


@pytest.fixture(scope="module")
def reader() -> QrReader:
    return QrReader("zxing")


@pytest.fixture(scope="module")
def clean(reader: QrReader) -> Iterator[list[Result]]:
    rs = run_grid(reader, 1, (0.0,), (0.0,), reps=4, with_scan=True)
    print("\n" + table("clean views, by distance (m)", rs, "d", DISTANCES))
    print(table("clean views, by viewing angle (deg)", rs, "angle", ANGLES))
    yield rs


@pytest.mark.slow
def test_clean_views_decode_at_working_distances(clean: list[Result]) -> None:
    near = [r for r in clean if r.d <= 0.9 and r.angle <= 45]
    assert rate(near) >= 0.95
    assert rate([r for r in clean if r.d <= 0.7]) >= 0.95  # includes 60 deg
    assert rate(clean) >= 0.75
    assert not any(r.wrong for r in clean)


@pytest.mark.slow
def test_camera_only_pose_error(clean: list[Result]) -> None:
    near = [r for r in clean if r.d <= 0.9]
    assert pct([r.cam_pos for r in near], 95) <= 0.03
    assert math.degrees(pct([r.cam_yaw for r in near], 95)) <= 5.0
    assert pct([r.cam_pos for r in clean], 95) <= 0.05


@pytest.mark.slow
def test_fused_pose_error_meets_the_issue_bar(clean: list[Result]) -> None:
    near = [r for r in clean if r.decoded]
    assert sum(r.fused for r in near) >= 0.9 * len(near)
    fused = [r for r in near if r.fused]
    assert max(r.fus_pos for r in fused) <= 0.05
    assert math.degrees(max(r.fus_yaw for r in fused)) <= 5.0
    assert pct([r.fus_pos for r in fused], 95) <= 0.02
    assert math.degrees(pct([r.fus_yaw for r in fused], 95)) <= 3.0


@pytest.fixture(scope="module")
def aliased(reader: QrReader) -> Iterator[list[Result]]:
    rs = run_grid(reader, 4, (0.0,), (0.0,), reps=4, with_scan=True, nearest=True)
    print(
        "\n"
        + table("aliased views (3 texels/module, nearest-neighbour, as the simulator), by distance", rs, "d", DISTANCES)
    )
    print(table("aliased views, by viewing angle (deg)", rs, "angle", ANGLES))
    yield rs


@pytest.mark.slow
def test_aliased_views_like_the_simulator(aliased: list[Result]) -> None:
    near = [r for r in aliased if r.d <= 0.7 and r.angle <= 45]
    assert rate(near) >= 0.9
    assert not any(r.wrong for r in aliased)
    fused = [r for r in aliased if r.fused]
    assert len(fused) >= 0.9 * sum(r.decoded for r in aliased)
    assert max(r.fus_pos for r in fused) <= 0.05
    assert math.degrees(max(r.fus_yaw for r in fused)) <= 5.0
    assert pct([r.cam_pos for r in aliased if r.d <= 0.9], 95) <= 0.04


@pytest.mark.slow
def test_blur(reader: QrReader) -> None:
    rs = run_grid(reader, 2, (1.0, 2.0), (0.0,), distances=(0.3, 0.5, 0.7, 0.9), angles=(0, 30, 45), reps=3)
    print("\n" + table("blurred views (Gaussian sigma px), d <= 0.9 m, angle <= 45 deg", rs, "blur", (1.0, 2.0)))
    for blur in (1.0, 2.0):
        print(table(f"blur sigma {blur} px, by distance", [r for r in rs if r.blur == blur], "d", (0.3, 0.5, 0.7, 0.9)))
    mild = [r for r in rs if r.blur == 1.0]
    assert rate([r for r in mild if r.d <= 0.7]) >= 0.85
    assert not any(r.wrong for r in rs)
    assert pct([r.cam_pos for r in mild], 95) <= 0.04


@pytest.mark.slow
def test_partial_occlusion(reader: QrReader) -> None:
    occl = (0.02, 0.05, 0.1, 0.25)
    rs = run_grid(reader, 3, (0.0,), occl, distances=(0.3, 0.5, 0.7), angles=(0, 30), reps=4)
    print(
        "\n" + table("occluded views (fraction of the symbol's area, bottom-right), d <= 0.7 m", rs, "occlusion", occl)
    )
    # error correction level L restores ~7 % of the codewords: a small occlusion still decodes,
    # a large one must fail cleanly, never decode to a wrong payload
    assert rate([r for r in rs if r.occlusion == 0.02]) >= 0.8
    assert not any(r.wrong for r in rs)
    assert rate([r for r in rs if r.occlusion == 0.25]) <= 0.2


def test_two_faces_in_one_view_are_both_decoded(reader: QrReader) -> None:
    p = Payload("A", 0, (0.4, 0.3), (2.0, 1.5, 0.0), (0.0, 0.0, 0.0))
    obj = SynthObject(p, Pose2D(1.0, 1.0, 0.0))
    # looking at the +x/+y corner from 45 deg: faces 0 and 1 both in view
    robot = Pose2D(1.0 + 0.55, 1.0 + 0.5, math.atan2(-0.5, -0.55))
    gray = to_gray(render_view([obj], robot))
    faces = sorted(parse_payload(d.data).face for d in reader.read(gray).codes)
    assert faces == [0, 1]


@pytest.mark.parametrize("backend", ["opencv", "opencv_aruco"])
def test_opencv_backends_read_a_near_code(backend: str) -> None:
    p = Payload("A", 0, (0.4, 0.3), (2.0, 1.5, 0.0), (0.0, 0.0, 0.0))
    obj = SynthObject(p, Pose2D(1.0, 1.0, 0.0))
    robot = Pose2D(1.2 + 0.4, 1.0, math.pi)
    gray = to_gray(render_view([obj], robot))
    (det,) = QrReader(backend).read(gray).codes
    assert parse_payload(det.data).id == "A"
    est = estimate_face_pose(det.corners, K, None, 0.12, 0.17, 0.17)
    assert est is not None
    fp = robot.compose(est.pose)
    assert math.hypot(fp.x - 1.2, fp.y - 1.0) < 0.01


def test_empty_and_odd_images_give_no_codes(reader: QrReader) -> None:
    for img in (
        np.zeros((480, 640), np.uint8),
        np.full((480, 640), 255, np.uint8),
        np.random.default_rng(0).integers(0, 256, (480, 640), dtype=np.uint8),
        np.zeros((1, 1), np.uint8),
    ):
        assert reader.read(img).codes == []
    with pytest.raises(ValueError):
        reader.read(np.zeros((4, 4, 3), np.uint8))


def test_pose_from_degenerate_corners_is_none_or_finite() -> None:
    for corners in (
        np.zeros((4, 2)),
        np.full((4, 2), np.nan),
        np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]) * 1e6,
        np.array([[300, 200], [300, 200], [340, 240], [300, 240.0]]),
    ):
        est = estimate_face_pose(corners, K, None, 0.12, 0.17, 0.17)
        assert est is None or est.pose.is_finite()
