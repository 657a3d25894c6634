"""OpenNI2Driver: the Asus Xtion (or any OpenNI2 device) through the ``openni`` bindings.

Debian's ``libopenni2-0`` provides libOpenNI2.so and its drivers (PS1080 for
the Xtion, DummyDevice, OniFile).  The same code path serves every device:
the tests run it against Debian's DummyDevice, which streams fake QVGA
colour and depth.

Device selection follows openni2_camera's ``device_id``:

* ``None`` / ``""`` / ``"#1"``: the first connected device; ``"#2"`` the second;
* ``"<bus>@<address>"`` (e.g. ``"1@5"``; address 0 = any device on that bus);
* a serial number (exact);
* otherwise a substring of the device URI (e.g. ``"1d27/0601"``); two matching
  devices are an error.  A spec that matches no listed device is finally
  tried as a URI in its own right (``"Dummy"``, an ``.oni`` path), which is
  how OpenNI2 drivers claim devices that are not enumerated.

Process-wide notes: OpenNI2 is initialised once per process and never shut
down.  ``oniShutdown`` unloads the device drivers while their stream threads
may still run (DummyDevice reliably crashes the process that way), so the
``openni`` package's own atexit shutdown is unregistered.  A device is never
closed before its streams (that also crashes libOpenNI2).
"""
from __future__ import annotations

import ctypes
import logging
import math
import os
import sysconfig
import threading
import time
from typing import Callable, Optional, Sequence

import numpy as np

from semloc.drivers.base import CameraIntrinsics, Driver, DriverError, DriverTimeout, Frame, VideoMode

log = logging.getLogger("semloc.drivers")

LIBRARY_NAME = "libOpenNI2.so"
INSTALL_HINT = (
    "install Debian's OpenNI2 with `sudo apt-get install libopenni2-0` (its device drivers go to "
    "/usr/lib/<arch>/OpenNI2/Drivers), or point OPENNI2_REDIST64 at the directory holding libOpenNI2.so"
)
_lock = threading.RLock()


def default_library_dirs() -> list[str]:
    dirs = []
    for var in ("OPENNI2_REDIST64", "OPENNI2_REDIST"):
        if os.environ.get(var):
            dirs.append(os.environ[var])
    multiarch = sysconfig.get_config_var("MULTIARCH") or "x86_64-linux-gnu"
    dirs += [f"/usr/lib/{multiarch}", "/usr/lib", "/usr/local/lib", f"/lib/{multiarch}", "/lib"]
    out = []
    for d in dirs:
        if d not in out:
            out.append(d)
    return out


def find_openni2_library(library_dirs: Optional[Sequence[str]] = None) -> str:
    """The first directory of ``library_dirs`` holding libOpenNI2.so, or a DriverError naming all searched."""
    dirs = list(library_dirs) if library_dirs else default_library_dirs()
    for d in dirs:
        if os.path.isfile(os.path.join(d, LIBRARY_NAME)):
            return d
    raise DriverError(f"{LIBRARY_NAME} not found; searched: {', '.join(dirs)}. To fix: {INSTALL_HINT}")


def _openni(library_dirs: Optional[Sequence[str]] = None):
    """The initialised ``openni.openni2`` module."""
    try:
        import atexit

        from openni import openni2
    except ImportError:
        raise DriverError(
            "the Python bindings for OpenNI2 are missing: `pip install openni` (PyPI package 'openni')"
        ) from None
    with _lock:
        if library_dirs:  # explicit directories are always checked, so a wrong setting is reported
            where = find_openni2_library(library_dirs)
        elif not openni2.is_initialized():
            where = find_openni2_library(None)
        if not openni2.is_initialized():
            atexit.unregister(openni2.unload)  # see the module notes: shutdown crashes with live stream threads
            try:
                openni2.initialize(where)
            except Exception as exc:
                raise DriverError(f"{os.path.join(where, LIBRARY_NAME)} failed to initialise: {exc}. {INSTALL_HINT}") from None
            log.info("OpenNI2 %s initialised from %s", openni2.get_version(), where)
    return openni2


def _text(b) -> str:
    return b.decode("utf-8", "replace") if isinstance(b, (bytes, bytearray)) else str(b)


# ----------------------------------------------------------------------------- device selection
def select_device_uri(spec: Optional[str], uris: Sequence[str], serial_of: Callable[[str], Optional[str]]) -> Optional[str]:
    """openni2_camera's device_id resolution over the connected ``uris``.

    Returns the matching URI, or None when ``spec`` matches no connected
    device by serial or URI substring (the caller may still try it as a URI).
    Raises DriverError for an out-of-range ``#n``, a bad or unmatched
    ``bus@address`` and for two devices matching one substring.
    """
    uris = list(uris)
    listing = ", ".join(uris) if uris else "none"
    spec = (spec or "").strip() or "#1"
    if spec.startswith("#") and len(spec) > 1:
        try:
            n = int(spec[1:])
        except ValueError:
            raise DriverError(f"bad OpenNI2 device number {spec!r}: use #1 for the first device") from None
        if not uris:
            raise DriverError(f"no OpenNI2 device connected (asked for {spec}); check the USB cable and `lsusb`")
        if n < 1 or n > len(uris):
            raise DriverError(f"no OpenNI2 device {spec}: {len(uris)} device(s) connected: {listing}")
        return uris[n - 1]
    if "@" in spec and "/" not in spec:
        bus, _, addr = spec.partition("@")
        if not bus:
            raise DriverError(f"{spec!r} is not a valid device id: give the USB bus number before the @")
        if not addr:
            raise DriverError(f"{spec!r} is not a valid device id: give a device number after the @ (0 = any)")
        try:
            addr_n = int(addr)
        except ValueError:
            raise DriverError(f"{spec!r} is not a valid device id: the device number after @ must be an integer") from None
        for uri in uris:
            if f"@{bus}/" in uri and (addr_n == 0 or uri.endswith(f"@{bus}/{addr_n}")):
                return uri
        raise DriverError(f"no OpenNI2 device at bus {bus} address {addr} ({spec}); connected: {listing}")
    for uri in uris:
        try:
            serial = serial_of(uri)
        except Exception as exc:  # like openni2_camera: warn and go on
            log.warning("could not query the serial number of OpenNI2 device %s: %s", uri, exc)
            continue
        if serial and serial == spec:
            return uri
    matches = [u for u in uris if spec in u]
    if len(matches) > 1:
        raise DriverError(f"two devices match the given device id {spec!r}: {matches[0]} and {matches[1]}")
    return matches[0] if matches else None


# ----------------------------------------------------------------------------- the driver
class OpenNI2Driver(Driver):
    """Colour + depth from an OpenNI2 device, synchronised, registered where supported, self-healing.

    ``device_id``: see :func:`select_device_uri`.  ``mode``: default start
    mode (VideoMode or "VGA"/"QVGA"/"WxH@FPS"); start() picks VGA@30 when
    the device has it, else its first common mode.  ``registration``: ask
    for depth-to-colour registration (used when the device supports it;
    ``Frame.extras["registered"]`` says whether it is on).  ``sync``: enable
    OpenNI2's depth/colour frame sync; frames are paired by timestamp within
    ``sync_tolerance`` seconds (default half a frame period) either way.
    ``reconnect``: on loss (disconnect event, closed handles, read errors, or
    no frame for ``lost_after`` seconds) log a warning and reopen the device by
    the same ``device_id`` every ``reconnect_interval`` seconds, for at most
    ``reconnect_timeout`` seconds (None = for ever), restoring mode,
    registration and sync.
    """

    finite = False

    def __init__(
        self,
        device_id: Optional[str] = None,
        mode: VideoMode | str | None = None,
        registration: bool = True,
        sync: bool = True,
        sync_tolerance: Optional[float] = None,
        reconnect: bool = True,
        reconnect_interval: float = 0.5,
        reconnect_timeout: Optional[float] = None,
        lost_after: float = 2.0,
        library_dirs: Optional[Sequence[str]] = None,
    ):
        self.device_id = device_id
        self.default_mode = VideoMode.parse(mode) if mode is not None else None
        self.want_registration = bool(registration)
        self.want_sync = bool(sync)
        self.sync_tolerance = sync_tolerance
        self.reconnect = bool(reconnect)
        self.reconnect_interval = float(reconnect_interval)
        self.reconnect_timeout = reconnect_timeout
        self.lost_after = float(lost_after)
        self.library_dirs = list(library_dirs) if library_dirs else None
        self._oni = None
        self._device = None
        self._color = None
        self._depth = None
        self._listener = None
        self._is_open = False
        self._mode: Optional[VideoMode] = None
        self.uri: Optional[str] = None
        self.registered = False
        self.synced = False
        self.reconnects = 0
        self._lost_reason: Optional[str] = None
        self._lost_since: Optional[float] = None
        self._last_frame_time = 0.0
        self._seq = 0
        self._last_stamp = 0
        self._clock_offset: Optional[int] = None
        self._pending = {}
        self._intrinsics: Optional[CameraIntrinsics] = None
        self._started_at = 0.0
        self._depth_100um = False
        #: pause (s) after start / after stop before a stream may be stopped / destroyed
        self.stop_grace = 0.1

    # ---- device discovery
    def _serial_of(self, uri: str) -> Optional[str]:
        oni = self._oni
        from openni import _openni2 as c_api

        dev = oni.Device(uri.encode())
        try:
            if not dev.is_property_supported(c_api.ONI_DEVICE_PROPERTY_SERIAL_NUMBER):
                return None
            return _text(dev.get_property(c_api.ONI_DEVICE_PROPERTY_SERIAL_NUMBER, ctypes.c_char * 64).value)
        finally:
            dev.close()

    def connected_uris(self) -> list[str]:
        """URIs of the devices OpenNI2 lists now."""
        self._oni = self._oni or _openni(self.library_dirs)
        return [_text(u) for u in self._oni.Device.enumerate_uris()]

    def _open_device(self):
        oni = self._oni
        uris = self.connected_uris()
        uri = select_device_uri(self.device_id, uris, self._serial_of)
        candidates = [uri] if uri else [self.device_id]
        try:
            dev = oni.Device(candidates[0].encode())
        except Exception as exc:
            if uri is None:
                raise DriverError(
                    f"no OpenNI2 device matches {self.device_id!r} (not a serial number or URI part of a "
                    f"connected device, and not openable as a URI: {_oni_message(exc)}); connected: "
                    f"{', '.join(uris) or 'none'}"
                ) from None
            raise DriverError(f"OpenNI2 device {uri} (matched by {self.device_id!r}) cannot be opened: "
                              f"{_oni_message(exc)}") from None
        return dev

    # ---- Driver interface
    def open(self, device_id: str | None = None) -> None:
        if device_id is not None:
            self.device_id = device_id
        if self._is_open:
            return
        self._oni = _openni(self.library_dirs)
        self._device = self._open_device()
        self.uri = _text(self._device.get_device_info().uri)
        self._check_sensors()
        self._install_listener()
        self._is_open = True
        info = self._device.get_device_info()
        log.info("opened OpenNI2 device %s (%s %s) as %r", self.uri, _text(info.vendor), _text(info.name),
                 self.device_id)

    def _check_sensors(self):
        oni = self._oni
        missing = [n for n, s in (("colour", oni.SENSOR_COLOR), ("depth", oni.SENSOR_DEPTH))
                   if not self._device.has_sensor(s)]
        if missing:
            uri = self.uri
            self._teardown()
            raise DriverError(f"OpenNI2 device {uri} has no {' and no '.join(missing)} sensor")

    def _install_listener(self):
        oni = self._oni
        drv = self

        class _Listener(oni.DeviceListener):
            def on_disconnected(self, devinfo):
                if drv.uri and _text(devinfo.uri) == drv.uri:
                    drv._lost_reason = drv._lost_reason or "OpenNI2 reported the device disconnected"

        try:
            self._listener = _Listener()
        except Exception as exc:  # pragma: no cover - listener support is optional
            log.debug("no OpenNI2 device listener: %s", exc)

    def _sensor_modes(self, sensor) -> list:
        info = self._device.get_sensor_info(sensor)
        return list(info.videoModes) if info is not None else []

    def sensor_modes(self) -> dict[str, list[VideoMode]]:
        """Every mode each sensor lists, with its pixel format."""
        self._require_open()
        oni = self._oni
        names = {oni.PIXEL_FORMAT_RGB888: "rgb8", oni.PIXEL_FORMAT_YUV422: "yuv422", oni.PIXEL_FORMAT_JPEG: "jpeg",
                 oni.PIXEL_FORMAT_DEPTH_1_MM: "depth_1_mm", oni.PIXEL_FORMAT_DEPTH_100_UM: "depth_100_um",
                 oni.PIXEL_FORMAT_GRAY8: "gray8", oni.PIXEL_FORMAT_GRAY16: "gray16",
                 oni.PIXEL_FORMAT_SHIFT_9_2: "shift_9_2", oni.PIXEL_FORMAT_SHIFT_9_3: "shift_9_3"}
        out = {}
        for key, sensor in (("color", oni.SENSOR_COLOR), ("depth", oni.SENSOR_DEPTH)):
            out[key] = [VideoMode(m.resolutionX, m.resolutionY, m.fps, names.get(m.pixelFormat.value, str(m.pixelFormat)))
                        for m in self._sensor_modes(sensor)]
        return out

    def video_modes(self) -> list[VideoMode]:
        """Modes both streams can run in (RGB888 colour + mm depth), reported as ``rgb8``."""
        sm = self.sensor_modes()
        color = {(m.width, m.height, m.fps) for m in sm["color"] if m.pixel_format == "rgb8"}
        depth = {(m.width, m.height, m.fps) for m in sm["depth"] if m.pixel_format in ("depth_1_mm", "depth_100_um")}
        return [VideoMode(w, h, f, "rgb8") for (w, h, f) in sorted(color & depth)]

    def _pick_mode(self, mode) -> VideoMode:
        modes = self.video_modes()
        if not modes:
            raise DriverError(f"OpenNI2 device {self.uri} has no common RGB888 colour / mm depth mode")
        want = mode if mode is not None else self.default_mode
        if want is None:
            for pref in (VideoMode(640, 480, 30, "rgb8"), VideoMode(320, 240, 30, "rgb8")):
                if any(m.same_geometry(pref) for m in modes):
                    return pref
            return modes[0]
        want = VideoMode.parse(want)
        for m in modes:
            if m.same_geometry(want):
                return m
        raise DriverError(
            f"OpenNI2 device {self.uri} does not support mode {want.name} {want.width}x{want.height}@{want.fps}Hz; "
            f"supported: {', '.join(f'{m.name} {m.width}x{m.height}@{m.fps}Hz' for m in modes)}"
        )

    def start(self, mode: VideoMode | str | None = None) -> None:
        self._require_open()
        self._mode = self._pick_mode(mode)
        self._start_streams()

    def _oni_mode(self, sensor, want: VideoMode):
        oni = self._oni
        fmts = ([oni.PIXEL_FORMAT_RGB888] if sensor == oni.SENSOR_COLOR
                else [oni.PIXEL_FORMAT_DEPTH_1_MM, oni.PIXEL_FORMAT_DEPTH_100_UM])
        for fmt in fmts:
            for m in self._sensor_modes(sensor):
                if m.pixelFormat == fmt and (m.resolutionX, m.resolutionY, m.fps) == (want.width, want.height, want.fps):
                    return m
        raise DriverError(f"OpenNI2 device {self.uri}: no {sensor} mode {want}")

    def _start_streams(self):
        oni = self._oni
        mode = self._mode
        dev = self._device
        try:
            self._color = dev.create_color_stream()
            self._depth = dev.create_depth_stream()
            for stream, sensor in ((self._color, oni.SENSOR_COLOR), (self._depth, oni.SENSOR_DEPTH)):
                target = self._oni_mode(sensor, mode)
                cur = stream.get_video_mode()
                if (cur.pixelFormat, cur.resolutionX, cur.resolutionY, cur.fps) != (
                        target.pixelFormat, target.resolutionX, target.resolutionY, target.fps):
                    stream.set_video_mode(target)
        except DriverError:
            raise
        except Exception as exc:
            raise DriverError(f"OpenNI2 device {self.uri}: cannot create the streams in mode {mode}: "
                              f"{_oni_message(exc)}") from None
        self.registered = False
        if self.want_registration:
            if dev.is_image_registration_mode_supported(oni.IMAGE_REGISTRATION_DEPTH_TO_COLOR):
                try:
                    dev.set_image_registration_mode(oni.IMAGE_REGISTRATION_DEPTH_TO_COLOR)
                    self.registered = True
                except Exception as exc:
                    log.warning("OpenNI2 device %s: depth-to-colour registration failed: %s", self.uri,
                                _oni_message(exc))
            else:
                log.info("OpenNI2 device %s does not support depth-to-colour registration; depth stays unregistered",
                         self.uri)
        self.synced = False
        if self.want_sync:
            try:
                dev.set_depth_color_sync_enabled(True)
                self.synced = bool(dev.get_depth_color_sync_enabled())
            except Exception as exc:
                log.warning("OpenNI2 device %s: depth/colour sync unavailable (%s); pairing by timestamp only",
                            self.uri, _oni_message(exc))
        self._depth_100um = self._oni_mode(oni.SENSOR_DEPTH, mode).pixelFormat == oni.PIXEL_FORMAT_DEPTH_100_UM
        try:
            self._started_at = time.monotonic()
            self._color.start()
            self._depth.start()
        except Exception as exc:
            raise DriverError(f"OpenNI2 device {self.uri}: streams do not start in mode {mode}: "
                              f"{_oni_message(exc)}") from None
        self._intrinsics = self._compute_intrinsics()
        self._pending = {}
        self._clock_offset = None
        self._last_frame_time = time.monotonic()
        log.info("OpenNI2 device %s streaming %s (registration %s, sync %s)", self.uri, mode,
                 "on" if self.registered else "off", "on" if self.synced else "off")

    def _compute_intrinsics(self) -> CameraIntrinsics:
        w, h = self._mode.width, self._mode.height
        try:
            from openni import _openni2 as c_api

            if (self._color.is_property_supported(c_api.ONI_STREAM_PROPERTY_HORIZONTAL_FOV)
                    and self._color.is_property_supported(c_api.ONI_STREAM_PROPERTY_VERTICAL_FOV)):
                hfov, vfov = self._color.get_horizontal_fov(), self._color.get_vertical_fov()
                if 0 < hfov < math.pi and 0 < vfov < math.pi:
                    return CameraIntrinsics(w, h, w / (2 * math.tan(hfov / 2)), h / (2 * math.tan(vfov / 2)),
                                            (w - 1) / 2.0, (h - 1) / 2.0)
        except Exception as exc:
            log.debug("no FOV from %s: %s", self.uri, exc)
        return CameraIntrinsics.xtion(w, h)

    @property
    def mode(self) -> Optional[VideoMode]:
        return self._mode

    def _require_open(self):
        if not self._is_open:
            raise DriverError(f"OpenNI2Driver({self.device_id!r}) is not open; call open() first")

    # ---- reading
    def _alive(self) -> bool:
        return bool(self._device) and bool(self._color) and bool(self._depth)

    def read(self, timeout: float | None = None) -> Optional[Frame]:
        """The next colour+depth pair.  Blocks (reconnecting if need be); DriverTimeout after ``timeout`` s."""
        self._require_open()
        if self._mode is None:
            self.start()
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if self._lost_reason is None and not self._alive():
                self._lost_reason = "its streams or device handle were closed"
            if self._lost_reason is not None:
                self._recover(deadline)
                continue
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                raise DriverTimeout(f"OpenNI2 device {self.uri}: no frame within {timeout} s")
            slice_s = 0.1 if deadline is None else max(0.0, min(0.1, deadline - now))
            try:
                ready = self._oni.wait_for_any_stream([self._color, self._depth], slice_s)
                if ready is None:
                    if time.monotonic() - self._last_frame_time > self.lost_after:
                        self._lost_reason = f"no frame for {self.lost_after:.1f} s"
                    continue
                frame = self._take(ready)
            except DriverError:
                raise
            except Exception as exc:  # OpenNIError, closed handles (TypeError/ArgumentError)
                self._lost_reason = f"reading failed ({_oni_message(exc)})"
                continue
            if frame is not None:
                return frame

    def _take(self, stream) -> Optional[Frame]:
        """Copy one frame out of OpenNI2.  Geometry comes from the mode we set, checked against dataSize."""
        vf = stream.read_frame()
        is_color = stream is self._color
        w, h = self._mode.width, self._mode.height
        bpp = 3 if is_color else 2
        try:
            ts, idx, size = int(vf.timestamp), int(vf.frameIndex), int(vf.dataSize)
            stride = int(vf.stride)
            if stride < w * bpp or stride * h > size:
                stride = size // h if h else 0
            if stride < w * bpp or size < stride * h:
                log.warning("OpenNI2 device %s: dropped a %s frame of %d bytes (expected %dx%d, %d bytes/pixel)",
                            self.uri, "colour" if is_color else "depth", size, w, h, bpp)
                return None
            buf = np.frombuffer((ctypes.c_uint8 * (stride * h)).from_address(vf.data), dtype=np.uint8)
            rows = buf.reshape(h, stride)[:, : w * bpp]
            if is_color:
                arr = rows.reshape(h, w, 3).copy()
            else:
                arr = rows.copy().view("<u2").reshape(h, w)
                if self._depth_100um:
                    arr = ((arr.astype(np.uint32) + 5) // 10).astype(np.uint16)
        finally:
            vf.close()
        self._last_frame_time = time.monotonic()
        return self._pair("color" if is_color else "depth", (arr, ts, idx))

    def _pair(self, kind: str, item: tuple) -> Optional[Frame]:
        """Pair by device timestamp: the new frame with the closest buffered frame of the other stream.

        A few frames of each stream are kept, so a stream whose frames arrive
        a frame late still pairs; everything older than a pair is dropped.
        """
        other = "depth" if kind == "color" else "color"
        tol_us = (self.sync_tolerance * 1e6 if self.sync_tolerance is not None
                  else 0.5e6 / max(1, self._mode.fps))
        ts = item[1]
        best = min(self._pending.get(other, ()), key=lambda e: abs(e[1] - ts), default=None)
        if best is None or abs(best[1] - ts) > tol_us:
            buf = self._pending.setdefault(kind, [])
            buf.append(item)
            del buf[:-4]
            return None
        for k, t in ((kind, ts), (other, best[1])):
            self._pending[k] = [e for e in self._pending.get(k, ()) if e[1] > t]
        (color, tc, ic), (depth, td, id_) = (item, best) if kind == "color" else (best, item)
        ts = max(tc, td)
        if self._clock_offset is None:
            self._clock_offset = time.time_ns() - ts * 1000
        stamp = max(self._clock_offset + ts * 1000, self._last_stamp + 1)
        self._last_stamp = stamp
        frame = Frame(color=color, depth=depth, stamp_ns=stamp, seq=self._seq, intrinsics=self._intrinsics,
                      extras={"device_timestamp_us": ts, "color_frame_index": ic, "depth_frame_index": id_,
                              "registered": self.registered, "device_uri": self.uri})
        self._seq += 1
        return frame

    # ---- loss and recovery
    def _recover(self, deadline: Optional[float]) -> None:
        reason = self._lost_reason
        now = time.monotonic()
        if self._lost_since is None:
            self._lost_since = now
            self._attempts = 0
            self._next_attempt = now
            if not self.reconnect:
                self._teardown()
                raise DriverError(f"OpenNI2 device {self.uri} lost: {reason} (reconnect disabled)")
            log.warning("OpenNI2 device %s (%r) lost: %s; reconnecting every %.1f s", self.uri, self.device_id,
                        reason, self.reconnect_interval)
            self._teardown()
        while True:
            now = time.monotonic()
            if self.reconnect_timeout is not None and now - self._lost_since > self.reconnect_timeout:
                raise DriverError(f"OpenNI2 device {self.uri} ({self.device_id!r}) lost ({reason}) and not back "
                                  f"within {self.reconnect_timeout} s")
            if now >= self._next_attempt:
                self._attempts += 1
                try:
                    self._device = self._open_device()
                    self.uri = _text(self._device.get_device_info().uri)
                    self._check_sensors()
                    self._start_streams()
                except DriverError as exc:
                    self._teardown()
                    if self._attempts == 1 or self._attempts % 20 == 0:
                        log.warning("OpenNI2 device %r not back yet (attempt %d): %s", self.device_id,
                                    self._attempts, exc)
                    self._next_attempt = time.monotonic() + self.reconnect_interval
                else:
                    self.reconnects += 1
                    log.warning("OpenNI2 device %s reconnected after %.1f s (%d attempt(s)); streams restored in %s",
                                self.uri, time.monotonic() - self._lost_since, self._attempts, self._mode)
                    self._lost_reason = None
                    self._lost_since = None
                    return
            wait = self._next_attempt - time.monotonic()
            if deadline is not None and time.monotonic() + max(0.0, wait) > deadline:
                time.sleep(max(0.0, deadline - time.monotonic()))
                raise DriverTimeout(f"OpenNI2 device {self.uri}: reconnecting ({reason}); no frame within the timeout")
            if wait > 0:
                time.sleep(wait)

    def _teardown(self) -> None:
        """Stop the streams, let the driver threads see it, destroy the streams, then close the device.

        Order and pauses matter: libOpenNI2 crashes when a device is closed
        before its streams, and DummyDevice (whose stream threads are never
        joined) uses freed memory when a stream is destroyed right after
        stop() or stopped right after start().
        """
        streams = [s for s in (self._color, self._depth) if s is not None and s]
        if streams:
            since_start = time.monotonic() - self._started_at
            if since_start < self.stop_grace:
                time.sleep(self.stop_grace - since_start)
            for s in streams:
                try:
                    s.stop()
                except Exception as exc:  # pragma: no cover
                    log.debug("stopping stream: %s", exc)
            time.sleep(self.stop_grace)
            for s in streams:
                try:
                    s.close()
                except Exception as exc:  # pragma: no cover
                    log.debug("closing stream: %s", exc)
        self._color = self._depth = None
        if self._device is not None:
            try:
                if self._device:
                    self._device.close()
            except Exception as exc:  # pragma: no cover
                log.debug("closing device: %s", exc)
            self._device = None
        self._pending = {}

    def close(self) -> None:
        with _lock:
            self._teardown()
            if self._listener is not None:
                try:
                    self._listener.close()
                except Exception:  # pragma: no cover
                    pass
                self._listener = None
            self._is_open = False
            self._mode = None
            self._lost_reason = None
            self._lost_since = None

    def __repr__(self) -> str:
        return f"OpenNI2Driver({self.device_id!r}, uri={self.uri!r}, mode={self._mode})"


def _oni_message(exc: Exception) -> str:
    args = getattr(exc, "args", ())
    if len(args) >= 2 and isinstance(args[1], (bytes, bytearray)):
        return f"{args[0]}: {_text(args[1]).strip()}"
    return f"{type(exc).__name__}: {exc}"
