"""`semloc replay` with the detector backends: an ONNX model built here runs through `--detector onnx`, its
per-frame detections replayed through `--detector events` give the same run, and a broken model, a class map
naming an unknown class and an unsupported output layout are one-line errors with exit code 2."""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

pytest.importorskip("onnx", reason="the test extras install onnx (pip install -e '.[test]')")
from detector_fixtures import UC3M, make_model, make_recording, semloc  # noqa: E402


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("det")
    return {"rec": make_recording(str(d / "rec.mcap")), "model": make_model(str(d / "m.onnx")), "dir": d}


def _lines(path):
    return [json.loads(line) for line in open(path)]


def test_replay_with_the_onnx_detector_and_back_through_events(files):
    d = files["dir"]
    out = semloc("replay", files["rec"], "--map", UC3M, "--detector", "onnx", "--model", files["model"],
                 "--class-map", "coco", "--conf", "0.25", "--nms", "0.45", "--out", str(d / "onnx.jsonl"),
                 "--detections-out", str(d / "dets.jsonl"))
    assert out.returncode == 0, out.stderr
    assert "detector onnx" in out.stdout and "scene accuracy over 20 frames" in out.stdout
    frames = _lines(d / "dets.jsonl")
    assert len(frames) == 20 and len({f["stamp_ns"] for f in frames}) == 20
    ps = set()
    for f in frames:
        got = {x["class"] for x in f["detections"]}
        assert got <= {"chair", "table", "monitor"}  # the person is no class of the map
        for x in f["detections"]:
            assert len(x["bbox"]) == 4 and x["position"][2] > 0 and "probs" not in x
            ps.add(x["p"])
    assert len(ps) > 5  # the scores follow the images
    steps = _lines(d / "onnx.jsonl")
    assert steps and all(s["detections"] for s in steps)
    # the same detections from the events backend: the same run
    out = semloc("replay", files["rec"], "--map", UC3M, "--detector", "events", "--detections-in",
                 str(d / "dets.jsonl"), "--out", str(d / "events.jsonl"))
    assert out.returncode == 0, out.stderr
    again = _lines(d / "events.jsonl")
    assert len(again) == len(steps)
    for a, b in zip(again, steps):
        assert [x["class"] for x in a["detections"]] == [x["class"] for x in b["detections"]]
        np.testing.assert_allclose(a["scene"], b["scene"], atol=1e-5)  # the scene model ran on the images again
        np.testing.assert_allclose(a["node_g"], b["node_g"], atol=1e-5)  # and the filter agrees


def test_replay_detector_errors_are_one_line_with_exit_2(files, tmp_path):
    bad = tmp_path / "broken.onnx"
    bad.write_bytes(open(files["model"], "rb").read()[:200])
    cmap = tmp_path / "cm.yaml"
    cmap.write_text(yaml.safe_dump({"map": {"chair": "chair", "tv": "screen"}}))
    from semloc.perception.detectors.synthetic import fixed_output_model

    seg = fixed_output_model(str(tmp_path / "seg.onnx"), np.full((1, 116, 30), 0.1, np.float32), (320, 320))
    cases = [(["--model", str(bad)], [str(bad), "not an ONNX file"]),
             (["--model", files["model"], "--class-map", str(cmap)], [str(cmap), "'tv'", "'screen'", "door, chair"]),
             (["--model", seg], [seg, "[1, 116, 30] is not a supported layout"]),
             (["--detector", "svm", "--conf", "0.3"], ["does not use the setting(s) conf_threshold"])]
    for args, needles in cases:
        out = semloc("replay", files["rec"], "--map", UC3M, *args)
        assert out.returncode == 2, (args, out.stderr)
        err = out.stderr.strip()
        assert "\n" not in err and "Traceback" not in err, err
        for n in needles:
            assert n in err, (n, err)
