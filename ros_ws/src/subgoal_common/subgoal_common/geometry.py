"""Planar geometry on poses (x, y, theta) and oriented rectangles, vectorised with numpy.

Everything here broadcasts over leading dimensions so that collision templates for a whole
grid window are computed in a few array operations.
"""
from __future__ import annotations

import math
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(theta: float) -> float: ...
@overload
def wrap_angle(theta: ArrayLike) -> FloatArray: ...
def wrap_angle(theta: ArrayLike) -> float | FloatArray:
    """Angle(s) wrapped to [-pi, pi): a float for a float (also a numpy scalar), an array otherwise.

    The one angle wrap of the code base (every package imports it from here)."""
    if isinstance(theta, float | int) and not isinstance(theta, bool):
        return float((theta + math.pi) % TWO_PI - math.pi)
    t = np.asarray(theta, dtype=np.float64)
    return np.asarray((t + math.pi) % TWO_PI - math.pi, dtype=np.float64)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rad, about z) of a unit quaternion (x, y, z, w): the z-y-x Euler yaw (REP-103)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation by `yaw` about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def compose(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Pose a followed by pose b given in a's frame (a ∘ b)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape == (3,) and b.shape == (3,):  # the hot path: one pose, no array temporaries
        c1, s1 = math.cos(a[2]), math.sin(a[2])
        th = (a[2] + b[2] + math.pi) % TWO_PI - math.pi
        return np.array([a[0] + c1 * b[0] - s1 * b[1], a[1] + s1 * b[0] + c1 * b[1], th])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def inverse(a: ArrayLike) -> FloatArray:
    """Inverse pose: compose(a, inverse(a)) is the identity."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = -(-s * a[..., 0] + c * a[..., 1])
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def rect_corners(pose: ArrayLike, size: ArrayLike) -> FloatArray:
    """Corners (..., 4, 2), counter-clockwise, of rectangles centred at pose with extents size."""
    pose = np.asarray(pose, dtype=np.float64)
    size = np.asarray(size, dtype=np.float64)
    hx = 0.5 * size[..., 0]
    hy = 0.5 * size[..., 1]
    local = np.stack(
        [np.stack([-hx, -hy], -1), np.stack([hx, -hy], -1), np.stack([hx, hy], -1), np.stack([-hx, hy], -1)],
        axis=-2,
    )
    c = np.cos(pose[..., 2])[..., None]
    s = np.sin(pose[..., 2])[..., None]
    x = pose[..., 0][..., None] + c * local[..., 0] - s * local[..., 1]
    y = pose[..., 1][..., None] + s * local[..., 0] + c * local[..., 1]
    return np.stack([x, y], axis=-1)


def _project(corners: FloatArray, axes: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Min and max of the corners' projections on each axis: (..., n_axes)."""
    proj = np.einsum("...ck,...ak->...ac", corners, axes)
    return np.asarray(proj.min(axis=-1), dtype=np.float64), np.asarray(proj.max(axis=-1), dtype=np.float64)


def _edge_normals(corners: FloatArray) -> FloatArray:
    """Two unit edge normals (..., 2, 2) of a rectangle given by its corners."""
    e0 = corners[..., 1, :] - corners[..., 0, :]
    e1 = corners[..., 3, :] - corners[..., 0, :]
    edges = np.stack([e0, e1], axis=-2)
    norm = np.linalg.norm(edges, axis=-1, keepdims=True)
    normals: FloatArray = edges / np.maximum(norm, 1e-12)
    return normals


def rects_overlap(a: FloatArray, b: FloatArray) -> BoolArray:
    """Whether rectangles a and b (corner arrays, broadcast) overlap with positive area (SAT)."""
    axes = np.concatenate(np.broadcast_arrays(_edge_normals(a), _edge_normals(b)), axis=-2)
    amin, amax = _project(a, axes)
    bmin, bmax = _project(b, axes)
    separated = (amax <= bmin + 1e-12) | (bmax <= amin + 1e-12)
    return np.asarray(~separated.any(axis=-1))


def point_segment_distance(p: FloatArray, s0: FloatArray, s1: FloatArray) -> FloatArray:
    """Distance from points p to segments s0-s1 (all broadcast, last axis 2)."""
    d = s1 - s0
    t = np.einsum("...k,...k->...", p - s0, d) / np.maximum(np.einsum("...k,...k->...", d, d), 1e-18)
    t = np.clip(t, 0.0, 1.0)
    closest = s0 + t[..., None] * d
    return np.asarray(np.linalg.norm(p - closest, axis=-1))


def point_rect_distance(p: FloatArray, corners: FloatArray) -> FloatArray:
    """Distance from points p (..., 2) to filled rectangles (..., 4, 2); 0 inside."""
    p4 = p[..., None, :]
    s0 = corners
    s1 = np.roll(corners, -1, axis=-2)
    edge_d = point_segment_distance(p4, s0, s1).min(axis=-1)
    # inside test: p on the inner side of all four edges (counter-clockwise corners)
    e = s1 - s0
    rel = p4 - s0
    cross = e[..., 0] * rel[..., 1] - e[..., 1] * rel[..., 0]
    inside = (cross >= 0.0).all(axis=-1)
    return np.asarray(np.where(inside, 0.0, edge_d))


def rect_rect_distance(a: FloatArray, b: FloatArray) -> FloatArray:
    """Euclidean distance between filled rectangles a and b (corner arrays, broadcast); 0 if overlapping."""
    a, b = np.broadcast_arrays(a, b)
    a_next = np.roll(a, -1, axis=-2)
    b_next = np.roll(b, -1, axis=-2)
    # corners of a to edges of b, and corners of b to edges of a: (..., 4 corners, 4 edges)
    d_ab = point_segment_distance(a[..., :, None, :], b[..., None, :, :], b_next[..., None, :, :])
    d_ba = point_segment_distance(b[..., :, None, :], a[..., None, :, :], a_next[..., None, :, :])
    dist = np.minimum(d_ab.min(axis=(-1, -2)), d_ba.min(axis=(-1, -2)))
    return np.asarray(np.where(rects_overlap(a, b), 0.0, dist))


def rect_radius(size: ArrayLike) -> float:
    """Radius of the circle circumscribing a rectangle of the given extents."""
    s = np.asarray(size, dtype=np.float64)
    return float(0.5 * math.hypot(float(s[0]), float(s[1])))
