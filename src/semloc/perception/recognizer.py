"""The recognizer: RGB-D frame → object detections, P0(ξ) and P(ξ | O).

A models directory holds three files written by ``semloc train``
(:mod:`semloc.perception.model_io` format):

* ``objects.slm``       the object SVM over [background] + object classes,
                        with the region and feature settings;
* ``scenes.slm``        the scene SVM over the scene types, with its feature settings;
* ``cooccurrence.slm``  the counts n[c, k] of object class c seen in scene k
                        in the labelled recordings (docs/model.md §7; Cm is made
                        from them with :func:`semloc.core.scene.cooccurrence`).

Vocabulary restriction (``for_world``): the world's object classes must all
be classes of the model and the world's scenes must equal or be a subset of
the model's scenes.  The restricted recognizer reports everything in the
world's order: the object probabilities keep [background] + the world's
classes and are renormalized; P0 keeps the world's scenes and is
renormalized; Cm is rebuilt from the counts of the world's classes and
scenes (Laplace smoothing, columns normalized over the world's classes).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from semloc.core.detection import Detection
from semloc.core.scene import cooccurrence, reclassify
from semloc.perception.classifier import LinearProbSVM
from semloc.perception.features import (ObjectFeatureSettings, SceneFeatureSettings, frame_features,
                                        region_features)
from semloc.perception.model_io import ModelError, read_model
from semloc.perception.regions import RegionSettings, propose_regions

BACKGROUND = "background"
FILES = {"objects": "objects.slm", "scenes": "scenes.slm", "cooccurrence": "cooccurrence.slm"}
STAGES = ("regions", "features", "classifiers")


def default_models_dir() -> str:
    """The shipped default models (package data, src/semloc/data/models/)."""
    from semloc.data import models_dir

    return models_dir()


@dataclass
class Recognition:
    """detections (:class:`semloc.core.Detection`); p0 = P0(ξ) and scene = P(ξ | O), both over ``scenes``."""

    detections: list
    p0: np.ndarray
    scene: np.ndarray
    scenes: list
    timings: dict = field(default_factory=dict, repr=False)


def _intrinsics(intrinsics, width: int, height: int) -> tuple[float, float, float, float]:
    if intrinsics is None:
        f = 570.3 * width / 640.0  # nominal Asus Xtion, 58° horizontal field of view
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


class Recognizer:
    """Object and scene recognition on RGB-D frames (``Recognizer.load()`` for the shipped models)."""

    def __init__(self, objects_header: dict, object_svm: LinearProbSVM, scenes_header: dict,
                 scene_svm: LinearProbSVM, counts: np.ndarray, cooc_header: Optional[dict] = None,
                 path: Optional[str] = None):
        self.objects_header, self.scenes_header = objects_header, scenes_header
        self.cooc_header = cooc_header or {}
        self.object_svm, self.scene_svm = object_svm, scene_svm
        self.path = path
        self.region_settings = RegionSettings.from_json(objects_header.get("regions", {}))
        self.object_features = ObjectFeatureSettings.from_json(objects_header.get("features", {}))
        self.scene_features = SceneFeatureSettings.from_json(scenes_header.get("features", {}))
        self.min_probability = float(objects_header.get("min_probability", 0.5))
        nms = objects_header.get("nms", {})
        self.nms_iou = float(nms.get("iou", 1.0))  # models without the setting: no suppression
        self.nms_inside = float(nms.get("inside", 1.0))
        self.nms_inside_any = float(nms.get("inside_any", 1.0))
        svm_classes = list(object_svm.classes)
        if not svm_classes or svm_classes[0] != BACKGROUND:
            raise ModelError(f"object model {path}: first class must be {BACKGROUND!r}, got {svm_classes[:1]}")
        self.model_classes = svm_classes[1:]
        self.model_scenes = list(scene_svm.classes)
        self.counts_all = np.asarray(counts, float)
        if self.counts_all.shape != (len(self.model_classes), len(self.model_scenes)):
            raise ModelError(f"co-occurrence counts in {path} are {self.counts_all.shape}, expected "
                             f"{(len(self.model_classes), len(self.model_scenes))} (object classes × scenes)")
        self._restrict(self.model_classes, self.model_scenes)

    # ------------------------------------------------------------ loading
    @classmethod
    def load(cls, models_dir: Optional[str] = None) -> "Recognizer":
        """Load the three model files of ``models_dir`` (None = the shipped defaults)."""
        d = default_models_dir() if models_dir is None else str(models_dir)
        if not os.path.isdir(d):
            raise ModelError(f"models directory {d} does not exist (train one with `semloc train "
                             f"--recordings ... --out {d}`)")
        oh, oa = read_model(os.path.join(d, FILES["objects"]), "objects")
        sh, sa = read_model(os.path.join(d, FILES["scenes"]), "scenes")
        ch, ca = read_model(os.path.join(d, FILES["cooccurrence"]), "cooccurrence")
        for h, name, key in ((oh, "objects", "classes"), (sh, "scenes", "classes"), (ch, "cooccurrence", "classes"),
                             (ch, "cooccurrence", "scenes")):
            v = h.get(key)
            if not isinstance(v, list) or not v or not all(isinstance(c, str) and c for c in v) or len(set(v)) != len(v):
                raise ModelError(f"model file {os.path.join(d, FILES[name])} is corrupt: header '{key}' is not a "
                                 f"list of distinct names")
        try:
            osvm = LinearProbSVM.from_arrays(oh["classes"], oa)
            ssvm = LinearProbSVM.from_arrays(sh["classes"], sa)
        except (KeyError, ValueError, IndexError, TypeError) as exc:
            raise ModelError(f"models in {d} are corrupt: {exc}") from None
        if ch.get("classes") != oh["classes"][1:] or ch.get("scenes") != sh["classes"]:
            raise ModelError(f"models in {d} do not belong together: co-occurrence vocabulary "
                             f"{ch.get('classes')} × {ch.get('scenes')} differs from the object model's "
                             f"{oh['classes'][1:]} and the scene model's {sh['classes']}")
        cpath = os.path.join(d, FILES["cooccurrence"])
        if "counts" not in ca:
            raise ModelError(f"model file {cpath} is corrupt: no counts")
        counts = ca["counts"]
        if counts.dtype.kind not in "iuf" or (counts < 0).any():
            raise ModelError(f"model file {cpath}: co-occurrence counts must be non-negative numbers "
                             f"({int((counts < 0).sum()) if counts.dtype.kind in 'iuf' else 'not numbers'} are not)")
        try:
            fdim = ObjectFeatureSettings.from_json(oh.get("features", {})).dim
            if osvm.dim != fdim:
                raise ModelError(f"object model in {d} expects {osvm.dim} features but its settings give {fdim}")
            return cls(oh, osvm, sh, ssvm, counts, ch, path=d)
        except ModelError:
            raise
        except (TypeError, ValueError, KeyError, AttributeError, IndexError, OverflowError) as exc:
            raise ModelError(f"models in {d} are corrupt: a header setting is invalid "
                             f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None

    # --------------------------------------------------------- vocabulary
    @property
    def classes(self) -> list:
        """The object classes reported (model's, or the world's after for_world)."""
        return list(self._classes)

    @property
    def scenes(self) -> list:
        return list(self._scenes)

    @property
    def Cm(self) -> np.ndarray:
        """Cm[c, k] = P(O_c | ξ_k) over ``classes`` × ``scenes`` (docs/model.md §7)."""
        return self._Cm

    def check_vocabulary(self, objects, scenes) -> None:
        """ModelError naming what differs unless the model covers the world's vocabulary."""
        objects, scenes = list(objects), list(scenes)
        problems = []
        missing = [c for c in objects if c not in self.model_classes]
        if missing:
            problems.append(f"object class(es) {missing} of the map are not classes of the model "
                            f"({', '.join(self.model_classes)})")
        extra = [s for s in scenes if s not in self.model_scenes]
        if extra:
            problems.append(f"scene(s) {extra} of the map are not scenes of the model "
                            f"({', '.join(self.model_scenes)})")
        if len(set(objects)) != len(objects) or len(set(scenes)) != len(scenes):
            problems.append("the map's vocabulary has duplicates")
        if problems:
            where = f" in {self.path}" if self.path else ""
            raise ModelError(f"models{where} do not match the map: " + "; ".join(problems)
                             + ". Retrain with `semloc train` on recordings of this world.")

    def for_world(self, objects, scenes) -> "Recognizer":
        """A recognizer reporting in the world's vocabulary and order (see module doc)."""
        self.check_vocabulary(objects, scenes)
        new = object.__new__(Recognizer)
        new.__dict__.update(self.__dict__)
        new._restrict(list(objects), list(scenes))
        return new

    def _restrict(self, objects: list, scenes: list) -> None:
        self._classes, self._scenes = objects, scenes
        ci = [self.model_classes.index(c) for c in objects]
        ki = [self.model_scenes.index(s) for s in scenes]
        self._obj_cols = np.array([0] + [1 + i for i in ci])  # background + classes, in the svm's columns
        self._scene_cols = np.array(ki)
        self._Cm = cooccurrence(self.counts_all[np.ix_(ci, ki)])

    # --------------------------------------------------------- recognition
    def detect(self, color: np.ndarray, depth: np.ndarray, intrinsics=None, timings: Optional[dict] = None
               ) -> list:
        """The objects in a frame (only regions whose best class is not background with p ≥ min_probability)."""
        color, depth = _check_images(color, depth)
        H, W = depth.shape
        fx, fy, cx, cy = _intrinsics(intrinsics, W, H)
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
        depth of the region's mask."""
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
                fx, fy, cx, cy = intrinsics
                d = depth[y:y + h, x:x + w]
                mask = masks[r] if masks is not None else None
                vals = d[(mask > 0) & (d > 0)] if mask is not None and mask.shape == d.shape else d[d > 0]
                if vals.size:
                    z = float(np.median(vals)) * 1e-3
                    u, v = x + (w - 1) / 2.0, y + (h - 1) / 2.0
                    pos = ((u - cx) * z / fx, (v - cy) * z / fy, z)
            out.append(Detection(cls=self._classes[k - 1], p=float(obj[k - 1]),
                                 probs={c: float(q) for c, q in zip(self._classes, obj)},
                                 bbox=(int(x), int(y), int(w), int(h)), position=pos, source="svm"))
        return out

    def scene_prior_from_features(self, f: np.ndarray) -> np.ndarray:
        p = self.scene_svm.predict_proba(f)[0][self._scene_cols]
        s = p.sum()
        return p / s if s > 0 else np.full(len(p), 1.0 / len(p))

    def scene_prior(self, color: np.ndarray, depth: np.ndarray, timings: Optional[dict] = None) -> np.ndarray:
        """P0(ξ) over ``scenes`` from the frame's global features (docs/model.md §7)."""
        color, depth = _check_images(color, depth)
        t0 = time.perf_counter()
        f = frame_features(color, depth, self.scene_features)
        t1 = time.perf_counter()
        p = self.scene_prior_from_features(f)
        t2 = time.perf_counter()
        if timings is not None:
            timings["features"] = timings.get("features", 0.0) + (t1 - t0)
            timings["classifiers"] = timings.get("classifiers", 0.0) + (t2 - t1)
        return p

    def reclassify(self, p0: np.ndarray, detections) -> np.ndarray:
        """P(ξ | O) from P0 and the frame's detections (docs/model.md §7, semloc.core.scene.reclassify)."""
        index = {c: i for i, c in enumerate(self._classes)}
        obs = [(index[d.cls], float(d.p)) for d in detections if d.cls in index]
        return reclassify(p0, self._Cm, obs)

    def recognize(self, color: np.ndarray, depth: Optional[np.ndarray], intrinsics=None,
                  timings: Optional[dict] = None) -> Recognition:
        """Detections, P0(ξ) and P(ξ | O) of one RGB-D frame.

        color: H×W×3 uint8 RGB; depth: H×W uint16 millimetres registered to
        colour (0 = hole; None = no depth: no detections); intrinsics: an
        object with fx, fy, cx, cy (e.g. CameraIntrinsics), a tuple, or None
        for the nominal Xtion.  ``timings``, when given, accumulates seconds
        per stage (regions, features, classifiers).
        """
        if depth is None:
            depth = np.zeros(np.asarray(color).shape[:2], np.uint16)
        t = {} if timings is None else timings
        dets = self.detect(color, depth, intrinsics, t)
        p0 = self.scene_prior(color, depth, t)
        t0 = time.perf_counter()
        post = self.reclassify(p0, dets)
        t["classifiers"] = t.get("classifiers", 0.0) + (time.perf_counter() - t0)
        return Recognition(detections=dets, p0=p0, scene=post, scenes=self.scenes, timings=t)

    def describe(self) -> dict:
        return {"path": self.path, "classes": self.classes, "scenes": self.scenes,
                "model_classes": self.model_classes, "model_scenes": self.model_scenes,
                "trained_on": self.objects_header.get("trained_on"),
                "figures": self.objects_header.get("figures")}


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


def _check_images(color, depth):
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


def load_recognizer(models_dir: Optional[str] = None, world=None) -> Recognizer:
    """``Recognizer.load(models_dir)``, restricted to ``world`` (a WorldMap) when given."""
    r = Recognizer.load(models_dir)
    if world is not None:
        r = r.for_world(world.objects, world.scenes)
    return r
