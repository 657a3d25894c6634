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
import logging
import os
import struct
import zlib
from typing import Iterator, Optional

from semloc.drivers.base import DriverError
from semloc.drivers.recording import (DEFAULT_TOPICS, MAX_LOOKAHEAD, REQUIRED_ROLES, ROLE_SCHEMAS,  # noqa: F401 (re-exported)
                                      Problem, RecordingDriver, RecordMessage, Synchronizer,
                                      resolve_topics)

# the names this module had before the shared parts moved to semloc.drivers.recording
_Problem, _Msg, _Synchronizer, _resolve_topics, _MAX_LOOKAHEAD = (Problem, RecordMessage, Synchronizer,
                                                                  resolve_topics, MAX_LOOKAHEAD)

log = logging.getLogger("semloc.drivers")

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_CHUNK_INDEX, _OP_STATISTICS, _OP_DATA_END = 0x08, 0x0B, 0x0F
_KNOWN_OPCODES = set(range(0x01, 0x10))
#: Bounds of what the reader inflates or holds (docs/reliability.md).
MAX_CHUNK_BYTES = 512 << 20
MAX_RECORD_BYTES = 1 << 30
MAX_SUMMARY_BYTES = 64 << 20


# --------------------------------------------------------------------------- file framing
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


# --------------------------------------------------------------------------- the driver
class MCAPReplayDriver(RecordingDriver):
    """Replays an MCAP recording (ROS 1 profile); see :class:`semloc.drivers.recording.RecordingDriver`
    for ``rate``, ``loop``, ``start_offset``, ``topics``, ``skip_late`` and the damaged-file rule."""

    kind = "MCAP recording"
    suffix = ".mcap"

    def _scan(self, topics: set[str]) -> Iterator[object]:
        return _RecordScanner(self.path, topics=topics).scan()

    def _topics_in_file(self) -> dict[str, Optional[str]]:
        """topic -> schema name, from the summary when there is one, else by scanning until the required roles
        are found."""
        def names(scanner):
            return {ch.topic: getattr(scanner.schemas.get(ch.schema_id), "name", None)
                    for ch in scanner.channels.values()}

        summary = recording_summary(self.path)
        if summary is not None and summary.channels:
            return names(summary)
        scanner = _RecordScanner(self.path, topics=set())
        self._scan_for_topics(scanner.scan(), lambda: {ch.topic for ch in scanner.channels.values()})
        return names(scanner)

    def frame_count(self) -> Optional[int]:
        summary = recording_summary(self.path)
        if summary is None or not summary.message_counts:
            return None
        color = self.topics.get("color") if self.topics else None
        for cid, ch in summary.channels.items():
            if (ch.topic == color) if color else ch.topic.startswith("/camera/rgb/image_raw"):
                return int(summary.message_counts.get(cid, 0)) or None
        return None
