"""recognition_node with the detector backends, on a real roscore (the fixtures of test_ros_graph.py):

* ``~detector: onnx`` with an ONNX model built here: the node publishes, image for image, the detections
  that ``semloc replay --detector onnx`` computes offline on the same recording;
* ``~detector: topic``: detections in a detector's own labels on ``~detections_in`` come back on
  ``detections`` in the map's classes (class map, positions from depth), and ``scene`` is the scene
  model's P0 reclassified with them;
* a broken model file, a class map naming an unknown class and an unsupported output layout stop the
  node at start with one fatal line (exit code 2).
"""
from __future__ import annotations

import json
import os
import subprocess
import time

import numpy as np
import pytest
import yaml

from semloc.util import stop_process_group

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")
pytest.importorskip("onnx", reason="the test extras install onnx (pip install -e '.[test]')")

from detector_fixtures import ROOT, UC3M, make_model, make_recording, semloc  # noqa: E402
from test_ros_graph import Collector, _wait, ros  # noqa: E402,F401  (ros: the roscore fixture)


class Node:
    """One node script of ours (its own session), logging to a file."""

    def __init__(self, ros, name, *args):
        self.log = open(os.path.join(ros["tmp"], f"{name}-{time.time():.3f}.log"), "w")
        self.proc = subprocess.Popen([os.path.join(ROOT, "nodes", name), *args], env=ros["env"], stdout=self.log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)

    def output(self) -> str:
        self.log.flush()
        return open(self.log.name).read()

    def stop(self):
        stop_process_group(self.proc)
        self.log.close()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("rosdet")
    return {"rec": make_recording(str(d / "rec.mcap")), "model": make_model(str(d / "m.onnx")), "dir": d}


def test_onnx_detections_are_the_same_offline_and_through_recognition_node(ros, files):
    from semloc.msg import DetectionArray

    offline = files["dir"] / "offline.jsonl"
    out = semloc("replay", files["rec"], "--map", UC3M, "--detector", "onnx", "--model", files["model"],
                 "--class-map", "coco", "--detections-out", str(offline))
    assert out.returncode == 0, out.stderr
    want = {f["stamp_ns"]: f["detections"] for f in map(json.loads, open(offline))}
    dets = Collector("/tdet/detections", DetectionArray)
    rec = Node(ros, "recognition_node", "__ns:=/tdet", f"_map:={UC3M}", "_detector:=onnx",
               f"_model:={files['model']}", "_class_map:=coco")
    cam = None
    try:
        _wait(lambda: "waiting for" in rec.output() or rec.proc.poll() is not None, 60, "recognition_node")
        assert rec.proc.poll() is None, rec.output()
        assert "detector onnx" in rec.output()
        _wait(lambda: dets.sub.get_num_connections() > 0, 30, "a connection to /tdet/detections")
        cam = Node(ros, "camera_node", "__ns:=/tdet/camera", "_driver:=mcap", f"_recording:={files['rec']}",
                   "_restamp:=false", "_rate:=1.0", "_publish_truth:=false", "_publish_odom:=false")
        _wait(lambda: "end of recording" in cam.output() or cam.proc.poll() is not None, 60, "the end of the replay")
        time.sleep(1.0)
        got = {m.header.stamp.to_nsec(): m for _, m in dets.snapshot()}
        assert len(got) >= 0.8 * len(want), (len(got), len(want), rec.output()[-2000:])
        for stamp, m in got.items():
            w = want[stamp]  # every image the node saw is one of the recording's, with its stamp
            assert [d.class_name for d in m.detections] == [x["class"] for x in w]
            for d, x in zip(m.detections, w):
                assert d.probability == pytest.approx(x["p"], abs=1e-5)
                assert (d.bbox.x_offset, d.bbox.y_offset, d.bbox.width, d.bbox.height) == tuple(int(v) for v in x["bbox"])
                assert d.has_position
                assert (d.position.x, d.position.y, d.position.z) == pytest.approx(tuple(x["position"]), abs=1e-3)
    finally:
        dets.close()
        for n in (cam, rec):
            if n is not None:
                n.stop()


def test_topic_backend_maps_external_detections_and_reclassifies_the_scene(ros, files, tmp_path):
    import rospy
    from sensor_msgs.msg import CameraInfo, Image

    from semloc.core import Detection, load_map
    from semloc.drivers.base import CameraIntrinsics
    from semloc.msg import Detection as DetMsg
    from semloc.msg import DetectionArray, SceneEstimate
    from semloc.perception import Recognizer
    from semloc.perception.detectors import ClassMap, TopicDetector
    from semloc.ros import convert

    cm = tmp_path / "cm.yaml"
    cm.write_text(yaml.safe_dump({"names": ["person", "desk", "dining table", "chair"],
                                  "map": {"desk": "table", "dining table": "table", "chair": "chair"}}))
    out_dets = Collector("/ttop/detections", DetectionArray)
    scenes = Collector("/ttop/scene", SceneEstimate)
    pubs = {"rgb": rospy.Publisher("/ttop/camera/rgb/image_raw", Image, queue_size=5),
            "depth": rospy.Publisher("/ttop/camera/depth/image_raw", Image, queue_size=5),
            "info": rospy.Publisher("/ttop/camera/rgb/camera_info", CameraInfo, queue_size=5, latch=True),
            "dets": rospy.Publisher("/ttop/yolo/detections", DetectionArray, queue_size=5)}
    node = Node(ros, "recognition_node", "__ns:=/ttop", f"_map:={UC3M}", "_detector:=topic",
                "_detections_in:=yolo/detections", f"_class_map:={cm}")
    try:
        _wait(lambda: "waiting for" in node.output() or node.proc.poll() is not None, 60, "recognition_node")
        assert node.proc.poll() is None, node.output()
        _wait(lambda: all(p.get_num_connections() > 0 for p in pubs.values()) and out_dets.sub.get_num_connections()
              and scenes.sub.get_num_connections(), 30, "the node's connections")
        K = CameraIntrinsics.xtion(320, 240)
        rng = np.random.default_rng(5)
        color = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
        depth = np.full((240, 320), 2400, np.uint16)
        stamp = rospy.Time(2000, 0)
        pubs["info"].publish(convert.camera_info_msg(K, stamp, "cam"))
        time.sleep(0.3)
        arr = DetectionArray(class_names=["person", "desk", "dining table", "chair"])
        arr.header.stamp = stamp
        arr.detections.append(DetMsg(class_name="dining table", probability=0.5, class_probs=[0.3, 0.2, 0.5, 0.0]))
        arr.detections[0].bbox.x_offset, arr.detections[0].bbox.y_offset = 40, 60
        arr.detections[0].bbox.width, arr.detections[0].bbox.height = 100, 80
        arr.detections.append(DetMsg(class_name="person", probability=0.9))
        pubs["dets"].publish(arr)  # before its images: the node waits for them
        pubs["rgb"].publish(convert.image_to_msg(color, stamp, "cam"))
        pubs["depth"].publish(convert.image_to_msg(depth, stamp, "cam"))
        _wait(lambda: out_dets.snapshot() and scenes.snapshot(), 20, "detections and scene from the node")
        (m,) = [m for _, m in out_dets.snapshot()]
        (s,) = [s for _, s in scenes.snapshot()]
        assert m.header.stamp == stamp and s.header.stamp == stamp
        (d,) = m.detections  # the person is not mapped
        assert d.class_name == "table" and d.probability == pytest.approx(0.7)  # desk 0.2 + dining table 0.5
        assert d.has_position and d.position.z == pytest.approx(2.4)
        # the same as the recognizer offline: P0 from the image, reclassified with the mapped detections
        world = load_map(UC3M)
        rec = Recognizer.load(detector=TopicDetector(ClassMap.load(str(cm)).with_names(None))).for_world(
            world.objects, world.scenes)
        r = rec.recognize(color, depth, K, detections=[Detection("dining table", 0.5,
                                                                 {"person": 0.3, "desk": 0.2, "dining table": 0.5},
                                                                 (40, 60, 100, 80))])
        assert list(s.scene_names) == world.scenes
        np.testing.assert_allclose(s.p0, r.p0, atol=1e-6)
        np.testing.assert_allclose(s.posterior, r.scene, atol=1e-6)
        assert not np.allclose(np.log(np.asarray(s.posterior)), np.log(np.asarray(s.p0)))
    finally:
        for c in (out_dets, scenes):
            c.close()
        for p in pubs.values():
            p.unregister()
        node.stop()


def test_bad_detector_setups_stop_the_node_with_one_fatal_line(ros, files, tmp_path):
    from semloc.perception.detectors.synthetic import fixed_output_model

    broken = tmp_path / "broken.onnx"
    broken.write_bytes(b"\x08\x07garbage")
    cm = tmp_path / "cm.yaml"
    cm.write_text(yaml.safe_dump({"map": {"tv": "screen"}}))
    seg = fixed_output_model(str(tmp_path / "seg.onnx"), np.full((1, 116, 30), 0.1, np.float32), (320, 320))
    cases = [([f"_model:={broken}"], [str(broken), "not an ONNX file"]),
             ([f"_model:={files['model']}", f"_class_map:={cm}"], [str(cm), "'tv'", "'screen'", "door, chair"]),
             ([f"_model:={seg}"], [seg, "is not a supported layout"])]
    for k, (args, needles) in enumerate(cases):
        node = Node(ros, "recognition_node", f"__ns:=/tbad{k}", f"_map:={UC3M}", "_detector:=onnx", *args)
        try:
            node.proc.wait(timeout=60)
            text = node.output()
            assert node.proc.returncode == 2, text
            (line,) = [ln for ln in text.splitlines() if "recognition_node:" in ln and "FATAL" in ln]
            for n in needles:
                assert n in line, (n, line)
        finally:
            node.stop()
