"""A node's camera input: colour + depth (+ camera_info) topics, raw or compressed, paired by stamp.

Used by recognition_node. Subscribes, in the node's namespace,

    camera/rgb/image_raw          sensor_msgs/Image            (~image_transport raw)
    camera/rgb/image_raw/compressed  sensor_msgs/CompressedImage  (compressed: JPEG/PNG)
    camera/depth/image_raw        sensor_msgs/Image            (raw: 16UC1 mm / 32FC1 m)
    camera/depth/image_raw/compressedDepth  sensor_msgs/CompressedImage  (compressed)
    camera/depth/image_raw/compressed       sensor_msgs/CompressedImage  (auto only: a bare 16-bit PNG)
    camera/rgb/camera_info        sensor_msgs/CameraInfo

as image_transport names them: the transport topics hang below the *resolved*
base topic, so remapping ``camera/rgb/image_raw:=/other/image`` moves
``/other/image/compressed`` with it. ``~image_transport: auto`` (default)
subscribes to every variant and keeps, per stream (colour, depth), the first
that delivers a message (the others are unsubscribed, logged once);
``raw``/``compressed`` subscribe to that variant only.

Colour and depth with the same header stamp form a pair; the newest pair
waits for the worker in a slot of one (newest wins: a pair that is replaced
before the worker took it is counted as ``superseded``), so a slow
recognizer drops frames instead of queueing them and its latency stays one
frame. Every dropped message is counted in the node's
:class:`semloc.ros.common.BadMessages` by reason: ``queue_overflow`` (gaps in
header.seq: rospy's subscriber queue of ``~image_queue`` overflowed),
``unpaired`` (no partner within ``~pair_window`` images, or older than a pair
already taken), ``superseded``, ``bad_content`` (decoding failed). Decoding
is :mod:`semloc.drivers.ros_images`, the same as the replay drivers'.
"""
from __future__ import annotations

import collections
import threading
from typing import Optional

from semloc.drivers import ros_images
from semloc.ros.common import BadMessages, Param, ParamError

TRANSPORTS = ("auto", "raw", "compressed")

PARAMS = [
    Param("image_transport", "auto", str, 'camera images: "raw" (sensor_msgs/Image), "compressed" '
          '(image_transport\'s .../compressed colour and .../compressedDepth depth) or "auto" (the first '
          'variant that delivers, per stream)'),
    Param("use_depth", True, bool, "pair each colour image with the depth image of the same stamp"),
    Param("pair_window", 10, int, "unpaired images kept while waiting for their partner"),
    Param("image_queue", 2, int, "rospy subscriber queue of each image topic (overflow is counted as dropped)"),
]

#: stream -> [(topic suffix below the base topic, "raw"|"compressed")]
_VARIANTS = {
    "color": [("", "raw"), ("/compressed", "compressed")],
    "depth": [("", "raw"), ("/compressedDepth", "compressed"), ("/compressed", "compressed")],
}
_BASES = {"color": "camera/rgb/image_raw", "depth": "camera/depth/image_raw"}


def check_params(p: dict) -> None:
    if p["image_transport"] not in TRANSPORTS:
        raise ParamError(f'parameter ~image_transport={p["image_transport"]!r} must be one of '
                         f'{", ".join(TRANSPORTS)}')
    if p["pair_window"] < 1:
        raise ParamError(f'parameter ~pair_window={p["pair_window"]} must be >= 1')
    if p["image_queue"] < 1:
        raise ParamError(f'parameter ~image_queue={p["image_queue"]} must be >= 1')


def frame_from_msgs(color_msg, depth_msg=None, info_msg=None, seq: Optional[int] = None):
    """A :class:`semloc.drivers.Frame` from ROS messages (BadMessage names what is wrong).

    Depth absent: an all-zero depth (no reading). camera_info absent or of
    another size: scaled (ros_images.intrinsics_from_camera_info), nominal
    Xtion intrinsics when there is none."""
    import numpy as np

    from semloc.drivers.base import CameraIntrinsics, Frame

    if depth_msg is not None:
        color, depth = ros_images.decode_pair(color_msg, depth_msg)
    else:
        color = ros_images.decode_color(color_msg)
        depth = np.zeros(color.shape[:2], np.uint16)
    h, w = depth.shape
    intr = (ros_images.intrinsics_from_camera_info(info_msg, w, h) if info_msg is not None
            else CameraIntrinsics.xtion(w, h))
    header = color_msg.header
    return Frame(color=color, depth=depth, stamp_ns=ros_images.stamp_ns(header),
                 seq=int(header.seq) if seq is None else seq, intrinsics=intr)


class ImagePairs:
    """Subscriptions, pairing and the newest-wins slot; ``take(timeout)`` gives the worker a pair.

    ``join=(topic, message class)``: each pair also waits for the message of
    its stamp on that topic (an external detector's DetectionArray), and
    ``take`` hands out the three together; unmatched ones beyond
    ``~pair_window`` are counted ``unpaired``."""

    def __init__(self, p: dict, bad: BadMessages, join: Optional[tuple] = None):
        import rospy
        from sensor_msgs.msg import CameraInfo, CompressedImage, Image

        check_params(p)
        self.p = p
        self.bad = bad
        self.lock = threading.Condition()
        self.buffers = {"color": collections.OrderedDict(), "depth": collections.OrderedDict()}  # stamp -> (topic, msg)
        self.pending = None  # newest (color, depth) pair waiting for the worker
        self.taken_stamp = -1  # stamp of the newest pair handed out (older images can never be used)
        self.info = None
        self.locked: dict = {}  # stream -> topic chosen (auto)
        self.superseded = 0
        self.pairs = 0
        self.subs: dict = {}  # topic -> (stream, Subscriber)
        streams = ["color"] + (["depth"] if p["use_depth"] else [])
        big = 1 << 24
        for stream in streams:
            base = rospy.resolve_name(_BASES[stream])
            for suffix, kind in _VARIANTS[stream]:
                if p["image_transport"] != "auto" and kind != p["image_transport"]:
                    continue
                if p["image_transport"] == "compressed" and stream == "depth" and suffix == "/compressed":
                    continue  # compressed depth is image_transport's compressedDepth
                topic = base + suffix
                cls = Image if kind == "raw" else CompressedImage
                sub = rospy.Subscriber(topic, cls, self._callback, callback_args=(stream, topic),
                                       queue_size=p["image_queue"], buff_size=big)
                self.subs[topic] = (stream, sub)
        self.info_sub = rospy.Subscriber("camera/rgb/camera_info", CameraInfo, self._on_info, queue_size=1)
        self.join_sub = None
        self.waiting = collections.OrderedDict()  # stamp -> pair waiting for its joined message
        self.joined = collections.OrderedDict()  # stamp -> joined message waiting for its images
        if join is not None:
            self.join_sub = rospy.Subscriber(join[0], join[1], self._on_join, queue_size=10)

    def topics(self, stream: str) -> list[str]:
        return [t for t, (s, _) in self.subs.items() if s == stream]

    # ---- callbacks: only bookkeeping, no decoding
    def _on_info(self, msg):
        try:
            ros_images.intrinsics_from_camera_info(msg)
        except ros_images.BadMessage as exc:
            self.bad.drop(self.info_sub.name, exc)  # the previous camera_info (or the nominal one) stays
            return
        self.info = msg

    def _lock_transport(self, stream: str, topic: str) -> bool:
        """auto: the first topic of a stream to deliver wins; False for a message of a losing topic."""
        chosen = self.locked.get(stream)
        if chosen == topic:
            return True
        if chosen is not None:
            return False
        self.locked[stream] = topic
        others = [t for t, (s, _) in self.subs.items() if s == stream and t != topic]
        if others:
            import rospy

            rospy.loginfo(f"{stream} images on {topic}; not listening to {', '.join(others)}")
            for t in others:
                self.subs.pop(t)[1].unregister()
        return True

    def _arrived(self, topic: str, msg) -> Optional[int]:
        """Every incoming message: count what its publisher lost before it; its stamp (None: dropped, bad)."""
        self.bad.watch(topic, msg)
        try:
            return ros_images.stamp_ns(msg.header)
        except (ros_images.BadMessage, AttributeError) as exc:
            self.bad.drop(topic, exc)
            return None

    def _callback(self, msg, args):
        stream, topic = args
        stamp = self._arrived(topic, msg)
        if stamp is None:
            return
        with self.lock:
            if not self._lock_transport(stream, topic):
                return
            if not self.p["use_depth"]:
                self._paired((msg, None), stamp, topic)
                return
            if stamp <= self.taken_stamp:
                self.bad.drop(topic, f"image of stamp {stamp} arrived after a newer pair was taken", "unpaired")
                return
            other = "depth" if stream == "color" else "color"
            mine, theirs = self.buffers[stream], self.buffers[other]
            if stamp in theirs:
                partner_topic, partner = theirs.pop(stamp)
                pair = (msg, partner) if stream == "color" else (partner, msg)
                # everything older than this pair can never be paired now
                for s_name, buf in self.buffers.items():
                    for s in [s for s in buf if s < stamp]:
                        t, _ = buf.pop(s)
                        self.bad.drop(t, f"no {'depth' if s_name == 'color' else 'colour'} image of stamp {s}",
                                      "unpaired")
                self._paired(pair, stamp, topic)
            else:
                if stamp in mine:  # the same stamp twice on one stream: keep the newest
                    self.bad.drop(topic, f"a second image of stamp {stamp}", "unpaired")
                mine[stamp] = (topic, msg)
                while len(mine) > self.p["pair_window"]:
                    s, (t, _) = mine.popitem(last=False)
                    self.bad.drop(t, f"no partner of stamp {s} within ~pair_window={self.p['pair_window']} images",
                                  "unpaired")

    def _paired(self, pair, stamp: int, topic: str):
        """A complete image pair: to the worker, or to wait for its joined message."""
        if self.join_sub is None:
            self._submit(pair + (None,), stamp, topic)
            return
        if stamp in self.joined:
            self._submit(pair + (self.joined.pop(stamp),), stamp, topic)
            return
        self.waiting[stamp] = pair
        while len(self.waiting) > self.p["pair_window"]:
            s, old = self.waiting.popitem(last=False)
            self.bad.drop(topic, f"no {self.join_sub.name} message of stamp {s} within ~pair_window", "unpaired",
                          n=1 if old[1] is None else 2)

    def _on_join(self, msg):
        topic = self.join_sub.name
        stamp = self._arrived(topic, msg)
        if stamp is None:
            return
        with self.lock:
            if stamp in self.waiting:
                self._submit(self.waiting.pop(stamp) + (msg,), stamp, topic)
                return
            self.joined[stamp] = msg
            while len(self.joined) > self.p["pair_window"]:
                s, _ = self.joined.popitem(last=False)
                self.bad.drop(topic, f"no image pair of stamp {s} within ~pair_window", "unpaired")

    def _submit(self, work, stamp: int, topic: str):
        if self.pending is not None:
            old = self.pending[0]
            self.superseded += 1
            self.bad.drop(topic, "the recognizer was busy and a newer image pair arrived", "superseded",
                          n=sum(m is not None for m in old))
        self.pending = (work, stamp)
        self.lock.notify()

    def take(self, timeout: float = 0.2):
        """The newest (colour msg, depth msg or None, camera_info or None, joined msg or None), or None
        after ``timeout``."""
        with self.lock:
            if self.pending is None:
                self.lock.wait(timeout)
            if self.pending is None:
                return None
            (color, depth, extra), stamp = self.pending
            self.pending = None
            self.taken_stamp = max(self.taken_stamp, stamp)
            self.pairs += 1
            return color, depth, self.info, extra

    def wake(self):
        with self.lock:
            self.lock.notify_all()
