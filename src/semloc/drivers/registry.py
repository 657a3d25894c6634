"""``open_driver(spec)``: one string names any camera source.

Built-in schemes::

    openni2://            first OpenNI2 device (same as openni2://#1)
    openni2://#2          second device
    openni2://<serial>    device with that serial number
    openni2://1@5         bus@address, as openni2_camera's device_id
    openni2://Dummy       any URI substring (Debian's DummyDevice here)
    mcap:///abs/rec.mcap  recording (mcap://rel/rec.mcap for a relative path)
    rec.mcap              a bare path ending in .mcap
    mcap:///rec.mcap?rate=0&loop=1&start_offset=2.5
    bag:///abs/rec.bag    ROS 1 bag (bag://rel/rec.bag; a bare path ending in .bag)

A new source registers itself, without touching any consumer::

    from semloc.drivers import register_driver
    register_driver("rostopic", lambda target, **kw: RosTopicDriver(target, **kw))

or, from another distribution, through the entry-point group
``semloc.drivers`` (name = scheme, value = ``module:factory``).  A factory
takes the part after ``scheme://`` plus keyword arguments and returns an
unopened :class:`Driver`; ``open_driver`` opens it.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Callable, Optional
from urllib.parse import parse_qsl

from semloc.drivers.base import Driver, DriverError

log = logging.getLogger("semloc.drivers")

Factory = Callable[..., Driver]


@dataclass
class _Entry:
    scheme: str
    factory: Factory
    suffixes: tuple[str, ...]
    description: str


_REGISTRY: dict[str, _Entry] = {}
_entry_points_loaded = False


def register_driver(scheme: str, factory: Factory, *, suffixes: tuple[str, ...] = (), description: str = "",
                    replace: bool = False) -> None:
    """Make ``scheme://target`` (and bare paths ending in one of ``suffixes``) open ``factory(target, **kw)``."""
    scheme = scheme.lower().strip()
    if not scheme or not scheme.replace("+", "").replace("-", "").isalnum():
        raise ValueError(f"bad driver scheme {scheme!r}")
    if scheme in _REGISTRY and not replace and _REGISTRY[scheme].factory is not factory:
        raise ValueError(f"driver scheme {scheme!r} is already registered ({_REGISTRY[scheme].description})")
    _REGISTRY[scheme] = _Entry(scheme, factory, tuple(s.lower() for s in suffixes), description or scheme)


def unregister_driver(scheme: str) -> None:
    _REGISTRY.pop(scheme.lower(), None)


def available_drivers() -> dict[str, str]:
    """scheme -> description of every registered source."""
    _load_entry_points()
    return {k: v.description for k, v in sorted(_REGISTRY.items())}


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    try:
        from importlib.metadata import entry_points

        eps = entry_points(group="semloc.drivers")
    except Exception:  # pragma: no cover - broken metadata
        return
    for ep in eps:
        if ep.name in _REGISTRY:
            continue
        try:
            register_driver(ep.name, ep.load(), description=f"{ep.value} (entry point)")
        except Exception as exc:
            log.warning("driver entry point %s = %s could not be loaded: %s", ep.name, ep.value, exc)


def _coerce(value: str):
    low = value.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("none", "null"):
        return None
    for conv in (int, float):
        try:
            return conv(value)
        except ValueError:
            pass
    return value


def parse_spec(spec: str) -> tuple[str, str, dict]:
    """spec -> (scheme, target, query kwargs).  Bare paths map by suffix."""
    _load_entry_points()
    if not isinstance(spec, str) or not spec.strip():
        raise DriverError(f"empty camera source {spec!r}; give e.g. openni2://#1 or mcap:///path/rec.mcap")
    spec = spec.strip()
    if "://" in spec:
        scheme, target = spec.split("://", 1)
        scheme = scheme.lower()
    else:
        low = spec.split("?", 1)[0].lower()
        hits = [e.scheme for e in _REGISTRY.values() if any(low.endswith(s) for s in e.suffixes)]
        if not hits:
            raise DriverError(
                f"camera source {spec!r} has no scheme and no known file suffix; use one of "
                + ", ".join(f"{s}://..." for s in sorted(_REGISTRY))
                + " or a path ending in "
                + ", ".join(sorted({s for e in _REGISTRY.values() for s in e.suffixes}))
            )
        scheme, target = hits[0], spec
    query: dict = {}
    if "?" in target:
        target, qs = target.split("?", 1)
        query = {k: _coerce(v) for k, v in parse_qsl(qs, keep_blank_values=True)}
    return scheme, target, query


def make_driver(spec: str, **kw) -> Driver:
    """The driver for ``spec``, not yet opened (keyword arguments override the query string)."""
    scheme, target, query = parse_spec(spec)
    entry = _REGISTRY.get(scheme)
    if entry is None:
        raise DriverError(
            f"unknown camera source scheme {scheme!r} in {spec!r}; registered: {', '.join(sorted(_REGISTRY))}"
        )
    args = {**query, **kw}
    try:
        return entry.factory(target, **args)
    except TypeError as exc:
        raise DriverError(f"bad options for camera source {spec!r}: {exc}") from None


def open_driver(spec: str, **kw) -> Driver:
    """Make and open the driver for ``spec`` (then ``start()`` it, or just ``read()``/iterate)."""
    drv = make_driver(spec, **kw)
    drv.open()
    return drv


# ----------------------------------------------------------------------------- built-ins
def _mcap_factory(target: str, **kw) -> Driver:
    from semloc.drivers.mcap_replay import MCAPReplayDriver

    # "mcap:///abs/path" -> target "/abs/path"; "mcap://rel/path" -> "rel/path"
    if not target:
        raise DriverError("mcap:// needs a path, e.g. mcap:///data/run1.mcap")
    return MCAPReplayDriver(target, **kw)


def _bag_factory(target: str, **kw) -> Driver:
    from semloc.drivers.bag_replay import BagReplayDriver

    if not target:
        raise DriverError("bag:// needs a path, e.g. bag:///data/run1.bag")
    return BagReplayDriver(target, **kw)


def _openni2_factory(target: str, **kw) -> Driver:
    from semloc.drivers.openni2 import OpenNI2Driver

    return OpenNI2Driver(target or None, **kw)


register_driver("mcap", _mcap_factory, suffixes=(".mcap",), description="MCAP recording (ROS 1 profile) replay")
register_driver("bag", _bag_factory, suffixes=(".bag", ".bag.active"),
                description="ROS 1 bag (rosbag record) replay")
register_driver("openni2", _openni2_factory, description="OpenNI2 device (Asus Xtion, PrimeSense, DummyDevice)")
