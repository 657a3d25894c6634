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
``mcap.reader.make_reader``), so that a truncated or corrupt file yields every
intact frame and then a :class:`DriverError` naming the file and the byte
offset of the first bad record.  A corrupt chunk whose record framing is
intact is skipped and reading goes on; a broken framing or a truncation
ends the stream.
"""
from __future__ import annotations

import bisect
import io
import json
import logging
import os
import struct
import time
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

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_DATA_END = 0x0F
_KNOWN_OPCODES = set(range(0x01, 0x10))
#: Complete frames held back waiting for their ground truth / camera_info / odom.
_MAX_LOOKAHEAD = 8


# --------------------------------------------------------------------------- file framing
@dataclass
class _Problem:
    offset: int
    text: str
    fatal: bool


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


class _RecordScanner:
    """Walks an MCAP file record by record and yields decoded messages of chosen topics.

    Problems (truncation, corruption) are yielded as :class:`_Problem`; after a
    fatal one the scan ends.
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

        try:
            size = os.path.getsize(self.path)
            f = open(self.path, "rb")
        except OSError as exc:
            raise DriverError(f"cannot open recording {self.path}: {exc.strerror or exc}") from None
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

    def add(self, m: _Msg) -> None:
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
            except (ValueError, KeyError, TypeError):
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
        if rate is not None and (not isinstance(rate, (int, float)) or rate < 0):
            raise DriverError(f"replay rate must be >= 0 (0 or None = as fast as possible), got {rate!r}")
        if start_offset is None or start_offset < 0:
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
            raise DriverError(
                f"recording {self.path} lacks required topic(s): {'; '.join(missing)}. "
                f"Topics in the file: {', '.join(sorted(present)) or 'none'}"
            )
        self.topics = chosen
        self._probe_first_frame()
        self._is_open = True
        log.info("opened recording %s: %s, topics %s", self.path, self._mode, chosen)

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
            if isinstance(item, _Problem) and item.fatal and not present:
                raise DriverError(f"recording {self.path} {item.text}")
            if all(w & present for w in want):
                break
        return {ch.topic for ch in scanner.channels.values()}

    def _probe_first_frame(self) -> None:
        """Decode the first frame to learn its mode and fail early on an unsupported encoding."""
        first = None
        second_stamp = None
        problem = None
        for item in self._frames_once(probe=True):
            if isinstance(item, _Problem):
                problem = item
                if item.fatal:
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
            fps = max(1, int(round(1e9 / (second_stamp - first.stamp_ns))))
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

        Raises :class:`DriverError` after the last intact frame of a
        truncated/corrupt file, :class:`DriverTimeout` when the next frame is
        due later than ``timeout`` seconds (it is kept for the next call).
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

    def _frames_paced(self) -> Iterator[tuple[Frame, Optional[float]]]:
        wall0 = None
        stamp0 = None
        seq = 0
        loop_index = 0
        stamp_shift = 0
        errors: list[_Problem] = []
        while True:
            first_stamp = last_stamp = None
            for item in self._frames_once():
                if isinstance(item, _Problem):
                    if loop_index == 0:
                        errors.append(item)
                        self.problems.append(item)
                        log.warning("recording %s %s", self.path, item.text)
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
            if errors:
                first = errors[0]
                more = f" ({len(errors) - 1} further problem(s) after it)" if len(errors) > 1 else ""
                raise DriverError(
                    f"recording {self.path} {first.text}{more}; {self.frames_read} intact frame(s) were read"
                )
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
                yield self._make_frame(r)

        try:
            for item in scanner.scan():
                if isinstance(item, _Problem):
                    if item.fatal:
                        yield from emit(sync.ready(flush=True))
                    yield item
                    if item.fatal:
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
