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

__all__ = ["BadMessages", "Param", "ParamError", "fatal", "read_params", "table_params"]

#: private sub-namespaces that nodes write themselves (not parameters a user sets)
RESERVED = ("stats/", "bad_messages")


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
    return {p.name: coerce(p, rospy.get_param("~" + p.name, p.default)) for p in spec}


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
