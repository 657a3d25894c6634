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

Colour and depth with the identical header stamp form one frame (frame
assembly, pacing and the damaged-file rule are shared with the rosbag driver
in :mod:`semloc.drivers.recording`).  Records are
read in file order by a small framing loop of our own (not
``mcap.reader.make_reader``), so that a truncated or corrupt file yields every
intact frame and then a :class:`DriverError` naming the file and the byte
offset of the first bad record.  A corrupt chunk whose record framing is
intact is skipped and reading goes on; a broken framing or a truncation
ends the stream.
"""
from __future__ import annotations

import io
import logging
import os
import struct
from typing import Iterator, Optional

from semloc.drivers.base import DriverError
from semloc.drivers.recording import (DEFAULT_TOPICS, MAX_LOOKAHEAD, REQUIRED_ROLES,  # noqa: F401 (re-exported)
                                      Problem, RecordingDriver, RecordMessage, Synchronizer, open_recording_file,
                                      resolve_topics)

# the names this module had before the shared parts moved to semloc.drivers.recording
_Problem, _Msg, _Synchronizer, _resolve_topics, _MAX_LOOKAHEAD = (Problem, RecordMessage, Synchronizer,
                                                                  resolve_topics, MAX_LOOKAHEAD)

log = logging.getLogger("semloc.drivers")

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_DATA_END = 0x0F
_KNOWN_OPCODES = set(range(0x01, 0x10))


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


class _RecordScanner:
    """Walks an MCAP file record by record and yields decoded messages of chosen topics.

    Problems (truncation, corruption) are yielded as :class:`_Problem`; after one
    with ``stop`` the scan ends.
    """

    def __init__(self, path: str, topics: Optional[set[str]] = None):
        self.path = path
        self.topics = topics
        self.schemas: dict[int, object] = {}
        self.channels: dict[int, object] = {}
        self._decoders: dict[int, object] = {}
        self.header_profile: Optional[str] = None

    # -- helpers
    def _decoder(self, channel_id: int):
        dec = self._decoders.get(channel_id)
        if dec is None:
            ch = self.channels[channel_id]
            schema = self.schemas.get(ch.schema_id)
            dec = _decoder_for(ch.message_encoding, schema)
            if dec is None:
                enc = getattr(schema, "encoding", None)
                raise DriverError(
                    f"recording {self.path}: topic {ch.topic} has message encoding {ch.message_encoding!r} "
                    f"and schema encoding {enc!r}; this driver reads ROS 1 recordings ('ros1' / 'ros1msg')"
                )
            self._decoders[channel_id] = dec
        return dec

    def _records_in_chunk(self, content: bytes):
        from mcap.data_stream import ReadDataStream
        from mcap.records import Chunk
        from mcap.stream_reader import breakup_chunk

        chunk = Chunk.read(ReadDataStream(io.BytesIO(content)))
        return breakup_chunk(chunk, validate_crc=True)

    def _handle(self, rec, offset: int):
        from mcap.records import Channel, Message, Schema

        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self.channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = self.channels.get(rec.channel_id)
            if ch is None:
                raise ValueError(f"message on unknown channel id {rec.channel_id}")
            if self.topics is not None and ch.topic not in self.topics:
                return None
            decoded = self._decoder(rec.channel_id)(rec.data)
            return _Msg(ch.topic, offset, rec.log_time, decoded)
        return None

    def scan(self) -> Iterator[object]:
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Header, Message, Schema

        f, size = open_recording_file(self.path)
        with f:
            magic = f.read(8)
            if magic != _MAGIC:
                if len(magic) < 8 and _MAGIC.startswith(magic):
                    yield _Problem(0, f"is truncated at byte {len(magic)} (inside the MCAP magic)", True)
                else:
                    yield _Problem(0, "is not an MCAP file (bad magic at byte offset 0)", True)
                return
            pos = 8
            while True:
                head = f.read(9)
                if len(head) < 9:
                    yield _Problem(
                        pos,
                        f"is truncated at byte offset {pos + len(head)} (file size {size}): it ends without "
                        f"the data-end record (record framing stops at offset {pos})",
                        True,
                    )
                    return
                opcode, length = struct.unpack("<BQ", head)
                if opcode not in _KNOWN_OPCODES and opcode < 0x80:
                    yield _Problem(pos, f"is corrupt at byte offset {pos}: unknown record opcode 0x{opcode:02x}", True)
                    return
                if pos + 9 + length > size:
                    yield _Problem(
                        pos,
                        f"is truncated or corrupt at byte offset {pos}: the record there (opcode 0x{opcode:02x}) "
                        f"claims {length} bytes but only {size - pos - 9} remain (file size {size})",
                        True,
                    )
                    return
                if opcode in (_OP_DATA_END, _OP_FOOTER):
                    return  # the summary section follows; messages are all read
                if opcode in (_OP_CHUNK, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_HEADER):
                    content = f.read(length)
                    try:
                        if opcode == _OP_CHUNK:
                            records = self._records_in_chunk(content)
                        else:
                            stream = ReadDataStream(io.BytesIO(content))
                            if opcode == _OP_HEADER:
                                self.header_profile = Header.read(stream).profile
                                records = []
                            elif opcode == _OP_SCHEMA:
                                records = [Schema.read(stream)]
                            elif opcode == _OP_CHANNEL:
                                records = [Channel.read(stream)]
                            else:
                                records = [Message.read(stream, length)]
                        out = []
                        for rec in records:
                            m = self._handle(rec, pos)
                            if m is not None:
                                out.append(m)
                    except DriverError:
                        raise
                    except Exception as exc:  # corrupt content, framing intact: skip the record
                        what = "chunk" if opcode == _OP_CHUNK else f"record (opcode 0x{opcode:02x})"
                        yield _Problem(
                            pos, f"is corrupt at byte offset {pos}: {what} of {length} bytes unreadable "
                            f"({type(exc).__name__}: {exc})", False,
                        )
                    else:
                        yield from out
                else:
                    f.seek(length, os.SEEK_CUR)
                pos += 9 + length


# --------------------------------------------------------------------------- the driver
class MCAPReplayDriver(RecordingDriver):
    """Replays an MCAP recording (ROS 1 profile); see :class:`semloc.drivers.recording.RecordingDriver`
    for ``rate``, ``loop``, ``start_offset`` and ``topics``."""

    kind = "MCAP recording"
    suffix = ".mcap"

    def _scan(self, topics: set[str]) -> Iterator[object]:
        return _RecordScanner(self.path, topics=topics).scan()

    def frame_count(self) -> Optional[int]:
        try:
            from mcap.reader import make_reader

            with open(self.path, "rb") as fh:
                summary = make_reader(fh).get_summary()
            if summary is None or summary.statistics is None:
                return None
            counts = summary.statistics.channel_message_counts
            color = self.topics.get("color") if self.topics else None
            for cid, ch in summary.channels.items():
                if (ch.topic == color) if color else ch.topic.startswith("/camera/rgb/image_raw"):
                    return int(counts.get(cid, 0)) or None
        except Exception:  # a damaged summary: the progress bar just has no total
            return None
        return None

    def _topics_in_file(self) -> set[str]:
        """Topics from the summary when there is one, else by scanning until the required roles are found."""
        try:
            from mcap.reader import make_reader

            with open(self.path, "rb") as f:
                summary = make_reader(f).get_summary()
            if summary is not None and summary.channels:
                return {c.topic for c in summary.channels.values()}
        except Exception:  # truncated/corrupt summary: fall back to a scan
            pass
        present: set[str] = set()
        scanner = _RecordScanner(self.path, topics=set())
        want = [set(c) for r, c in self._topic_candidates.items() if r in REQUIRED_ROLES]
        for item in scanner.scan():
            present = {ch.topic for ch in scanner.channels.values()}
            if isinstance(item, _Problem) and item.stop and not present:
                raise DriverError(f"recording {self.path} {item.text}")
            if all(w & present for w in want):
                break
        return {ch.topic for ch in scanner.channels.values()}
