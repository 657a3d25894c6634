"""What every detector backend shares: the interface, the settings table, images, intrinsics, positions.

A backend is a :class:`Detector`: ``detect(color, depth, intrinsics) ->
list[semloc.core.Detection]`` in the *map's* vocabulary (a backend's own
labels go through a :class:`semloc.perception.detectors.ClassMap` first),
each with its box and its 3-D position from the depth image
(:func:`position_from_depth`), ``source`` = the backend's name. External
backends (``topic``, ``events``) do no image work: their detections come
from elsewhere and :meth:`Detector.adopt` only maps and completes them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from semloc.core.params import ParamTable, param

__all__ = ["DETECTORS", "Detector", "DetectorConfig", "check_images", "intrinsics_tuple", "position_from_depth"]

#: the backends, by the name the CLI (``--detector``), the pipeline and rosparam (``~detector``) use
DETECTORS = ("svm", "onnx", "topic", "events")


@dataclass(frozen=True)
class DetectorConfig(ParamTable):
    """The detector backend and its settings (``semloc replay --detector ...``, recognition_node ``~detector`` ...)."""

    _what = "detector setting"
    detector: str = param("svm", '"svm": the object SVM of the models directory; "onnx": a YOLO-family ONNX model '
                                 '(~model) through OpenCV DNN; "topic": detections from a DetectionArray topic '
                                 '(ROS); "events": detections from a JSONL file (semloc replay)',
                          choices=DETECTORS, dynamic=False)
    model: str = param("", "onnx: the ONNX model file (YOLO v5- or v8-style output, docs/perception.md)",
                       dynamic=False)
    class_map: str = param("", 'class map YAML (detector label -> map class) or a shipped one by name ("coco"); '
                               'empty: onnx uses "coco", topic/events take labels that are the map\'s classes',
                           dynamic=False)
    conf_threshold: float = param(0.25, "onnx: boxes whose confidence (after class mapping) is below this are dropped",
                                  low=0.0, high=1.0)
    nms_threshold: float = param(0.45, "onnx: of two boxes of one map class overlapping by more than this IoU, the "
                                       "less confident is suppressed", low=0.0, high=1.0)
    input_size: str = param("", 'onnx: network input "N" or "WxH" for a model whose input shape is dynamic '
                                '(default: the model\'s own shape; 640 when it has none)', dynamic=False)
    probs: str = param("top", 'onnx: "top": class and confidence only (docs/model.md §4 top-class rule); "scores": '
                              "class probabilities = the mapped class scores renormalized", choices=("top", "scores"))
    events: str = param("", "events: JSONL file of per-frame detections ({\"t\"|\"stamp_ns\"|\"seq\", \"detections\"})",
                        dynamic=False)


class Detector:
    """The interface of a detector backend (see the module doc)."""

    #: the backend's name: DetectorConfig's ``detector`` value and every Detection's ``source``
    name = ""
    #: detections come from elsewhere (topic, events): no image work, :meth:`adopt` maps them
    external = False

    @property
    def classes(self) -> list:
        """The map classes this detector can report (after :meth:`for_world`: the world's order)."""
        return list(getattr(self, "_classes", []))

    def for_world(self, objects: Sequence[str]) -> "Detector":
        """A detector reporting in the world's vocabulary; PerceptionError naming what does not fit."""
        raise NotImplementedError

    def detect(self, color: np.ndarray, depth: np.ndarray, intrinsics=None, timings: Optional[dict] = None) -> list:
        """The objects of one RGB-D frame as :class:`semloc.core.Detection` (map vocabulary)."""
        raise NotImplementedError

    def adopt(self, detections, depth: Optional[np.ndarray] = None, intrinsics=None) -> list:
        """Detections made elsewhere, in this detector's vocabulary (identity for image backends)."""
        return list(detections)

    def describe(self) -> dict:
        return {"detector": self.name, "classes": self.classes}


# ------------------------------------------------------------------ images and geometry

def intrinsics_tuple(intrinsics, width: int, height: int) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) for an image of width × height: from an object with fx, fy, cx, cy (scaled when it
    has another ``width``), a tuple, or None (the nominal Asus Xtion, 58° horizontal field of view)."""
    if intrinsics is None:
        f = 570.3 * width / 640.0
        return f, f, (width - 1) / 2.0, (height - 1) / 2.0
    if isinstance(intrinsics, (tuple, list)) and len(intrinsics) == 4:
        fx, fy, cx, cy = (float(v) for v in intrinsics)
    else:
        try:
            fx, fy, cx, cy = (float(getattr(intrinsics, a)) for a in ("fx", "fy", "cx", "cy"))
        except AttributeError:
            raise ValueError(f"intrinsics {intrinsics!r}: expected an object with fx, fy, cx, cy "
                             f"or a tuple (fx, fy, cx, cy)") from None
    iw = getattr(intrinsics, "width", None)
    if iw and iw != width:  # intrinsics of another resolution: scale them
        s = width / float(iw)
        fx, fy, cx, cy = fx * s, fy * s, (cx + 0.5) * s - 0.5, (cy + 0.5) * s - 0.5
    if not (fx > 0 and fy > 0):
        raise ValueError(f"intrinsics fx={fx}, fy={fy}: focal lengths must be positive")
    return fx, fy, cx, cy


def check_images(color, depth):
    """(color H×W×3 uint8 RGB, depth H×W uint16 mm); float depth is metres (NaN = hole)."""
    color = np.asarray(color)
    depth = np.asarray(depth)
    if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
        raise ValueError(f"colour image must be H×W×3 uint8 RGB, got shape {color.shape} {color.dtype}")
    if depth.shape != color.shape[:2]:
        raise ValueError(f"depth {depth.shape} and colour {color.shape[:2]} differ; depth must be registered")
    if depth.dtype != np.uint16:
        if np.issubdtype(depth.dtype, np.floating):  # metres (e.g. 32FC1): to mm, NaN → hole
            depth = np.nan_to_num(depth * 1000.0, nan=0.0, posinf=0.0, neginf=0.0).clip(0, 65535).astype(np.uint16)
        else:
            depth = depth.clip(0, 65535).astype(np.uint16)
    return color, depth


def position_from_depth(depth: Optional[np.ndarray], bbox, intrinsics: tuple, mask=None) -> Optional[tuple]:
    """The 3-D position (x, y, z) in metres, camera optical frame, of the object in ``bbox`` = (x, y, w, h):
    z = the median of the valid (non-zero) depth inside the box — inside ``mask`` (the box's size) when the
    backend has one — and the box centre back-projected through ``intrinsics`` = (fx, fy, cx, cy) at z.
    None without depth or when the box has no valid depth."""
    if depth is None or bbox is None:
        return None
    H, W = depth.shape[:2]
    x, y, w, h = (int(v) for v in bbox)
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
    if x1 <= x0 or y1 <= y0:
        return None
    d = depth[y0:y1, x0:x1]
    if mask is not None and mask.shape == (h, w):
        m = mask[y0 - y:y1 - y, x0 - x:x1 - x] > 0
        vals = d[m & (d > 0)]
    else:
        vals = d[d > 0]
    if not vals.size:
        return None
    fx, fy, cx, cy = intrinsics
    z = float(np.median(vals)) * 1e-3
    u, v = x + (w - 1) / 2.0, y + (h - 1) / 2.0
    return ((u - cx) * z / fx, (v - cy) * z / fy, z)
