"""Writer and reader without ROS: bag format, independent readers, flushing, truncation recovery, bad input."""
from __future__ import annotations

import shutil
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String
from subgoal_bag.errors import BagError
from subgoal_bag.qos import qos_from_rclpy
from subgoal_bag.reader import BagReader
from subgoal_bag.writer import BagWriter, ThreadedBagWriter

SENSOR = qos_from_rclpy(qos_profile_sensor_data)
LATCHED = qos_from_rclpy(QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
RELIABLE = qos_from_rclpy(QoSProfile(depth=10))


def scan(i: int) -> bytes:
    m = LaserScan()
    m.header.stamp.sec = i
    m.ranges = [float(i)] * 541
    return serialize_message(m)


def text(i: int) -> bytes:
    return serialize_message(String(data=f"msg {i}"))


def write_sample(path: Path, n: int = 40, flush_every: int | None = None) -> tuple[BagWriter, list[tuple[str, bytes]]]:
    """A bag with /scan (best effort), /status (reliable) and /map (latched); not closed."""
    w = BagWriter(path)
    conns = {
        "/scan": w.add_topic("/scan", "sensor_msgs/msg/LaserScan", [SENSOR]),
        "/status": w.add_topic("/status", "std_msgs/msg/String", [RELIABLE]),
        "/map": w.add_topic("/map", "std_msgs/msg/String", [LATCHED, LATCHED]),
    }
    written: list[tuple[str, bytes]] = []
    w.write(conns["/map"], 1_000, text(-1))
    written.append(("/map", text(-1)))
    for i in range(n):
        topic, data = ("/scan", scan(i)) if i % 2 == 0 else ("/status", text(i))
        w.write(conns[topic], 1_000_000 + i * 1_000, data)
        written.append((topic, data))
        if flush_every and (i + 1) % flush_every == 0:
            w.flush()
    return w, written


def test_closed_bag_is_rosbag2_jazzy_and_read_by_independent_readers(tmp_path: Path) -> None:
    w, written = write_sample(tmp_path / "bag")
    w.close()
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["bag.mcap"] and meta["message_count"] == len(written)
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/scan"]["topic_metadata"]["type"] == "sensor_msgs/msg/LaserScan"
    assert topics["/scan"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert [q["durability"] for q in topics["/map"]["topic_metadata"]["offered_qos_profiles"]] == [
        "transient_local", "transient_local"]
    assert topics["/scan"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")

    with AnyReader([tmp_path / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        got = [(c.topic, bytes(raw)) for c, _, raw in r.messages()]
        assert {c.topic: c.msgtype for c in r.connections}["/scan"] == "sensor_msgs/msg/LaserScan"
        first_scan: Any = next(r.deserialize(raw, c.msgtype) for c, _, raw in r.messages() if c.topic == "/scan")
        assert len(first_scan.ranges) == 541
    assert counts == {"/scan": 20, "/status": 20, "/map": 1}
    assert got == written

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (tmp_path / "bag" / "bag.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        decoded = [(ch.topic, sc.name if sc else "", msg) for sc, ch, _, msg in reader.iter_decoded_messages()]
    assert len(decoded) == len(written)
    assert [t for t, _, _ in decoded] == [t for t, _ in written]
    assert decoded[1][1] == "sensor_msgs/msg/LaserScan" and list(decoded[1][2].ranges) == [0.0] * 541
    assert decoded[2][2].data == "msg 1"


def test_flush_puts_everything_in_the_file(tmp_path: Path) -> None:
    """Before flush() messages sit in rosbags' in-memory chunk; after it they survive a crash."""
    w, written = write_sample(tmp_path / "bag", n=10)
    assert w.has_pending()
    crashed = tmp_path / "crash1"
    crashed.mkdir()
    shutil.copy(w.mcap_path, crashed / "crash1.mcap")  # what a SIGKILL now would leave
    with pytest.raises(BagError, match="truncated"):
        BagReader(crashed)  # nothing reached the file yet
    w.flush()
    assert not w.has_pending()
    shutil.copy(w.mcap_path, crashed / "crash1.mcap")
    with BagReader(crashed) as r:
        assert r.summary.recovered and "not closed cleanly" in r.summary.recovered
        assert [(m.topic, m.data) for m in r.messages()] == written
        assert {t.name: t.count for t in r.summary.topics} == {"/map": 1, "/scan": 5, "/status": 5}
        assert [t.qos for t in r.summary.topics if t.name == "/map"] == [(LATCHED, LATCHED)]
    w.close()


def test_every_truncation_recovers_a_clean_prefix(tmp_path: Path) -> None:
    """Cut an unclosed file anywhere: the reader returns exactly the messages of the complete chunks."""
    w, written = write_sample(tmp_path / "bag", n=30, flush_every=3)
    w.flush()
    data = w.mcap_path.read_bytes()
    w.abort()
    cut_dir = tmp_path / "cut"
    cut_dir.mkdir()
    previous = 0
    for size in [*range(0, len(data), 211), len(data) - 1, len(data)]:
        (cut_dir / "cut.mcap").write_bytes(data[:size])
        try:
            with BagReader(cut_dir / "cut.mcap") as r:
                got = [(m.topic, m.data) for m in r.messages()]
        except BagError as exc:
            assert "cut.mcap" in str(exc)
            got = []
        assert got == written[: len(got)], f"not a prefix at {size} bytes"
        assert len(got) >= previous
        previous = len(got)
    assert previous == len(written)


def test_every_truncation_of_an_uncompressed_crc_less_file_recovers_a_clean_prefix(tmp_path: Path) -> None:
    """rosbags' own MCAP writer: uncompressed chunks without CRC, so only the record lengths can
    tell a cut chunk; a message cut short must never come back partial."""
    store = get_typestore(Stores.ROS2_JAZZY)
    w = Writer(tmp_path / "u", version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conn = w.add_connection("/status", "std_msgs/msg/String", typestore=store)
    written = [text(i) * 20 for i in range(400)]  # ~1.1 MB: two chunks
    for i, data in enumerate(written):
        w.write(conn, 10 + i, data)
    w.close()
    data = (tmp_path / "u" / "u.mcap").read_bytes()
    (tmp_path / "cut").mkdir()
    previous = 0
    for size in [*range(8, len(data), len(data) // 37), len(data) - 1]:
        (tmp_path / "cut" / "cut.mcap").write_bytes(data[:size])
        try:
            with BagReader(tmp_path / "cut" / "cut.mcap") as r:
                got = [m.data for m in r.messages()]
        except BagError as exc:
            assert "cut.mcap" in str(exc)
            got = []
        assert got == written[: len(got)], f"not a prefix at {size} bytes"
        assert len(got) >= previous
        previous = len(got)
    assert 0 < previous < len(written) or previous == len(written)


def test_a_corrupt_chunk_ends_the_recovery_before_it(tmp_path: Path) -> None:
    """A flipped byte inside a zstd chunk (CRC mismatch or undecodable): that chunk and everything
    after it are left out, and the summary says where it stopped."""
    from mcap.reader import make_reader

    w, written = write_sample(tmp_path / "bag", n=30, flush_every=5)
    w.close()
    data = bytearray(w.mcap_path.read_bytes())
    with w.mcap_path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    third = summary.chunk_indexes[2]
    data[third.chunk_start_offset + third.chunk_length - 5] ^= 0xFF  # inside its compressed records
    last = summary.chunk_indexes[-1]
    (tmp_path / "bad").mkdir()  # as a recording killed after its last chunk: no summary, no metadata.yaml
    (tmp_path / "bad" / "bad.mcap").write_bytes(
        bytes(data[: last.chunk_start_offset + last.chunk_length + last.message_index_length]))
    with BagReader(tmp_path / "bad") as r:
        got = [(m.topic, m.data) for m in r.messages()]
        assert r.summary.recovered and f"chunk at byte {third.chunk_start_offset} is corrupt" in r.summary.recovered
    assert got == written[: 1 + 2 * 5]


def test_cut_file_of_a_closed_bag_is_recovered(tmp_path: Path) -> None:
    """metadata.yaml present but the MCAP file cut short (e.g. an interrupted copy)."""
    from mcap.reader import make_reader

    w, written = write_sample(tmp_path / "bag", n=30, flush_every=5)
    w.close()
    mcap = tmp_path / "bag" / "bag.mcap"
    data = mcap.read_bytes()
    with mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) == 6  # one chunk per flush
    middle = summary.chunk_indexes[3]
    mcap.write_bytes(data[: middle.chunk_start_offset + middle.chunk_length // 2])  # cut in the 4th chunk
    with BagReader(tmp_path / "bag") as r:
        assert r.summary.recovered and "cut short" in r.summary.recovered
        got = [(m.topic, m.data) for m in r.messages()]
    assert len(got) == 1 + 3 * 5 and got == written[: len(got)]  # /map, then the first three chunks


def test_zstd_chunks_are_recovered(tmp_path: Path) -> None:
    """Chunk-compressed MCAP (as rosbag2's default MCAP writer makes) cut short."""
    store = get_typestore(Stores.ROS2_JAZZY)
    w = Writer(tmp_path / "z", version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    conn = w.add_connection("/status", "std_msgs/msg/String", typestore=store)
    for i in range(3000):  # > 1 MiB uncompressed: several chunks
        w.write(conn, 10 + i, serialize_message(String(data=f"{i:0400d}")))
    w.close()
    data = (tmp_path / "z" / "z.mcap").read_bytes()
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / "cut.mcap").write_bytes(data[: len(data) // 2])
    with BagReader(tmp_path / "cut") as r:
        got = [deserialize_message(m.data, String).data for m in r.messages()]
    assert got and got == [f"{i:0400d}" for i in range(len(got))]
    assert r.summary.recovered is not None


def test_threaded_writer_flushes_within_max_cache(tmp_path: Path) -> None:
    sink = ThreadedBagWriter(BagWriter(tmp_path / "bag"), max_cache_s=0.3)
    sink.add_topic(1, "/status", "std_msgs/msg/String", [RELIABLE])
    for i in range(5):
        assert sink.put(1, 100 + i, text(i))
    time.sleep(0.8)
    (tmp_path / "crash").mkdir()
    shutil.copy(tmp_path / "bag" / "bag.mcap", tmp_path / "crash" / "crash.mcap")
    with BagReader(tmp_path / "crash") as r:
        assert r.summary.message_count == 5
    stats = sink.close()
    assert stats.written == {"/status": 5} and stats.dropped == {"/status": 0}
    assert 0 < stats.max_flush_lag_s < 0.6
    with BagReader(tmp_path / "bag") as r:
        assert r.summary.recovered is None and r.summary.message_count == 5


def test_threaded_writer_drops_beyond_queue_limit_and_holds_zero_stamps(tmp_path: Path) -> None:
    sink = ThreadedBagWriter(BagWriter(tmp_path / "bag"), max_queue_bytes=10, hold_zero_stamps=True)
    sink.add_topic(1, "/status", "std_msgs/msg/String", [RELIABLE])
    assert not sink.put(1, 5, text(0) * 10)  # larger than the whole queue
    assert sink.put(1, 0, b"\x00\x01\x00\x00\x01\x00\x00\x00\x00")  # before the first /clock
    time.sleep(0.2)
    assert sink.put(1, 7_000, b"\x00\x01\x00\x00\x01\x00\x00\x00\x00")
    stats = sink.close()
    assert stats.dropped == {"/status": 1} and stats.written == {"/status": 2}
    with BagReader(tmp_path / "bag") as r:
        assert [m.timestamp for m in r.messages()] == [7_000, 7_000]


def test_writer_refuses_existing_output(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="already exists"):
        BagWriter(tmp_path)


# -- SQLite3 bags as `ros2 bag record -s sqlite3` writes them on Jazzy -----------------------------


def ros2_sqlite_bag(path: Path) -> dict[str, int]:
    """A SQLite3 bag laid out as rosbag2 (Jazzy) writes it: ``<name>_0.db3`` and a yaml-cpp style
    version-9 ``metadata.yaml`` (offered_qos_profiles as a list, ros_distro jazzy)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    tmp = path.with_name(path.name + "_tmp")
    counts = {"/chatter": 20, "/scan": 10}
    with Writer(tmp, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        c1 = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store, offered_qos_profiles=[RELIABLE])
        c2 = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=store, offered_qos_profiles=[SENSOR])
        t0 = 1_700_000_000_000_000_000
        for i in range(20):
            w.write(c1, t0 + i * 100_000_000, text(i))
            if i % 2 == 0:
                w.write(c2, t0 + i * 100_000_000 + 1, scan(i))
    path.mkdir()
    (tmp / f"{tmp.name}.db3").rename(path / f"{path.name}_0.db3")
    shutil.rmtree(tmp)

    def qos_yaml(q: Any, indent: str) -> str:
        from subgoal_bag.qos import qos_to_dicts

        d = qos_to_dicts([q])[0]
        lines = [f"{indent}- history: {d['history']}", f"{indent}  depth: {d['depth']}",
                 f"{indent}  reliability: {d['reliability']}", f"{indent}  durability: {d['durability']}"]
        for key in ("deadline", "lifespan"):
            lines += [f"{indent}  {key}:", f"{indent}    sec: {d[key]['sec']}", f"{indent}    nsec: {d[key]['nsec']}"]
        lines += [f"{indent}  liveliness: {d['liveliness']}", f"{indent}  liveliness_lease_duration:",
                  f"{indent}    sec: {d['liveliness_lease_duration']['sec']}",
                  f"{indent}    nsec: {d['liveliness_lease_duration']['nsec']}",
                  f"{indent}  avoid_ros_namespace_conventions: false"]
        return "\n".join(lines)

    start, duration = t0, 19 * 100_000_000
    topics = []
    for (name, typ, q) in (("/chatter", "std_msgs/msg/String", RELIABLE),
                           ("/scan", "sensor_msgs/msg/LaserScan", SENSOR)):
        topics.append(
            f"    - topic_metadata:\n        name: {name}\n        type: {typ}\n"
            f"        serialization_format: cdr\n        offered_qos_profiles:\n{qos_yaml(q, ' ' * 10)}\n"
            f"        type_description_hash: {store.hash_rihs01(typ)}\n      message_count: {counts[name]}")
    total = sum(counts.values())
    (path / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: sqlite3\n"
        f"  duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n"
        f"  message_count: {total}\n  topics_with_message_count:\n" + "\n".join(topics) + "\n"
        '  compression_format: ""\n  compression_mode: ""\n'
        f"  relative_file_paths:\n    - {path.name}_0.db3\n"
        f"  files:\n    - path: {path.name}_0.db3\n      starting_time:\n        nanoseconds_since_epoch: {start}\n"
        f"      duration:\n        nanoseconds: {duration}\n      message_count: {total}\n"
        "  custom_data: ~\n  ros_distro: jazzy\n")
    return counts


def test_reads_ros2_style_sqlite3_bag(tmp_path: Path) -> None:
    counts = ros2_sqlite_bag(tmp_path / "rec")
    for target in (tmp_path / "rec", tmp_path / "rec" / "rec_0.db3", tmp_path / "rec" / "metadata.yaml"):
        with BagReader(target) as r:
            assert r.summary.storage == "sqlite3" and r.summary.recovered is None
            assert {t.name: t.count for t in r.summary.topics} == counts
            assert [t.qos for t in r.summary.topics if t.name == "/scan"] == [(SENSOR,)]
            msgs = list(r.messages(["/chatter"]))
            assert [deserialize_message(m.data, String).data for m in msgs] == [f"msg {i}" for i in range(20)]
            stamps = [m.timestamp for m in r.messages()]
            assert stamps == sorted(stamps) and len(stamps) == 30
    assert r.summary.duration_s == pytest.approx(1.9, abs=1e-6)


# -- bad input: one line naming the file ------------------------------------------------------------


def _bad(tmp_path: Path) -> dict[str, Path]:
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "notes.txt").write_text("hello\n")
    (tmp_path / "garbage.mcap").write_bytes(b"this is not an mcap file at all")
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "short.mcap").write_bytes(b"\x89MC")
    w, _ = write_sample(tmp_path / "src", n=4)
    w.close()
    (tmp_path / "header_only.mcap").write_bytes((tmp_path / "src" / "src.mcap").read_bytes()[:20])
    badmeta = tmp_path / "badmeta"
    shutil.copytree(tmp_path / "src", badmeta)
    (badmeta / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    missing = tmp_path / "missing_file"
    shutil.copytree(tmp_path / "src", missing)
    (missing / "src.mcap").unlink()
    ros2_sqlite_bag(tmp_path / "sql")
    db = tmp_path / "sql" / "sql_0.db3"
    db.write_bytes(db.read_bytes()[:1500])
    (tmp_path / "fake.db3").write_bytes(b"SQLite? no")
    return {
        "no such bag": tmp_path / "does_not_exist",
        "not a bag": tmp_path / "empty_dir",
        "not a bag (expected": tmp_path / "notes.txt",
        "not an MCAP file": tmp_path / "garbage.mcap",
        "too short": tmp_path / "empty.mcap",
        "too short ": tmp_path / "short.mcap",
        "truncated: no complete channel": tmp_path / "header_only.mcap",
        "metadata": badmeta,
        "missing": missing,
        "database": tmp_path / "sql",
        "not an SQLite3 database": tmp_path / "fake.db3",
    }


def test_bad_input_is_one_line_naming_the_file(tmp_path: Path) -> None:
    for why, path in _bad(tmp_path).items():
        with pytest.raises(BagError) as info, BagReader(path) as r:
            list(r.messages())
        message = str(info.value)
        assert str(path) in message or path.name in message, message
        assert why.strip().lower() in message.lower(), (why, message)
        assert "\n" not in message.strip()


def test_sqlite_integrity(tmp_path: Path) -> None:
    """The truncated .db3 used above really is damaged (not an accident of the fixture)."""
    ros2_sqlite_bag(tmp_path / "sql")
    db = tmp_path / "sql" / "sql_0.db3"
    db.write_bytes(db.read_bytes()[:1500])
    with pytest.raises(sqlite3.DatabaseError):
        sqlite3.connect(db).execute("select count(*) from messages").fetchall()


class _StalledWriter:
    """A BagWriter stand-in whose first call blocks until released (the writer thread falls behind)."""

    def __init__(self) -> None:
        self.go = threading.Event()

    def add_topic(self, *args: object) -> object:
        self.go.wait(10.0)
        return object()

    def write(self, *args: object) -> None:
        pass

    def has_pending(self) -> bool:
        return True

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass

    def abort(self) -> None:
        pass


def test_a_backlog_of_large_messages_leaves_room_for_small_ones() -> None:
    """Large messages fill at most 15/16 of the queue, so events still get in behind images."""
    stalled = _StalledWriter()
    sink = ThreadedBagWriter(stalled, max_cache_s=60.0, max_queue_bytes=1_600_000)  # type: ignore[arg-type]
    sink.add_topic(1, "/camera/image_raw", "sensor_msgs/msg/Image", [SENSOR])
    sink.add_topic(2, "/executive/events", "std_msgs/msg/String", [RELIABLE])
    admitted = [sink.put(1, i + 1, b"x" * 100_000) for i in range(20)]
    assert admitted == [True] * 15 + [False] * 5  # 1.5 MB: 15/16 of the queue
    assert sink.put(2, 30, b"e" * 100)
    stalled.go.set()
    stats = sink.close(timeout=10.0)
    assert stats.dropped == {"/camera/image_raw": 5, "/executive/events": 0}
    assert stats.written == {"/camera/image_raw": 15, "/executive/events": 1}


class _SlowWriter(_StalledWriter):
    """Blocks the first topic until released, then takes 1 ms per message and counts flushes (a
    writer that runs behind)."""

    def __init__(self) -> None:
        super().__init__()
        self.flushes = 0

    def write(self, *args: object) -> None:
        time.sleep(0.001)

    def flush(self) -> None:
        self.flushes += 1


def test_a_writer_that_runs_behind_does_not_flush_after_every_message() -> None:
    """A backlog older than max_cache_s is written in one chunk per max_cache_s of writing, not one
    per message (that made a behind recorder fall further behind)."""
    slow = _SlowWriter()
    sink = ThreadedBagWriter(slow, max_cache_s=0.2)  # type: ignore[arg-type]
    sink.add_topic(1, "/status", "std_msgs/msg/String", [RELIABLE])
    for i in range(500):
        assert sink.put(1, 100 + i, text(i))
    time.sleep(0.4)  # every queued message is now older than max_cache_s
    slow.go.set()
    stats = sink.close(timeout=10.0)
    assert stats.written == {"/status": 500}
    # >= 0.5 s of writing: a flush every 0.2 s of it (the old rule flushed after each message)
    assert 1 <= stats.flushes <= 5 and slow.flushes == stats.flushes, stats.flushes
    assert stats.max_flush_lag_s >= 0.4  # the lag is still reported: queue + chunk
