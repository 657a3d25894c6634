"""recognition_node: images to detections and scene estimates.

Subscribes ``camera/rgb/image_raw``, ``camera/depth/image_raw`` (paired by
stamp) and ``camera/rgb/camera_info``; for each pair calls
``semloc.pipeline.Pipeline.recognize`` and publishes

    scene        semloc/SceneEstimate   P0(ξ) and P(ξ | O), the map's scene order
    detections   semloc/DetectionArray  the image's objects, header = the image's

both stamped with the image's stamp. When recognition is slower than the
camera, the newest pair wins and older ones are dropped (counted in
``~stats/dropped_frames``), so latency does not grow.

``~detector`` chooses the detector backend (``svm``, ``onnx`` with ``~model``,
``~class_map``, ``~conf_threshold``, ``~nms_threshold``; docs/perception.md).
``~detector: topic`` does not detect: it takes each image's detections from
``~detections_in`` (semloc/DetectionArray, stamped like the image), runs the
scene model on the image and publishes ``scene`` reclassified with them. When
``~detections_in`` is another topic than ``detections``, the detections are
also republished on ``detections`` in the map's classes (through
``~class_map``, positions from the depth image where they have a box but no
position); when it is ``detections`` itself (the default) localization_node
already has them and only ``scene`` is added.
"""
from __future__ import annotations

import collections
import sys
import threading

from semloc.ros.common import (COMMON_INTERFACE, BadMessages, Diagnostics, Iface, Param, ParamError, RateMeter,
                               diagnostics_param, fatal, rate_status, read_params)
from semloc.ros.pipeline_setup import RECOGNITION_PARAMS, make_pipeline

PARAMS = RECOGNITION_PARAMS + [
    Param("use_depth", True, bool, "pair each colour image with the depth image of the same stamp"),
    Param("pair_window", 10, int, "unpaired images kept while waiting for their partner"),
    Param("detections_in", "detections", str, "~detector topic: the DetectionArray topic of the external detector "
                                              "(one message per image, the image's stamp); another topic than "
                                              "detections is republished on detections in the map's classes"),
    diagnostics_param(),
]

INTERFACE = COMMON_INTERFACE + [
    Iface("sub", "camera/rgb/image_raw", "sensor_msgs/Image", "colour images"),
    Iface("sub", "camera/depth/image_raw", "sensor_msgs/Image", "depth images, paired by stamp", "~use_depth"),
    Iface("sub", "camera/rgb/camera_info", "sensor_msgs/CameraInfo", "intrinsics"),
    Iface("pub", "detections", "semloc/DetectionArray", "the image's objects, with its stamp",
          "not ~detector topic with ~detections_in detections"),
    Iface("sub", "~detections_in", "semloc/DetectionArray", "an external detector's detections (the parameter "
                                                             "names the topic)", "~detector topic"),
    Iface("pub", "scene", "semloc/SceneEstimate", "P0(ξ) and P(ξ|O), the map's scene order"),
]


class RecognitionNode:
    def __init__(self, p: dict, pipeline):
        import rospy
        from sensor_msgs.msg import CameraInfo, Image

        from semloc.msg import DetectionArray, SceneEstimate

        self.p = p
        self.pipeline = pipeline
        self.bad = BadMessages()
        self.intrinsics = None
        self.lock = threading.Condition()
        self.rgb = collections.OrderedDict()  # stamp_ns -> Image
        self.depth = collections.OrderedDict()
        self.pending = None  # newest (rgb, depth) pair waiting for the worker
        self.dropped = 0
        self.frames = 0
        self.external = pipeline.detector is not None and pipeline.detector.external
        self.images = collections.OrderedDict()  # topic: stamp_ns -> (rgb, depth) waiting for its detections
        self.dets_in = collections.OrderedDict()  # topic: stamp_ns -> DetectionArray waiting for its images
        same = rospy.resolve_name(p["detections_in"]) == rospy.resolve_name("detections")
        self.republish = not self.external or not same
        self.pub_det = rospy.Publisher("detections", DetectionArray, queue_size=10) if self.republish else None
        self.pub_scene = rospy.Publisher("scene", SceneEstimate, queue_size=10)
        big = 1 << 24
        self.subs = [
            rospy.Subscriber("camera/rgb/camera_info", CameraInfo, self.on_info, queue_size=1),
            rospy.Subscriber("camera/rgb/image_raw", Image, self.on_rgb, queue_size=2, buff_size=big),
        ]
        if p["use_depth"]:
            self.subs.append(rospy.Subscriber("camera/depth/image_raw", Image, self.on_depth, queue_size=2, buff_size=big))
        if self.external:
            self.subs.append(rospy.Subscriber(p["detections_in"], DetectionArray, self.on_detections, queue_size=10))
        self.meter = RateMeter()  # values: latency (s) image stamp -> publication
        self.diag = Diagnostics(f"semloc recognizer, map {pipeline.world.name or pipeline.world.path}")
        self.diag.add("recognition", self.diag_recognition)
        self.worker = threading.Thread(target=self.work, name="recognition", daemon=True)
        self.worker.start()

    def diag_recognition(self, stat):
        stat.add("frames", str(self.frames))
        stat.add("dropped frames (recognition behind the camera)", str(self.dropped))
        stat.add("bad messages", str(self.bad.count))
        rate_status(stat, self.meter, "recognition")
        if self.meter.total == 0:
            stat.summary(Diagnostics.OK, "waiting for images")

    # ---- callbacks: only pairing, no work
    def on_info(self, msg):
        from semloc.ros import convert

        try:
            self.intrinsics = convert.intrinsics_from_msg(msg)
        except convert.BadMessage as exc:
            self.bad.drop("camera/rgb/camera_info", exc)

    def _offer(self, mine, other, stamp, msg, is_rgb):
        with self.lock:
            if stamp in other:
                partner = other.pop(stamp)
                pair = (msg, partner) if is_rgb else (partner, msg)
                # everything older than this pair can never be paired now
                for buf in (self.rgb, self.depth):
                    for s in [s for s in buf if s < stamp]:
                        del buf[s]
                self._submit(pair)
            else:
                mine[stamp] = msg
                while len(mine) > self.p["pair_window"]:
                    mine.popitem(last=False)

    def _submit(self, pair):
        if self.external:  # wait for the detections of this image (or take them if they came first)
            from semloc.ros.convert import stamp_to_ns

            s = stamp_to_ns(pair[0].header.stamp)
            if s in self.dets_in:
                self._submit_work(pair + (self.dets_in.pop(s),))
            else:
                self.images[s] = pair
                while len(self.images) > self.p["pair_window"]:
                    self.images.popitem(last=False)
            return
        self._submit_work(pair)

    def _submit_work(self, work):
        if self.pending is not None:
            self.dropped += 1
        self.pending = work
        self.lock.notify()

    def on_detections(self, msg):
        from semloc.ros.convert import stamp_to_ns

        s = stamp_to_ns(msg.header.stamp)
        with self.lock:
            if s in self.images:
                self._submit_work(self.images.pop(s) + (msg,))
            else:
                self.dets_in[s] = msg
                while len(self.dets_in) > self.p["pair_window"]:
                    self.dets_in.popitem(last=False)

    def on_rgb(self, msg):
        from semloc.ros.convert import stamp_to_ns

        if not self.p["use_depth"]:
            with self.lock:
                self._submit((msg, None))
            return
        self._offer(self.rgb, self.depth, stamp_to_ns(msg.header.stamp), msg, True)

    def on_depth(self, msg):
        from semloc.ros.convert import stamp_to_ns

        self._offer(self.depth, self.rgb, stamp_to_ns(msg.header.stamp), msg, False)

    # ---- the worker: convert, recognize, publish
    def work(self):
        import rospy

        while not rospy.is_shutdown():
            with self.lock:
                while self.pending is None and not rospy.is_shutdown():
                    self.lock.wait(0.2)
                pair, self.pending = self.pending, None
            if pair is not None:
                self.process(*pair)

    def process(self, rgb, depth, det_msg=None):
        import numpy as np
        import rospy

        from semloc.drivers.base import CameraIntrinsics, Frame
        from semloc.ros import convert

        try:
            color = convert.color_from_msg(rgb)
            if depth is not None:
                d = convert.depth_from_msg(depth)
                if d.shape != color.shape[:2]:
                    raise convert.BadMessage(f"depth image {d.shape[1]}x{d.shape[0]} does not match colour image "
                                             f"{color.shape[1]}x{color.shape[0]} (is depth registered?)")
            else:
                d = np.zeros(color.shape[:2], np.uint16)
        except convert.BadMessage as exc:
            self.bad.drop("camera/rgb/image_raw", exc)
            return
        k = self.intrinsics
        if k is None or (k.width, k.height) != (color.shape[1], color.shape[0]):
            k = CameraIntrinsics.xtion(color.shape[1], color.shape[0])
        frame = Frame(color=color, depth=d, stamp_ns=convert.stamp_to_ns(rgb.header.stamp), seq=rgb.header.seq,
                      intrinsics=k)
        incoming = None
        if det_msg is not None:
            try:  # numbers checked here; labels are the external detector's (mapped by the recognizer)
                labels = list(dict.fromkeys(list(det_msg.class_names) + [m.class_name for m in det_msg.detections]))
                incoming = convert.detections_from_msg(det_msg, labels)
            except convert.BadMessage as exc:
                self.bad.drop(self.p["detections_in"], exc)
                return
        try:
            rec = self.pipeline.recognize(frame, incoming)
        except (ValueError, ArithmeticError) as exc:
            self.bad.drop("camera/rgb/image_raw", f"recognition failed: {exc}")
            return
        world = self.pipeline.world
        stamp, fid = rgb.header.stamp, rgb.header.frame_id
        self.pub_scene.publish(convert.scene_to_msg(world.scenes, rec.p0, rec.scene, stamp, fid))
        if self.pub_det is not None:
            self.pub_det.publish(convert.detections_to_msg(rec.detections, stamp, fid, world.objects))
        self.frames += 1
        self.meter.tick(max(0.0, (rospy.Time.now() - stamp).to_sec()))
        if self.frames % 30 == 0:
            rospy.set_param("~stats/frames", self.frames)
            rospy.set_param("~stats/dropped_frames", self.dropped)


def main(argv=None) -> int:
    import rospy

    rospy.init_node("recognition_node", argv=argv)
    try:
        p = read_params(PARAMS)
        pipeline = make_pipeline(p, need_recognizer=True)
    except (ParamError, ValueError, OSError) as exc:
        return fatal(f"recognition_node: {exc}")
    node = RecognitionNode(p, pipeline)
    det = pipeline.detector
    info = det.describe()
    ignored = (info.get("class_map") or {}).get("ignored")
    if ignored:
        rospy.loginfo(f"recognition_node: class map entries for classes the map lacks, ignored: {', '.join(ignored)}")
    src = f"; detections from {rospy.resolve_name(p['detections_in'])}" if node.external else ""
    rospy.loginfo(f"recognition_node: detector {det.name}, {len(pipeline.world.objects)} object classes, "
                  f"{len(pipeline.world.scenes)} scenes; waiting for {rospy.resolve_name('camera/rgb/image_raw')}{src}")
    rospy.spin()
    node.worker.join(timeout=2.0)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
