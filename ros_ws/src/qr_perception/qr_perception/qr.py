"""QR code detection/decoding and the face pose from a code's corners (no ROS).

Decoding backends (all return the symbol's four outer corners, top-left, top-right,
bottom-right, bottom-left in the code's own orientation, and the raw bytes):
- "zxing": zxing-cpp (default: measured ~1 ms per 640x480 frame here and it reads the
  0.12 m codes out to ~1.2 m; see test_perception_qr.py and benchmarks/bench_perception.py),
- "opencv_aruco": cv2.QRCodeDetectorAruco, "opencv": cv2.QRCodeDetector (slower, shorter range).

Pose: cv2.solvePnPGeneric(SOLVEPNP_IPPE_SQUARE) with the printed symbol size gives the two
planar solutions; each seeds a small Gauss-Newton fit constrained to what the world allows
(code upright, its centre at the known height above the level camera), leaving the face's
position on the floor plane and its yaw. The lower reprojection error wins. The result is
the face centre and outward normal in base_link.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from subgoal_common.geometry import wrap_angle

from .geometry import R_BASE_OPTICAL, Pose2D, face_pose, object_from_face
from .reflectors import fit_face_line

FloatArray = NDArray[np.float64]
UInt8Array = NDArray[np.uint8]
BACKENDS = ("zxing", "opencv_aruco", "opencv")
Box = tuple[float, float, float, float]  # x0, y0, x1, y1 pixels


def _inside(p: FloatArray, box: Box) -> bool:
    inside: bool = box[0] <= p[0] <= box[2] and box[1] <= p[1] <= box[3]
    return inside


@dataclass(frozen=True)
class CodeDetection:
    data: bytes
    corners: FloatArray  # (4, 2) pixels: TL, TR, BR, BL


@dataclass(frozen=True)
class Detections:
    codes: list[CodeDetection]
    errors: int  # symbols found but not decodable (checksum/format errors)


class QrReader:
    """Detect and decode every QR code in a grayscale image."""

    def __init__(self, backend: str = "zxing", upscale: float = 2.0) -> None:
        """upscale (zxing only): a second pass on the frame enlarged this much (cubic), which reads
        small or oblique codes the first pass misses; <= 1 disables it."""
        if backend not in BACKENDS:
            raise ValueError(f"unknown QR backend {backend!r}, expected one of {BACKENDS}")
        self.backend = backend
        self.upscale = upscale
        self._cv: cv2.QRCodeDetector | cv2.QRCodeDetectorAruco | None = None
        if backend == "opencv":
            self._cv = cv2.QRCodeDetector()
        elif backend == "opencv_aruco":
            self._cv = cv2.QRCodeDetectorAruco()
        else:
            import zxingcpp  # imported lazily: only this backend needs it

            self._zx = zxingcpp
            self._zx_formats = zxingcpp.BarcodeFormats(zxingcpp.BarcodeFormat.QRCode)

    def read(self, gray: UInt8Array, regions: Sequence[Box] | None = None) -> Detections:
        """Every code in the frame.

        zxing: a pass over the frame as is, then passes over the frame enlarged `upscale` times
        (cubic), which read small/oblique codes the first pass misses and locate corners better
        (RMS 0.22 vs 0.36 px on synthetic views). With `regions` (pixel boxes where a code may be,
        e.g. projected reflector strips) only small crops are enlarged: around each code found (to
        refine its corners) and each region not already explained by one. `regions=None` means
        "no idea where": the whole frame is enlarged.
        """
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError("QrReader.read expects a 2-D uint8 image")
        if self._cv is None:
            return self._read_zxing(gray, regions)
        return self._read_cv(gray)

    def _zx_pass(self, img: UInt8Array, scale: float, x0: int = 0, y0: int = 0) -> tuple[list[CodeDetection], int]:
        results = self._zx.read_barcodes(
            img, formats=self._zx_formats, try_rotate=True, try_downscale=True, try_invert=False, return_errors=True
        )
        codes: list[CodeDetection] = []
        errors = 0
        for r in results:
            if not r.valid:
                errors += 1
                continue
            q = r.position
            pts = [q.top_left, q.top_right, q.bottom_right, q.bottom_left]
            corners = np.array([[p.x, p.y] for p in pts], dtype=np.float64)
            # zxing puts pixel (0, 0)'s centre at (0.5, 0.5), the camera model (K) at (0, 0);
            # cv2.resize maps original x to scale * (x + 0.5) - 0.5
            codes.append(CodeDetection(bytes(r.bytes), corners / scale - 0.5 + np.array([x0, y0])))
        return codes, errors

    def _enlarged(self, gray: UInt8Array, box: Box) -> tuple[list[CodeDetection], int]:
        h, w = gray.shape
        x0, y0 = max(0, int(box[0])), max(0, int(box[1]))
        x1, y1 = min(w, int(math.ceil(box[2]))), min(h, int(math.ceil(box[3])))
        if x1 - x0 < 8 or y1 - y0 < 8:
            return [], 0
        crop = gray[y0:y1, x0:x1]
        s = self.upscale
        big = np.asarray(cv2.resize(crop, None, fx=s, fy=s, interpolation=cv2.INTER_CUBIC), np.uint8)
        return self._zx_pass(big, s, x0, y0)

    def _read_zxing(self, gray: UInt8Array, regions: Sequence[Box] | None) -> Detections:
        codes, errors = self._zx_pass(gray, 1.0)
        if self.upscale <= 1.0:
            return Detections(codes, errors)
        if regions is None:  # no idea where codes are: enlarge the whole frame (~4 ms more)
            whole = (0.0, 0.0, float(gray.shape[1]), float(gray.shape[0]))
            first, errors = self._enlarged(gray, whole)
            seen = {c.data for c in first}
            return Detections(first + [c for c in codes if c.data not in seen], errors)
        out: dict[bytes, CodeDetection] = {}
        for c in codes:  # refine each found code's corners on an enlarged crop around it
            lo, hi = c.corners.min(axis=0), c.corners.max(axis=0)
            pad = 0.25 * float((hi - lo).max()) + 8.0
            refined, _ = self._enlarged(gray, (lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad))
            out[c.data] = next((r for r in refined if r.data == c.data), c)
        for box in regions or ():
            if any(_inside(c.corners.mean(axis=0), box) for c in out.values()):
                continue  # this region's code is already read
            more, err = self._enlarged(gray, box)
            errors += err
            for m in more:
                out.setdefault(m.data, m)
        return Detections(list(out.values()), errors)

    def _read_cv(self, gray: UInt8Array) -> Detections:
        assert self._cv is not None
        ok, texts, points, _ = self._cv.detectAndDecodeMulti(gray)
        codes: list[CodeDetection] = []
        errors = 0
        if ok and points is not None:
            for text, pts in zip(texts, points, strict=False):
                if not text:
                    errors += 1
                    continue
                quad = np.asarray(pts, np.float64).reshape(4, 2)
                # measured on synthetic views: OpenCV's corners sit ~0.35 px inside the symbol
                codes.append(CodeDetection(text.encode("utf-8", "replace"), _expand(quad, 0.35)))
        return Detections(codes, errors)


def _expand(corners: FloatArray, by: float) -> FloatArray:
    """Move each corner of a quadrilateral `by` pixels outward in x and in y (along its diagonal)."""
    d = corners - corners.mean(axis=0)
    out: FloatArray = corners + by * np.sign(d)
    return out


@dataclass(frozen=True)
class FacePoseEstimate:
    """A code's face in base_link: the point of the face plane at the code's centre (projected
    to the laser plane), yaw = outward normal; reprojection RMS error in pixels."""

    pose: Pose2D
    distance: float
    reproj_px: float


_SIDE = (-1.0, 1.0, 1.0, -1.0)  # corner offsets along the viewer's right (TL, TR, BR, BL)
_UP = (1.0, 1.0, -1.0, -1.0)  # and up


def _normal_equations(
    params: tuple[float, float, float], img: FloatArray, k: FloatArray, half: float, dz: float
) -> tuple[float, list[list[float]], list[float]]:
    """Squared reprojection error, J^T J and J^T r for base-frame (x, y, yaw) of an upright code
    centred `dz` above the camera (optical = (-y_base, -z_base, x_base)). Plain floats: 8
    residuals do not pay numpy's per-call overhead."""
    x, y, yaw = params
    c, s = math.cos(yaw), math.sin(yaw)
    fx, fy, cx, cy = float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
    cost = 0.0
    a = [[0.0] * 3 for _ in range(3)]
    g = [0.0, 0.0, 0.0]
    for i in range(4):
        sd, up = _SIDE[i] * half, _UP[i] * half
        px = max(x - sd * s, 1e-6)
        py = y + sd * c
        pz = dz + up
        inv = 1.0 / px
        inv2 = inv * inv
        ru = -fx * py * inv + cx - float(img[i, 0])
        rv = -fy * pz * inv + cy - float(img[i, 1])
        dpx, dpy = -sd * c, -sd * s
        ju = (fx * py * inv2, -fx * inv, fx * (py * dpx - px * dpy) * inv2)
        jv = (fy * pz * inv2, 0.0, fy * pz * dpx * inv2)
        cost += ru * ru + rv * rv
        for m in range(3):
            g[m] += ju[m] * ru + jv[m] * rv
            for n in range(3):
                a[m][n] += ju[m] * ju[n] + jv[m] * jv[n]
    return cost, a, g


def _solve3(a: list[list[float]], b: list[float]) -> tuple[float, float, float] | None:
    """x with a x = b for a 3x3 matrix (Cramer's rule), None if singular."""

    def det(m: list[list[float]]) -> float:
        return (
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        )

    d = det(a)
    if not math.isfinite(d) or abs(d) < 1e-300:
        return None
    out = []
    for col in range(3):
        m = [row[:] for row in a]
        for r in range(3):
            m[r][col] = b[r]
        out.append(det(m) / d)
    return out[0], out[1], out[2]


def _refine_upright(
    start: FloatArray, img: FloatArray, k: FloatArray, half: float, dz: float
) -> tuple[FloatArray, float]:
    """Levenberg-Marquardt on (x, y, yaw); returns the parameters and the RMS corner error (px)."""
    x = (float(start[0]), float(start[1]), float(start[2]))
    cost, a, g = _normal_equations(x, img, k, half, dz)
    lam = 1e-4
    rejected = 0
    for _ in range(30):
        damped = [[a[m][n] + (lam * (a[m][m] + 1e-12) if m == n else 0.0) for n in range(3)] for m in range(3)]
        step = _solve3(damped, [-v for v in g])
        if step is None:
            break
        xn = (x[0] + step[0], x[1] + step[1], x[2] + step[2])
        cn, an, gn = _normal_equations(xn, img, k, half, dz)
        small = max(abs(v) for v in step) < 1e-6
        if cn <= cost:
            converged = small or cost - cn <= 1e-8 * max(cost, 1e-6)
            x, cost, a, g = xn, cn, an, gn
            lam = max(lam * 0.1, 1e-9)
            rejected = 0
            if converged:
                break
        else:
            lam *= 10.0
            rejected += 1
            if small or rejected >= 3:
                break
    return np.array(x), math.sqrt(cost / 4.0)


def _seeds(img: FloatArray, k: FloatArray, code_size: float) -> list[FloatArray]:
    """Starting points (x, y, yaw in base_link) for the upright fit.

    Closed form first: a level camera sees the code's vertical edges as vertical segments whose
    lengths give their depths, so the two edges' positions give the face's yaw (no planar
    ambiguity). Then IPPE's two solutions, when OpenCV returns finite ones.
    """
    seeds: list[FloatArray] = []
    fx, fy, cx = float(k[0, 0]), float(k[1, 1]), float(k[0, 2])
    edges = []
    for top, bottom in ((0, 3), (1, 2)):
        length = float(np.hypot(*(img[bottom] - img[top])))
        if length < 1.0:
            break
        depth = fy * code_size / length
        u = 0.5 * float(img[top, 0] + img[bottom, 0])
        edges.append((depth, -(u - cx) * depth / fx))
    if len(edges) == 2:
        (xl, yl), (xr, yr) = edges
        yaw = math.atan2(-(xr - xl), yr - yl)
        seeds.append(np.array([0.5 * (xl + xr), 0.5 * (yl + yr), yaw]))
    half = code_size / 2.0
    obj = np.array([[-half, half, 0.0], [half, half, 0.0], [half, -half, 0.0], [-half, -half, 0.0]])
    try:
        n, rvecs, tvecs, _errs = cv2.solvePnPGeneric(obj, img, k, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    except cv2.error:
        n = 0
    for i in range(int(n)):
        t = np.asarray(tvecs[i], np.float64).reshape(3)
        if not (np.isfinite(t).all() and np.isfinite(rvecs[i]).all()):
            continue
        rot, _ = cv2.Rodrigues(rvecs[i])
        normal_b = R_BASE_OPTICAL @ rot[:, 2]
        centre_b = R_BASE_OPTICAL @ t
        if centre_b[0] > 0.0:
            seeds.append(np.array([centre_b[0], centre_b[1], math.atan2(normal_b[1], normal_b[0])]))
    return seeds


def estimate_face_pose(
    corners: FloatArray,
    k: FloatArray,
    dist: FloatArray | None,
    code_size: float,
    code_height: float,
    camera_height: float,
) -> FacePoseEstimate | None:
    """Face pose in base_link from the symbol corners (TL, TR, BR, BL pixels), or None."""
    img = np.asarray(corners, np.float64).reshape(4, 2)
    if not np.isfinite(img).all():
        return None
    if dist is not None and len(dist) and np.any(np.asarray(dist) != 0.0):
        und = cv2.undistortPoints(img.reshape(-1, 1, 2), k, np.asarray(dist, np.float64), P=k)
        img = np.asarray(und, np.float64).reshape(4, 2)
    half = code_size / 2.0
    dz = code_height - camera_height
    best: tuple[float, FloatArray] | None = None
    for start in _seeds(img, k, code_size):
        params, err = _refine_upright(start, img, k, half, dz)
        if math.isfinite(err) and (best is None or err < best[0]):
            best = (err, params)
    if best is None:
        return None
    err, (x, y, yaw) = best
    # the face must be in front of the camera and face it
    if x <= 0.0 or math.cos(yaw) * -x + math.sin(yaw) * -y <= 0.0:
        return None
    return FacePoseEstimate(Pose2D(float(x), float(y), math.atan2(math.sin(yaw), math.cos(yaw))), math.hypot(x, y), err)


def code_regions(
    points_base: Sequence[tuple[float, float]],
    k: FloatArray,
    size: tuple[int, int],
    code_size: float,
    code_height: float,
    camera_height: float,
    max_dist: float,
) -> list[Box]:
    """Pixel boxes where the code above each reflector strip (base_link x, y) would appear."""
    fx, fy, cx, cy = float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
    w, h = size
    out: list[Box] = []
    for xb, yb in points_base:
        if not 0.05 < xb <= max_dist:
            continue
        u = cx - fx * yb / xb
        v = cy - fy * (code_height - camera_height) / xb
        hw = fx * 0.75 * code_size / xb + 10.0
        hh = fy * 0.75 * code_size / xb + 10.0
        box = (max(0.0, u - hw), max(0.0, v - hh), min(float(w), u + hw), min(float(h), v + hh))
        if box[2] - box[0] >= 8.0 and box[3] - box[1] >= 8.0:
            out.append(box)
    return out


@dataclass(frozen=True)
class FusedFace:
    pose: Pose2D  # face centre and outward normal in the map frame
    laser: bool  # refined with the reflector/face returns of a scan


def fuse_with_scan(
    face_map: Pose2D,
    face_w: float,
    scan_points_map: FloatArray | None,
    reflector_centres: Sequence[tuple[float, float]],
    sensor_map: tuple[float, float],
    max_dist: float,
    max_angle: float,
    inlier_tol: float = 0.03,
) -> FusedFace:
    """Refine a camera face estimate (map frame) with a scan taken from `sensor_map`.

    The reflector centre nearest the camera estimate (within max_dist) gives the face's
    centre; a line fit of the scan returns on that face (within 45 % of its width from the
    strip, so an adjacent face does not leak in) gives its plane and normal. The fit is used
    when its normal agrees with the camera's within max_angle; otherwise the camera estimate
    stands.
    """
    if scan_points_map is None or not reflector_centres:
        return FusedFace(face_map, False)
    d = [math.hypot(cx - face_map.x, cy - face_map.y) for cx, cy in reflector_centres]
    i = int(np.argmin(d))
    if d[i] > max_dist:
        return FusedFace(face_map, False)
    centre = reflector_centres[i]
    fit = fit_face_line(
        scan_points_map, centre, 0.45 * face_w, inlier_tol, sensor=sensor_map, min_span=min(0.1, 0.5 * face_w)
    )
    if fit is None:
        return FusedFace(face_map, False)
    pose, _span, _n = fit
    if abs(wrap_angle(pose.yaw - face_map.yaw)) > max_angle:
        return FusedFace(face_map, False)
    return FusedFace(pose, True)


def object_pose(face_map: Pose2D, face: int, size: Sequence[float]) -> Pose2D:
    """Object pose in the map frame from a face's centre and normal (map frame)."""
    return object_from_face(face_map, face, size)


def expected_face(obj: Pose2D, face: int, size: Sequence[float]) -> Pose2D:
    return face_pose(obj, face, size)
