"""recognition_node: images to detections and scene estimates.

Subscribes ``camera/rgb/image_raw``, ``camera/depth/image_raw`` (paired by
stamp; raw or image_transport's ``compressed``/``compressedDepth``, see
:mod:`semloc.ros.image_inputs`) and ``camera/rgb/camera_info``; for each
pair calls ``semloc.pipeline.Pipeline.recognize`` and publishes

    scene        semloc/SceneEstimate   P0(ξ) and P(ξ | O), the map's scene order
    detections   semloc/DetectionArray  the image's objects, header = the image's

both stamped with the image's stamp. When recognition is slower than the
camera, the newest pair wins and older ones are dropped (counted in
``~bad_messages`` by reason and in ``~stats/dropped_frames``), so latency
does not grow.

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

import sys
import threading

from semloc.ros import image_inputs
from semloc.ros.common import (COMMON_INTERFACE, BadMessages, Diagnostics, Iface, Param, ParamError, RateMeter,
                               diagnostics_param, fatal, rate_status, read_params)
from semloc.ros.pipeline_setup import RECOGNITION_PARAMS, make_pipeline

PARAMS = RECOGNITION_PARAMS + image_inputs.PARAMS + [
    Param("detections_in", "detections", str, "~detector topic: the DetectionArray topic of the external detector "
                                              "(one message per image, the image's stamp); another topic than "
                                              "detections is republished on detections in the map's classes"),
    diagnostics_param(),
]

INTERFACE = COMMON_INTERFACE + [
    Iface("sub", "camera/rgb/image_raw", "sensor_msgs/Image", "colour images (raw; ~image_transport auto keeps "
                                                               "the variant that delivers first)"),
    Iface("sub", "camera/depth/image_raw", "sensor_msgs/Image", "depth images, paired by stamp", "~use_depth"),
    Iface("sub", "camera/rgb/image_raw/compressed", "sensor_msgs/CompressedImage", "colour images, JPEG or PNG",
          "~image_transport compressed"),
    Iface("sub", "camera/depth/image_raw/compressedDepth", "sensor_msgs/CompressedImage",
          "depth images, PNG after the compressedDepth header", "~image_transport compressed"),
    Iface("sub", "camera/depth/image_raw/compressed", "sensor_msgs/CompressedImage", "depth images, a bare 16-bit PNG",
          "~image_transport auto, before the first depth image"),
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

        from semloc.msg import DetectionArray, SceneEstimate

        self.p = p
        self.pipeline = pipeline
        self.bad = BadMessages()
        self.frames = 0
        self.external = pipeline.detector is not None and pipeline.detector.external
        same = rospy.resolve_name(p["detections_in"]) == rospy.resolve_name("detections")
        self.republish = not self.external or not same
        self.pub_det = rospy.Publisher("detections", DetectionArray, queue_size=10) if self.republish else None
        self.pub_scene = rospy.Publisher("scene", SceneEstimate, queue_size=10)
        # images (raw or compressed), paired by stamp; with an external detector, joined with its detections
        self.inputs = image_inputs.ImagePairs(p, self.bad,
                                              join=(p["detections_in"], DetectionArray) if self.external else None)
        self.meter = RateMeter()  # values: latency (s) image stamp -> publication
        self.diag = Diagnostics(f"semloc recognizer, map {pipeline.world.name or pipeline.world.path}")
        self.diag.add("recognition", self.diag_recognition)
        self.worker = threading.Thread(target=self.work, name="recognition", daemon=True)
        self.worker.start()

    @property
    def dropped(self) -> int:
        """Image pairs replaced by a newer one before the recognizer took them."""
        return self.inputs.superseded

    def diag_recognition(self, stat):
        stat.add("frames", str(self.frames))
        stat.add("dropped frames (recognition behind the camera)", str(self.dropped))
        stat.add("bad messages", str(self.bad.count))
        for reason, n in self.bad.counts().items():
            if n:
                stat.add(f"dropped: {reason}", str(n))
        rate_status(stat, self.meter, "recognition")
        if self.meter.total == 0:
            stat.summary(Diagnostics.OK, "waiting for images")

    # ---- the worker: convert, recognize, publish
    def work(self):
        import rospy

        while not rospy.is_shutdown():
            got = self.inputs.take(0.2)
            if got is not None:
                self.process(*got)

    def process(self, rgb, depth, info=None, det_msg=None):
        import rospy

        from semloc.ros import convert

        topic = self.inputs.locked.get("color", "camera/rgb/image_raw")
        n_images = 1 if depth is None else 2
        try:
            frame = image_inputs.frame_from_msgs(rgb, depth, info)
        except convert.BadMessage as exc:
            self.bad.drop(topic, exc, n=n_images)
            return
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
            self.bad.drop(topic, f"recognition failed: {exc}", n=n_images)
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
