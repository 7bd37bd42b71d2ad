"""Reflector detection in a planar laser scan (no ROS).

A retro-reflector strip on an object's face returns a much higher intensity than anything
else. `find_reflectors` keeps the high-intensity returns inside the sensing radius, groups
neighbouring ones into clusters (one per strip = one candidate face), rejects clusters of the
wrong size, and estimates each face's outward normal from a line fit of all returns (any
intensity) around the strip. Coordinates are in the laser frame (= base_link in the plane);
`Cluster.transformed(robot_pose)` gives them in the map frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from subgoal_common.errors import InputError
from subgoal_common.geometry import wrap_angle

from .geometry import Pose2D

FloatArray = NDArray[np.float64]
MAX_SCAN_POINTS = 100_000


class ScanError(InputError):
    """A scan that cannot be used; `kind` is its category (empty, size_mismatch, bad_header, nan)."""


@dataclass(frozen=True)
class Scan:
    """The parts of a sensor_msgs/LaserScan this package uses."""

    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: FloatArray
    intensities: FloatArray

    def angles(self) -> FloatArray:
        out: FloatArray = self.angle_min + self.angle_increment * np.arange(len(self.ranges), dtype=np.float64)
        return out


@dataclass(frozen=True)
class ReflectorParams:
    sensing_radius: float = 0.8
    intensity_threshold: float = 500.0
    cluster_gap: float = 0.05  # max distance between neighbouring returns of one strip
    max_index_gap: int = 2  # a strip may miss this many rays minus one (dropouts)
    min_points: int = 3
    max_width: float = 0.12  # a strip is 0.06 m wide; wider bright clusters are not reflectors
    fit_radius: float = 0.12  # returns within this distance of the strip fit the face line
    fit_inlier: float = 0.03
    max_nan_fraction: float = 0.5


@dataclass(frozen=True)
class Cluster:
    """One reflector cluster: centre, outward normal estimate (yaw), width, number of returns."""

    x: float
    y: float
    normal_yaw: float
    normal_fitted: bool  # False: too few face returns for a fit, normal_yaw points at the sensor
    width: float
    n: int

    def transformed(self, pose: Pose2D) -> Cluster:
        """This cluster expressed in the parent frame of `pose` (e.g. laser -> map with the robot pose)."""
        x, y = pose.transform(self.x, self.y)
        return replace(self, x=x, y=y, normal_yaw=wrap_angle(self.normal_yaw + pose.yaw))


def validate_scan(scan: Scan, max_nan_fraction: float = 0.5) -> None:
    """Raise ScanError unless the scan is usable."""
    n = len(scan.ranges)
    if n == 0:
        raise ScanError("scan has no ranges", "empty")
    if n > MAX_SCAN_POINTS:
        raise ScanError(f"scan has {n} ranges, more than {MAX_SCAN_POINTS}", "size_mismatch")
    header = (scan.angle_min, scan.angle_max, scan.angle_increment, scan.range_min, scan.range_max)
    if not all(math.isfinite(v) for v in header) or scan.angle_increment == 0.0 or scan.range_max <= 0.0:
        raise ScanError("scan angles or range limits are not finite and positive", "bad_header")
    if abs(scan.angle_increment * (n - 1)) > 2.0 * math.pi + 1e-6:
        raise ScanError("scan covers more than a full turn", "bad_header")
    expected = (scan.angle_max - scan.angle_min) / scan.angle_increment + 1.0
    if abs(expected - n) > 1.5:
        raise ScanError(f"scan has {n} ranges but its angles imply {expected:.0f}", "size_mismatch")
    if len(scan.intensities) != n:
        raise ScanError(f"scan has {len(scan.intensities)} intensities for {n} ranges", "size_mismatch")
    nan = int(np.count_nonzero(np.isnan(scan.ranges)))
    if nan == n or nan > max_nan_fraction * n:
        raise ScanError(f"{nan} of {n} ranges are NaN", "nan")


def scan_points(scan: Scan, max_range: float | None = None) -> tuple[FloatArray, NDArray[np.intp]]:
    """(N, 2) laser-frame points of the valid returns (finite, within limits) and their ray indices."""
    r = scan.ranges
    hi = scan.range_max if max_range is None else min(scan.range_max, max_range)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= scan.range_min) & (r <= hi)
    idx = np.flatnonzero(ok)
    a = scan.angles()[idx]
    pts = np.column_stack([r[idx] * np.cos(a), r[idx] * np.sin(a)])
    return pts, idx


def fit_face_line(
    points: FloatArray,
    centre: tuple[float, float],
    radius: float,
    inlier_tol: float,
    sensor: tuple[float, float] = (0.0, 0.0),
    min_points: int = 5,
    min_span: float = 0.0,
) -> tuple[Pose2D, float, int] | None:
    """Fit a line to the points near `centre`: (face pose, span, inliers) or None.

    The pose is `centre` projected onto the line, with yaw = the line's normal that points
    toward `sensor` (a visible face's outward normal). Two inlier refits drop points of an
    adjacent face or of clutter.
    """
    if len(points) < min_points:
        return None
    c = np.asarray(centre, dtype=np.float64)
    sel = points[np.hypot(points[:, 0] - c[0], points[:, 1] - c[1]) <= radius]
    if len(sel) < min_points:
        return None
    normal = np.zeros(2)
    mean = sel.mean(axis=0)
    for _ in range(3):
        mean = sel.mean(axis=0)
        cov = np.cov((sel - mean).T)
        _w, v = np.linalg.eigh(cov)
        direction = v[:, 1]
        normal = np.array([-direction[1], direction[0]])
        resid = np.abs((sel - mean) @ normal)
        keep = resid <= inlier_tol
        if keep.all() or keep.sum() < min_points:
            break
        sel = sel[keep]
    if len(sel) < min_points:
        return None
    direction = np.array([normal[1], -normal[0]])
    proj = (sel - mean) @ direction
    span = float(proj.max() - proj.min())
    if span < min_span:
        return None
    if float((np.asarray(sensor) - mean) @ normal) < 0.0:
        normal = -normal
    on_line = c - float((c - mean) @ normal) * normal
    return Pose2D(float(on_line[0]), float(on_line[1]), math.atan2(normal[1], normal[0])), span, len(sel)


def find_reflectors(
    scan: Scan,
    params: ReflectorParams | None = None,
    points: tuple[FloatArray, NDArray[np.intp]] | None = None,
) -> list[Cluster]:
    """Reflector clusters (laser frame) of a validated scan, nearest first.

    points: scan_points(scan) if already computed.
    """
    prm = params or ReflectorParams()
    pts, idx = points if points is not None else scan_points(scan)
    if len(pts) == 0:
        return []
    inten = scan.intensities[idx]
    dist = np.hypot(pts[:, 0], pts[:, 1])
    with np.errstate(invalid="ignore"):
        bright = np.isfinite(inten) & (inten >= prm.intensity_threshold) & (dist <= prm.sensing_radius)
    b = np.flatnonzero(bright)
    groups: list[list[int]] = []
    for k in b:
        if groups:
            last = groups[-1][-1]
            if idx[k] - idx[last] <= prm.max_index_gap and float(np.hypot(*(pts[k] - pts[last]))) <= prm.cluster_gap:
                groups[-1].append(int(k))
                continue
        groups.append([int(k)])
    out: list[Cluster] = []
    for g in groups:
        if len(g) < prm.min_points:
            continue
        gp = pts[g]
        width = float(np.hypot(*(gp[-1] - gp[0])))
        if width > prm.max_width:
            continue
        cx, cy = (float(v) for v in gp.mean(axis=0))
        fit = fit_face_line(pts, (cx, cy), prm.fit_radius, prm.fit_inlier, min_span=prm.fit_radius)
        if fit is not None:
            face, _span, _n = fit
            out.append(Cluster(face.x, face.y, face.yaw, True, width, len(g)))
        else:
            out.append(Cluster(cx, cy, math.atan2(-cy, -cx), False, width, len(g)))
    out.sort(key=lambda c: math.hypot(c.x, c.y))
    return out
