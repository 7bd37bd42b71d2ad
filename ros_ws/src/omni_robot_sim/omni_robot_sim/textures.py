"""Face textures of the objects: a QR label and a retro-reflector strip on each of the four faces.

Each face image is what is printed on that face, seen from outside (row 0 = the face's top
edge, column 0 = its left edge as seen by a viewer facing the face). Layout, in metres on the
face: the reflector strip (`reflector_width` wide, centred, from the floor to
`reflector_height`) is painted first; the QR label (symbol `qr_size` square between the outer
edges of the finder patterns, centred horizontally, centre at `qr_center_height`, with a white
4-module quiet zone) is stuck over it, so the strip's top is hidden under the label's quiet
zone where they overlap. The laser sees the strip by geometry (see world.py), not by colour.

The texel pitch is an exact fraction of the module size (`TEXELS_PER_MODULE` texels per
module), so a nearest-neighbour renderer never blends two modules.

A valid face carries `subgoal_common.payload.encode_payload` of the object's payload; a
corrupted face (scenario `corrupt_faces`) carries that text truncated by `CORRUPT_CUT`
characters: still a readable QR symbol, but not JSON, so `parse_payload` rejects it.
No pybullet here: pure numpy + segno.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import segno
from numpy.typing import NDArray
from subgoal_common.payload import Payload, encode_payload
from subgoal_common.scenario import ObjectSpec

from .config import N_FACES, SimConfig

Image = NDArray[np.uint8]

TEXELS_PER_MODULE = 3
QUIET_ZONE_MODULES = 4
CORRUPT_CUT = 9
BODY_RGB = (186, 148, 102)  # cardboard
REFLECTOR_RGB = (205, 208, 214)  # silver retro-reflective tape
TOP_RGB = (170, 134, 92)
WHITE = 255
PAD = 2  # replicated texels around each region of an atlas


@dataclass(frozen=True)
class FaceTexture:
    """The printed content of one face."""

    object_id: str
    face: int
    text: str
    corrupt: bool
    image: Image  # H x W x 3 RGB, row 0 = top edge of the face
    texel: float  # metres per texel (both axes)
    width_m: float  # the face's physical width (the image may be up to one texel wider)
    height_m: float
    qr_version: int
    qr_modules: int


@dataclass(frozen=True)
class Atlas:
    """All faces of one object packed into one texture (plus a plain patch for the top)."""

    image: Image
    # per face (0..3) then the top: (u0, v0, u1, v1) as fractions of the atlas, image
    # convention (u to the right, v down from the atlas' top row)
    regions: tuple[tuple[float, float, float, float], ...]


def face_width(size: tuple[float, float], face: int) -> float:
    """Width of a face: faces 0 and 2 (+-x) span the object's y extent, faces 1 and 3 its x extent."""
    return float(size[1] if face % 2 == 0 else size[0])


def face_offset(size: tuple[float, float], face: int) -> float:
    """Distance from the object's centre to the plane of a face."""
    return 0.5 * float(size[0] if face % 2 == 0 else size[1])


def face_text(obj: ObjectSpec, face: int) -> tuple[str, bool]:
    """(text printed on the face, whether the face is deliberately corrupted)."""
    text = encode_payload(Payload(id=obj.id, face=face, size=obj.size, target=obj.goal, holding=obj.holding))
    if face in obj.corrupt_faces:
        return text[:-CORRUPT_CUT], True
    return text, False


def qr_modules(text: str) -> tuple[NDArray[np.bool_], int]:
    """Module matrix (True = dark, no quiet zone) and version of the smallest QR symbol for text."""
    qr = segno.make_qr(text, error="L")
    matrix = np.array([list(row) for row in qr.matrix], dtype=np.uint8) > 0
    version = qr.version
    if not isinstance(version, int):  # a Micro QR version is a string; make_qr never makes one
        raise ValueError(f"unexpected QR version {version!r}")
    return matrix, version


def render_face(obj: ObjectSpec, face: int, cfg: SimConfig) -> FaceTexture:
    """The image printed on one face of an object."""
    text, corrupt = face_text(obj, face)
    modules, version = qr_modules(text)
    n = modules.shape[0]
    texel = cfg.qr_size / (n * TEXELS_PER_MODULE)
    width_m = face_width(obj.size, face)
    height_m = cfg.object_height
    w_px = math.ceil(width_m / texel - 1e-9)
    h_px = math.ceil(height_m / texel - 1e-9)
    img = np.empty((h_px, w_px, 3), dtype=np.uint8)
    img[:] = BODY_RGB
    # reflector strip: centred, from the floor to reflector_height
    c_lo = round((0.5 * width_m - 0.5 * cfg.reflector_width) / texel)
    c_hi = round((0.5 * width_m + 0.5 * cfg.reflector_width) / texel)
    r_lo = round((height_m - cfg.reflector_height) / texel)
    img[r_lo:, max(c_lo, 0) : min(c_hi, w_px)] = REFLECTOR_RGB
    # QR label: white quiet zone + symbol, module-aligned
    symbol = np.kron(modules, np.ones((TEXELS_PER_MODULE, TEXELS_PER_MODULE), dtype=bool))
    qz = QUIET_ZONE_MODULES * TEXELS_PER_MODULE
    label_px = symbol.shape[0] + 2 * qz
    label = np.full((label_px, label_px), WHITE, dtype=np.uint8)
    label[qz : qz + symbol.shape[0], qz : qz + symbol.shape[1]] = np.where(symbol, 0, WHITE)
    top = round((height_m - cfg.qr_center_height) / texel - 0.5 * label_px)
    left = round(0.5 * width_m / texel - 0.5 * label_px)
    if top < 0 or left < 0 or top + label_px > h_px or left + label_px > w_px:
        raise ValueError(
            f"object {obj.id} face {face}: the QR label ({label_px * texel:.3f} m with quiet zone) "
            f"does not fit on the {width_m:.3f} x {height_m:.3f} m face"
        )
    img[top : top + label_px, left : left + label_px] = label[..., None]
    return FaceTexture(
        object_id=obj.id,
        face=face,
        text=text,
        corrupt=corrupt,
        image=img,
        texel=texel,
        width_m=width_m,
        height_m=height_m,
        qr_version=version,
        qr_modules=n,
    )


def render_object_faces(obj: ObjectSpec, cfg: SimConfig) -> tuple[FaceTexture, ...]:
    """The four faces of an object, in face order."""
    return tuple(render_face(obj, k, cfg) for k in range(N_FACES))


def pack_atlas(faces: tuple[FaceTexture, ...]) -> Atlas:
    """Stack the face images (and a plain top patch) vertically, each padded by replicated texels."""
    top_patch = np.empty((8, 8, 3), dtype=np.uint8)
    top_patch[:] = TOP_RGB
    images = [f.image for f in faces] + [top_patch]
    exact = [(f.width_m / f.texel, f.height_m / f.texel) for f in faces] + [(8.0, 8.0)]
    width = max(im.shape[1] for im in images) + 2 * PAD
    height = sum(im.shape[0] + 2 * PAD for im in images)
    atlas = np.zeros((height, width, 3), dtype=np.uint8)
    regions = []
    row = 0
    for im, (ew, eh) in zip(images, exact, strict=True):
        padded = np.pad(im, ((PAD, PAD), (PAD, PAD), (0, 0)), mode="edge")
        atlas[row : row + padded.shape[0], : padded.shape[1]] = padded
        # pad the rest of the row band with the region's right edge, for safety
        atlas[row : row + padded.shape[0], padded.shape[1] :] = padded[:, -1:, :]
        u0, v0 = PAD / width, (row + PAD) / height
        regions.append((u0, v0, u0 + ew / width, v0 + eh / height))
        row += padded.shape[0]
    return Atlas(image=atlas, regions=tuple(regions))
