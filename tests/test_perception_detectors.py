"""Detector backends behind one interface: real ONNX files built here with the onnx package and loaded through
the real cv2.dnn.readNetFromONNX path (no weights downloaded), class maps, external detections, and the
scene model running with any detector."""
from __future__ import annotations

import os

import numpy as np
import pytest
import yaml

from semloc.core import Detection, load_map
from semloc.perception import ModelError, PerceptionError, Recognizer
from semloc.perception.detectors import (ClassMap, ClassMapError, EventsDetector, TopicDetector, make_detector,
                                         position_from_depth)
from semloc.perception.detectors.onnx import inspect_onnx, letterbox

pytest.importorskip("onnx", reason="the test extras install onnx (pip install -e '.[test]')")
from semloc.perception.detectors.synthetic import candidates_tensor, conv_model, fixed_output_model  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")
LABELS = ["person", "chair", "dining table", "desk", "tv", "cup"]
OBJECTS = ["door", "chair", "table", "monitor"]


@pytest.fixture(scope="module")
def cmap_path(tmp_path_factory):
    """dining table and desk both → table (many-to-one); person, cup unlisted (ignored)."""
    p = tmp_path_factory.mktemp("cm") / "cm.yaml"
    p.write_text(yaml.safe_dump({"semloc_class_map": 1, "names": LABELS,
                                 "map": {"chair": "chair", "dining table": "table", "desk": "table", "tv": "monitor"}}))
    return str(p)


def _scores(**kw):
    return [kw.get(n, 0.0) for n in LABELS]


def _model(tmp_path, rows, layout="v8", hw=(320, 320), names=None, name="m.onnx", **kw):
    boxes = [r[0] for r in rows]
    scores = [r[1] for r in rows]
    obj = [r[2] if len(r) > 2 else 1.0 for r in rows] if layout == "v5" else None
    return fixed_output_model(str(tmp_path / name), candidates_tensor(boxes, scores, layout, obj), hw, names=names,
                              **kw)


def _det(path, cmap, objects=OBJECTS, **kw):
    return make_detector("onnx", model=path, class_map=cmap, **kw).for_world(objects)


# ------------------------------------------------------------------ letterbox and boxes
def test_letterbox_keeps_aspect_and_pads_with_114():
    img = np.zeros((480, 640, 3), np.uint8)
    out, r, (left, top) = letterbox(img, (320, 320))
    assert out.shape == (320, 320, 3) and r == 0.5 and (left, top) == (0, 40)
    assert (out[:40] == 114).all() and (out[280:] == 114).all() and (out[40:280] == 0).all()
    out, r, (left, top) = letterbox(np.zeros((100, 50, 3), np.uint8), (320, 256))  # tall image, wide input
    assert r == pytest.approx(2.56) and out.shape == (256, 320, 3) and left == 96 and top == 0


@pytest.mark.parametrize("layout", ["v5", "v8"])
def test_boxes_are_scaled_back_through_the_letterbox_of_a_non_square_image(tmp_path, cmap_path, layout):
    # input 320x320; a 640x480 image is scaled by 0.5 and padded 40 rows on top
    path = _model(tmp_path, [((160, 160, 100, 50), _scores(chair=0.9))], layout)
    det = _det(path, cmap_path)
    assert det.layout == layout and det.size == (320, 320)
    (d,) = det.detect(np.zeros((480, 640, 3), np.uint8), np.zeros((480, 640), np.uint16))
    assert d.cls == "chair" and d.p == pytest.approx(0.9, abs=1e-6) and d.source == "onnx"
    assert d.bbox == (220, 190, 200, 100)  # x = (160 - 50)/0.5, y = (160 - 25 - 40)/0.5
    assert d.probs is None and d.position is None  # top class only; no depth


def test_v5_confidence_is_objectness_times_class_score(tmp_path, cmap_path):
    path = _model(tmp_path, [((100, 100, 40, 40), _scores(chair=0.8), 0.5), ((250, 250, 40, 40), _scores(tv=0.9), 0.2)],
                  "v5")
    dets = _det(path, cmap_path, conf_threshold=0.3).detect(np.zeros((320, 320, 3), np.uint8), None)
    assert [(d.cls, round(d.p, 5)) for d in dets] == [("chair", 0.4)]  # the tv's 0.9 × 0.2 = 0.18 < 0.3


def test_confidence_threshold_and_per_class_nms(tmp_path, cmap_path):
    rows = [((100, 100, 80, 80), _scores(chair=0.9)),
            ((104, 102, 80, 80), _scores(chair=0.7)),       # IoU ≈ 0.88 with the first: suppressed
            ((104, 102, 80, 80), _scores(tv=0.6)),           # same box, another class: kept
            ((250, 250, 60, 60), _scores(chair=0.2)),        # under the 0.25 threshold
            ((250, 100, 60, 60), _scores(chair=0.3))]        # over it
    det = _det(_model(tmp_path, rows), cmap_path)
    dets = det.detect(np.zeros((320, 320, 3), np.uint8), None)
    assert [(d.cls, round(d.p, 3)) for d in dets] == [("chair", 0.9), ("monitor", 0.6), ("chair", 0.3)]
    loose = _det(_model(tmp_path, rows, name="m2.onnx"), cmap_path, nms_threshold=0.95, conf_threshold=0.1)
    got = loose.detect(np.zeros((320, 320, 3), np.uint8), None)
    assert len(got) == 5  # nothing suppressed at IoU 0.95, every candidate over 0.1


def test_many_to_one_labels_add_their_scores_and_unlisted_labels_are_ignored(tmp_path, cmap_path):
    rows = [((100, 100, 50, 50), _scores(**{"dining table": 0.2, "desk": 0.15, "chair": 0.3})),
            ((250, 250, 50, 50), _scores(person=0.95, cup=0.9))]
    det = _det(_model(tmp_path, rows), cmap_path, probs="scores")
    (d,) = det.detect(np.zeros((320, 320, 3), np.uint8), None)
    assert d.cls == "table"  # 0.2 + 0.15 = 0.35 beats the chair's 0.3; the person is no class of the map
    assert d.probs == pytest.approx({"table": 0.35 / 0.65, "chair": 0.3 / 0.65}, abs=1e-6)
    assert d.p == pytest.approx(d.probs["table"])
    top = _det(_model(tmp_path, rows, name="m3.onnx"), cmap_path)
    (d,) = top.detect(np.zeros((320, 320, 3), np.uint8), None)
    assert d.p == pytest.approx(0.35, abs=1e-6) and d.probs is None


def test_positions_from_depth_are_the_median_inside_the_box_back_projected(tmp_path, cmap_path):
    det = _det(_model(tmp_path, [((160, 160, 100, 50), _scores(chair=0.9))]), cmap_path)
    depth = np.zeros((480, 640), np.uint16)
    depth[190:290, 220:420] = 2500
    depth[190:200, 220:420] = 0      # holes do not count
    depth[280:290, 220:240] = 9000   # a few far pixels do not move the median
    K = (500.0, 500.0, 300.0, 200.0)
    (d,) = det.detect(np.zeros((480, 640, 3), np.uint8), depth, K)
    x, y, z = d.position
    assert z == pytest.approx(2.5)
    assert x == pytest.approx((220 + 99.5 - 300.0) * 2.5 / 500.0) and y == pytest.approx((190 + 49.5 - 200.0) * 2.5 / 500.0)
    # the shared rule: with a mask only its pixels count
    mask = np.zeros((100, 200), np.uint8)
    mask[50:, :] = 1
    assert position_from_depth(depth, (220, 190, 200, 100), K, mask)[2] == pytest.approx(2.5)


def test_preprocessing_feeds_rgb_over_255_with_grey_padding(tmp_path, cmap_path):
    """The network sees the image's R channel (RGB order, /255) and the 114 padding: its chair score is the
    mean of input channel 0."""
    rows = [((160, 160, 40, 40), _scores())]
    gain = candidates_tensor([(0, 0, 0, 0)], [_scores(chair=1.0)], "v8")
    path = fixed_output_model(str(tmp_path / "g.onnx"), candidates_tensor([r[0] for r in rows], [r[1] for r in rows], "v8"),
                              (320, 320), gain=gain, channel=0)
    det = _det(path, cmap_path, conf_threshold=0.01)
    red = np.zeros((160, 640, 3), np.uint8)
    red[..., 0] = 255  # RGB: red; scaled to 320x80, padded with 240 rows of 114
    (d,) = det.detect(red, None)
    assert d.p == pytest.approx((80 * 1.0 + 240 * 114 / 255.0) / 320, abs=2e-3)
    blue = red[..., ::-1].copy()
    (d,) = det.detect(blue, None)
    assert d.p == pytest.approx(240 * 114 / 255.0 / 320, abs=2e-3)


def test_input_size_from_the_model_or_the_setting_for_dynamic_shapes(tmp_path, cmap_path):
    path = _model(tmp_path, [((100, 100, 50, 50), _scores(chair=0.9))], hw=(256, 384))
    assert inspect_onnx(path).input_shape == [1, 3, 256, 384]
    assert _det(path, cmap_path).size == (384, 256)
    with pytest.raises(ModelError, match="differs from the model's fixed input 384x256"):
        _det(path, cmap_path, input_size="640")
    dyn = _model(tmp_path, [((100, 100, 50, 50), _scores(chair=0.9))], hw=(None, None), name="dyn.onnx")
    assert inspect_onnx(dyn).input_shape == [1, 3, "height", "width"]
    assert _det(dyn, cmap_path).size == (640, 640)
    assert _det(dyn, cmap_path, input_size="320x256").size == (320, 256)
    with pytest.raises(ModelError, match="input size '12'"):
        _det(dyn, cmap_path, input_size="12")


def test_label_names_from_onnx_metadata_and_the_class_map_must_agree(tmp_path, cmap_path):
    rows = [((100, 100, 50, 50), _scores(chair=0.9))]
    path = _model(tmp_path, rows, names=LABELS)
    nameless = tmp_path / "nameless.yaml"
    nameless.write_text(yaml.safe_dump({"map": {"chair": "chair"}}))
    assert _det(path, str(nameless)).names == LABELS  # from the model's metadata
    other = _model(tmp_path, rows, names=["person", "stool", "dining table", "desk", "tv", "cup"], name="o.onnx")
    with pytest.raises(ClassMapError, match="differ from those in ONNX model .* at index 1 .'chair' vs 'stool'"):
        _det(other, cmap_path)
    with pytest.raises(ClassMapError, match="no label names"):
        _det(_model(tmp_path, rows, name="n.onnx"), str(nameless))


def test_the_shipped_coco_class_map(tmp_path):
    cm = ClassMap.load("coco")
    assert len(cm.names) == 80 and cm.names[0] == "person" and cm.names[-1] == "toothbrush"
    assert cm.mapping["dining table"] == "table" and cm.mapping["tv"] == "monitor" and cm.mapping["couch"] == "sofa"
    uc3m = cm.for_world(load_map(UC3M).objects)
    assert set(uc3m.mapping.values()) == {"chair", "table", "monitor", "bicycle"}
    assert ("couch", "sofa") in uc3m.ignored  # the shipped file ignores classes the map lacks
    # the copy in firmware_config/ is the same file (a link), not a duplicate
    assert os.path.realpath(os.path.join(ROOT, "firmware_config", "detectors", "coco.yaml")) == os.path.realpath(cm.path)


# ------------------------------------------------------------------ clear errors
def test_a_class_map_naming_an_unknown_class_is_a_one_line_error(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump({"names": LABELS, "map": {"chair": "chair", "tv": "televisor"}}))
    with pytest.raises(ClassMapError) as e:
        ClassMap.load(str(p)).for_world(OBJECTS)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and "'tv'" in msg and "'televisor'" in msg and "door, chair, table, monitor" in msg
    p.write_text(yaml.safe_dump({"names": LABELS, "map": {"chiar": "chair"}}))
    with pytest.raises(ClassMapError, match=r"'chiar': not one of the 6 labels of the model \(did you mean 'chair'\?\)"):
        ClassMap.load(str(p)).with_names(None)
    p.write_text("names: [a, b]\nmap:\n  a: chair\n  a: table\n")
    with pytest.raises(ClassMapError, match="line 4: 'a' appears twice"):
        ClassMap.load(str(p))
    p.write_text("semloc_class_map: 2\nmap: {a: chair}\n")
    with pytest.raises(ClassMapError, match="format version 2"):
        ClassMap.load(str(p))
    with pytest.raises(ClassMapError, match="no such file, and no shipped class map"):
        ClassMap.load(str(tmp_path / "nowhere.yaml"))


def test_a_broken_model_file_is_a_one_line_error(tmp_path, cmap_path):
    good = _model(tmp_path, [((100, 100, 50, 50), _scores(chair=0.9))])
    for name, data in (("garbage.onnx", b"not a model at all \x00\xff"), ("truncated.onnx", open(good, "rb").read()[:300]),
                       ("empty.onnx", b"")):
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(ModelError) as e:
            make_detector("onnx", model=str(p), class_map=cmap_path)
        assert str(p) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ModelError, match="does not exist"):
        make_detector("onnx", model=str(tmp_path / "none.onnx"), class_map=cmap_path)
    with pytest.raises(PerceptionError, match="needs a model"):
        make_detector("onnx")


def test_an_output_layout_the_decoder_does_not_support_is_a_one_line_error(tmp_path, cmap_path):
    L = len(LABELS)
    for shape in ((1, 4 + L + 32, 50), (1, 50, 7), (1, 2, 4 + L, 50)):  # a segmentation head, a wrong width, 4-D
        path = fixed_output_model(str(tmp_path / "x.onnx"), np.full(shape, 0.1, np.float32), (320, 320))
        with pytest.raises(ModelError) as e:
            make_detector("onnx", model=path, class_map=cmap_path)
        msg = str(e.value)
        assert "\n" not in msg and "is not a supported layout" in msg and f"[1, N, {5 + L}]" in msg and str(list(shape)) in msg
    logits = fixed_output_model(str(tmp_path / "l.onnx"),
                                candidates_tensor([(10, 10, 5, 5)], [[-3.0] * L], "v8"), (320, 320))
    with pytest.raises(ModelError, match="looks like logits"):
        make_detector("onnx", model=logits, class_map=cmap_path)


def test_settings_a_backend_does_not_use_are_refused():
    with pytest.raises(PerceptionError, match="'svm' does not use the setting.* conf_threshold"):
        make_detector("svm", conf_threshold=0.5)
    with pytest.raises(PerceptionError, match="detector setting detector='yolo'"):
        make_detector("yolo")


# ------------------------------------------------------------------ the scene model with any detector
def test_scene_recognizer_runs_with_the_onnx_detector(tmp_path):
    world = load_map(UC3M)
    path = conv_model(str(tmp_path / "c.onnx"), 320, labels=80, names=ClassMap.load("coco").names)
    det = make_detector("onnx", model=path, conf_threshold=0.05)
    rec = Recognizer.load(detector=det).for_world(world.objects, world.scenes)
    svm = Recognizer.load().for_world(world.objects, world.scenes)
    assert rec.detector.name == "onnx" and set(rec.detector.classes) == {"chair", "table", "monitor", "bicycle"}
    np.testing.assert_allclose(rec.Cm, svm.Cm)  # the same co-occurrence model
    rng = np.random.default_rng(3)
    color = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
    depth = rng.integers(500, 4000, (240, 320)).astype(np.uint16)
    r = rec.recognize(color, depth, None)
    assert r.detections and all(d.source == "onnx" and d.cls in world.objects for d in r.detections)
    np.testing.assert_allclose(r.p0, svm.scene_prior(color, depth))  # P0 from the scene SVM
    from semloc.core.scene import reclassify

    obs = [(world.objects.index(d.cls), d.p) for d in r.detections]
    np.testing.assert_allclose(r.scene, reclassify(r.p0, rec.Cm, obs))  # Eqs. 3–4 with the onnx detections
    assert not np.allclose(np.log(r.scene), np.log(r.p0))  # the detections moved it (P0 is nearly one-hot here)


def test_external_detections_are_mapped_and_completed(tmp_path, cmap_path):
    world = load_map(UC3M)
    rec = Recognizer.load(detector=TopicDetector(ClassMap.load(cmap_path).with_names(None))).for_world(
        world.objects, world.scenes)
    depth = np.full((240, 320), 1800, np.uint16)
    incoming = [Detection("dining table", 0.6, {"dining table": 0.4, "desk": 0.2, "person": 0.4}, (10, 20, 50, 40)),
                Detection("person", 0.9, None, (100, 20, 50, 40)),
                Detection("tv", 0.7, None, None, (0.1, 0.2, 3.0))]
    r = rec.recognize(np.zeros((240, 320, 3), np.uint8), depth, None, detections=incoming)
    (table, tv) = r.detections
    assert table.cls == "table" and table.p == pytest.approx(0.6) and table.probs == {"table": 1.0}
    assert table.position[2] == pytest.approx(1.8) and table.source == "topic"
    assert tv.cls == "monitor" and tv.position == (0.1, 0.2, 3.0)
    assert rec.detector.dropped == 1  # the person
    with pytest.raises(PerceptionError, match="takes its detections from elsewhere"):
        rec.recognize(np.zeros((240, 320, 3), np.uint8), depth, None)


def test_events_file_errors_name_the_line(tmp_path):
    p = tmp_path / "d.jsonl"
    p.write_text('{"t": 1.0, "detections": []}\n{"seq": 3, "detections": [{"class": "chair", "p": 1.7}]}\n')
    with pytest.raises(PerceptionError, match=r"d.jsonl, line 2, detections\[0\].p: must be a probability"):
        EventsDetector(str(p))
    p.write_text('{"detections": []}\n')
    with pytest.raises(PerceptionError, match="line 1: no frame key"):
        EventsDetector(str(p))


def test_docs_bring_your_own_detector_examples_run(tmp_path, capsys, monkeypatch):
    """docs/perception.md's detector example runs as written and its class map example loads."""
    import re

    text = open(os.path.join(ROOT, "docs", "perception.md"), encoding="utf-8").read()
    (code,) = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "make_detector" in b]
    monkeypatch.chdir(ROOT)
    exec(compile(code.replace("/tmp/standin.onnx", str(tmp_path / "standin.onnx")), "docs/perception.md", "exec"), {})
    assert "(" in capsys.readouterr().out
    (cm_text,) = [b for b in re.findall(r"```yaml\n(.*?)```", text, flags=re.S) if "semloc_class_map" in b]
    p = tmp_path / "cm.yaml"
    p.write_text(cm_text)
    cm = ClassMap.load(str(p))
    assert cm.mapping["dining table"] == "table" and cm.names == ["person", "bicycle", "car"]
    assert set(cm.for_world(load_map(UC3M).objects).mapping) == {"chair", "dining table", "tv", "bicycle"}
