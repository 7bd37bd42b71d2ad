"""A column ray caster that renders the same images as pybullet's TinyRenderer for this world, ~5x faster.

Why: TinyRenderer costs ~10 ms per 640x480 frame plus ~0.2 us per covered pixel (it rasterises
each triangle's whole screen bounding box on one core), 40-50 ms per frame in field3, which
alone caps the simulator below 5x real time at 5 Hz. This world is special: the camera is level
(no pitch or roll), every visible surface is a vertical rectangle standing on the floor (walls,
box sides, object faces; the tops are above the camera and face away from it) and there is no
rendered floor. Then each image column is one horizontal ray: intersect it with the surfaces
(a few dozen segments), and each surface hit at depth t covers the rows whose height
z = camera_height + (cy - row) t / f lies in [0, surface height]; the nearest covering surface
wins. Texels and shading are computed as TinyRenderer does (nearest texel; colour =
floor(floor(texel x rgba) x (ambient + diffuse_coeff x max(0, n.l)))), sampled at the same
pixel positions (column c at u = c, row r at v = r, principal point (W/2, H/2 - 1)), so the two
images agree except for single pixels on edges (tested in test_sim_columns.py).
Pure numpy; no pybullet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

Image = NDArray[np.uint8]
BACKGROUND = 255  # TinyRenderer's clear colour (white)


@dataclass(frozen=True)
class Surface:
    """A vertical rectangle over the segment a -> b (a on the left seen from the front), z in [0, height].

    It is seen only from the side of its right-hand normal (b - a turned -90 deg), which is also
    the normal that shades it. `body` is -1 for a static surface (a, b in map) or the index of
    the moving body whose pose places it (a, b in that body's frame). `patch` indexes the texture
    patches (row 0 = the top edge, column 0 = the left end); `texel` is metres per texel (use a
    huge value for a one-texel plain patch)."""

    a: tuple[float, float]
    b: tuple[float, float]
    height: float
    patch: int
    texel: float
    body: int = -1


@dataclass(frozen=True)
class Lighting:
    """TinyRenderer's directional light: intensity = ambient + min(diffuse x max(0, n.l), 1 - ambient)."""

    direction: tuple[float, float, float]
    ambient: float
    diffuse: float


class ColumnRenderer:
    """Renders W x H RGB images of a set of surfaces from a level pinhole camera."""

    def __init__(
        self,
        surfaces: list[Surface],
        patches: list[Image],
        width: int,
        height: int,
        focal: float,
        camera_height: float,
        near: float,
        far: float,
        lighting: Lighting,
    ) -> None:
        self.width, self.height, self.focal = width, height, focal
        norm = math.sqrt(sum(c * c for c in lighting.direction))
        self._light = np.array(lighting.direction[:2]) / norm
        self._ambient, self._diffuse = lighting.ambient, lighting.diffuse
        self.cx, self.cy = 0.5 * width, 0.5 * height - 1.0
        self.camera_height, self.near, self.far = camera_height, near, far
        # one atlas: patches stacked vertically, left-aligned
        atlas_w = max(p.shape[1] for p in patches)
        rows = [0]
        for p in patches:
            rows.append(rows[-1] + p.shape[0])
        self._atlas = np.zeros((rows[-1], atlas_w, 3), dtype=np.uint8)
        for k, p in enumerate(patches):
            self._atlas[rows[k] : rows[k + 1], : p.shape[1]] = p
        n = len(surfaces)
        self._a = np.array([s.a for s in surfaces], dtype=np.float64).reshape(n, 2)
        self._b = np.array([s.b for s in surfaces], dtype=np.float64).reshape(n, 2)
        self._body = np.array([s.body for s in surfaces], dtype=np.int64)
        self._h = np.array([s.height for s in surfaces], dtype=np.float64)
        self._texel = np.array([s.texel for s in surfaces], dtype=np.float64)
        self._row0 = np.array([rows[s.patch] for s in surfaces], dtype=np.int64)
        self._nrows = np.array([patches[s.patch].shape[0] for s in surfaces], dtype=np.int64)
        self._ncols = np.array([patches[s.patch].shape[1] for s in surfaces], dtype=np.int64)
        self._length = np.linalg.norm(self._b - self._a, axis=1)
        self._col_offsets = (np.arange(width, dtype=np.float64) - self.cx) / focal
        self._rows = np.arange(height, dtype=np.float64)

    def render(self, pose: tuple[float, float, float], body_poses: NDArray[np.float64]) -> Image:
        """The image seen from base_link pose (x, y, theta); body_poses[i] places the surfaces of body i."""
        a, b = self._place(body_poses)
        x, y, th = pose
        fwd = np.array([math.cos(th), math.sin(th)])
        right = np.array([math.sin(th), -math.cos(th)])
        d = fwd[None, :] + self._col_offsets[:, None] * right[None, :]  # (W, 2), unit forward component
        e = b - a  # (Q, 2)
        normal_dot_light = (e[:, 1] * self._light[0] - e[:, 0] * self._light[1]) / self._length
        intensity = (
            self._ambient + np.minimum(self._diffuse * np.maximum(normal_dot_light, 0.0), 1.0 - self._ambient)
        ).astype(np.float32)
        rel = a - np.array([x, y])  # (Q, 2)
        denom = d[None, :, 0] * e[:, None, 1] - d[None, :, 1] * e[:, None, 0]  # cross(d, e): (Q, W)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rel[:, 0:1] * e[:, 1:2] - rel[:, 1:2] * e[:, 0:1]) / denom  # cross(rel, e) / cross(d, e)
            s = (rel[:, 0:1] * d[None, :, 1] - rel[:, 1:2] * d[None, :, 0]) / denom  # cross(rel, d) / cross(d, e)
        # seen from the front: the ray runs against the right-hand normal (e_y, -e_x): cross(d, e) < 0
        valid = (denom < -1e-12) & (s >= 0.0) & (s < 1.0) & (t >= self.near) & (t <= self.far)
        count = valid.sum(axis=0)
        k_max = int(count.max()) if count.size else 0
        image = np.full((self.height, self.width, 3), BACKGROUND, dtype=np.uint8)
        if k_max == 0:
            return image
        t_masked = np.where(valid, t, np.inf)
        order = np.argsort(t_masked, axis=0, kind="stable")[:k_max]  # (K, W) surface index, nearest first
        t_k = np.take_along_axis(t_masked, order, axis=0)
        s_k = np.take_along_axis(np.where(valid, s, 0.0), order, axis=0)
        q_k = np.where(np.isfinite(t_k), order, 0)
        _paint(
            image,
            t_k,
            q_k,
            s_k,
            self._h,
            self._texel,
            self._row0,
            self._nrows,
            self._ncols,
            self._length,
            intensity,
            self._atlas,
            self.cy,
            self.camera_height,
            self.focal,
        )
        return image

    def _place(self, body_poses: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Surface end points in map for the current body poses."""
        a, b = self._a.copy(), self._b.copy()
        moving = self._body >= 0
        if moving.any():
            poses = body_poses[self._body[moving]]
            c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
            for ends, local in ((a, self._a[moving]), (b, self._b[moving])):
                ends[moving, 0] = poses[:, 0] + c[:, 0] * local[:, 0] - s[:, 0] * local[:, 1]
                ends[moving, 1] = poses[:, 1] + s[:, 0] * local[:, 0] + c[:, 0] * local[:, 1]
        return a, b


@nb.njit(cache=True, nogil=True)
def _paint(
    image: Image,
    t_k: NDArray[np.float64],
    q_k: NDArray[np.int64],
    s_k: NDArray[np.float64],
    height: NDArray[np.float64],
    texel: NDArray[np.float64],
    row0: NDArray[np.int64],
    nrows: NDArray[np.int64],
    ncols: NDArray[np.int64],
    length: NDArray[np.float64],
    intensity: NDArray[np.float32],
    atlas: Image,
    cy: float,
    cam_h: float,
    focal: float,
) -> None:
    """Per pixel: the nearest hit of its column whose surface spans the pixel's height, textured and shaded.

    t_k, q_k, s_k (K x W): depth, surface and position along it (0..1) of each column's hits,
    nearest first, t = inf after the last one. A hit at depth t covers the rows whose height
    z(r) = cam_h + (cy - r) t / f lies in [0, h]: one run of rows that contains the horizon
    (every surface is taller than the camera, checked by SimConfig), so the runs of a column,
    taken nearest first, grow one filled run [lo, hi]; each pixel is written once."""
    n_layers, width = t_k.shape
    rows = image.shape[0]
    for c in range(width):
        lo, hi = rows, -1  # filled rows so far (empty)
        for k in range(n_layers):
            t = t_k[k, c]
            if not t < np.inf:
                break
            q = q_k[k, c]
            h = height[q]
            step = t / focal
            # first and last row with 0 <= z <= h, found from the formula and nudged by the exact test
            a = max(int(np.ceil(cy - (h - cam_h) / step)), 0)
            while a < rows and cam_h + (cy - a) * step > h:
                a += 1
            while a > 0 and cam_h + (cy - (a - 1)) * step <= h:
                a -= 1
            b = min(int(np.floor(cy + cam_h / step)), rows - 1)
            while b >= 0 and cam_h + (cy - b) * step < 0.0:
                b -= 1
            while b < rows - 1 and cam_h + (cy - (b + 1)) * step >= 0.0:
                b += 1
            if a > b:
                continue
            tc = min(max(int(np.floor(s_k[k, c] * length[q] / texel[q])), 0), ncols[q] - 1)
            base = row0[q]
            last = nrows[q] - 1
            shade = intensity[q]
            for r in range(a, b + 1):
                if lo <= r <= hi:
                    continue
                z = cam_h + (cy - r) * step
                tr = min(max(int(np.floor((h - z) / texel[q])), 0), last)
                for ch in range(3):
                    image[r, c, ch] = np.uint8(np.float32(atlas[base + tr, tc, ch]) * shade)
            lo, hi = min(lo, a), max(hi, b)
