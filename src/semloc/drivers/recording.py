"""What every recording replay driver shares: topics, frame assembly by stamp, pacing.

A recording of ROS 1 messages — an MCAP file (:mod:`semloc.drivers.mcap_replay`)
or a rosbag (:mod:`semloc.drivers.bag_replay`) — is replayed the same way;
the two drivers differ only in how they find the topics in the file and how
they read its messages.  A subclass of :class:`RecordingDriver` implements

* ``_topics_in_file() -> set[str]``: the topics the file holds;
* ``_scan(topics) -> Iterator[RecordMessage | Problem]``: the messages of
  those topics in file order, decoded into duck-typed ROS messages, and the
  problems met on the way (one with ``stop`` ends the scan);
* optionally ``frame_count() -> int | None`` (for progress bars).

Everything else is here: choosing the topic of each role (:data:`DEFAULT_TOPICS`),
pairing colour and depth by identical header stamp and attaching camera_info,
odometry, cmd_vel and ground truth (:class:`Synchronizer`), decoding the
images (:mod:`semloc.drivers.ros_images`, the one converter), pacing at the
recorded rate, looping, the start offset, and the rule for damaged files:
every intact frame is yielded and the stream ends normally; each problem
(file, byte offset, kind) is logged once and kept in ``problems``
(``damaged_chunks``, ``truncated``); a frame that does not decode is skipped
and counted; only a file with no intact frame at all is a :class:`DriverError`.
"""
from __future__ import annotations

import abc
import bisect
import json
import logging
import os
import time
from collections import deque
from dataclasses import dataclass
from typing import Iterator, Optional

from semloc.drivers import ros_images
from semloc.drivers.base import CameraIntrinsics, Driver, DriverError, DriverTimeout, Frame, VideoMode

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
    "truth": ("/semloc/ground_truth", "/ground_truth"),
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
#: Complete frames held back waiting for their ground truth / camera_info / odom.
MAX_LOOKAHEAD = 16
#: ... and for at most this much of the recording's time (ns) after their stamp.
SIDE_LAG_NS = 1_000_000_000


@dataclass
class Problem:
    """Damage met while reading a file: byte offset, text (continues "recording X ..."); ``stop``: the scan
    ends there (nothing after it can be read); ``kind``: "truncated", "chunk", "record", "message"."""

    offset: int
    text: str
    stop: bool
    kind: str = "record"


@dataclass
class RecordMessage:
    """One decoded message of a recording."""

    topic: str
    offset: int  # byte offset of the record (chunk) holding the message
    log_time: int
    decoded: object


# --------------------------------------------------------------------------- synchronisation
@dataclass
class _Pending:
    stamp: int
    color: Optional[RecordMessage] = None
    depth: Optional[RecordMessage] = None

    @property
    def complete(self) -> bool:
        return self.color is not None and self.depth is not None


@dataclass
class _Ready:
    stamp: int
    color: RecordMessage
    depth: RecordMessage
    info: object
    odom: Optional[ros_images.OdomPose]
    truth: Optional[dict]
    cmd_vel: Optional[tuple]


class Synchronizer:
    """Pairs colour and depth by identical header stamp; attaches the side channels.

    A complete frame is released as soon as its side channels are in: the
    ground truth and camera_info of its stamp, and an odometry message at or
    after its stamp (so the latest one at or before it is known) — for each
    role the file has.  In a recording of a live graph (``rosbag record``)
    these topics arrive on separate connections and may follow the images
    by a few frames.  A frame whose side channels do not come is released
    once messages ``SIDE_LAG_NS`` later have been read, when more than
    ``MAX_LOOKAHEAD`` frames are waiting, or at the end of the file.
    Odometry: the latest message at or before the frame's stamp (heading and
    position).
    """

    def __init__(self, roles: dict[str, Optional[str]]):
        self.roles = {topic: role for role, topic in roles.items() if topic}
        self.pending: dict[int, _Pending] = {}
        self.info_by_stamp: dict[int, object] = {}
        self.latest_info = None
        self.odom_stamps: list[int] = []  # appended in file order
        self.odom_poses: list[ros_images.OdomPose] = []
        self.odom_sorted = True
        self._odom_max = -1
        self.cmd_vel: deque = deque(maxlen=4096)  # (log_time, (vx, wz))
        self.truth: dict[int, dict] = {}
        self.watermark = -1
        self.unmatched = 0
        self.truth_errors = 0
        self.odom_errors = 0
        self.bad_messages = 0

    def add(self, m: RecordMessage) -> None:
        try:
            self._add(m)
        except (AttributeError, TypeError, ValueError, OverflowError):  # a message without its role's fields
            self.bad_messages += 1

    def _add(self, m: RecordMessage) -> None:
        role = self.roles.get(m.topic)
        msg = m.decoded
        if role is None:
            return
        if role == "cmd_vel":
            try:
                self.cmd_vel.append((m.log_time, (float(msg.linear.x), float(msg.angular.z))))
            except (AttributeError, TypeError, ValueError):
                pass
            return
        if role == "truth":
            try:
                d = json.loads(msg.data)
                st = int(d["stamp_ns"])
            except (ValueError, KeyError, TypeError, AttributeError, OverflowError, RecursionError):
                self.truth_errors += 1
                return
            self.truth[st] = d
        else:
            try:
                st = ros_images.stamp_ns(msg.header)
            except (ros_images.BadMessage, AttributeError):
                return
            if role in ("color", "depth"):
                p = self.pending.get(st)
                if p is None:
                    p = self.pending[st] = _Pending(st)
                setattr(p, role, m)
            elif role == "camera_info":
                self.info_by_stamp[st] = msg
                self.latest_info = msg
            elif role == "odom":
                try:
                    pose = ros_images.odometry_pose(msg)
                except (ros_images.BadMessage, AttributeError):
                    self.odom_errors += 1
                    return
                if self.odom_stamps and st < self.odom_stamps[-1]:
                    self.odom_sorted = False
                self._odom_max = max(self._odom_max, st)
                self.odom_stamps.append(st)
                self.odom_poses.append(pose)
                if len(self.odom_stamps) > 8192:
                    del self.odom_stamps[:4096], self.odom_poses[:4096]
        self.watermark = max(self.watermark, st)

    def _sides_in(self, st: int) -> bool:
        """Every side channel of the frame at ``st`` that the file has is known."""
        roles = set(self.roles.values())
        if "truth" in roles and st not in self.truth:
            return False
        if "camera_info" in roles and st not in self.info_by_stamp:
            return False
        if "odom" in roles and self._odom_max < st:
            return False
        return True

    def _odom_at(self, st: int) -> Optional[ros_images.OdomPose]:
        if not self.odom_stamps:
            return None
        if self.odom_sorted:
            i = bisect.bisect_right(self.odom_stamps, st) - 1
            return self.odom_poses[i] if i >= 0 else None
        # out-of-order odometry: the latest stamp at or before the frame
        best = max(((s, k) for k, s in enumerate(self.odom_stamps) if s <= st), default=None)
        return self.odom_poses[best[1]] if best else None

    def _release(self, p: _Pending) -> _Ready:
        st = p.stamp
        info = self.info_by_stamp.pop(st, None)
        if info is None:
            info = self.latest_info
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
        return _Ready(st, p.color, p.depth, info, self._odom_at(st), truth, cmd)

    def ready(self, flush: bool = False) -> list[_Ready]:
        out = []
        if not self.pending:
            return out
        stamps = sorted(self.pending)
        n_hold = sum(1 for s in stamps if self.pending[s].complete)
        for s in stamps:
            p = self.pending[s]
            if p.complete:
                if flush or n_hold > MAX_LOOKAHEAD or s < self.watermark - SIDE_LAG_NS or self._sides_in(s):
                    out.append(self._release(self.pending.pop(s)))
                    n_hold -= 1
                else:
                    break  # frames leave in stamp order
            elif flush or s < self.watermark - 2_000_000_000:
                # colour without depth (or vice versa) for two seconds: it will not come
                self.pending.pop(s)
                self.unmatched += 1
        return out


def resolve_topics(overrides: Optional[dict]) -> dict[str, tuple[str, ...]]:
    """:data:`DEFAULT_TOPICS` with the user's overrides (role -> topic, list of topics, or None)."""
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


def resolve_namespaced(candidates: dict[str, tuple[str, ...]], present: set[str], path: str) -> dict:
    """Default topics also match under one namespace (``/mobe/camera/rgb/image_raw`` for a recording of the
    running graph): when no default topic of a role is in the file, a topic that is one namespace level
    above one of them is taken; two such namespaces are an error naming both."""
    out = {}
    for role, cands in candidates.items():
        if cands != DEFAULT_TOPICS.get(role) or any(t in present for t in cands):
            out[role] = cands
            continue
        found = []
        for t in cands:
            hits = sorted(p for p in present if p.endswith(t) and p.count("/") == t.count("/") + 1)
            if len(hits) > 1:
                raise DriverError(f"recording {path}: {role} topic {t} is in several namespaces "
                                  f"({', '.join(hits)}); choose one with topics={{{role!r}: ...}}")
            found += hits
        out[role] = tuple(found) + cands
    return out


# --------------------------------------------------------------------------- the driver
class RecordingDriver(Driver):
    """Replays colour, depth and camera_info (plus odom, cmd_vel, ground truth) of a recording.

    ``rate``: 1.0 = recorded speed, 2.0 = twice as fast, 0 or None = as fast
    as possible.  ``loop``: start again at the end (stamps keep increasing;
    ``extras["recorded_stamp_ns"]`` holds the recorded one).  ``start_offset``:
    seconds after the first frame's stamp to begin at (on every pass).
    ``topics``: overrides of :data:`DEFAULT_TOPICS` (role -> topic or list of
    candidate topics; ``None`` disables an optional role).  ``skip_late``: at
    ``rate`` > 0, a frame already more than one frame period late when it is
    due (the consumer is slower than the recording) is skipped without being
    decoded, as a live camera drops frames nobody takes; counted in
    ``frames_skipped`` (and ``seq`` leaves a gap).
    """

    finite = True
    #: what the files are called in messages ("MCAP recording", "rosbag")
    kind = "recording"
    suffix = ""

    def __init__(
        self,
        path: str | os.PathLike | None = None,
        rate: Optional[float] = 1.0,
        loop: bool = False,
        start_offset: float = 0.0,
        topics: Optional[dict] = None,
        skip_late: bool = False,
    ):
        self.path = os.fspath(path) if path is not None else None
        self.skip_late = bool(skip_late)
        self.frames_skipped = 0
        if rate is not None and (isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate >= 0
                                 or rate == float("inf")):
            raise DriverError(f"replay rate must be >= 0 and finite (0 or None = as fast as possible), got {rate!r}")
        if (start_offset is None or isinstance(start_offset, bool) or not isinstance(start_offset, (int, float))
                or not 0 <= start_offset < float("inf")):
            raise DriverError(f"start_offset must be >= 0 seconds (and finite), got {start_offset!r}")
        self.rate = float(rate) if rate else 0.0
        self.loop = bool(loop)
        self.start_offset = float(start_offset)
        self._topic_candidates = resolve_topics(topics)
        self.topics: dict[str, Optional[str]] = {}
        self._is_open = False
        self._started = False
        self._mode: Optional[VideoMode] = None
        self._gen: Optional[Iterator] = None
        self._held = None
        self._period_ns = 33_333_333
        self.frames_read = 0
        self.problems: list[Problem] = []

    # ---- what a file format provides
    @abc.abstractmethod
    def _topics_in_file(self) -> set[str]:
        """The topics of the file (DriverError naming the file when it cannot be read at all)."""

    @abc.abstractmethod
    def _scan(self, topics: set[str]) -> Iterator[object]:
        """RecordMessage of ``topics`` and Problem items in file order (a Problem with ``stop`` ends it)."""

    def frame_count(self) -> Optional[int]:
        """Colour messages in the file when its index says so cheaply (progress bars), else None."""
        return None

    def messages(self, topics: Optional[set[str]] = None) -> Iterator[object]:
        """The decoded messages of ``topics`` (None: every topic) in file order, as :class:`RecordMessage`,
        and the :class:`Problem` items met on the way; the driver need not be open (room marks use this:
        :mod:`semloc.drivers.marks`)."""
        if not self.path:
            raise DriverError(f"{type(self).__name__} needs the path of a recording ({self.suffix})")
        return self._scan(None if topics is None else set(topics))

    def _scan_for_topics(self, items: Iterator[object], present) -> None:
        """Walk a topic-less scan (``items``) until every required role has a topic among ``present()``
        (default topics under a namespace count); the first problem is kept for the error that lists them."""
        want = [set(c) for r, c in self._topic_candidates.items() if r in REQUIRED_ROLES]
        for item in items:
            have = present()
            if isinstance(item, Problem):
                self._scan_problem = self._scan_problem or item
                if item.stop and not have:
                    raise DriverError(f"recording {self.path} {item.text}")
            if all(any(p == t or p.endswith(t) for p in have for t in w) for w in want):
                break

    # ---- open / modes
    def open(self, device_id: str | None = None) -> None:
        if self._is_open and (device_id is None or os.fspath(device_id) == self.path):
            return  # already open (``with`` opened it)
        if device_id is not None:
            self.path = os.fspath(device_id)
        if not self.path:
            raise DriverError(f"{type(self).__name__} needs the path of a recording ({self.suffix})")
        if not os.path.isfile(self.path):
            if os.path.exists(self.path) and not os.path.isdir(self.path):
                raise DriverError(f"recording {self.path} is not a regular file (a pipe?); replay reads a seekable "
                                  f"file (copy it to a file first)")
            raise DriverError(f"recording {self.path} does not exist (or is not a file)")
        self._scan_problem = None
        present = self._topics_in_file()
        if not isinstance(present, dict):
            present = dict.fromkeys(present)
        self._topic_candidates = resolve_namespaced(self._topic_candidates, present, self.path)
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
        log.info("opened %s %s: %s, topics %s", self.kind, self.path, self._mode, chosen)

    def _probe_first_frame(self) -> None:
        """Decode the first frame to learn its mode and fail early on an unsupported encoding."""
        first = None
        second_stamp = None
        problem = None
        for item in self._frames_once(probe=True):
            if isinstance(item, Problem):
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
            raise DriverError(f"{type(self).__name__}({self.path!r}) is not open; call open() first")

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
        """Whether the recording ends short (without its data-end record or index, or inside a record)."""
        return any(p.kind == "truncated" for p in self.problems)

    def _report(self, item: Problem) -> None:
        """Log a problem of the first pass once (frames: the first few, then a count at the end)."""
        self.problems.append(item)
        if item.kind == "frame":
            n = sum(1 for p in self.problems if p.kind == "frame")
            if n > _MAX_FRAME_WARNINGS:
                return
            if n == _MAX_FRAME_WARNINGS:
                item = Problem(item.offset, item.text + " (further bad frames are only counted)", item.stop,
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
            for item in self._frames_once(decode=False):
                if isinstance(item, Problem):
                    if loop_index == 0:
                        self._report(item)
                    continue
                rec_stamp = item.stamp
                first_stamp = rec_stamp if first_stamp is None else first_stamp
                last_stamp = rec_stamp
                stamp = rec_stamp + stamp_shift
                due = None
                if self.rate > 0:
                    if wall0 is None:
                        wall0, stamp0 = time.monotonic(), stamp
                    due = wall0 + (stamp - stamp0) * 1e-9 / self.rate
                    if self.skip_late and time.monotonic() - due > self._period_ns * 1e-9 / self.rate:
                        # more than a frame period late: a live camera would have dropped it (not decoded)
                        self.frames_skipped += 1
                        seq += 1
                        continue
                try:
                    frame = self._make_frame(item)
                except DriverError as exc:
                    if loop_index == 0:
                        self._report(Problem(item.color.offset, f"frame at stamp {item.stamp} skipped: "
                                             f"{str(exc).split(': ', 1)[-1]}", False, "frame"))
                    continue
                frame.stamp_ns = stamp
                frame.seq = seq
                if self.loop:
                    frame.extras["loop"] = loop_index
                    frame.extras["recorded_stamp_ns"] = rec_stamp
                seq += 1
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

    def _frames_once(self, probe: bool = False, decode: bool = True) -> Iterator[object]:
        """One pass over the file: Frames (seq/due unset; undecoded frames if not ``decode``) and Problems."""
        roles = self.topics
        wanted = {t for t in roles.values() if t}
        sync = Synchronizer(roles)
        begin = None  # first stamp to emit (first frame + start_offset)
        offset_ns = int(round(self.start_offset * 1e9))

        def emit(ready: list[_Ready]):
            nonlocal begin
            for r in ready:
                if begin is None:
                    begin = r.stamp + offset_ns
                if r.stamp < begin:
                    continue
                if not decode:
                    yield r
                    continue
                try:
                    yield self._make_frame(r)
                except DriverError as exc:
                    if probe:  # the first frame decides the mode: an unsupported encoding stops here
                        raise
                    yield Problem(r.color.offset, f"frame at stamp {r.stamp} skipped: "
                                  f"{str(exc).split(': ', 1)[-1]}", False, "frame")

        try:
            for item in self._scan(wanted):
                if isinstance(item, Problem):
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
            if not probe:
                for n, what in ((sync.unmatched, "colour/depth message(s) had no partner with the same stamp"),
                                (sync.truth_errors, "ground-truth message(s) were not JSON with stamp_ns"),
                                (sync.odom_errors, "odometry message(s) had a non-finite pose or no rotation"),
                                (sync.bad_messages, "message(s) lacked the fields of their role and were skipped")):
                    if n:
                        log.warning("recording %s: %d %s", self.path, n, what)

    def _decode(self, what: str, m: RecordMessage, decode):
        try:
            return decode(m.decoded)
        except ros_images.BadMessage as exc:
            raise DriverError(f"recording {self.path}: {what} message on {m.topic} (record at byte offset "
                              f"{m.offset}) cannot be decoded: {exc}") from None

    def _make_frame(self, r: _Ready) -> Frame:
        color = self._decode("colour", r.color, ros_images.decode_color)
        depth = self._decode("depth", r.depth, ros_images.decode_depth)
        if depth.shape != color.shape[:2]:
            raise DriverError(
                f"recording {self.path}: depth {depth.shape[1]}x{depth.shape[0]} and colour "
                f"{color.shape[1]}x{color.shape[0]} differ at stamp {r.stamp} (record at byte offset "
                f"{r.depth.offset}); depth must be registered to colour"
            )
        h, w = depth.shape
        intr = None
        if r.info is not None:
            try:
                intr = ros_images.intrinsics_from_camera_info(r.info, w, h)
            except ros_images.BadMessage as exc:
                log.warning("recording %s: camera_info at stamp %d unusable (%s); nominal intrinsics",
                            self.path, r.stamp, exc)
        if intr is None:
            intr = CameraIntrinsics.xtion(w, h)
        extras = {}
        if r.cmd_vel is not None:
            extras["cmd_vel"] = r.cmd_vel
        odom = r.odom
        return Frame(color=color, depth=depth, stamp_ns=r.stamp, seq=0, intrinsics=intr,
                     odom_heading=odom.heading if odom else None, truth=r.truth, extras=extras,
                     odom_xy=(odom.x, odom.y) if odom else None)

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()
        self._gen = None
        self._held = None
        self._started = False
        self._is_open = False

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self.path!r}, rate={self.rate}, loop={self.loop}, "
                f"start_offset={self.start_offset})")


# --------------------------------------------------------------------------- which driver for a file
MCAP_MAGIC = b"\x89MCAP0\r\n"
BAG_MAGIC = b"#ROSBAG V2.0\n"


def open_recording_file(path: str):
    """(binary file object, size) of a recording; DriverError naming it when it cannot be opened."""
    try:
        return open(path, "rb"), os.path.getsize(path)
    except OSError as exc:
        raise DriverError(f"cannot open recording {path}: {exc.strerror or exc}") from None


def recording_format(path: str) -> Optional[str]:
    """"mcap" or "bag" from the file's first bytes (then its suffix), None when neither."""
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        head = b""
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(b"#ROSBAG V"):
        return "bag"
    low = os.fspath(path).lower()
    if low.endswith(".mcap"):
        return "mcap"
    if low.endswith(".bag") or low.endswith(".bag.active"):
        return "bag"
    return None


def recording_driver(path: str, **kw) -> RecordingDriver:
    """The (unopened) replay driver for a recording file, MCAP or rosbag, chosen by its content.

    ``kw``: rate, loop, start_offset, topics (see :class:`RecordingDriver`)."""
    path = os.fspath(path)
    fmt = recording_format(path)
    if fmt == "mcap":
        from semloc.drivers.mcap_replay import MCAPReplayDriver

        return MCAPReplayDriver(path, **kw)
    if fmt == "bag":
        from semloc.drivers.bag_replay import BagReplayDriver

        return BagReplayDriver(path, **kw)
    if not os.path.isfile(path):
        raise DriverError(f"recording {path} does not exist (or is not a file)")
    raise DriverError(f"recording {path} is neither an MCAP file nor a ROS 1 bag (bad magic at byte offset 0)")
