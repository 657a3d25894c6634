"""The recognizer: RGB-D frame → object detections (any detector backend), P0(ξ) and P(ξ | O).

A recognizer is a detector (:mod:`semloc.perception.detectors`: ``svm``,
``onnx``, ``topic``, ``events``) composed with the scene model. A models
directory holds three files written by ``semloc train``
(:mod:`semloc.perception.model_io` format):

* ``objects.slm``       the object SVM over [background] + object classes,
                        with the region and feature settings (the ``svm`` detector;
                        not read for the other backends);
* ``scenes.slm``        the scene SVM over the scene types, with its feature settings;
* ``cooccurrence.slm``  the counts n[c, k] of object class c seen in scene k
                        in the labelled recordings (docs/model.md §7; Cm is made
                        from them with :func:`semloc.core.scene.cooccurrence`).

P0 always comes from the scene SVM on the frame's global features, and
P(ξ | O) from P0 and whatever detections the backend gives (Eqs. 3–4,
:func:`semloc.core.scene.reclassify`), so the scene model runs with any detector.

Vocabulary restriction (``for_world``): the world's scenes must equal or be a
subset of the model's scenes; with the ``svm`` detector the world's object
classes must all be classes of the object model, with another detector its
class map must name only the world's classes. The restricted recognizer
reports everything in the world's order: the object probabilities keep
[background] + the world's classes and are renormalized; P0 keeps the world's
scenes and is renormalized; Cm is rebuilt from the counts of the world's
classes and scenes (Laplace smoothing, columns normalized over the world's
classes). A world class the co-occurrence counts do not have (possible with
another detector than ``svm``) gets zero counts: its detections then say
almost nothing about the scene (``describe()["cooccurrence_missing"]`` lists them).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from semloc.core.scene import cooccurrence, reclassify
from semloc.perception.classifier import LinearProbSVM
from semloc.perception.detectors.base import check_images, intrinsics_tuple
from semloc.perception.detectors.svm import BACKGROUND, SvmDetector
from semloc.perception.features import SceneFeatureSettings, frame_features
from semloc.perception.model_io import ModelError, check_names, read_model

FILES = {"objects": "objects.slm", "scenes": "scenes.slm", "cooccurrence": "cooccurrence.slm"}
STAGES = ("regions", "features", "classifiers")
# the object SVM's attributes, reached through the recognizer when its detector is the SVM (semloc train uses them)
_SVM_ATTRS = frozenset({"objects_header", "object_svm", "region_settings", "object_features", "min_probability",
                        "nms_iou", "nms_inside", "nms_inside_any", "decide"})

# kept under their old names for the modules that import them from here
_intrinsics = intrinsics_tuple
_check_images = check_images


def default_models_dir() -> str:
    """The shipped default models (package data, src/semloc/data/models/)."""
    from semloc.data import models_dir

    return models_dir()


def models_directory(models_dir: Optional[str] = None) -> str:
    """``models_dir`` (None = the shipped defaults); ModelError when it is not a directory."""
    d = default_models_dir() if models_dir is None else str(models_dir)
    if not os.path.isdir(d):
        raise ModelError(f"models directory {d} does not exist (train one with `semloc train "
                         f"--recordings ... --out {d}`)")
    return d


@dataclass
class Recognition:
    """detections (:class:`semloc.core.Detection`); p0 = P0(ξ) and scene = P(ξ | O), both over ``scenes``."""

    detections: list
    p0: np.ndarray
    scene: np.ndarray
    scenes: list
    timings: dict = field(default_factory=dict, repr=False)


class Recognizer:
    """A detector + the scene model on RGB-D frames (``Recognizer.load()`` for the shipped models).

    ``Recognizer(objects_header, object_svm, scenes_header, scene_svm, counts, ...)`` makes the ``svm``
    composition (what ``semloc train`` writes); :meth:`with_detector` and ``load(detector=...)`` any other."""

    def __init__(self, objects_header: dict, object_svm: LinearProbSVM, scenes_header: dict,
                 scene_svm: LinearProbSVM, counts: np.ndarray, cooc_header: Optional[dict] = None,
                 path: Optional[str] = None):
        det = SvmDetector(objects_header, object_svm, path)
        self._setup(det, scenes_header, scene_svm, counts, det.model_classes, cooc_header, path)

    @classmethod
    def with_detector(cls, detector, scenes_header: dict, scene_svm: LinearProbSVM, counts: np.ndarray,
                      count_classes, cooc_header: Optional[dict] = None, path: Optional[str] = None) -> "Recognizer":
        """Any detector composed with a scene model; ``counts`` are over ``count_classes`` × the scene model's scenes."""
        new = object.__new__(cls)
        new._setup(detector, scenes_header, scene_svm, counts, list(count_classes), cooc_header, path)
        return new

    def _setup(self, detector, scenes_header, scene_svm, counts, count_classes, cooc_header, path):
        self.detector = detector
        self.scenes_header = scenes_header
        self.cooc_header = cooc_header or {}
        self.scene_svm = scene_svm
        self.path = path
        self.scene_features = SceneFeatureSettings.from_json(scenes_header.get("features", {}))
        self.model_classes = list(count_classes)  # the co-occurrence counts' classes (the SVM's, for svm)
        self.model_scenes = list(scene_svm.classes)
        self.counts_all = np.asarray(counts, float)
        if self.counts_all.shape != (len(self.model_classes), len(self.model_scenes)):
            raise ModelError(f"co-occurrence counts in {path} are {self.counts_all.shape}, expected "
                             f"{(len(self.model_classes), len(self.model_scenes))} (object classes × scenes)")
        self._restrict(self.model_classes if isinstance(detector, SvmDetector) else detector.classes,
                       self.model_scenes)

    def __getattr__(self, name):
        if name in _SVM_ATTRS:
            det = self.__dict__.get("detector")
            if isinstance(det, SvmDetector):
                return getattr(det, name)
            raise AttributeError(f"{name}: this recognizer's detector is {getattr(det, 'name', None)!r}, "
                                 f"not the object SVM")
        raise AttributeError(name)

    # ------------------------------------------------------------ loading
    @classmethod
    def load(cls, models_dir: Optional[str] = None, detector=None) -> "Recognizer":
        """The scene model of ``models_dir`` (None = the shipped defaults) with ``detector``: None or "svm" =
        the object SVM of the same directory, else a :class:`semloc.perception.detectors.Detector`."""
        d = models_directory(models_dir)
        svm = detector is None or detector == "svm"
        if svm:
            detector = SvmDetector.load(d)
        sh, sa = read_model(os.path.join(d, FILES["scenes"]), "scenes")
        ch, ca = read_model(os.path.join(d, FILES["cooccurrence"]), "cooccurrence")
        for h, name, key in ((sh, "scenes", "classes"), (ch, "cooccurrence", "classes"), (ch, "cooccurrence", "scenes")):
            check_names(h, key, os.path.join(d, FILES[name]))
        try:
            ssvm = LinearProbSVM.from_arrays(sh["classes"], sa)
        except (KeyError, ValueError, IndexError, TypeError) as exc:
            raise ModelError(f"models in {d} are corrupt: {exc}") from None
        count_classes = ch.get("classes")
        if (svm and count_classes != detector.model_classes) or ch.get("scenes") != sh["classes"] \
                or not isinstance(count_classes, list):
            raise ModelError(f"models in {d} do not belong together: co-occurrence vocabulary "
                             f"{count_classes} × {ch.get('scenes')} differs from the "
                             + (f"object model's {detector.model_classes} and the " if svm else "")
                             + f"scene model's {sh['classes']}")
        counts = _cooccurrence_counts(ca, os.path.join(d, FILES["cooccurrence"]))
        try:
            if svm:
                return cls(detector.objects_header, detector.object_svm, sh, ssvm, counts, ch, path=d)
            return cls.with_detector(detector, sh, ssvm, counts, count_classes, ch, path=d)
        except ModelError:
            raise
        except (TypeError, ValueError, KeyError, AttributeError, IndexError, OverflowError) as exc:
            raise ModelError(f"models in {d} are corrupt: a header setting is invalid "
                             f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None

    # --------------------------------------------------------- vocabulary
    @property
    def classes(self) -> list:
        """The object classes Cm is over (model's, or the world's after for_world)."""
        return list(self._classes)

    @property
    def scenes(self) -> list:
        return list(self._scenes)

    @property
    def Cm(self) -> np.ndarray:
        """Cm[c, k] = P(O_c | ξ_k) over ``classes`` × ``scenes`` (docs/model.md §7)."""
        return self._Cm

    def check_vocabulary(self, objects, scenes) -> None:
        """ModelError naming what differs unless the models cover the world's vocabulary."""
        objects, scenes = list(objects), list(scenes)
        problems = []
        missing = self.detector.missing(objects) if isinstance(self.detector, SvmDetector) else []
        if missing:
            problems.append(f"object class(es) {missing} of the map are not classes of the model "
                            f"({', '.join(self.detector.model_classes)})")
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

    def for_world(self, objects, scenes, world: str = "the map") -> "Recognizer":
        """A recognizer reporting in the world's vocabulary and order (see module doc)."""
        self.check_vocabulary(objects, scenes)
        new = object.__new__(Recognizer)
        new.__dict__.update(self.__dict__)
        det = self.detector
        new.detector = det.for_world(list(objects)) if isinstance(det, SvmDetector) \
            else det.for_world(list(objects), world)
        new._restrict(list(objects), list(scenes))
        return new

    def _restrict(self, objects: list, scenes: list) -> None:
        self._classes, self._scenes = objects, scenes
        self._scene_cols = np.array([self.model_scenes.index(s) for s in scenes], int)
        self._Cm = cooccurrence(_restricted(self.counts_all, self.model_classes, self.model_scenes, objects, scenes))

    # --------------------------------------------------------- recognition
    def detect(self, color: np.ndarray, depth: np.ndarray, intrinsics=None, timings: Optional[dict] = None
               ) -> list:
        """The objects in a frame, by the detector backend."""
        return self.detector.detect(color, depth, intrinsics, timings)

    def scene_prior_from_features(self, f: np.ndarray) -> np.ndarray:
        p = self.scene_svm.predict_proba(f)[0][self._scene_cols]
        s = p.sum()
        return p / s if s > 0 else np.full(len(p), 1.0 / len(p))

    def scene_prior(self, color: np.ndarray, depth: np.ndarray, timings: Optional[dict] = None,
                    detections=None) -> np.ndarray:
        """P0(ξ) over ``scenes`` from the frame's global features (docs/model.md §7); the boxes of
        ``detections`` are left out of them when the model masks objects (``mask_objects``)."""
        color, depth = check_images(color, depth)
        t0 = time.perf_counter()
        boxes = [d.bbox for d in detections if d.bbox is not None] if detections else None
        f = frame_features(color, depth, self.scene_features, boxes)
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
                  timings: Optional[dict] = None, detections=None) -> Recognition:
        """Detections, P0(ξ) and P(ξ | O) of one RGB-D frame.

        color: H×W×3 uint8 RGB; depth: H×W uint16 millimetres registered to
        colour (0 = hole; None = no depth: no positions, and no detections for
        the svm backend); intrinsics: an object with fx, fy, cx, cy (e.g.
        CameraIntrinsics), a tuple, or None for the nominal Xtion.
        ``detections``: detections made elsewhere (the topic and events
        backends): mapped by the detector (:meth:`Detector.adopt`) instead of
        detecting. ``timings``, when given, accumulates seconds per stage.
        """
        if depth is None:
            depth = np.zeros(np.asarray(color).shape[:2], np.uint16)
        t = {} if timings is None else timings
        if detections is None:
            dets = self.detector.detect(color, depth, intrinsics, t)
        else:
            dets = self.detector.adopt(detections, check_images(color, depth)[1], intrinsics)
        p0 = self.scene_prior(color, depth, t, dets)
        t0 = time.perf_counter()
        post = self.reclassify(p0, dets)
        t["classifiers"] = t.get("classifiers", 0.0) + (time.perf_counter() - t0)
        return Recognition(detections=dets, p0=p0, scene=post, scenes=self.scenes, timings=t)

    def describe(self) -> dict:
        det = self.detector
        out = {"path": self.path, "classes": self.classes, "scenes": self.scenes,
               "model_classes": self.model_classes, "model_scenes": self.model_scenes,
               "detector": det.describe(),
               "cooccurrence_missing": [c for c in self._classes if c not in self.model_classes]}
        if isinstance(det, SvmDetector):
            out.update(trained_on=det.objects_header.get("trained_on"), figures=det.objects_header.get("figures"))
        return out


def load_recognizer(models_dir: Optional[str] = None, world=None, detector=None) -> Recognizer:
    """``Recognizer.load(models_dir, detector)``, restricted to ``world`` (a WorldMap) when given."""
    r = Recognizer.load(models_dir, detector)
    if world is not None:
        r = r.for_world(world.objects, world.scenes, world_name(world))
    return r


def world_name(world) -> str:
    """How errors name a map: its file, else its name."""
    where = getattr(world, "path", None) or getattr(world, "name", None)
    return f"the map {where}" if where else "the map"


def load_cooccurrence(models_dir: Optional[str], objects, scenes) -> np.ndarray:
    """Cm[c, k] = P(O_c | ξ_k) (docs/model.md §7) of the models in ``models_dir`` (None = the shipped defaults)
    over ``objects`` × ``scenes``, in their order: a class or scene the counts lack counts zero (a class then gets
    each scene's smallest probability, which map building reads as "no context"). Only cooccurrence.slm is read
    (map building's room context, §16, needs no detector). ModelError when the file is missing or corrupt."""
    path = os.path.join(models_directory(models_dir), FILES["cooccurrence"])
    h, a = read_model(path, "cooccurrence")
    for key in ("classes", "scenes"):
        check_names(h, key, path)
    counts = _cooccurrence_counts(a, path)
    if counts.shape != (len(h["classes"]), len(h["scenes"])):
        raise ModelError(f"model file {path} is corrupt: its counts are {counts.shape[0]} × {counts.shape[1]}, "
                         f"not {len(h['classes'])} classes × {len(h['scenes'])} scenes")
    return cooccurrence(_restricted(counts, h["classes"], h["scenes"], objects, scenes))


def _cooccurrence_counts(arrays: dict, path: str) -> np.ndarray:
    """The counts array of a cooccurrence.slm's ``arrays``; ModelError when absent, not numbers or negative."""
    if "counts" not in arrays:
        raise ModelError(f"model file {path} is corrupt: no counts")
    counts = arrays["counts"]
    if counts.dtype.kind not in "iuf" or (counts < 0).any():
        raise ModelError(f"model file {path}: co-occurrence counts must be non-negative numbers "
                         f"({int((counts < 0).sum()) if counts.dtype.kind in 'iuf' else 'not numbers'} are not)")
    return counts


def _restricted(counts: np.ndarray, classes, scenes, objects, wanted) -> np.ndarray:
    """Counts over ``classes`` × ``scenes`` → over ``objects`` × ``wanted``, in their order (0 where a class or
    scene is not counted)."""
    out = np.zeros((len(objects), len(wanted)))
    cols = [(j, list(scenes).index(s)) for j, s in enumerate(wanted) if s in scenes]
    for r, c in enumerate(objects):
        if c in classes:
            i = list(classes).index(c)
            for j, k in cols:
                out[r, j] = counts[i, k]
    return out
