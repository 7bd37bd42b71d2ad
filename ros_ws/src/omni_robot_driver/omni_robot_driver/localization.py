"""Localisation: drifting odometry corrected by matching each laser scan against the known map.

Method (the real robot localised with its laser against the known map; this is a small,
deterministic version of that):

1. **Signed distance field.** The occupancy grid (outside = wall) is upsampled to a fine lattice
   (cell / 5, i.e. 1 cm for the 5 cm map) and two Euclidean distance transforms give, at every
   lattice point, the signed distance to the boundary of the occupied cells (positive in free
   space, negative inside walls). Bilinear interpolation makes it exact along axis-aligned walls
   (a few mm off only right at convex corners) and differentiable across the wall surface.
2. **Prediction.** Odometry poses are buffered with their stamps; a scan is matched at the odom
   pose interpolated at the scan's stamp, mapped through the current map->odom correction. The
   prior's covariance grows with the odometry increment since the last scan (`odom_noise_per_m`,
   `odom_noise_per_rad`).
3. **Matching (MAP Gauss-Newton).** The scan points (base_link) are placed at the predicted pose;
   points within `object_margin` of a known object (objects are not in /map; the carried one
   included) are dropped; the rest are matched by minimising
   sum_i w_i d(T p_i)^2 / sigma^2 + (T - prior)' P^-1 (T - prior) over T = (x, y, theta), where d is
   the signed distance, w_i Huber weights, and points with |d| above a gate (shrinking from
   `scan_gate` to 3 sigma over the iterations) are outliers (unknown objects, clutter). The
   scan's information is capped at `effective_points` independent points (neighbouring rays are
   not independent), so odometry and scan blend like a Kalman update, and a direction the scan
   cannot see (a long corridor) keeps the odometry prior.
4. **Correction.** The matched pose gives map->odom = T_map_base(scan) * T_odom_base(scan)^-1; the
   localised pose at any odom stamp is map->odom * odom. A match with too few inliers, or one that
   would move the pose by more than `max_correction`, is not used (the prior carries on).
5. **Start-up.** On the first scan, a correlative search (score sum exp(-d^2 / 2 (3 cm)^2) over a
   grid of poses around the initial pose, `init_search_xy` / `init_search_yaw`) seeds the match, so
   a start pose off by a few centimetres or degrees is recovered.

No rclpy here.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt
from subgoal_common.geometry import compose, inverse, point_rect_distance, wrap_angle
from subgoal_common.occupancy import MapGrid

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

FINE_FACTOR = 5  # lattice points per map cell (per axis)
MAX_LATTICE = 4_000_000  # lattice points at most (coarser for huge maps)
PAD_M = 0.5  # m of wall around the grid in the field
SEARCH_SIGMA = 0.03  # m, width of the correlative search's score kernel


class SignedDistanceField:
    """Signed distance (m) to the occupied cells' boundary, positive in free space, on a fine lattice."""

    def __init__(self, grid: MapGrid) -> None:
        factor = FINE_FACTOR
        cells = grid.nx * grid.ny
        while factor > 1 and cells * factor * factor > MAX_LATTICE:
            factor -= 1
        h = grid.cell / factor
        pad = math.ceil(PAD_M / h)
        occ = np.repeat(np.repeat(grid.occupied.astype(bool), factor, axis=0), factor, axis=1)
        occ = np.pad(occ, pad, mode="constant", constant_values=True)
        free = ~occ
        if not free.any():
            raise ValueError("the map has no free cell")
        # distance between lattice-cell centres, minus half a cell: the distance to the boundary
        d_out = distance_transform_edt(free) * h - 0.5 * h
        d_in = distance_transform_edt(occ) * h - 0.5 * h
        self.values = np.where(free, d_out, -d_in).astype(np.float64)
        self.step = h
        self.x0 = grid.origin[0] - pad * h  # lower-left corner of the lattice
        self.y0 = grid.origin[1] - pad * h

    def lookup(self, pts: FloatArray) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Bilinear signed distance (N,), its gradient (N, 2) and validity (N,) at map points (N, 2)."""
        h = self.step
        u = (pts[:, 0] - self.x0) / h - 0.5
        v = (pts[:, 1] - self.y0) / h - 0.5
        j0 = np.floor(u).astype(np.int64)
        i0 = np.floor(v).astype(np.int64)
        ny, nx = self.values.shape
        valid = (j0 >= 0) & (j0 < nx - 1) & (i0 >= 0) & (i0 < ny - 1)
        j0 = np.clip(j0, 0, nx - 2)
        i0 = np.clip(i0, 0, ny - 2)
        fu = u - j0
        fv = v - i0
        a00 = self.values[i0, j0]
        a01 = self.values[i0, j0 + 1]
        a10 = self.values[i0 + 1, j0]
        a11 = self.values[i0 + 1, j0 + 1]
        d = (1 - fu) * (1 - fv) * a00 + fu * (1 - fv) * a01 + (1 - fu) * fv * a10 + fu * fv * a11
        gx = ((1 - fv) * (a01 - a00) + fv * (a11 - a10)) / h
        gy = ((1 - fu) * (a10 - a00) + fu * (a11 - a01)) / h
        return d, np.stack([gx, gy], axis=1), valid


class MatchStatus(Enum):
    """Outcome of one scan match."""

    OK = "ok"
    TOO_FEW_POINTS = "too_few_points"
    TOO_LARGE = "correction_too_large"


@dataclass(frozen=True)
class MatchSettings:
    """Tunables of `ScanMatcher.match` (see the module docstring)."""

    sigma: float = 0.01
    gate: float = 0.1
    min_points: int = 30
    effective_points: int = 50
    max_correction: float = 0.25
    max_iterations: int = 15
    max_points: int = 240  # a denser scan is thinned evenly (its information is capped anyway)


@dataclass(frozen=True)
class MatchResult:
    """Matched pose and covariance, inliers used and their RMS distance to the map."""

    status: MatchStatus
    pose: FloatArray
    cov: FloatArray
    inliers: int = 0
    rms: float = math.nan

    @property
    def ok(self) -> bool:
        return self.status is MatchStatus.OK


def scan_points(angle_min: float, angle_increment: float, ranges: NDArray[np.floating], range_min: float,
                range_max: float) -> FloatArray:
    """Points (N, 2) in the laser frame of the valid returns (finite, within [range_min, range_max])."""
    r = np.asarray(ranges, dtype=np.float64)
    angles = angle_min + angle_increment * np.arange(len(r))
    ok = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    return np.stack([r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])], axis=1)


def transform(points: FloatArray, pose: FloatArray) -> FloatArray:
    """Points (N, 2) in the frame `pose` to the parent frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.stack([pose[0] + c * points[:, 0] - s * points[:, 1], pose[1] + s * points[:, 0] + c * points[:, 1]],
                    axis=1)


class ScanMatcher:
    """Scan-to-map matching on a signed distance field (MAP Gauss-Newton with a pose prior)."""

    def __init__(self, sdf: SignedDistanceField, settings: MatchSettings | None = None) -> None:
        self.sdf = sdf
        self.settings = settings or MatchSettings()

    def match(self, points: FloatArray, prior: FloatArray, prior_cov: FloatArray) -> MatchResult:
        """Best pose of the scan points (N, 2, robot frame) against the map, near the prior."""
        st = self.settings
        if len(points) > st.max_points:
            points = points[:: math.ceil(len(points) / st.max_points)]
        prior = np.asarray(prior, dtype=np.float64)
        info_prior = np.linalg.inv(prior_cov)
        pose = prior.copy()
        inv_var = 1.0 / (st.sigma * st.sigma)
        min_gate = 3.0 * st.sigma
        H = np.zeros((3, 3))
        n_in, rms = 0, math.nan
        for it in range(st.max_iterations):
            gate = max(min_gate, st.gate * (0.6 ** max(0, it - 1)))
            q = transform(points, pose)
            d, g, valid = self.sdf.lookup(q)
            inl = valid & (np.abs(d) < gate)
            n_in = int(inl.sum())
            if n_in < st.min_points:
                return MatchResult(MatchStatus.TOO_FEW_POINTS, prior, prior_cov, n_in)
            r = d[inl]
            gi = g[inl]
            rel = q[inl] - pose[:2]
            J = np.column_stack([gi[:, 0], gi[:, 1], -gi[:, 0] * rel[:, 1] + gi[:, 1] * rel[:, 0]])
            k = 1.5 * st.sigma
            w = np.where(np.abs(r) <= k, 1.0, k / np.maximum(np.abs(r), 1e-12))
            scale = inv_var * min(1.0, st.effective_points / n_in)
            H = scale * (J.T * w) @ J
            b = scale * (J.T * w) @ r
            e = pose - prior
            e[2] = wrap_angle(float(e[2]))
            delta = -np.linalg.solve(H + info_prior, b + info_prior @ e)
            pose = pose + delta
            pose[2] = wrap_angle(float(pose[2]))
            rms = float(np.sqrt(np.mean(r * r)))
            if it >= 3 and abs(delta[0]) < 1e-5 and abs(delta[1]) < 1e-5 and abs(delta[2]) < 1e-5:
                break
        cov = np.linalg.inv(H + info_prior)
        cov = 0.5 * (cov + cov.T)
        moved = math.hypot(pose[0] - prior[0], pose[1] - prior[1])
        if moved > st.max_correction or abs(wrap_angle(float(pose[2] - prior[2]))) > st.max_correction:
            return MatchResult(MatchStatus.TOO_LARGE, prior, prior_cov, n_in, rms)
        return MatchResult(MatchStatus.OK, pose, cov, n_in, rms)

    def search(self, points: FloatArray, center: FloatArray, half_xy: float, half_yaw: float,
               step_xy: float = 0.02, step_yaw: float = 0.02) -> tuple[FloatArray, float]:
        """Correlative search: the grid pose around `center` whose scan lies best on the walls,
        and its score (sum of exp(-d^2 / 2 s^2), s = 3 cm, per point: 1 = all on walls)."""
        nx = max(0, math.floor(half_xy / step_xy + 1e-9))
        ny = nx
        nt = max(0, math.floor(half_yaw / step_yaw + 1e-9))
        offs = np.arange(-nx, nx + 1) * step_xy
        dx, dy = np.meshgrid(offs, np.arange(-ny, ny + 1) * step_xy)
        shifts = np.stack([dx.ravel(), dy.ravel()], axis=1)  # (S, 2)
        best = (np.asarray(center, dtype=np.float64).copy(), -1.0)
        n = max(1, len(points))
        for dt in np.arange(-nt, nt + 1) * step_yaw:
            pose = np.array([center[0], center[1], wrap_angle(float(center[2] + dt))])
            base = transform(points, pose)  # (N, 2)
            allpts = (base[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
            d, _, valid = self.sdf.lookup(allpts)
            score = np.where(valid, np.exp(-0.5 * (d / SEARCH_SIGMA) ** 2), 0.0).reshape(len(shifts), -1).sum(axis=1)
            k = int(np.argmax(score))
            if score[k] / n > best[1]:
                best = (np.array([pose[0] + shifts[k, 0], pose[1] + shifts[k, 1], pose[2]]), float(score[k] / n))
        return best


class ScanOutcome(Enum):
    """What `Localizer.add_scan` did with a scan."""

    CORRECTED = "corrected"
    ODOMETRY_ONLY = "odometry_only"  # the match was refused; the pose follows odometry
    WAIT = "wait"  # no odometry at or after the scan's stamp yet: offer the scan again later
    STALE = "stale"  # older than the odometry history (or no odometry at all for too long)


@dataclass(frozen=True)
class LocalizerSettings:
    """Tunables of the odometry prior and the use of matches."""

    odom_noise_per_m: float = 0.03
    odom_noise_per_rad: float = 0.03
    object_margin: float = 0.05
    init_search_xy: float = 0.15
    init_search_yaw: float = 0.15
    history_ns: int = 3_000_000_000
    initial_sigma: float = 0.02


@dataclass(frozen=True)
class ScanUpdate:
    """Result of one scan: the outcome, the pose at the scan's stamp, and the match (if run)."""

    outcome: ScanOutcome
    pose: FloatArray | None = None
    match: MatchResult | None = None
    correction: float = 0.0  # m the pose at the scan moved by this update


@dataclass
class _History:
    """Odometry poses by stamp (ns), oldest first."""

    stamps: list[int] = field(default_factory=list)
    poses: list[FloatArray] = field(default_factory=list)


class Localizer:
    """Keeps the map->odom correction from odometry and scans; answers localised poses by stamp."""

    def __init__(self, matcher: ScanMatcher, initial_pose: FloatArray, settings: LocalizerSettings | None = None,
                 ) -> None:
        self.matcher = matcher
        self.settings = settings or LocalizerSettings()
        self.map_odom = np.asarray(initial_pose, dtype=np.float64).copy()  # odom starts at (0, 0, 0)
        s = self.settings.initial_sigma
        self.cov = np.diag([s * s, s * s, s * s])
        self._hist = _History()
        self._last_odom: FloatArray | None = None  # odom pose at the last scan update
        self._searched = self.settings.init_search_xy <= 0.0 and self.settings.init_search_yaw <= 0.0
        self.scans_used = 0
        self.scans_refused = 0

    # ------------------------------------------------------------------ odometry
    def add_odometry(self, stamp_ns: int, odom_pose: FloatArray) -> FloatArray:
        """Buffer an odom pose; returns the localised pose at that stamp."""
        h = self._hist
        pose = np.asarray(odom_pose, dtype=np.float64).copy()
        if h.stamps and stamp_ns < h.stamps[-1]:  # time went back (a restarted simulation)
            h.stamps.clear()
            h.poses.clear()
            self._last_odom = None
        if h.stamps and stamp_ns == h.stamps[-1]:
            h.poses[-1] = pose
        else:
            h.stamps.append(stamp_ns)
            h.poses.append(pose)
        cut = bisect.bisect_left(h.stamps, stamp_ns - self.settings.history_ns)
        if cut > 64:  # drop in chunks: cheap amortised pruning
            del h.stamps[:cut]
            del h.poses[:cut]
        return compose(self.map_odom, pose)

    def odom_at(self, stamp_ns: int) -> FloatArray | None:
        """Odometry interpolated at a stamp inside the history, else None."""
        h = self._hist
        if not h.stamps or stamp_ns > h.stamps[-1] or stamp_ns < h.stamps[0]:
            return None
        k = bisect.bisect_left(h.stamps, stamp_ns)
        if h.stamps[k] == stamp_ns:
            return h.poses[k].copy()
        t0, t1 = h.stamps[k - 1], h.stamps[k]
        a, b = h.poses[k - 1], h.poses[k]
        f = (stamp_ns - t0) / (t1 - t0)
        th = wrap_angle(float(a[2] + f * wrap_angle(b[2] - a[2])))
        return np.array([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), th])

    @property
    def latest(self) -> tuple[int, FloatArray] | None:
        """(stamp ns, localised pose) of the newest odometry, or None before any."""
        h = self._hist
        if not h.stamps:
            return None
        return h.stamps[-1], compose(self.map_odom, h.poses[-1])

    def localized(self, odom_pose: FloatArray) -> FloatArray:
        return compose(self.map_odom, odom_pose)

    # ------------------------------------------------------------------ scans
    def add_scan(self, stamp_ns: int, points: FloatArray, obstacles: FloatArray | None = None) -> ScanUpdate:
        """Correct map->odom with a scan (points (N, 2) in base_link) taken at `stamp_ns`.

        `obstacles` (K, 4, 2): corners of the known objects (map frame) whose points are ignored."""
        h = self._hist
        if not h.stamps or stamp_ns > h.stamps[-1]:
            return ScanUpdate(ScanOutcome.WAIT)
        odom = self.odom_at(stamp_ns)
        if odom is None:
            return ScanUpdate(ScanOutcome.STALE)
        prior = compose(self.map_odom, odom)
        cov = self.cov + self._process_noise(odom)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if obstacles is not None and len(obstacles) and len(pts):
            world = transform(pts, prior)
            near = (point_rect_distance(world[:, None, :], obstacles[None, :, :, :]) < self.settings.object_margin)
            pts = pts[~near.any(axis=1)]
        if not self._searched:
            st = self.settings
            seed, _score = self.matcher.search(pts, prior, st.init_search_xy, st.init_search_yaw)
            self._searched = True
            prior = seed
            cov = np.diag([0.02**2, 0.02**2, 0.02**2])
        result = self.matcher.match(pts, prior, cov)
        self._last_odom = odom
        if not result.ok:
            self.cov = cov
            self.scans_refused += 1
            return ScanUpdate(ScanOutcome.ODOMETRY_ONLY, compose(self.map_odom, odom), result)
        moved = math.hypot(result.pose[0] - prior[0], result.pose[1] - prior[1])
        self.cov = result.cov
        self.map_odom = compose(result.pose, inverse(odom))
        self.scans_used += 1
        return ScanUpdate(ScanOutcome.CORRECTED, result.pose.copy(), result, moved)

    def _process_noise(self, odom: FloatArray) -> FloatArray:
        """Covariance added by the odometry increment since the last scan update."""
        st = self.settings
        if self._last_odom is None:
            return np.zeros((3, 3))
        inc = compose(inverse(self._last_odom), odom)
        dist = math.hypot(inc[0], inc[1])
        turn = abs(float(inc[2]))
        s_xy = st.odom_noise_per_m * dist + 0.0005
        s_th = st.odom_noise_per_rad * (turn + dist) + 0.0005
        return np.diag([s_xy * s_xy, s_xy * s_xy, s_th * s_th])
