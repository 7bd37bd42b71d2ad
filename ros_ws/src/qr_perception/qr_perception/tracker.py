"""The recognized objects and the unidentified reflector candidates (no ROS).

ObjectTracker: one entry per object id, whichever face it was read from. A new sighting that
agrees with the estimate (within moved_dist / moved_angle) is averaged into it (weighted,
yaw on the circle, total weight capped so later sightings still count); a sighting far off is
held, and a second consecutive far one that agrees with it means the object was moved (e.g. it
is being carried): the estimate restarts there. A single outlier changes nothing. A sighting
whose payload contradicts the known object's (size, target, holding) is refused.

CandidateTracker: reflector clusters in the map frame, merged across scans, that no known
object accounts for. A cluster within associate_dist of a known object's footprint boundary
belongs to that object and is not a candidate; candidates near a newly recognized object are
dropped. A candidate is published once seen in min_hits scans, and forgotten after
miss_limit scans that had it inside the sensing radius and field of view without seeing it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from subgoal_common.geometry import wrap_angle
from subgoal_common.payload import FieldBounds, Payload, PayloadError, encode_payload, parse_payload
from subgoal_common.statefile import StateError, finite_floats

from .geometry import Pose2D, angle_diff, box_distance
from .reflectors import Cluster


@dataclass
class TrackedObject:
    payload: Payload  # the first accepted payload (its `face` is the first face read)
    pose: Pose2D
    weight: float
    index: int  # stable small integer (marker id)
    faces: set[int] = field(default_factory=set)
    seen: int = 0
    last_stamp: float = 0.0
    pending: Pose2D | None = None  # a sighting far from the estimate, waiting for a second one
    pose_stamp: float = 0.0  # stamp of the latest sighting the pose estimate includes (not a pending one)


@dataclass(frozen=True)
class TrackerParams:
    moved_dist: float = 0.08
    moved_angle: float = math.radians(12.0)
    max_weight: float = 10.0
    payload_tolerance: float = 1e-3


class ObjectTracker:
    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = params or TrackerParams()
        self.objects: dict[str, TrackedObject] = {}
        self.version = 0  # incremented on every change (for publishing on change)

    def _same_object(self, a: Payload, b: Payload) -> bool:
        tol = self.params.payload_tolerance
        pairs = list(zip(a.size, b.size, strict=True)) + list(zip(a.target[:2], b.target[:2], strict=True))
        pairs += list(zip(a.holding[:2], b.holding[:2], strict=True))
        if any(abs(x - y) > tol for x, y in pairs):
            return False
        return abs(angle_diff(a.target[2], b.target[2])) <= tol and abs(angle_diff(a.holding[2], b.holding[2])) <= tol

    def observe(self, payload: Payload, pose: Pose2D, weight: float, stamp: float) -> str:
        """Fuse one sighting; returns "new", "updated", "pending" (far from the estimate: held until a
        second one confirms it), "moved" (confirmed: the estimate restarts there), or
        "conflict"/"invalid" (refused)."""
        if not pose.is_finite() or not (weight > 0.0 and math.isfinite(weight)):
            return "invalid"
        obj = self.objects.get(payload.id)
        if obj is None:
            self.objects[payload.id] = TrackedObject(payload, pose, weight, len(self.objects), {payload.face}, 1, stamp,
                                                     pose_stamp=stamp)
            self.version += 1
            return "new"
        if not self._same_object(obj.payload, payload):
            return "conflict"
        obj.faces.add(payload.face)
        obj.seen += 1
        obj.last_stamp = max(obj.last_stamp, stamp)
        self.version += 1
        if not self._near(pose, obj.pose):
            # one far sighting may be an outlier; two consecutive ones that agree mean it moved
            if obj.pending is not None and self._near(pose, obj.pending):
                obj.pose, obj.weight, obj.pending = pose, weight, None
                obj.pose_stamp = max(obj.pose_stamp, stamp)
                return "moved"
            obj.pending = pose
            return "pending"
        obj.pending = None
        total = obj.weight + weight
        f = weight / total
        obj.pose = Pose2D(
            obj.pose.x + f * (pose.x - obj.pose.x),
            obj.pose.y + f * (pose.y - obj.pose.y),
            wrap_angle(obj.pose.yaw + f * angle_diff(pose.yaw, obj.pose.yaw)),
        )
        obj.weight = min(total, self.params.max_weight)
        obj.pose_stamp = max(obj.pose_stamp, stamp)
        return "updated"

    def _near(self, a: Pose2D, b: Pose2D) -> bool:
        p = self.params
        return math.hypot(a.x - b.x, a.y - b.y) <= p.moved_dist and abs(angle_diff(a.yaw, b.yaw)) <= p.moved_angle

    def to_state(self) -> dict[str, Any]:
        """The recognized objects as plain data: what a restarted perception node reads back
        (subgoal_common.statefile), so that no object it had recognized is forgotten."""
        return {"objects": [
            {"payload": encode_payload(o.payload), "pose": [o.pose.x, o.pose.y, o.pose.yaw], "weight": o.weight,
             "index": o.index, "faces": sorted(o.faces), "seen": o.seen, "last_stamp": o.last_stamp,
             "pose_stamp": o.pose_stamp} for o in self.objects.values()]}

    def restore(self, state: dict[str, Any], bounds: FieldBounds | None = None) -> list[str]:
        """Take the objects of `to_state` back (each payload validated again, as if read from a code);
        the ids restored. StateError naming the first entry that is not usable (nothing is taken then)."""
        entries = state.get("objects")
        if not isinstance(entries, list):
            raise StateError("perception state: 'objects' is not a list")
        objects: dict[str, TrackedObject] = {}
        for k, e in enumerate(entries):
            what = f"perception state objects[{k}]"
            if not isinstance(e, dict):
                raise StateError(f"{what}: not an object")
            try:
                payload = parse_payload(str(e.get("payload", "")), bounds)
            except PayloadError as exc:
                raise StateError(f"{what}.payload: {exc}") from None
            x, y, yaw = finite_floats(e.get("pose"), 3, f"{what}.pose")
            weight, last, pose_stamp = (finite_floats([e.get(n)], 1, f"{what}.{n}")[0]
                                        for n in ("weight", "last_stamp", "pose_stamp"))
            index, seen, faces = e.get("index"), e.get("seen"), e.get("faces")
            if not (isinstance(index, int) and isinstance(seen, int) and isinstance(faces, list)
                    and all(isinstance(f, int) and 0 <= f < 4 for f in faces)) or weight <= 0 or payload.id in objects:
                raise StateError(f"{what}: bad index, seen, faces or weight, or {payload.id!r} twice")
            objects[payload.id] = TrackedObject(payload, Pose2D(x, y, yaw), weight, index, set(faces), seen, last,
                                                pose_stamp=pose_stamp)
        self.objects = objects
        self.version += 1
        return list(objects)

    def owner_of(self, x: float, y: float, associate_dist: float) -> TrackedObject | None:
        """The known object whose footprint boundary passes within associate_dist of (x, y)."""
        best: tuple[float, TrackedObject] | None = None
        for obj in self.objects.values():
            d = box_distance(obj.pose, obj.payload.size, x, y)
            if d <= associate_dist and (best is None or d < best[0]):
                best = (d, obj)
        return None if best is None else best[1]


@dataclass
class Candidate:
    x: float
    y: float
    normal_yaw: float
    hits: int = 1
    misses: int = 0
    last_stamp: float = 0.0


@dataclass(frozen=True)
class CandidateParams:
    merge_dist: float = 0.15
    min_hits: int = 2
    miss_limit: int = 10
    associate_dist: float = 0.1
    max_candidates: int = 200


class CandidateTracker:
    def __init__(self, params: CandidateParams | None = None) -> None:
        self.params = params or CandidateParams()
        self.candidates: list[Candidate] = []

    def update(
        self,
        clusters_map: Iterable[Cluster],
        objects: ObjectTracker,
        robot: Pose2D,
        sensing_radius: float,
        fov: tuple[float, float],
        stamp: float,
    ) -> None:
        """Fold one scan's clusters (map frame) in; fov = (angle_min, angle_max) of the scan."""
        p = self.params
        matched: set[int] = set()
        for c in clusters_map:
            if objects.owner_of(c.x, c.y, p.associate_dist) is not None:
                continue
            best: tuple[float, int] | None = None
            for i, cand in enumerate(self.candidates):
                d = math.hypot(cand.x - c.x, cand.y - c.y)
                if d <= p.merge_dist and (best is None or d < best[0]):
                    best = (d, i)
            if best is None:
                if len(self.candidates) < p.max_candidates:
                    self.candidates.append(Candidate(c.x, c.y, c.normal_yaw, last_stamp=stamp))
                    matched.add(len(self.candidates) - 1)
                continue
            cand = self.candidates[best[1]]
            n = min(cand.hits, 10)
            cand.x += (c.x - cand.x) / (n + 1)
            cand.y += (c.y - cand.y) / (n + 1)
            cand.normal_yaw = wrap_angle(cand.normal_yaw + angle_diff(c.normal_yaw, cand.normal_yaw) / (n + 1))
            cand.hits += 1
            cand.misses = 0
            cand.last_stamp = stamp
            matched.add(best[1])
        keep: list[Candidate] = []
        for i, cand in enumerate(self.candidates):
            if i not in matched:
                lx, ly = robot.inverse_transform(cand.x, cand.y)
                bearing = math.atan2(ly, lx)
                # margin so a cluster near the edge of the circle or the field of view is not
                # forgotten because its returns fell just outside
                inside = math.hypot(lx, ly) <= 0.9 * sensing_radius and fov[0] + 0.1 <= bearing <= fov[1] - 0.1
                if inside:
                    cand.misses += 1
            if cand.misses < p.miss_limit:
                keep.append(cand)
        self.candidates = keep
        self.drop_known(objects)

    def drop_known(self, objects: ObjectTracker) -> None:
        self.candidates = [c for c in self.candidates if objects.owner_of(c.x, c.y, self.params.associate_dist) is None]

    def published(self) -> list[Candidate]:
        return [c for c in self.candidates if c.hits >= self.params.min_hits]
