"""MCAPReplayDriver: the camera replayed from an MCAP recording (ROS 1 profile).

The recording format (shared with :mod:`semloc.sim`, which writes it):

* MCAP, profile ``ros1``, schema encoding ``ros1msg``, message encoding ``ros1``.
* colour: ``/camera/rgb/image_raw`` (sensor_msgs/Image rgb8) or
  ``/camera/rgb/image_raw/compressed`` (sensor_msgs/CompressedImage, JPEG).
* depth: ``/camera/depth/image_raw`` (sensor_msgs/Image 16UC1, mm) or
  ``/camera/depth/image_raw/compressedDepth`` / ``.../compressed``
  (CompressedImage, lossless 16-bit PNG, with or without the 12-byte
  compressedDepth header).
* ``/camera/rgb/camera_info`` (sensor_msgs/CameraInfo).
* optional: ``/odom`` (nav_msgs/Odometry), ``/cmd_vel`` (geometry_msgs/Twist),
  ``/semloc/ground_truth`` (std_msgs/String, JSON with ``stamp_ns``).

Colour and depth with the identical header stamp form one frame.  Records are
read in file order by a small framing loop of our own (not
``mcap.reader.make_reader``), so that a damaged recording yields every frame
it still holds (docs/drivers.md, docs/reliability.md):

* when the end of the file is intact, the summary section is read first: its
  schemas and channels decode the messages of every chunk even when the chunk
  that carried the channel records is damaged, and its chunk index lets the
  scan resume at the next chunk after a broken record framing;
* a damaged chunk (CRC, compression, framing inside it) is skipped and
  reported once with its byte offset; undecodable messages and frames are
  skipped and counted;
* a recording that ends without its data-end record (cut short) ends the
  stream normally after its last complete record, with one warning.

Problems are logged (logger ``semloc.drivers``) and kept in
:attr:`MCAPReplayDriver.problems`; only a file with no intact frame at all is
a :class:`DriverError`. Sizes are bounded: a chunk inflates to at most
:data:`MAX_CHUNK_BYTES`, a record holds at most :data:`MAX_RECORD_BYTES`.
"""
from __future__ import annotations

import bisect
import io
import json
import logging
import os
import struct
import time
import zlib
from collections import deque
from dataclasses import dataclass, field
from typing import Iterator, Optional, Sequence

from semloc.drivers.base import CameraIntrinsics, Driver, DriverError, DriverTimeout, Frame, VideoMode
from semloc.drivers import ros_images

log = logging.getLogger("semloc.drivers")

#: role -> candidate topics (first present wins).  ``None`` disables a role.
DEFAULT_TOPICS: dict[str, tuple[str, ...]] = {
    "color": ("/camera/rgb/image_raw", "/camera/rgb/image_raw/compressed"),
    "depth": (
        "/camera/depth/image_raw",
        "/camera/depth/image_raw/compressedDepth",
        "/camera/depth/image_raw/compressed",
    ),
    "camera_info": ("/camera/rgb/camera_info",),
    "odom": ("/odom",),
    "cmd_vel": ("/cmd_vel",),
    "truth": ("/semloc/ground_truth",),
}
REQUIRED_ROLES = ("color", "depth", "camera_info")
#: role -> message types a topic of that role may carry.
ROLE_SCHEMAS: dict[str, tuple[str, ...]] = {
    "color": ("sensor_msgs/Image", "sensor_msgs/CompressedImage"),
    "depth": ("sensor_msgs/Image", "sensor_msgs/CompressedImage"),
    "camera_info": ("sensor_msgs/CameraInfo",),
    "odom": ("nav_msgs/Odometry",),
    "cmd_vel": ("geometry_msgs/Twist",),
    "truth": ("std_msgs/String",),
}
_MAX_FRAME_WARNINGS = 5

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_CHUNK_INDEX, _OP_STATISTICS, _OP_DATA_END = 0x08, 0x0B, 0x0F
_KNOWN_OPCODES = set(range(0x01, 0x10))
#: Bounds of what the reader inflates or holds (docs/reliability.md).
MAX_CHUNK_BYTES = 512 << 20
MAX_RECORD_BYTES = 1 << 30
MAX_SUMMARY_BYTES = 64 << 20
#: Complete frames held back waiting for their ground truth / camera_info / odom.
_MAX_LOOKAHEAD = 8


# --------------------------------------------------------------------------- file framing
@dataclass
class _Problem:
    """Something wrong in a recording. ``stop``: nothing after ``offset`` can be
    read (a truncation, a broken framing with no index to resume from);
    ``kind``: "truncated", "chunk", "record", "message", "frame", "summary"."""

    offset: int
    text: str
    stop: bool
    kind: str = "record"


@dataclass
class _Msg:
    topic: str
    offset: int  # byte offset of the record (chunk) holding the message
    log_time: int
    decoded: object


_DECODERS: dict[tuple, object] = {}


def _decoder_for(message_encoding: str, schema):
    """mcap_ros1's decoder for a schema, cached process-wide (generating the genpy class costs ~20 ms)."""
    key = (message_encoding, getattr(schema, "encoding", None), getattr(schema, "name", None),
           getattr(schema, "data", None))
    if key not in _DECODERS:
        from mcap_ros1.decoder import DecoderFactory

        _DECODERS[key] = DecoderFactory().decoder_for(message_encoding, schema)
    return _DECODERS[key]


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """A chunk's records, inflated to at most ``size`` bytes (the chunk's own claim, itself bounded)."""
    if size > MAX_CHUNK_BYTES:
        raise ValueError(f"claims {size} uncompressed bytes (more than the limit of {MAX_CHUNK_BYTES >> 20} MiB)")
    if compression == "":
        out = data
    elif compression == "zstd":
        import zstandard

        try:  # one shot (fast) when the frame's own size claim agrees with the chunk's (bounded) one;
            fcs = zstandard.frame_content_size(data)  # zstandard would allocate what the frame claims
        except zstandard.ZstdError as exc:
            raise ValueError(f"not a zstd frame ({exc})") from None
        out = None
        if fcs in (-1, size):
            try:
                out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
            except zstandard.ZstdError:
                out = None  # several frames, or damage: the bounded stream below says which
        if out is None:
            parts, got = [], 0
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True) as r:
                while got <= size:
                    b = r.read(min(1 << 20, size + 1 - got))
                    if not b:
                        break
                    parts.append(b)
                    got += len(b)
            out = b"".join(parts)
    elif compression == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
    else:
        raise ValueError(f"unknown compression {compression!r}")
    if len(out) != size:
        raise ValueError(f"inflates to {len(out)}{'+' if len(out) > size else ''} bytes, it claims {size}")
    return out


def _records(content: bytes) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of the records packed in a chunk's uncompressed data."""
    pos, n = 0, len(content)
    while pos < n:
        if pos + 9 > n:
            raise ValueError(f"a record header is cut at byte {pos} of the chunk")
        opcode, length = struct.unpack_from("<BQ", content, pos)
        if pos + 9 + length > n:
            raise ValueError(f"a record (opcode 0x{opcode:02x}) at byte {pos} of the chunk claims {length} bytes")
        yield opcode, content[pos + 9:pos + 9 + length]
        pos += 9 + length


class _RecordScanner:
    """Walks an MCAP file record by record and yields decoded messages of chosen topics.

    When the end of the file is intact, the summary section is read first: its
    schemas and channels make the messages of every chunk decodable even when
    the chunk that held the channel records is damaged, and its chunk index
    lets the scan resume at the next chunk after a broken record framing.
    Without it (a cut file) the data section is read linearly. Problems are
    yielded as :class:`_Problem`, each once; after one with ``stop`` the scan ends.
    """

    def __init__(self, path: str, topics: Optional[set[str]] = None):
        self.path = path
        self.topics = topics
        self.schemas: dict[int, object] = {}
        self.channels: dict[int, object] = {}
        self._decoders: dict[int, object] = {}
        self.header_profile: Optional[str] = None
        self.summary_read = False
        self.chunk_offsets: list[int] = []  # from the summary's chunk indexes
        self.message_counts: dict[int, int] = {}  # channel id -> messages, from the summary's statistics
        self.data_end: Optional[int] = None  # where the summary section starts
        self.summary_problem: Optional[_Problem] = None

    # -- the summary section
    def read_summary(self, f, size: int) -> None:
        """Schemas, channels, chunk indexes and statistics from the summary section,
        when the footer and the closing magic are intact (and its CRC matches)."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, ChunkIndex, Schema, Statistics

        tail = 9 + 20 + len(_MAGIC)
        if size < len(_MAGIC) + tail:
            return
        f.seek(size - tail)
        end = f.read(tail)
        if end[-len(_MAGIC):] != _MAGIC:
            return
        opcode, length = struct.unpack_from("<BQ", end, 0)
        if opcode != _OP_FOOTER or length != 20:
            return
        summary_start, _, crc = struct.unpack_from("<QQI", end, 9)
        footer_at = size - tail
        self.data_end = summary_start if 8 <= summary_start <= footer_at else footer_at
        if summary_start == 0 or summary_start == footer_at:
            return  # a file without a summary
        if not 8 <= summary_start < footer_at or footer_at - summary_start > MAX_SUMMARY_BYTES:
            self.data_end = footer_at
            self.summary_problem = _Problem(footer_at, f"has a footer at byte offset {footer_at} pointing at a "
                                            f"summary at offset {summary_start} that cannot be", False, "summary")
            return
        f.seek(summary_start)
        data = f.read(footer_at - summary_start)
        if crc and zlib.crc32(end[:25], zlib.crc32(data)) != crc:
            self.summary_problem = _Problem(summary_start, f"summary section at byte offset {summary_start} fails its "
                                            f"CRC; reading the data section without it", False, "summary")
            return
        schemas, channels, chunks, counts = {}, {}, [], {}
        try:
            for opcode, body in _records(data):
                stream = ReadDataStream(io.BytesIO(body))
                if opcode == _OP_SCHEMA:
                    s = Schema.read(stream)
                    schemas[s.id] = s
                elif opcode == _OP_CHANNEL:
                    c = Channel.read(stream)
                    channels[c.id] = c
                elif opcode == _OP_CHUNK_INDEX:
                    chunks.append(ChunkIndex.read(stream).chunk_start_offset)
                elif opcode == _OP_STATISTICS:
                    counts = dict(Statistics.read(stream).channel_message_counts)
        except Exception as exc:  # a summary that passed its CRC (or has none) but does not parse
            self.summary_problem = _Problem(summary_start, f"summary section at byte offset {summary_start} is "
                                            f"unreadable ({type(exc).__name__}); reading the data section without it",
                                            False, "summary")
            return
        self.schemas.update(schemas)
        self.channels.update(channels)
        self.chunk_offsets = sorted(o for o in chunks if 8 <= o < self.data_end)
        self.message_counts = counts
        self.summary_read = True

    # -- helpers
    def _decoder(self, channel_id: int):
        dec = self._decoders.get(channel_id)
        if dec is None:
            ch = self.channels[channel_id]
            schema = self.schemas.get(ch.schema_id)
            try:
                dec = _decoder_for(ch.message_encoding, schema)
            except Exception as exc:  # a schema text genpy cannot turn into a message class
                raise DriverError(f"recording {self.path}: the schema {getattr(schema, 'name', None)!r} of topic "
                                  f"{ch.topic} cannot be read ({type(exc).__name__}: {str(exc)[:100]})") from None
            if dec is None:
                enc = getattr(schema, "encoding", None)
                raise DriverError(
                    f"recording {self.path}: topic {ch.topic} has message encoding {ch.message_encoding!r} "
                    f"and schema encoding {enc!r}; this driver reads ROS 1 recordings ('ros1' / 'ros1msg')"
                )
            self._decoders[channel_id] = dec
        return dec

    def _handle(self, opcode: int, body: bytes, offset: int, out: list) -> int:
        """Add the message of one record to ``out``; returns 1 when a message could not be decoded."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Header, Message, Schema

        stream = ReadDataStream(io.BytesIO(body))
        if opcode == _OP_SCHEMA:
            s = Schema.read(stream)
            self.schemas.setdefault(s.id, s)
        elif opcode == _OP_CHANNEL:
            c = Channel.read(stream)
            self.channels.setdefault(c.id, c)
        elif opcode == _OP_HEADER:
            self.header_profile = Header.read(stream).profile
        elif opcode == _OP_MESSAGE:
            rec = Message.read(stream, len(body))
            ch = self.channels.get(rec.channel_id)
            if ch is None:
                return 1
            if self.topics is not None and ch.topic not in self.topics:
                return 0
            dec = self._decoder(rec.channel_id)
            try:
                decoded = dec(rec.data)
            except Exception:  # genpy: struct.error, DeserializationError, UnicodeDecodeError, ...
                return 1
            out.append(_Msg(ch.topic, offset, rec.log_time, decoded))
        return 0

    def _chunk(self, body: bytes, pos: int) -> tuple[list, int]:
        (start, end, size, crc, clen) = struct.unpack_from("<QQQII", body, 0)
        if 32 + clen + 8 > len(body):
            raise ValueError("its compression name does not fit")
        compression = body[32:32 + clen].decode("utf-8")
        (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
        data = body[40 + clen:40 + clen + dlen]
        if len(data) != dlen:
            raise ValueError(f"claims {dlen} bytes of records, {len(data)} are there")
        content = _decompress(compression, data, size)
        if crc and zlib.crc32(content) != crc:
            raise ValueError("CRC of its records does not match")
        out: list = []
        bad = 0
        for opcode, rec in _records(content):
            bad += self._handle(opcode, rec, pos, out)
        return out, bad

    def _resume_after(self, pos: int) -> Optional[int]:
        i = bisect.bisect_right(self.chunk_offsets, pos)
        return self.chunk_offsets[i] if i < len(self.chunk_offsets) else None

    @staticmethod
    def _search_chunk(f, start: int, limit: int) -> Optional[int]:
        """The offset of the next plausible chunk record after ``start`` (no index: a broken framing in a file
        without its summary), found by its signature: opcode 0x06, a length that fits, and a compression name
        of '', 'zstd' or 'lz4' where the chunk keeps it."""
        block = 1 << 20
        pos = start
        while pos < limit:
            f.seek(pos)
            buf = f.read(min(block + 64, limit - pos))
            i = buf.find(b"\x06")
            while 0 <= i < min(block, len(buf)):
                if i + 45 <= len(buf):
                    length, = struct.unpack_from("<Q", buf, i + 1)
                    clen, = struct.unpack_from("<I", buf, i + 9 + 28)
                    if (41 <= length <= limit - (pos + i) - 9 and clen in (0, 3, 4)
                            and buf[i + 41:i + 41 + clen] in (b"", b"lz4", b"zstd")):
                        return pos + i
                i = buf.find(b"\x06", i + 1)
            pos += block
        return None

    def scan(self) -> Iterator[object]:
        try:
            size = os.path.getsize(self.path)
            f = open(self.path, "rb")
        except OSError as exc:
            raise DriverError(f"cannot open recording {self.path}: {exc.strerror or exc}") from None
        with f:
            magic = f.read(8)
            if magic != _MAGIC:
                if len(magic) < 8 and _MAGIC.startswith(magic):
                    yield _Problem(0, f"is truncated at byte {len(magic)} (inside the MCAP magic)", True, "truncated")
                else:
                    yield _Problem(0, "is not an MCAP file (bad magic at byte offset 0)", True, "fatal")
                return
            self.read_summary(f, size)
            if self.summary_problem is not None:
                yield self.summary_problem
            limit = self.data_end if self.data_end is not None else size
            pos = 8
            f.seek(pos)
            while True:
                if pos >= limit and self.data_end is not None:
                    return
                head = f.read(9)
                broken = None
                if len(head) < 9:
                    yield _Problem(pos, f"ends at byte offset {pos + len(head)} without its data-end record (a cut "
                                   f"recording?): every complete record before offset {pos} was read", True,
                                   "truncated")
                    return
                opcode, length = struct.unpack("<BQ", head)
                if opcode not in _KNOWN_OPCODES and opcode < 0x80:
                    broken = f"unknown record opcode 0x{opcode:02x}"
                elif pos + 9 + length > limit or length > MAX_RECORD_BYTES:
                    if self.data_end is None and self._search_chunk(f, pos + 1, size) is None:
                        # no intact end and no chunk after it: this is where the file was cut
                        yield _Problem(pos, f"is cut at byte offset {pos}: the record there (opcode 0x{opcode:02x}) "
                                       f"claims {length} bytes but only {max(0, size - pos - 9)} remain (file size "
                                       f"{size}); every complete record before it was read", True, "truncated")
                        return
                    broken = f"the record there (opcode 0x{opcode:02x}) claims {length} bytes, past the data section"
                if broken is not None:
                    nxt = self._resume_after(pos) if self.summary_read else self._search_chunk(f, pos + 1, limit)
                    if nxt is None:
                        yield _Problem(pos, f"is corrupt at byte offset {pos}: {broken}; nothing after it can be read",
                                       True, "record")
                        return
                    how = "the next chunk of the index" if self.summary_read else "a chunk found after it"
                    yield _Problem(pos, f"is corrupt at byte offset {pos}: {broken}; reading resumed at {how} "
                                   f"(byte offset {nxt}, {nxt - pos} bytes skipped)", False, "chunk")
                    pos = nxt
                    f.seek(pos)
                    continue
                if opcode in (_OP_DATA_END, _OP_FOOTER):
                    return  # the summary section follows; messages are all read
                if opcode in (_OP_CHUNK, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_HEADER):
                    body = f.read(length)
                    try:
                        if opcode == _OP_CHUNK:
                            out, bad = self._chunk(body, pos)
                        else:
                            out = []
                            bad = self._handle(opcode, body, pos, out)
                    except DriverError:
                        raise
                    except Exception as exc:  # corrupt content, framing intact: skip the record
                        what = "chunk" if opcode == _OP_CHUNK else f"record (opcode 0x{opcode:02x})"
                        yield _Problem(
                            pos, f"is corrupt at byte offset {pos}: {what} of {length} bytes unreadable "
                            f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]}); skipped", False,
                            "chunk" if opcode == _OP_CHUNK else "record",
                        )
                    else:
                        if bad:
                            yield _Problem(pos, f"has {bad} undecodable message(s) in the record at byte offset "
                                           f"{pos}; skipped", False, "message")
                        yield from out
                else:
                    f.seek(length, os.SEEK_CUR)
                pos += 9 + length


def recording_summary(path: str) -> Optional[_RecordScanner]:
    """The scanner after reading the summary section (channels, message counts), None if it has none."""
    sc = _RecordScanner(path)
    try:
        with open(path, "rb") as f:
            if f.read(8) != _MAGIC:
                return None
            sc.read_summary(f, os.path.getsize(path))
    except OSError:
        return None
    return sc if sc.summary_read else None


# --------------------------------------------------------------------------- synchronisation
@dataclass
class _Pending:
    stamp: int
    color: Optional[_Msg] = None
    depth: Optional[_Msg] = None

    @property
    def complete(self) -> bool:
        return self.color is not None and self.depth is not None


@dataclass
class _Ready:
    stamp: int
    color: _Msg
    depth: _Msg
    info: object
    odom_heading: Optional[float]
    truth: Optional[dict]
    cmd_vel: Optional[tuple]


class _Synchronizer:
    """Pairs colour and depth by identical header stamp; attaches the side channels.

    A complete frame is released once a stamped message later than it has been
    read (so its ground truth, camera_info and odometry, which may follow it
    in the file, are in), when more than ``_MAX_LOOKAHEAD`` are waiting, or at
    the end of the file.
    """

    def __init__(self, roles: dict[str, Optional[str]]):
        self.roles = {topic: role for role, topic in roles.items() if topic}
        self.pending: dict[int, _Pending] = {}
        self.info_by_stamp: dict[int, object] = {}
        self.latest_info = None
        self.odom_stamps: list[int] = []  # appended in file order
        self.odom_yaws: list[float] = []
        self.odom_sorted = True
        self.cmd_vel: deque = deque(maxlen=4096)  # (log_time, (vx, wz))
        self.truth: dict[int, dict] = {}
        self.watermark = -1
        self.unmatched = 0
        self.truth_errors = 0
        self.bad_messages = 0

    def add(self, m: _Msg) -> None:
        try:
            self._add(m)
        except (AttributeError, TypeError, ValueError, OverflowError):  # a message without its role's fields
            self.bad_messages += 1

    def _add(self, m: _Msg) -> None:
        role = self.roles.get(m.topic)
        msg = m.decoded
        if role in ("color", "depth"):
            st = ros_images.stamp_ns(msg.header)
            p = self.pending.get(st)
            if p is None:
                p = self.pending[st] = _Pending(st)
            setattr(p, role, m)
        elif role == "camera_info":
            st = ros_images.stamp_ns(msg.header)
            self.info_by_stamp[st] = msg
            self.latest_info = msg
        elif role == "odom":
            st = ros_images.stamp_ns(msg.header)
            if self.odom_stamps and st < self.odom_stamps[-1]:
                self.odom_sorted = False
            self.odom_stamps.append(st)
            self.odom_yaws.append(ros_images.yaw_of_quaternion(msg.pose.pose.orientation))
            if len(self.odom_stamps) > 8192:
                del self.odom_stamps[:4096], self.odom_yaws[:4096]
        elif role == "cmd_vel":
            self.cmd_vel.append((m.log_time, (float(msg.linear.x), float(msg.angular.z))))
            return
        elif role == "truth":
            try:
                d = json.loads(msg.data)
                st = int(d["stamp_ns"])
            except (ValueError, KeyError, TypeError, OverflowError, RecursionError):
                self.truth_errors += 1
                return
            self.truth[st] = d
        else:
            return
        self.watermark = max(self.watermark, st)

    def _release(self, p: _Pending) -> _Ready:
        st = p.stamp
        info = self.info_by_stamp.pop(st, None)
        if info is None:
            info = self.latest_info
        heading = None
        if self.odom_stamps:
            if self.odom_sorted:
                i = bisect.bisect_right(self.odom_stamps, st) - 1
                heading = self.odom_yaws[i] if i >= 0 else None
            else:  # out-of-order odometry: the latest stamp at or before the frame
                best = max(((s, y) for s, y in zip(self.odom_stamps, self.odom_yaws) if s <= st), default=None)
                heading = best[1] if best else None
        cmd = None
        for t, v in reversed(self.cmd_vel):
            if t <= p.color.log_time:
                cmd = v
                break
        truth = self.truth.pop(st, None)
        # forget side-channel entries older than this frame
        for d in (self.info_by_stamp, self.truth):
            if len(d) > 64:
                for k in [k for k in d if k < st]:
                    del d[k]
        return _Ready(st, p.color, p.depth, info, heading, truth, cmd)

    def ready(self, flush: bool = False) -> list[_Ready]:
        out = []
        if not self.pending:
            return out
        stamps = sorted(self.pending)
        complete = [s for s in stamps if self.pending[s].complete]
        n_hold = len(complete)
        for s in stamps:
            p = self.pending[s]
            if p.complete:
                if flush or s < self.watermark or n_hold > _MAX_LOOKAHEAD:
                    out.append(self._release(self.pending.pop(s)))
                    n_hold -= 1
            elif flush or s < self.watermark - 2_000_000_000:
                # colour without depth (or vice versa) for two seconds: it will not come
                self.pending.pop(s)
                self.unmatched += 1
        return out


def _resolve_topics(overrides: Optional[dict]) -> dict[str, tuple[str, ...]]:
    topics = dict(DEFAULT_TOPICS)
    for role, val in (overrides or {}).items():
        if role not in DEFAULT_TOPICS:
            raise DriverError(f"unknown topic role {role!r}; known roles: {', '.join(DEFAULT_TOPICS)}")
        if val is None:
            if role in REQUIRED_ROLES:
                raise DriverError(f"topic role {role!r} is required and cannot be disabled")
            topics[role] = ()
        elif isinstance(val, str):
            topics[role] = (val,)
        else:
            topics[role] = tuple(val)
    return topics


# --------------------------------------------------------------------------- the driver
class MCAPReplayDriver(Driver):
    """Replays colour, depth and camera_info (plus odom, cmd_vel, ground truth) of a recording.

    ``rate``: 1.0 = recorded speed, 2.0 = twice as fast, 0 or None = as fast
    as possible.  ``loop``: start again at the end (stamps keep increasing;
    ``extras["recorded_stamp_ns"]`` holds the recorded one).  ``start_offset``:
    seconds after the first frame's stamp to begin at (on every pass).
    ``topics``: overrides of :data:`DEFAULT_TOPICS` (role -> topic or list of
    candidate topics; ``None`` disables an optional role).
    """

    finite = True

    def __init__(
        self,
        path: str | os.PathLike | None = None,
        rate: Optional[float] = 1.0,
        loop: bool = False,
        start_offset: float = 0.0,
        topics: Optional[dict] = None,
    ):
        self.path = os.fspath(path) if path is not None else None
        if rate is not None and (isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate >= 0
                                 or rate == float("inf")):
            raise DriverError(f"replay rate must be >= 0 (0 or None = as fast as possible), got {rate!r}")
        if start_offset is None or not start_offset >= 0 or start_offset == float("inf"):
            raise DriverError(f"start_offset must be >= 0 seconds, got {start_offset!r}")
        self.rate = float(rate) if rate else 0.0
        self.loop = bool(loop)
        self.start_offset = float(start_offset)
        self._topic_candidates = _resolve_topics(topics)
        self.topics: dict[str, Optional[str]] = {}
        self._is_open = False
        self._started = False
        self._mode: Optional[VideoMode] = None
        self._intrinsics: Optional[CameraIntrinsics] = None
        self._gen: Optional[Iterator] = None
        self._held: Optional[Frame] = None
        self.frames_read = 0
        self.problems: list[_Problem] = []

    # ---- open / modes
    def open(self, device_id: str | None = None) -> None:
        if self._is_open and (device_id is None or os.fspath(device_id) == self.path):
            return  # already open (``with`` opened it)
        if device_id is not None:
            self.path = os.fspath(device_id)
        if not self.path:
            raise DriverError("MCAPReplayDriver needs the path of a recording (.mcap)")
        if not os.path.isfile(self.path):
            if os.path.exists(self.path) and not os.path.isdir(self.path):
                raise DriverError(f"recording {self.path} is not a regular file (a pipe?); replay reads a seekable "
                                  f"file (copy it to a file first)")
            raise DriverError(f"recording {self.path} does not exist (or is not a file)")
        present = self._topics_in_file()
        chosen: dict[str, Optional[str]] = {}
        missing = []
        for role, cands in self._topic_candidates.items():
            hit = next((t for t in cands if t in present), None)
            chosen[role] = hit
            if hit is None and role in REQUIRED_ROLES:
                missing.append(f"{role} ({' or '.join(cands)})")
        if missing:
            damage = f" (it is damaged: {self._scan_problem.text})" if self._scan_problem is not None else ""
            raise DriverError(
                f"recording {self.path} lacks required topic(s): {'; '.join(missing)}. "
                f"Topics in the file: {', '.join(sorted(present)) or 'none'}{damage}"
            )
        for role, topic in chosen.items():
            schema = present.get(topic) if topic else None
            if schema is not None and schema not in ROLE_SCHEMAS[role]:
                raise DriverError(f"recording {self.path}: topic {topic} ({role}) carries {schema!r} messages; "
                                  f"expected {' or '.join(ROLE_SCHEMAS[role])}")
        self.topics = chosen
        self.problems = []
        self._probe_first_frame()
        self._is_open = True
        log.info("opened recording %s: %s, topics %s", self.path, self._mode, chosen)

    def _topics_in_file(self) -> dict[str, Optional[str]]:
        """topic -> schema name, from the summary when there is one, else by scanning until the required roles
        are found."""
        def names(scanner):
            return {ch.topic: getattr(scanner.schemas.get(ch.schema_id), "name", None)
                    for ch in scanner.channels.values()}

        self._scan_problem = None
        summary = recording_summary(self.path)
        if summary is not None and summary.channels:
            return names(summary)
        scanner = _RecordScanner(self.path, topics=set())
        want = [set(c) for r, c in self._topic_candidates.items() if r in REQUIRED_ROLES]
        self._scan_problem = None
        for item in scanner.scan():
            present = {ch.topic for ch in scanner.channels.values()}
            if isinstance(item, _Problem):
                self._scan_problem = self._scan_problem or item
                if item.stop and not present:
                    raise DriverError(f"recording {self.path} {item.text}")
            if all(w & present for w in want):
                break
        return names(scanner)

    def _probe_first_frame(self) -> None:
        """Decode the first frame to learn its mode and fail early on an unsupported encoding."""
        first = None
        second_stamp = None
        problem = None
        for item in self._frames_once(probe=True):
            if isinstance(item, _Problem):
                problem = problem or item
                if item.stop:
                    break
                continue
            if first is None:
                first = item
            else:
                second_stamp = item.stamp_ns
                break
        if first is None:
            if problem is not None:
                raise DriverError(f"recording {self.path} {problem.text}; no intact frame before it")
            raise DriverError(
                f"recording {self.path} has no frame: no colour on {self.topics['color']} and depth on "
                f"{self.topics['depth']} with the same header stamp"
            )
        h, w = first.color.shape[:2]
        fps = 30
        if second_stamp is not None and second_stamp > first.stamp_ns:
            fps = max(1, min(1000, int(round(1e9 / (second_stamp - first.stamp_ns)))))
        self._mode = VideoMode(w, h, fps, "rgb8")
        self._period_ns = int(round(1e9 / fps))

    def video_modes(self) -> list[VideoMode]:
        self._require_open()
        return [self._mode]

    def start(self, mode: VideoMode | str | None = None) -> None:
        self._require_open()
        if mode is not None:
            want = VideoMode.parse(mode)
            if (want.width, want.height) != (self._mode.width, self._mode.height):
                raise DriverError(
                    f"recording {self.path} is {self._mode}; cannot replay it in mode {want} "
                    f"(supported: {self._mode})"
                )
        self._gen = self._frames_paced()
        self._held = None
        self._started = True

    def _require_open(self):
        if not self._is_open:
            raise DriverError(f"MCAPReplayDriver({self.path!r}) is not open; call open() first")

    # ---- reading
    def read(self, timeout: float | None = None) -> Optional[Frame]:
        """The next frame (at its due time when ``rate`` > 0), or None at the end.

        A damaged or cut recording ends after its last intact frame (the
        problems are in :attr:`problems`). Raises :class:`DriverTimeout` when
        the next frame is due later than ``timeout`` seconds (it is kept for
        the next call).
        """
        self._require_open()
        if not self._started:
            self.start()
        if self._held is not None:
            frame, due = self._held
        else:
            nxt = next(self._gen, None)
            if nxt is None:
                return None
            frame, due = nxt
        if not self._wait_until(due, timeout):
            self._held = (frame, due)
            raise DriverTimeout(f"recording {self.path}: next frame is due later than the {timeout} s timeout")
        self._held = None
        return frame

    @staticmethod
    def _wait_until(due: Optional[float], timeout: Optional[float]) -> bool:
        if due is None:
            return True
        delay = due - time.monotonic()
        if delay <= 0:
            return True
        if timeout is not None and delay > timeout:
            time.sleep(max(0.0, timeout))
            return False
        time.sleep(delay)
        return True

    @property
    def damaged_chunks(self) -> int:
        """Chunks (or records) of the recording that could not be read and were skipped."""
        return sum(1 for p in self.problems if p.kind in ("chunk", "record"))

    @property
    def truncated(self) -> bool:
        """Whether the recording ends without its data-end record (cut short)."""
        return any(p.kind == "truncated" for p in self.problems)

    def _report(self, item: _Problem) -> None:
        """Log a problem of the first pass once (frames: the first few, then a count at the end)."""
        self.problems.append(item)
        if item.kind == "frame":
            n = sum(1 for p in self.problems if p.kind == "frame")
            if n > _MAX_FRAME_WARNINGS:
                return
            if n == _MAX_FRAME_WARNINGS:
                item = _Problem(item.offset, item.text + " (further bad frames are only counted)", item.stop,
                                item.kind)
        log.warning("recording %s %s", self.path, item.text)

    def _frames_paced(self) -> Iterator[tuple[Frame, Optional[float]]]:
        wall0 = None
        stamp0 = None
        seq = 0
        loop_index = 0
        stamp_shift = 0
        while True:
            first_stamp = last_stamp = None
            for item in self._frames_once():
                if isinstance(item, _Problem):
                    if loop_index == 0:
                        self._report(item)
                    continue
                frame = item
                rec_stamp = frame.stamp_ns
                first_stamp = rec_stamp if first_stamp is None else first_stamp
                last_stamp = rec_stamp
                frame.stamp_ns = rec_stamp + stamp_shift
                frame.seq = seq
                if self.loop:
                    frame.extras["loop"] = loop_index
                    frame.extras["recorded_stamp_ns"] = rec_stamp
                seq += 1
                due = None
                if self.rate > 0:
                    if wall0 is None:
                        wall0, stamp0 = time.monotonic(), frame.stamp_ns
                    due = wall0 + (frame.stamp_ns - stamp0) * 1e-9 / self.rate
                self.frames_read += 1
                yield frame, due
            if loop_index == 0:
                bad = sum(1 for p in self.problems if p.kind == "frame")
                if bad > _MAX_FRAME_WARNINGS:
                    log.warning("recording %s: %d frame(s) in all could not be decoded and were skipped",
                                self.path, bad)
            if not self.loop or first_stamp is None:
                return
            stamp_shift += (last_stamp - first_stamp) + self._period_ns
            loop_index += 1

    def _frames_once(self, probe: bool = False) -> Iterator[object]:
        """One pass over the file: Frames (seq/due unset) and _Problems, in order."""
        roles = self.topics
        wanted = {t for t in roles.values() if t}
        scanner = _RecordScanner(self.path, topics=wanted)
        sync = _Synchronizer(roles)
        begin = None  # first stamp to emit (first frame + start_offset)
        offset_ns = int(round(self.start_offset * 1e9))

        def emit(ready: list[_Ready]):
            nonlocal begin
            for r in ready:
                if begin is None:
                    begin = r.stamp + offset_ns
                if r.stamp < begin:
                    continue
                try:
                    yield self._make_frame(r)
                except DriverError as exc:
                    if probe:  # the first frame decides the mode: an unsupported encoding stops here
                        raise
                    yield _Problem(r.color.offset, f"frame at stamp {r.stamp} skipped: "
                                   f"{str(exc).split(': ', 1)[-1]}", False, "frame")

        try:
            for item in scanner.scan():
                if isinstance(item, _Problem):
                    if item.stop:
                        yield from emit(sync.ready(flush=True))
                    yield item
                    if item.stop:
                        return
                    continue
                sync.add(item)
                yield from emit(sync.ready())
            yield from emit(sync.ready(flush=True))
        finally:
            if sync.unmatched and not probe:
                log.warning("recording %s: %d colour/depth message(s) had no partner with the same stamp",
                            self.path, sync.unmatched)
            if sync.truth_errors and not probe:
                log.warning("recording %s: %d ground-truth message(s) were not JSON with stamp_ns",
                            self.path, sync.truth_errors)
            if sync.bad_messages and not probe:
                log.warning("recording %s: %d message(s) lacked the fields of their role and were skipped",
                            self.path, sync.bad_messages)

    def _make_frame(self, r: _Ready) -> Frame:
        try:
            color = ros_images.decode_color(r.color.decoded)
        except ros_images.ImageDecodeError as exc:
            raise DriverError(
                f"recording {self.path}: colour message on {r.color.topic} (record at byte offset "
                f"{r.color.offset}) cannot be decoded: {exc}"
            ) from None
        try:
            depth = ros_images.decode_depth(r.depth.decoded)
        except ros_images.ImageDecodeError as exc:
            raise DriverError(
                f"recording {self.path}: depth message on {r.depth.topic} (record at byte offset "
                f"{r.depth.offset}) cannot be decoded: {exc}"
            ) from None
        if depth.shape != color.shape[:2]:
            raise DriverError(
                f"recording {self.path}: depth {depth.shape[1]}x{depth.shape[0]} and colour "
                f"{color.shape[1]}x{color.shape[0]} differ at stamp {r.stamp} (record at byte offset "
                f"{r.depth.offset}); depth must be registered to colour"
            )
        h, w = depth.shape
        if r.info is not None:
            intr = ros_images.intrinsics_from_camera_info(r.info, w, h)
        else:
            intr = CameraIntrinsics.xtion(w, h)
        extras = {}
        if r.cmd_vel is not None:
            extras["cmd_vel"] = r.cmd_vel
        frame = Frame(color=color, depth=depth, stamp_ns=r.stamp, seq=0, intrinsics=intr,
                      odom_heading=r.odom_heading, truth=r.truth, extras=extras)
        return frame

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()
        self._gen = None
        self._held = None
        self._started = False
        self._is_open = False

    def __repr__(self) -> str:
        return f"MCAPReplayDriver({self.path!r}, rate={self.rate}, loop={self.loop}, start_offset={self.start_offset})"
