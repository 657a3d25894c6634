"""Simulated teleoperated RGB-D recordings: MCAP, ROS 1 profile.

:func:`simulate` chooses a walk over a world with
:func:`semloc.sim.walk.teleop_walk`, drives it in the world's layout
(:mod:`semloc.sim.motion`: true poses, odometry with drift), renders every frame with
:class:`semloc.sim.render.Renderer` and writes what an Xtion + a teleoperated
base would record (the format :mod:`semloc.drivers.mcap_replay` reads):

====================================================  ============================================
topic                                                 type
====================================================  ============================================
``/camera/rgb/image_raw/compressed`` (default)        sensor_msgs/CompressedImage, JPEG,
                                                      format ``"rgb8; jpeg compressed bgr8"``
``/camera/rgb/image_raw`` (``raw=True``)              sensor_msgs/Image, rgb8
``/camera/depth/image_raw/compressedDepth`` (default)  sensor_msgs/CompressedImage, format
                                                      ``"16UC1; compressedDepth png"``: 12-byte
                                                      ConfigHeader (int32 0, float32 0, float32 0)
                                                      + lossless 16-bit PNG
``/camera/depth/image_raw`` (``raw=True``)            sensor_msgs/Image, 16UC1, mm
``/camera/rgb/camera_info``                           sensor_msgs/CameraInfo (Xtion intrinsics)
``/odom``                                             nav_msgs/Odometry (odom -> base_link: the true
                                                      motion from the start pose, with drift)
``/cmd_vel``                                          geometry_msgs/Twist (teleop commands; 10 Hz and
                                                      whenever they change)
``/semloc/ground_truth``                              std_msgs/String, JSON per frame
``/semloc/room_mark`` (``marks`` not ``"none"``)        semloc/RoomMark on entering a room
====================================================  ============================================

Colour, depth, camera_info, odometry and ground truth of one frame share the
header stamp and MCAP log_time.  The same arguments give the same bytes.
"""
from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from semloc.sim.render import Renderer, true_scene  # noqa: F401  (true_scene re-exported)
from semloc.sim.walk import teleop_walk

T0_NS = 1_700_000_000_000_000_000  # recordings start at a fixed wall time: same seed, same bytes
COLOR_RAW = "/camera/rgb/image_raw"
COLOR_JPEG = "/camera/rgb/image_raw/compressed"
DEPTH_RAW = "/camera/depth/image_raw"
DEPTH_CD = "/camera/depth/image_raw/compressedDepth"
INFO = "/camera/rgb/camera_info"
ODOM, CMD_VEL, TRUTH, ROOM_MARK = "/odom", "/cmd_vel", "/semloc/ground_truth", "/semloc/room_mark"
OPTICAL_FRAME = "camera_rgb_optical_frame"
RESOLUTIONS = {"qvga": (320, 240), "vga": (640, 480)}
COMPRESSED_DEPTH_HEADER = struct.pack("<iff", 0, 0.0, 0.0)  # image_transport ConfigHeader: PNG, no quantisation


@dataclass
class Summary:
    path: str
    frames: int
    duration: float
    size_bytes: int
    width: int
    height: int
    fps: float
    compressed: bool
    seconds: float = 0.0  # wall time spent

    def __str__(self) -> str:
        mb = self.size_bytes / 1e6
        kind = "JPEG/PNG" if self.compressed else "raw"
        return (f"wrote {self.frames} frames ({self.duration:.1f} s at {self.fps:g} Hz, {self.width}x{self.height}, "
                f"{kind}) = {mb:.1f} MB to {self.path}")


def _stamp(ns: int):
    import genpy

    return genpy.Time(ns // 1_000_000_000, ns % 1_000_000_000)


def _header(ns: int, frame_id: str, seq: int):
    from std_msgs.msg import Header

    return Header(seq=seq, stamp=_stamp(ns), frame_id=frame_id)


def camera_info_msg(intr, ns: int, seq: int):
    from sensor_msgs.msg import CameraInfo

    fx, fy, cx, cy = intr.fx, intr.fy, intr.cx, intr.cy
    return CameraInfo(header=_header(ns, OPTICAL_FRAME, seq), height=intr.height, width=intr.width,
                      distortion_model="plumb_bob", D=[0.0] * 5, K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                      R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])


def encode_color(rgb: np.ndarray, ns: int, seq: int, raw: bool, jpeg_quality: int = 80):
    import cv2
    from sensor_msgs.msg import CompressedImage, Image

    h, w = rgb.shape[:2]
    if raw:
        return COLOR_RAW, Image(header=_header(ns, OPTICAL_FRAME, seq), height=h, width=w, encoding="rgb8",
                                is_bigendian=0, step=w * 3, data=rgb.tobytes())
    ok, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:  # pragma: no cover
        raise RuntimeError("JPEG encoding failed")
    return COLOR_JPEG, CompressedImage(header=_header(ns, OPTICAL_FRAME, seq), format="rgb8; jpeg compressed bgr8",
                                       data=buf.tobytes())


def encode_depth(depth: np.ndarray, ns: int, seq: int, raw: bool, png_level: int = 4):
    import cv2
    from sensor_msgs.msg import CompressedImage, Image

    h, w = depth.shape
    if raw:
        return DEPTH_RAW, Image(header=_header(ns, OPTICAL_FRAME, seq), height=h, width=w, encoding="16UC1",
                                is_bigendian=0, step=w * 2, data=depth.astype("<u2").tobytes())
    ok, buf = cv2.imencode(".png", depth, [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)])
    if not ok:  # pragma: no cover
        raise RuntimeError("PNG encoding failed")
    return DEPTH_CD, CompressedImage(header=_header(ns, OPTICAL_FRAME, seq), format="16UC1; compressedDepth png",
                                     data=COMPRESSED_DEPTH_HEADER + buf.tobytes())


def _twist(vx: float, wz: float):
    from geometry_msgs.msg import Twist

    t = Twist()
    t.linear.x, t.angular.z = float(vx), float(wz)
    return t


MARKS = ("none", "rooms", "scenes")
GEOMETRIC_VIEW_S = (2.0, 3.6)  # s per view of a geometric walk (it approaches 0.8-1.6 m at ~0.6 m/s)


def room_mark_msg(ns: int, seq: int, room: str, scene: str):
    from semloc.msg import RoomMark

    return RoomMark(header=_header(ns, "map", seq), room=room, scene=scene)


def walk_frames(world, lay, duration: float, fps: float, seed: int, start=None, kidnap_at=None,
                walk: str = "random") -> list:
    """The frames (poses and what is in view) of the walk :func:`simulate` renders for ``seed``:
    planned with estimated transit times and a 30 s margin, then cut at ``duration`` s. ``lay`` is
    the world's :class:`semloc.sim.layout.Layout`. Also used by benchmarks/bench_sim.py, so that it
    times the frames a recording is made of."""
    from semloc.sim.motion import geometric_schedule, transit_estimate

    walk_rng = np.random.default_rng([seed, 1])
    n_frames = max(1, int(round(duration * fps)))
    segs = teleop_walk(world, duration + 30.0, walk_rng, start=start, kidnap_at=kidnap_at, view_s=GEOMETRIC_VIEW_S,
                       transit_time=transit_estimate(lay), walk=walk)
    return geometric_schedule(world, lay, segs, fps, walk_rng, n_frames=n_frames)


def simulate(world, out: str, duration: float = 120.0, seed: int = 0, width: int = 320, height: int = 240,
             fps: float = 30.0, raw: bool = False, kidnap_at: Optional[float] = None, start: Optional[int] = None,
             scene_of: Optional[dict] = None, jpeg_quality: int = 80, progress: Optional[Callable] = None,
             renderer: Optional[Renderer] = None, marks: str = "rooms", walk: str = "random") -> Summary:
    """Render a walk of ``duration`` s over ``world`` into the MCAP file ``out``.

    The walk is driven in the world's layout (:mod:`semloc.sim.motion`; a map
    without positions is laid out by :func:`semloc.sim.layout.auto_layout`):
    images, ``/odom`` and the ground truth's ``pose`` agree with it.
    ``start``: index of the first node (random if None).  ``marks``: the
    ``/semloc/room_mark`` messages a teleoperator would record on entering a
    room — ``"rooms"`` (room = supernode id, scene ""), ``"scenes"`` (also its
    true scene) or ``"none"``.  ``walk``: ``"random"`` (a random walk) or
    ``"cover"`` (a covering tour that drives every edge and views every node
    first, :func:`semloc.sim.walk.teleop_walk`).  ``progress``: a callable taking the frame
    iterable (e.g. a tqdm factory).  The file is written to a temporary name
    beside ``out`` and renamed at the end, so a failure never leaves a partial
    file at ``out``; what was recorded before a failure or an interruption is
    kept as ``out + ".partial"`` (a cut recording, which the replay driver
    reads up to its last complete chunk; docs/reliability.md).
    """
    import time

    from mcap_ros1.writer import Writer
    from nav_msgs.msg import Odometry as OdometryMsg
    from std_msgs.msg import String

    from semloc.sim.layout import Layout
    from semloc.sim.motion import Odometry

    if marks not in MARKS:
        raise ValueError(f"marks {marks!r}: expected one of {', '.join(MARKS)}")
    t_start = time.perf_counter()
    lay = renderer.layout if renderer is not None else Layout.from_world(world)
    frames = walk_frames(world, lay, duration, fps, seed, start=start, kidnap_at=kidnap_at, walk=walk)
    odo = Odometry(np.random.default_rng([seed, 2]))
    render_rng = np.random.default_rng([seed, 4])
    rend = renderer or Renderer(world, width, height, seed=seed, scene_of=scene_of, layout=lay)
    scenes = [true_scene(world, m, scene_of) for m in range(world.M)]
    cmd_every = max(1, int(round(fps / 10.0)))

    from semloc.util import atomic_output

    out = os.fspath(out)
    with atomic_output(out, "wb", flag="--out", make_dirs=True) as fh:
        writer = Writer(fh)
        last_cmd = None
        last_room = None
        n_marks = 0
        it = progress(frames) if progress else frames
        for k, fr in enumerate(it):
            ns = T0_NS + int(round(fr.t * 1e9))
            vx, wz_cmd = fr.cmd
            x, y, h_odo, v_odo, w_odo = odo.step(fr.t, fr.pose, fr.carried)
            od = OdometryMsg()
            od.header = _header(ns, "odom", k)
            od.child_frame_id = "base_link"
            od.pose.pose.position.x, od.pose.pose.position.y = x, y
            od.pose.pose.orientation.z = math.sin(h_odo / 2)
            od.pose.pose.orientation.w = math.cos(h_odo / 2)
            od.twist.twist.linear.x = v_odo
            od.twist.twist.angular.z = w_odo
            writer.write_message(ODOM, od, log_time=ns, publish_time=ns)
            if (vx, wz_cmd) != last_cmd or k % cmd_every == 0:
                writer.write_message(CMD_VEL, _twist(vx, wz_cmd), log_time=ns, publish_time=ns)
                last_cmd = (vx, wz_cmd)
            m = int(fr.room)
            if marks != "none" and m != last_room:
                msg = room_mark_msg(ns, n_marks, str(world.supernodes[m].id), scenes[m] if marks == "scenes" else "")
                writer.write_message(ROOM_MARK, msg, log_time=ns, publish_time=ns)
                n_marks += 1
            last_room = m
            rf = rend.render(fr, render_rng)
            topic, msg = encode_color(rf.color, ns, k, raw, jpeg_quality)
            writer.write_message(topic, msg, log_time=ns, publish_time=ns)
            topic, msg = encode_depth(rf.depth, ns, k, raw)
            writer.write_message(topic, msg, log_time=ns, publish_time=ns)
            writer.write_message(INFO, camera_info_msg(rend.intr, ns, k), log_time=ns, publish_time=ns)
            truth = {"stamp_ns": ns, "node": None if fr.node is None else world.nodes[fr.node].id,
                     "supernode": world.supernodes[m].id, "scene": scenes[m],
                     "at_node": world.nodes[fr.at_node].id, "kidnap": bool(fr.kidnap), "objects": rf.objects,
                     "pose": [round(v, 4) for v in fr.pose],
                     "odom_to_map": [round(float(v), 4) for v in odo.origin],
                     "door": None if fr.door is None else world.nodes[fr.door].id}
            writer.write_message(TRUTH, String(data=json.dumps(truth, separators=(",", ":"))), log_time=ns,
                                 publish_time=ns)
        writer.finish()
    return Summary(out, len(frames), len(frames) / fps, os.path.getsize(out), rend.width, rend.height, fps,
                   not raw, time.perf_counter() - t_start)
