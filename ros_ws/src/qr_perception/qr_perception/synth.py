"""Synthetic camera views and laser scans of boxes with QR codes and reflectors (tests, benchmarks).

A small, exact stand-in for the simulator's sensors: each visible face of a box is a textured
plane (box colour, reflector strip, the QR code with its quiet zone) warped into a pinhole view
with a homography, rendered 2x supersampled and area-averaged down; scans are ray-cast against
the boxes' footprints. Geometry follows geometry.py; default constants follow the simulator's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
import segno
from numpy.typing import NDArray
from subgoal_common.payload import Payload, encode_payload

from .geometry import R_BASE_OPTICAL, Pose2D, face_pose, face_width

UInt8Array = NDArray[np.uint8]
FloatArray = NDArray[np.float64]

BOX_COLOUR = (176, 142, 100)
STRIP_COLOUR = (205, 205, 210)


@dataclass(frozen=True)
class BoxSpec:
    """Physical constants of the objects (the simulator's defaults)."""

    height: float = 0.25
    code_size: float = 0.12  # the QR symbol's side, finder-pattern outer edges, no quiet zone
    code_centre_height: float = 0.17
    quiet_zone_modules: int = 4
    strip_width: float = 0.06
    strip_top: float = 0.12


@dataclass(frozen=True)
class CameraSpec:
    width: int = 640
    height: int = 480
    hfov_deg: float = 60.0
    mount_height: float = 0.17

    def k(self) -> FloatArray:
        f = 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2.0)
        cx, cy = (self.width - 1) / 2.0, (self.height - 1) / 2.0
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


@dataclass
class SynthObject:
    payload: Payload
    pose: Pose2D
    # per face: the text printed (None = the valid payload for that face, "" = no code)
    codes: dict[int, str] = field(default_factory=dict)

    def code_text(self, face: int) -> str:
        if face in self.codes:
            return self.codes[face]
        p = self.payload
        return encode_payload(Payload(p.id, face, p.size, p.target, p.holding))


@lru_cache(maxsize=256)
def qr_matrix(text: str) -> UInt8Array:
    """The code's modules (1 = dark), no quiet zone."""
    qr = segno.make(text, micro=False, error="l")
    rows = [list(r) for r in qr.matrix]
    return np.array(rows, dtype=np.uint8)


@lru_cache(maxsize=64)
def _face_texture(text: str, width_m: float, box: BoxSpec, ppm: float) -> UInt8Array:
    """RGB texture of one face at `ppm` pixels per metre (row 0 = top of the box)."""
    w_px, h_px = max(4, round(width_m * ppm)), max(4, round(box.height * ppm))
    tex = np.empty((h_px, w_px, 3), np.uint8)
    tex[:] = BOX_COLOUR
    sw = box.strip_width * ppm
    x0, x1 = round(w_px / 2 - sw / 2), round(w_px / 2 + sw / 2)
    tex[round((box.height - box.strip_top) * ppm) :, x0:x1] = STRIP_COLOUR
    if text:
        mods = qr_matrix(text)
        n = mods.shape[0]
        qz = box.quiet_zone_modules
        big = np.pad(mods, qz, constant_values=0)
        tpm = box.code_size / n * ppm  # texels per module
        if abs(tpm - round(tpm)) < 1e-6 and tpm >= 1.0:  # exact: every module a block of texels
            img = np.where(np.kron(big, np.ones((round(tpm), round(tpm)), np.uint8)) > 0, 0, 255).astype(np.uint8)
            side_px = img.shape[0]
        else:
            hi = 16  # pixels per module before resampling to ppm
            img = np.where(np.kron(big, np.ones((hi, hi), np.uint8)) > 0, 0, 255).astype(np.uint8)
            side_m = box.code_size * (n + 2 * qz) / n
            side_px = max(2, round(side_m * ppm))
            img = np.asarray(cv2.resize(img, (side_px, side_px), interpolation=cv2.INTER_AREA), np.uint8)
        cx = w_px / 2
        cy = (box.height - box.code_centre_height) * ppm
        r0, c0 = round(cy - side_px / 2), round(cx - side_px / 2)
        r1, c1 = r0 + side_px, c0 + side_px
        rr0, cc0 = max(r0, 0), max(c0, 0)
        rr1, cc1 = min(r1, h_px), min(c1, w_px)
        tex[rr0:rr1, cc0:cc1] = img[rr0 - r0 : rr1 - r0, cc0 - c0 : cc1 - c0, None]
    return tex


def _projection(k: FloatArray, robot: Pose2D, cam: CameraSpec) -> FloatArray:
    """3x4 matrix map (x, y, z, 1) -> homogeneous pixel."""
    c, s = math.cos(robot.yaw), math.sin(robot.yaw)
    r_base_map = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    t_base_map = -r_base_map @ np.array([robot.x, robot.y, 0.0]) - np.array([0.0, 0.0, cam.mount_height])
    r = R_BASE_OPTICAL.T @ r_base_map
    t = R_BASE_OPTICAL.T @ t_base_map
    out: FloatArray = k @ np.hstack([r, t[:, None]])
    return out


def _background(cam: CameraSpec, rng: np.random.Generator, ss: int) -> UInt8Array:
    h, w = cam.height * ss, cam.width * ss
    img = np.empty((h, w, 3), np.uint8)
    horizon = h // 2
    img[:horizon] = (150, 155, 160)
    img[horizon:] = (95, 90, 85)
    noise = rng.normal(0.0, 6.0, (h // 8 + 1, w // 8 + 1, 1))
    noise = np.asarray(cv2.resize(noise, (w, h), interpolation=cv2.INTER_LINEAR), np.float64)[..., None]
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def render_view(
    objects: Sequence[SynthObject],
    robot: Pose2D,
    *,
    cam: CameraSpec | None = None,
    box: BoxSpec | None = None,
    blur_sigma: float = 0.0,
    noise_sigma: float = 2.0,
    occlusion: float = 0.0,
    rng: np.random.Generator | None = None,
    ss: int = 2,
    nearest: bool = False,
) -> UInt8Array:
    """RGB view (cam.height, cam.width, 3) from the robot's camera.

    occlusion: fraction of each visible symbol's area hidden by a grey square at its bottom-right
    corner (the corner without a finder pattern); blur_sigma: Gaussian blur in output pixels;
    noise_sigma: pixel noise. nearest: mimic a rasterizer without filtering (the simulator's
    pybullet TinyRenderer): the texture at 3 texels per module, sampled nearest-neighbour, no
    supersampling, so small codes alias.
    """
    if nearest:
        ss = 1
    cam = cam or CameraSpec()
    box = box or BoxSpec()
    rng = rng or np.random.default_rng(0)
    k = cam.k()
    k_ss = k.copy()
    k_ss[0, 0] *= ss
    k_ss[1, 1] *= ss
    k_ss[0, 2] = ss * k[0, 2] + (ss - 1) / 2.0
    k_ss[1, 2] = ss * k[1, 2] + (ss - 1) / 2.0
    p = _projection(k_ss, robot, cam)
    canvas = _background(cam, rng, ss)
    faces: list[tuple[float, SynthObject, int]] = []
    for obj in objects:
        for f in range(4):
            fp = face_pose(obj.pose, f, obj.payload.size)
            to_cam = (robot.x - fp.x, robot.y - fp.y)
            if to_cam[0] * math.cos(fp.yaw) + to_cam[1] * math.sin(fp.yaw) <= 1e-6:
                continue  # back face
            faces.append((math.hypot(*to_cam), obj, f))
    faces.sort(key=lambda e: -e[0])  # painter's algorithm: far faces first
    for dist, obj, f in faces:
        fp = face_pose(obj.pose, f, obj.payload.size)
        w_m = face_width(f, obj.payload.size)
        e_a = np.array([-math.sin(fp.yaw), math.cos(fp.yaw), 0.0])
        e_h = np.array([0.0, 0.0, 1.0])
        origin = np.array([fp.x, fp.y, 0.0])
        corners = [origin + a * e_a + hh * e_h for a in (-w_m / 2, w_m / 2) for hh in (0.0, box.height)]
        depths = [(p @ np.append(c, 1.0))[2] for c in corners]
        if min(depths) < 0.02:
            continue  # crosses the image plane: not needed by the tests
        scale = k_ss[0, 0] / max(dist, 0.05)  # image pixels per metre near the face
        ppm = float(np.clip(1.5 * scale, 300.0, 6000.0))
        ppm = 2.0 ** (round(4.0 * math.log2(ppm)) / 4.0)  # a few resolutions, so textures are cached
        text = obj.code_text(f)
        if nearest:
            ppm = 3.0 * (qr_matrix(text).shape[0] if text else 33) / box.code_size
        tex = _face_texture(text, w_m, box, ppm).copy()
        if occlusion > 0.0 and text:
            side = math.sqrt(min(occlusion, 1.0)) * box.code_size
            c1 = (w_m / 2 + box.code_size / 2) * ppm  # symbol's right edge (texture columns)
            r1 = (box.height - box.code_centre_height + box.code_size / 2) * ppm  # its bottom edge (rows)
            r0, c0 = max(0, round(r1 - side * ppm)), max(0, round(c1 - side * ppm))
            tex[r0 : round(r1), c0 : round(c1)] = (120, 120, 120)
        # texture pixel (col, row) -> face plane (a, h)
        s_mat = np.array(
            [
                [1.0 / ppm, 0.0, -w_m / 2 + 0.5 / ppm],
                [0.0, -1.0 / ppm, box.height - 0.5 / ppm],
                [0.0, 0.0, 1.0],
            ]
        )
        h_plane = np.column_stack([p[:, :3] @ e_a, p[:, :3] @ e_h, p @ np.append(origin, 1.0)])
        h_tot = h_plane @ s_mat
        cv2.warpPerspective(
            tex,
            h_tot,
            (canvas.shape[1], canvas.shape[0]),
            dst=canvas,
            flags=cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_TRANSPARENT,
        )
    img = np.asarray(cv2.resize(canvas, (cam.width, cam.height), interpolation=cv2.INTER_AREA), np.uint8)
    if blur_sigma > 0.0:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), blur_sigma), np.uint8)
    if noise_sigma > 0.0:
        img = np.clip(img + rng.normal(0.0, noise_sigma, img.shape), 0, 255).astype(np.uint8)
    return img


@dataclass(frozen=True)
class LaserSpec:
    fov_deg: float = 270.0
    step_deg: float = 0.5
    range_min: float = 0.05
    range_max: float = 10.0
    noise_sigma: float = 0.01
    high: float = 1000.0
    low: float = 100.0


def render_scan(
    objects: Sequence[SynthObject],
    robot: Pose2D,
    *,
    laser: LaserSpec | None = None,
    box: BoxSpec | None = None,
    rng: np.random.Generator | None = None,
    walls: tuple[float, float] | None = None,
) -> tuple[float, float, FloatArray, FloatArray]:
    """(angle_min, angle_increment, ranges, intensities) of a scan from the robot.

    walls: (width, height) of a rectangular field [0, w] x [0, h] whose walls return low intensity.
    Rays that hit nothing return +inf.
    """
    laser = laser or LaserSpec()
    box = box or BoxSpec()
    rng = rng or np.random.default_rng(0)
    inc = math.radians(laser.step_deg)
    n = round(laser.fov_deg / laser.step_deg) + 1
    a_min = -math.radians(laser.fov_deg) / 2
    angles = a_min + inc * np.arange(n)
    dirs = np.column_stack([np.cos(angles + robot.yaw), np.sin(angles + robot.yaw)])
    best = np.full(n, np.inf)
    inten = np.full(n, laser.low)
    # segments: (p0, p1, is_face, strip half width)
    segs: list[tuple[FloatArray, FloatArray, bool]] = []
    for obj in objects:
        for f in range(4):
            fp = face_pose(obj.pose, f, obj.payload.size)
            w = face_width(f, obj.payload.size)
            ea = np.array([-math.sin(fp.yaw), math.cos(fp.yaw)])
            c = np.array([fp.x, fp.y])
            segs.append((c - ea * w / 2, c + ea * w / 2, True))
    if walls is not None:
        wx, wy = walls
        pts = [np.array(q, float) for q in ((0, 0), (wx, 0), (wx, wy), (0, wy))]
        for i in range(4):
            segs.append((pts[i], pts[(i + 1) % 4], False))
    origin = np.array([robot.x, robot.y])
    for p0, p1, is_face in segs:
        e = p1 - p0
        # origin + t d = p0 + u e
        det = dirs[:, 0] * (-e[1]) - dirs[:, 1] * (-e[0])
        ok = np.abs(det) > 1e-12
        rhs = p0 - origin
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rhs[0] * (-e[1]) - rhs[1] * (-e[0])) / det
            u = (dirs[:, 0] * rhs[1] - dirs[:, 1] * rhs[0]) / det
        hit = ok & (t > 0) & (u >= 0) & (u <= 1) & (t < best)
        best = np.where(hit, t, best)
        if is_face:
            length = float(np.hypot(*e))
            on_strip = np.abs((u - 0.5) * length) <= box.strip_width / 2
            inten = np.where(hit, np.where(on_strip, laser.high, laser.low), inten)
        else:
            inten = np.where(hit, laser.low, inten)
    ranges = best + rng.normal(0.0, laser.noise_sigma, n)
    ranges = np.where(np.isfinite(best), np.clip(ranges, laser.range_min, laser.range_max), np.inf)
    ranges = np.where(best > laser.range_max, np.inf, ranges)
    inten = np.where(np.isfinite(ranges), inten, 0.0)
    return a_min, inc, ranges, inten
