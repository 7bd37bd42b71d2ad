"""Read bags: rosbag2 directories (MCAP or SQLite3), bare ``.mcap`` / ``.db3`` files, and recordings
that were never closed (SIGKILL, power loss), which have no ``metadata.yaml`` and an MCAP file
without summary and footer.

Intact bags are read with rosbags. An MCAP file rosbags rejects but that starts like an MCAP file
is *recovered*: its records are scanned from the start, every complete chunk (or top-level
message) is kept, and the scan stops at the first record that is cut short or inconsistent, so
no partial message is ever returned. ``BagSummary.recovered`` then says what happened.
"""
from __future__ import annotations

import re
import struct
import zlib
from collections.abc import Collection, Iterator
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, NamedTuple

from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader

from .errors import BagError
from .msgtypes import normalize_type_name
from .qos import qos_from_yaml

MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = (
    0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F,
)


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


# -- truncated MCAP recovery ---------------------------------------------------------------------


class _TruncatedError(Exception):
    """The scan reached a record that is cut short or inconsistent."""


@dataclass
class _Channel:
    topic: str
    msgtype: str
    encoding: str
    qos: tuple[Qos, ...]


@dataclass
class _Chunk:
    offset: int  # file offset of the (possibly compressed) record bytes
    size: int
    compression: str
    uncompressed_size: int
    crc: int


@dataclass
class _Scan:
    """Index of one MCAP file, built by scanning it sequentially."""

    path: Path
    channels: dict[int, _Channel] = field(default_factory=dict)
    chunks: list[_Chunk] = field(default_factory=list)
    # (timestamp, order, chunk index or -1 for file offsets, offset, length, channel id)
    index: list[tuple[int, int, int, int, int, int]] = field(default_factory=list)
    complete: bool = False
    stop: str = ""
    valid_bytes: int = 0
    file_size: int = 0


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        try:
            from compression import zstd
        except ImportError:
            from backports import zstd
        return bytes(zstd.decompress(data))
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.decompress(data))
    raise _TruncatedError(f"unsupported chunk compression {compression!r}")


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise _TruncatedError("string overruns its record")
    return buf[pos + 4 : end].decode("utf-8"), end


def _parse_channel_meta(buf: bytes, pos: int) -> dict[str, str]:
    (total,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    end = pos + total
    meta: dict[str, str] = {}
    while pos < end:
        key, pos = _string(buf, pos)
        value, pos = _string(buf, pos)
        meta[key] = value
    return meta


class _McapScanner:
    """Sequential MCAP scanner that never returns a partial record."""

    def __init__(self, path: Path) -> None:
        self.scan = _Scan(path)
        self._schemas: dict[int, str] = {}
        self._order = 0

    def run(self) -> _Scan:
        scan = self.scan
        with scan.path.open("rb") as f:
            f.seek(0, 2)
            scan.file_size = f.tell()
            f.seek(0)
            if f.read(8) != MCAP_MAGIC:
                raise BagError(f"{scan.path}: not an MCAP file (bad magic)")
            pos = 8
            scan.valid_bytes = pos
            try:
                while True:
                    head = f.read(9)
                    if len(head) == 0:
                        scan.stop = f"file ends after {pos} bytes without MCAP footer"
                        break
                    if len(head) < 9:
                        raise _TruncatedError(f"record header cut at byte {pos}")
                    op, length = struct.unpack("<BQ", head)
                    body_at = pos + 9
                    if body_at + length > scan.file_size:
                        raise _TruncatedError(
                            f"record (opcode 0x{op:02x}, {length} bytes) at byte {pos} cut at byte "
                            f"{scan.file_size}"
                        )
                    if op == _OP_FOOTER:
                        scan.complete = True
                        break
                    if op == _OP_DATA_END:
                        scan.complete = True
                        break
                    if op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_HEADER):
                        body = f.read(length)
                        self._record(op, body, -1, body_at)
                    elif op == _OP_CHUNK:
                        self._chunk(f, body_at, length)
                    else:
                        f.seek(length, 1)
                    pos = body_at + length
                    scan.valid_bytes = pos
            except _TruncatedError as exc:
                scan.stop = str(exc)
            except (struct.error, UnicodeDecodeError, ValueError) as exc:
                scan.stop = f"corrupt record after byte {scan.valid_bytes}: {exc}"
        return scan

    def _chunk(self, f: IO[bytes], body_at: int, length: int) -> None:
        if length < 40:
            raise _TruncatedError(f"chunk record at byte {body_at - 9} too short")
        head = f.read(28)
        _start, _end, usize, crc = struct.unpack("<QQQI", head)
        (clen,) = struct.unpack("<I", f.read(4))
        compression = f.read(clen).decode("utf-8")
        (csize,) = struct.unpack("<Q", f.read(8))
        records_at = body_at + 28 + 4 + clen + 8
        if records_at + csize > body_at + length:
            raise _TruncatedError(f"chunk at byte {body_at - 9} overruns its record")
        raw = f.read(csize)
        try:
            data = _decompress(raw, compression, usize)
        except _TruncatedError:
            raise
        except Exception as exc:  # corrupt compressed data
            raise _TruncatedError(f"chunk at byte {body_at - 9} does not decompress: {exc}") from None
        if len(data) != usize:
            raise _TruncatedError(f"chunk at byte {body_at - 9} has {len(data)} of {usize} bytes")
        if crc and zlib.crc32(data) != crc:
            raise _TruncatedError(f"chunk at byte {body_at - 9} fails its CRC")
        chunk_no = len(self.scan.chunks)
        self.scan.chunks.append(_Chunk(records_at, csize, compression, usize, crc))
        # Parse into a staging area: a chunk is kept whole or not at all.
        saved_index = len(self.scan.index)
        try:
            pos = 0
            while pos < len(data):
                if pos + 9 > len(data):
                    raise _TruncatedError(f"record header overruns chunk at byte {body_at - 9}")
                op, rlen = struct.unpack_from("<BQ", data, pos)
                start = pos + 9
                if start + rlen > len(data):
                    raise _TruncatedError(f"record overruns chunk at byte {body_at - 9}")
                if op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                    base = (records_at + start) if compression == "" else start
                    self._record(op, data[start : start + rlen], -1 if compression == "" else chunk_no, base)
                pos = start + rlen
        except BaseException:
            del self.scan.index[saved_index:]
            self.scan.chunks.pop()
            raise

    def _record(self, op: int, body: bytes, chunk_no: int, body_offset: int) -> None:
        if op == _OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", body, 0)
            name, _ = _string(body, 2)
            self._schemas[sid] = name
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, pos = _string(body, 4)
            encoding, pos = _string(body, pos)
            meta = _parse_channel_meta(body, pos)
            try:
                qos = tuple(qos_from_yaml(meta.get("offered_qos_profiles", "")))
            except ValueError:
                qos = ()
            self.scan.channels[cid] = _Channel(topic, self._schemas.get(sid, ""), encoding, qos)
        elif op == _OP_MESSAGE:
            if len(body) < 22:
                raise _TruncatedError("message record too short")
            cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", body, 0)
            if cid not in self.scan.channels:
                raise _TruncatedError(f"message on unknown channel {cid}")
            self.scan.index.append((log_time, self._order, chunk_no, body_offset + 22, len(body) - 22, cid))
            self._order += 1


class _RecoveredMcap:
    """Messages of scanned (possibly truncated) MCAP files, in timestamp order."""

    def __init__(self, paths: list[Path]) -> None:
        self.scans = [_McapScanner(p).run() for p in paths]

    def topics(self) -> list[TopicSummary]:
        counts: dict[tuple[str, str], int] = {}
        qos: dict[tuple[str, str], tuple[Qos, ...]] = {}
        for scan in self.scans:
            for _, _, _, _, _, cid in scan.index:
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
                if e[5] in wanted and (start is None or e[0] >= start) and (stop is None or e[0] < stop)
            )
            cached: tuple[int, bytes] | None = None
            with scan.path.open("rb") as f:
                for stamp, _order, chunk_no, offset, length, cid in entries:
                    if chunk_no < 0:
                        f.seek(offset)
                        data = f.read(length)
                    else:
                        if cached is None or cached[0] != chunk_no:
                            ck = scan.chunks[chunk_no]
                            f.seek(ck.offset)
                            cached = (chunk_no, _decompress(f.read(ck.size), ck.compression,
                                                            ck.uncompressed_size))
                        data = cached[1][offset : offset + length]
                    ch = scan.channels[cid]
                    yield RawMessage(ch.topic, ch.msgtype, stamp, data)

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
