"""Cell decomposition of the configuration space of the robot, empty or carrying an object.

The robot is a disk; carrying object i adds the object's rectangle, rigidly attached at the
inverse of its holding pose. Configurations are (heading layer k, row r, column q): cell
centres ((q + 0.5) * cell, (r + 0.5) * cell) and headings 2*pi*k/K. A configuration is free
when the footprint keeps at least `clearance` from every obstacle; with
clearance >= cell * sqrt(2) / 2 every straight move between neighbouring free cell centres,
the short hop from an exact pose to an adjacent free centre, and a straight shortcut whose
densely sampled points all fall in free cells, is collision free.
`rot_free[k]` holds where the whole sweep from heading k to k+1 is free (sampled so that no
point of the footprint moves more than `sweep_step` between samples), so orientation changes
never pass through walls.

Static obstacles (walls outside the field, boxes) come from an occupancy grid and are
dilated by a per-layer footprint kernel once; movable objects are exact rectangles whose
C-obstacle templates are computed with the separating-axis test and cached by the pose's
sub-cell offset and angle, so composing a state's masks is a few array ORs.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy.signal import fftconvolve

from .geometry import BoolArray, FloatArray, point_rect_distance, rect_corners
from .gridsearch import SearchWorkspace, inside_any_polygon, stamp_runs

TEMPLATE_CACHE_SIZE = 4096
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class GridSpec:
    """The field [0, width] x [0, height] cut into square cells."""

    width: float
    height: float
    cell: float

    # cached: the planners ask for them tens of thousands of times per library chunk
    @cached_property
    def nx(self) -> int:
        return math.ceil(self.width / self.cell - 1e-9)

    @cached_property
    def ny(self) -> int:
        return math.ceil(self.height / self.cell - 1e-9)

    def centres(self) -> tuple[FloatArray, FloatArray]:
        """x (W,) and y (H,) coordinates of the cell centres."""
        xs = (np.arange(self.nx, dtype=np.float64) + 0.5) * self.cell
        ys = (np.arange(self.ny, dtype=np.float64) + 0.5) * self.cell
        return xs, ys


@dataclass(frozen=True)
class Footprint:
    """Robot disk plus an optional attached rectangle (pose in the robot frame, size)."""

    radius: float
    rect_pose: tuple[float, float, float] | None = None
    rect_size: tuple[float, float] | None = None

    @property
    def reach(self) -> float:
        """Largest distance of any footprint point from the robot centre."""
        if self.rect_pose is None or self.rect_size is None:
            return self.radius
        corners = rect_corners(np.array(self.rect_pose), np.array(self.rect_size))
        return max(self.radius, float(np.linalg.norm(corners, axis=-1).max()))

    def rect_corners_at(self, heading: float | FloatArray) -> FloatArray:
        """Attached rectangle's corners (..., 4, 2) relative to the robot centre at the heading(s)."""
        assert self.rect_pose is not None and self.rect_size is not None
        x, y, th = self.rect_pose
        h = np.asarray(heading, dtype=np.float64)
        c, s = np.cos(h), np.sin(h)
        pose = np.stack([c * x - s * y, s * x + c * y, h + th], axis=-1)
        return rect_corners(pose, np.array(self.rect_size))


def _normals(corners: FloatArray) -> FloatArray:
    """The two unit edge normals (2, 2) of a rectangle."""
    e = np.stack([corners[1] - corners[0], corners[3] - corners[0]])
    normals: FloatArray = e / np.linalg.norm(e, axis=-1, keepdims=True)
    return normals


def footprint_hits_rect(
    points: FloatArray, fp: Footprint, headings: FloatArray, obstacle: FloatArray, clearance: float
) -> BoolArray:
    """(M,) whether the footprint at robot positions `points` (M, 2), at ANY of `headings`, comes
    closer than `clearance` to the rectangle with corners `obstacle` (4, 2).

    The attached rectangle uses the separating-axis test of the Minkowski difference,
    inflated by `clearance` along the axes (square corners: slightly conservative).
    """
    hit = _rect_distance(points, obstacle) < fp.radius + clearance
    if fp.rect_pose is None:
        return np.asarray(hit)
    b_normals = _normals(obstacle)
    heads = np.atleast_1d(np.asarray(headings, dtype=np.float64))
    f = fp.rect_corners_at(heads)  # (Hd, 4, 2)
    e = np.stack([f[:, 1] - f[:, 0], f[:, 3] - f[:, 0]], axis=1)
    f_normals = e / np.linalg.norm(e, axis=-1, keepdims=True)  # (Hd, 2, 2)
    normals = np.concatenate([np.broadcast_to(b_normals, (len(heads), 2, 2)), f_normals], axis=1)
    normals = np.concatenate([normals, -normals], axis=1)  # (Hd, 8, 2)
    # p collides at heading h iff for every axis n: n.p < max_b n.b - min_f n.f + clearance
    h_lim = (np.einsum("ck,hak->hac", obstacle, normals).max(axis=2)
             - np.einsum("hck,hak->hac", f, normals).min(axis=2) + clearance)  # (Hd, 8)
    hit |= inside_any_polygon(np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(normals),
                              np.ascontiguousarray(h_lim))
    return np.asarray(hit)


def _rect_distance(points: FloatArray, corners: FloatArray) -> FloatArray:
    """Distance from points (M, 2) to one filled rectangle (4, 2 corners, in order); 0 inside."""
    centre = corners.mean(axis=0)
    u = corners[1] - corners[0]
    v = corners[3] - corners[0]
    lu, lv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    rel = points - centre
    du = np.maximum(np.abs(rel @ (u / lu)) - 0.5 * lu, 0.0)
    dv = np.maximum(np.abs(rel @ (v / lv)) - 0.5 * lv, 0.0)
    return np.asarray(np.hypot(du, dv))


def footprint_hits_any(
    point: FloatArray, fp: Footprint, headings: FloatArray, obstacles: FloatArray, clearance: float
) -> bool:
    """Whether the footprint with its centre at `point` (2,), at ANY of `headings`, comes closer than
    `clearance` to any of the rectangles `obstacles` (S, 4, 2): the exact check of one pose's
    small rotation (an exact pose between heading layers)."""
    if len(obstacles) == 0:
        return False
    if (point_rect_distance(point[None, :], obstacles) < fp.radius + clearance).any():
        return True
    if fp.rect_pose is None:
        return False
    e = np.stack([obstacles[:, 1] - obstacles[:, 0], obstacles[:, 3] - obstacles[:, 0]], axis=1)  # (S, 2, 2)
    b_normals = e / np.linalg.norm(e, axis=-1, keepdims=True)
    for heading in headings:
        f = fp.rect_corners_at(float(heading)) + point[None, :]
        fn = _normals(f)
        normals = np.concatenate([b_normals, np.broadcast_to(fn, (len(obstacles), 2, 2))], axis=1)
        normals = np.concatenate([normals, -normals], axis=1)  # (S, 8, 2)
        hb = np.einsum("sck,sak->sac", obstacles, normals).max(axis=2)  # (S, 8)
        hf = np.einsum("ck,sak->sac", f, normals).min(axis=2)
        # separating-axis test on the 8 axes (both signs): overlap within `clearance` on all of them
        if (hb - hf + clearance > 0).all(axis=1).any():
            return True
    return False


def template_runs(blocked: BoolArray) -> IntArray:
    """The blocked cells of a template (2, K, h, w) as runs (R, 5): rows (l, k, r, a, b) for
    blocked[l, k, r, a:b] all True. Stamping runs costs a few stores per row, where OR-ing the
    template's slice into a mask paid numpy's per-row overhead on every one of its 2*K*h short
    rows (issue 19: the largest share of mask building in the library build)."""
    L, K, h, w = blocked.shape
    padded = np.zeros((L * K * h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = blocked.reshape(-1, w)
    step = np.diff(padded, axis=1)
    rows, starts = np.nonzero(step == 1)
    _, ends = np.nonzero(step == -1)  # row-major order: the end of every run pairs with its start
    return np.ascontiguousarray(np.column_stack([rows // (K * h), (rows // h) % K, rows % h, starts, ends]),
                                dtype=np.int64)


class CSpace:
    """Free-configuration masks of one footprint on one static map, for any object placement."""

    def __init__(
        self,
        grid: GridSpec,
        occupied: BoolArray,
        footprint: Footprint,
        n_layers: int,
        clearance: float,
        sweep_step: float,
    ) -> None:
        if occupied.shape != (grid.ny, grid.nx):
            raise ValueError(f"occupancy shape {occupied.shape} != grid {(grid.ny, grid.nx)}")
        self.grid = grid
        self.footprint = footprint
        self.n_layers = 1 if footprint.rect_pose is None else n_layers
        self.clearance = clearance
        self.headings = 2.0 * math.pi * np.arange(self.n_layers) / self.n_layers
        reach = footprint.reach
        # headings sampled along each rotation sweep k -> k+1
        dtheta = 2.0 * math.pi / self.n_layers
        n_sweep = max(2, math.ceil(reach * dtheta / sweep_step) + 1)
        self._sweeps = [np.linspace(h, h + dtheta, n_sweep) for h in self.headings]
        self._pad = math.ceil((reach + clearance) / grid.cell) + 1
        blocked_free, blocked_rot = self._static(occupied)
        self.static_blocked = np.stack([blocked_free, blocked_rot])  # (2, K, H, W)
        self._templates: OrderedDict[tuple[float, ...], tuple[int, int, IntArray]] = OrderedDict()
        # the placed templates by the exact pose and size bytes: most masks place objects that stood
        # there in the previous state too, and the rounded key below costs more than the lookup
        self._placed: OrderedDict[tuple[bytes, bytes], tuple[int, int, IntArray]] = OrderedDict()
        self.workspace = SearchWorkspace(self.n_layers * grid.ny * grid.nx)

    # --- static part -------------------------------------------------------------------------
    def _kernels(self) -> tuple[BoolArray, BoolArray]:
        """Per layer, the cell offsets whose (full) square the footprint at a cell centre hits."""
        p = self._pad
        c = self.grid.cell
        off = np.arange(-p, p + 1)
        dq, dr = np.meshgrid(off, off)
        half = 0.5 * c
        square = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        k_free = np.zeros((self.n_layers, 2 * p + 1, 2 * p + 1), dtype=bool)
        k_rot = np.zeros_like(k_free)
        # Translate the robot instead of the square: robot at -offset relative to a square at 0.
        pts = -np.stack([dq.ravel() * c, dr.ravel() * c], axis=1)
        for k in range(self.n_layers):
            k_free[k] = footprint_hits_rect(pts, self.footprint, self.headings[k : k + 1], square,
                                            self.clearance).reshape(dq.shape)
            k_rot[k] = footprint_hits_rect(pts, self.footprint, self._sweeps[k], square,
                                           self.clearance).reshape(dq.shape)
        return k_free, k_rot

    def _static(self, occupied: BoolArray) -> tuple[BoolArray, BoolArray]:
        p = self._pad
        H, W = occupied.shape
        padded = np.ones((H + 2 * p, W + 2 * p), dtype=np.float32)  # outside the field is wall
        padded[p : p + H, p : p + W] = occupied
        k_free, k_rot = self._kernels()
        out = []
        for kern in (k_free, k_rot):
            # blocked[r, q] = any_d occupied[(r, q) + d] * kern[d]: correlate = convolve with flipped kernel
            # (mode "full": output index i holds field cell i - 2p of the padded input's field cells)
            conv = fftconvolve(padded[None], kern[:, ::-1, ::-1].astype(np.float32), mode="full", axes=(1, 2))
            out.append(np.ascontiguousarray(conv[:, 2 * p : 2 * p + H, 2 * p : 2 * p + W] > 0.5))
        return out[0], out[1]

    # --- movable objects ----------------------------------------------------------------------
    def _template(self, pose: FloatArray, size: FloatArray) -> tuple[int, int, IntArray]:
        """(row0, col0, runs) of a rectangle at pose, placed on the grid: `template_runs` of its
        blocked template (2, K, h, w) whose cell (0, 0) lies at grid cell (row0, col0)."""
        exact = (np.asarray(pose, dtype=np.float64).tobytes(), np.asarray(size, dtype=np.float64).tobytes())
        placed = self._placed.get(exact)
        if placed is None:
            placed = self._placed[exact] = self._place_template(pose, size)
            if len(self._placed) > TEMPLATE_CACHE_SIZE:
                self._placed.popitem(last=False)
        return placed

    def _place_template(self, pose: FloatArray, size: FloatArray) -> tuple[int, int, IntArray]:
        """_template without the exact-pose cache: the template by rounded key, placed."""
        c = self.grid.cell
        fx, fy = pose[0] / c, pose[1] / c
        bq, br = math.floor(fx), math.floor(fy)
        # keys (and the template's geometry) at 1e-5 cell and 1e-7 rad: poses that differ by float
        # rounding share a template; the geometric error is far below the clearance
        key = (round(fx - bq, 5), round(fy - br, 5), round(float(pose[2]) % (2 * math.pi), 7),
               round(float(size[0]), 6), round(float(size[1]), 6))
        hit = self._templates.get(key)
        if hit is not None:
            self._templates.move_to_end(key)
            r0, q0, runs = hit
            return br + r0, bq + q0, runs
        extent = 0.5 * math.hypot(float(size[0]), float(size[1]))
        p = math.ceil((self.footprint.reach + extent + self.clearance) / c) + 1
        off = np.arange(-p, p + 1)
        dq, dr = np.meshgrid(off, off)
        # local frame: base cell's lower-left corner at the origin
        pts = np.stack([(dq.ravel() + 0.5) * c, (dr.ravel() + 0.5) * c], axis=1)
        local_pose = np.array([key[0] * c, key[1] * c, key[2]])
        corners = rect_corners(local_pose, np.array([key[3], key[4]]))
        blocked = np.zeros((2, self.n_layers, 2 * p + 1, 2 * p + 1), dtype=bool)
        for k in range(self.n_layers):
            blocked[0, k] = footprint_hits_rect(pts, self.footprint, self.headings[k : k + 1], corners,
                                                self.clearance).reshape(dq.shape)
            blocked[1, k] = footprint_hits_rect(pts, self.footprint, self._sweeps[k], corners,
                                                self.clearance).reshape(dq.shape)
        runs = template_runs(blocked)
        self._templates[key] = (-p, -p, runs)
        if len(self._templates) > TEMPLATE_CACHE_SIZE:
            self._templates.popitem(last=False)
        return br - p, bq - p, runs

    def masks(self, poses: FloatArray, sizes: FloatArray) -> tuple[BoolArray, BoolArray]:
        """Free masks (K, H, W) for translation and for rotation sweeps, with these objects placed."""
        blocked = self.static_blocked.copy()
        for pose, size in zip(poses, sizes, strict=True):
            r0, q0, runs = self._template(pose, size)
            stamp_runs(blocked, runs, r0, q0)  # blocked |= the template, clipped to the grid
        free = ~blocked
        return free[0], free[1]
