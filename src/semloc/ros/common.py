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
(``scripts/param_tables.py``; a test checks they agree).
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Optional, Sequence

from semloc.core.params import ParamError, closest_name

__all__ = ["BadMessages", "Diagnostics", "Iface", "Param", "ParamError", "RateMeter", "fatal", "read_params",
           "resolve_path", "table_params"]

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
    Iface("pub", "~bad_messages", "std_msgs/UInt32", "input messages dropped for bad content (latched)"),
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
    if p.type is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if p.type is str and isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)  # e.g. ~initial_node:=3
    if (p.type is int and isinstance(value, bool)) or not isinstance(value, p.type):
        raise ParamError(f"parameter ~{p.name}={value!r} must be of type {p.type.__name__}")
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


class BadMessages:
    """Counts dropped messages; logs each (throttled) and publishes the count.

    The count is published latched on ``~bad_messages`` (std_msgs/UInt32) and
    mirrored in the parameter ``~stats/bad_messages``. The first ``log_first``
    drops are each logged; after that, one line every 5 s.
    """

    def __init__(self, log_first: int = 20):
        import rospy
        from std_msgs.msg import UInt32

        self._lock = threading.Lock()
        self.count = 0
        self.log_first = log_first
        self._pub = rospy.Publisher("~bad_messages", UInt32, queue_size=1, latch=True)
        self._pub.publish(UInt32(0))

    def drop(self, topic: str, why) -> None:
        import rospy
        from std_msgs.msg import UInt32

        with self._lock:
            self.count += 1
            n = self.count
        text = f"dropped a bad message on {topic} (#{n} so far): {why}"
        if n <= self.log_first:
            rospy.logwarn(text)
        else:  # a flood of bad input must not flood rosout too
            rospy.logwarn_throttle(5.0, text)
        self._pub.publish(UInt32(n))
        try:
            rospy.set_param("~stats/bad_messages", n)
        except Exception:  # the master may already be gone at shutdown
            pass


def fatal(msg: str) -> int:
    """Log a configuration error through rosout and return the exit code."""
    import rospy

    rospy.logfatal(msg)
    return 2


def resolved(name: str) -> str:
    import rospy

    return rospy.resolve_name(name)
