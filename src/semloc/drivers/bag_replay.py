"""BagReplayDriver: the camera replayed from a ROS 1 bag (``rosbag record``, format 2.0).

Same topics, options and behaviour as :class:`semloc.drivers.mcap_replay.MCAPReplayDriver`
(both are :class:`semloc.drivers.recording.RecordingDriver`): colour and depth
with the identical header stamp form one frame, camera_info, ``/odom``
(heading and position), ``/cmd_vel`` and ground truth attach to it, images
raw or compressed (``.../compressed``, ``.../compressedDepth``), decoded by
:mod:`semloc.drivers.ros_images`.  Topics recorded under a robot namespace
(``rosbag record`` of the running graph: ``/mobe/camera/rgb/image_raw``,
``/mobe/odom``, ``/mobe/ground_truth`` ...) are found too.

Reading uses Debian's rosbag (python3-rosbag): its record-header parser, its
connection records and the message classes it generates from the bag's own
message definitions (so no message package needs to be installed).  The
chunks are read in file order by a small loop of ours rather than through
``rosbag.Bag.read_messages``, because that needs the index at the end of the
file: a bag whose recorder was killed (``rosbag record`` leaves
``NAME.bag.active`` without an index) or that was cut short would be refused.
``rosbag reindex`` repairs such a file *in place* (and truncates it at the
first bad chunk); this driver never writes to a recording, so it does the
same reading in memory instead:

* no index (the recorder did not close the file): every complete chunk is
  read, with one warning suggesting ``rosbag reindex``; a bag cut right
  after a complete chunk ends normally;
* cut inside a chunk or a record: the frames before it, then a normal end
  (the problem, with the file and the byte offset, is logged and kept in
  ``problems``, as for MCAP);
* a chunk that does not decompress, or whose records are garbled, is skipped
  (reported once with its offset, like a corrupt MCAP chunk) and reading
  goes on; connection records lost with it are recovered from the
  index section when the bag has one.
"""
from __future__ import annotations

import bz2
import logging
import os
import struct
from typing import Iterator, Optional

from semloc.drivers.base import DriverError
from semloc.drivers.recording import Problem, RecordingDriver, RecordMessage, open_recording_file

log = logging.getLogger("semloc.drivers")

_MAGIC = b"#ROSBAG V2.0\n"
_OP_MSG_DATA, _OP_FILE_HEADER, _OP_INDEX_DATA, _OP_CHUNK, _OP_CHUNK_INFO, _OP_CONNECTION = 0x02, 0x03, 0x04, 0x05, 0x06, 0x07
#: a chunk claiming more uncompressed bytes than this is refused (rosbag record's chunks are 768 KiB)
MAX_CHUNK_BYTES = 1 << 30


class _Corrupt(Exception):
    """A record that cannot be parsed (inside a chunk or outside)."""


def _fields(raw: bytes) -> dict:
    """A bag record header (``<u32 len><name>=<value>`` ...) -> {name: bytes}."""
    from rosbag.bag import ROSBagException, _build_header_from_str

    try:
        return _build_header_from_str(raw, None)
    except (ROSBagException, struct.error, UnicodeDecodeError) as exc:
        raise _Corrupt(f"garbled record header ({exc})") from None


def _u8(h: dict, name: str) -> int:
    v = h.get(name)
    if v is None or len(v) != 1:
        raise _Corrupt(f"record header field {name!r} missing or not 1 byte")
    return v[0]


def _u32(h: dict, name: str) -> int:
    v = h.get(name)
    if v is None or len(v) != 4:
        raise _Corrupt(f"record header field {name!r} missing or not 4 bytes")
    return struct.unpack("<I", v)[0]


def _u64(h: dict, name: str) -> int:
    v = h.get(name)
    if v is None or len(v) != 8:
        raise _Corrupt(f"record header field {name!r} missing or not 8 bytes")
    return struct.unpack("<Q", v)[0]


def _time_ns(h: dict, name: str) -> int:
    v = h.get(name)
    if v is None or len(v) != 8:
        raise _Corrupt(f"record header field {name!r} missing or not 8 bytes")
    secs, nsecs = struct.unpack("<II", v)
    return secs * 1_000_000_000 + nsecs


def _records(buf: bytes, base: int = 0) -> Iterator[tuple[int, dict, bytes]]:
    """(offset, header, data) of the records packed in ``buf`` (a decompressed chunk)."""
    pos, n = 0, len(buf)
    while pos < n:
        if pos + 4 > n:
            raise _Corrupt(f"record at chunk offset {pos} is cut inside its header length")
        (hl,) = struct.unpack_from("<I", buf, pos)
        if pos + 4 + hl + 4 > n:
            raise _Corrupt(f"record at chunk offset {pos} claims a {hl}-byte header beyond the chunk's end")
        header = _fields(buf[pos + 4:pos + 4 + hl])
        (dl,) = struct.unpack_from("<I", buf, pos + 4 + hl)
        start = pos + 8 + hl
        if start + dl > n:
            raise _Corrupt(f"record at chunk offset {pos} claims {dl} data bytes beyond the chunk's end")
        yield base + pos, header, buf[start:start + dl]
        pos = start + dl


class _Connection:
    """A bag connection: topic and message class (generated from the bag's own definition)."""

    def __init__(self, conn_id: int, topic: str, data: bytes):
        from rosbag.bag import ROSBagException, _ConnectionInfo

        try:
            self.info = _ConnectionInfo(conn_id, topic, _fields(data))
        except ROSBagException as exc:
            raise _Corrupt(f"connection {conn_id} on {topic}: {exc}") from None
        self.id, self.topic = conn_id, topic
        self._cls = None

    @property
    def datatype(self) -> str:
        return self.info.datatype

    def decode(self, data: bytes):
        if self._cls is None:
            from rosbag.bag import _get_message_type

            try:
                self._cls = _get_message_type(self.info)
            except Exception as exc:  # genmsg/genpy errors on a bad definition
                raise _Corrupt(f"connection {self.id} on {self.topic}: message type {self.info.datatype} "
                               f"cannot be generated from the bag's definition ({exc})") from None
        msg = self._cls()
        msg.deserialize(data)
        return msg


class _BagScanner:
    """Walks a v2.0 bag record by record; yields RecordMessage of chosen topics and Problems."""

    def __init__(self, path: str, topics: Optional[set[str]] = None):
        self.path = path
        self.topics = topics
        self.connections: dict[int, _Connection] = {}
        self.index_pos = 0
        self.chunk_infos: list[tuple[int, dict[int, int]]] = []  # (chunk_pos, {conn: count}) from the index
        self.indexed = False

    def _add_connection(self, header: dict, data: bytes) -> None:
        conn_id = _u32(header, "conn")
        if conn_id in self.connections:
            return
        topic = header.get("topic", b"").decode("utf-8", "replace")
        self.connections[conn_id] = _Connection(conn_id, topic, data)

    def read_index(self, f, size: int) -> bool:
        """The connection and chunk-info records of the index section, when the file header points to one."""
        f.seek(len(_MAGIC))
        try:
            hl = struct.unpack("<I", f.read(4))[0]
            header = _fields(f.read(hl))
            if _u8(header, "op") != _OP_FILE_HEADER:
                return False
            self.index_pos = _u64(header, "index_pos")
        except (struct.error, _Corrupt):
            return False
        if not (0 < self.index_pos < size):
            return False
        f.seek(self.index_pos)
        try:
            tail = f.read(min(size - self.index_pos, MAX_CHUNK_BYTES))
            for _, h, data in _records(tail, self.index_pos):
                op = _u8(h, "op")
                if op == _OP_CONNECTION:
                    self._add_connection(h, data)
                elif op == _OP_CHUNK_INFO:
                    counts = {}
                    for k in range(_u32(h, "count")):
                        conn, cnt = struct.unpack_from("<II", data, 8 * k)
                        counts[conn] = cnt
                    self.chunk_infos.append((_u64(h, "chunk_pos"), counts))
        except (_Corrupt, struct.error):
            return bool(self.connections)
        self.indexed = True
        return True

    def _chunk(self, header: dict, data: bytes, pos: int) -> bytes:
        comp = header.get("compression", b"none").decode("ascii", "replace")
        size = _u32(header, "size")
        if size > MAX_CHUNK_BYTES:
            raise _Corrupt(f"chunk claims {size} uncompressed bytes (at most {MAX_CHUNK_BYTES})")
        try:
            if comp == "none":
                out = data
            elif comp == "bz2":
                d = bz2.BZ2Decompressor()
                out = d.decompress(data, max_length=size + 1)
            elif comp == "lz4":
                import roslz4

                out = roslz4.decompress(data)
            else:
                raise _Corrupt(f"chunk compression {comp!r} is not none, bz2 or lz4")
        except _Corrupt:
            raise
        except Exception as exc:  # bz2's OSError, roslz4's errors
            raise _Corrupt(f"{comp} chunk does not decompress ({type(exc).__name__}: {exc})") from None
        if len(out) != size:
            raise _Corrupt(f"{comp} chunk decompresses to {len(out)} bytes, its header says {size}")
        return out

    def scan(self) -> Iterator[object]:
        f, size = open_recording_file(self.path)
        with f:
            magic = f.read(len(_MAGIC))
            if magic != _MAGIC:
                if len(magic) < len(_MAGIC) and _MAGIC.startswith(magic):
                    yield Problem(0, f"is truncated at byte {len(magic)} (inside the rosbag magic)", True)
                elif magic.startswith(b"#ROSBAG V"):
                    yield Problem(0, f"is a rosbag of version {magic[9:].strip().decode('ascii', 'replace')!r}; "
                                     f"only version 2.0 (ROS 1 since 2010) is read", True)
                else:
                    yield Problem(0, "is not a ROS 1 bag (bad magic at byte offset 0)", True)
                return
            self.read_index(f, size)
            pos = len(_MAGIC)
            f.seek(pos)
            end = self.index_pos if self.indexed else size
            while pos < end:
                head = f.read(4)
                if len(head) < 4:
                    yield self._cut(pos, size, "a record's header length")
                    return
                (hl,) = struct.unpack("<I", head)
                if pos + 8 + hl > size:
                    yield self._cut(pos, size, f"a record claiming a {hl}-byte header")
                    return
                raw_header = f.read(hl)
                (dl,) = struct.unpack("<I", f.read(4))
                if pos + 8 + hl + dl > size:
                    yield self._cut(pos, size, f"a record claiming {dl} data bytes")
                    return
                try:
                    header = _fields(raw_header)
                    op = _u8(header, "op")
                except _Corrupt as exc:
                    yield Problem(pos, f"is corrupt at byte offset {pos}: {exc}", False, "record")
                    f.seek(dl, os.SEEK_CUR)
                    pos += 8 + hl + dl
                    continue
                if op in (_OP_CHUNK, _OP_CONNECTION, _OP_MSG_DATA, _OP_FILE_HEADER):
                    data = f.read(dl)
                    yield from self._handle(op, header, data, pos)
                else:  # index data, chunk info: the index, read above
                    f.seek(dl, os.SEEK_CUR)
                pos += 8 + hl + dl
            if not self.indexed:
                log.warning("recording %s has no index (was rosbag record stopped before it closed the file?); "
                            "read %d byte(s) by scanning its chunks; `rosbag reindex %s` adds the index in place",
                            self.path, pos, self.path)

    def _cut(self, pos: int, size: int, what: str) -> Problem:
        return Problem(pos, f"is truncated at byte offset {pos} (file size {size}): it ends inside {what}", True,
                       "truncated")

    def _handle(self, op: int, header: dict, data: bytes, pos: int) -> Iterator[object]:
        try:
            if op == _OP_FILE_HEADER:
                return
            if op == _OP_CONNECTION:
                self._add_connection(header, data)
                return
            if op == _OP_MSG_DATA:  # outside a chunk (not written by rosbag, but legal)
                records = [(pos, header, data)]
            else:
                records = list(_records(self._chunk(header, data, pos)))
            out = []
            for _, h, d in records:
                rop = _u8(h, "op")
                if rop == _OP_CONNECTION:
                    self._add_connection(h, d)
                elif rop == _OP_MSG_DATA:
                    conn = self.connections.get(_u32(h, "conn"))
                    if conn is None:
                        raise _Corrupt(f"message on unknown connection id {_u32(h, 'conn')}")
                    if self.topics is not None and conn.topic not in self.topics:
                        continue
                    try:
                        msg = conn.decode(d)
                    except _Corrupt:
                        raise
                    except Exception as exc:  # genpy.DeserializationError, struct.error, ...
                        raise _Corrupt(f"a {conn.datatype} message on {conn.topic} does not deserialize "
                                       f"({type(exc).__name__}: {exc})") from None
                    out.append(RecordMessage(conn.topic, pos, _time_ns(h, "time"), msg))
        except _Corrupt as exc:
            what = "chunk" if op == _OP_CHUNK else f"record (op 0x{op:02x})"
            yield Problem(pos, f"is corrupt at byte offset {pos}: {what} of {len(data)} bytes unreadable ({exc})",
                          False, "chunk" if op == _OP_CHUNK else "record")
            return
        yield from out


class BagReplayDriver(RecordingDriver):
    """Replays a ROS 1 bag; see :class:`semloc.drivers.recording.RecordingDriver` for
    ``rate``, ``loop``, ``start_offset`` and ``topics``."""

    kind = "rosbag"
    suffix = ".bag"

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._index: Optional[_BagScanner] = None

    def _topics_in_file(self) -> set[str]:
        scanner = _BagScanner(self.path, topics=set())
        try:
            size = os.path.getsize(self.path)
            with open(self.path, "rb") as f:
                magic = f.read(len(_MAGIC))
                if magic == _MAGIC:
                    scanner.read_index(f, size)
        except OSError as exc:
            raise DriverError(f"cannot open recording {self.path}: {exc.strerror or exc}") from None
        if not scanner.indexed:
            self._scan_for_topics(scanner.scan(), lambda: {c.topic for c in scanner.connections.values()})
        self._index = scanner
        return {c.topic: c.datatype for c in scanner.connections.values()}

    def _scan(self, topics: set[str]) -> Iterator[object]:
        return _BagScanner(self.path, topics=topics).scan()

    def frame_count(self) -> Optional[int]:
        s = self._index
        color = self.topics.get("color") if self.topics else None
        if s is None or not s.indexed or not color:
            return None
        ids = {c.id for c in s.connections.values() if c.topic == color}
        return sum(n for _, counts in s.chunk_infos for cid, n in counts.items() if cid in ids) or None
