"""camera_node: a semloc driver (OpenNI2, or the replay of an MCAP recording or a ROS 1 bag) to openni2_camera's topics.

Run it in a ``camera`` namespace (the launch files do) and it publishes what
openni2_camera users know:

    camera/rgb/image_raw     sensor_msgs/Image   rgb8
    camera/rgb/camera_info   sensor_msgs/CameraInfo
    camera/depth/image_raw   sensor_msgs/Image   16UC1, millimetres, registered to rgb
    camera/depth/camera_info sensor_msgs/CameraInfo

and, from a recording that has them, ``odom`` (nav_msgs/Odometry: the
recorded heading and position), ``ground_truth`` (std_msgs/String, JSON
with the image stamp) and the room marks on ``/semloc/room_mark``
(semloc/RoomMark, docs/mapping.md), each with the first frame at or after
it and that frame's stamp. The launch files remap ``odom`` and ``ground_truth``
to the robot's namespace.

Without a camera (no OpenNI2 device, or it was unplugged) the node logs one
error line saying so and exits with code 3; robot.launch restarts it every
``respawn_delay`` seconds. A restarted node knows it is a retry (it counts
its attempts in the parameter ``~stats/start_attempts``, which outlives the
process on the master) and logs the same failure at debug level only; when
the camera is back it logs once that it found it.
"""
from __future__ import annotations

import sys

from semloc.ros.common import (COMMON_INTERFACE, BadMessages, Diagnostics, Iface, Param, ParamError, RateMeter,
                               diagnostics_param, fatal, rate_status, read_params)

PARAMS = [
    Param("driver", "openni2", str, 'camera source: "openni2" (the Xtion), "mcap" or "bag" (replay a recording: '
                                    'an MCAP file or a ROS 1 bag, told apart by its content)'),
    Param("device_id", "#1", str, 'OpenNI2 device: "#1" (first device), a URI or a serial number'),
    Param("width", 640, int, "OpenNI2 video mode width"),
    Param("height", 480, int, "OpenNI2 video mode height"),
    Param("fps", 30, int, "OpenNI2 video mode frame rate"),
    Param("recording", "", str, "the recording to replay (driver mcap or bag)", path=True),
    Param("rate", 1.0, float, "replay speed (1 = real time, 0 = as fast as possible)"),
    Param("loop", False, bool, "replay the recording again from the start when it ends"),
    Param("start_offset", 0.0, float, "seconds of the recording to skip"),
    Param("skip_late", False, bool, "replay like a live camera: a frame already a period late (the node is behind) "
                                    "is dropped, not published late (~stats/skipped_frames)"),
    Param("rgb_frame_id", "camera_rgb_optical_frame", str, "frame_id of the colour images and camera_info"),
    Param("depth_frame_id", "camera_rgb_optical_frame", str, "frame_id of the depth images (registered to rgb)"),
    Param("restamp", True, bool, "stamp messages with the publishing time (false: keep the source's stamps)"),
    Param("publish_odom", True, bool, "publish the recording's odometry (heading and position) on odom"),
    Param("odom_frame_id", "odom", str, "frame_id of odom"),
    Param("base_frame_id", "base_link", str, "child_frame_id of odom"),
    Param("publish_odom_tf", True, bool, "broadcast odom → base_link from the odometry it publishes (when nothing "
                                         "else in the graph does)"),
    Param("publish_truth", True, bool, "publish a labelled recording's ground truth on ground_truth"),
    Param("publish_marks", True, bool, "publish a recording's room marks on /semloc/room_mark, each with the first "
                                       "frame at or after it (stamped like that frame)"),
    Param("exit_at_end", False, bool, "shut the node down at the end of the recording (default: stay up, idle)"),
    diagnostics_param(),
]

#: names as the launch files wire them, relative to the robot's namespace (docs/ros.md)
INTERFACE = COMMON_INTERFACE + [
    Iface("pub", "camera/rgb/image_raw", "sensor_msgs/Image", "colour, rgb8"),
    Iface("pub", "camera/rgb/camera_info", "sensor_msgs/CameraInfo", "colour intrinsics"),
    Iface("pub", "camera/depth/image_raw", "sensor_msgs/Image", "depth, 16UC1 mm, registered to rgb"),
    Iface("pub", "camera/depth/camera_info", "sensor_msgs/CameraInfo", "depth intrinsics"),
    Iface("pub", "odom", "nav_msgs/Odometry", "the recording's odometry (heading and position)",
          "~publish_odom, a recording"),
    Iface("pub", "ground_truth", "std_msgs/String", "a labelled recording's truth (JSON with the image stamp)",
          "~publish_truth, a recording"),
    Iface("pub", "/semloc/room_mark", "semloc/RoomMark", "the recording's room marks, with the frames they precede (latched)",
          "~publish_marks, a recording"),
    Iface("pub", "/tf", "tf2_msgs/TFMessage", "odom → base_link", "~publish_odom_tf, a recording"),
    Iface("tf", "odom → base_link", "~odom_frame_id → ~base_frame_id", "the odometry as a transform",
          "~publish_odom_tf, a recording"),
]


def driver_spec(p: dict) -> tuple[str, dict]:
    """(open_driver spec, keyword arguments) from the node's parameters."""
    if p["driver"] == "openni2":
        return f"openni2://{p['device_id']}", {}
    if p["driver"] in ("mcap", "bag"):
        if not p["recording"]:
            raise ParamError(f"parameter ~recording is required with ~driver {p['driver']} (the recording to replay)")
        from semloc.drivers.recording import recording_format

        # the file's content decides (an MCAP file or a ROS 1 bag), whichever of the two ~driver names
        scheme = recording_format(p["recording"]) or p["driver"]
        return f"{scheme}://{p['recording']}", {"rate": p["rate"], "loop": p["loop"],
                                                "start_offset": p["start_offset"], "skip_late": p["skip_late"]}
    raise ParamError(f'parameter ~driver={p["driver"]!r} must be "openni2", "mcap" or "bag"')


def _video_mode(driver, p):
    if p["driver"] != "openni2":
        return None
    modes = driver.video_modes()
    for m in modes:
        if (m.width, m.height, m.fps) == (p["width"], p["height"], p["fps"]) and m.pixel_format == "rgb8":
            return m
    for m in modes:
        if (m.width, m.height, m.fps) == (p["width"], p["height"], p["fps"]):
            return m
    raise ParamError(f"no OpenNI2 mode {p['width']}x{p['height']}@{p['fps']} on {p['device_id']}; "
                     f"the device offers {', '.join(f'{m.width}x{m.height}@{m.fps}' for m in modes)}")


class CameraNode:
    def __init__(self, p: dict, driver):
        import rospy
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import String

        self.p = p
        self.driver = driver
        self.bad = BadMessages()
        self.frames = 0
        self.pub_rgb = rospy.Publisher("rgb/image_raw", Image, queue_size=2)
        self.pub_rgb_info = rospy.Publisher("rgb/camera_info", CameraInfo, queue_size=2)
        self.pub_depth = rospy.Publisher("depth/image_raw", Image, queue_size=2)
        self.pub_depth_info = rospy.Publisher("depth/camera_info", CameraInfo, queue_size=2)
        self.pub_odom = rospy.Publisher("odom", Odometry, queue_size=10) if p["publish_odom"] else None
        self.pub_truth = rospy.Publisher("ground_truth", String, queue_size=10) if p["publish_truth"] else None
        self.exit_code = 0
        self.pub_mark, self.mark_events, self.mark_next = None, [], 0
        if p["driver"] != "openni2" and p["publish_marks"]:
            from semloc.drivers.marks import MARK_TOPIC, MarkError, mark_events, read_marks
            from semloc.msg import RoomMark

            self.pub_mark = rospy.Publisher(MARK_TOPIC, RoomMark, queue_size=20, latch=True)  # late subscribers: the mark in force
            try:
                self.mark_events = [(int(round(t * 1e9)), room, scene)
                                    for t, room, scene in mark_events(read_marks(p["recording"]))]
            except MarkError as exc:
                rospy.logwarn(f"camera_node: the recording's room marks are not replayed: {exc}")
        self.tf_pub = None
        if p["publish_odom"] and p["publish_odom_tf"]:
            import tf2_ros

            self.tf_pub = tf2_ros.TransformBroadcaster()
        self.meter = RateMeter()
        self.ended = False
        self.diag = Diagnostics(f"camera {p['driver']} {p['device_id'] if p['driver'] == 'openni2' else p['recording']}")
        self.diag.add("camera", self.diag_camera)

    def diag_camera(self, stat):
        p = self.p
        stat.add("driver", p["driver"])
        stat.add("frames", str(self.frames))
        stat.add("bad frames", str(self.bad.count))
        expected = p["fps"] if p["driver"] == "openni2" else None
        rate_status(stat, self.meter, "camera", expected)
        if self.ended:
            stat.summary(Diagnostics.OK, f"end of recording after {self.frames} frames")
        elif self.meter.idle() > 2.0:
            stat.summary(Diagnostics.ERROR if p["driver"] == "openni2" else Diagnostics.WARN,
                         f"no frame for {self.meter.idle():.1f} s")

    def publish(self, frame) -> None:
        import rospy

        from semloc.ros import convert

        p = self.p
        stamp = rospy.Time.now() if p["restamp"] else convert.stamp_from_ns(frame.stamp_ns)
        try:
            rgb = convert.image_to_msg(frame.color, stamp, p["rgb_frame_id"], "rgb8")
            depth = convert.image_to_msg(frame.depth, stamp, p["depth_frame_id"], "16UC1")
        except (ValueError, TypeError) as exc:
            self.bad.drop(f"driver frame {frame.seq}", exc)
            return
        # Odometry and truth first: a consumer of the image finds them already there.
        if self.pub_odom is not None and frame.odom_heading is not None:
            odom = convert.odometry_msg(frame.odom_heading, stamp, p["odom_frame_id"], p["base_frame_id"],
                                        xy=getattr(frame, "odom_xy", None))
            if self.tf_pub is not None:
                self.tf_pub.sendTransform(convert.odometry_transform_msg(odom))
            self.pub_odom.publish(odom)
        if self.pub_truth is not None and frame.truth:
            self.pub_truth.publish(convert.truth_msg(frame.truth, stamp))
        if self.mark_events:
            self._publish_marks(frame, stamp)
        self.pub_rgb_info.publish(convert.camera_info_msg(frame.intrinsics, stamp, p["rgb_frame_id"]))
        self.pub_depth_info.publish(convert.camera_info_msg(frame.intrinsics, stamp, p["depth_frame_id"]))
        self.pub_depth.publish(depth)
        self.pub_rgb.publish(rgb)
        self.frames += 1
        self.meter.tick()
        if self.frames % 30 == 0:
            try:
                rospy.set_param("~stats/frames", self.frames)
                rospy.set_param("~stats/skipped_frames", int(getattr(self.driver, "frames_skipped", 0)))
            except Exception:  # the master is gone at shutdown
                pass

    def _publish_marks(self, frame, stamp) -> None:
        """The recorded marks due by this frame (recorded stamps), stamped like it (or as recorded)."""
        from semloc.msg import RoomMark
        from semloc.ros import convert

        rec = int(frame.extras.get("recorded_stamp_ns", frame.stamp_ns))
        if self.mark_next and rec < self.mark_events[self.mark_next - 1][0]:
            self.mark_next = 0  # the replay looped: the tour's marks again
        while self.mark_next < len(self.mark_events) and self.mark_events[self.mark_next][0] <= rec:
            t_ns, room, scene = self.mark_events[self.mark_next]
            msg = RoomMark(room=room, scene=scene)
            msg.header.stamp = stamp if self.p["restamp"] else convert.stamp_from_ns(t_ns)
            self.pub_mark.publish(msg)
            self.mark_next += 1

    def spin(self) -> int:
        import rospy

        from semloc.drivers import DriverError
        from semloc.drivers.base import DriverTimeout

        ended = False
        while not rospy.is_shutdown():
            if ended:
                rospy.sleep(0.2)
                continue
            try:
                frame = self.driver.read(timeout=0.5)
            except DriverTimeout:
                continue  # no frame due within 0.5 s: check for shutdown and wait again
            except DriverError as exc:
                if self.p["driver"] == "openni2":
                    rospy.logerr(f"camera_node: the camera stopped: {exc}; exiting (robot.launch restarts the node)")
                    _set_attempts(1)  # the restarted node is a retry: it logs at debug level
                    self.exit_code = NO_CAMERA
                    rospy.signal_shutdown(str(exc))
                    break
                rospy.logerr(f"camera_node: {exc}; no more frames")
                frame = None
            if frame is None:
                if self.p["driver"] == "openni2":
                    continue  # a timeout: the Xtion had no frame in 0.5 s
                rospy.loginfo(f"camera_node: end of recording after {self.frames} frames")
                self.ended = True
                if self.p["exit_at_end"]:
                    rospy.signal_shutdown("end of recording")
                    break
                ended = True
                continue
            self.publish(frame)
        return self.exit_code


#: exit code of a camera_node that found no camera (2: a configuration error)
NO_CAMERA = 3


def _attempts() -> int:
    import rospy

    try:
        n = rospy.get_param("~stats/start_attempts", 0)
    except Exception:
        return 0
    return n if isinstance(n, int) and not isinstance(n, bool) and n >= 0 else 0


def _set_attempts(n: int) -> None:
    import rospy

    try:
        rospy.set_param("~stats/start_attempts", int(n))
    except Exception:  # the master is gone: nothing to remember
        pass


def main(argv=None) -> int:
    import rospy

    from semloc.drivers import DriverError

    try:
        from semloc.drivers import open_driver
    except ImportError:  # older semloc.drivers without the re-export
        from semloc.drivers.registry import open_driver

    rospy.init_node("camera_node", argv=argv)
    try:
        p = read_params(PARAMS)
        spec, kw = driver_spec(p)
    except ParamError as exc:
        return fatal(f"camera_node: {exc}")
    attempts = _attempts()
    try:
        driver = open_driver(spec, **kw)  # made and opened
        driver.start(_video_mode(driver, p))
    except ParamError as exc:
        return fatal(f"camera_node: cannot start {spec}: {exc}")
    except (DriverError, OSError, ValueError) as exc:
        if p["driver"] != "openni2":
            return fatal(f"camera_node: cannot start {spec}: {exc}")
        # No camera: say so once; a restarted node (robot.launch respawns it) is a retry and says it at debug.
        _set_attempts(attempts + 1)
        if attempts == 0:
            rospy.logerr(f"camera_node: no camera: cannot start {spec}: {exc}. robot.launch retries every "
                         f"respawn_delay seconds; the retries are logged at debug level")
        else:
            rospy.logdebug(f"camera_node: still no camera (attempt {attempts + 1}): {exc}")
        return NO_CAMERA
    if attempts:
        rospy.loginfo(f"camera_node: found the camera {spec} after {attempts + 1} attempts")
        _set_attempts(0)
    rospy.on_shutdown(driver.close)
    rospy.loginfo(f"camera_node: streaming {spec} on {rospy.resolve_name('rgb/image_raw')}")
    try:
        return CameraNode(p, driver).spin()
    finally:
        driver.close()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
