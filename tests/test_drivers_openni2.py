"""OpenNI2Driver against Debian's libOpenNI2 and its DummyDevice, for real (no mocks).

The DummyDevice streams QVGA RGB888 colour and 1 mm depth at 30 Hz: depth row 0
is 2000 mm and a moving disc ~1000 mm, everything else 0; colour pixel (0, 0)
has blue = 255.  It supports neither registration nor other modes, which the
tests use for the "unsupported" paths.
"""
from __future__ import annotations

import logging
import os
import time

import numpy as np
import pytest

from semloc.drivers import DriverError, DriverTimeout, OpenNI2Driver, VideoMode, open_driver
from semloc.drivers.openni2 import find_openni2_library, select_device_uri

HAVE_DUMMY = os.path.exists("/usr/lib/x86_64-linux-gnu/OpenNI2/Drivers/libDummyDevice.so")
openni = pytest.mark.skipif(not HAVE_DUMMY, reason="Debian's libopenni2-0 (DummyDevice) not installed")
pytestmark = [pytest.mark.openni]


def unplug(drv: OpenNI2Driver) -> None:
    """Close the device underneath the driver, the way libOpenNI2 tolerates it.

    Streams are stopped, given time for DummyDevice's unjoined threads to
    notice, destroyed, and only then the device is closed (a device closed
    before its streams crashes libOpenNI2 whoever does it).
    """
    drv._color.stop()
    drv._depth.stop()
    time.sleep(0.15)
    drv._color.close()
    drv._depth.close()
    drv._device.close()


@openni
def test_dummy_device_streams_through_the_xtion_code_path():
    with OpenNI2Driver("Dummy") as drv:
        assert drv.uri == "Dummy"
        assert drv.video_modes() == [VideoMode(320, 240, 30, "rgb8")]
        assert drv.sensor_modes()["depth"] == [VideoMode(320, 240, 30, "depth_1_mm")]
        drv.start()  # default: VGA if present, else QVGA
        assert drv.mode == VideoMode(320, 240, 30, "rgb8")
        frames = [drv.read(timeout=3) for _ in range(6)]
    assert not drv.is_open
    for f in frames:
        assert f.color.shape == (240, 320, 3) and f.color.dtype == np.uint8
        assert f.depth.shape == (240, 320) and f.depth.dtype == np.uint16
        assert (f.depth[0] == 2000).all()  # the Dummy's top row
        assert f.depth.max() <= 2000 and (f.depth == 0).any()
        assert f.color[0, 0, 2] == 255  # Dummy sets blue of pixel 0: the array is RGB, not BGR
        # synchronised pairs: both halves come from the same device frame
        assert f.extras["color_frame_index"] == f.extras["depth_frame_index"]
        assert f.extras["registered"] is False  # Dummy cannot register; reported, not faked
        assert (f.intrinsics.width, f.intrinsics.height) == (320, 240)
    assert [f.seq for f in frames] == list(range(6))
    stamps = [f.stamp_ns for f in frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # 30 Hz device clock -> ~33 ms between consecutive stamps
    idx = [f.extras["depth_frame_index"] for f in frames]
    assert (stamps[-1] - stamps[0]) == pytest.approx((idx[-1] - idx[0]) * 33_000_000, abs=1_000)


@openni
def test_unsupported_mode_is_named():
    with OpenNI2Driver("Dummy") as drv:
        with pytest.raises(DriverError, match=r"Dummy does not support mode VGA 640x480@30Hz; supported: QVGA 320x240@30Hz"):
            drv.start("VGA")
        drv.start("QVGA")
        assert drv.read(timeout=3).color.shape == (240, 320, 3)


@openni
def test_no_device_and_unknown_device_errors():
    with pytest.raises(DriverError, match=r"no OpenNI2 device (connected|#7)"):
        OpenNI2Driver("#7").open()
    with pytest.raises(DriverError, match=r"no OpenNI2 device matches 'Xtion-4242'.*connected:"):
        OpenNI2Driver("Xtion-4242").open()


@openni
def test_first_device_by_number_once_connected():
    """After the Dummy has been connected, '#1' finds it through enumeration like any Xtion."""
    with OpenNI2Driver("Dummy"):
        pass
    assert "Dummy" in OpenNI2Driver().connected_uris()
    with open_driver("openni2://#1") as drv:
        assert drv.uri == "Dummy"
        assert drv.read(timeout=3).depth.shape == (240, 320)


def test_library_not_found_names_the_path_and_the_fix(tmp_path):
    with pytest.raises(DriverError) as ei:
        OpenNI2Driver("#1", library_dirs=[str(tmp_path)]).open()
    msg = str(ei.value)
    assert "libOpenNI2.so not found" in msg and str(tmp_path) in msg
    assert "apt-get install libopenni2-0" in msg and "OPENNI2_REDIST64" in msg
    if HAVE_DUMMY:
        assert find_openni2_library(None) == "/usr/lib/x86_64-linux-gnu"


@openni
def test_unplug_mid_stream_recovers_with_a_warning(caplog):
    with OpenNI2Driver("Dummy", reconnect_interval=0.2) as drv:
        before = [drv.read(timeout=3) for _ in range(3)]
        with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
            unplug(drv)
            after = [drv.read(timeout=5) for _ in range(3)]
        assert drv.reconnects == 1
        msgs = [r.getMessage() for r in caplog.records if r.name == "semloc.drivers" and r.levelno == logging.WARNING]
        assert any("lost" in m and "Dummy" in m for m in msgs)
        assert any("reconnected" in m and "streams restored" in m for m in msgs)
        # streams restored in the same mode; numbering and time go on
        assert drv.mode == VideoMode(320, 240, 30, "rgb8")
        seqs = [f.seq for f in before + after]
        assert seqs == sorted(seqs) and len(set(seqs)) == 6
        stamps = [f.stamp_ns for f in before + after]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        for f in after:
            assert (f.depth[0] == 2000).all() and f.color[0, 0, 2] == 255
        # a second unplug is survived as well
        unplug(drv)
        assert drv.read(timeout=5).depth.shape == (240, 320)
        assert drv.reconnects == 2


@openni
def test_frames_stopping_counts_as_loss(caplog):
    """A device that goes silent (streams stopped underneath) is reopened after lost_after seconds."""
    with OpenNI2Driver("Dummy", lost_after=0.4, reconnect_interval=0.2) as drv:
        drv.read(timeout=3)
        drv._color.stop()
        drv._depth.stop()
        with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
            f = drv.read(timeout=5)
        assert f.depth.shape == (240, 320)
        assert drv.reconnects == 1
        assert any("no frame for 0.4 s" in r.getMessage() for r in caplog.records)


@openni
def test_read_timeout_while_reconnecting_then_recovery():
    with OpenNI2Driver("Dummy", reconnect_interval=0.6) as drv:
        drv.read(timeout=3)
        unplug(drv)
        # first attempt happens at once and succeeds for the Dummy; a tiny timeout may still expire
        try:
            f = drv.read(timeout=0.001)
        except DriverTimeout:
            f = drv.read(timeout=5)
        assert f.depth.shape == (240, 320)


@openni
def test_reconnect_disabled_raises():
    with OpenNI2Driver("Dummy", reconnect=False) as drv:
        drv.read(timeout=3)
        unplug(drv)
        with pytest.raises(DriverError, match=r"Dummy lost: .*reconnect disabled"):
            drv.read(timeout=3)


# -------------------------------------------------------------- device selection (openni2_camera rules)
URIS = ["1d27/0601@1/5", "1d27/0601@1/7", "1d27/0600@2/3"]
SERIALS = {"1d27/0601@1/5": "1208170082", "1d27/0601@1/7": "1301110123", "1d27/0600@2/3": ""}


def _sel(spec):
    return select_device_uri(spec, URIS, SERIALS.get)


def test_select_by_number_bus_address_serial_and_uri_part():
    assert _sel(None) == _sel("") == _sel("#1") == "1d27/0601@1/5"
    assert _sel("#3") == "1d27/0600@2/3"
    assert _sel("1@7") == "1d27/0601@1/7"
    assert _sel("2@0") == "1d27/0600@2/3"  # 0 = any device on the bus
    assert _sel("1301110123") == "1d27/0601@1/7"
    assert _sel("0600") == "1d27/0600@2/3"
    assert _sel("Dummy") is None  # left to the caller to try as a URI


def test_select_errors():
    with pytest.raises(DriverError, match=r"two devices match the given device id '1d27/0601': 1d27/0601@1/5 and 1d27/0601@1/7"):
        _sel("1d27/0601")
    with pytest.raises(DriverError, match=r"no OpenNI2 device #4: 3 device\(s\) connected"):
        _sel("#4")
    with pytest.raises(DriverError, match=r"no OpenNI2 device at bus 3 address 1"):
        _sel("3@1")
    with pytest.raises(DriverError, match="before the @"):
        _sel("@2")
    with pytest.raises(DriverError, match="no OpenNI2 device connected"):
        select_device_uri("#1", [], SERIALS.get)

    def broken(uri):
        raise RuntimeError("usb busy")

    # an unreadable serial number is skipped, the URI match still works
    assert select_device_uri("@2/3", URIS, broken) == "1d27/0600@2/3"
