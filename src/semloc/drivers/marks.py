"""Room marks: "from this moment on, the robot is in this room" (docs/mapping.md, "Room marks").

A tour for map building may say which room the robot is in, in two ways:

* recorded in the tour: ``semloc/RoomMark`` messages (``Header header, string room, string scene``) on
  :data:`MARK_TOPIC` (``/semloc/room_mark``), sent by the ``m`` key of ``semloc teleop`` (through the
  bridge) or the robot's ``mark_room`` service; :func:`read_marks` reads them from an MCAP or ROS 1 bag
  with the replay drivers' own readers (:meth:`semloc.drivers.recording.RecordingDriver.messages`).
  A mark holds until the next one; a mark with an empty room ends the previous one; a repeated mark of
  the room (and scene) already marked changes nothing.
* a small YAML file of intervals for a tour recorded without marks (:func:`load_marks_yaml`)::

      version: 1
      marks:
        - {start: 0.0, end: 41.5, room: lab, scene: laboratory}
        - {start: 41.5, room: garage}      # no end: until the next mark (or the end of the tour)

  Times are seconds from the recording's first message (:func:`recording_start` gives its stamp);
  ``load_marks_yaml(path, t0=recording_start(tour))`` puts them on the recording's clock.

Either way the result is a list of :class:`RoomMark` sorted by ``t_start``, times in seconds on the
recording's clock (message stamps), with ``t_end`` None for "until the end". Every error is a
:class:`MarkError` whose one-line message names the file and entry (or message).
"""
from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from typing import Iterable, Optional, Sequence

from semloc.drivers.base import DriverError
from semloc.util import short_repr

log = logging.getLogger("semloc.drivers")

#: the topic room marks are published and recorded on
MARK_TOPIC = "/semloc/room_mark"
#: the ROS message type of a mark
MARK_TYPE = "semloc/RoomMark"
#: the version of the marks YAML this module reads
MARKS_VERSION = 1
#: a marks file is small: at most this many bytes
MAX_MARKS_BYTES = 1 << 20
_ENTRY_KEYS = ("start", "end", "room", "scene")
_TOP_KEYS = ("version", "marks")


class MarkError(DriverError, ValueError):
    """A marks file, a recorded mark or a mark's scene that cannot be used; one line naming it."""


@dataclass(frozen=True)
class RoomMark:
    """The robot is in ``room`` from ``t_start`` to ``t_end`` (seconds on the recording's clock;
    ``t_end`` None: until the end). ``scene``: the room's scene type, None to learn it on first visit.
    ``source``: where the mark came from (file and entry, or recording and topic), for messages."""

    t_start: float
    t_end: Optional[float]
    room: str
    scene: Optional[str]
    source: str

    def covers(self, t: float) -> bool:
        """``t_start <= t < t_end`` (no end: every t from t_start on)."""
        return self.t_start <= t and (self.t_end is None or t < self.t_end)


# --------------------------------------------------------------------------- the YAML file
def _number(v, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MarkError(f"{what} must be a number of seconds, got {short_repr(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise MarkError(f"{what} is out of range ({short_repr(v)})") from None
    if not math.isfinite(x):
        raise MarkError(f"{what} must be finite, got {short_repr(v)}")
    if x < 0:
        raise MarkError(f"{what} must be >= 0 (seconds from the recording's first message), got {short_repr(v)}")
    return x


def _name(v, what: str, optional: bool) -> Optional[str]:
    if v is None and optional:
        return None
    if not isinstance(v, str):
        raise MarkError(f"{what} must be a name (text; quote a number), got {short_repr(v)}")
    text = v.strip()
    if not text:
        if optional:
            return None
        raise MarkError(f"{what} is empty")
    if any(ord(c) < 32 for c in text):
        raise MarkError(f"{what} {short_repr(v)} holds a control character")
    return text


def load_marks_yaml(path: str | os.PathLike, t0: float = 0.0) -> list[RoomMark]:
    """The marks of a marks YAML file (format above), shifted by ``t0`` seconds (the stamp of the
    recording's first message, :func:`recording_start`; 0: times as written). An entry without ``end``
    ends where the next one starts (the last: at the end of the tour). Intervals must be in order and
    must not overlap; gaps are allowed (no room is marked there)."""
    from semloc.core.maps import MapError, load_yaml_document, read_yaml_text

    path = os.fspath(path)
    src = f"marks file {path}"
    try:
        doc = load_yaml_document(read_yaml_text(path, "marks file", limit=MAX_MARKS_BYTES), src)
    except MapError as exc:
        text = str(exc)
        if not text.startswith(src):  # read errors name the path first: "P: ..."
            text = f"{src}: " + text.removeprefix(f"{path}: ")
        raise MarkError(text) from None
    if isinstance(t0, bool) or not isinstance(t0, (int, float)) or not math.isfinite(t0):
        raise MarkError(f"{src}: the time offset t0 must be a finite number of seconds, got {short_repr(t0)}")
    if not isinstance(doc, dict):
        raise MarkError(f"{src}: must be a mapping with 'version: {MARKS_VERSION}' and 'marks: [...]', "
                        f"got {type(doc).__name__ if doc is not None else 'an empty file'}")
    unknown = [k for k in doc if k not in _TOP_KEYS]
    if unknown:
        raise MarkError(f"{src}: unknown key {short_repr(unknown[0])} (known: {', '.join(_TOP_KEYS)})")
    if "version" not in doc:
        raise MarkError(f"{src}: no 'version' (write 'version: {MARKS_VERSION}')")
    version = doc["version"]
    if isinstance(version, bool) or version != MARKS_VERSION:
        raise MarkError(f"{src}: version {short_repr(version)} is not supported (this semloc reads version "
                        f"{MARKS_VERSION})")
    entries = doc.get("marks")
    if "marks" not in doc:
        raise MarkError(f"{src}: no 'marks' list")
    if entries is None:
        entries = []
    if not isinstance(entries, list):
        raise MarkError(f"{src}: 'marks' must be a list of {{start, end, room, scene}} entries, got "
                        f"{type(entries).__name__}")
    rows = []
    for i, e in enumerate(entries, 1):
        line = getattr(e, "line", None)
        where = f"{src}, entry {i}" + (f" (line {line})" if line else "")
        if not isinstance(e, dict):
            raise MarkError(f"{where}: must be a mapping like {{start: 0.0, room: lab}}, got {short_repr(e)}")
        bad = [k for k in e if k not in _ENTRY_KEYS]
        if bad:
            raise MarkError(f"{where}: unknown key {short_repr(bad[0])} (known: {', '.join(_ENTRY_KEYS)})")
        for k in ("start", "room"):
            if k not in e:
                raise MarkError(f"{where}: no {k!r}")
        start = _number(e["start"], f"{where}: start")
        end = None if e.get("end") is None else _number(e["end"], f"{where}: end")
        if end is not None and end <= start:
            raise MarkError(f"{where}: end {end:g} is not after start {start:g} (an empty or negative interval)")
        room = _name(e["room"], f"{where}: room", optional=False)
        scene = _name(e.get("scene"), f"{where}: scene", optional=True)
        if rows:
            p_where, p_start, p_end = rows[-1][0], rows[-1][1], rows[-1][2]
            if start < p_start or (start == p_start):
                raise MarkError(f"{where}: starts at {start:g}, not after the previous entry's start {p_start:g} "
                                f"(entries must be in time order)")
            if p_end is not None and start < p_end:
                raise MarkError(f"{where}: starts at {start:g}, inside the previous entry (which ends at "
                                f"{p_end:g}): intervals must not overlap")
        rows.append((where, start, end, room, scene))
    marks = []
    for k, (where, start, end, room, scene) in enumerate(rows):
        if end is None and k + 1 < len(rows):
            end = rows[k + 1][1]
        marks.append(RoomMark(t0 + start, None if end is None else t0 + end, room, scene,
                              where.split(" (line")[0].removeprefix("marks file ")))
    return marks


# --------------------------------------------------------------------------- recordings
def _driver(recording_path: str | os.PathLike):
    from semloc.drivers.recording import recording_driver

    path = os.fspath(recording_path)
    if not os.path.isfile(path):
        raise MarkError(f"recording {path} does not exist (or is not a file)")
    try:
        return recording_driver(path, rate=0)
    except MarkError:
        raise
    except DriverError as exc:
        raise MarkError(str(exc)) from None


def _messages(drv, topics):
    """RecordMessages of ``topics``; a file that cannot be read at all is a MarkError, damage is logged."""
    from semloc.drivers.recording import Problem

    try:
        for item in drv.messages(topics):
            if isinstance(item, Problem):
                if item.kind == "fatal":
                    raise MarkError(f"recording {drv.path} {item.text}")
                log.warning("recording %s %s", drv.path, item.text)
                if item.stop:
                    return
                continue
            yield item
    except MarkError:
        raise
    except DriverError as exc:
        raise MarkError(str(exc)) from None


def recording_start(recording_path: str | os.PathLike) -> float:
    """The time (s, log time) of the recording's first message: time 0 of a marks YAML for it."""
    drv = _driver(recording_path)
    for m in _messages(drv, None):
        return m.log_time * 1e-9
    raise MarkError(f"recording {drv.path} has no message (no time 0 for its marks)")


def _mark_fields(m) -> tuple[float, str, str]:
    """(stamp s, room, scene) of a recorded RoomMark; ValueError when it is not one."""
    msg = m.decoded
    room, scene = msg.room, msg.scene
    if not isinstance(room, str) or not isinstance(scene, str):
        raise ValueError("room/scene are not strings")
    st = msg.header.stamp
    ns = int(st.secs) * 1_000_000_000 + int(st.nsecs)
    if ns <= 0:  # published without a stamp (rostopic pub): the time it was recorded
        ns = int(m.log_time)
    return ns * 1e-9, room.strip(), scene.strip()


def marks_from_messages(events: Iterable[tuple[float, str, str]], source: str) -> list[RoomMark]:
    """Intervals from (stamp s, room, scene) mark events: a mark holds until the next, an empty room
    ends the previous one, a repeat of the current room and scene changes nothing. Events are sorted by
    stamp first (stable)."""
    marks: list[RoomMark] = []
    cur: Optional[tuple[float, str, Optional[str]]] = None
    for t, room, scene in sorted(events, key=lambda e: e[0]):
        scene = scene or None
        if cur is not None and room == cur[1] and scene == cur[2]:
            continue
        if cur is not None:
            marks.append(RoomMark(cur[0], t, cur[1], cur[2], source))
            cur = None
        if room:
            cur = (t, room, scene)
    if cur is not None:
        marks.append(RoomMark(cur[0], None, cur[1], cur[2], source))
    return [m for m in marks if m.t_end is None or m.t_end > m.t_start]


def mark_events(marks: Sequence[RoomMark]) -> list[tuple[float, str, str]]:
    """The (stamp s, room, scene) messages that make ``marks`` (the inverse of :func:`marks_from_messages`):
    one per mark, and an empty room where a mark ends without the next one starting there. What a
    replay publishes on :data:`MARK_TOPIC` (camera_node)."""
    out: list[tuple[float, str, str]] = []
    ordered = sorted(marks, key=lambda m: m.t_start)
    for k, m in enumerate(ordered):
        out.append((m.t_start, m.room, m.scene or ""))
        nxt = ordered[k + 1].t_start if k + 1 < len(ordered) else None
        if m.t_end is not None and m.t_end != nxt:
            out.append((m.t_end, "", ""))
    return out


def read_marks(recording_path: str | os.PathLike, topic: str = MARK_TOPIC) -> list[RoomMark]:
    """The room marks recorded on ``topic`` of an MCAP or ROS 1 bag recording (none: ``[]``).

    Times are the messages' header stamps (a zero stamp: the time the message was recorded). A message
    on the topic that is not a RoomMark (no string room/scene, no header stamp) or names a room with a
    control character is skipped with a warning; a file that is not a recording is a MarkError."""
    drv = _driver(recording_path)
    events, bad = [], 0
    for m in _messages(drv, {topic}):
        try:
            t, room, scene = _mark_fields(m)
        except (AttributeError, TypeError, ValueError, OverflowError):
            bad += 1
            continue
        if any(ord(c) < 32 for c in room + scene):
            log.warning("recording %s: the mark at %.3f s on %s names room %s / scene %s with a control "
                        "character; skipped", drv.path, t, topic, short_repr(room), short_repr(scene))
            continue
        events.append((t, room, scene))
    if bad:
        log.warning("recording %s: %d message(s) on %s are not %s (room, scene, header) and were skipped",
                    drv.path, bad, topic, MARK_TYPE)
    return marks_from_messages(events, f"{drv.path} {topic}")


# --------------------------------------------------------------------------- using marks
def mark_at(marks: Sequence[RoomMark], t: float) -> Optional[RoomMark]:
    """The mark in force at time ``t`` (s): the latest one starting at or before ``t`` if it has not
    ended; None before the first mark, in a gap, or after an ended last mark."""
    best = None
    for m in marks:
        if m.t_start <= t and (best is None or m.t_start >= best.t_start):
            best = m
    return best if best is not None and best.covers(t) else None


def check_marks(marks: Sequence[RoomMark], scenes: Sequence[str]) -> None:
    """MarkError when a mark names a scene outside ``scenes`` (listing the known ones), or one room is
    marked with two different scenes."""
    known = list(scenes)
    seen: dict[str, RoomMark] = {}
    for m in marks:
        if m.scene is None:
            continue
        if m.scene not in known:
            raise MarkError(f"room mark {m.room!r} ({m.source}) names scene {m.scene!r}, which is not in the "
                            f"scene vocabulary (known: {', '.join(known) or 'none'})")
        first = seen.setdefault(m.room, m)
        if first.scene != m.scene:
            raise MarkError(f"room {m.room!r} is marked as scene {first.scene!r} ({first.source}) and as "
                            f"{m.scene!r} ({m.source}); a room has one scene")


__all__ = ["MARK_TOPIC", "MARK_TYPE", "MARKS_VERSION", "MarkError", "RoomMark", "check_marks", "load_marks_yaml",
           "mark_at", "mark_events", "marks_from_messages", "read_marks", "recording_start"]
