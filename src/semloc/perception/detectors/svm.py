"""The ``svm`` backend: depth region proposals + HOG/colour/geometry features + the linear object SVM + NMS.

Its model is ``objects.slm`` of a models directory (written by ``semloc
train``); docs/perception.md describes the stages.
"""
from __future__ import annotations

import os
import time
from typing import Optional, Sequence

import numpy as np

from semloc.core.detection import Detection
from semloc.perception.classifier import LinearProbSVM
from semloc.perception.detectors.base import Detector, check_images, intrinsics_tuple, position_from_depth
from semloc.perception.features import ObjectFeatureSettings, region_features
from semloc.perception.model_io import ModelError, read_model
from semloc.perception.regions import RegionSettings, propose_regions

__all__ = ["BACKGROUND", "SvmDetector"]

BACKGROUND = "background"


class SvmDetector(Detector):
    """The object SVM over [background] + object classes, with its region, feature and NMS settings."""

    name = "svm"

    def __init__(self, objects_header: dict, object_svm: LinearProbSVM, path: Optional[str] = None):
        self.objects_header, self.object_svm, self.path = objects_header, object_svm, path
        self.region_settings = RegionSettings.from_json(objects_header.get("regions", {}))
        self.object_features = ObjectFeatureSettings.from_json(objects_header.get("features", {}))
        self.min_probability = float(objects_header.get("min_probability", 0.5))
        nms = objects_header.get("nms", {})
        self.nms_iou = float(nms.get("iou", 1.0))  # models without the setting: no suppression
        self.nms_inside = float(nms.get("inside", 1.0))
        self.nms_inside_any = float(nms.get("inside_any", 1.0))
        svm_classes = list(object_svm.classes)
        if not svm_classes or svm_classes[0] != BACKGROUND:
            raise ModelError(f"object model {path}: first class must be {BACKGROUND!r}, got {svm_classes[:1]}")
        self.model_classes = svm_classes[1:]
        self.restrict(self.model_classes)

    @classmethod
    def load(cls, models_dir: str) -> "SvmDetector":
        """``objects.slm`` of ``models_dir``."""
        path = os.path.join(models_dir, "objects.slm")
        oh, oa = read_model(path, "objects")
        try:
            osvm = LinearProbSVM.from_arrays(oh["classes"], oa)
        except (KeyError, ValueError) as exc:
            raise ModelError(f"models in {models_dir} are corrupt: {exc}") from None
        fdim = ObjectFeatureSettings.from_json(oh.get("features", {})).dim
        if osvm.dim != fdim:
            raise ModelError(f"object model in {models_dir} expects {osvm.dim} features but its settings give {fdim}")
        return cls(oh, osvm, models_dir)

    # ------------------------------------------------------------ vocabulary
    def missing(self, objects: Sequence[str]) -> list:
        return [c for c in objects if c not in self.model_classes]

    def restrict(self, objects: Sequence[str]) -> None:
        self._classes = list(objects)
        ci = [self.model_classes.index(c) for c in objects]
        self._obj_cols = np.array([0] + [1 + i for i in ci])  # background + classes, in the svm's columns

    def for_world(self, objects: Sequence[str]) -> "SvmDetector":
        missing = self.missing(objects)
        if missing:
            raise ModelError(f"object model{f' in {self.path}' if self.path else ''}: object class(es) {missing} "
                             f"of the map are not classes of the model ({', '.join(self.model_classes)})")
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.restrict(list(objects))
        return new

    # ------------------------------------------------------------ detection
    def detect(self, color: np.ndarray, depth: np.ndarray, intrinsics=None, timings: Optional[dict] = None) -> list:
        """The objects in a frame (only regions whose best class is not background with p ≥ min_probability)."""
        color, depth = check_images(color, depth)
        H, W = depth.shape
        fx, fy, cx, cy = intrinsics_tuple(intrinsics, W, H)
        t0 = time.perf_counter()
        boxes, masks = propose_regions(depth, fx, fy, cx, cy, self.region_settings, color)
        t1 = time.perf_counter()
        X = region_features(color, depth, boxes, masks, fx, fy, cx, cy, self.object_features)
        t2 = time.perf_counter()
        out = self.decide(X, boxes, masks, depth, (fx, fy, cx, cy))
        t3 = time.perf_counter()
        if timings is not None:
            timings["regions"] = timings.get("regions", 0.0) + (t1 - t0)
            timings["features"] = timings.get("features", 0.0) + (t2 - t1)
            timings["classifiers"] = timings.get("classifiers", 0.0) + (t3 - t2)
        return out

    def decide(self, X: np.ndarray, boxes, masks=None, depth=None, intrinsics=None) -> list:
        """Detections from candidate-region features: regions whose best object class beats background
        and has p ≥ min_probability, then non-maximum suppression (most probable first: a region is
        dropped when its IoU with a kept one exceeds ``nms_iou``, or it lies ``nms_inside`` inside a
        kept one of its class, or ``nms_inside_any`` inside any kept one); position from the median
        depth of the region's mask (:func:`position_from_depth`)."""
        out = []
        if not len(boxes):
            return out
        P = self.object_svm.predict_proba(X)[:, self._obj_cols]
        P /= P.sum(1, keepdims=True)
        best = np.argmax(P[:, 1:], 1) + 1
        pb = P[np.arange(len(P)), best]
        ok = np.flatnonzero((pb >= P[:, 0]) & (pb >= self.min_probability))
        kept = []
        for r in ok[np.argsort(-pb[ok], kind="stable")]:
            b, k = boxes[r], best[r]
            if any(_iou(b, boxes[q]) > self.nms_iou
                   or _inside(b, boxes[q]) > (self.nms_inside if best[q] == k else self.nms_inside_any)
                   for q in kept):
                continue
            kept.append(r)
        for r in kept:
            (x, y, w, h), pr, k = boxes[r], P[r], best[r]
            obj = pr[1:] / pr[1:].sum()
            pos = None
            if depth is not None:
                pos = position_from_depth(depth, (x, y, w, h), intrinsics, masks[r] if masks is not None else None)
            out.append(Detection(cls=self._classes[k - 1], p=float(obj[k - 1]),
                                 probs={c: float(q) for c, q in zip(self._classes, obj)},
                                 bbox=(int(x), int(y), int(w), int(h)), position=pos, source=self.name))
        return out

    def describe(self) -> dict:
        return {"detector": self.name, "path": self.path, "classes": self.classes,
                "model_classes": self.model_classes}


def _inter(a, b) -> float:
    ix = max(0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    return float(ix * iy)


def _iou(a, b) -> float:
    i = _inter(a, b)
    u = a[2] * a[3] + b[2] * b[3] - i
    return i / u if u > 0 else 0.0


def _inside(a, b) -> float:
    """The fraction of box a inside box b."""
    return _inter(a, b) / (a[2] * a[3]) if a[2] * a[3] > 0 else 0.0
