"""semloc.perception.detectors — detector backends behind one interface.

    det = make_detector("onnx", model="yolov8n.onnx", class_map="coco", conf_threshold=0.25)
    det = det.for_world(world.objects)              # the map's vocabulary and order
    for d in det.detect(color, depth, intrinsics):  # semloc.core.Detection, source "onnx"
        print(d.cls, d.p, d.bbox, d.position)

Backends (:data:`DETECTORS`): ``svm`` (:class:`SvmDetector`, the object SVM of a
models directory), ``onnx`` (:class:`OnnxDetector`, YOLO v5/v8-style ONNX through
OpenCV DNN), ``topic`` / ``events`` (:class:`TopicDetector`, :class:`EventsDetector`:
detections made elsewhere). Settings: :class:`DetectorConfig` (one parameter
table for the CLI, the pipeline and rosparam). Labels → map classes:
:class:`ClassMap`. The scene model runs with any of them
(:class:`semloc.perception.Recognizer`). See docs/perception.md, "Bring your own detector".
"""
from __future__ import annotations

from typing import Optional

from semloc.perception.detectors.base import (DETECTORS, Detector, DetectorConfig, check_images, intrinsics_tuple,
                                              position_from_depth)
from semloc.perception.detectors.classmap import ClassMap, ClassMapError, class_map_path
from semloc.perception.detectors.external import EventsDetector, ExternalDetector, TopicDetector
from semloc.perception.detectors.svm import SvmDetector
from semloc.perception.model_io import PerceptionError

__all__ = ["DETECTORS", "ClassMap", "ClassMapError", "Detector", "DetectorConfig", "EventsDetector",
           "ExternalDetector", "OnnxDetector", "SvmDetector", "TopicDetector", "class_map_path", "check_images",
           "detector_from_config", "intrinsics_tuple", "make_detector", "position_from_depth"]


def __getattr__(name):  # OnnxDetector imports cv2.dnn lazily through its module
    if name == "OnnxDetector":
        from semloc.perception.detectors.onnx import OnnxDetector

        return OnnxDetector
    raise AttributeError(name)


def make_detector(name: str, models_dir: Optional[str] = None, **options) -> Detector:
    """The backend ``name`` (one of :data:`DETECTORS`) with ``options`` (the :class:`DetectorConfig` rows other
    than ``detector``; ``models_dir`` for ``svm``). Raises PerceptionError (ModelError) naming what is wrong."""
    from semloc.core.params import ParamError

    try:
        cfg = DetectorConfig().updated({"detector": name, **{k: v for k, v in options.items() if v is not None}})
    except ParamError as exc:
        raise PerceptionError(str(exc)) from None
    return detector_from_config(cfg, models_dir)


def detector_from_config(cfg: DetectorConfig, models_dir: Optional[str] = None) -> Detector:
    """The detector a :class:`DetectorConfig` describes (not yet restricted to a map: call ``for_world``)."""
    name = cfg.detector
    cmap = ClassMap.load(cfg.class_map) if cfg.class_map else None
    unused = [k for k, v in cfg.changed().items() if k != "detector" and k not in _USES[name]]
    if unused:
        raise PerceptionError(f"detector {name!r} does not use the setting(s) {', '.join(unused)} "
                              f"(they are for {', '.join(sorted({d for d in DETECTORS if unused[0] in _USES[d]}))})")
    if name == "svm":
        from semloc.perception.recognizer import models_directory

        return SvmDetector.load(models_directory(models_dir))
    if name == "onnx":
        from semloc.perception.detectors.onnx import OnnxDetector

        if not cfg.model:
            raise PerceptionError("detector 'onnx' needs a model: the ONNX file (--model M.onnx, ~model)")
        return OnnxDetector(cfg.model, cmap, cfg.conf_threshold, cfg.nms_threshold, cfg.input_size or None, cfg.probs)
    if name == "topic":
        return TopicDetector(cmap)
    if not cfg.events:
        raise PerceptionError("detector 'events' needs the per-frame detections file (--detections-in FILE.jsonl)")
    return EventsDetector(cfg.events, cmap)


#: which DetectorConfig rows each backend reads (a setting given to a backend that ignores it is an error)
_USES = {"svm": set(), "onnx": {"model", "class_map", "conf_threshold", "nms_threshold", "input_size", "probs"},
         "topic": {"class_map"}, "events": {"class_map", "events"}}
