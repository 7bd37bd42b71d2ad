"""Camera frames as CompressedImage (images.py) and the writer's zstd chunks, without ROS processes."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
from subgoal_bag.images import ImageCompressor, ImageFormat, compressed_topic, decode_compressed
from subgoal_bag.qos import qos_from_rclpy

SENSOR = qos_from_rclpy(qos_profile_sensor_data)


def frame(encoding: str = "rgb8", w: int = 64, h: int = 48, seed: int = 0) -> tuple[Image, np.ndarray]:
    rng = np.random.default_rng(seed)
    channels = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "mono16": 1}[encoding]
    dtype = np.uint16 if encoding == "mono16" else np.uint8
    pixels = rng.integers(0, np.iinfo(dtype).max, (h, w, channels), dtype=dtype, endpoint=True)
    pixels[: h // 2] = pixels[0, 0]  # a flat half, as rendered frames have
    m = Image()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 12, 345, "camera_optical"
    m.height, m.width, m.encoding = h, w, encoding
    m.step = w * channels * pixels.itemsize
    m.data = pixels.astype(pixels.dtype.newbyteorder("<")).tobytes()
    return m, pixels.reshape(h, w) if channels == 1 else pixels


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8", "rgba8", "mono16"])
def test_png_is_lossless_and_keeps_the_header(encoding: str) -> None:
    msg, pixels = frame(encoding)
    out = deserialize_message(ImageCompressor(ImageFormat.PNG)(serialize_message(msg)), CompressedImage)
    assert out.header.frame_id == "camera_optical" and (out.header.stamp.sec, out.header.stamp.nanosec) == (12, 345)
    assert out.format.startswith(f"{encoding}; png compressed")
    assert bytes(out.data[:8]) == b"\x89PNG\r\n\x1a\n"
    back = decode_compressed(out.format, bytes(out.data))
    assert back.dtype == pixels.dtype and np.array_equal(back, pixels)


def test_a_frame_seen_again_is_not_encoded_again_and_comes_out_as_encoding_would_give_it() -> None:
    compress = ImageCompressor(ImageFormat.PNG)
    first, _ = frame("rgb8")
    other, _ = frame("rgb8", seed=1)
    out1 = compress(serialize_message(first))
    first.header.stamp.sec, first.header.stamp.nanosec = 13, 999  # the same picture, a later stamp
    again = serialize_message(first)
    cached = compress(again)
    assert cached == ImageCompressor(ImageFormat.PNG)(again)  # byte for byte a fresh encoding
    assert cached != out1
    out = deserialize_message(cached, CompressedImage)
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == (13, 999)
    assert compress(serialize_message(other)) == ImageCompressor(ImageFormat.PNG)(serialize_message(other))
    first.header.frame_id = "other_camera"  # anything but the stamp differs: encoded again
    assert deserialize_message(compress(serialize_message(first)), CompressedImage).header.frame_id == "other_camera"


def test_jpeg_is_close_and_smaller_than_png_on_a_smooth_frame() -> None:
    msg, _ = frame("rgb8", 320, 240)
    yy, xx = np.mgrid[0:240, 0:320]
    smooth = np.stack([xx * 255 // 320, yy * 255 // 240, (xx + yy) * 255 // 560], axis=2).astype(np.uint8)
    msg.data = smooth.tobytes()
    raw = serialize_message(msg)
    jpeg = deserialize_message(ImageCompressor(ImageFormat.JPEG, jpeg_quality=90)(raw), CompressedImage)
    png = deserialize_message(ImageCompressor(ImageFormat.PNG)(raw), CompressedImage)
    assert jpeg.format == "rgb8; jpeg compressed bgr8"
    assert len(jpeg.data) < len(png.data) < len(raw) / 3
    back = decode_compressed(jpeg.format, bytes(jpeg.data))
    assert np.abs(back.astype(int) - smooth).mean() < 2.0


def test_bad_frames_are_refused_with_a_reason() -> None:
    compress = ImageCompressor(ImageFormat.PNG)
    msg, _ = frame()
    msg.data = bytes(msg.data)[:-1]
    with pytest.raises(ValueError, match="image data is"):
        compress(serialize_message(msg))
    msg, _ = frame()
    msg.encoding = "yuv422"
    with pytest.raises(ValueError, match="unsupported image encoding 'yuv422'"):
        compress(serialize_message(msg))
    with pytest.raises(ValueError, match="not a valid sensor_msgs/msg/Image"):
        compress(b"\x00\x01\x00\x00\x07")
    msg, _ = frame("mono16")
    with pytest.raises(ValueError, match="JPEG"):
        ImageCompressor(ImageFormat.JPEG)(serialize_message(msg))
    with pytest.raises(ValueError, match="does not decode"):
        decode_compressed("rgb8; png compressed bgr8", b"not a png")


def test_compressed_topic_name() -> None:
    assert compressed_topic("/camera/image_raw") == "/camera/image_raw/compressed"


def test_recorded_frames_are_compressed_images_in_zstd_chunks(tmp_path: Path) -> None:
    """The writer thread stores Image topics as T/compressed: rosbags, mcap-ros2-support and our
    reader read them back as the frames that were sent; chunks are zstd; bad frames are counted."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from subgoal_bag.reader import BagReader
    from subgoal_bag.writer import BagWriter, ThreadedBagWriter

    sink = ThreadedBagWriter(BagWriter(tmp_path / "bag"), max_cache_s=0.2)
    sink.add_topic(1, "/camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage", [SENSOR],
                   transform=ImageCompressor(ImageFormat.PNG))
    sink.add_topic(2, "/status", "std_msgs/msg/String", [SENSOR])
    sent = []
    for i in range(6):
        msg, pixels = frame("rgb8", 160, 120, seed=i)
        sent.append(pixels)
        assert sink.put(1, 1000 + i, serialize_message(msg))
        assert sink.put(2, 1000 + i, serialize_message(String(data="x" * 2000)))
    bad, _ = frame()
    bad.step = 1
    assert sink.put(1, 2000, serialize_message(bad))
    stats = sink.close()
    assert stats.written == {"/camera/image_raw/compressed": 6, "/status": 6}
    assert stats.rejected["/camera/image_raw/compressed"] == 1
    assert "step" in stats.first_rejection["/camera/image_raw/compressed"]

    with AnyReader([tmp_path / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic == "/camera/image_raw/compressed"]
        assert conns[0].msgtype == "sensor_msgs/msg/CompressedImage"
        got: list[Any] = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages(conns)]
    assert len(got) == 6
    assert all(np.array_equal(decode_compressed(m.format, m.data), p) for m, p in zip(got, sent, strict=True))
    with (tmp_path / "bag" / "bag.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and {c.compression for c in summary.chunk_indexes} == {"zstd"}
        decoded = [m for _, ch, _, m in reader.iter_decoded_messages() if ch.topic.endswith("compressed")]
    assert decoded[0].format == "rgb8; png compressed bgr8"
    with BagReader(tmp_path / "bag") as br:
        mine = [deserialize_message(m.data, CompressedImage) for m in br.messages(["/camera/image_raw/compressed"])]
    assert np.array_equal(decode_compressed(mine[-1].format, bytes(mine[-1].data)), sent[-1])
