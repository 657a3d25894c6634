"""Shared by the detector tests of the CLI and of ROS: a short simulated recording and a small ONNX model
(built here with the onnx package) whose detections depend on the image, so that two runs agree only if
they fed the network the same pixels."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")
SEMLOC = os.path.join(os.path.dirname(sys.executable), "semloc")


def make_recording(path: str, seed: int = 251, duration: float = 4.0, fps: float = 5.0) -> str:
    """uc3m, a development seed (200-299), QVGA."""
    out = subprocess.run([SEMLOC, "simulate", "--world", UC3M, "--seed", str(seed), "--duration", str(duration),
                          "--fps", str(fps), "--out", path], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return path


def make_model(path: str, layout: str = "v8") -> str:
    """80 COCO labels; a chair, a dining table and a tv whose scores grow with the image's mean red (so they
    change from frame to frame), plus a person (unmapped by the coco class map)."""
    from semloc.perception.detectors import ClassMap
    from semloc.perception.detectors.synthetic import candidates_tensor, fixed_output_model

    names = ClassMap.load("coco").names
    boxes = [(120, 150, 90, 120), (200, 200, 140, 80), (250, 90, 60, 40), (60, 160, 50, 150)]
    scores = np.zeros((4, 80), np.float32)
    gain = np.zeros((4, 80), np.float32)
    for row, (label, base) in enumerate((("chair", 0.05), ("dining table", 0.05), ("tv", 0.05), ("person", 0.9))):
        scores[row, names.index(label)] = base
        gain[row, names.index(label)] = 0.0 if label == "person" else 1.4
    out = candidates_tensor(boxes, scores, layout)
    g = candidates_tensor(np.zeros((4, 4)), gain, layout)
    return fixed_output_model(path, out, (320, 320), names=names, gain=g, channel=0)


def semloc(*args, timeout: float = 300):
    return subprocess.run([SEMLOC, *args], capture_output=True, text=True, timeout=timeout)
