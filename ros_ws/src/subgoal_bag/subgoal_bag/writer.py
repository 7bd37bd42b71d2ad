"""A rosbag2 writer (MCAP storage, metadata version 9) that survives hard kills, and its writer thread.

rosbags' MCAP writer keeps the current chunk (schemas, channels, messages) in memory until it
exceeds 1 MiB, and writes the summary, the ``rosbag2`` metadata record and ``metadata.yaml`` only
on ``close()``. A SIGKILL therefore loses the pending chunk, and leaves an MCAP file without
footer that rosbags' reader rejects (``File end magic is invalid``); ``reader.py`` recovers such
files. ``BagWriter.flush()`` closes the pending chunk early and flushes the file, so what a hard
kill can lose is bounded by the flush interval: ``ThreadedBagWriter`` flushes the pending chunk
``max_cache_s`` after it took its first message (plus whatever waits in its queue when the writer
runs behind).
"""
from __future__ import annotations

import queue
import threading
import time
from collections.abc import Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter

from .errors import BagError
from .msgtypes import MessageDefinitions


class BagWriter:
    """Write a new bag directory ``path`` (must not exist) with one MCAP file and ``metadata.yaml``.

    Not thread-safe: use it from one thread (``ThreadedBagWriter`` does).
    """

    def __init__(self, path: Path, custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: output already exists, not overwriting")
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            for key, value in (custom_data or {}).items():
                self._writer.set_custom_data(key, value)
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"{self.path}: cannot create bag: {exc}") from None
        self._defs = MessageDefinitions()
        self._closed = False

    @property
    def mcap_path(self) -> Path:
        """The MCAP file inside the bag directory."""
        return self.path / f"{self.path.name}.mcap"

    def _storage(self) -> McapWriter:
        storage = self._writer.storage
        if not isinstance(storage, McapWriter):
            raise RuntimeError("bag is not open")
        return storage

    def add_topic(
        self, topic: str, msgtype: str, offered_qos: Sequence[Qos], rihs01: str | None = None
    ) -> Connection:
        """Register a topic (one connection per topic) with its type and offered QoS profiles."""
        msgdef, digest = self._defs.definition(msgtype, rihs01)
        return self._writer.add_connection(
            topic,
            msgtype,
            msgdef=msgdef,
            rihs01=digest or "RIHS01_" + "0" * 64,
            offered_qos_profiles=list(offered_qos),
        )

    def write(self, connection: Connection, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized (CDR) message."""
        self._writer.write(connection, timestamp_ns, data)

    def has_pending(self) -> bool:
        """True if messages are held in memory (the current chunk) rather than in the file."""
        return bool(self._storage().chunk.msgs)

    def flush(self) -> None:
        """Close the pending chunk (if it holds messages) and flush the file to the OS."""
        storage = self._storage()
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()

    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {c.topic: self._writer.counts[c.id] for c in self._writer.connections}

    def close(self) -> None:
        """Write the summary, the rosbag2 metadata record and ``metadata.yaml``."""
        if not self._closed:
            self._closed = True
            self._writer.close()

    def abort(self) -> None:
        """Close the file without summary or ``metadata.yaml`` (like a crash, minus the loss)."""
        if not self._closed:
            self._closed = True
            self._writer.abort()


@dataclass
class WriterStats:
    """What the writer thread did; counters are per topic."""

    written: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    bytes_written: int = 0
    flushes: int = 0
    max_queue_bytes: int = 0
    max_flush_lag_s: float = 0.0
    """Longest time a message spent in memory (queue + pending chunk) before reaching the file."""


_STOP = object()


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
        self._connections: dict[int, Connection] = {}
        self._topics: dict[int, str] = {}
        self._held: list[tuple[int, bytes, float]] = []
        self._oldest: float | None = None  # receive time of the pending chunk's first message
        self._opened: float | None = None  # when the writer put the pending chunk's first message
        self.stats = WriterStats()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    def add_topic(self, key: int, topic: str, msgtype: str, offered_qos: Sequence[Qos],
                  rihs01: str | None = None) -> None:
        """Register topic ``key`` (messages for it may be ``put`` right after this call)."""
        with self._lock:
            self._topics[key] = topic
            self.stats.written.setdefault(topic, 0)
            self.stats.dropped.setdefault(topic, 0)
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
        self._writer.write(self._connections[key], stamp, data)
        topic = self._topics[key]
        with self._lock:
            self.stats.written[topic] += 1
        self.stats.bytes_written += len(data)
        if self._oldest is None:
            self._oldest, self._opened = received, time.monotonic()
        if not self._writer.has_pending():  # rosbags closed a full chunk by itself
            self._flush()

    def _flush(self) -> None:
        self._writer.flush()
        self.stats.flushes += 1
        if self._oldest is not None:
            self.stats.max_flush_lag_s = max(self.stats.max_flush_lag_s, time.monotonic() - self._oldest)
        self._oldest = self._opened = None
