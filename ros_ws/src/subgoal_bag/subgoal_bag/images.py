"""Camera frames stored as ``sensor_msgs/msg/CompressedImage`` (PNG or JPEG, encoded with OpenCV).

A raw 640x480 rgb8 frame is 921,600 bytes; at 5 Hz that made most of a 1.5-2 GB demo bag. With
``subgoal-bag record --compress-images png`` every ``sensor_msgs/msg/Image`` topic ``T`` is stored
as ``T/compressed`` (image_transport's name for it) of type ``CompressedImage``, its ``format``
field as image_transport writes it (``"rgb8; png compressed bgr8"``), so Foxglove, RViz and
image_transport's subscribers show it. PNG is lossless: a frame decoded from the bag is the frame
the camera sent, bit for bit, so perception on a replay sees exactly what it saw live; JPEG is
smaller but lossy (QR decoding on a replay may differ).

Conversion uses rosbags' CDR (de)serialisation and its Jazzy type store, so it needs no ROS
message classes and runs in the recorder's writer thread (``writer.ThreadedBagWriter``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import cv2
import numpy as np
from rosbags.typesys import Stores, get_typestore

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
MAX_SIDE = 16384
# `header.stamp` (int32 sec, uint32 nanosec) in a serialized Image or CompressedImage: after the
# 4-byte CDR encapsulation header, first field of both
STAMP_START, STAMP_END = 4, 12

# encoding -> (channels, bytes per channel)
_ENCODINGS = {"rgb8": (3, 1), "bgr8": (3, 1), "rgba8": (4, 1), "bgra8": (4, 1), "mono8": (1, 1),
              "8UC1": (1, 1), "mono16": (1, 2), "16UC1": (1, 2)}
_TO_BGR = {"rgb8": cv2.COLOR_RGB2BGR, "rgba8": cv2.COLOR_RGBA2BGRA}


class ImageFormat(StrEnum):
    """How camera frames are stored."""

    NONE = "none"
    """as recorded (``sensor_msgs/msg/Image``)"""
    PNG = "png"
    JPEG = "jpeg"


def compressed_topic(topic: str) -> str:
    """``/camera/image_raw`` -> ``/camera/image_raw/compressed``."""
    return topic.rstrip("/") + "/compressed"


_STORE: Any = None


def _store() -> Any:
    global _STORE
    if _STORE is None:
        _STORE = get_typestore(Stores.ROS2_JAZZY)
    return _STORE


def image_array(msg: Any) -> np.ndarray[Any, Any]:
    """The pixels of a rosbags ``Image`` as an (h, w) or (h, w, c) array; ``ValueError`` if the
    message is inconsistent (size, step, data length) or its encoding is not one we store."""
    enc = str(msg.encoding)
    if enc not in _ENCODINGS:
        raise ValueError(f"unsupported image encoding {enc[:32]!r} (expected one of {', '.join(_ENCODINGS)})")
    channels, depth = _ENCODINGS[enc]
    w, h, step = int(msg.width), int(msg.height), int(msg.step)
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise ValueError(f"image size {w}x{h} out of range")
    if step < w * channels * depth:
        raise ValueError(f"image step {step} is less than width {w} x {channels * depth} bytes")
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size != step * h:
        raise ValueError(f"image data is {data.size} bytes, expected step x height = {step * h}")
    rows = data.reshape(h, step)[:, : w * channels * depth]
    if depth == 2:
        dtype = np.dtype(">u2" if msg.is_bigendian else "<u2")
        pixels: np.ndarray[Any, Any] = rows.copy().view(dtype).astype(np.uint16).reshape(h, w)
        return pixels
    return rows.reshape((h, w) if channels == 1 else (h, w, channels))


@dataclass(frozen=True)
class ImageCompressor:
    """``Image`` CDR in, ``CompressedImage`` CDR out (same header). A ``Transform`` for the writer."""

    fmt: ImageFormat = ImageFormat.PNG
    jpeg_quality: int = 90
    png_level: int = 1
    """zlib level 1 and the 'sub' filter on every row: OpenCV's default (adaptive filter choice
    per row) took 2.5x as long and was not smaller (a 640x480 test frame: 42 ms and 28.2 KB
    against 17 ms and 26.1 KB on the loaded 2-core machine), and the recorder shares the cores
    with the simulator."""

    _last: list[bytes] = field(default_factory=list, compare=False, repr=False)
    """[input, output] of the last frame encoded: a frame whose bytes after the stamp are the same
    (a robot standing still sees the same picture; the simulator sends it again) is not decoded
    nor encoded again: its output is the last one with the new stamp, byte for byte what encoding
    it would give."""

    def __post_init__(self) -> None:
        if self.fmt is ImageFormat.NONE:
            raise ValueError("ImageCompressor needs png or jpeg")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"jpeg quality {self.jpeg_quality} not in 1..100")
        if not 0 <= self.png_level <= 9:
            raise ValueError(f"png level {self.png_level} not in 0..9")

    def __call__(self, data: bytes) -> bytes:
        data = bytes(data)
        if self._last and _same_but_stamp(data, self._last[0]):
            out = self._last[1]
            return out[:STAMP_START] + data[STAMP_START:STAMP_END] + out[STAMP_END:]
        try:
            out = self._compress(data)
        except cv2.error as exc:  # OpenCV's own exception type: a frame it cannot convert
            raise ValueError(f"OpenCV: {' '.join(str(exc).split())[:200]}") from None
        self._last[:] = [data, out]
        return out

    def _compress(self, data: bytes) -> bytes:
        store = _store()
        try:
            msg = store.deserialize_cdr(data, IMAGE_TYPE)
        except Exception as exc:  # rosbags raises several kinds for malformed CDR
            raise ValueError(f"not a valid {IMAGE_TYPE}: {type(exc).__name__}: {exc}") from None
        pixels = image_array(msg)
        enc = str(msg.encoding)
        if enc in _TO_BGR:
            pixels = cv2.cvtColor(np.ascontiguousarray(pixels), _TO_BGR[enc])
        target = {3: "bgr8", 4: "bgra8"}.get(pixels.shape[2] if pixels.ndim == 3 else 1, enc)
        if self.fmt is ImageFormat.JPEG:
            if pixels.dtype != np.uint8:
                raise ValueError(f"{enc} images cannot be stored as JPEG (8 bits only); use png")
            if target == "bgra8":
                pixels, target = cv2.cvtColor(pixels, cv2.COLOR_BGRA2BGR), "bgr8"
            ok, buf = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        else:
            ok, buf = cv2.imencode(".png", pixels, [cv2.IMWRITE_PNG_COMPRESSION, self.png_level,
                                                    cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB])
        if not ok:
            raise ValueError(f"OpenCV could not encode a {enc} {msg.width}x{msg.height} image as {self.fmt.value}")
        out = store.types[COMPRESSED_TYPE](
            header=msg.header, format=f"{enc}; {self.fmt.value} compressed {target}",
            data=np.asarray(buf, dtype=np.uint8).reshape(-1),
        )
        return bytes(store.serialize_cdr(out, COMPRESSED_TYPE))


def _same_but_stamp(a: bytes, b: bytes) -> bool:
    """Two serialized messages that differ at most in their header stamp (CDR: the 4-byte
    encapsulation, then `header.stamp`, then everything else)."""
    if len(a) != len(b) or len(a) < STAMP_END:
        return False
    va, vb = memoryview(a), memoryview(b)
    return va[:STAMP_START] == vb[:STAMP_START] and va[STAMP_END:] == vb[STAMP_END:]


def decode_compressed(fmt: str, data: bytes | np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """The pixels of a ``CompressedImage`` (``format``, ``data``) in the original encoding's channel
    order (an rgb8 frame comes back as RGB); ``ValueError`` if it does not decode."""
    buf = np.frombuffer(bytes(data), dtype=np.uint8)
    pixels = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if pixels is None:
        raise ValueError(f"compressed image ({fmt[:40]!r}, {buf.size} bytes) does not decode")
    original = fmt.split(";", 1)[0].strip()
    if original == "rgb8" and pixels.ndim == 3:
        pixels = cv2.cvtColor(pixels, cv2.COLOR_BGR2RGB)
    elif original == "rgba8" and pixels.ndim == 3 and pixels.shape[2] == 4:
        pixels = cv2.cvtColor(pixels, cv2.COLOR_BGRA2RGBA)
    result: np.ndarray[Any, Any] = pixels
    return result
