"""What every semloc node shares: parameters, the bad-message counter, logging.

Each node module declares its private parameters as a list of :class:`Param`
(name, default, type, help); :func:`read_params` reads them from rosparam
(``~name``), checks their types and fails with a message naming the
parameter. docs/ros.md lists the same tables (a test checks they agree).
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Sequence


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    type: type
    help: str


class ParamError(ValueError):
    pass


def _coerce(p: Param, value):
    if value is None:
        return None
    if p.type is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if p.type is str and not isinstance(value, str):
        return str(value)
    if p.type is bool and isinstance(value, str) and value.lower() in ("true", "false"):
        return value.lower() == "true"
    if p.type is int and isinstance(value, bool) or not isinstance(value, p.type):
        raise ParamError(f"parameter ~{p.name}={value!r} must be of type {p.type.__name__}")
    return value


def read_params(spec: Sequence[Param]) -> dict:
    """{name: value} for every parameter, from ``~name`` or its default."""
    import rospy

    out = {}
    for p in spec:
        out[p.name] = _coerce(p, rospy.get_param("~" + p.name, p.default))
    return out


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
