"""What every semloc node shares: parameters, the bad-message counter, logging.

Each node module declares its private parameters as a list of :class:`Param`
(name, default, type, help). The model's and the pipeline's parameters are
not restated here: :func:`table_params` derives their rows from the one
parameter table of :mod:`semloc.core.params` (``Params``) and
:class:`semloc.pipeline.PipelineConfig`, so names, types, defaults, ranges
and help cannot drift between the filter and the node. :func:`read_params`
reads them from rosparam (``~name``), checks each value (strictly: the
table's own check) and refuses any parameter under the node's private
namespace that is not in its list, naming the closest valid name.
docs/ros.md's tables are generated from the same lists
(``python -m semloc.ros.paramdoc``; a test checks they agree).
"""
from __future__ import annotations

import bisect
import threading
from dataclasses import dataclass
from typing import Any, Optional, Sequence

from semloc.core.params import ParamError, closest_name

__all__ = ["BadMessages", "DROP_REASONS", "Diagnostics", "Iface", "OdomBuffer", "Param", "ParamError", "RateMeter", "fatal",
           "read_params", "resolve_path", "table_params"]

#: private sub-namespaces that nodes write themselves (not parameters a user sets)
RESERVED = ("stats/", "bad_messages")


@dataclass(frozen=True)
class Iface:
    """One entry of a node's ROS interface, for docs/ros.md and the test that checks it.

    kind: ``pub``, ``sub``, ``srv`` (a service it offers) or ``tf`` (a transform
    it broadcasts, ``name`` = "parent → child"); name: relative to the node's
    namespace, ``~`` = private, ``/`` = global; when: the condition under
    which it exists ("" = always)."""

    kind: str
    name: str
    type: str
    help: str
    when: str = ""


#: what every node has (docs/ros.md): the bad-message counter and its diagnostics
COMMON_INTERFACE = [
    Iface("pub", "~bad_messages", "std_msgs/UInt32", "input messages dropped, any reason: bad content, queues, "
          "unpaired (latched; by reason in ~stats/dropped/<reason>)"),
    Iface("pub", "/diagnostics", "diagnostic_msgs/DiagnosticArray", "the node's statuses (diagnostic_updater)"),
]


@dataclass(frozen=True)
class Param:
    """One private parameter of a node. ``table``: the ParamTable whose row this is
    (its value is checked by the table; default None = the map's value, else
    the table's default); ``field``: the row's name in that table."""

    name: str
    default: Any
    type: type
    help: str
    table: Optional[type] = None
    field: Optional[str] = None
    dynamic: bool = False
    path: bool = False  # a file or directory: a relative value resolves against the caller's directory

    def doc_default(self) -> str:
        if self.table is not None:
            d = self.table.row(self.field).default
            return f"(map, else `{_fmt(d)}`)" if self.table.__name__ == "Params" else f"`{_fmt(d)}`"
        return f"`{_fmt(self.default)}`"

    def doc_type(self) -> str:
        return self.type.__name__


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def table_params(table, prefix: str = "", inherit: bool = True) -> list[Param]:
    """The rows of a :class:`semloc.core.ParamTable` as node parameters ``~<prefix><name>``.

    ``inherit``: an unset parameter is None (the map's value, then the table's
    default); otherwise it takes the table's default."""
    out = []
    for row in table.spec():
        rng = row.describe_range()
        where = f"docs/model.md {row.section}: " if row.section else ""
        sym = f" {row.symbol}" if row.symbol and row.symbol != row.name else ""
        out.append(Param(prefix + row.name, None if inherit else row.default, row.type,
                         f"{where}{row.help}{sym} ({rng})", table=table, field=row.name, dynamic=row.dynamic))
    return out


def coerce(p: Param, value):
    """A rosparam value for ``p``, strictly checked; ParamError names ``~name``."""
    if value is None:
        return None
    if p.table is not None:
        try:
            return p.table.coerce(p.field, value)
        except ParamError as exc:
            raise ParamError(f"parameter ~{p.name}: {str(exc).split(': ', 1)[-1]}") from None
    from semloc.util import short_repr

    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2 ** 63:
        raise ParamError(f"parameter ~{p.name}={short_repr(value)}: out of range")
    if p.type is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if p.type is str and isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)  # e.g. ~initial_node:=3
    if (p.type is int and isinstance(value, bool)) or not isinstance(value, p.type):
        raise ParamError(f"parameter ~{p.name}={short_repr(value)} must be of type {p.type.__name__}")
    if p.type is float:
        import math

        if not math.isfinite(value):
            raise ParamError(f"parameter ~{p.name}={value!r} must be a finite number")
    return value


def unknown_params(spec: Sequence[Param], private_names: Sequence[str]) -> list[str]:
    """Errors for the names under a node's private namespace that are not in ``spec``."""
    known = [p.name for p in spec]
    out = []
    for n in private_names:
        if n in known or any(n == r or n.startswith(r) for r in RESERVED):
            continue
        hint = closest_name(n, known)
        out.append(f"unknown parameter ~{n}" + (f" (did you mean ~{hint}?)" if hint else "")
                   + "; see docs/ros.md for this node's parameters")
    return out


def read_params(spec: Sequence[Param], strict: bool = True) -> dict:
    """{name: value} for every parameter, from ``~name`` or its default.

    ``strict``: a parameter under the node's private namespace that is not in
    ``spec`` is a ParamError naming the closest valid name."""
    import rospy

    if strict:
        ns = rospy.get_name().rstrip("/") + "/"
        private = sorted(n[len(ns):] for n in rospy.get_param_names() if n.startswith(ns))
        errors = unknown_params(spec, private)
        if errors:
            raise ParamError(errors[0] + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""))
    out = {p.name: coerce(p, rospy.get_param("~" + p.name, p.default)) for p in spec}
    for p in spec:
        if p.path and out[p.name]:
            out[p.name] = resolve_path(out[p.name])
    return out


def resolve_path(path: str) -> str:
    """An absolute path for a file parameter. roslaunch starts nodes in ROS_HOME, not
    where the user typed ``roslaunch``; that directory is still the environment's
    ``PWD`` (a shell sets it and roslaunch passes it on), so a relative path
    resolves there, like it would for any command; ``~`` is expanded. Without a
    valid PWD, the process's own directory is used."""
    import os

    path = os.path.expanduser(path)
    if os.path.isabs(path):
        return path
    base = os.environ.get("PWD", "")
    if not base or not os.path.isabs(base) or not os.path.isdir(base):
        base = os.getcwd()
    return os.path.normpath(os.path.join(base, path))


class OdomBuffer:
    """The recent odometry poses a node has received, in stamp order (thread-safe), and the two lookups the
    nodes make by bisection: :meth:`at_or_before` (localization: the pose the robot had when a frame was
    taken) and :meth:`nearest` (mapping). A stamp older than the newest clears the buffer first: time went
    back (a replay restarted), and the poses before it are another run's. At most ``maxlen`` poses are kept."""

    def __init__(self, maxlen: int):
        self.maxlen = max(1, int(maxlen))
        self._stamps: list = []
        self._poses: list = []
        self._lock = threading.Lock()

    def add(self, stamp_ns: int, pose) -> None:
        with self._lock:
            if self._stamps and stamp_ns < self._stamps[-1]:
                self._stamps.clear()
                self._poses.clear()
            self._stamps.append(int(stamp_ns))
            self._poses.append(pose)
            if len(self._stamps) > self.maxlen:
                del self._stamps[0], self._poses[0]

    def __len__(self) -> int:
        with self._lock:
            return len(self._stamps)

    def at_or_before(self, stamp_ns: int, max_age_s: float, slack_ns: int = 1_000_000):
        """The newest pose stamped at or before ``stamp_ns`` (+ ``slack_ns``) and at most ``max_age_s`` older
        than it, else None."""
        with self._lock:
            i = bisect.bisect_right(self._stamps, stamp_ns + slack_ns) - 1
            if i < 0 or stamp_ns - self._stamps[i] > max_age_s * 1e9:
                return None
            return self._poses[i]

    def nearest(self, stamp_ns: int, max_age_s: float):
        """The pose stamped nearest ``stamp_ns`` (the earlier on a tie) within ``max_age_s``, else None."""
        with self._lock:
            i = bisect.bisect_left(self._stamps, stamp_ns)
            near = [k for k in (i - 1, i) if 0 <= k < len(self._stamps)]
            if not near:
                return None
            k = min(near, key=lambda k: abs(self._stamps[k] - stamp_ns))
            return self._poses[k] if abs(self._stamps[k] - stamp_ns) <= max_age_s * 1e9 else None


class RateMeter:
    """Events per second over the last ``window`` seconds (monotonic clock), and the
    latest values attached to them (latencies)."""

    def __init__(self, window: float = 5.0):
        import collections
        import time

        self.window = window
        self.times: "collections.deque" = collections.deque()
        self.values: "collections.deque" = collections.deque()
        self.total = 0
        self.start = time.monotonic()
        self._lock = threading.Lock()

    def tick(self, value: Optional[float] = None) -> None:
        import time

        now = time.monotonic()
        with self._lock:
            self.total += 1
            self.times.append(now)
            self.values.append(value)
            self._trim(now)

    def _trim(self, now: float) -> None:
        while self.times and now - self.times[0] > self.window:
            self.times.popleft()
            self.values.popleft()

    def rate(self) -> float:
        import time

        now = time.monotonic()
        with self._lock:
            self._trim(now)
            span = min(self.window, now - self.start)
            return len(self.times) / span if span > 0 else 0.0

    def recent(self) -> list:
        with self._lock:
            return [v for v in self.values if v is not None]

    def idle(self) -> float:
        """Seconds since the last event (since the start before the first)."""
        import time

        with self._lock:
            last = self.times[-1] if self.times else self.start
        return time.monotonic() - last


class Diagnostics:
    """A node's diagnostic_updater: ``add(name, fn)`` with ``fn(stat)`` filling a
    DiagnosticStatusWrapper (``stat.summary(level, text)``, ``stat.add(key, value)``);
    published on /diagnostics every ``~diagnostic_period`` seconds as "<node>: <name>"."""

    OK, WARN, ERROR = 0, 1, 2

    def __init__(self, hardware_id: str):
        import diagnostic_updater
        import rospy

        self.updater = diagnostic_updater.Updater()
        self.updater.setHardwareID(hardware_id)
        self.timer = rospy.Timer(rospy.Duration(0.25), self._tick)

    def add(self, name: str, fn) -> None:
        def run(stat):
            try:
                fn(stat)
            except Exception as exc:  # a diagnostics bug must not kill the node
                stat.summary(self.ERROR, f"diagnostics failed: {exc}")
            return stat

        self.updater.add(name, run)

    def _tick(self, _event) -> None:
        try:
            self.updater.update()
        except Exception:  # the master may be gone at shutdown
            pass

    def close(self) -> None:
        self.timer.shutdown()


def diagnostics_param() -> "Param":
    return Param("diagnostic_period", 1.0, float, "seconds between two /diagnostics messages (diagnostic_updater)")


def rate_status(stat, meter: RateMeter, what: str, expected: Optional[float] = None, warn_below: float = 0.5) -> None:
    """Fill ``stat`` with a meter's rate (and latency values, ms) and a WARN when the rate is
    below ``warn_below`` of ``expected``."""
    import statistics

    r = meter.rate()
    stat.add(f"{what} rate (Hz)", f"{r:.2f}")
    stat.add(f"{what} total", str(meter.total))
    lat = meter.recent()
    if lat:
        stat.add("latency median (ms)", f"{1000 * statistics.median(lat):.1f}")
        stat.add("latency max (ms)", f"{1000 * max(lat):.1f}")
    if expected:
        stat.add(f"{what} expected rate (Hz)", f"{expected:.2f}")
        if r < warn_below * expected:
            stat.summary(Diagnostics.WARN, f"{what} rate {r:.1f} Hz, below {warn_below:.0%} of {expected:.1f} Hz")
            return
    stat.summary(Diagnostics.OK, f"{what} {r:.1f} Hz")


#: why an input message was dropped (the keys of :meth:`BadMessages.counts`)
DROP_REASONS = {
    "bad_content": "the message's content is unusable (NaN, unknown class, wrong size or encoding, ...)",
    "queue_overflow": "lost before the node saw it: a gap in header.seq of its publisher (subscriber queue "
                      "overflow, publisher queue, network)",
    "queue_full": "the node's own input queue was full: the oldest waiting message made room for the newest",
    "superseded": "a newer image pair arrived while this one waited for the recognizer (newest wins)",
    "unpaired": "no partner arrived (an image without the depth of its stamp, a scene estimate without "
                "its detections)",
}


class BadMessages:
    """Counts every input message a node drops, by topic and reason; logs and publishes the counts.

    ``drop(topic, why, reason="bad_content", n=1)`` counts ``n`` dropped
    messages (reasons: :data:`DROP_REASONS`); ``watch(topic, msg)`` is called
    for every message a subscriber callback receives and counts the messages
    that never arrived, from gaps in ``header.seq`` per publisher (rospy and
    roscpp number every message a publisher sends; a subscriber whose queue
    overflows, a publisher's full queue or a lost connection leave gaps).
    ``counts() -> {reason: n}``, ``by_topic() -> {topic: {reason: n}}`` and
    ``total`` are for diagnostics (thread-safe snapshots).

    Published from a background thread (wall clock, so it runs under
    ``use_sim_time`` too) at most every ``period`` seconds when something
    changed: ``~bad_messages`` (std_msgs/UInt32, latched, the total of every
    reason), the parameters ``~stats/bad_messages`` (the total) and
    ``~stats/dropped/<reason>``. The first ``log_first`` drops of a
    bad message are each logged (the field that is wrong); after that one
    line every 5 s, so a flood of bad input cannot flood rosout or slow the
    node with master calls. Drops under load (every other reason) are logged
    at debug level each, and at most one warning line per reason every 10 s.
    """

    def __init__(self, log_first: int = 20, period: float = 0.5, publish: bool = True):
        self._lock = threading.Lock()
        self._counts: dict = {}  # (topic, reason) -> n
        self._seq: dict = {}  # (topic, publisher) -> last header.seq
        self.total = 0
        self.log_first = log_first
        self.period = period
        self._logged: dict = {}
        self._published = -1
        self._pub = None
        self._stop = threading.Event()
        if publish:
            import rospy
            from std_msgs.msg import UInt32

            self._pub = rospy.Publisher("~bad_messages", UInt32, queue_size=1, latch=True)
            self._pub.publish(UInt32(0))
            self._published = 0
            threading.Thread(target=self._publisher, name="bad_messages", daemon=True).start()

    # ---- counting
    @property
    def count(self) -> int:
        return self.total

    def drop(self, topic: str, why, reason: str = "bad_content", n: int = 1) -> None:
        if reason not in DROP_REASONS:
            raise ValueError(f"unknown drop reason {reason!r}; one of {', '.join(DROP_REASONS)}")
        if n <= 0:
            return
        with self._lock:
            key = (topic, reason)
            self._counts[key] = self._counts.get(key, 0) + n
            self.total += n
            total = self.total
            logged = self._logged.get(reason, 0)
            self._logged[reason] = logged + 1
        text = f"dropped {n if n > 1 else 'a'} message{'s' if n > 1 else ''} on {topic} ({reason}, {total} so far): {why}"
        try:
            import rospy

            if reason != "bad_content":  # load: frames dropped by design; one line per 10 s says how many
                rospy.logwarn_throttle_identical(10.0, f"dropping input under load ({reason}: "
                                                       f"{DROP_REASONS[reason].split(':')[0]}); see ~stats/dropped/")
                rospy.logdebug(text)
            elif logged < self.log_first:
                rospy.logwarn(text)
            else:  # a flood of bad input must not flood rosout too
                rospy.logwarn_throttle(5.0, text)
        except Exception:  # no ROS logging (tests of the counter alone)
            pass

    def watch(self, topic: str, msg) -> None:
        """Count the messages of ``msg``'s publisher that never arrived (a gap in header.seq)."""
        header = getattr(msg, "header", None)
        seq = getattr(header, "seq", None)
        if not isinstance(seq, int):
            return
        conn = getattr(msg, "_connection_header", None) or {}
        key = (topic, conn.get("callerid", ""))
        with self._lock:
            last = self._seq.get(key)
            self._seq[key] = seq
        # seq == last: a publisher that does not number its messages; seq < last: it restarted
        if last is not None and seq > last + 1:
            self.drop(topic, f"{seq - last - 1} message(s) from {key[1] or 'a publisher'} never arrived "
                             f"(header.seq {last} -> {seq})", reason="queue_overflow", n=seq - last - 1)

    def counts(self) -> dict:
        """{reason: n} over every topic (every reason of DROP_REASONS, 0 when none)."""
        out = dict.fromkeys(DROP_REASONS, 0)
        with self._lock:
            for (_, reason), n in self._counts.items():
                out[reason] += n
        return out

    def by_topic(self) -> dict:
        """{topic: {reason: n}} of the reasons that occurred."""
        out: dict = {}
        with self._lock:
            for (topic, reason), n in self._counts.items():
                out.setdefault(topic, {})[reason] = n
        return out

    # ---- publishing
    def publish_now(self) -> None:
        """Publish the counts if they changed (the background thread calls this every ``period``)."""
        import rospy
        from std_msgs.msg import UInt32

        total = self.total
        if total == self._published or self._pub is None:
            return
        self._published = total
        self._pub.publish(UInt32(total))
        try:
            rospy.set_param("~stats/bad_messages", total)
            for reason, n in self.counts().items():
                rospy.set_param(f"~stats/dropped/{reason}", n)
        except Exception:  # the master may already be gone at shutdown
            pass

    def _publisher(self) -> None:
        import rospy

        while not self._stop.wait(self.period) and not rospy.is_shutdown():
            try:
                self.publish_now()
            except Exception:  # shutting down
                return

    def close(self) -> None:
        self._stop.set()


def fatal(msg: str) -> int:
    """Log a configuration error through rosout and return the exit code."""
    import rospy

    rospy.logfatal(msg)
    return 2


def resolved(name: str) -> str:
    import rospy

    return rospy.resolve_name(name)
