"""open_driver specs and the registry through which further sources plug in."""
from __future__ import annotations

import os

import numpy as np
import pytest

import mcap_fixtures as mf
from semloc.drivers import (CameraIntrinsics, Driver, DriverError, Frame, MCAPReplayDriver, OpenNI2Driver, VideoMode,
                            available_drivers, make_driver, open_driver, register_driver, unregister_driver)
from semloc.drivers.registry import parse_spec


def test_spec_parsing():
    assert parse_spec("openni2://#1") == ("openni2", "#1", {})
    assert parse_spec("openni2://") == ("openni2", "", {})
    assert parse_spec("openni2://1d27/0601@1/5") == ("openni2", "1d27/0601@1/5", {})
    assert parse_spec("mcap:///data/run 1.mcap") == ("mcap", "/data/run 1.mcap", {})
    assert parse_spec("runs/a.MCAP") == ("mcap", "runs/a.MCAP", {})
    assert parse_spec("mcap:///r.mcap?rate=0&loop=true&start_offset=2.5") == (
        "mcap", "/r.mcap", {"rate": 0, "loop": True, "start_offset": 2.5})
    for bad, pat in [("", "empty camera source"), ("camera0", "no scheme and no known file suffix"),
                     ("rtsp://cam", "unknown camera source scheme 'rtsp'")]:
        with pytest.raises(DriverError, match=pat):
            make_driver(bad)


def test_builtin_factories(tmp_path):
    assert isinstance(make_driver("openni2://#2"), OpenNI2Driver)
    assert make_driver("openni2://").device_id is None
    assert make_driver("openni2://1301110123").device_id == "1301110123"
    d = make_driver("mcap:///x/y.mcap?rate=2", loop=True)
    assert isinstance(d, MCAPReplayDriver) and (d.path, d.rate, d.loop) == ("/x/y.mcap", 2.0, True)
    with pytest.raises(DriverError, match="bad options for camera source"):
        make_driver("mcap:///x.mcap", speed=3)
    assert {"mcap", "openni2"} <= set(available_drivers())


def test_open_driver_on_a_recording_all_spellings(tmp_path):
    p = mf.write_recording(tmp_path / "r.mcap", n=4)
    for spec in (str(p), f"mcap://{p}", f"mcap://{p}?rate=0"):
        with open_driver(spec, rate=0) as drv:
            assert drv.is_open
            frames = list(drv)
        assert len(frames) == 4 and int(frames[3].depth[-1, -1]) == mf.depth_mm(3)
    rel = os.path.relpath(p)
    with open_driver(f"mcap://{rel}", rate=0) as drv:
        assert len(list(drv)) == 4
    with pytest.raises(DriverError, match="does not exist"):
        open_driver(str(tmp_path / "gone.mcap"))


class ListDriver(Driver):
    """A third-party source: frames from a list (stands in for a ROS-topic or .oni driver)."""

    finite = True

    def __init__(self, target, n=3):
        self.target, self.n, self._i = target, int(n), 0

    def open(self, device_id=None):
        self._is_open = True

    def video_modes(self):
        return [VideoMode(8, 6, 30, "rgb8")]

    def start(self, mode=None):
        pass

    def read(self, timeout=None):
        if self._i >= self.n:
            return None
        self._i += 1
        return Frame(np.zeros((6, 8, 3), np.uint8), np.zeros((6, 8), np.uint16), self._i, self._i - 1,
                     CameraIntrinsics.xtion(8, 6), extras={"target": self.target})

    def close(self):
        self._is_open = False


def consumer(spec: str) -> list:
    """What any consumer does: it only ever sees open_driver and Frames."""
    with open_driver(spec) as drv:
        return [(f.seq, f.extras.get("target")) for f in drv]


def test_new_source_registers_without_touching_consumers():
    register_driver("listcam", lambda target, **kw: ListDriver(target, **kw), suffixes=(".lst",),
                    description="frames from a list")
    try:
        assert consumer("listcam://front?n=2") == [(0, "front"), (1, "front")]
        assert consumer("walk.lst") == [(0, "walk.lst"), (1, "walk.lst"), (2, "walk.lst")]
        assert available_drivers()["listcam"] == "frames from a list"
        with pytest.raises(ValueError, match="already registered"):
            register_driver("listcam", lambda target, **kw: ListDriver(target))
    finally:
        unregister_driver("listcam")
    with pytest.raises(DriverError, match="unknown camera source scheme 'listcam'"):
        consumer("listcam://front")
