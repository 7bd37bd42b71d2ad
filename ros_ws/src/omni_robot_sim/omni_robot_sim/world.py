"""The simulated field: a pybullet DIRECT world with walls, static boxes, QR-faced objects and the robot.

Physical model (kinematic, honest about collisions rather than dynamics):
- the robot is a cylinder of the scenario radius, driven by a commanded body-frame velocity
  (vx, vy, wz), limited in speed and acceleration; each physics step the new pose is tested with
  `getClosestPoints` against walls, static boxes and objects (and, when carrying, the carried
  object is tested too); a colliding step is shortened or reduced to the component that is
  free (sliding along a wall), otherwise refused. Nothing interpenetrates by more than 0.1 mm
  (boxes get a 10 um collision margin, see `_sharp`; a property test checks it independently).
- `lift()` attaches the object whose holding pose (object pose ∘ holding) the robot is at,
  within tolerance; the carried object then moves rigidly with the robot and collides as part
  of it; `lower()` leaves it where it is.
- command watchdog: a command older than `cmd_timeout` (sim time) is replaced by zero.
Sensors: `scan()` (rayTestBatch, reflector strips detected from the hit point on an object's
face), `camera()` (the configured renderer: `render_tiny` = getCameraImage with TinyRenderer,
`render_columns` = columns.py, the same images ~25x faster, the default; identical poses give
the identical image, so an unchanged view is not rendered again), drifting odometry, ground truth.
No rclpy here.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import cv2
import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from subgoal_common.geometry import compose, inverse, quaternion_from_yaw, wrap_angle
from subgoal_common.scenario import Scenario

from .columns import ColumnRenderer, Lighting, Surface
from .config import N_FACES, SimConfig
from .odometry import DriftingOdometry
from .textures import FaceTexture, pack_atlas, render_object_faces

FloatArray = NDArray[np.float64]
Image = NDArray[np.uint8]

WALL_THICKNESS = 0.1
PANEL = 0.25  # m, edge length of the visual panels of walls and obstacles
PENETRATION_TOLERANCE = 1e-4  # m; resting contact (distance 0) is allowed
BOX_MARGIN = 1e-5  # m, collision margin of every box (see _sharp)
RAY_GROUP = 1  # everything the laser can see
ROBOT_GROUP = 2  # the robot's own body: invisible to its laser
WALL_RGBA = (0.82, 0.82, 0.80, 1.0)
OBSTACLE_RGBA = (0.45, 0.50, 0.58, 1.0)
LIGHT_DIRECTION = (0.4, -0.3, 1.0)
LIGHT_AMBIENT = 0.75
LIGHT_DIFFUSE = 0.25


class LiftStatus(Enum):
    """Outcome of a lift or lower request."""

    LIFTED = "lifted"
    LOWERED = "lowered"
    REFUSED = "refused"


@dataclass(frozen=True)
class LiftResult:
    """What `lift()`/`lower()` did; `message` is the object id on a successful lift."""

    status: LiftStatus
    object_id: str | None
    message: str

    @property
    def ok(self) -> bool:
        return self.status is not LiftStatus.REFUSED


@dataclass(frozen=True)
class ScanData:
    """One laser sweep: ranges (+inf no return, -inf too close, REP-117) and intensities."""

    stamp_ns: int
    angle_min: float
    angle_increment: float
    ranges: NDArray[np.float32]
    intensities: NDArray[np.float32]


@dataclass(frozen=True)
class StepReport:
    """What the last physics step did to the base."""

    blocked: bool
    blocker: str | None


FREE_STEP = StepReport(blocked=False, blocker=None)


@dataclass(frozen=True)
class _Static:
    body: int
    name: str
    aabb: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax


class SimWorld:
    """A scenario's field in its own pybullet DIRECT client, stepped by the caller."""

    def __init__(self, scenario: Scenario, cfg: SimConfig | None = None) -> None:
        self.scenario = scenario
        self.cfg = cfg if cfg is not None else SimConfig()
        problems = self.cfg.validate()
        if problems:
            raise ValueError(problems[0])
        self._rng = np.random.default_rng(self.cfg.seed)
        self._client = pb.connect(pb.DIRECT)
        if self._client < 0:
            raise RuntimeError("cannot start a pybullet DIRECT client")
        self._step_ns = round(self.cfg.physics_dt * 1e9)
        self.time_ns = 0
        self._statics: list[_Static] = []
        self._object_body: dict[str, int] = {}
        self._body_object: dict[int, int] = {}
        self._object_pose = {o.id: np.array(o.start, dtype=np.float64) for o in scenario.objects}
        self._radius = {o.id: 0.5 * math.hypot(*o.size) for o in scenario.objects}
        self._object_name = {o.id: f"object {o.id}" for o in scenario.objects}
        self.face_textures: dict[tuple[str, int], FaceTexture] = {}
        self._build_field()
        self._build_objects()
        self._robot = self._build_robot()
        self._static_targets = tuple((st.body, st.name, st.aabb) for st in self._statics)
        self._pose = np.array(scenario.robot_start, dtype=np.float64)
        self.travelled = 0.0  # m the base has moved (ground truth, every physics step): the moving distance
        self._vel = np.zeros(3)
        self._cmd = np.zeros(3)
        self._cmd_ns: int | None = None
        self.watchdog_stops = 0  # how often a moving command expired (cmd_timeout without a new one)
        self._lifted: str | None = None
        self._carry_rel = np.zeros(3)
        self.odometry = DriftingOdometry(self.cfg, self._rng)
        self.last_step = StepReport(blocked=False, blocker=None)
        self._place_robot(self._pose)
        self._ray_setup()
        self._camera_setup()
        self._image_cache: tuple[tuple[float, ...], Image] | None = None

    # ------------------------------------------------------------------ construction
    def _static_box(self, name: str, x0: float, y0: float, x1: float, y1: float, height: float) -> None:
        """An axis-aligned static box for collisions and the laser (its look is a separate mesh)."""
        c = self._client
        half = (0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * height)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        body = pb.createMultiBody(
            0.0, col, -1, basePosition=(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * height), physicsClientId=c
        )
        pb.setCollisionFilterGroupMask(body, -1, RAY_GROUP, RAY_GROUP, physicsClientId=c)
        _sharp(body, c)
        _hide(body, c)
        self._statics.append(_Static(body, name, (x0, y0, x1, y1)))

    def _build_field(self) -> None:
        """Walls around [0, w] x [0, h] and the static obstacles.

        Their visuals are meshes of small panels (`PANEL` m) of the faces that can be seen from
        inside the field: TinyRenderer rasterises each triangle's whole screen bounding box, so
        long triangles seen at grazing angles cost far more than small ones (measured: -28 %)."""
        w, h, t, zh = self.scenario.width, self.scenario.height, WALL_THICKNESS, self.cfg.wall_height
        wall_boxes = {
            "west wall": (-t, -t, 0.0, h + t),
            "east wall": (w, -t, w + t, h + t),
            "south wall": (0.0, -t, w, 0.0),
            "north wall": (0.0, h, w, h + t),
        }
        walls = _MeshBuilder()
        walls.sides(((0.0, 0.0), (w, 0.0), (w, h), (0.0, h)), zh, inward=True)
        for name, (x0, y0, x1, y1) in wall_boxes.items():
            self._static_box(name, x0, y0, x1, y1, zh)
            walls.top(x0, y0, x1, y1, zh)
        oh = self.cfg.obstacle_height
        boxes = _MeshBuilder()
        for k, box in enumerate(self.scenario.obstacles):
            x0, y0, x1, y1 = box.x, box.y, box.x + box.width, box.y + box.height
            self._static_box(f"obstacle {k}", x0, y0, x1, y1, oh)
            boxes.sides(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), oh, inward=False)
            boxes.top(x0, y0, x1, y1, oh)
        # a mesh without a texture samples garbage in TinyRenderer: give it a plain white one
        white = np.full((4, 4, 3), 255, dtype=np.uint8)
        with tempfile.TemporaryDirectory(prefix="omni_sim_tex_") as tmp:
            texture = self._load_texture(white, Path(tmp) / "white.png")
        self._field_meshes = ((walls, WALL_RGBA), (boxes, OBSTACLE_RGBA))
        for mesh, rgba in self._field_meshes:
            if not mesh.indices:
                continue
            vis = pb.createVisualShape(
                pb.GEOM_MESH,
                vertices=mesh.verts,
                indices=mesh.indices,
                normals=mesh.normals,
                uvs=[[0.5, 0.5]] * len(mesh.verts),
                rgbaColor=rgba,
                physicsClientId=self._client,
            )
            body = pb.createMultiBody(0.0, -1, vis, physicsClientId=self._client) if vis >= 0 else -1
            if body < 0:
                raise RuntimeError("pybullet cannot build the field's visual mesh")
            pb.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=rgba, physicsClientId=self._client)

    def _load_texture(self, image: Image, path: Path) -> int:
        """Write an RGB image to path and load it as a pybullet texture."""
        if not cv2.imwrite(str(path), np.ascontiguousarray(image[..., ::-1])):
            raise RuntimeError(f"cannot write texture {path}")
        texture = int(pb.loadTexture(str(path), physicsClientId=self._client))
        if texture < 0:
            raise RuntimeError(f"pybullet cannot load texture {path}")
        return texture

    def _build_objects(self) -> None:
        c = self._client
        height = self.cfg.object_height
        with tempfile.TemporaryDirectory(prefix="omni_sim_tex_") as tmp:
            for index, obj in enumerate(self.scenario.objects):
                faces = render_object_faces(obj, self.cfg)
                for f in faces:
                    self.face_textures[(obj.id, f.face)] = f
                atlas = pack_atlas(faces)
                texture = self._load_texture(atlas.image, Path(tmp) / f"object_{index}.png")
                verts, uvs, normals, indices = _object_mesh(obj.size, height, atlas.regions)
                vis = pb.createVisualShape(
                    pb.GEOM_MESH,
                    vertices=verts,
                    indices=indices,
                    uvs=uvs,
                    normals=normals,
                    rgbaColor=(1.0, 1.0, 1.0, 1.0),
                    physicsClientId=c,
                )
                col = pb.createCollisionShape(
                    pb.GEOM_BOX,
                    halfExtents=(0.5 * obj.size[0], 0.5 * obj.size[1], 0.5 * height),
                    collisionFramePosition=(0.0, 0.0, 0.5 * height),
                    physicsClientId=c,
                )
                x, y, th = obj.start
                body = pb.createMultiBody(
                    0.0, col, vis, basePosition=(x, y, 0.0), baseOrientation=quaternion_from_yaw(th), physicsClientId=c
                )
                if vis < 0 or col < 0 or body < 0:
                    raise RuntimeError(f"pybullet cannot build object {obj.id}")
                pb.changeVisualShape(body, -1, textureUniqueId=texture, physicsClientId=c)
                pb.setCollisionFilterGroupMask(body, -1, RAY_GROUP, RAY_GROUP, physicsClientId=c)
                _sharp(body, c)
                self._object_body[obj.id] = body
                self._body_object[body] = index

    def _build_robot(self) -> int:
        c = self._client
        col = pb.createCollisionShape(
            pb.GEOM_CYLINDER,
            radius=self.scenario.robot_radius,
            height=self.cfg.robot_height,
            collisionFramePosition=(0.0, 0.0, 0.5 * self.cfg.robot_height),
            physicsClientId=c,
        )
        body = pb.createMultiBody(0.0, col, -1, basePosition=(0.0, 0.0, 0.0), physicsClientId=c)
        # the robot never takes part in ray tests or broadphase pairs (its own laser is inside it)
        pb.setCollisionFilterGroupMask(body, -1, ROBOT_GROUP, 0, physicsClientId=c)
        _hide(body, c)
        body_id: int = body
        return body_id

    def _ray_setup(self) -> None:
        n = self.cfg.n_rays
        self._angle_min = -0.5 * self.cfg.laser_fov
        self._ray_angles = self._angle_min + self.cfg.laser_increment * np.arange(n)
        # body id -> scenario object index (or -1), for vectorised lookups of ray hits
        self._body_lut = np.full(max(self._body_object, default=0) + 2, -1, dtype=np.int64)
        for body, index in self._body_object.items():
            self._body_lut[body] = index

    def _camera_setup(self) -> None:
        cfg = self.cfg
        w, h = cfg.image_width, cfg.image_height
        vfov = 2.0 * math.atan(0.5 * h / cfg.focal_px)
        self._projection = pb.computeProjectionMatrixFOV(
            math.degrees(vfov), w / h, cfg.camera_near, cfg.camera_far, physicsClientId=self._client
        )
        # the same scene for the column renderer: every vertical face, textured as in pybullet
        patches: list[Image] = []
        surfaces: list[Surface] = []
        for mesh, rgba in self._field_meshes:
            plain = np.floor(255.0 * np.array(rgba[:3], dtype=np.float32)).astype(np.uint8).reshape(1, 1, 3)
            patches.append(plain)
            for a, b, height, _ in mesh.faces:
                surfaces.append(Surface(a=a, b=b, height=height, patch=len(patches) - 1, texel=1e9))
        for index, obj in enumerate(self.scenario.objects):
            hx, hy = 0.5 * obj.size[0], 0.5 * obj.size[1]
            for k in range(N_FACES):
                tex = self.face_textures[(obj.id, k)]
                nx, ny = round(math.cos(k * math.pi / 2)), round(math.sin(k * math.pi / 2))
                off, half_w = (hx, hy) if k % 2 == 0 else (hy, hx)
                rx, ry = -ny, nx
                a = (nx * off - rx * half_w, ny * off - ry * half_w)
                b = (nx * off + rx * half_w, ny * off + ry * half_w)
                patches.append(tex.image)
                surfaces.append(
                    Surface(a=a, b=b, height=cfg.object_height, patch=len(patches) - 1, texel=tex.texel, body=index)
                )
        self._columns = ColumnRenderer(
            surfaces,
            patches,
            w,
            h,
            cfg.focal_px,
            cfg.camera_height,
            cfg.camera_near,
            cfg.camera_far,
            Lighting(LIGHT_DIRECTION, LIGHT_AMBIENT, LIGHT_DIFFUSE),
        )

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Simulated time in seconds."""
        return self.time_ns * 1e-9

    @property
    def robot_pose(self) -> FloatArray:
        """Ground-truth robot pose (x, y, theta) in map."""
        return self._pose.copy()

    @property
    def velocity(self) -> FloatArray:
        """Current base velocity (vx, vy, wz) in base_link."""
        return self._vel.copy()

    @property
    def lifted(self) -> str | None:
        """Id of the carried object, or None."""
        return self._lifted

    def object_pose(self, object_id: str) -> FloatArray:
        """Ground-truth pose of one object in map."""
        return self._object_pose[object_id].copy()

    def object_poses(self) -> dict[str, FloatArray]:
        """Ground-truth poses of all objects, in scenario order."""
        return {k: v.copy() for k, v in self._object_pose.items()}

    def holding_pose(self, object_id: str) -> FloatArray:
        """Where the robot must be to lift an object: object pose ∘ holding."""
        obj = self.scenario.objects[self.scenario.index(object_id)]
        return compose(self._object_pose[object_id], np.array(obj.holding))

    # ------------------------------------------------------------------ motion
    def set_command(self, vx: float, vy: float, wz: float) -> None:
        """Command a body-frame velocity (clamped to the limits); it expires after cmd_timeout."""
        if not all(math.isfinite(v) for v in (vx, vy, wz)):
            raise ValueError(f"non-finite velocity command ({vx}, {vy}, {wz})")
        speed = math.hypot(vx, vy)
        if speed > self.cfg.max_speed:
            vx, vy = vx * self.cfg.max_speed / speed, vy * self.cfg.max_speed / speed
        wz = max(-self.cfg.max_angular_speed, min(self.cfg.max_angular_speed, wz))
        self._cmd[:] = (vx, vy, wz)
        self._cmd_ns = self.time_ns

    def command_active(self) -> bool:
        """Whether the last command is younger than cmd_timeout."""
        return self._cmd_ns is not None and (self.time_ns - self._cmd_ns) <= round(self.cfg.cmd_timeout * 1e9)

    def step(self, dt: float | None = None) -> None:
        """Advance simulated time by dt (default one physics step), in steps of at most physics_dt."""
        total_ns = self._step_ns if dt is None else round(dt * 1e9)
        if total_ns <= 0:
            return
        n = -(-total_ns // self._step_ns)
        done = 0
        for k in range(n):
            sub = (total_ns * (k + 1)) // n - done
            done += sub
            self._physics_step(sub * 1e-9)
            self.time_ns += sub

    def _physics_step(self, dt: float) -> None:
        if not self.command_active() and self._cmd.any():
            self._cmd[:] = 0.0
            self.watchdog_stops += 1
        self._accelerate(dt)
        if not self._vel.any():
            self.last_step = FREE_STEP
            self.odometry.update(0.0, 0.0, 0.0, dt)
            return
        dx, dy, dth = (float(v) * dt for v in self._vel)
        start = (float(self._pose[0]), float(self._pose[1]), float(self._pose[2]))
        blocker = self._collision(_integrate(start, dx, dy, dth))
        chosen = (dx, dy, dth)
        if blocker is not None:
            chosen = (0.0, 0.0, 0.0)  # unless a fall-back is free:
            # fall-backs: half the step, then its world-axis components (sliding along an
            # axis-aligned wall) with and without the turn, then the turn alone
            c, s = math.cos(start[2]), math.sin(start[2])
            wx, wy = c * dx - s * dy, s * dx + c * dy
            sx, sy = (c * wx, -s * wx), (s * wy, c * wy)
            for cand in (
                (0.5 * dx, 0.5 * dy, 0.5 * dth),
                (sx[0], sx[1], dth),
                (sy[0], sy[1], dth),
                (sx[0], sx[1], 0.0),
                (sy[0], sy[1], 0.0),
                (0.0, 0.0, dth),
            ):
                if any(cand) and self._collision(_integrate(start, *cand)) is None:
                    chosen = cand
                    break
            # the wheels slip against the obstacle: keep only the motion that happened
            self._vel[:] = (chosen[0] / dt, chosen[1] / dt, chosen[2] / dt)
        end = _integrate(start, *chosen)
        if blocker is not None:  # the last collision test left the robot elsewhere
            self._place_robot(end)
        self.travelled += math.hypot(end[0] - start[0], end[1] - start[1])
        self._pose[:] = end
        self.last_step = FREE_STEP if blocker is None else StepReport(blocked=True, blocker=blocker)
        self.odometry.update(chosen[0], chosen[1], chosen[2], dt)

    def _accelerate(self, dt: float) -> None:
        cfg = self.cfg
        dv = self._cmd[:2] - self._vel[:2]
        if cfg.max_accel > 0.0:
            norm = math.hypot(dv[0], dv[1])
            limit = cfg.max_accel * dt
            if norm > limit:
                dv *= limit / norm
        dw = self._cmd[2] - self._vel[2]
        if cfg.max_angular_accel > 0.0:
            limit = cfg.max_angular_accel * dt
            dw = max(-limit, min(limit, dw))
        self._vel[:2] += dv
        self._vel[2] += dw
        self._vel[np.abs(self._vel) < 1e-12] = 0.0

    def _place_robot(self, pose: FloatArray | tuple[float, float, float]) -> None:
        """Move the robot's body (and the carried object's) to a pose."""
        c = self._client
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        pb.resetBasePositionAndOrientation(self._robot, (x, y, 0.0), quaternion_from_yaw(th), physicsClientId=c)
        if self._lifted is not None:
            rx, ry, rth = self._carry_rel
            ct, st = math.cos(th), math.sin(th)
            ox, oy, oth = x + ct * rx - st * ry, y + st * rx + ct * ry, wrap_angle(th + rth)
            self._object_pose[self._lifted][:] = (ox, oy, oth)
            pb.resetBasePositionAndOrientation(
                self._object_body[self._lifted], (ox, oy, 0.0), quaternion_from_yaw(oth), physicsClientId=c
            )

    def _collision(self, pose: FloatArray | tuple[float, float, float]) -> str | None:
        """Place the robot (and its load) at pose; name what it penetrates, or None if free."""
        self._place_robot(pose)
        movers = [(self._robot, float(pose[0]), float(pose[1]), self.scenario.robot_radius)]
        if self._lifted is not None:
            op = self._object_pose[self._lifted]
            movers.append((self._object_body[self._lifted], float(op[0]), float(op[1]), self._radius[self._lifted]))
        targets = list(self._static_targets)
        for oid, body in self._object_body.items():
            if oid != self._lifted:
                ox, oy, r = float(self._object_pose[oid][0]), float(self._object_pose[oid][1]), self._radius[oid]
                targets.append((body, self._object_name[oid], (ox - r, oy - r, ox + r, oy + r)))
        c = self._client
        for mover, mx, my, mr in movers:
            reach = (mr + 1e-3) ** 2
            for body, name, (x0, y0, x1, y1) in targets:
                # cheap 2D rejection: bounding circle against the target's bounding box
                ddx = max(x0 - mx, 0.0, mx - x1)
                ddy = max(y0 - my, 0.0, my - y1)
                if ddx * ddx + ddy * ddy > reach:
                    continue
                for point in pb.getClosestPoints(mover, body, 0.0, physicsClientId=c):
                    if point[8] < -PENETRATION_TOLERANCE:
                        return name
        return None

    def teleport_robot(self, pose: tuple[float, float, float]) -> bool:
        """Put the robot (and its load) at a pose if that pose is free; for tests and set-up."""
        target = np.array(pose, dtype=np.float64)
        if self._collision(target) is not None:
            self._place_robot(self._pose)
            return False
        self._pose = target
        self._vel[:] = 0.0
        self._place_robot(self._pose)
        return True

    # ------------------------------------------------------------------ lift
    def lift(self) -> LiftResult:
        """Lift the object whose holding pose the robot is at (within tolerance), else refuse."""
        if self._lifted is not None:
            return LiftResult(LiftStatus.REFUSED, None, f"refused: already carrying object {self._lifted}")
        best: tuple[float, float, str] | None = None
        for obj in self.scenario.objects:
            hold = self.holding_pose(obj.id)
            dxy = math.hypot(self._pose[0] - hold[0], self._pose[1] - hold[1])
            dth = abs(wrap_angle(float(self._pose[2] - hold[2])))
            if best is None or dxy < best[0]:
                best = (dxy, dth, obj.id)
        assert best is not None  # a scenario has at least one object
        dxy, dth, oid = best
        tol_xy, tol_th = self.cfg.lift_tolerance_xy, self.cfg.lift_tolerance_theta
        if dxy > tol_xy or dth > tol_th:
            return LiftResult(
                LiftStatus.REFUSED,
                None,
                f"refused: not at a holding pose; nearest is object {oid}'s, {dxy:.3f} m and "
                f"{dth:.3f} rad away (tolerance {tol_xy:g} m, {tol_th:g} rad)",
            )
        self._lifted = oid
        self._carry_rel = compose(inverse(self._pose), self._object_pose[oid])
        return LiftResult(LiftStatus.LIFTED, oid, oid)

    def lower(self) -> LiftResult:
        """Set the carried object down where it is."""
        if self._lifted is None:
            return LiftResult(LiftStatus.REFUSED, None, "refused: nothing is lifted")
        oid = self._lifted
        self._lifted = None
        x, y, th = self._object_pose[oid]
        return LiftResult(LiftStatus.LOWERED, oid, f"lowered object {oid} at ({x:.3f}, {y:.3f}, {th:.3f})")

    # ------------------------------------------------------------------ sensors
    def scan(self) -> ScanData:
        """A laser sweep from the robot's current pose."""
        return self.scan_from(self._pose)

    def scan_from(self, pose: FloatArray | tuple[float, float, float]) -> ScanData:
        """A laser sweep from a sensor at base_link pose `pose` (laser_height above the floor)."""
        cfg = self.cfg
        x, y, th = (float(v) for v in pose)
        z = cfg.laser_height
        angles = th + self._ray_angles
        n = len(angles)
        reach = cfg.laser_range_max
        starts = np.empty((n, 3))
        starts[:] = (x, y, z)
        ends = np.stack([x + reach * np.cos(angles), y + reach * np.sin(angles), np.full(n, z)], axis=1)
        hits = pb.rayTestBatch(starts, ends, numThreads=0, collisionFilterMask=RAY_GROUP, physicsClientId=self._client)
        columns = tuple(zip(*hits, strict=True))  # body, link, fraction, position, normal
        body = np.array(columns[0], dtype=np.int64)
        frac = np.array(columns[2], dtype=np.float64)
        hit = body >= 0
        true_range = frac * reach
        measured = true_range + (self._rng.normal(0.0, cfg.laser_noise, n) if cfg.laser_noise > 0.0 else 0.0)
        ranges = np.full(n, np.inf)
        ranges[hit] = measured[hit]
        ranges[hit & (measured > cfg.laser_range_max)] = np.inf
        ranges[hit & (measured < cfg.laser_range_min)] = -np.inf
        valid = np.isfinite(ranges)
        intensities = np.zeros(n)
        intensities[valid] = cfg.surface_intensity
        reflect = self._reflector_hits(columns[3], columns[4], body, valid)
        intensities[reflect] = cfg.reflector_intensity
        return ScanData(
            stamp_ns=self.time_ns,
            angle_min=self._angle_min,
            angle_increment=cfg.laser_increment,
            ranges=ranges.astype(np.float32),
            intensities=intensities.astype(np.float32),
        )

    def _reflector_hits(
        self,
        positions: tuple[object, ...],
        normals: tuple[object, ...],
        body: NDArray[np.int64],
        valid: NDArray[np.bool_],
    ) -> NDArray[np.bool_]:
        """Rays whose hit point lies on a reflector strip of an object face."""
        n = len(body)
        out = np.zeros(n, dtype=bool)
        obj_index = np.where(body >= 0, self._body_lut[np.clip(body, 0, len(self._body_lut) - 1)], -1)
        sel = np.nonzero(valid & (obj_index >= 0))[0]
        if len(sel) == 0:
            return out
        pos = np.array([positions[i] for i in sel], dtype=np.float64)
        nrm = np.array([normals[i] for i in sel], dtype=np.float64)
        ids = [self.scenario.objects[i].id for i in obj_index[sel]]
        poses = np.array([self._object_pose[i] for i in ids])
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        rel = pos[:, :2] - poses[:, :2]
        local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)
        local_n = np.stack([c * nrm[:, 0] + s * nrm[:, 1], -s * nrm[:, 0] + c * nrm[:, 1]], axis=1)
        face_normals = np.array([(math.cos(k * math.pi / 2), math.sin(k * math.pi / 2)) for k in range(N_FACES)])
        face = np.argmax(local_n @ face_normals.T, axis=1)
        lateral = np.where(face % 2 == 0, local[:, 1], local[:, 0])
        height_ok = (pos[:, 2] >= 0.0) & (pos[:, 2] <= self.cfg.reflector_height)
        on_strip = (np.abs(lateral) <= 0.5 * self.cfg.reflector_width) & height_ok
        out[sel[on_strip]] = True
        return out

    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) of the rendered image, pixel centres at integer coordinates.

        TinyRenderer samples pixel (col, row) at screen point (col, H - 1 - row) of an OpenGL
        viewport whose centre is (W/2, H/2): so cx = W/2 and cy = H/2 - 1 (checked by a test).
        """
        f = self.cfg.focal_px
        return f, f, 0.5 * self.cfg.image_width, 0.5 * self.cfg.image_height - 1.0

    def camera(self) -> Image:
        """The forward camera's RGB image (H x W x 3 uint8, read-only) at the current poses."""
        key = (*self._pose.tolist(), *(v for p in self._object_pose.values() for v in p.tolist()))
        if self._image_cache is not None and self._image_cache[0] == key:
            return self._image_cache[1]
        image = self.render_from(self._pose)
        image.flags.writeable = False
        self._image_cache = (key, image)
        return image

    def render_from(self, pose: FloatArray | tuple[float, float, float]) -> Image:
        """Render the camera image for a base_link pose with the configured renderer."""
        if self.cfg.camera_renderer == "columns":
            return self.render_columns(pose)
        return self.render_tiny(pose)

    def render_columns(self, pose: FloatArray | tuple[float, float, float]) -> Image:
        """The camera image by the column ray caster (columns.py): TinyRenderer's image, faster."""
        x, y, th = (float(v) for v in pose)
        poses = np.array(list(self._object_pose.values()), dtype=np.float64).reshape(-1, 3)
        return self._columns.render((x, y, th), poses)

    def render_tiny(self, pose: FloatArray | tuple[float, float, float]) -> Image:
        """The camera image by pybullet's getCameraImage (TinyRenderer), camera at camera_height along +x."""
        cfg = self.cfg
        x, y, th = (float(v) for v in pose)
        eye = (x, y, cfg.camera_height)
        target = (x + math.cos(th), y + math.sin(th), cfg.camera_height)
        view = pb.computeViewMatrix(eye, target, (0.0, 0.0, 1.0), physicsClientId=self._client)
        w, h = cfg.image_width, cfg.image_height
        result = pb.getCameraImage(
            w,
            h,
            view,
            self._projection,
            renderer=pb.ER_TINY_RENDERER,
            shadow=0,
            flags=pb.ER_NO_SEGMENTATION_MASK,
            lightDirection=LIGHT_DIRECTION,
            lightAmbientCoeff=LIGHT_AMBIENT,
            lightDiffuseCoeff=LIGHT_DIFFUSE,
            lightSpecularCoeff=0.0,
            physicsClientId=self._client,
        )
        rgba = np.asarray(result[2], dtype=np.uint8).reshape(h, w, 4)
        return np.ascontiguousarray(rgba[..., :3])

    # ------------------------------------------------------------------ map
    def occupancy(self) -> NDArray[np.int8]:
        """Static map (rows = y, cols = x, cell = scenario cell, origin (0, 0)): 100 where a static
        obstacle overlaps a cell, else 0. The grid covers exactly the walled field, so the
        walls are its border: everything outside the grid is wall."""
        sc = self.scenario
        cell = sc.cell
        nx = round(sc.width / cell)
        ny = round(sc.height / cell)
        grid = np.zeros((ny, nx), dtype=np.int8)
        eps = 1e-9
        for b in sc.obstacles:
            i0 = max(0, math.floor((b.x + eps) / cell))
            i1 = min(nx, math.ceil((b.x + b.width - eps) / cell))
            j0 = max(0, math.floor((b.y + eps) / cell))
            j1 = min(ny, math.ceil((b.y + b.height - eps) / cell))
            grid[j0:j1, i0:i1] = 100
        return grid

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if self._client >= 0:
            pb.disconnect(physicsClientId=self._client)
            self._client = -1

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _sharp(body: int, client: int) -> None:
    """A 10 um collision margin on a box instead of pybullet's 1 mm: the margin rounds the box's
    edges, so distances near a corner came out up to 0.41 mm too large (a disk could sink that far
    into a corner); with 10 um the error is below 0.01 mm. (A zero margin breaks ray tests.)"""
    pb.changeDynamics(body, -1, collisionMargin=BOX_MARGIN, physicsClientId=client)


def _hide(body: int, client: int) -> None:
    """Keep a collision-only body out of the camera (pybullet renders collision shapes of bodies
    without a visual shape; zero alpha makes TinyRenderer skip them)."""
    pb.changeVisualShape(body, -1, rgbaColor=(0.0, 0.0, 0.0, 0.0), physicsClientId=client)


def _integrate(start: tuple[float, float, float], dx: float, dy: float, dth: float) -> tuple[float, float, float]:
    """Pose after a body-frame displacement (dx, dy in the start frame, rotated at mid-step)."""
    mid = start[2] + 0.5 * dth
    c, s = math.cos(mid), math.sin(mid)
    return (start[0] + c * dx - s * dy, start[1] + s * dx + c * dy, wrap_angle(start[2] + dth))


class _MeshBuilder:
    """Triangles of vertical panels and horizontal tops, counter-clockwise seen from outside."""

    def __init__(self) -> None:
        self.verts: list[list[float]] = []
        self.normals: list[list[float]] = []
        self.indices: list[int] = []
        # each vertical face as (left end, right end seen from the front, height, outward normal)
        self.faces: list[tuple[tuple[float, float], tuple[float, float], float, tuple[float, float]]] = []

    def quad(self, corners: list[list[float]], normal: list[float]) -> None:
        """Two triangles; corners counter-clockwise seen from the side the normal points to."""
        base = len(self.verts)
        self.verts += corners
        self.normals += [normal] * 4
        self.indices += [base, base + 1, base + 2, base, base + 2, base + 3]

    def sides(self, polygon: tuple[tuple[float, float], ...], height: float, inward: bool) -> None:
        """Vertical faces along a counter-clockwise polygon, facing out (or in), cut into panels."""
        n = len(polygon)
        for k in range(n):
            a, b = polygon[k], polygon[(k + 1) % n]
            if inward:
                a, b = b, a
            length = math.dist(a, b)
            nx, ny = (b[1] - a[1]) / length, -(b[0] - a[0]) / length  # right-hand normal of a->b
            self.faces.append((a, b, height, (nx, ny)))
            pieces = max(1, math.ceil(length / PANEL - 1e-9))
            for i in range(pieces):
                p = (a[0] + (b[0] - a[0]) * i / pieces, a[1] + (b[1] - a[1]) * i / pieces)
                q = (a[0] + (b[0] - a[0]) * (i + 1) / pieces, a[1] + (b[1] - a[1]) * (i + 1) / pieces)
                # seen from the normal's side a->b runs left to right: p bottom, q bottom, q top, p top
                self.quad(
                    [[p[0], p[1], 0.0], [q[0], q[1], 0.0], [q[0], q[1], height], [p[0], p[1], height]], [nx, ny, 0.0]
                )

    def top(self, x0: float, y0: float, x1: float, y1: float, height: float) -> None:
        """The upward face of an axis-aligned box."""
        self.quad([[x0, y0, height], [x1, y0, height], [x1, y1, height], [x0, y1, height]], [0.0, 0.0, 1.0])


def _object_mesh(
    size: tuple[float, float], height: float, regions: tuple[tuple[float, float, float, float], ...]
) -> tuple[list[list[float]], list[list[float]], list[list[float]], list[int]]:
    """Vertices, uvs, normals and triangle indices of an object's four textured sides and its top.

    Face k has outward normal (cos k*pi/2, sin k*pi/2); seen from outside its texture's right
    runs along the normal turned +90 deg, its top up. Triangles are counter-clockwise seen from
    outside (TinyRenderer culls back faces)."""
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    verts: list[list[float]] = []
    uvs: list[list[float]] = []
    normals: list[list[float]] = []
    indices: list[int] = []
    for k in range(N_FACES):
        nx, ny = round(math.cos(k * math.pi / 2)), round(math.sin(k * math.pi / 2))
        rx, ry = -ny, nx
        off = hx if k % 2 == 0 else hy
        half_w = hy if k % 2 == 0 else hx
        cx, cy = nx * off, ny * off
        u0, v0, u1, v1 = regions[k]
        base = len(verts)
        # bottom-left, bottom-right, top-right, top-left (seen from outside)
        verts += [
            [cx - rx * half_w, cy - ry * half_w, 0.0],
            [cx + rx * half_w, cy + ry * half_w, 0.0],
            [cx + rx * half_w, cy + ry * half_w, height],
            [cx - rx * half_w, cy - ry * half_w, height],
        ]
        # texture v runs up from the image's bottom row
        uvs += [[u0, 1.0 - v1], [u1, 1.0 - v1], [u1, 1.0 - v0], [u0, 1.0 - v0]]
        normals += [[float(nx), float(ny), 0.0]] * 4
        indices += [base, base + 1, base + 2, base, base + 2, base + 3]
    u0, v0, u1, v1 = regions[N_FACES]
    base = len(verts)
    verts += [[-hx, -hy, height], [hx, -hy, height], [hx, hy, height], [-hx, hy, height]]
    uvs += [[u0, 1.0 - v1], [u1, 1.0 - v1], [u1, 1.0 - v0], [u0, 1.0 - v0]]
    normals += [[0.0, 0.0, 1.0]] * 4
    indices += [base, base + 1, base + 2, base, base + 2, base + 3]
    return verts, uvs, normals, indices
