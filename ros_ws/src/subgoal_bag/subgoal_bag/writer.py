"""A rosbag2 writer (MCAP storage, zstd chunks, metadata version 9) that survives hard kills, and its
writer thread.

The MCAP file is written with the ``mcap`` package's ``Writer`` (the reference implementation:
chunk and message indexes, statistics, summary offsets), its chunks compressed with zstd;
schemas are the message definitions rosbags' Jazzy typestore generates (``msgtypes``), channel
metadata carries ``offered_qos_profiles`` and ``topic_type_hash`` as rosbag2 writes them, and
``close()`` adds the ``rosbag2`` metadata record and ``metadata.yaml``. rosbags' ``AnyReader``,
``mcap-ros2-support`` and Foxglove read the result.

What a SIGKILL loses: messages still in the pending chunk (in memory), and the summary, footer
and ``metadata.yaml``, which only ``close()`` writes; ``reader.py`` recovers such a file.
``BagWriter`` closes a chunk itself (``mcap.writer.Writer.flush()``, public API; checked with mcap 1.6.0)
once it holds ``chunk_bytes``, and ``flush()`` closes it early, so ``ThreadedBagWriter`` bounds the
loss by time: it flushes the pending chunk ``max_cache_s`` after it took its first message (plus
whatever waits in its queue when the writer runs behind). Each topic may also have a
``transform`` (camera frames to ``CompressedImage``, ``images.py``) applied in the writer thread.
"""
from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import IO, Any

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapFileWriter
from rosbags.interfaces import Qos

from .errors import BagError
from .msgtypes import MessageDefinitions
from .qos import qos_to_dicts, qos_to_yaml

CHUNK_BYTES = 4 << 20
"""Uncompressed bytes after which a chunk is closed (mcap's default is 1 MiB; a bigger chunk
compresses a little better and a time-bounded flush usually closes it before anyway)."""

NO_HASH = "RIHS01_" + "0" * 64


@dataclass(frozen=True)
class Topic:
    """One topic (an MCAP channel) of the bag being written."""

    id: int
    topic: str
    msgtype: str
    digest: str
    offered_qos: tuple[Qos, ...]


class BagWriter:
    """Write a new bag directory ``path`` (must not exist) with one MCAP file and ``metadata.yaml``.

    Not thread-safe: use it from one thread (``ThreadedBagWriter`` does).
    """

    def __init__(self, path: Path, custom_data: Mapping[str, str] | None = None,
                 chunk_bytes: int = CHUNK_BYTES, compression: str = "zstd") -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: output already exists, not overwriting")
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in kinds:
            raise BagError(f"{self.path}: unknown chunk compression {compression!r} (zstd, lz4 or none)")
        self._custom = dict(custom_data or {})
        self._chunk_bytes = chunk_bytes
        try:
            self.path.mkdir(parents=True)
            self._file: IO[bytes] = self.mcap_path.open("xb")
        except OSError as exc:
            raise BagError(f"{self.path}: cannot create bag: {exc.strerror or exc}") from None
        # chunk_size: never by itself; write() closes chunks at chunk_bytes, so has_pending() is exact
        self._mcap = McapFileWriter(self._file, chunk_size=2**62, compression=kinds[compression])
        self._mcap.start(profile="ros2", library=f"subgoal_bag (mcap {version('mcap')})")
        self._defs = MessageDefinitions()
        self._schemas: dict[str, int] = {}
        self._topics: list[Topic] = []
        self._counts: dict[int, int] = {}
        self._pending_bytes = 0
        self._pending_messages = 0
        self._start: int | None = None
        self._end = 0
        self._closed = False

    @property
    def mcap_path(self) -> Path:
        """The MCAP file inside the bag directory."""
        return self.path / f"{self.path.name}.mcap"

    def add_topic(
        self, topic: str, msgtype: str, offered_qos: Sequence[Qos], rihs01: str | None = None
    ) -> Topic:
        """Register a topic (one channel per topic) with its type and offered QoS profiles."""
        msgdef, digest = self._defs.definition(msgtype, rihs01)
        digest = digest or NO_HASH
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            schema_id = self._mcap.register_schema(name=msgtype, encoding="ros2msg", data=msgdef.encode())
            self._schemas[msgtype] = schema_id
        qos = tuple(offered_qos)
        channel_id = self._mcap.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema_id,
            metadata={"offered_qos_profiles": qos_to_yaml(qos), "topic_type_hash": digest},
        )
        entry = Topic(channel_id, topic, msgtype, digest, qos)
        self._topics.append(entry)
        self._counts[channel_id] = 0
        return entry

    def write(self, topic: Topic, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized (CDR) message; closes the chunk once it holds ``chunk_bytes``."""
        self._mcap.add_message(channel_id=topic.id, log_time=timestamp_ns, data=bytes(data),
                               publish_time=timestamp_ns)
        self._counts[topic.id] += 1
        self._start = timestamp_ns if self._start is None else min(self._start, timestamp_ns)
        self._end = max(self._end, timestamp_ns)
        self._pending_messages += 1
        self._pending_bytes += len(data) + 31  # + the message record's header
        if self._pending_bytes >= self._chunk_bytes:
            self.flush()

    def has_pending(self) -> bool:
        """True if messages are held in memory (the current chunk) rather than in the file."""
        return self._pending_messages > 0

    def flush(self) -> None:
        """Close the pending chunk (if it holds messages) and flush the file to the OS."""
        self._mcap.flush()  # type: ignore[no-untyped-call]
        self._pending_messages = self._pending_bytes = 0

    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {t.topic: self._counts[t.id] for t in self._topics}

    def metadata(self) -> dict[str, Any]:
        """``rosbag2_bagfile_information`` (version 9) as rosbag2 writes it for this bag."""
        start = self._start or 0
        duration = self._end - start if self._start is not None else 0
        count = sum(self._counts.values())
        name = self.mcap_path.name
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.topic,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": qos_to_dicts(t.offered_qos),
                        "type_description_hash": t.digest,
                    },
                    "message_count": self._counts[t.id],
                }
                for t in self._topics
            ],
            # zstd is per chunk inside the MCAP file (rosbag2's storage compression), not rosbag2's
            # file or message compression, which these two fields describe
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": self._custom or None,
            "ros_distro": "jazzy",
        }

    def close(self) -> None:
        """Write the last chunk, the rosbag2 metadata record, the summary and ``metadata.yaml``."""
        if self._closed:
            return
        self._closed = True
        try:
            info = self.metadata()
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(info, sort_keys=False)})
            self._mcap.finish()  # type: ignore[no-untyped-call]
            self._file.close()
            tmp = self.path / "metadata.yaml.tmp"
            tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False),
                           encoding="utf-8")
            tmp.replace(self.path / "metadata.yaml")
        except OSError as exc:
            raise BagError(f"{self.path}: cannot finish the bag: {exc.strerror or exc}") from None

    def abort(self) -> None:
        """Close the file without summary or ``metadata.yaml`` (like a crash, minus the loss)."""
        if not self._closed:
            self._closed = True
            with suppress(OSError):
                self._file.close()


@dataclass
class WriterStats:
    """What the writer thread did; counters are per topic."""

    written: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    """Messages the topic's transform refused (e.g. a malformed camera frame), not written."""
    first_rejection: dict[str, str] = field(default_factory=dict)
    bytes_written: int = 0
    flushes: int = 0
    max_queue_bytes: int = 0
    max_flush_lag_s: float = 0.0
    """Longest time a message spent in memory (queue + pending chunk) before reaching the file."""


_STOP = object()

Transform = Callable[[bytes], bytes]
"""Serialized message in, serialized message (of the bag topic's type) out; raises ValueError for
a message it cannot convert."""


LARGE_MESSAGE_BYTES = 64 * 1024
"""Messages at least this big (camera images) may fill only 15/16 of the queue; the rest is kept for
small ones (events, status, /clock), so a backlog of images does not crowd them out."""


class ThreadedBagWriter:
    """Queue in front of a ``BagWriter``: callbacks enqueue, one thread writes and flushes.

    ``put`` never blocks; beyond ``max_queue_bytes`` queued messages are dropped (and counted),
    large ones already beyond 15/16 of it.
    With ``hold_zero_stamps`` (sim time before the first /clock), messages stamped 0 are held and
    written with the first non-zero stamp.
    """

    def __init__(
        self,
        writer: BagWriter,
        max_cache_s: float = 1.0,
        max_queue_bytes: int = 1 << 30,
        hold_zero_stamps: bool = False,
    ) -> None:
        self._writer = writer
        self._max_cache_s = max_cache_s
        self._max_queue_bytes = max_queue_bytes
        self._hold_zero = hold_zero_stamps
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._queued_bytes = 0
        self._connections: dict[int, Topic] = {}
        self._transforms: dict[int, Transform] = {}
        self._topics: dict[int, str] = {}
        self._held: list[tuple[int, bytes, float]] = []
        self._oldest: float | None = None  # receive time of the pending chunk's first message
        self._opened: float | None = None  # when the writer put the pending chunk's first message
        self.stats = WriterStats()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    def add_topic(self, key: int, topic: str, msgtype: str, offered_qos: Sequence[Qos],
                  rihs01: str | None = None, transform: Transform | None = None) -> None:
        """Register topic ``key`` (messages for it may be ``put`` right after this call), stored
        as ``topic`` of type ``msgtype``; ``transform`` converts each message (writer thread)."""
        with self._lock:
            self._topics[key] = topic
            self.stats.written.setdefault(topic, 0)
            self.stats.dropped.setdefault(topic, 0)
            self.stats.rejected.setdefault(topic, 0)
            if transform is not None:
                self._transforms[key] = transform
        self._queue.put(("topic", key, topic, msgtype, list(offered_qos), rihs01))

    def put(self, key: int, timestamp_ns: int, data: bytes) -> bool:
        """Enqueue one message received now; False if it was dropped (queue full or writer failed)."""
        size = len(data)
        with self._lock:
            limit = self._max_queue_bytes - (self._max_queue_bytes // 16 if size >= LARGE_MESSAGE_BYTES else 0)
            if self.error is not None or self._queued_bytes + size > limit:
                topic = self._topics[key]
                self.stats.dropped[topic] += 1
                return False
            self._queued_bytes += size
            self.stats.max_queue_bytes = max(self.stats.max_queue_bytes, self._queued_bytes)
        self._queue.put(("msg", key, timestamp_ns, data, time.monotonic()))
        return True

    def queued_bytes(self) -> int:
        """Bytes waiting in the queue."""
        with self._lock:
            return self._queued_bytes

    def close(self, timeout: float | None = None) -> WriterStats:
        """Write everything queued, then close the bag (``metadata.yaml``); returns the stats."""
        self._queue.put(_STOP)
        self._thread.join(timeout)
        return self.stats

    # -- writer thread ----------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._loop()
            for key, data, received in self._held:  # never got a clock: keep them, stamped 0
                self._write(key, 0, data, received)
            self._held.clear()
            self._writer.close()
        except BaseException as exc:  # reported through self.error
            with self._lock:
                self.error = exc
            with suppress(Exception):  # already failing
                self._writer.abort()

    def _loop(self) -> None:
        while True:
            timeout = None
            if self._opened is not None:
                timeout = max(0.0, self._opened + self._max_cache_s - time.monotonic())
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            if item is not None:
                self._handle(item)
            # the chunk's age in the writer, not the messages' age: a writer that runs behind would
            # otherwise close a chunk after every message and fall further behind (a whole-graph
            # run flushed 95,746 times for 136,468 messages, 49 s behind at the end)
            if self._opened is not None and time.monotonic() >= self._opened + self._max_cache_s:
                self._flush()

    def _handle(self, item: tuple[Any, ...]) -> None:
        if item[0] == "topic":
            _, key, topic, msgtype, qos, rihs01 = item
            self._connections[key] = self._writer.add_topic(topic, msgtype, qos, rihs01)
            return
        _, key, stamp, data, received = item
        with self._lock:
            self._queued_bytes -= len(data)
        if self._hold_zero and stamp == 0:
            self._held.append((key, data, received))
            return
        if self._held:
            for held_key, held_data, held_received in self._held:
                self._write(held_key, stamp, held_data, held_received)
            self._held.clear()
        self._write(key, stamp, data, received)

    def _write(self, key: int, stamp: int, data: bytes, received: float) -> None:
        topic = self._topics[key]
        transform = self._transforms.get(key)
        if transform is not None:
            try:
                data = transform(data)
            except ValueError as exc:
                with self._lock:
                    self.stats.rejected[topic] += 1
                    self.stats.first_rejection.setdefault(topic, str(exc))
                return
        self._writer.write(self._connections[key], stamp, data)
        with self._lock:
            self.stats.written[topic] += 1
        self.stats.bytes_written += len(data)
        if self._oldest is None:
            self._oldest, self._opened = received, time.monotonic()
        if not self._writer.has_pending():  # the writer closed a full chunk by itself
            self._flush()

    def _flush(self) -> None:
        self._writer.flush()
        self.stats.flushes += 1
        if self._oldest is not None:
            self.stats.max_flush_lag_s = max(self.stats.max_flush_lag_s, time.monotonic() - self._oldest)
        self._oldest = self._opened = None
