"""Read bags: rosbag2 directories (MCAP or SQLite3), bare ``.mcap`` / ``.db3`` files, and recordings
that were never closed (SIGKILL, power loss), which have no ``metadata.yaml`` and an MCAP file
without summary and footer.

Intact bags are read with rosbags. An MCAP file rosbags rejects but that starts like an MCAP file
is *recovered*: the ``mcap`` package's ``StreamReader`` reads its records from the start, every
complete chunk (or top-level message) is kept, and the scan stops at the first record that is
cut short or inconsistent, so no partial message is ever returned. ``BagSummary.recovered`` then
says what happened.
"""
from __future__ import annotations

import re
import struct
from collections.abc import Collection, Iterator
from contextlib import suppress
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, NamedTuple

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel as McapChannel
from mcap.records import Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader

from .errors import BagError
from .msgtypes import normalize_type_name
from .qos import qos_from_yaml

MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"


class RawMessage(NamedTuple):
    """One stored message: serialized CDR bytes and the bag timestamp (ns)."""

    topic: str
    msgtype: str
    timestamp: int
    data: bytes


@dataclass(frozen=True)
class TopicSummary:
    """One topic (and type) of a bag."""

    name: str
    msgtype: str
    count: int
    qos: tuple[Qos, ...]


@dataclass(frozen=True)
class BagSummary:
    """What a bag holds. ``start_ns``/``end_ns`` are the first and last message stamps."""

    path: Path
    storage: str
    files: tuple[Path, ...]
    topics: tuple[TopicSummary, ...]
    message_count: int
    start_ns: int | None
    end_ns: int | None
    recovered: str | None = None
    """None for an intact bag; otherwise why and how it was recovered."""
    custom_data: dict[str, str] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Seconds between the first and the last message."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9

    def topic(self, name: str) -> TopicSummary | None:
        """The (first) entry for topic ``name``."""
        return next((t for t in self.topics if t.name == name), None)


def _sniff(path: Path, size: int = 16) -> bytes:
    try:
        with path.open("rb") as f:
            return f.read(size)
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc.strerror or exc}") from None


# -- unfinished MCAP recovery ---------------------------------------------------------------------


class _TruncatedError(Exception):
    """The scan reached a record that is inconsistent."""


@dataclass
class _Channel:
    topic: str
    msgtype: str
    encoding: str
    qos: tuple[Qos, ...]


@dataclass
class _Scan:
    """What one MCAP file holds, found by reading it from the start with mcap's ``StreamReader``."""

    path: Path
    channels: dict[int, _Channel] = field(default_factory=dict)
    spans: list[tuple[int, int]] = field(default_factory=list)
    """File bytes [start, end) of each top-level record that holds messages (a chunk or a message)."""
    index: list[tuple[int, int, int, int, int]] = field(default_factory=list)
    """(log time, order in the file, span, message number within the span, channel id)."""
    complete: bool = False
    stop: str = ""
    valid_bytes: int = 0
    file_size: int = 0


def _span_messages(data: bytes) -> list[Message]:
    """The messages of one span (the bytes of one chunk or message record)."""
    record = next(iter(StreamReader(BytesIO(data), skip_magic=True, emit_chunks=True).records))
    records = breakup_chunk(record) if isinstance(record, Chunk) else [record]
    return [r for r in records if isinstance(r, Message)]


def _scan(path: Path) -> _Scan:
    """Index ``path``: every complete record up to the first one that is cut short or corrupt
    (a chunk is kept whole or not at all: mcap's ``breakup_chunk`` checks its CRC first)."""
    Entry = tuple[int, int, int, int, int]
    scan = _Scan(path)
    schemas: dict[int, str] = {}
    order = 0
    with path.open("rb") as f:
        scan.file_size = size = f.seek(0, 2)
        f.seek(0)
        # a record cut short ends in EndOfFile, never returned: the reader reads a record's whole
        # declared length (its fields, then any padding) before it returns it; a declared length
        # beyond the end of the file is corruption (RecordLengthLimitExceeded)
        reader = StreamReader(f, emit_chunks=True, record_size_limit=size)
        pos = 8
        try:
            for record in reader.records:
                end = f.tell()
                if isinstance(record, DataEnd | Footer):
                    scan.complete = True
                    break
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception as exc:  # decompression or CRC: corrupt data
                        raise _TruncatedError(f"chunk at byte {pos} is corrupt ({_reason(exc)})") from None
                else:
                    inner = [record]
                # staged, so that a chunk with a bad record adds nothing
                channels = dict(scan.channels)
                entries: list[Entry] = []
                for r in inner:
                    if isinstance(r, Schema):
                        schemas[r.id] = r.name
                    elif isinstance(r, McapChannel):
                        try:
                            qos = tuple(qos_from_yaml(r.metadata.get("offered_qos_profiles", "")))
                        except ValueError:
                            qos = ()
                        channels[r.id] = _Channel(r.topic, schemas.get(r.schema_id, ""), r.message_encoding, qos)
                    elif isinstance(r, Message):
                        if r.channel_id not in channels:
                            raise _TruncatedError(f"message on unknown channel {r.channel_id} at byte {pos}")
                        entries.append((r.log_time, order + len(entries), len(scan.spans), len(entries),
                                        r.channel_id))
                scan.channels = channels
                if entries:
                    scan.spans.append((pos, end))
                    scan.index.extend(entries)
                    order += len(entries)
                pos = scan.valid_bytes = end
            else:
                scan.stop = f"file ends after {pos} bytes without MCAP footer"
        except EndOfFile:
            scan.stop = (f"file ends after {pos} bytes without MCAP footer" if pos == size
                         else f"record at byte {pos} cut at byte {size}")
        except _TruncatedError as exc:
            scan.stop = str(exc)
        except (McapError, struct.error, UnicodeDecodeError, ValueError, KeyError) as exc:
            scan.stop = f"corrupt record after byte {pos}: {_reason(exc)}"
    return scan


class _RecoveredMcap:
    """Messages of scanned (possibly unfinished) MCAP files, in timestamp order."""

    def __init__(self, paths: list[Path]) -> None:
        self.scans = [_scan(p) for p in paths]

    def topics(self) -> list[TopicSummary]:
        counts: dict[tuple[str, str], int] = {}
        qos: dict[tuple[str, str], tuple[Qos, ...]] = {}
        for scan in self.scans:
            for *_, cid in scan.index:
                ch = scan.channels[cid]
                counts[(ch.topic, ch.msgtype)] = counts.get((ch.topic, ch.msgtype), 0) + 1
            for ch in scan.channels.values():
                key = (ch.topic, ch.msgtype)
                counts.setdefault(key, 0)
                qos.setdefault(key, ch.qos)
        return [TopicSummary(t, m, n, qos[(t, m)]) for (t, m), n in sorted(counts.items())]

    def messages(self, topics: Collection[str] | None, start: int | None, stop: int | None
                 ) -> Iterator[RawMessage]:
        for scan in self.scans:
            wanted = {
                cid for cid, ch in scan.channels.items() if topics is None or ch.topic in topics
            }
            entries = sorted(
                e for e in scan.index
                if e[4] in wanted and (start is None or e[0] >= start) and (stop is None or e[0] < stop)
            )
            cache: dict[int, list[Message]] = {}  # the last few spans read (stamps are nearly in order)
            with scan.path.open("rb") as f:
                for stamp, _order, span, k, cid in entries:
                    if span not in cache:
                        if len(cache) >= 4:
                            del cache[next(iter(cache))]
                        begin, end = scan.spans[span]
                        f.seek(begin)
                        cache[span] = _span_messages(f.read(end - begin))
                    ch = scan.channels[cid]
                    yield RawMessage(ch.topic, ch.msgtype, stamp, cache[span][k].data)

    def describe(self) -> str:
        parts = []
        for scan in self.scans:
            if scan.complete:
                continue
            kept = len(scan.index)
            lost = scan.file_size - scan.valid_bytes
            parts.append(
                f"{scan.path.name}: not closed cleanly or cut short ({scan.stop}); recovered {kept} messages "
                f"from the first {scan.valid_bytes} of {scan.file_size} bytes ({lost} bytes unusable)"
            )
        return "; ".join(parts) or "MCAP summary unreadable; recovered by scanning"


# -- the reader -----------------------------------------------------------------------------------


class BagReader:
    """Open ``path`` (bag directory, ``.mcap``/``.db3`` file, or an unclosed recording) for reading.

    Raises ``BagError`` (one line, naming the file) for anything that is not a readable bag.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self._reader: Any = None
        self._recovered: _RecoveredMcap | None = None
        if not self.path.exists():
            raise BagError(f"{self.path}: no such bag (file or directory does not exist)")
        if self.path.is_file() and self.path.name == "metadata.yaml":
            self.path = self.path.parent
        try:
            self.summary = self._open()
        except BagError:
            self.close()
            raise

    # opening

    def _open(self) -> BagSummary:
        if self.path.is_dir():
            return self._open_dir()
        return self._open_file(self.path)

    def _open_dir(self) -> BagSummary:
        if (self.path / "metadata.yaml").is_file():
            try:
                return self._open_rosbags(self.path)
            except BagError as err:
                mcaps = sorted(self.path.glob("*.mcap"))
                if mcaps and all(_sniff(p, 8) == MCAP_MAGIC for p in mcaps) and _is_storage_error(err):
                    return self._recover(mcaps, f"{err}")
                raise
        mcaps = sorted(self.path.glob("*.mcap"))
        db3s = sorted(self.path.glob("*.db3"))
        if len(mcaps) == 1 and not db3s:
            return self._open_file(mcaps[0], bag_path=self.path)
        if mcaps and not db3s:
            return self._recover(mcaps, "metadata.yaml missing")
        if len(db3s) == 1 and not mcaps:
            return self._open_file(db3s[0], bag_path=self.path)
        if db3s:
            raise BagError(f"{self.path}: metadata.yaml missing and several storage files: cannot order them")
        raise BagError(f"{self.path}: not a bag (no metadata.yaml, .mcap or .db3 file in the directory)")

    def _open_file(self, path: Path, bag_path: Path | None = None) -> BagSummary:
        magic = _sniff(path)
        if path.suffix == ".mcap" or magic.startswith(MCAP_MAGIC):
            if not magic.startswith(MCAP_MAGIC):
                if len(magic) < 8:
                    raise BagError(f"{path}: truncated: too short to be an MCAP file ({len(magic)} bytes)")
                raise BagError(f"{path}: not an MCAP file (bad magic)")
            if path.suffix != ".mcap":
                raise BagError(f"{path}: MCAP data in a file not named *.mcap; rename it to read it")
            try:
                return self._open_rosbags(path, bag_path)
            except BagError as err:
                return self._recover([path], str(err), bag_path)
        if path.suffix == ".db3" or magic.startswith(SQLITE_MAGIC):
            if not magic.startswith(SQLITE_MAGIC):
                raise BagError(f"{path}: not an SQLite3 database (bad header)")
            if path.suffix != ".db3":
                raise BagError(f"{path}: SQLite3 data in a file not named *.db3; rename it to read it")
            return self._open_rosbags(path, bag_path)
        raise BagError(f"{path}: not a bag (expected a bag directory, an .mcap or a .db3 file)")

    def _open_rosbags(self, path: Path, bag_path: Path | None = None) -> BagSummary:
        try:
            reader = Reader(path)
            reader.open()
        except Exception as exc:  # rosbags raises many kinds for bad files
            reason = _reason(exc)
            if reason.startswith("Could not load YAML"):
                where = re.search(r"line \d+, column \d+", reason)
                reason = "metadata.yaml is not valid YAML" + (f" ({where.group(0)})" if where else "")
            raise BagError(f"{path}: {reason}") from None
        self._reader = reader
        try:
            topics: dict[tuple[str, str], TopicSummary] = {}
            for conn in reader.connections:
                key = (conn.topic, _type_name(conn.msgtype))
                old = topics.get(key)
                qos = tuple(getattr(conn.ext, "offered_qos_profiles", ()) or ())
                topics[key] = TopicSummary(
                    key[0], key[1], conn.msgcount + (old.count if old else 0), old.qos if old else qos
                )
            count = reader.message_count
            files = tuple(Path(s.path) for s in getattr(reader.storage, "storages", ())) or (path,)
            storage = "mcap" if any(str(p).endswith(".mcap") for p in files) else "sqlite3"
            if path.suffix == ".mcap":
                storage = "mcap"
            elif path.suffix == ".db3":
                storage = "sqlite3"
            custom = getattr(reader.storage, "metadata", None)
            custom_data = dict(getattr(custom, "custom", None) or {})
            return BagSummary(
                path=bag_path or path,
                storage=storage,
                files=files,
                topics=tuple(sorted(topics.values(), key=lambda t: (t.name, t.msgtype))),
                message_count=count,
                start_ns=reader.start_time if count else None,
                end_ns=reader.end_time - 1 if count else None,
                custom_data=custom_data,
            )
        except Exception as exc:
            raise BagError(f"{path}: invalid bag: {_reason(exc)}") from None

    def _recover(self, paths: list[Path], why: str, bag_path: Path | None = None) -> BagSummary:
        if self._reader is not None:
            with suppress(Exception):
                self._reader.close()
            self._reader = None
        try:
            recovered = _RecoveredMcap(paths)
        except OSError as exc:
            raise BagError(f"{paths[0]}: cannot read: {exc.strerror or exc}") from None
        if all(s.complete for s in recovered.scans) and not any(s.index for s in recovered.scans):
            raise BagError(why)
        if not any(s.channels for s in recovered.scans):
            scan = recovered.scans[0]
            raise BagError(f"{scan.path}: truncated: no complete channel or message before byte "
                           f"{scan.valid_bytes} of {scan.file_size} ({scan.stop})")
        self._recovered = recovered
        stamps = [e[0] for s in recovered.scans for e in s.index]
        return BagSummary(
            path=bag_path or self.path,
            storage="mcap",
            files=tuple(paths),
            topics=tuple(recovered.topics()),
            message_count=len(stamps),
            start_ns=min(stamps) if stamps else None,
            end_ns=max(stamps) if stamps else None,
            recovered=recovered.describe(),
        )

    # reading

    def messages(self, topics: Collection[str] | None = None, start_ns: int | None = None,
                 stop_ns: int | None = None) -> Iterator[RawMessage]:
        """Messages (optionally of ``topics`` only, with ``start_ns <= stamp < stop_ns``) by stamp."""
        where = self.summary.path
        try:
            if self._recovered is not None:
                yield from self._recovered.messages(topics, start_ns, stop_ns)
                return
            conns = [c for c in self._reader.connections if topics is None or c.topic in topics]
            if not conns:
                return
            for conn, stamp, data in self._reader.messages(conns, start_ns, stop_ns):
                yield RawMessage(conn.topic, _type_name(conn.msgtype), stamp, bytes(data))
        except BagError:
            raise
        except Exception as exc:  # corrupt storage found while reading
            raise BagError(f"{where}: cannot read messages: {_reason(exc)}") from None

    def close(self) -> None:
        """Release the files."""
        if self._reader is not None:
            with suppress(Exception):
                self._reader.close()
            self._reader = None

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _type_name(name: str) -> str:
    try:
        return normalize_type_name(name)
    except ValueError:
        return name


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text.rstrip(".")


def _is_storage_error(err: BagError) -> bool:
    """Errors from the storage file itself (as opposed to metadata.yaml) that recovery may fix."""
    text = str(err)
    return any(
        s in text for s in ("magic", "footer", "summary", "MCAP", "record", "Unexpected", "truncated",
                            "chunk", "unpack", "buffer")
    ) and "metadata" not in text.lower()
